"""The lower bound of any route's energy (planner.optimal.lower_bound_route_j and the length
it starts from, bound_space): below every polyline's route_cost, for the paper's way of
flying (PX4's: tests/planner/test_bound_px4.py), and no safe route shorter than its length."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gcs.experiment.maps import random_map, to_obstacle_map
from planner.energy import make_model
from planner.maps import load_map
from planner.optimal import (
    TOLERANCE_M,
    bound_space,
    cruise_power_bounds,
    lower_bound_route_j,
    polyline_length_m,
)
from planner.plan import plan_routes
from planner.profile import load_profile
from planner.visibility import visibility_path

PROFILE = load_profile()
FLIGHTS = {
    "paper": {},
    "stop at corners": {"corner_speed_rule": "stop", "v_min_mps": 0.5},
}
PX4 = {"trajectory": "px4", "jerk_mps3": 4.0}


def _model(flight: str):
    return make_model("physics", PROFILE.with_flight(**FLIGHTS[flight]))


def test_the_default_model_s_tables_are_convex_in_the_acceleration():
    model = make_model("physics", PROFILE)
    p_acc, p_dec, p_cruise = model.table_power_w
    assert cruise_power_bounds(model)
    # the second difference is positive everywhere, by more than rounding
    assert np.min(p_acc + p_dec - 2 * p_cruise) > 1e-3 * np.min(p_cruise)
    assert not cruise_power_bounds(make_model("physics", PROFILE.with_flight(**PX4)))


def test_px4_flight_is_bounded_below_the_short_legs_it_prices_below_their_length():
    px4 = make_model("physics", PROFILE.with_flight(**PX4))
    # legs shorter than the acceptance radius are switched past, priced below the paper
    # way's bound of their length; PX4's bound takes the priced track's length (from the
    # length less r_acc) and stays below them
    short = np.cumsum([[0.0, 0.0], [1.2, 0.0], [0.0, 1.2], [-1.2, 0.0]], axis=0)
    assert px4.route_cost(short)[1] < 0.8 * lower_bound_route_j(make_model("physics", PROFILE), 3.6)
    assert lower_bound_route_j(px4, 3.6) <= px4.route_cost(short)[1]


@pytest.mark.parametrize("flight", list(FLIGHTS))
def test_bound_is_below_every_random_polyline(flight):
    model = _model(flight)
    rng = np.random.default_rng(11)
    for _ in range(150):
        n = int(rng.integers(2, 9))
        scale = float(rng.choice([3.0, 15.0, 60.0]))
        xy = np.cumsum(rng.uniform(-scale, scale, (n, 2)), axis=0)
        length = float(np.hypot(*np.diff(xy, axis=0).T).sum())
        assert lower_bound_route_j(model, length) <= model.route_cost(xy)[1]


@pytest.mark.parametrize("length", [0.5, 4.0, 30.0, 80.0, 400.0])
def test_bound_of_a_straight_flight_the_paper_way_is_within_half_a_percent(length):
    model = make_model("physics", PROFILE)
    e = model.route_cost(np.array([[0.0, 0.0], [length, 0.0]]))[1]
    assert 0.995 * e <= lower_bound_route_j(model, length) <= e


def test_tables_off_the_model_s_grid_give_nearly_the_same_bound():
    model = make_model("physics", PROFILE)
    assert lower_bound_route_j(model, 200.0, points=501) == pytest.approx(lower_bound_route_j(model, 200.0), rel=1e-4)


def test_the_bound_space_holds_every_route_the_checks_accept():
    m = load_map("demo")
    r = plan_routes(m, m.takeoff, m.landing, PROFILE)
    space = bound_space(r.free)
    # its buffers lie within the safety radius (less the tolerance) of an obstacle
    points = shapely.points(np.column_stack([np.linspace(*b, 4000) for b in
                                             zip(space.obstacles.bounds[:2], space.obstacles.bounds[2:], strict=True)]))
    inside = points[shapely.contains(space.obstacles, points)]
    assert len(inside) > 100
    gaps = shapely.distance(shapely.union_all(r.free.raw), inside)
    assert np.all(gaps <= r.free.safety_radius_m - TOLERANCE_M + 1e-9)
    assert space.boundary.covers(r.free.boundary)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 400))
def test_no_planned_route_is_shorter_than_the_bound_s_length_nor_cheaper(seed):
    om = to_obstacle_map(random_map(seed))
    r = plan_routes(om, om.takeoff, om.landing, PROFILE)
    for name, route in r.routes().items():
        if name.startswith("paper_") or name == "visibility":
            # the paper's routes keep the plain buffers: no shorter than the visibility path
            assert route.distance_m >= r.visibility.distance_m - 1e-6, name
        assert route.distance_m >= r.lower_bound_length_m - 1e-6, name
        assert r.lower_bound_mission_j <= r.mission_energy_j(route), name
    assert r.lower_bound_length_m <= r.visibility.distance_m + 1e-6


def test_the_obstacles_near_the_path_give_a_length_no_longer_than_all_of_them():
    om = to_obstacle_map(random_map(5))
    r = plan_routes(om, om.takeoff, om.landing, PROFILE)
    start, goal = r.eepp.xy[0], r.eepp.xy[-1]
    full = bound_space(r.free)
    near = bound_space(r.free, r.visibility.xy, 6.0)
    assert 0 < len(near.raw) < len(full.raw)
    every = polyline_length_m(visibility_path(full, start, goal))
    assert polyline_length_m(visibility_path(near, start, goal)) <= every + 1e-9
    assert r.lower_bound_length_m <= every + 1e-9


def test_a_plan_flown_px4_s_way_has_a_bound_below_every_route():
    m = load_map("demo")
    r = plan_routes(m, m.takeoff, m.landing, PROFILE.with_flight(**PX4))
    assert r.lower_bound_mission_j is not None and r.gap_pct is not None and r.gap_pct >= 0
    assert not any("no lower bound" in note for note in r.notes), r.notes
    for name, route in r.routes().items():
        assert r.lower_bound_mission_j <= r.mission_energy_j(route), name
