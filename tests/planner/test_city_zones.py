"""The city's buffer zones made cluster by cluster (planner.freespace.merged_zones, the corner
space grown zone by zone) against GEOS's union and buffer of the whole map, and the corner
vertices' edge test by the boundary alone against GEOS's test of every vertex."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon

from planner import plan, visibility
from planner.freespace import CIRCUMSCRIBE, QUAD_SEGS, FreeSpace, merged_zones
from planner.visibility import corner_vertices, visibility_path
from tests.planner.helpers import box, local_map


def _zones(seed: int, n: int = 120) -> np.ndarray:
    """Rotated rectangles grown by 4 m, many meeting (in chains, some only at a point), and a
    courtyard building (a zone with a hole)."""
    rng = np.random.default_rng(seed)
    out = []
    for c, (w, h), a in zip(rng.uniform(0, 400, (n, 2)), rng.uniform(4, 30, (n, 2)), rng.uniform(0, np.pi, n),
                            strict=True):
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        out.append(Polygon(np.array([(-w, -h), (w, -h), (w, h), (-w, h)]) / 2 @ rot.T + c))
    out.append(Polygon(box(420, 420, 60, 60), [box(435, 435, 30, 30)]))
    zones = shapely.buffer(np.array(out, dtype=object), 4.0 * CIRCUMSCRIBE, quad_segs=QUAD_SEGS)
    # two squares that meet at one corner only: one cluster, two zones
    corner = np.array([Polygon(box(600, 0, 10, 10)), Polygon(box(610, 10, 10, 10))], dtype=object)
    return np.concatenate([zones, corner])


@pytest.mark.parametrize("seed", range(4))
def test_zones_united_cluster_by_cluster_are_the_union_of_all(seed):
    zones = _zones(seed)
    whole = shapely.get_parts(shapely.union_all(zones))
    clusters = merged_zones(zones)
    assert len(clusters) == len(whole) < len(zones) - 10  # many zones merged
    assert all(g.is_valid and g.geom_type == "Polygon" for g in clusters)
    united = shapely.multipolygons(np.array(clusters, dtype=object))
    assert united.symmetric_difference(shapely.multipolygons(whole)).area < 1e-9
    # the same zones vertex for vertex (each ring perhaps started elsewhere), to a picometre
    norm = sorted(shapely.get_coordinates(shapely.normalize(g)).round(6).tobytes() for g in clusters)
    assert norm == sorted(shapely.get_coordinates(shapely.normalize(g)).round(6).tobytes() for g in whole)
    # up to `whole_union_up_to` clusters: union_all's own zones, ring for ring
    kept = merged_zones(zones, whole_union_up_to=10**6)
    assert len(kept) == len(whole) and all(shapely.equals_exact(a, b, 0.0) for a, b in zip(kept, whole, strict=True))


def _city_space(seed: int, monkeypatch) -> tuple[FreeSpace, FreeSpace]:
    """A small map planned as a city is: the zones united cluster by cluster and grown zone
    by zone (no map this small would be: the roadmap's limit set to none), and the same map
    as GEOS makes it (union_all, the multipolygon's buffer in `grown`)."""
    rng = np.random.default_rng(seed)
    obstacles = [box(*xy, *wh) for xy, wh in zip(rng.uniform(10, 280, (70, 2)), rng.uniform(4, 16, (70, 2)),
                                                  strict=True)]
    obstacles.append([(280, 120), (310, 120), (310, 150), (280, 150)])  # reaching out of the boundary
    m, frame = local_map(box(0, 0, 300, 300), obstacles)
    whole = FreeSpace.from_map(m, frame, 4.0)
    monkeypatch.setattr(plan, "ROADMAP_MAX_PIECES", 0)
    return FreeSpace.from_map(m, frame, 4.0), whole


@pytest.mark.parametrize("seed", range(3))
def test_a_city_spaces_zones_grown_one_by_one_keep_the_margin_and_give_the_shortest_paths(seed, monkeypatch):
    margin = 0.52
    fs, whole = _city_space(seed, monkeypatch)
    assert len(fs.pieces) == len(whole.pieces) < len(fs.raw)
    assert fs.obstacles.symmetric_difference(whole.obstacles).area < 1e-9
    grown = fs.grown(margin)
    monkeypatch.undo()
    grown_whole = whole.grown(margin)
    assert len(grown.pieces) == len(grown_whole.pieces) < len(fs.pieces)  # zones grown into each other merged
    # GEOS's buffer of one zone and of the multipolygon differ by a few vertices a few
    # millimetres apart: both keep every edge the margin out of the plain zones
    assert grown.obstacles.symmetric_difference(grown_whole.obstacles).area < 1e-2
    inside = fs.obstacles.buffer(margin * (1 - 1e-9), quad_segs=64)
    assert grown.obstacles.covers(inside)
    start, goal = np.array([4.0, 4.0]), np.array([296.0, 296.0])
    for a, b in ((fs, whole), (grown, grown_whole)):
        la, lb = (float(np.hypot(*np.diff(visibility_path(s, start, goal), axis=0).T).sum()) for s in (a, b))
        assert la == pytest.approx(lb, rel=1e-9, abs=1e-6)


@pytest.mark.parametrize("seed", range(3))
def test_corner_vertices_of_the_zones_tested_by_the_boundary_alone_are_those_geos_keeps(seed, monkeypatch):
    """A zone's own vertex is in no zone shrunk by the touch tolerance (the zones are disjoint),
    so corner_vertices asks only the boundary about it: the vertices kept are those that
    `_on_edge` (GEOS where the compiled test is unsure) keeps of every convex vertex."""
    fs, _ = _city_space(seed, monkeypatch)
    for space in (fs, fs.grown(0.52)):
        rings, owner = shapely.get_rings(np.array([space.boundary, *space.pieces], dtype=object), return_index=True)
        inside = (owner > 0) & np.concatenate([[True], owner[1:] != owner[:-1]])
        xy, _, _, _ = visibility._convex_corners(rings, inside)
        expected = xy[visibility._on_edge(space, xy)]
        assert 0 < len(expected) < len(xy)  # the zone reaching out of the boundary loses some
        np.testing.assert_array_equal(corner_vertices(space).xy, expected)
