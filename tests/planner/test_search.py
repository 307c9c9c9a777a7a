"""The searches: exact EEPP against the paper's enumeration, EEPP <= SPP, SPP >= visibility,
and every route segment inside the boundary and outside every buffer zone."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString

from planner.energy import make_model
from planner.errors import PlanError
from planner.plan import plan_routes
from planner.profile import load_profile
from planner.search import energy_optimal_path, enumerate_routes, join, shortest_path
from tests.planner.helpers import box, brute_force_visibility_length, latlon, local_map

PROFILE = load_profile()

boxes = st.lists(
    st.tuples(st.floats(22, 70), st.floats(22, 70), st.floats(6, 22), st.floats(6, 22)),
    min_size=1, max_size=4,
)


def _plan(obstacles, model="physics", rule=None, radius=3.0, v_min=0.0):
    profile = PROFILE if rule is None else PROFILE.with_flight(corner_speed_rule=rule, v_min_mps=v_min)
    m, frame = local_map(box(0, 0, 100, 100), [box(*b) for b in obstacles])
    try:
        return plan_routes(m, latlon(frame, 6, 6), latlon(frame, 94, 94), profile, model,
                           spacing_m=6.0, safety_radius_m=radius, method="paper")
    except PlanError:
        assume(False)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(boxes, st.sampled_from(["physics", "paper"]), st.sampled_from(["fillet", "stop"]), st.sampled_from([0.0, 1.0]))
def test_exact_eepp_equals_enumeration(obstacles, model, rule, v_min):
    # v_min = 1 m/s switches on the paper model's turn terms (B_c, t_c, b2)
    result = _plan(obstacles, model, rule, v_min=v_min)
    energy = result.model
    path, cost = energy_optimal_path(result.edges, energy)
    # The search's own sum is the finished route's evaluated energy (consistency).
    assert cost == pytest.approx(energy.route_cost(join(result.edges, path))[1], rel=1e-9)
    enum = enumerate_routes(result.roadmap, result.edges, energy, time_limit_s=3.0)
    assume(enum.complete)
    assert cost <= enum.best_energy_j * (1 + 1e-9)
    nodes = [result.edges.tail[d] for d in path] + [result.edges.head[path[-1]]]
    if len(set(nodes)) == len(nodes):  # a simple path: enumeration saw it too
        assert cost == pytest.approx(enum.best_energy_j, rel=1e-9)
    assert result.eepp.energy_j <= result.spp.energy_j * (1 + 1e-12)


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(boxes)
def test_routes_stay_clear_and_spp_is_at_least_visibility(obstacles):
    result = _plan(obstacles)
    fs = result.free
    buffers = fs.obstacles.buffer(-1e-3)
    area = fs.boundary.buffer(1e-3)
    for name, route in result.routes().items():
        line = LineString(route.xy)
        assert area.covers(line), name
        assert not line.intersects(buffers), name
    assert result.spp.distance_m >= result.visibility.distance_m - 1e-6
    assert result.eepp.distance_m >= result.spp.distance_m - 1e-6
    assert result.eepp.energy_j <= result.spp.energy_j * (1 + 1e-12)
    # each smoothed route is no longer than its raw roadmap route
    assert result.spp_smoothed.distance_m <= result.spp.distance_m + 1e-6
    # clearance from every raw obstacle is at least (almost) the safety radius
    for route in (result.spp, result.eepp):
        for raw in fs.raw:
            assert LineString(route.xy).distance(raw) >= fs.safety_radius_m - 2e-3


def test_demo_map_routes():
    from planner.maps import load_map

    m = load_map("demo")
    result = plan_routes(m, m.takeoff, m.landing, PROFILE, method="paper")
    assert 190 < result.visibility.distance_m <= result.spp.distance_m < 320
    assert result.eepp.energy_j <= result.spp.energy_j
    gps = result.eepp.gps
    assert gps[0, :2] == pytest.approx(m.takeoff, abs=1e-9)
    assert gps[-1, :2] == pytest.approx(m.landing, abs=1e-9)
    assert np.all(gps[:, 2] == PROFILE.flight.cruise_alt_m)
    for model in ("physics", "paper"):
        r = plan_routes(m, m.takeoff, m.landing, PROFILE, model, method="paper")
        spp_path, length = shortest_path(r.edges)
        assert length == pytest.approx(r.spp.distance_m)
        # networkx's own Dijkstra on the same roadmap agrees
        import networkx as nx

        from planner.roadmap import GOAL, START

        assert nx.dijkstra_path_length(r.roadmap.graph, START, GOAL, weight="length") == pytest.approx(length)
        assert r.eepp.energy_j <= r.spp.energy_j


def test_enumeration_is_bounded_by_its_time_limit():
    from planner.maps import load_map

    m = load_map("demo")
    r = plan_routes(m, m.takeoff, m.landing, PROFILE, spacing_m=1.0)
    enum = enumerate_routes(r.roadmap, r.edges, make_model("physics", PROFILE), time_limit_s=0.0)
    # cut after the first path (the demo's 3024 simple paths are priced in about 0.15 s, so
    # any positive limit here would be a timed test): cut, saying so, with the best found so
    # far (never better than the exact search). How long it takes: bench/planner.py
    assert not enum.complete
    assert enum.candidates >= 1 and enum.best is not None
    assert enum.best_energy_j >= r.eepp.energy_j * (1 - 1e-9)


@pytest.mark.parametrize(
    "start, goal, message",
    [
        ((50, 50), (94, 94), "inside obstacle 'box 0'"),
        ((6, 6), (50, 50), "goal .* inside obstacle"),
        ((-20, 6), (94, 94), "outside the map boundary"),
        ((6, 6), (150, 94), "goal .* outside the map boundary"),
        ((37, 50), (94, 94), "buffer zone"),
    ],
)
def test_bad_endpoints(start, goal, message):
    m, frame = local_map(box(0, 0, 100, 100), [box(40, 40, 20, 20)])
    with pytest.raises(PlanError, match=message):
        plan_routes(m, latlon(frame, *start), latlon(frame, *goal), PROFILE, safety_radius_m=5.0)


def test_no_route_possible():
    # a wall from one side of the boundary to the other
    m, frame = local_map(box(0, 0, 100, 100), [box(-5, 45, 110, 10)])
    with pytest.raises(PlanError, match="no route"):
        plan_routes(m, latlon(frame, 10, 10), latlon(frame, 90, 90), PROFILE, safety_radius_m=3.0)


def test_straight_line_when_nothing_is_in_the_way():
    m, frame = local_map(box(0, 0, 100, 100), [box(80, 5, 10, 10)])
    r = plan_routes(m, latlon(frame, 10, 50), latlon(frame, 90, 50), PROFILE, safety_radius_m=3.0)
    assert r.visibility.distance_m == pytest.approx(80.0, abs=0.01)
    assert r.eepp.distance_m == pytest.approx(80.0, abs=0.01)
    assert math.isclose(shapely.get_num_points(LineString(r.eepp.xy)), 2)


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(boxes)
def test_reduced_visibility_graph_finds_the_true_shortest_path(obstacles):
    from planner.visibility import visibility_path

    result = _plan(obstacles)
    start, goal = result.roadmap.start_xy, result.roadmap.goal_xy
    length = LineString(visibility_path(result.free, start, goal)).length
    assert length == pytest.approx(brute_force_visibility_length(result.free, start, goal), rel=1e-9)
    assert result.visibility.distance_m == pytest.approx(length, rel=1e-9)


def test_voronoi_from_delaunay_matches_scipy_voronoi():
    from scipy.spatial import Voronoi

    from planner.roadmap import voronoi_edges

    pts = np.random.default_rng(5).uniform(0, 100, (400, 2))
    vor = Voronoi(pts)
    ref = {tuple(sorted((tuple(np.round(vor.vertices[a], 6)), tuple(np.round(vor.vertices[b], 6)))))
           for a, b in vor.ridge_vertices if a >= 0 and b >= 0}
    centres, edges = voronoi_edges(pts)
    ours = {tuple(sorted((tuple(np.round(centres[a], 6)), tuple(np.round(centres[b], 6))))) for a, b in edges}
    assert ours == ref


def test_non_convex_boundary_visibility_bends_at_its_corner():
    # an L-shaped area: the only way from one arm to the other is round the inner corner
    boundary = [(0, 0), (100, 0), (100, 40), (40, 40), (40, 100), (0, 100)]
    m, frame = local_map(boundary, [box(60, 10, 10, 10)])
    start, goal = (90, 20), (20, 90)
    r = plan_routes(m, latlon(frame, *start), latlon(frame, *goal), PROFILE, safety_radius_m=3.0)
    corner = np.array([40.0, 40.0])
    expected = np.hypot(*(corner - start)) + np.hypot(*(corner - goal))
    assert r.visibility.distance_m == pytest.approx(expected, abs=0.01)
    area = r.free.boundary.buffer(1e-3)
    for route in r.routes().values():
        assert area.covers(LineString(route.xy))
    assert r.spp.distance_m >= r.visibility.distance_m
