"""Shortest path on the visibility graph of the buffered map: the lower bound of distance.

Any collision-free route is at least as long as the Euclidean shortest path through the
free space, which runs straight between vertices of the buffered obstacles (and of a
non-convex boundary), and only along lines tangent to the obstacles at both ends (the
reduced visibility graph). The graph is never built: A* (straight-line heuristic) finds
a vertex's neighbours when it expands it, among the vertices where an obstacle is
convex (`corner_vertices`), in the cells of a grid the path can still reach within the
bound, on the side where the path wraps the vertex (taut), tangent at both ends and
improving on their best distance; those few are tested for collision. The search runs
compiled (planner.compiled.visibility_search): a sight line through the shadow of a convex
buffer near the vertex, or of a polygon that blocked one of the same expansion's lines, is
blocked without the clearance test, a cell of the grid wholly in such a shadow is not
looked at, and the lines the compiled test cannot answer within MARGIN_M are asked of GEOS
before the search goes on. `_search_with_geos`, the same search in numpy with every line
asked of `FreeSpace.fan_ok`, is what it is tested against, and both against a plain
visibility graph of every vertex and every pair (tests/planner/test_visibility.py): the
same routes.

What it costs on a city: A* expands every vertex p with g(p) + |p goal| below the
shortest length, and on a street grid that is a large share of the map. Across the
bench's district of 10,000 footprints the exact search of the plain buffers expands
38,700 of the 93,000 corner vertices in its ellipse and that of the corner space 72,000 of
143,000; an expansion costs 60-100 us (the cells of its wedge, 400-800 candidates left
after the shadows, two or three clearance tests). Only a better heuristic than the straight
line (one that knows the streets) would expand fewer.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np
import shapely
from numpy.typing import ArrayLike

from planner import freespace
from planner.compiled import MARGIN_M, visibility_search
from planner.errors import PlanError
from planner.freespace import TOUCH_M, FreeSpace

# Searches limited to the ellipse |start p| + |p goal| <= (1 + slack) |start goal|, the
# slack growing by this factor after each search that finds nothing, from FIRST_SLACK.
FIRST_SLACK = 0.02
SLACK_GROWTH = 4.0
# Corner vertices per cell of the search's grid.
CELL_NODES = 8
GRID_MIN_NODES = 1000
# From this many corner vertices, a search without a first guess first finds a path with A*'s
# heuristic weighted by QUICK_WEIGHT inside an ellipse QUICK_SLACK longer than the straight
# line, and bounds the exact search by its length (`_quick_length`). 10,000-footprint city:
# weight 1.5 finds 6.3 % more than the shortest in 0.09 s and the exact search then takes
# 3.3 s; 1.25, 0.75 % more in 0.11 s, then 2.6 s; 1.1, 0.43 % in 0.25 s, then 2.4 s.
QUICK_FROM_NODES = 5000
QUICK_WEIGHT = 1.25
QUICK_SLACK = 0.5


def visibility_path(fs: FreeSpace, start_xy: ArrayLike, goal_xy: ArrayLike, upper_bound_m: float | None = None,
                    first_bound_m: float | None = None) -> np.ndarray:
    """Euclidean shortest collision-free path start -> goal (vertices, (N, 2)).

    `upper_bound_m`, the length of any known collision-free path (e.g. SPP's), limits the
    search to the ellipse of points p with |start p| + |p goal| <= bound. Before that, the
    search runs in narrower ellipses (2 %, 8 %, 32 %, ... longer than the straight line):
    the shortest path found inside one is the shortest of all whenever it is no longer
    than that ellipse's bound (every vertex of a shorter path lies inside), and on a map of
    thousands of obstacles the narrow search tests a small fraction of them. On such a map
    the search is first bounded by the length of a path a weighted search finds quickly
    (`_quick_length`), which on a city is much less than the ellipse that holds a path.
    `first_bound_m`, a good guess of the length (e.g. of a similar map's shortest path), is
    tried first.
    """
    direct = float(np.hypot(*(np.asarray(goal_xy, float) - np.asarray(start_xy, float))))
    ceiling = math.inf if upper_bound_m is None else upper_bound_m
    slack = FIRST_SLACK
    if first_bound_m is not None and first_bound_m < ceiling:
        try:
            return _search(fs, start_xy, goal_xy, first_bound_m)
        except PlanError:
            slack = max(slack, first_bound_m / direct - 1.0) * SLACK_GROWTH if direct > 0 else slack
    if first_bound_m is None and len(corner_vertices(fs).xy) >= QUICK_FROM_NODES:
        # before the narrowest ellipse: on a city that holds no path, and its search costs a
        # fifth of the exact one (on 1000 random obstacles both are a few hundredths of a second)
        quick = _quick_length(fs, start_xy, goal_xy, min(ceiling, direct * (1.0 + QUICK_SLACK)))
        if quick is not None:
            return _search(fs, start_xy, goal_xy, min(ceiling, quick))
    while direct * (1.0 + slack) < ceiling:
        try:
            return _search(fs, start_xy, goal_xy, direct * (1.0 + slack))
        except PlanError:
            slack *= SLACK_GROWTH
            if slack > 4.0:
                break
    return _search(fs, start_xy, goal_xy, upper_bound_m)


def _quick_length(fs: FreeSpace, start_xy: ArrayLike, goal_xy: ArrayLike, bound_m: float) -> float | None:
    """Length of a collision-free path found quickly (None: none inside the bound's ellipse).

    On a map of many obstacles the narrow ellipses of `visibility_path` cost a search each
    that finds nothing, and the ellipse that does hold the path is often far wider than it.
    A* with its heuristic weighted (it heads for the goal and stops at the first path it
    completes, a little longer than the shortest) finds a path in a fraction of that time,
    and its length is a bound that the exact search then barely exceeds: one exact search,
    in an ellipse just wide enough.
    """
    try:
        xy = _search(fs, start_xy, goal_xy, bound_m, weight=QUICK_WEIGHT)
    except PlanError:
        return None
    return holding_bound_m(float(np.hypot(*np.diff(xy, axis=0).T).sum()))


def holding_bound_m(length_m: float) -> float:
    """A search bound a hair longer than a known path's length: the exact search must
    still hold that path, whatever the rounding."""
    return length_m * (1.0 + 1e-9) + 1e-6


def _search(fs: FreeSpace, start_xy: ArrayLike, goal_xy: ArrayLike, upper_bound_m: float | None,
            weight: float = 1.0) -> np.ndarray:
    """A* on the reduced visibility graph, inside the ellipse of `upper_bound_m`.

    Neighbours are found when a vertex is expanded: the vertices that would improve their
    best distance, are tangent at both ends and keep the path taut, all tested for
    collision in one vectorised call. The vertices are kept in cells of a grid, and only
    cells that the path may continue into (inside the ellipse the bound leaves, on the
    side the path wraps the vertex) are looked at.
    """
    corners = corner_vertices(fs)
    ends = np.asarray([start_xy, goal_xy], dtype=float)
    nodes = np.concatenate([ends, corners.xy])
    # start and goal have no neighbours: their own position makes every line "tangent"
    before = np.concatenate([ends, corners.before])
    after = np.concatenate([ends, corners.after])
    to_goal = np.hypot(*(nodes - nodes[1]).T)
    bound = math.inf if upper_bound_m is None else upper_bound_m * (1 + 1e-9) + 1e-6
    if upper_bound_m is not None:
        inside = np.hypot(*(nodes - nodes[0]).T) + to_goal <= bound
        inside[:2] = True
        nodes, to_goal, before, after = nodes[inside], to_goal[inside], before[inside], after[inside]
    grid = _Grid(nodes)
    order = np.concatenate([[0, 1], 2 + grid.order])
    nodes, to_goal, before, after = nodes[order], to_goal[order], before[order], after[order]
    rel_before, rel_after = before - nodes, after - nodes
    path, found = _compiled_search(fs, grid, nodes, to_goal, rel_before, rel_after, bound, weight)
    if found == 0:
        raise PlanError("no route: the goal cannot be reached in the free space")
    return nodes[path]


def _search_with_geos(fs: FreeSpace, grid: _Grid, nodes: np.ndarray, to_goal: np.ndarray, rel_before: np.ndarray,
                      rel_after: np.ndarray, bound: float, weight: float) -> tuple[np.ndarray, int]:
    """`_compiled_search` written with numpy, every sight line asked of `FreeSpace.fan_ok`:
    the reference the compiled search is tested against (tests/planner/test_visibility.py)."""
    best = np.full(len(nodes), math.inf)
    best[0] = 0.0
    prev = np.full(len(nodes), -1)
    closed = np.zeros(len(nodes), dtype=bool)
    heap: list[tuple[float, float, int]] = [(float(to_goal[0]), 0.0, 0)]
    while heap:
        _, gj, j = heapq.heappop(heap)
        if closed[j] or gj > best[j]:
            continue
        closed[j] = True
        if j == 1:
            break
        here = nodes[j]
        if j >= 2:
            arrival, a, b = here - nodes[prev[j]], rel_before[j], rel_after[j]
            wrap = 1.0 if float(_cross(arrival, a + b)) >= 0 else -1.0
            cand = grid.candidates(here, bound - gj, wrap * a, wrap * b)
        else:
            cand = grid.candidates(here, bound - gj, None, None)
        cand = cand[~closed[cand]]
        d = nodes[cand] - here
        if j >= 2:
            turn = _tangent(d, a, b) & _taut(arrival, d, a, b)
            cand, d = cand[turn], d[turn]
        gk = gj + np.hypot(d[:, 0], d[:, 1])
        keep = (gk + to_goal[cand] <= bound) & (gk < best[cand])
        keep[keep] = _tangent(d[keep], rel_before[cand[keep]], rel_after[cand[keep]])
        cand, gk = cand[keep], gk[keep]
        if len(cand) == 0:
            continue
        ok = fs.fan_ok(here, nodes[cand])
        cand, gk = cand[ok], gk[ok]
        best[cand] = gk
        prev[cand] = j
        for k, g in zip(cand.tolist(), gk.tolist(), strict=True):
            heapq.heappush(heap, (g + weight * float(to_goal[k]), g, k))
    if not closed[1]:
        return np.zeros(0, dtype=np.int64), 0
    walk = [1]
    while walk[-1] != 0:
        walk.append(int(prev[walk[-1]]))
    return np.array(walk[::-1], dtype=np.int64), 1


def _compiled_search(fs: FreeSpace, grid: _Grid, nodes: np.ndarray, to_goal: np.ndarray, rel_before: np.ndarray,
                     rel_after: np.ndarray, bound: float, weight: float) -> tuple[np.ndarray, int]:
    """planner.compiled.visibility_search on this search's arrays: (path as node indices,
    1 found / 0 no path). The sight lines it cannot answer within MARGIN_M are asked of GEOS
    here, and the search goes on where it stopped."""
    if grid.everything is not None:
        empty = np.zeros(0, dtype=np.int64)
        cells = (empty, empty, empty, empty, empty, np.zeros((0, 2)), np.zeros(0), np.zeros(6))
    else:
        geometry = np.array([grid.radius, grid.size, grid.lo[0], grid.goal[0], grid.goal[1], grid.lo[1]], dtype=float)
        cells = (np.arange(len(grid.start)), grid.start, grid.stop, grid.column_first, grid.row, grid.centre,
                 grid.to_goal, geometry)
    clearance = fs._clearance().arrays()
    n = len(nodes)
    best = np.full(n, math.inf)
    best[0] = 0.0
    prev = np.full(n, -1, dtype=np.int64)
    closed = np.zeros(n, dtype=bool)
    # room for one expansion's pushes; made longer when the search asks (every search but the smallest)
    heap_f, heap_g, heap_k = np.empty(n + 16), np.empty(n + 16), np.empty(n + 16, dtype=np.int64)
    heap_f[0], heap_g[0], heap_k[0] = to_goal[0], 0.0, 0
    state = np.array([1, 0, 0], dtype=np.int64)  # heap size, pending sight lines, their node
    pending, pending_g, answers = np.empty(n, dtype=np.int64), np.empty(n), np.zeros(n, dtype=np.int8)
    shadows = _shadow_arrays(fs)
    exterior_end = _exterior_ends(fs)
    while True:
        path, found = visibility_search(nodes, to_goal, rel_before, rel_after, bound, weight, *cells, *clearance,
                                        TOUCH_M, MARGIN_M, *shadows, exterior_end, best, prev, closed, heap_f, heap_g, heap_k,
                                        pending, pending_g, answers, state)
        if found == 2:
            count, here = int(state[1]), nodes[state[2]]
            answers[:count] = fs._geos_segments_ok(here, nodes[pending[:count]])
        elif found == 3:
            more = len(heap_f)
            heap_f, heap_g = np.concatenate([heap_f, np.empty(more)]), np.concatenate([heap_g, np.empty(more)])
            heap_k = np.concatenate([heap_k, np.empty(more, dtype=np.int64)])
        else:
            return path, found


def _exterior_ends(fs: FreeSpace) -> np.ndarray:
    """For each polygon of the compiled clearance index (FreeSpace._clearance: the parts of
    the shrunk buffers, in that order), where its exterior ring's edges end in the index's
    edge list (they come first, then its holes')."""
    if "_exterior_ends" not in fs.__dict__:
        first = fs._clearance().first_edge
        parts = shapely.get_parts(fs._inner) if fs._has_inner else np.zeros(0, dtype=object)
        count = shapely.get_num_coordinates(shapely.get_exterior_ring(parts)) - 1
        fs.__dict__["_exterior_ends"] = (first[:-1] + count).astype(np.int64)
    ends: np.ndarray = fs.__dict__["_exterior_ends"]
    return ends


def _shadow_arrays(fs: FreeSpace) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """FreeSpace._shadow_pieces as planner.compiled.visibility_search takes them (the last,
    its geometry: largest half width, reach, margin, and 1 where shadows are used: on maps of
    SHADOW_FROM_PIECES buffer zones or more)."""
    pieces = fs._shadow_pieces() if len(fs.pieces) >= freespace.SHADOW_FROM_PIECES else None
    if pieces is None:
        return np.zeros(0), np.zeros((0, 1, 2)), np.zeros((0, 2)), np.zeros((0, 4)), np.zeros(4)
    xs, verts, centres, (boxes, half) = pieces
    geometry = np.array([half, freespace.SHADOW_REACH_M, freespace.SHADOW_MARGIN, 1.0])
    return xs, verts, centres, boxes, geometry


class _Grid:
    """The corner vertices (nodes 2.. of a search; 0 and 1 are start and goal) in square
    cells, about CELL_NODES to a cell, each cell's nodes stored contiguously."""

    def __init__(self, nodes: np.ndarray) -> None:
        pts = nodes[2:]
        # a few hundred vertices are looked at faster all at once than cell by cell
        self.everything = np.arange(1, len(nodes)) if len(pts) < max(GRID_MIN_NODES, 1) else None
        if self.everything is not None:
            self.order = np.arange(len(pts))
            return
        lo = pts.min(axis=0)
        extent = np.maximum(pts.max(axis=0) - lo, 1e-6)
        size = math.sqrt(extent[0] * extent[1] * CELL_NODES / len(pts))
        size = max(size, float(extent.max()) / (4.0 * len(pts)), 1e-3)  # a thin strip: not a million cells
        shape = np.floor(extent / size).astype(int) + 1
        ij = np.minimum(np.floor((pts - lo) / size).astype(int), shape - 1)
        cell = ij[:, 0] * shape[1] + ij[:, 1]
        self.order = np.argsort(cell, kind="stable")
        # node index (in the reordered search arrays, which start with start and goal)
        self.first = 2 + np.searchsorted(cell[self.order], np.arange(shape[0] * shape[1] + 1))
        ci, cj = np.divmod(np.arange(shape[0] * shape[1]), shape[1])
        self.centre = lo + (np.column_stack([ci, cj]) + 0.5) * size
        self.radius = size * math.sqrt(0.5)
        self.to_goal = np.maximum(np.hypot(*(self.centre - nodes[1]).T) - self.radius, 0.0)
        occupied = self.first[1:] > self.first[:-1]
        self.centre, self.to_goal = self.centre[occupied], self.to_goal[occupied]
        self.start, self.stop = self.first[:-1][occupied], self.first[1:][occupied]
        # the occupied cells are in order of their column i: a band of columns is a slice
        self.column, self.lo, self.size, self.goal = ci[occupied], lo, size, nodes[1]
        self.row = cj[occupied]
        self.column_first = np.searchsorted(self.column, np.arange(shape[0] + 1)).astype(np.int64)

    def candidates(self, here: np.ndarray, budget: float, a: np.ndarray | None, b: np.ndarray | None) -> np.ndarray:
        """Nodes (and the goal, 1) of every cell that may hold a point p with
        |here p| + |p goal| <= budget and, given a and b, cross(p - here, a) >= 0 and
        cross(p - here, b) >= 0 (the side a taut path leaves a vertex on)."""
        if self.everything is not None:
            return self.everything
        cells = self._band(here, budget)
        rel = self.centre[cells] - here
        near = np.maximum(np.hypot(rel[:, 0], rel[:, 1]) - self.radius, 0.0) + self.to_goal[cells] <= budget
        if a is not None and b is not None:
            for v in (a, b):
                near &= _cross(rel, v) >= -self.radius * float(np.hypot(*v)) * (1 + 1e-9) - 1e-9
        starts, stops = self.start[cells][near], self.stop[cells][near]
        counts = stops - starts
        total = int(counts.sum())
        idx = np.repeat(starts - np.cumsum(counts) + counts, counts) + np.arange(total)
        return np.concatenate([[1], idx])

    def _band(self, here: np.ndarray, budget: float) -> slice:
        """The occupied cells in the columns a cell passing `candidates`' distance test can be
        in: its centre c has |c here| + |c goal| <= budget + 2 radius (each distance is at most
        a radius more than the cell's own), inside the ellipse of foci here and goal, whose
        x extent is its centre -+ sqrt(a^2 - (dy / 2)^2) (a the half sum, dy the foci's y
        gap). The cells left out fail that test: the answer is the same, the work smaller on
        a large map."""
        if not math.isfinite(budget):
            return slice(None)
        a = 0.5 * budget + self.radius
        mid_x = 0.5 * (float(here[0]) + float(self.goal[0]))
        dy = float(here[1]) - float(self.goal[1])
        half = math.sqrt(max(a * a - 0.25 * dy * dy, 0.0)) + self.size  # a cell of slack for rounding
        first = math.floor((mid_x - half - float(self.lo[0])) / self.size)
        last = math.floor((mid_x + half - float(self.lo[0])) / self.size)
        return slice(int(np.searchsorted(self.column, first, "left")),
                     int(np.searchsorted(self.column, last, "right")))


def _taut(d_in: np.ndarray, d_out: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Does a path arriving along d_in and leaving along each d_out wrap round the vertex
    (whose ring neighbours are at a and b, relative) on the side of its polygon?

    A path that bends away from the obstacle at a vertex can be shortened next to it, so
    it is never a shortest path: those successors are skipped.
    """
    side_in = _cross(d_in, a) + _cross(d_in, b)
    side_out = _cross(d_out, a) + _cross(d_out, b)
    scale = np.hypot(*d_in) * np.hypot(d_out[:, 0], d_out[:, 1]) * (np.hypot(*a) + np.hypot(*b)) ** 2
    return side_in * side_out >= -1e-9 * scale


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def _tangent(d: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Does a line along d touch a vertex whose ring neighbours are at a and b (relative)
    without cutting into its polygon? (Both neighbours on one side: a bitangent end.)

    A shortest path only bends at vertices where it wraps around an obstacle, so every
    other visibility edge can be skipped (the reduced visibility graph).
    """
    ca = d[..., 0] * a[..., 1] - d[..., 1] * a[..., 0]
    cb = d[..., 0] * b[..., 1] - d[..., 1] * b[..., 0]
    return ca * cb >= -1e-9 * (np.abs(ca) + np.abs(cb) + 1e-12)


@dataclass(frozen=True)
class Corners:
    """The vertices a shortest path can bend at, with their ring neighbours."""

    xy: np.ndarray  # (M, 2)
    before: np.ndarray  # (M, 2) the previous vertex of each one's ring
    after: np.ndarray  # (M, 2) the next one


def corner_vertices(fs: FreeSpace) -> Corners:
    """Vertices of the buffers and the boundary where the obstacle side is convex (a
    shortest path only bends round an obstacle's convex corner: at any other vertex it can
    be pulled straight) and which lie on the free space's edge. Computed once per FreeSpace.
    """
    cached = fs.__dict__.get("_corners")
    if cached is not None:
        return cached
    # the rings (each polygon's exterior, then its holes), and whether the obstacle is inside
    # each one: a zone's exterior (polygon 1.., the boundary is 0)
    rings, owner = shapely.get_rings(np.array([fs.boundary, *fs.pieces], dtype=object), return_index=True)
    inside = (owner > 0) & np.concatenate([[True], owner[1:] != owner[:-1]])
    xy, before, after, ring = _convex_corners(rings, inside)
    # A zone's own vertex lies on that zone's edge, and the zones' interiors are disjoint (the
    # parts of a union or of a buffer): it is in no zone shrunk by TOUCH_M, so only the
    # boundary decides (the compiled test of a point deep inside a large zone crosses all of
    # its edges: most of this function's time on a city).
    zone = owner[ring] > 0
    keep = np.empty(len(xy), dtype=bool)
    keep[zone] = shapely.contains_xy(fs._outer, xy[zone, 0], xy[zone, 1])
    keep[~zone] = _on_edge(fs, xy[~zone])
    corners = Corners(xy[keep], before[keep], after[keep])
    fs.__dict__["_corners"] = corners
    return corners


def _convex_corners(rings: np.ndarray, obstacle_inside: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(vertices, previous, next, ring index) of every ring in turn, only where the obstacle's angle is at
    most 180 degrees (straight vertices are kept: a path may run along them). All rings in
    one set of numpy calls (a city has thousands)."""
    coords, ring = shapely.get_coordinates(rings, return_index=True)
    count = np.bincount(ring, minlength=len(rings))
    first = np.concatenate([[0], np.cumsum(count)[:-1]])
    pos = np.arange(len(coords)) - first[ring]
    is_open = pos < count[ring] - 1  # each ring without its closing point
    v, ring, pos = coords[is_open], ring[is_open], pos[is_open]
    n = count - 1
    start = np.concatenate([[0], np.cumsum(n)[:-1]])
    at = np.arange(len(v))
    before = v[np.where(pos == 0, start[ring] + n[ring] - 1, at - 1)]
    after = v[np.where(pos == n[ring] - 1, start[ring], at + 1)]
    e_in, e_out = v - before, after - v
    area = _cross(v, after)
    orientation = np.sign(np.add.reduceat(area, start))  # +1: counter-clockwise ring
    side = np.where(obstacle_inside, 1.0, -1.0)
    turn = _cross(e_in, e_out) * orientation[ring]  # > 0: the ring's own polygon is convex here
    turn = np.where(side[ring] > 0, turn, -turn)
    scale = np.hypot(e_in[:, 0], e_in[:, 1]) * np.hypot(e_out[:, 0], e_out[:, 1])
    keep = turn >= -1e-9 * scale
    return v[keep], before[keep], after[keep], ring[keep]


def _on_edge(fs: FreeSpace, xy: np.ndarray) -> np.ndarray:
    """Vertices on a buffer's or the boundary's edge count as free (paths touch them): inside
    the boundary grown by TOUCH_M and not inside a buffer shrunk by it (GEOS's contains).
    The compiled clearance test of each point as a segment of no length answers where it is
    sure (more than MARGIN_M from every ring: inside or outside by the even-odd rule); the
    others are asked of GEOS."""
    ends = np.repeat(xy[:, None, :], 2, axis=1)
    status = fs._clearance().status(ends, TOUCH_M)
    free = status == 1
    unsure = np.flatnonzero(status < 0)
    if len(unsure):
        p = xy[unsure]
        inside = shapely.contains_xy(fs._outer, p[:, 0], p[:, 1])
        if not fs._inner.is_empty:
            inside &= ~shapely.contains_xy(fs._inner, p[:, 0], p[:, 1])
        free[unsure] = inside
    return free
