"""The lower bound flown PX4's way (planner.optimal.px4_bound_j): below every polyline's
route_cost under several PX4 parameter sets, however short its legs, below every route
planned PX4's way, and each of its steps holds where the proof says it does."""

from __future__ import annotations

from dataclasses import fields

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gcs.experiment.maps import random_map, to_obstacle_map
from planner.energy import PhysicsModel
from planner.optimal import (
    least_power_w,
    lower_bound_route_j,
    px4_start_deficit_s,
    route_violations,
)
from planner.plan import plan_routes
from planner.profile import load_profile
from planner.px4 import flight_limits_from_px4
from planner.speed import vertex_phases

PROFILE = load_profile()
# PX4's defaults, and parameter sets that move each term of the bound: a stiff jerk (little
# crawl on a short first leg), a soft vehicle, a fast one with a wide acceptance radius, a
# tight acceptance radius with a sharp corner law
PARAMETER_SETS = {
    "defaults": {},
    "stiff jerk": {"MPC_JERK_AUTO": 20.0},
    "soft": {"MPC_ACC_HOR": 1.0, "MPC_JERK_AUTO": 1.0},
    "fast, wide radius": {"MPC_XY_CRUISE": 10.0, "NAV_ACC_RAD": 5.0},
    "tight radius": {"NAV_ACC_RAD": 0.5, "MPC_XY_TRAJ_P": 1.0},
}


def _profile(params: dict[str, float]):
    limits, _ = flight_limits_from_px4(params, PROFILE.flight)
    return PROFILE.with_flight(**{f.name: getattr(limits, f.name) for f in fields(limits)})


def _model(params: dict[str, float]) -> PhysicsModel:
    return PhysicsModel(_profile(params))


@pytest.mark.parametrize("name", list(PARAMETER_SETS))
def test_bound_is_below_every_random_polyline(name):
    model = _model(PARAMETER_SETS[name])
    rng = np.random.default_rng(23)
    for _ in range(200):
        n = int(rng.integers(2, 9))
        # down to legs far shorter than the acceptance radius, where the pricing switches past them
        scale = float(rng.choice([0.05, 0.4, 1.5, 4.0, 15.0, 60.0]))
        xy = np.cumsum(rng.uniform(-scale, scale, (n, 2)), axis=0)
        length = float(np.hypot(*np.diff(xy, axis=0).T).sum())
        assert lower_bound_route_j(model, length) <= model.route_cost(xy)[1]


@pytest.mark.parametrize("name", list(PARAMETER_SETS))
def test_routes_that_skip_the_ramp_or_the_braking_still_cost_more(name):
    """The pricing's short cuts: a first leg too short to ramp on (its vertex may pass at
    full speed), legs inside the arcs, a last leg shorter than 2 r_acc."""
    model = _model(PARAMETER_SETS[name])
    r = model.flight.acceptance_radius_m
    for first in (1e-6, 1e-3, 0.1, 0.5 * r, r, 2 * r):
        for last in (1e-3, 0.5 * r, 2 * r, 30.0):
            xy = np.array([[0.0, 0.0], [first, 0.0], [200.0 - last, 0.0], [200.0, 0.0]])
            assert lower_bound_route_j(model, 200.0) <= model.route_cost(xy)[1], (first, last)


@pytest.mark.parametrize("name", list(PARAMETER_SETS))
def test_every_phase_stays_within_the_speeds_and_accelerations_the_proof_takes(name):
    """Step 2 of px4_bound_j: speeds within [0, v_max], d <= v_max T, so each phase costs at
    least the least power times its time."""
    model = _model(PARAMETER_SETS[name])
    f = model.flight
    least = least_power_w(model)
    rng = np.random.default_rng(5)
    for _ in range(300):
        len_in, len_out = rng.choice([None, *rng.uniform(0.01, 80.0, 3)], 2)
        for ph in vertex_phases(len_in, float(rng.uniform(0.0, np.pi)), len_out, f):
            assert 0.0 <= min(ph.v0, ph.v1) and max(ph.v0, ph.v1) <= f.v_max_mps + 1e-9
            assert ph.distance_m <= f.v_max_mps * ph.duration_s + 1e-9
    for len_in, turn, len_out in ((None, 0.0, 50.0), (3.0, 1.0, 0.5), (40.0, 0.3, 40.0), (0.2, 2.5, None)):
        t, e = model._px4(len_in, turn, len_out)
        assert e >= least * t - 1e-9


def test_the_start_deficit_is_that_of_the_worst_first_leg():
    """Step 3: no first leg (of any length) takes less extra time than px4_start_deficit_s,
    and a long one takes exactly the ramp's half (T_ramp / 2 beyond v_max)."""
    for params in PARAMETER_SETS.values():
        f = _profile(params).flight
        tau = px4_start_deficit_s(f)
        for l0 in np.geomspace(1e-5, 500.0, 300):
            phases = vertex_phases(None, 0.0, float(l0), f)
            extra = sum(ph.duration_s for ph in phases) - 0.5 * l0 / f.v_max_mps
            assert extra >= tau - 1e-9, (params, l0)
        long = vertex_phases(None, 0.0, 1e4, f)
        assert sum(ph.duration_s for ph in long) - 0.5e4 / f.v_max_mps >= tau


@pytest.mark.parametrize("length", [30.0, 100.0, 400.0])
def test_a_straight_flight_s_slack_is_the_end_s_braking_and_the_ramp_s_power(length):
    """What the bound gives away on a flight with no obstacles, at PX4's defaults: a few
    hundred joules whatever the length (the braking to the end speed and the ramp's power
    above the least), so a share that falls with the length."""
    model = _model({})
    e = model.route_cost(np.array([[0.0, 0.0], [length, 0.0]]))[1]
    bound = lower_bound_route_j(model, length)
    assert bound <= e <= bound + 400.0


def test_a_repeated_first_waypoint_is_refused():
    """Step 3 needs a first leg: a repeated first waypoint would be priced with no ramp."""
    profile = _profile({})
    m = to_obstacle_map(random_map(1))
    r = plan_routes(m, m.takeoff, m.landing, profile)
    xy = np.vstack([r.eepp.xy[:1], r.eepp.xy])
    assert "repeats its first waypoint" in route_violations(xy, r.free, profile.flight)
    assert route_violations(r.eepp.xy, r.free, profile.flight) == []


@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 400), st.sampled_from(list(PARAMETER_SETS)))
def test_no_route_planned_px4_s_way_is_cheaper_than_the_bound(seed, name):
    om = to_obstacle_map(random_map(seed))
    r = plan_routes(om, om.takeoff, om.landing, _profile(PARAMETER_SETS[name]))
    assert r.lower_bound_route_j is not None
    for route_name, route in r.routes().items():
        assert route.distance_m >= r.lower_bound_length_m - 1e-6, route_name
        assert r.lower_bound_mission_j <= r.mission_energy_j(route), route_name
