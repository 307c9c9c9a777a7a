"""The fast visibility search (corner pruning, taut paths, cells, pieces) against a plain
construction: every vertex of every ring, every pair tested whole with shapely, Dijkstra."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon

from planner import compiled, freespace, visibility
from planner.freespace import CIRCUMSCRIBE, FreeSpace
from planner.geo import LocalFrame
from planner.visibility import corner_vertices, visibility_path
from tests.planner.helpers import ORIGIN, local_map

SIDE = 300.0


def _random_map(seed: int) -> tuple[FreeSpace, np.ndarray, np.ndarray]:
    """Rotated rectangles (overlapping ones merge into concave buffers), a courtyard
    building (a buffer with a hole) and, on odd seeds, an L-shaped boundary."""
    rng = np.random.default_rng(seed)
    obstacles = []
    for _ in range(14):
        c = rng.uniform(30, SIDE - 30, 2)
        w, h = rng.uniform(6, 30, 2)
        a = rng.uniform(0, np.pi)
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        corners = np.array([(-w, -h), (w, -h), (w, h), (-w, h)]) / 2 @ rot.T + c
        obstacles.append(corners.tolist())
    ring = Polygon([(0, 0), (50, 0), (50, 50), (0, 50)], [[(15, 15), (35, 15), (35, 35), (15, 35)]])
    courtyard = shapely.affinity.translate(ring, *rng.uniform(60, SIDE - 110, 2))
    if seed % 2:
        boundary = [(0, 0), (SIDE, 0), (SIDE, SIDE * 0.45), (SIDE * 0.55, SIDE * 0.45), (SIDE * 0.55, SIDE), (0, SIDE)]
        goal = np.array([SIDE - 8.0, 8.0])
    else:
        boundary = [(0, 0), (SIDE, 0), (SIDE, SIDE), (0, SIDE)]
        goal = np.array([SIDE - 8.0, SIDE - 8.0])
    m, frame = local_map(boundary, obstacles)
    # the courtyard keeps its hole: add it to the map as a polygon with an interior ring
    ll = shapely.transform(courtyard, lambda xy: frame.xy_to_latlon(xy)[:, ::-1])
    m.obstacles.append(ll)
    m.obstacle_names.append("courtyard")
    start = np.array([8.0, SIDE - 8.0]) if seed % 2 else np.array([8.0, 8.0])
    fs = FreeSpace.from_map(m, LocalFrame(*ORIGIN), 3.0)
    return fs, start, goal


def _plain_shortest_path(fs: FreeSpace, start: np.ndarray, goal: np.ndarray) -> tuple[float, np.ndarray]:
    """Every ring vertex, every pair, each segment tested whole (no pieces, no pruning)."""
    rings = [fs.boundary.exterior, *fs.boundary.interiors]
    for piece in fs.pieces:
        rings.extend([piece.exterior, *piece.interiors])
    pts = np.concatenate([[start, goal], *[np.asarray(r.coords)[:-1] for r in rings]])
    g = nx.Graph()
    for i in range(len(pts) - 1):
        others = np.arange(i + 1, len(pts))
        lines = shapely.linestrings(np.stack([np.repeat(pts[i][None], len(others), 0), pts[others]], axis=1))
        ok = shapely.covers(fs._outer, lines) & ~shapely.intersects(fs._inner, lines)
        for j in others[ok]:
            g.add_edge(i, int(j), weight=float(np.hypot(*(pts[j] - pts[i]))))
    length, path = nx.single_source_dijkstra(g, 0, 1)
    return length, pts[path]


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("large", ["", "cells", "cells+quick"])
def test_fast_search_gives_the_plain_visibility_graphs_route(seed, large, monkeypatch):
    if large:  # the cell grid and the shadows large maps use, here on a small one (a few vertices per cell)
        monkeypatch.setattr(visibility, "GRID_MIN_NODES", 0)
        monkeypatch.setattr(visibility, "CELL_NODES", 3)
        monkeypatch.setattr(freespace, "SHADOW_FROM_PIECES", 0)
        monkeypatch.setattr(freespace, "SHADOW_FROM_TARGETS", 0)
    if large == "cells+quick":  # and the exact search bounded by a weighted search's path
        monkeypatch.setattr(visibility, "QUICK_FROM_NODES", 0)
    fs, start, goal = _random_map(seed)
    assert any(len(p.interiors) for p in fs.pieces)  # the courtyard's hole is in the map
    for space in (fs, fs.grown(0.52)):
        length, path = _plain_shortest_path(space, start, goal)
        fast = visibility_path(space, start, goal)
        assert np.hypot(*np.diff(fast, axis=0).T).sum() == pytest.approx(length, rel=1e-9)
        assert fast.shape == path.shape and np.allclose(fast, path, atol=1e-9)
        # with a bound (the ellipse) and with a first guess shorter than the answer
        bounded = visibility_path(space, start, goal, upper_bound_m=length * 1.5, first_bound_m=length * 0.99)
        assert np.allclose(bounded, path, atol=1e-9)


def test_corner_pruning_drops_only_vertices_a_path_can_be_pulled_off():
    # an L-shaped obstacle: its one reflex vertex (3 m buffer, round joins) is dropped
    m, _ = local_map([(0, 0), (100, 0), (100, 100), (0, 100)],
                     [[(20, 20), (60, 20), (60, 30), (30, 30), (30, 60), (20, 60)]])
    fs = FreeSpace.from_map(m, LocalFrame(*ORIGIN), 3.0)
    kept = {tuple(np.round(p, 6)) for p in corner_vertices(fs).xy}
    ring = np.asarray(fs.pieces[0].exterior.coords)[:-1]
    dropped = [p for p in ring if tuple(np.round(p, 6)) not in kept]
    assert len(dropped) == 1 and np.allclose(dropped[0], 30.0 + 3.0 * CIRCUMSCRIBE)
    # the square boundary's corners are convex from inside: no path bends there
    assert not kept & {(0.0, 0.0), (100.0, 0.0), (100.0, 100.0), (0.0, 100.0)}


def test_long_segments_tested_in_pieces_agree_with_whole_segments():
    fs, _, _ = _random_map(3)
    rng = np.random.default_rng(0)
    a, b = rng.uniform(-10, SIDE + 10, (2, 3000, 2))
    lines = shapely.linestrings(np.stack([a, b], axis=1))
    whole = shapely.covers(fs._outer, lines) & ~shapely.intersects(fs._inner, lines)
    assert 0 < whole.sum() < len(whole)
    assert np.array_equal(fs.segments_ok(a, b), whole)


def test_the_quick_bound_is_a_real_path_no_shorter_than_the_shortest():
    fs, start, goal = _random_map(4)
    length, _ = _plain_shortest_path(fs, start, goal)
    quick = visibility._quick_length(fs, start, goal, 2.0 * length)
    assert quick is not None and length * (1 - 1e-12) <= quick <= 1.5 * length
    # a bound no path fits in: no quick path
    assert visibility._quick_length(fs, start, goal, 0.9 * float(np.hypot(*(goal - start)))) is None


@pytest.mark.parametrize("seed", range(4))
def test_sight_lines_blocked_by_a_shadow_are_blocked_and_the_fan_answers_as_whole_segments(seed, monkeypatch):
    """`FreeSpace.fan_ok` (shadows of the convex buffers near the fan's point, then GEOS on the
    rest) against every segment tested whole; a shadow never blocks a clear segment, and it
    does the work it is there for (most blocked lines never reach GEOS)."""
    monkeypatch.setattr(freespace, "SHADOW_FROM_PIECES", 0)
    monkeypatch.setattr(freespace, "SHADOW_FROM_TARGETS", 0)
    fs, start, goal = _random_map(seed)
    rng = np.random.default_rng(seed)
    for space in (fs, fs.grown(0.52)):
        corners = corner_vertices(space).xy
        shadowed = blocked = 0
        for here in [start, goal, *corners[rng.choice(len(corners), 40, replace=False)]]:
            targets = np.concatenate([corners, rng.uniform(0, SIDE, (100, 2))])
            lines = shapely.linestrings(np.stack([np.repeat(here[None], len(targets), 0), targets], axis=1))
            whole = shapely.covers(space._outer, lines) & ~shapely.intersects(space._inner, lines)
            shadow = space._shadowed(here, targets)
            assert not np.any(shadow & whole)
            assert np.array_equal(space.fan_ok(here, targets), whole)
            shadowed, blocked = shadowed + int(shadow.sum()), blocked + int((~whole).sum())
        assert shadowed > 0.5 * blocked


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("grid_from", [visibility.GRID_MIN_NODES, 1])  # 1: the grid of cells on a small map
def test_compiled_search_is_the_geos_search(seed, grid_from, monkeypatch):
    """The compiled A* (planner.compiled.visibility_search) finds the path the numpy search
    finds (every sight line asked of FreeSpace.fan_ok): the same vertices, to the bit."""
    fs, start, goal = _random_map(seed)
    monkeypatch.setattr(visibility, "GRID_MIN_NODES", grid_from)
    fast = visibility_path(fs, start, goal)
    bounded = visibility_path(fs, start, goal, first_bound_m=float(np.hypot(*(goal - start))) * 1.05)
    calls = []

    def with_geos(*args):
        calls.append(1)
        return visibility._search_with_geos(*args)

    monkeypatch.setattr(visibility, "_compiled_search", with_geos)
    np.testing.assert_array_equal(fast, visibility_path(fs, start, goal))
    np.testing.assert_array_equal(bounded, visibility_path(fs, start, goal,
                                                           first_bound_m=float(np.hypot(*(goal - start))) * 1.05))
    assert calls


@pytest.mark.parametrize("seed", [1])
def test_sight_lines_the_compiled_search_cannot_answer_are_asked_of_geos_and_the_search_goes_on(seed, monkeypatch):
    """With a margin of half a metre many sight lines are "unsure" to the compiled test: each
    expansion's unsure lines are answered by GEOS and the compiled search resumes where it
    stopped (its heap grown as it asks), finding the plain visibility graph's path."""
    monkeypatch.setattr(visibility, "GRID_MIN_NODES", 0)
    monkeypatch.setattr(visibility, "CELL_NODES", 3)
    monkeypatch.setattr(freespace, "SHADOW_FROM_PIECES", 0)
    monkeypatch.setattr(visibility, "MARGIN_M", 0.5)
    fs, start, goal = _random_map(seed)
    asked = []
    geos = FreeSpace._geos_segments_ok

    def counted(self, a, b):
        asked.append(len(np.atleast_2d(b)))
        return geos(self, a, b)

    monkeypatch.setattr(FreeSpace, "_geos_segments_ok", counted)
    for space in (fs, fs.grown(0.52)):
        length, path = _plain_shortest_path(space, start, goal)
        fast = visibility_path(space, start, goal)
        assert fast.shape == path.shape and np.allclose(fast, path, atol=1e-9)
    assert len(asked) > 10


@pytest.mark.parametrize("seed", range(2))
def test_a_blocking_polygons_shadow_only_blocks_lines_that_cross_it(seed):
    """planner.compiled._polygon_shadow (the shadow of a polygon that blocked a sight line,
    for the expansion's other lines) on the shrunk buffers of random maps, concave merged ones
    and the courtyard's ring among them: every line it blocks crosses the polygon (GEOS), and
    it blocks most of the long lines that do."""
    fs, _, _ = _random_map(seed)
    rng = np.random.default_rng(seed)
    index = fs._clearance()
    ends = visibility._exterior_ends(fs)
    parts = shapely.get_parts(fs._inner)
    out = np.empty((1, 5))
    blocked = crossing = 0
    for here in rng.uniform(0, SIDE, (30, 2)):
        if shapely.contains_xy(fs._inner, *here):
            continue
        targets = here + rng.uniform(-SIDE, SIDE, (100, 2))
        for p, part in enumerate(parts):
            if not compiled._polygon_shadow(here[0], here[1], index.edges, index.first_edge[p], ends[p], out, 0):
                continue
            lines = shapely.linestrings(np.stack([np.repeat(here[None], len(targets), 0), targets], axis=1))
            crosses = shapely.intersects(part, lines)
            far = np.hypot(*(targets - here).T) > out[0, 4]
            shadow = np.array([compiled._shadow_hit(dx, dy, float(np.hypot(dx, dy)), out, 1, freespace.SHADOW_MARGIN, -1) >= 0
                               for dx, dy in targets - here])
            assert not np.any(shadow & ~crosses)
            blocked, crossing = blocked + int(shadow.sum()), crossing + int((crosses & far).sum())
    assert blocked > 0.5 * crossing > 0


@pytest.mark.parametrize("seed", range(3))
def test_vertices_on_the_free_spaces_edge_are_those_geos_finds(seed):
    """`_on_edge` (the compiled clearance test of each point, GEOS where it is unsure) against
    GEOS alone, on ring vertices (1 mm off the shrunk buffers), random points and points a
    hair off the buffers' and the boundary's edges."""
    fs, _, _ = _random_map(seed)
    rng = np.random.default_rng(seed)
    for space in (fs, fs.grown(0.52)):
        rings = shapely.get_coordinates(shapely.get_exterior_ring(np.array([space.boundary, *space.pieces])))
        edges = np.concatenate([shapely.get_coordinates(space._inner), shapely.get_coordinates(space._outer)])
        near = edges + rng.normal(0.0, 1e-7, edges.shape)
        pts = np.concatenate([rings, rng.uniform(-5, SIDE + 5, (3000, 2)), edges, near])
        geos = shapely.contains_xy(space._outer, pts[:, 0], pts[:, 1]) & ~shapely.contains_xy(space._inner, pts[:, 0],
                                                                                                 pts[:, 1])
        assert 0 < geos.sum() < len(pts)
        np.testing.assert_array_equal(visibility._on_edge(space, pts), geos)
