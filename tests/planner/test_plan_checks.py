"""The cheaper forms of the plan's safety and endpoint checks give the answers of the plain
GEOS forms they replace: the final check of a route asked leg by leg and corner by corner
(not as one envelope), and one point's test without making the free space."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from planner.freespace import FreeSpace
from planner.optimal import flown_envelope, route_violations
from planner.profile import load_profile
from tests.planner.helpers import box, local_map

PROFILE = load_profile()


def _free_space(seed: int, radius: float = 4.0) -> FreeSpace:
    rng = np.random.default_rng(seed)
    obstacles = [box(*xy, *wh) for xy, wh in zip(rng.uniform(5, 180, (40, 2)), rng.uniform(2, 12, (40, 2)),
                                                  strict=True)]
    m, frame = local_map(box(0, 0, 200, 200), obstacles)
    return FreeSpace.from_map(m, frame, radius)


def _whole_envelope_obstacles(xy: np.ndarray, fs: FreeSpace) -> set[str]:
    """The obstacles the whole flown envelope comes within the safety radius of, asked of
    GEOS in one query (as the check did before it asked part by part)."""
    env = flown_envelope(xy, PROFILE.flight.acceptance_radius_m)
    near = shapely.STRtree(fs.raw).query(env, predicate="dwithin", distance=fs.safety_radius_m - 2e-3)
    return {fs.names[i] for i in near.tolist()}


def test_route_violations_names_the_obstacles_the_whole_envelope_comes_near():
    rng = np.random.default_rng(7)
    fs = _free_space(3)
    hits = 0
    for _ in range(60):
        xy = rng.uniform(2, 198, (int(rng.integers(2, 7)), 2))
        named = {v.split("'")[1] for v in route_violations(xy, fs, PROFILE.flight) if "obstacle" in v}
        expected = _whole_envelope_obstacles(xy, fs)
        assert named == expected
        hits += len(expected)
    assert hits > 60  # the routes do cross obstacles: the comparison is not of empty sets


def test_route_violations_reports_each_obstacle_once_with_its_gap():
    fs = _free_space(5)
    obstacle = fs.raw[0]
    c = np.asarray(obstacle.centroid.coords[0])
    # a zigzag through the obstacle: several legs and corners near the same one
    xy = c + np.array([[-30.0, -1.0], [0.0, 1.0], [-30.0, 3.0], [0.0, 5.0]])
    found = [v for v in route_violations(xy, fs, PROFILE.flight) if f"'{fs.names[0]}'" in v]
    assert found == [f"comes 0.00 m from obstacle '{fs.names[0]}' (safety radius {fs.safety_radius_m:g} m)"]


def test_point_free_is_points_free():
    fs = _free_space(11)
    rng = np.random.default_rng(2)
    # random points, and points on the buffers' and boundary's edges (where "free" is decided
    # by the boundary of the difference)
    edge = shapely.get_coordinates(shapely.get_exterior_ring(np.array([*fs.pieces, fs.boundary], dtype=object)))
    points = np.concatenate([rng.uniform(-10, 210, (400, 2)), edge[::3]])
    expected = fs.points_free(points)
    assert expected.any() and not expected.all()
    assert [fs.point_free(p) for p in points] == expected.tolist()


def test_buffer_zones_shrunk_one_by_one_are_the_zones_shrunk_together():
    from planner.freespace import TOUCH_M, _shrunk

    fs = _free_space(13, radius=6.0)  # large buffers: many merged zones with inner corners
    assert len(fs.pieces) < len(fs.raw)
    together = fs.obstacles.buffer(-TOUCH_M)
    one_by_one = _shrunk(fs.pieces, TOUCH_M)
    assert len(shapely.get_parts(one_by_one)) == len(shapely.get_parts(together))
    assert one_by_one.hausdorff_distance(together) < 1e-5
    assert together.symmetric_difference(one_by_one).area < 1e-6
    # a hair inside every zone, as the zones shrunk together are (round arcs drawn inside
    # the true offset, one by one with fewer vertices: a few micrometres less than TOUCH_M
    # deep at the inner corners)
    for piece in fs.pieces:
        gaps = [piece.exterior.distance(g.intersection(piece)) for g in (one_by_one, together)]
        assert gaps[0] == pytest.approx(gaps[1], abs=1e-5) and min(gaps) > 0.99 * TOUCH_M
