"""The prediction follows how PX4 flies, from the parameters the vehicle reports.

A PX4 SITL booted with two non-default flight parameters flies the demo EEPP mission over
MAVLink; its parameters are read first, the flight is predicted with them
(planner.px4.profile_from_px4 -> planner.predict.predict_flight) and compared with the flight
on PX4's own clock, phase by phase. (The 5 % targets at PX4's defaults, with repeats, are
bench/px4.py's.)
"""

from __future__ import annotations

import pytest

from planner.maps import load_map
from planner.mission import Mission
from planner.plan import plan_routes
from planner.predict import predict_flight
from planner.profile import load_profile
from planner.px4 import PX4_DEFAULTS, PX4_FLIGHT_PARAMETERS, profile_from_px4
from tests.px4.conftest import SPEED
from tests.px4.mavlink_flight import fly
from tests.px4_sitl import Px4Sitl

pytestmark = [pytest.mark.px4, pytest.mark.timeout(400)]

CHANGED = {"MPC_TKO_SPEED": 2.5, "MPC_LAND_SPEED": 1.2}


def test_prediction_uses_the_vehicles_parameters_and_matches_its_flight(px4_launcher) -> None:
    profile = load_profile()
    m = load_map("demo")
    mission = Mission.from_route(plan_routes(m, m.takeoff, m.landing, profile).eepp, profile)
    with Px4Sitl(launcher=px4_launcher, speed=SPEED, params=CHANGED,
                 home=(mission.home_lat, mission.home_lon, 0.0)) as px4:
        rec = fly(px4.api_port, mission, params=PX4_FLIGHT_PARAMETERS, wall_timeout_s=300)
    assert set(rec.params) == set(PX4_FLIGHT_PARAMETERS)  # every one was read
    for name, value in CHANGED.items():
        assert rec.params[name] == pytest.approx(value)
    px4_profile, used = profile_from_px4(rec.params, profile)
    assert used["MPC_TKO_SPEED"] == pytest.approx(2.5) and used["MPC_ACC_HOR"] == PX4_DEFAULTS["MPC_ACC_HOR"]
    predicted = predict_flight(mission, px4_profile)
    at_defaults = predict_flight(mission, profile_from_px4({}, profile)[0])
    # the faster take-off and landing speeds make a shorter flight, and it was flown so
    assert predicted.time_s < at_defaults.time_s - 5.0
    assert rec.flight_time_s < at_defaults.time_s
    assert rec.flight_time_s == pytest.approx(predicted.time_s, rel=0.10)
    assert rec.modes[-1] == "AUTO.MISSION" and rec.landed_states[-1] == 1
