"""The prediction follows how PX4 flies, from the parameters the vehicle reports.

A PX4 SITL booted with two non-default flight parameters flies the demo EEPP mission over
MAVLink; its parameters are read first, the flight is predicted with them
(planner.px4.profile_from_px4 -> planner.predict.predict_flight) and compared with the flight
on PX4's own clock, phase by phase. (The 5 % targets at PX4's defaults, with repeats, are
bench/px4.py's.)
"""

from __future__ import annotations

import statistics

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
    # The prediction uses them: the faster take-off and landing speeds shorten the take-off
    # wait, the climb and the descent, and nothing else.
    p, d = predicted.phases_s, at_defaults.phases_s
    assert p["climb"] < d["climb"] - 2.0 and p["descent"] < d["descent"] - 3.0
    assert p["takeoff_wait"] < d["takeoff_wait"]
    assert p["route"] == pytest.approx(d["route"], abs=1e-6)
    assert predicted.time_s < at_defaults.time_s - 5.0
    # PX4 flew with them: the vertical speed below MPC_LAND_ALT1 on the way up and below
    # MPC_LAND_ALT2 on the way down (median of LOCAL_POSITION_NED), each against a bound
    # between the default and the booted value. (Measured: 2.19 m/s up with
    # the 2.5 m/s setpoint, SIH lagging it as everywhere; 1.19 m/s down for 1.2 m/s; at the
    # defaults PX4 cannot exceed 1.5 and 0.7.) The flown time against the prediction at the
    # defaults says nothing here: that prediction is as short of PX4 as this one.
    top = max(range(len(rec.track)), key=lambda i: rec.track[i].z_m)
    up = [s.vz_mps for s in rec.track[:top] if 3.0 < s.z_m < 8.0]
    down = [-s.vz_mps for s in rec.track[top:] if 0.5 < s.z_m < 4.0]
    assert len(up) > 10 and len(down) > 10, (len(up), len(down))
    assert statistics.median(up) > 1.8, f"climb {statistics.median(up):.2f} m/s: MPC_TKO_SPEED 2.5 not flown"
    assert statistics.median(down) > 0.95, f"landing {statistics.median(down):.2f} m/s: MPC_LAND_SPEED 1.2 not flown"
    # The flight against the prediction, with the documented deficit (docs/px4.md "Prediction
    # vs PX4's flight"): PX4 SITL flies 4-9 % longer than predicted (+8.4 % and +9.0 % on this
    # route at the defaults; SIH lags its trajectory, its land detector takes 1-5 s longer);
    # here +7.9 % and +8.8 %. 12 % leaves ~3 s for a loaded 2-core machine (at 2x PX4 is not
    # lockstepped); PX4 has never flown faster than predicted, 3 % below is the floor.
    flown = rec.flight_time_s
    assert flown is not None
    assert 0.97 * predicted.time_s < flown < 1.12 * predicted.time_s, (
        f"flown {flown:.1f} s vs predicted {predicted.time_s:.1f} s ({100 * (flown / predicted.time_s - 1):+.1f} %)")
    assert rec.modes[-1] == "AUTO.MISSION" and rec.landed_states[-1] == 1
