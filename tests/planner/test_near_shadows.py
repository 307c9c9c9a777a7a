"""planner.compiled._near_shadows finds the convex shadow pieces' extreme vertices by cross
products and their farthest vertex by squares (no atan2 or hypot a vertex): the same vertices
as the angles give, a farthest distance no shorter than the true one, and shadows that only
ever block lines crossing the piece (GEOS)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
import shapely

from planner import compiled, freespace

REACH_M = 60.0


def _pieces(rng: np.random.Generator, count: int) -> tuple[np.ndarray, ...]:
    """Random convex pieces as FreeSpace._shadow_pieces lays them out: buffered rectangles
    and points (round), some thin, padded to one vertex count, in order of their boxes' x."""
    polys = []
    for _ in range(count):
        cx, cy = rng.uniform(-80, 80, 2)
        w, h = rng.uniform(0.0, 30.0, 2) * (rng.uniform() < 0.8)
        core = shapely.box(cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2) if w * h > 0 else shapely.Point(cx, cy)
        polys.append(shapely.buffer(core, rng.uniform(0.5, 6.0), quad_segs=freespace.QUAD_SEGS))
    rings = [np.asarray(p.exterior.coords)[:-1] for p in polys]
    width = max(len(r) for r in rings)
    verts = np.array([np.vstack([r, np.repeat(r[-1:], width - len(r), axis=0)]) for r in rings])
    centres = np.array([r.mean(axis=0) for r in rings])
    boxes = np.concatenate([verts.min(axis=1), verts.max(axis=1)], axis=1)
    mid = 0.5 * (boxes[:, 0] + boxes[:, 2])
    order = np.argsort(mid, kind="stable")
    half = float(np.max(boxes[:, 2] - boxes[:, 0])) / 2.0
    return mid[order], verts[order], centres[order], boxes[order], half, np.array(polys, dtype=object)[order]


def _shadows_at(points: np.ndarray, pieces: tuple[np.ndarray, ...]) -> Iterator[tuple[np.ndarray, int, np.ndarray]]:
    """(point, row count, rows) of `_near_shadows` at each of the points outside every piece."""
    xs, verts, centres, boxes, half, polys = pieces
    union = shapely.union_all(polys)
    for here in points:
        if shapely.intersects_xy(union, *here):
            continue
        out = np.empty((len(xs), 7))
        yield here, compiled._near_shadows(here[0], here[1], xs, verts, centres, boxes, half, REACH_M, out), out


@pytest.mark.parametrize("seed", range(4))
def test_extreme_vertices_are_those_of_the_angles(seed):
    rng = np.random.default_rng(seed)
    pieces = _pieces(rng, 40)
    _, verts, centres, boxes, _, _ = pieces
    rows = 0
    for here, m, out in _shadows_at(rng.uniform(-100, 100, (200, 2)), pieces):
        near = [p for p in range(len(boxes)) if boxes[p, 0] <= here[0] + REACH_M and boxes[p, 2] >= here[0] - REACH_M
                and boxes[p, 1] <= here[1] + REACH_M and boxes[p, 3] >= here[1] - REACH_M]
        assert m == len(near)
        for row, p in enumerate(near):
            v, c = verts[p] - here, centres[p] - here
            angle = np.arctan2(c[0] * v[:, 1] - c[1] * v[:, 0], c @ v.T)
            lo, hi = out[row, 0:2], out[row, 2:4]
            # the vertex the row names has the least (most) angle, to rounding
            assert np.arctan2(c[0] * lo[1] - c[1] * lo[0], c @ lo) <= angle.min() + 1e-12
            assert np.arctan2(c[0] * hi[1] - c[1] * hi[0], c @ hi) >= angle.max() - 1e-12
            assert out[row, 4] >= np.hypot(v[:, 0], v[:, 1]).max()
            rows += 1
    assert rows > 200


@pytest.mark.parametrize("seed", range(4))
def test_near_shadows_block_only_lines_that_cross(seed):
    rng = np.random.default_rng(100 + seed)
    pieces = _pieces(rng, 40)
    union = shapely.union_all(pieces[-1])
    blocked = 0
    for here, m, out in _shadows_at(rng.uniform(-100, 100, (60, 2)), pieces):
        targets = here + rng.uniform(-150, 150, (200, 2))
        lines = shapely.linestrings(np.stack([np.repeat(here[None], len(targets), 0), targets], axis=1))
        crosses = shapely.intersects(union, lines)
        shadow = np.array([compiled._shadow_hit(dx, dy, float(np.hypot(dx, dy)), out, m, freespace.SHADOW_MARGIN, -1)
                           >= 0 for dx, dy in targets - here])
        assert not np.any(shadow & ~crosses)
        blocked += int(shadow.sum())
    assert blocked > 100
