"""Shortest path on the visibility graph of the buffered map: the lower bound of distance.

Any collision-free route is at least as long as the Euclidean shortest path through the
free space, which runs straight between vertices of the buffered obstacles (and of a
non-convex boundary), and only along lines tangent to the obstacles at both ends (the
reduced visibility graph). The graph is searched lazily with A* (straight-line
heuristic) and lazily: an edge is tested for collision only when it comes off the heap.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

from planner.errors import PlanError
from planner.freespace import FreeSpace

# Searches limited to the ellipse |start p| + |p goal| <= (1 + slack) |start goal|, the
# slack growing by this factor after each search that finds nothing, from FIRST_SLACK.
FIRST_SLACK = 0.02
SLACK_GROWTH = 4.0


def visibility_path(fs: FreeSpace, start_xy, goal_xy, upper_bound_m: float | None = None,
                    first_bound_m: float | None = None) -> np.ndarray:
    """Euclidean shortest collision-free path start -> goal (vertices, (N, 2)).

    `upper_bound_m`, the length of any known collision-free path (e.g. SPP's), limits the
    search to the ellipse of points p with |start p| + |p goal| <= bound. Before that, the
    search runs in narrower ellipses (2 %, 8 %, 32 %, ... longer than the straight line):
    the shortest path found inside one is the shortest of all whenever it is no longer
    than that ellipse's bound (every vertex of a shorter path lies inside), and on a map of
    thousands of obstacles the narrow search tests a small fraction of them. `first_bound_m`,
    a good guess of the length (e.g. of a similar map's shortest path), is tried first.
    """
    direct = float(np.hypot(*(np.asarray(goal_xy, float) - np.asarray(start_xy, float))))
    ceiling = math.inf if upper_bound_m is None else upper_bound_m
    slack = FIRST_SLACK
    if first_bound_m is not None and first_bound_m < ceiling:
        try:
            return _search(fs, start_xy, goal_xy, first_bound_m)
        except PlanError:
            slack = max(slack, first_bound_m / direct - 1.0) * SLACK_GROWTH if direct > 0 else slack
    while direct * (1.0 + slack) < ceiling:
        try:
            return _search(fs, start_xy, goal_xy, direct * (1.0 + slack))
        except PlanError:
            slack *= SLACK_GROWTH
            if slack > 4.0:
                break
    return _search(fs, start_xy, goal_xy, upper_bound_m)


def _search(fs: FreeSpace, start_xy, goal_xy, upper_bound_m: float | None) -> np.ndarray:
    """Lazy A* on the reduced visibility graph, inside the ellipse of `upper_bound_m`."""
    rings = [fs.boundary.exterior, *fs.boundary.interiors]
    for piece in fs.pieces:
        rings.extend([piece.exterior, *piece.interiors])
    loops = [np.asarray(r.coords)[:-1] for r in rings]
    verts = np.concatenate(loops)
    before = np.concatenate([np.roll(v, 1, axis=0) for v in loops])
    after = np.concatenate([np.roll(v, -1, axis=0) for v in loops])
    keep = _on_edge(fs, verts)
    ends = np.asarray([start_xy, goal_xy], dtype=float)
    nodes = np.concatenate([ends, verts[keep]])
    # start and goal have no neighbours: their own position makes every line "tangent"
    before = np.concatenate([ends, before[keep]])
    after = np.concatenate([ends, after[keep]])
    to_goal = np.hypot(*(nodes - nodes[1]).T)
    bound = math.inf if upper_bound_m is None else upper_bound_m * (1 + 1e-9) + 1e-6
    if upper_bound_m is not None:
        inside = np.hypot(*(nodes - nodes[0]).T) + to_goal <= bound
        inside[:2] = True
        nodes, to_goal, before, after = nodes[inside], to_goal[inside], before[inside], after[inside]
    # Lazy A*: an edge goes on the heap untested and is tested for collision only when it
    # comes off the heap; the first collision-free entry of a vertex fixes its distance.
    g: dict[int, float] = {}
    prev: dict[int, int] = {}
    closed = np.zeros(len(nodes), dtype=bool)
    heap: list[tuple[float, float, int, int]] = [(float(to_goal[0]), 0.0, 0, -1)]
    while heap:
        _, gj, j, i = heapq.heappop(heap)
        if closed[j]:
            continue
        if i >= 0 and not fs.segment_ok(nodes[i], nodes[j]):
            continue
        closed[j] = True
        g[j] = gj
        if i >= 0:
            prev[j] = i
        if j == 1:
            break
        cand = np.flatnonzero(~closed)
        step = np.hypot(*(nodes[cand] - nodes[j]).T)
        near = gj + step + to_goal[cand] <= bound
        cand, step = cand[near], step[near]
        d = nodes[cand] - nodes[j]
        tangent = _tangent(d, before[j] - nodes[j], after[j] - nodes[j])
        cand, step, d = cand[tangent], step[tangent], d[tangent]
        tangent = _tangent(d, before[cand] - nodes[cand], after[cand] - nodes[cand])
        for k, dk in zip(cand[tangent].tolist(), step[tangent].tolist(), strict=True):
            gk = gj + dk
            heapq.heappush(heap, (gk + float(to_goal[k]), gk, k, j))
    if 1 not in g:
        raise PlanError("no route: the goal cannot be reached in the free space")
    path = [1]
    while path[-1] != 0:
        path.append(prev[path[-1]])
    return nodes[path[::-1]]


def _tangent(d: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Does a line along d touch a vertex whose ring neighbours are at a and b (relative)
    without cutting into its polygon? (Both neighbours on one side: a bitangent end.)

    A shortest path only bends at vertices where it wraps around an obstacle, so every
    other visibility edge can be skipped (the reduced visibility graph).
    """
    ca = d[..., 0] * a[..., 1] - d[..., 1] * a[..., 0]
    cb = d[..., 0] * b[..., 1] - d[..., 1] * b[..., 0]
    return ca * cb >= -1e-9 * (np.abs(ca) + np.abs(cb) + 1e-12)


def _on_edge(fs: FreeSpace, xy: np.ndarray) -> np.ndarray:
    """Vertices on a buffer's or the boundary's edge count as free (paths touch them)."""
    import shapely

    inside_boundary = shapely.contains_xy(fs._outer, xy[:, 0], xy[:, 1])
    if fs._inner.is_empty:
        return inside_boundary
    return inside_boundary & ~shapely.contains_xy(fs._inner, xy[:, 0], xy[:, 1])
