"""Which wind the decision prices: the vehicle's recent WIND_COV estimate (an upper bound:
speed + 3 sigma) over the user's --wind, the user's over calm; re-pricing the point-of-no-
return tables for a new wind gives what pricing them in it from the start gives; and a
headwind the vehicle estimates moves the warning earlier than pricing still air does."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.decision.live import FlightDecision
from gcs.decision.needed import CALM, Wind
from gcs.decision.pnr import PnrPlanner
from gcs.decision.wind import VEHICLE_WIND_MAX_AGE_S, vehicle_wind_bound, wind_in_use
from gcs.link.events import WindEstimate
from tests.decision.sim import run_case, start_flight


def estimate(speed_mps: float, from_deg: float, t_s: float = 100.0, variance: float | None = 0.08) -> WindEstimate:
    """A WIND_COV estimate: the air moving away from `from_deg` at `speed_mps`."""
    to = math.radians(from_deg + 180.0)
    return WindEstimate(wall_s=t_s, vehicle_s=t_s, air_east_mps=speed_mps * math.sin(to),
                        air_north_mps=speed_mps * math.cos(to), air_up_mps=0.0,
                        variance_horiz_m2s2=variance, alt_amsl_m=20.0)


def test_the_vehicle_estimate_replaces_the_users_while_it_is_recent():
    user = Wind(3.0, 90.0)
    e = estimate(6.0, 270.0, t_s=100.0, variance=0.08)  # sigma 0.2 m/s per axis
    now = wind_in_use(user, e, 104.0)
    assert now.source == "vehicle" and now.age_s == pytest.approx(4.0)
    assert now.wind == Wind(6.6, 270.0)  # speed + 3 sigma, from its direction
    assert "the vehicle's estimate, WIND_COV" in now.describe() and "(vehicle, WIND_COV)" in now.short()
    stale = wind_in_use(user, e, 100.0 + VEHICLE_WIND_MAX_AGE_S + 1.0)
    assert stale.source == "user" and stale.wind == user and "given with --wind" in stale.describe()
    assert wind_in_use(CALM, None, 104.0).source == "none"
    assert wind_in_use(user, None, 104.0).wind == user


def test_a_wind_within_its_own_doubt_has_no_direction():
    weak = estimate(0.4, 45.0, variance=1.98)  # just after take-off: 1 m/s doubt per axis (PX4)
    bound = vehicle_wind_bound(weak)
    assert bound.from_deg is None and bound.speed_mps == pytest.approx(0.4 + 3.0 * math.sqrt(0.99), abs=0.05)
    assert vehicle_wind_bound(estimate(5.0, 10.0, variance=None)) == Wind(5.0, 10.0)


@pytest.mark.parametrize("wind", [Wind(7.0, 250.0), Wind(5.0, None)])
def test_repricing_for_a_new_wind_equals_pricing_in_it(long_plan, wind):
    result, mission, profile, _ = long_plan
    fresh = PnrPlanner(mission, profile, result.free, wind)
    repriced = PnrPlanner(mission, profile, result.free, CALM)
    calm_home = repriced.home_j.copy()
    repriced.set_wind(wind)
    assert np.all(repriced.home_j[1:] > calm_home[1:])  # from home itself: only the landing, which wind does not cost
    for name in ("home_j", "vertex_e", "samples_e", "vertex_t"):
        np.testing.assert_allclose(getattr(repriced, name), getattr(fresh, name), rtol=1e-12)
    for name in ("climb_j", "end_j", "power_w"):
        assert getattr(repriced, name) == pytest.approx(getattr(fresh, name), rel=1e-12)


def test_ticks_reprice_for_the_vehicle_wind_only_when_it_changes_enough(long_plan):
    result, mission, profile, spec = long_plan
    d = FlightDecision(mission, profile, spec, result.map, wind=Wind(2.0, 90.0))
    _, est = start_flight(spec, 0.9, 0, None)
    home = (mission.home_lat, mission.home_lon, 20.0)
    calm_home = d.tick(0.0, home, 1, est)
    assert calm_home is not None and "(--wind)" in calm_home.wind and d.reprices == 0
    windy = d.tick(1.0, home, 1, est, estimate(8.0, 180.0, t_s=1.0))
    assert windy is not None and d.reprices == 1 and "(vehicle, WIND_COV)" in windy.wind
    assert d.planner.wind == Wind(8.6, 180.0)
    d.tick(2.0, home, 1, est, estimate(8.1, 183.0, t_s=2.0))  # a gust's worth: not worth re-pricing
    assert d.reprices == 1 and d.wind_used.age_s == pytest.approx(0.0)
    late = d.tick(3.0 + VEHICLE_WIND_MAX_AGE_S, home, 1, est, estimate(8.1, 183.0, t_s=2.0))
    assert late is not None and d.reprices == 2 and d.planner.wind == Wind(2.0, 90.0)  # stale: the user's again
    assert d.summary()["wind"]["source"] == "user"


def test_a_headwind_the_vehicle_estimates_warns_earlier_than_still_air(long_plan):
    """The seeded headwind case (8 m/s from 270 deg, home into it), priced in still air (no
    --wind, no estimate) and with the vehicle's estimate of that wind: both warn before the
    true point here (the usable energy's 3-sigma lower bound holds back more than the wind
    costs), the estimate's warning earlier, and its return lands with more left."""
    result, mission, profile, spec = long_plan
    actual = Wind(8.0, 270.0)
    outcomes = {}
    for name, priced in (("still air", CALM), ("vehicle", vehicle_wind_bound(estimate(8.0, 270.0)))):
        pl = PnrPlanner(mission, profile, result.free, CALM)
        pl.set_wind(priced)
        outcomes[name] = run_case(spec, pl, actual, 0.68, 3)
    calm, vehicle = outcomes["still air"], outcomes["vehicle"]
    assert vehicle.warned_at_s is not None and calm.warned_at_s is not None
    assert vehicle.warned_at_s <= vehicle.truth_pnr_s and vehicle.landed_left_j >= vehicle.reserve_j
    assert vehicle.warned_at_s < calm.warned_at_s - 15.0  # metres along the mission
    assert vehicle.landed_left_j > calm.landed_left_j
