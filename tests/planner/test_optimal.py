"""The default (`optimal`) method: safe routes (buffer kept with corners cut inside the
acceptance radius, boundary kept), SPP = the shortest path of its free space, EEPP never
dearer than the routes it is compared with, and the energy lower bound below every route."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Polygon

from gcs.experiment.maps import random_map, to_obstacle_map
from planner.energy import make_model
from planner.errors import PlanError
from planner.maps import load_map
from planner.optimal import lower_bound_route_j, route_violations
from planner.plan import plan_routes
from planner.profile import load_profile
from tests.planner.helpers import box, brute_force_visibility_length, latlon, local_map

PROFILE = load_profile()
R_ACC = PROFILE.flight.acceptance_radius_m

boxes = st.lists(
    st.tuples(st.floats(22, 70), st.floats(22, 70), st.floats(6, 22), st.floats(6, 22)),
    min_size=1, max_size=5,
)


def _plan(obstacles, radius=3.0, boundary=None, start=(6, 6), goal=(94, 94), **kw):
    m, frame = local_map(boundary or box(0, 0, 100, 100), [box(*b) for b in obstacles])
    try:
        return plan_routes(m, latlon(frame, *start), latlon(frame, *goal), PROFILE,
                           spacing_m=6.0, safety_radius_m=radius, **kw)
    except PlanError:
        assume(False)


def _flown(xy: np.ndarray, r_acc: float) -> shapely.Geometry:
    """Written out independently of planner.optimal: the legs, and at each corner the
    triangle between the vertex and the points r_acc (at most half a leg) either side."""
    parts = [LineString(xy)]
    for k in range(1, len(xy) - 1):
        a, v, b = xy[k - 1], xy[k], xy[k + 1]
        ra = min(r_acc, np.hypot(*(v - a)) / 2)
        rb = min(r_acc, np.hypot(*(b - v)) / 2)
        p = v + (a - v) / np.hypot(*(a - v)) * ra
        q = v + (b - v) / np.hypot(*(b - v)) * rb
        tri = Polygon([p, v, q])
        parts.append(tri if tri.area > 1e-9 else LineString([p, q]))
    return shapely.union_all(parts)


def _assert_safe(result, r_acc=R_ACC):
    fs = result.free
    for route in (result.spp, result.eepp):
        flown = _flown(route.xy, r_acc)
        assert fs.boundary.buffer(2e-3).covers(flown), route.name
        for raw in fs.raw:
            assert flown.distance(raw) >= fs.safety_radius_m - 2e-3, route.name
        assert route_violations(route.xy, fs, result.profile.flight) == []


def _mission_wh(result, route) -> float:
    return result.mission_energy_j(route) / 3600.0


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(boxes, st.sampled_from([2.0, 3.0, 5.0]))
def test_routes_keep_the_buffer_with_cut_corners_and_the_boundary(obstacles, radius):
    result = _plan(obstacles, radius)
    _assert_safe(result)
    bound = result.lower_bound_mission_j
    for name, route in result.routes().items():
        assert bound <= result.mission_energy_j(route) * (1 + 1e-9), name
    assert result.eepp.energy_j <= result.spp.energy_j * (1 + 1e-12)
    for name in ("paper_eepp", "paper_spp"):
        if not route_violations(result.paper[name].xy, result.free, PROFILE.flight):
            assert result.eepp.energy_j <= result.paper[name].energy_j * (1 + 1e-12)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(boxes)
def test_spp_is_the_shortest_path_of_its_free_space(obstacles):
    result = _plan(obstacles)
    start, goal = result.spp.xy[0], result.spp.xy[-1]
    assert result.spp.distance_m == pytest.approx(
        brute_force_visibility_length(result.corner_free, start, goal), rel=1e-6)  # shapely rounding
    # ... and no shorter than the shortest path keeping only the plain buffer
    assert result.spp.distance_m >= result.visibility.distance_m - 1e-6


def test_stop_rule_cuts_no_corner_so_spp_is_the_plain_visibility_path():
    profile = PROFILE.with_flight(corner_speed_rule="stop")
    m, frame = local_map(box(0, 0, 100, 100), [box(30, 30, 20, 30), box(60, 55, 15, 20)])
    r = plan_routes(m, latlon(frame, 6, 6), latlon(frame, 94, 94), profile, safety_radius_m=3.0)
    assert r.spp.distance_m == pytest.approx(r.visibility.distance_m, rel=1e-9)
    _assert_safe(r, r_acc=0.0)


@pytest.mark.parametrize("seed", [0, 3, 7, 11, 19, 26])
def test_seeded_maps_eepp_beats_the_paper_and_the_visibility_path(seed):
    om = to_obstacle_map(random_map(seed))
    r = plan_routes(om, om.takeoff, om.landing, PROFILE)
    _assert_safe(r)
    eepp = _mission_wh(r, r.eepp)
    assert eepp <= _mission_wh(r, r.paper["paper_eepp"])
    assert eepp <= _mission_wh(r, r.paper["paper_eepp_smoothed"])
    assert eepp <= _mission_wh(r, r.spp)
    # the plain visibility path is not always safe to fly (its corners cut into the
    # buffer); where it is cheapest the safe EEPP may cost at most a fraction more
    assert eepp <= _mission_wh(r, r.visibility) * 1.005
    assert r.lower_bound_mission_j / 3600.0 <= eepp
    assert 0.0 <= r.gap_pct < 25.0


def test_demo_map_default_and_paper_methods():
    m = load_map("demo")
    r = plan_routes(m, m.takeoff, m.landing, PROFILE)
    paper = plan_routes(m, m.takeoff, m.landing, PROFILE, method="paper")
    # the paper's routes are exactly those of --method paper
    np.testing.assert_array_equal(r.paper["paper_eepp"].xy, paper.eepp.xy)
    np.testing.assert_array_equal(r.paper["paper_spp"].xy, paper.spp.xy)
    assert r.paper["paper_eepp_smoothed"].energy_j == pytest.approx(paper.eepp_smoothed.energy_j)
    assert r.eepp.energy_j < paper.eepp_smoothed.energy_j < paper.eepp.energy_j
    assert r.eepp.energy_j < r.visibility.energy_j
    _assert_safe(r)
    assert paper.lower_bound_mission_j is None and paper.gap_pct is None
    assert r.method == "optimal" and paper.method == "paper"


def test_lower_bound_of_a_straight_flight_is_below_and_close_to_it():
    model = make_model("physics", PROFILE)
    for length in (5.0, 30.0, 80.0, 400.0):
        _, e = model.route_cost(np.array([[0.0, 0.0], [length, 0.0]]))
        bound = lower_bound_route_j(model, length)
        assert bound <= e
        assert bound >= 0.97 * e  # nothing slower than the ramps and the cruise to drop
    assert lower_bound_route_j(make_model("paper", PROFILE), 100.0) is None


def test_lower_bound_holds_for_random_polylines():
    model = make_model("physics", PROFILE)
    rng = np.random.default_rng(4)
    for _ in range(40):
        xy = np.cumsum(rng.uniform(-40, 40, (int(rng.integers(2, 8)), 2)), axis=0)
        length = float(np.hypot(*np.diff(xy, axis=0).T).sum())
        assert lower_bound_route_j(model, length) <= model.route_cost(xy)[1]


def test_the_check_catches_a_corner_cut_into_the_buffer_and_a_boundary_exit():
    m, frame = local_map(box(0, 0, 100, 100), [box(40, 40, 20, 20)])
    r = plan_routes(m, latlon(frame, 6, 6), latlon(frame, 94, 94), PROFILE, safety_radius_m=5.0)
    # a 30 degree bend round the obstacle's corner (40, 60), both legs tangent to its 5 m
    # buffer: the legs keep 5 m, the corner cut inside the 2 m acceptance radius does not
    x0, _, _, y1 = r.free.raw[0].bounds  # the local frame is centred on the takeoff
    corner = np.array([[-13.66, -13.66], [-3.66, 3.66], [13.66, 13.66]]) + (x0, y1)
    assert LineString(corner).distance(r.free.raw[0]) >= 5.0 - 1e-3
    assert any("obstacle" in v for v in route_violations(corner, r.free, PROFILE.flight))
    # stopping at the waypoint cuts nothing
    assert route_violations(corner, r.free, PROFILE.with_flight(corner_speed_rule="stop").flight) == []
    outside = np.array([[0.0, 0.0], [0.0, 93.5], [44.0, 96.0]])
    assert "leaves the map boundary" in route_violations(outside, r.free, PROFILE.flight)


def test_non_convex_boundary_corner_is_not_cut():
    boundary = [(0, 0), (100, 0), (100, 40), (40, 40), (40, 100), (0, 100)]
    r = _plan([(60, 10, 10, 10)], boundary=boundary, start=(90, 20), goal=(20, 90))
    _assert_safe(r)


def test_endpoint_in_the_corner_allowance_is_one_clear_error():
    m, frame = local_map(box(0, 0, 100, 100), [box(40, 40, 20, 20)])
    # 5.2 m from the obstacle: outside its 5 m buffer, inside the 5 m + corner allowance
    with pytest.raises(PlanError, match="corners cut inside the acceptance radius"):
        plan_routes(m, latlon(frame, 34.8, 50), latlon(frame, 94, 94), PROFILE, safety_radius_m=5.0)
    r = plan_routes(m, latlon(frame, 34.8, 50), latlon(frame, 94, 94), PROFILE, safety_radius_m=5.0,
                    method="paper")
    assert r.eepp.energy_j > 0


def test_unknown_method_is_a_plan_error():
    m, frame = local_map(box(0, 0, 100, 100), [box(40, 40, 20, 20)])
    with pytest.raises(PlanError, match="unknown planning method 'fast'"):
        plan_routes(m, latlon(frame, 6, 6), latlon(frame, 94, 94), PROFILE, method="fast")
