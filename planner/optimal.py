"""The default planner: the cheapest safe route found in free space, and how close it is to
the best possible.

The paper's routes follow the Voronoi roadmap, midway between obstacles; a route a pilot
clicks round the obstacles is shorter, and with the speed profile a route with few, long,
gently turning legs is cheaper still. This module finds such routes:

1. Safety with cut corners (`route_violations`, `_Checker`). PX4 turns inside the
   acceptance radius (the fillet of `corner_speed_rule = "fillet"`), so the flown track
   cuts every corner by up to r_acc sin(turn / 2) towards the inside of the bend. A route
   is safe when its legs and the chord at each corner (between the points r_acc before
   and after the vertex; the cut lies in the triangle it closes) stay inside the boundary
   and at least the safety radius from every obstacle as drawn.
   A route that bends round a buffer polygon's vertex turns at most by that vertex's
   exterior angle, 30 degrees with round joins of 3 segments per quarter circle
   (planner.freespace), so in the buffers grown by r_acc sin(15 deg) more (and the
   boundary shrunk by as much: `corner_allowance_m`, `FreeSpace.grown`) every shortest
   path is safe.
2. SPP = the Euclidean shortest path through that grown free space (the visibility graph,
   planner.visibility): the true shortest route of that space.
3. EEPP: candidates (the shortest path, the paper's roadmap routes and their shortcuts,
   the plain visibility path), each simplified (a run of vertices wrapping an obstacle
   replaced by the single point where its first and last legs meet, where that is safe
   and cheaper) and the cheapest few locally
   optimised (`optimise`): a pattern search over waypoint positions and removals, moves
   kept only where every leg and corner chord stays clear, priced with the energy model's
   public `route_cost` (so the turns, stops and the speed profile count as they will be
   flown). The cheapest candidate under `route_cost` wins, so EEPP is never predicted to
   cost more than any candidate that keeps the buffer.
4. `lower_bound_route_j`: no route of at least the visibility length L, flown from rest to
   rest within v_max and a_max, can cost less than the integral over its length of the
   least energy per metre the power model allows at the highest speed it can have there
   (sqrt(2 a s) from the start, sqrt(2 a (L - s)) before the end, v_max between), with any
   acceleration within +-a_max. Flown PX4's way (`px4_bound_j`) the priced track is a curve
   inside the checked envelope that ends within r_acc of the goal, every phase costs at
   least the least power times its time, the speed keeps within PX4's braking law of the
   distance still to fly (shifted by 2 r_acc), and the first leg ramps or crawls. Climb
   and landing are the same for every route and are added by the caller.
"""

from __future__ import annotations

import math
from collections.abc import Generator
from typing import Any

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon

from planner.compiled import MARGIN_M, ClearanceIndex, optimise_route, simplify_route
from planner.energy import EnergyModel, PhysicsModel
from planner.freespace import QUAD_SEGS, FreeSpace
from planner.profile import FlightLimits
from planner.speed import _brake_b, brake_speed, is_px4, ramp_time_s

# The largest turn a shortest path makes at one vertex of a buffer polygon (round joins).
BUFFER_VERTEX_TURN_RAD = math.pi / (2 * QUAD_SEGS)
# Pattern search: first step (metres, scaled by the route's length), last step, sweeps.
FIRST_STEP_FRACTION = 0.02
LAST_STEP_M = 0.1
MAX_SWEEPS_PER_STEP = 4
# The 8 compass directions, then the 8 between them: with only 8 the search stalls where the
# cheapest way on runs between them (a vertex sliding along its leg until the leg is long
# enough for full speed; on 45 maps the median gap to the bound fell from 5.7 to 5.2 %).
_AXES = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)]
_BETWEEN = [(math.cos(t), math.sin(t)) for t in np.radians(22.5 + 45.0 * np.arange(8))]
DIRECTIONS = np.array(_AXES + _BETWEEN, dtype=float)
DIRECTIONS /= np.hypot(DIRECTIONS[:, 0], DIRECTIONS[:, 1])[:, None]
TOLERANCE_M = 2e-3
POLISH_TOP = 3
POLISH_OTHERS = 2  # of `best_route`'s other ways round, optimised besides the POLISH_TOP
SPLITS = (1, 3)  # points added inside each leg of the winner before a last optimisation
SPLIT_WITHIN = 0.02  # more than the splits have been seen to gain


def corner_allowance_m(flight: FlightLimits) -> float:
    """How far the flown track may cut inside a corner the shortest path makes at a buffer
    vertex (0 when the vehicle stops at every waypoint)."""
    if flight.corner_speed_rule == "stop":
        return 0.0
    return flight.acceptance_radius_m * math.sin(BUFFER_VERTEX_TURN_RAD / 2.0)


def polyline_length_m(xy: np.ndarray) -> float:
    return float(np.hypot(*np.diff(np.asarray(xy, dtype=float), axis=0).T).sum())


def corner_chords(xy: np.ndarray, r_acc: float) -> tuple[np.ndarray, np.ndarray]:
    """(a, b): at each interior vertex, the points r_acc before and after it (at most half
    of each leg): the chord a -> b bounds where the vehicle cuts the corner."""
    xy = np.asarray(xy, dtype=float)
    if len(xy) < 3 or r_acc <= 0:
        return np.zeros((0, 2)), np.zeros((0, 2))
    d = np.diff(xy, axis=0)
    length = np.hypot(d[:, 0], d[:, 1])
    unit = d / np.maximum(length, 1e-12)[:, None]
    r_in = np.minimum(r_acc, 0.5 * length[:-1])
    r_out = np.minimum(r_acc, 0.5 * length[1:])
    v = xy[1:-1]
    return v - unit[:-1] * r_in[:, None], v + unit[1:] * r_out[:, None]


def flown_envelope(xy: np.ndarray, r_acc: float) -> shapely.Geometry:
    """Everywhere the vehicle may be along the route: the legs and, at each corner, the
    triangle between the vertex and its chord (the fillet lies inside it)."""
    xy = np.asarray(xy, dtype=float)
    parts: list[shapely.Geometry] = [LineString(xy)]
    if r_acc <= 0:
        return parts[0]
    a, b = corner_chords(xy, r_acc)
    for p, v, q in zip(a, xy[1:-1], b, strict=True):
        tri = Polygon([p, v, q])
        parts.append(tri if tri.area > 1e-9 else LineString([p, q]))
    return shapely.union_all(parts)


def route_violations(xy: np.ndarray, free: FreeSpace, flight: FlightLimits) -> list[str]:
    """Where the flown route (corners cut within the acceptance radius) leaves the boundary
    or comes closer than the safety radius to an obstacle as drawn; empty when safe."""
    r_acc = 0.0 if flight.corner_speed_rule == "stop" else flight.acceptance_radius_m
    xy = np.asarray(xy, dtype=float)
    env = flown_envelope(xy, r_acc)
    out = []
    if len(xy) > 1 and np.array_equal(xy[0], xy[1]):
        # PX4's way prices a first leg of no length as no ramp at all (px4_bound_j, step 4 needs a first leg)
        out.append("repeats its first waypoint")
    if not free.boundary.buffer(TOLERANCE_M).covers(env):
        out.append("leaves the map boundary")
    if free.raw:
        # asked part by part (each leg, each corner's triangle): the envelope of the whole
        # route spans much of a city, so the tree hands the whole route's query most of the
        # obstacles; a part is within the distance of an obstacle exactly when some part is
        parts = shapely.get_parts(env)
        near = np.unique(free.raw_tree.query(parts, predicate="dwithin",
                                             distance=free.safety_radius_m - TOLERANCE_M)[1])
        for i in near.tolist():
            gap = env.distance(free.raw[i])
            out.append(f"comes {gap:.2f} m from obstacle '{free.names[i]}' "
                       f"(safety radius {free.safety_radius_m:g} m)")
    return out


class _Checker:
    """Is a change of a route safe? Every leg and every corner chord must stay inside the
    boundary and at least the safety radius from every obstacle as drawn (the true round
    buffer, not its polygon: the optimiser may use all the room there is)."""

    def __init__(self, user_fs: FreeSpace, r_acc: float) -> None:
        self.fs, self.r_acc = user_fs, r_acc
        self._area = user_fs.boundary.buffer(TOLERANCE_M)
        shapely.prepare(self._area)
        self._tree = shapely.STRtree(user_fs.raw) if user_fs.raw else None
        self._clear = max(user_fs.safety_radius_m - TOLERANCE_M, 0.0)
        # the compiled distances answer where they are sure; GEOS the rest (and a map
        # without a safety radius, where "clear" is "does not touch")
        self._compiled = ClearanceIndex(user_fs.raw, user_fs.boundary, self._clear) if self._clear > 1e3 * MARGIN_M \
            else None

    def segments_ok(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        # the ends written into one array (broadcasting a single point): the optimiser asks
        # this thousands of times, and broadcast_arrays + stack cost more than the query
        ends = np.empty((max(a.size, b.size) // 2, 2, 2))
        ends[:, 0], ends[:, 1] = a.reshape(-1, 2), b.reshape(-1, 2)
        if self._compiled is None:
            return self.geos_ok(ends)
        status = self._compiled.status(ends, TOLERANCE_M)
        ok = status == 1
        unsure = np.flatnonzero(status < 0)
        if len(unsure):
            ok[unsure] = self.geos_ok(ends[unsure])
        return ok

    def geos_ok(self, ends: np.ndarray) -> np.ndarray:
        """`segments_ok` of the segments ends[i, 0] -> ends[i, 1] asked of GEOS alone."""
        lines = shapely.linestrings(ends)
        ok = shapely.covers(self._area, lines)
        if self._tree is not None:
            if self._clear > 0:
                hit = self._tree.query(lines, predicate="dwithin", distance=self._clear)
            else:
                hit = self._tree.query(lines, predicate="intersects")
            ok[hit[0]] = False
        return ok

    legs_ok = segments_ok

    def chord_ends(self, prev: np.ndarray, v: np.ndarray, nxt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised over rows: the ends of the chord at v between legs prev -> v -> nxt."""
        prev, v, nxt = (np.asarray(p, dtype=float).reshape(-1, 2) for p in (prev, v, nxt))
        d_in, d_out = v - prev, nxt - v
        l_in = np.hypot(d_in[:, 0], d_in[:, 1])
        l_out = np.hypot(d_out[:, 0], d_out[:, 1])
        a = v - d_in / np.maximum(l_in, 1e-12)[:, None] * np.minimum(self.r_acc, 0.5 * l_in)[:, None]
        b = v + d_out / np.maximum(l_out, 1e-12)[:, None] * np.minimum(self.r_acc, 0.5 * l_out)[:, None]
        return a, b

    def chords_ok(self, prev: np.ndarray, v: np.ndarray, nxt: np.ndarray) -> np.ndarray:
        """Vectorised over rows: the chord at v between legs prev -> v -> nxt."""
        if self.r_acc <= 0:
            rows = (np.asarray(p, dtype=float).reshape(-1, 2) for p in (prev, v, nxt))
            return np.ones(max(len(r) for r in rows), dtype=bool)
        return self.segments_ok(*self.chord_ends(prev, v, nxt))

    def route_ok(self, xy: np.ndarray) -> bool:
        return bool(np.all(self.segments_ok(*self.route_segments(xy))))

    def route_segments(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(a, b): every leg and every corner chord of the route, the segments `route_ok`
        asks about in one query."""
        xy = np.asarray(xy, dtype=float)
        if len(xy) < 3 or self.r_acc <= 0:
            return xy[:-1], xy[1:]
        ca, cb = self.chord_ends(xy[:-2], xy[1:-1], xy[2:])
        return np.concatenate([xy[:-1], ca]), np.concatenate([xy[1:], cb])


# The searches below (simplify, optimise) are written as generators: each yields what it
# needs to know next, a list of requests ("segments", ends) -> are these segments (ends[:, 0]
# -> ends[:, 1]) safe? and ("energies", xys) -> route_cost energies of these polylines of
# equal length, and is sent
# the answers. `_run_together` runs several at once and answers the requests of all of
# them in one safety query and one pricing call per polyline length: a query costs far
# more than a segment in it. Each search takes the same steps as it would alone (the
# answers are the same: route_costs is route_cost row by row, bit for bit), so the routes
# are those of the plain loops (tests/planner/test_optimal_fast.py keeps them).
Request = tuple[str, np.ndarray]
Steps = Generator[list[Request], list[np.ndarray], Any]


def _run_together(searches: list[Steps], check: _Checker, model: EnergyModel) -> list[Any]:
    """Run the searches in lockstep; returns what each returns."""
    results: list[Any] = [None] * len(searches)
    known: dict[tuple[int, bytes], float] = {}  # energies of whole routes, asked for again and again
    pending: dict[int, list[Request]] = {}

    def advance(i: int, answer: list[np.ndarray] | None) -> None:
        try:
            pending[i] = searches[i].send(answer) if answer is not None else next(searches[i])
        except StopIteration as stop:
            pending.pop(i, None)
            results[i] = stop.value

    for i in range(len(searches)):
        advance(i, None)
    while pending:
        asked = list(pending.items())
        answers = _answer([r for _, reqs in asked for r in reqs], check, model, known)
        at = 0
        for i, reqs in asked:
            advance(i, answers[at:at + len(reqs)])
            at += len(reqs)
    return results


def _answer(requests: list[Request], check: _Checker, model: EnergyModel,
            known: dict[tuple[int, bytes], float]) -> list[np.ndarray]:
    """Every request answered: the segments of all in one query, the polylines priced in
    one call per number of vertices (a single polyline priced before is not priced again)."""
    out: list[np.ndarray] = [np.zeros(0)] * len(requests)
    seg = [(i, r) for i, r in enumerate(requests) if r[0] == "segments"]
    if seg:
        ends = np.concatenate([r[1] for _, r in seg])
        ok = check.segments_ok(ends[:, 0], ends[:, 1])
        at = 0
        for i, r in seg:
            out[i] = ok[at:at + len(r[1])]
            at += len(r[1])
    by_length: dict[int, list[tuple[int, np.ndarray]]] = {}
    for i, r in enumerate(requests):
        if r[0] != "energies":
            continue
        xys = np.ascontiguousarray(r[1], dtype=float)
        key = (xys.shape[1], xys.tobytes())
        if len(xys) == 1 and key in known:
            out[i] = np.array([known[key]])
        else:
            by_length.setdefault(xys.shape[1], []).append((i, xys))
    for group in by_length.values():
        rows = np.concatenate([x for _, x in group])
        energies = model.route_costs(rows)[1]
        at = 0
        for i, xys in group:
            out[i] = energies[at:at + len(xys)]
            if len(xys) == 1:
                known[(xys.shape[1], xys.tobytes())] = float(out[i][0])
            at += len(xys)
    return out


def _segments(a: np.ndarray, b: np.ndarray) -> Request:
    """The request: are the segments a[i] -> b[i] safe?"""
    return ("segments", np.stack([a, b], axis=1))


def _route_ok_steps(check: _Checker, xy: np.ndarray) -> Generator[list[Request], list[np.ndarray], bool]:
    (ok,) = yield [_segments(*check.route_segments(xy))]
    return bool(np.all(ok))


def simplify(xy: np.ndarray, check: _Checker, model: EnergyModel, max_run: int = 12) -> np.ndarray:
    """Replace runs of up to `max_run` vertices wrapping an obstacle by the point where the
    run's first and last legs meet, where that is safe and cheaper."""
    return simplify_all([(xy, max_run)], check, model)[0]


def simplify_all(routes: list[tuple[np.ndarray, int]], check: _Checker, model: EnergyModel) -> list[np.ndarray]:
    """`simplify` of each (route, max_run): compiled (planner.compiled.simplify_route) where
    the model and the checker can be, else (and for a route where a safety answer needs
    GEOS) the searches below, run together."""
    out: list[np.ndarray | None] = [None] * len(routes)
    if _compilable(check, model):
        assert isinstance(model, PhysicsModel) and check._compiled is not None
        f_acc, f_dec, cruise, limits, stop_rule = model.pricing_tables()
        edges, first_edge, boxes, grid, cell_first, cell_items, boundary_edges, clear = check._compiled.arrays()
        for i, (xy, run) in enumerate(routes):
            line, sure = simplify_route(np.ascontiguousarray(xy, dtype=float), run, check.r_acc, f_acc, f_dec, cruise,
                                        limits, stop_rule, edges, first_edge, boxes, grid, cell_first, cell_items,
                                        boundary_edges, clear, TOLERANCE_M, MARGIN_M)
            out[i] = line if sure else None
    rest = [i for i, line in enumerate(out) if line is None]
    for i, line in zip(rest, _run_together([_simplify_steps(routes[i][0], check, routes[i][1]) for i in rest],
                                           check, model), strict=True):
        out[i] = line
    return [line for line in out if line is not None]


def _compilable(check: _Checker, model: EnergyModel) -> bool:
    """Can the searches run compiled (the physics model's pricing, the compiled safety check)?"""
    return isinstance(model, PhysicsModel) and model.vectorised() and check._compiled is not None


def _simplify_steps(xy: np.ndarray, check: _Checker, max_run: int) -> Generator[list[Request], list[np.ndarray], np.ndarray]:
    xy = np.asarray(xy, dtype=float)
    out = [xy[0]]
    i = 1
    while i < len(xy) - 1:
        p0, p1 = out[-1], xy[i]
        best_j, best_x = None, None
        # the longest run whose meeting point both legs reach safely: every run's legs
        # checked in one query
        meets = [(j, x) for j in range(min(len(xy) - 2, i + max_run - 1), i, -1)
                 if (x := _meet(p0, p1, xy[j], xy[j + 1])) is not None]
        if meets:
            points = np.array([x for _, x in meets])
            after = xy[[j + 1 for j, _ in meets]]
            m = len(meets)
            (legs,) = yield [_segments(np.concatenate([np.repeat(p0[None], m, 0), points]),
                                       np.concatenate([points, after]))]
            both = np.flatnonzero(legs[:m] & legs[m:])
            if len(both):
                best_j, best_x = meets[both[0]]
        if best_j is not None:
            cand = np.array([*out, best_x, *xy[best_j + 1:]])
            old = np.array([*out, *xy[i:]])
            if (yield from _route_ok_steps(check, cand[max(0, len(out) - 2):len(out) + 3])):
                e_new, e_old = yield [("energies", cand[None]), ("energies", old[None])]
                if e_new[0] < e_old[0]:
                    out.append(best_x)
                    i = best_j + 1
                    continue
        out.append(xy[i])
        i += 1
    out.append(xy[-1])
    return np.array(out)


def _meet(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray | None:
    """Where the ray p0 -> p1 (beyond p1) meets the ray q1 -> q0 (beyond q0), if it does."""
    d1, d2 = p1 - p0, q0 - q1
    den = d1[0] * d2[1] - d1[1] * d2[0]
    if abs(den) < 1e-12 * (np.hypot(*d1) * np.hypot(*d2) + 1e-12):
        return None
    w = q1 - p0
    t = (w[0] * d2[1] - w[1] * d2[0]) / den
    s = (w[0] * d1[1] - w[1] * d1[0]) / den
    if t < 1.0 or s < 1.0:
        return None
    return p0 + t * d1


def optimise(xy: np.ndarray, check: _Checker, model: EnergyModel, first_step_m: float | None = None) -> np.ndarray:
    """Local optimisation of the waypoints: remove a vertex or move it by the current step
    in one of 16 directions when that is cheaper and every affected leg and chord stays
    safe; halve the step when no move helps."""
    return optimise_all([xy], check, model, first_step_m)[0]


def optimise_all(routes: list[np.ndarray], check: _Checker, model: EnergyModel,
                 first_step_m: float | None = None) -> list[np.ndarray]:
    """`optimise` of each route: compiled (planner.compiled.optimise_route) where the model
    and the checker can be, else (and for a route where a safety answer needs GEOS) the
    searches below, run together."""
    out: list[np.ndarray | None] = [None] * len(routes)
    if _compilable(check, model):
        assert isinstance(model, PhysicsModel)
        for i, xy in enumerate(routes):
            out[i] = _optimise_compiled(np.array(xy, dtype=float), check, model, first_step_m)
    rest = [i for i, line in enumerate(out) if line is None]
    for i, line in zip(rest, _run_together([_optimise_steps(routes[i], check, first_step_m) for i in rest],
                                           check, model), strict=True):
        out[i] = line
    return [line for line in out if line is not None]


def _first_step_m(xy: np.ndarray, first_step_m: float | None) -> float:
    if first_step_m is not None:
        return first_step_m
    return max(FIRST_STEP_FRACTION * polyline_length_m(xy), 4 * LAST_STEP_M)


def _optimise_compiled(xy: np.ndarray, check: _Checker, model: PhysicsModel,
                       first_step_m: float | None) -> np.ndarray | None:
    """The pattern search compiled; None when it met a safety answer only GEOS can give."""
    index = check._compiled
    assert index is not None
    f_acc, f_dec, cruise, limits, stop_rule = model.pricing_tables()
    edges, first_edge, boxes, grid, cell_first, cell_items, boundary_edges, clear = index.arrays()
    line, sure = optimise_route(xy, _first_step_m(xy, first_step_m), LAST_STEP_M, MAX_SWEEPS_PER_STEP, DIRECTIONS,
                                check.r_acc, f_acc, f_dec, cruise, limits, stop_rule, edges, first_edge, boxes, grid,
                                cell_first, cell_items, boundary_edges, clear, TOLERANCE_M, MARGIN_M)
    return line if sure else None


def _optimise_steps(xy: np.ndarray, check: _Checker, first_step_m: float | None) -> Steps:
    xy = np.array(xy, dtype=float)
    h = _first_step_m(xy, first_step_m)
    # A removal of vertex k looks only at the vertices up to 3 away from it, a move at those
    # up to 2 away (legs, chords, cost window; where the slice is cut short, its length says
    # how near the route's end is), so one that failed fails again while those have not
    # changed: the last sweep of every step, which finds nothing, is mostly answered here.
    failed: set[tuple[bytes, int, float]] = set()
    while h >= LAST_STEP_M:
        for _ in range(MAX_SWEEPS_PER_STEP):
            moved = False
            k = 1
            while k < len(xy) - 1:
                lo = max(0, k - 3)
                remove_key = (xy[lo:k + 4].tobytes(), k - lo, -1.0)
                if remove_key not in failed:
                    if (yield from _try_remove(xy, k, check)):
                        xy = np.delete(xy, k, axis=0)
                        moved = True
                        continue
                    failed.add(remove_key)
                lo = max(0, k - 2)
                move_key = (xy[lo:k + 3].tobytes(), k - lo, h)
                if move_key not in failed:
                    if (yield from _try_move(xy, k, h, check)) >= 0:
                        moved = True
                    else:
                        failed.add(move_key)
                k += 1
            if not moved:
                break
        h /= 2.0
    return xy


def _window(xy: np.ndarray, k: int) -> tuple[int, int]:
    """The vertices whose terms a move of vertex k changes, and one more each side (the legs
    of the outer ones): route_cost of xy[lo:hi] differs from the whole route's cost by terms
    the move leaves alone, so differences of it are differences of the whole cost."""
    return max(0, k - 2), min(len(xy), k + 3)


def _try_remove(xy: np.ndarray, k: int, check: _Checker) -> Generator[list[Request], list[np.ndarray], bool]:
    """Is the route cheaper and still safe without vertex k? Priced first: pricing is cheap,
    the safety query is not, and most removals do not pay."""
    trial = np.delete(xy, k, axis=0)
    lo, hi = max(0, k - 2), min(len(trial), k + 2)
    new, old = yield [("energies", trial[max(0, lo - 1):hi + 1][None]),
                      ("energies", xy[max(0, lo - 1):min(len(xy), hi + 2)][None])]
    if not new[0] < old[0] - 1e-9:
        return False
    # the new leg xy[k-1] -> xy[k+1] is one of the window's legs
    return (yield from _route_ok_steps(check, trial[lo:hi]))


def _try_move(xy: np.ndarray, k: int, h: float, check: _Checker) -> Generator[list[Request], list[np.ndarray], int]:
    """Move vertex k (in place) to the cheapest of its 16 neighbours at distance h that is
    safe and cheaper than where it is; returns that direction, or -1 when none is."""
    cand = xy[k] + h * DIRECTIONS
    lo, hi = _window(xy, k)
    # The window as it is (row 0) and with k at each candidate, priced in one call. Pricing
    # first lets the safety check (the costly part) look only at the moves that would help:
    # near the optimum that is none of them.
    windows = np.repeat(xy[None, lo:hi], len(cand) + 1, axis=0)
    windows[1:, k - lo] = cand
    (energies,) = yield [("energies", windows)]
    base, costs = energies[0], energies[1:]
    better = np.flatnonzero(costs < base - 1e-9)
    if len(better) == 0:
        return -1
    # legs and the three nearby chords of every move that helps, in one query; the cheapest
    # of the safe ones is taken (the order a one-by-one check would have tried them in)
    n = len(better)
    trials = np.repeat(xy[None], n, axis=0)
    trials[:, k] = cand[better]
    a, b = [np.repeat(xy[k - 1][None], n, 0), cand[better]], [cand[better], np.repeat(xy[k + 1][None], n, 0)]
    if check.r_acc > 0:
        idx = _near(xy, k)
        ca, cb = check.chord_ends(trials[:, idx - 1], trials[:, idx], trials[:, idx + 1])
        a.append(ca)
        b.append(cb)
    (ok,) = yield [_segments(np.concatenate(a), np.concatenate(b))]
    safe = ok[:n] & ok[n:2 * n]
    if check.r_acc > 0:
        safe &= ok[2 * n:].reshape(n, len(idx)).all(axis=1)
    if not safe.any():
        return -1
    i = int(better[safe][np.argmin(costs[better[safe]])])  # argmin: the first of equal costs
    xy[k] = cand[i]
    return i


def _near(xy: np.ndarray, k: int) -> np.ndarray:
    """The vertices whose corner chords a move of k changes: k-1, k, k+1 (interior ones)."""
    return np.array([j for j in (k - 1, k, k + 1) if 1 <= j <= len(xy) - 2])


def _chords_near_ok(xy: np.ndarray, k: int, check: _Checker) -> bool:
    """The chords at the vertices a move of k changes, asked on their own."""
    idx = _near(xy, k)
    return bool(np.all(check.chords_ok(xy[idx - 1], xy[idx], xy[idx + 1])))


def best_route(candidates: dict[str, np.ndarray], check: _Checker, model: EnergyModel,
               polish_top: int = POLISH_TOP, others: dict[str, np.ndarray] | None = None,
               polish_others: int = POLISH_OTHERS) -> tuple[str, np.ndarray, dict[str, float]]:
    """The cheapest safe route from the candidates: each is priced as it is and simplified,
    and the `polish_top` cheapest simplified ones are optimised (the optimisation is the
    costly part and rarely changes which starting point wins). `others` (routes round the
    obstacles on other sides) are ranked among themselves and their `polish_others`
    cheapest optimised as well: ranked with the rest, one whose simplified form is cheap but
    optimises badly would push out a candidate that optimises well.

    Returns (name of the winner, its polyline, energy in J of every route priced); a
    candidate that is not safe (legs or corner chords) is left out."""
    group = {name: 0 for name in candidates} | {name: 1 for name in (others or {})}
    routes = {name: np.asarray(xy, dtype=float) for name, xy in {**candidates, **(others or {})}.items()}
    safe = _run_together([_route_ok_steps(check, xy) for xy in routes.values()], check, model)
    routes = {name: xy for (name, xy), ok in zip(routes.items(), safe, strict=True) if ok}
    if not routes:
        raise ValueError("no safe candidate route")
    # Merging long runs finds the few-corner routes; merging only pairs keeps two gentle
    # turns where one sharp turn would cost more.
    runs = [(name, label, xy, run) for name, xy in routes.items() for label, run in (("", 12), ("+pairs", 2))]
    lines = simplify_all([(xy, run) for _, _, xy, run in runs], check, model)
    priced: dict[str, tuple[float, np.ndarray]] = {}
    simplified: list[tuple[float, str, np.ndarray, int]] = []
    group_of: dict[str, int] = {}  # of every route priced
    energy = _Energies(model)
    for (name, label, xy, _), line in zip(runs, lines, strict=True):
        if not label:
            priced[name] = (energy(xy), xy)
            group_of[name] = group[name]
        e = energy(line)
        priced[f"{name}{label}+simplified"] = (e, line)
        group_of[f"{name}{label}+simplified"] = group[name]
        if not any(len(line) == len(o) and np.allclose(line, o, atol=0.5) for _, _, o, _ in simplified):
            simplified.append((e, f"{name}{label}", line, group[name]))
    top = [c for g, n in ((0, polish_top), (1, polish_others))
           for c in sorted((c for c in simplified if c[3] == g), key=lambda c: c[0])[:n]]
    for (_, name, _, g), line in zip(top, optimise_all([line for _, _, line, _ in top], check, model), strict=True):
        priced[f"{name}+optimised"] = (energy(line), line)
        group_of[f"{name}+optimised"] = g
    # The pattern search moves and removes vertices but adds none: the winner with its legs
    # split (1 and 3 more points each) lets it spread a sharp turn over gentler ones where
    # that pays (demo map: 1.7 % less). The winner of each group, where it is within
    # SPLIT_WITHIN of the best: another way round is often within a fraction of a per cent
    # of the rest, and which one splits better is not known before.
    winners = [min(names, key=lambda k: priced[k][0]) for g in (0, 1) if (names := [k for k in priced if group_of[k] == g])]
    least = min(priced[w][0] for w in winners)
    winners = [w for w in winners if priced[w][0] <= least * (1.0 + SPLIT_WITHIN)]
    splits = {f"{best}+split{k}": line for best in winners for k in SPLITS
              if check.route_ok(line := _split_legs(priced[best][1], k))}
    for name, line in zip(splits, optimise_all(list(splits.values()), check, model), strict=True):
        priced[f"{name}+optimised"] = (energy(line), line)
    best = min(priced, key=lambda k: priced[k][0])
    return best, priced[best][1], {k: v[0] for k, v in priced.items()}


def _split_legs(xy: np.ndarray, points: int) -> np.ndarray:
    """The polyline with `points` evenly spaced points added inside each leg."""
    xy = np.asarray(xy, dtype=float)
    f = np.arange(points + 1)[:, None, None] / (points + 1)
    inner = (xy[:-1][None] * (1 - f) + xy[1:][None] * f).transpose(1, 0, 2).reshape(-1, 2)
    return np.vstack([inner, xy[-1:]])


class _Energies:
    """route_cost energies, each polyline priced once (the candidates and their simplified
    forms are often the same polyline)."""

    def __init__(self, model: EnergyModel) -> None:
        self.model = model
        self._known: dict[tuple[int, bytes], float] = {}

    def __call__(self, xy: np.ndarray) -> float:
        xy = np.ascontiguousarray(xy, dtype=float)
        key = (len(xy), xy.tobytes())
        if key not in self._known:
            self._known[key] = self.model.route_cost(xy)[1]
        return self._known[key]


def cruise_power_bounds(model: PhysicsModel) -> bool:
    """Does cruise power alone bound what `route_cost` charges for every speed change?

    True when the vehicle keeps its speed through each vertex (the paper's trajectory;
    PX4's drops it to its projection on the next leg and is priced by quadrature) and, at
    every speed of the model's tables, P(v, +a) + P(v, -a) >= 2 P(v, 0) (P convex in the
    acceleration: thrust = |(m acc + drag, m g)|). Then each table cell's accelerating
    and braking increments A, D of F - F_cruise add up to >= 0, so some step G lies
    between -D and A; over a rest-to-rest route the ramps' G telescope to 0 (the speed
    rises through a cell as often as it falls through it), so the ramps cost at least
    what they would at cruise power: integral of P(v, 0) dt, i.e. of P(v, 0)/v per metre."""
    if is_px4(model.flight):
        return False
    p_acc, p_dec, p_cruise = model.table_power_w
    return bool(np.all(p_acc + p_dec >= 2.0 * p_cruise))


def bound_space(fs: FreeSpace, near: np.ndarray | None = None, reach_m: float = 0.0) -> FreeSpace:
    """A free space holding every route the checks accept: the buffers' polygons inscribed
    in (not circumscribing) the round buffers of the safety radius less the tolerance,
    the boundary grown by the tolerance. Its visibility shortest path is no longer than
    any safe route (`FreeSpace.from_map`'s polygons reach up to 3.5 % beyond the round
    buffer, where a route the optimiser moves may pass).

    With `near` (a polyline) only the obstacles within `reach_m` of it are kept: without
    the others every path stays a path, so the shortest is no longer and still bounds
    every safe route (a city district's 10,000 footprints cost seconds to buffer; the few
    along a route do not)."""
    radius = max(fs.safety_radius_m - TOLERANCE_M, 0.0)
    keep = list(range(len(fs.raw)))
    if near is not None and fs.raw:
        keep = sorted(set(fs.raw_tree.query(LineString(near), predicate="dwithin", distance=reach_m).tolist()))
    raw = [fs.raw[i] for i in keep]
    buffers = list(shapely.buffer(np.array(raw, dtype=object), radius, quad_segs=QUAD_SEGS)) if radius > 0 and raw \
        else raw
    merged = shapely.union_all(buffers) if buffers else Polygon()
    pieces = list(getattr(merged, "geoms", [merged])) if not merged.is_empty else []
    out = FreeSpace(fs.frame, fs.boundary.buffer(TOLERANCE_M), merged, pieces, raw, [fs.names[i] for i in keep],
                    radius)
    out._prepare()
    return out


def lower_bound_route_j(model: EnergyModel, length_m: float, points: int = PhysicsModel.TABLE_POINTS) -> float | None:
    """Least energy (J) of any route of at least `length_m`, at cruise altitude (None for a
    model without a power model).

    Flown the paper's way the route goes from rest to rest over a distance l >= L, its
    speed at s at most vcap(s) = min(v_max, sqrt(2 a s), sqrt(2 a (l - s))) (it changes at
    a_max at most). At speed v it spends at least per_m(v) = min over u <= v of P(u)/u per
    metre, per_m falling with v, so at least per_m(vcap(s)) at s; the integral of that over
    [0, l] grows with l, so L's is below every route's. P is the cruise power where
    `cruise_power_bounds` proves the speed changes cost no less, else the least power over
    accelerations 0, +a and -a (its ramps are at exactly a_max).
    Flown PX4's way (trajectory = "px4"): `px4_bound_j`."""
    if not isinstance(model, PhysicsModel):
        return None
    if is_px4(model.flight):
        return px4_bound_j(model, length_m, points)
    if length_m <= 0:
        return 0.0
    f = model.flight
    a, vmax = f.a_max_mps2, f.v_max_mps
    v = np.linspace(0.0, vmax, points)[1:]
    if points == model.TABLE_POINTS:  # the model's own tables: the same speeds
        p_acc, p_dec, p_cruise = (p[1:] for p in model.table_power_w)
    else:
        p_acc, p_dec, p_cruise = (model.power.flight_power_w(v, acc) for acc in (a, -a, 0.0))
    power = p_cruise if cruise_power_bounds(model) else np.minimum.reduce([p_cruise, p_acc, p_dec])
    per_m = np.minimum.accumulate(power / v)  # least J/m at any speed up to v
    # At the cap speed v the least energy per metre is per_m(v). Along the ramps
    # (s = v^2 / 2a, ds = v/a dv) the integral of per_m(v) ds is the integral of
    # per_m(v) v / a dv; v * per_m(v) stays finite at v -> 0 (it is at most the power).
    v_top = min(vmax, math.sqrt(a * length_m))
    upto = v <= v_top
    vv, pm = np.concatenate([[0.0], v[upto]]), np.concatenate([[power[0]], (per_m * v)[upto]])
    ramp = float(np.trapezoid(pm, vv)) / a
    ramp_len = v_top * v_top / (2 * a)
    top_per_m = float(np.interp(v_top, v, per_m))
    return 2.0 * ramp + max(length_m - 2.0 * ramp_len, 0.0) * top_per_m


def px4_bound_j(model: PhysicsModel, length_m: float, points: int = PhysicsModel.TABLE_POINTS) -> float:
    """Least energy (J) of any safe route from the start to the goal, flown PX4's way
    (planner.speed, trajectory = "px4") and priced as PhysicsModel prices it, when no safe
    route is shorter than `length_m` (L): P_least * `px4_least_time_s`(L - r).

    Why no route costs less (r = the acceptance radius, V = v_max, a = a_max, b = 4 a^2 / j
    PX4's jerk delay, brake(d) = PX4's braking law's speed for stopping within d):
    1. The priced track. A route's price is a sum of phases (planner.speed.vertex_phases):
       on each leg the halves between the vertices' regions, at each interior vertex an arc
       of tangent length cut = min(r, half of each leg), and at the goal the half of the
       last leg that ends r before it (the landing takes over there). Their distances add
       up to the length of one curve: the legs cut back by cut at each corner, joined by
       circular arcs tangent to both legs, ending at the point Q of the last leg
       min(r, half of it) before the goal. Each arc lies in the triangle of its vertex and
       the points cut before and after it, which lies in the checked triangle (the chord
       `_Checker` and `route_violations` look at takes min(r, half a leg) on each side); so
       the curve, then Q -> goal along the last leg, is a path inside `bound_space`, no
       shorter than L. The priced distance D >= L - |Q - goal| >= L - r, however short
       the legs (legs shorter than 2 r are flown inside their vertices' arcs, priced as
       such: the curve argument holds for them too).
    2. Power. Every phase's speeds stay within [0, V] (plateaus, corner and end speeds are
       capped by V; a ramp's speed stays between its ends, also when it is squeezed into a
       short leg's room; a brake follows the law between its ends) and its accelerations
       within +-a (a jerk-limited ramp tops out at min(a, j T / 2); the braking law
       decelerates at 2 a v / (2 v + b)). Its energy is the power at those states times
       positive quadrature weights adding up to its time T (cruise and arcs: power times T
       exactly), and P_least is the least power at any such state (`least_power_w`): the
       route costs at least P_least times its time.
    3. Time before the goal. With x the priced distance still to fly after a point, every
       phase keeps within W(x) = min(V, brake(x + 2 r)), when every vertex is passed at a
       positive speed (any turn short of a full reversal, with the fillet rule): a vertex
       is passed at most at brake(max(its next leg, r)) and its arc leaves at least that leg
       less 2 r to fly; a leg's plateau is at most brake(half the leg), flown with at least
       the half less r to go; a brake follows v^2 + b v = 2 a x' + v_f^2 down to a speed
       that keeps within W, so it does all along (when a short leg squeezes it into less
       room, both sides stay affine in x and the ends keep within W: the room is at most r
       short), and the end speed brake(r) does at x = 0. So a brake's time (the integral
       of dx / v) and every other phase's (its distance over its top speed, at its end) is
       at least the integral of dx / W over the distance it flies: F(x) below. (A brake
       to under 1e-6 m/s, a turn within about 1e-12 rad of a full reversal, is timed to
       1e-6 m/s: the micrometres below that are not counted.)
    4. The first leg. The first leg's half l0 / 2 is flown from rest: a ramp to its plateau
       p and a cruise at p, which takes T_ramp(p) / 2 + (l0 / 2) / p (the ramp is
       symmetric: it covers p T_ramp / 2), with l0 / 2 >= eta(p) = (p^2 + b p) / 2a, the
       half-length the braking law needs for a plateau of p (the plateau is capped by it);
       the ramp's distance is no more (2 a p T_ramp / 2 = p^2 + (a^2 / j) p, or less below
       a^2 / j), so it fits and is not squeezed. The rest of the route takes at least
       F(D - l0 / 2) (step 3), and the sum grows with l0 (p <= W there), so the route
       takes at least min over p of F(D - eta(p)) + T_ramp(p) / 2 + eta(p) / p: a short
       first leg saves ramp time but crawls (eta(p) / p -> b / 2a); a long one ramps and
       brakes. `px4_least_time_s` takes that minimum cell by cell on a grid of p as a
       lower bound. It grows with D, so D >= L - r gives a bound for every route.
    What it gives away on a straight flight (`bench/planner_gap.py --px4`, slack): the
    ramp's and the brake's power above P_least, and the 2 r the braking envelope W is
    shifted by (the arcs' speed is set by the whole next leg, r more than they fly)."""
    f = model.flight
    least = least_power_w(model, points)
    return least * px4_least_time_s(f, max(length_m - f.acceptance_radius_m, 0.0), points)


def least_power_w(model: PhysicsModel, points: int = PhysicsModel.TABLE_POINTS) -> float:
    """The least power the model charges at any speed within [0, v_max] and any acceleration
    within +-a_max. Power grows with thrust (induced power T v_i with v_i growing with T,
    profile power as T^1.5), and thrust |(m acc + drag, m g)| is least where the
    acceleration cancels the drag (or at -a_max when the drag is more than that)."""
    f = model.flight
    v = np.linspace(0.0, f.v_max_mps, points)
    cancel = -np.minimum(f.a_max_mps2, model.power.drag_n(v) / model.profile.airframe.mass_kg)
    return float(min(np.min(model.power.flight_power_w(v, acc)) for acc in (cancel, -f.a_max_mps2, 0.0)))


def px4_least_time_s(flight: FlightLimits, distance_m: float, points: int = PhysicsModel.TABLE_POINTS) -> float:
    """The least time (s) a route priced over `distance_m` (D) PX4's way takes
    (`px4_bound_j`, steps 3 and 4): min over the first leg's plateau p in [0, V] of
    F(D - eta(p)) + T_ramp(p) / 2 + eta(p) / p, taken cell by cell on a grid of p so that
    it is a lower bound and not an estimate: F(D - eta(p)) falls with p, T_ramp(p) and
    eta(p) / p grow with it (taken as max(T_ramp(p) / 2, (p + b) / 2a): the ramp's
    distance and the braking law's, whichever is more)."""
    v, a, b = flight.v_max_mps, flight.a_max_mps2, _brake_b(flight)
    p = np.linspace(0.0, v, points)
    ramp = np.array([ramp_time_s(x, flight) for x in p])
    per_p = np.maximum(0.5 * ramp, (p + b) / (2.0 * a))  # eta(p) / p
    eta = p * per_p
    rest = _px4_time_to_go_s(flight, np.maximum(distance_m - eta, 0.0))
    cells = rest[1:] + 0.5 * ramp[:-1] + per_p[:-1]
    return float(min(np.min(cells), rest[-1] + 0.5 * ramp[-1] + per_p[-1]))


def _px4_time_to_go_s(flight: FlightLimits, x: np.ndarray) -> np.ndarray:
    """F(x): the integral from 0 to x of dx / W, W(x) = min(V, brake(x + 2 r)) (`px4_bound_j`,
    step 3): on the braking law x + 2 r = (W^2 + b W) / 2a, so dx / W = (2 W + b) / (2 a W) dW.
    Without the envelope (a vertex may be passed at rest: the stop rule with v_min 0) x / V."""
    v, a, b = flight.v_max_mps, flight.a_max_mps2, _brake_b(flight)
    x = np.asarray(x, dtype=float)
    if flight.corner_speed_rule == "stop" and flight.v_min_mps <= 0:
        return x / v
    r2 = 2.0 * flight.acceptance_radius_m
    w0 = min(v, brake_speed(r2, 0.0, flight))
    x_top = max((v * v + b * v) / (2.0 * a) - r2, 0.0)  # where W reaches V
    w = np.minimum(v, 0.5 * (-b + np.sqrt(b * b + 8.0 * a * (np.minimum(x, x_top) + r2))))
    braking = (w - w0) / a + (b / (2.0 * a)) * np.log(w / w0)
    return braking + np.maximum(x - x_top, 0.0) / v
