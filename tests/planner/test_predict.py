"""predict_remaining: the rest of a mission priced by the planning model."""

from __future__ import annotations

import math

import pytest

from planner.errors import PlanError
from planner.maps import load_map
from planner.mission import DO_CHANGE_SPEED, Mission
from planner.plan import plan_routes
from planner.predict import predict_flight, predict_remaining
from planner.profile import load_profile
from planner.px4 import (
    PX4_DEFAULTS,
    PX4_FLIGHT_PARAMETERS,
    flight_limits_from_px4,
    profile_from_px4,
)

PROFILE = load_profile()


@pytest.fixture(scope="module")
def planned():
    m = load_map("demo")
    result = plan_routes(m, m.takeoff, m.landing, PROFILE)
    return result, Mission.from_route(result.eepp, PROFILE)


def test_whole_mission_from_the_ground_is_route_plus_climb_and_descent(planned):
    result, mission = planned
    rem = predict_remaining(mission, 0, (mission.home_lat, mission.home_lon, 0.0), PROFILE)
    assert rem.energy_j == pytest.approx(result.eepp.energy_j + result.eepp.vertical_energy_j(), rel=1e-6)
    assert rem.distance_m == pytest.approx(result.eepp.distance_m, rel=1e-6)
    assert rem.items_left == len(mission.items)


def test_remaining_shrinks_along_the_mission(planned):
    _, mission = planned
    energies = []
    for idx, item in mission.positions()[1:]:
        rem = predict_remaining(mission, idx, (item.lat, item.lon, item.alt), PROFILE)
        energies.append(rem.energy_j)
    assert all(a >= b for a, b in zip(energies, energies[1:], strict=False))
    last_idx, land = mission.positions()[-1]
    at_goal = predict_remaining(mission, last_idx, (land.lat, land.lon, 30.0), PROFILE)
    # only the descent is left: 1.5 m/s down to MPC_LAND_ALT1 (10 m), the speed blending
    # linearly with height to 0.7 m/s at MPC_LAND_ALT2 (5 m): 5 m / 0.8 m/s * ln(1.5 / 0.7), then 0.7 m/s
    assert at_goal.time_s == pytest.approx(20.0 / 1.5 + 5.0 / 0.8 * math.log(1.5 / 0.7) + 5.0 / 0.7)
    assert at_goal.distance_m == pytest.approx(0.0, abs=0.02)


def test_paper_model_and_bad_index(planned):
    _, mission = planned
    rem = predict_remaining(mission, 0, (mission.home_lat, mission.home_lon, 0.0), PROFILE, "paper")
    assert rem.energy_j > 0
    with pytest.raises(PlanError, match="negative"):
        predict_remaining(mission, -1, (mission.home_lat, mission.home_lon, 0.0), PROFILE)


def test_same_start_and_goal_is_refused():
    m = load_map("demo")
    with pytest.raises(PlanError, match="less than 1 m apart"):
        plan_routes(m, m.takeoff, m.takeoff, PROFILE)


def test_whole_flight_adds_the_waits_to_climb_route_and_descent(planned):
    result, mission = planned
    f = PROFILE.flight
    fl = predict_flight(mission, PROFILE)
    rest = predict_remaining(mission, 0, (mission.home_lat, mission.home_lon, 0.0), PROFILE)
    assert fl.time_s == pytest.approx(rest.time_s + f.takeoff_delay_s + f.landed_delay_s)
    assert sum(fl.phases_s.values()) == pytest.approx(fl.time_s)
    # climb: 1.5 m/s to 10 m, then 3 m/s (the paper profile has no jerk-limited approach)
    assert fl.phases_s["climb"] == pytest.approx(10.0 / 1.5 + 20.0 / 3.0)
    assert fl.phases_s["route"] == pytest.approx(result.eepp.time_s, rel=1e-6)
    assert fl.energy_j > rest.energy_j  # the waits cost energy too


def test_px4_parameters_make_the_px4_flight_model():
    limits, used = flight_limits_from_px4({"MPC_ACC_HOR": 2.0, "MPC_XY_CRUISE": 15.0, "MPC_XY_VEL_MAX": 8.0,
                                           "UNRELATED": 1.0}, PROFILE.flight)
    assert set(used) == set(PX4_FLIGHT_PARAMETERS)  # every value it used, read or PX4's default
    assert used["MPC_ACC_HOR"] == 2.0 and used["MPC_JERK_AUTO"] == PX4_DEFAULTS["MPC_JERK_AUTO"]
    assert limits.trajectory == "px4" and limits.a_max_mps2 == 2.0
    assert limits.v_max_mps == 8.0  # the cruise speed is capped by MPC_XY_VEL_MAX
    assert limits.corner_accel_mps2 == pytest.approx(0.5 * 2.0)  # MPC_XY_TRAJ_P * MPC_ACC_HOR
    assert limits.safety_radius_m == PROFILE.flight.safety_radius_m  # the planner's, not the vehicle's
    for bad in ({"MPC_ACC_HOR": float("nan")}, {"MPC_JERK_AUTO": 0.0}, {"NAV_ACC_RAD": "x"}):
        with pytest.raises(PlanError, match=next(iter(bad))):
            flight_limits_from_px4(bad, PROFILE.flight)


def test_px4_defaults_fly_the_demo_faster_and_a_slower_mission_speed_is_honoured(planned):
    _, mission = planned
    px4, _ = profile_from_px4({}, PROFILE)
    paper = predict_flight(mission, PROFILE)
    fast = predict_flight(mission, px4)
    # 3 m/s^2 instead of the paper's 0.5 m/s^2: only the route gets faster
    assert fast.phases_s["route"] < 0.9 * paper.phases_s["route"]
    assert fast.phases_s["descent"] == pytest.approx(paper.phases_s["descent"])
    slow_items = [it if it.command != DO_CHANGE_SPEED else
                  type(it)(it.command, it.frame, (1.0, 2.0, -1.0, 0.0)) for it in mission.items]
    slow = predict_flight(mission.with_items(slow_items), px4)
    assert slow.phases_s["route"] > 1.5 * fast.phases_s["route"]  # DO_CHANGE_SPEED 2 m/s
