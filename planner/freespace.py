"""The map in the local frame: boundary, buffer zones and collision checks.

Obstacles are grown by the safety radius (shapely buffer, round joins with 3 segments per
quarter circle, the radius enlarged by 1/cos(15 deg) so that the polygon circumscribes the
true round buffer: every point of a buffer's edge is at least the safety radius from the
obstacle, at most 3.5 % more at its vertices) and overlapping buffers are merged (the
paper's step 4). A segment is collision-free when
it stays inside the boundary and does not enter a buffered obstacle; touching a buffer's
edge is allowed (tolerance 1 mm), so visibility paths may run along it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from numpy.typing import ArrayLike
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from shapely.geometry import Point, Polygon
from shapely.geometry.base import BaseGeometry

from planner.compiled import ClearanceIndex
from planner.errors import PlanError
from planner.geo import LocalFrame
from planner.maps import ObstacleMap

QUAD_SEGS = 3
CIRCUMSCRIBE = 1.0 / math.cos(math.pi / (4 * QUAD_SEGS))
TOUCH_M = 1e-3
# Long segments are collision-tested in pieces, the first this long (FreeSpace.segments_ok).
FIRST_PIECE_M = 25.0
# Sight lines from one point (FreeSpace.fan_ok) are first checked against the shadows of the
# convex buffer zones within this distance of it.
SHADOW_REACH_M = 60.0
# ... on maps of at least this many buffer zones, for fans of at least this many lines (fewer
# are tested faster by GEOS alone: the demo map's searches took twice as long with shadows).
SHADOW_FROM_PIECES = 200
SHADOW_FROM_TARGETS = 32
# Lines this close (relative) to a piece's extreme vertex are left to GEOS (rounding).
SHADOW_MARGIN = 1e-9


@dataclass
class FreeSpace:
    frame: LocalFrame
    boundary: Polygon  # local metres
    obstacles: BaseGeometry  # merged buffered obstacles (Polygon/MultiPolygon, may be empty)
    pieces: list[Polygon]  # the merged buffers one by one
    raw: list[Polygon]  # obstacles as drawn, local metres
    names: list[str]
    safety_radius_m: float

    @classmethod
    def from_map(cls, m: ObstacleMap, frame: LocalFrame, safety_radius_m: float) -> FreeSpace:
        def local(geoms: Any) -> Any:
            # one pyproj call for every vertex of every polygon
            return shapely.transform(geoms, lambda c: frame.latlon_to_xy(c[:, ::-1]))

        boundary = local(m.boundary)
        raw = list(local(np.array(m.obstacles, dtype=object))) if m.obstacles else []
        if safety_radius_m > 0 and raw:
            buffers = list(shapely.buffer(np.array(raw, dtype=object), safety_radius_m * CIRCUMSCRIBE, quad_segs=QUAD_SEGS))
        else:
            buffers = list(raw)
        from planner.plan import ROADMAP_MAX_PIECES  # here: planner.plan imports this module

        # The paper's roadmap samples its sites along each zone's ring from the ring's first
        # vertex, and where union_all starts a ring depends on the whole map: a map that may
        # get a roadmap keeps union_all's zones, so its paper routes stay the ones it had.
        pieces = merged_zones(np.array(buffers, dtype=object), whole_union_up_to=ROADMAP_MAX_PIECES)
        merged = _as_one(pieces)
        names = list(m.obstacle_names) + [f"obstacle {i}" for i in range(len(m.obstacle_names), len(raw))]
        fs = cls(frame, boundary, merged, pieces, raw, names, safety_radius_m)
        fs._prepare()
        return fs

    def grown(self, margin_m: float) -> FreeSpace:
        """The same map with every buffer grown and the boundary shrunk by `margin_m` (again
        circumscribing: every edge at least `margin_m` further in); the raw obstacles and
        names are kept, `safety_radius_m` is the total."""
        if margin_m <= 0:
            return self
        grow = margin_m * CIRCUMSCRIBE
        boundary = self.boundary.buffer(-grow, quad_segs=QUAD_SEGS)
        if boundary.geom_type != "Polygon":  # a narrow waist splits the area: keep its largest part
            boundary = max(getattr(boundary, "geoms", [boundary]), key=lambda g: g.area, default=Polygon())
        from planner.plan import ROADMAP_MAX_PIECES  # here: planner.plan imports this module

        if len(self.pieces) <= ROADMAP_MAX_PIECES:  # as from_map: a map this size keeps GEOS's own zones
            merged = self.obstacles.buffer(grow, quad_segs=QUAD_SEGS) if not self.obstacles.is_empty else self.obstacles
            pieces = list(getattr(merged, "geoms", [merged])) if not merged.is_empty else []
        else:
            # zone by zone: GEOS nodes a multipolygon's offset curves all together (four times
            # the cost on a city); the zones grown into each other are merged again
            pieces = merged_zones(shapely.buffer(np.array(self.pieces, dtype=object), grow, quad_segs=QUAD_SEGS))
            merged = _as_one(pieces)
        fs = FreeSpace(self.frame, boundary, merged, pieces, self.raw, self.names, self.safety_radius_m + margin_m)
        fs._prepare()
        return fs

    def _prepare(self) -> None:
        self._inner = _shrunk(self.pieces, TOUCH_M) if self.pieces else self.obstacles
        self._outer = self.boundary.buffer(TOUCH_M)
        self._has_inner = not self._inner.is_empty
        for g in (self._inner, self._outer):
            shapely.prepare(g)

    @property
    def free(self) -> BaseGeometry:
        """The free space (boundary minus buffers), prepared; made when first asked for (on a
        city map the difference costs a fraction of a second, and most plans never ask)."""
        if "_free" not in self.__dict__:
            self.__dict__["_free"] = self.boundary.difference(self.obstacles)
            shapely.prepare(self.__dict__["_free"])
        free: BaseGeometry = self.__dict__["_free"]
        return free

    @property
    def raw_tree(self) -> shapely.STRtree:
        """An STRtree of the obstacles as drawn (`raw`), built once (the final check of each
        route asks it)."""
        if "_raw_tree" not in self.__dict__:
            self.__dict__["_raw_tree"] = shapely.STRtree(self.raw)
        tree: shapely.STRtree = self.__dict__["_raw_tree"]
        return tree

    def point_free(self, xy: ArrayLike) -> bool:
        """`points_free` of one point, without making the free space (`free`): inside the
        boundary and not in or on a buffer zone is inside their difference. The start and
        goal checks ask this; on a city map the difference costs more than the rest of them."""
        x, y = (float(v) for v in np.asarray(xy, dtype=float).reshape(2))
        if not shapely.contains_xy(self.boundary, x, y):
            return False
        return self.obstacles.is_empty or not bool(shapely.intersects_xy(self.obstacles, x, y))

    def segments_ok(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Vectorised: is each segment a[i] -> b[i] collision-free?

        Answered from compiled distances (planner.compiled.ClearanceIndex) where they are
        sure; a segment within MARGIN_M of the answer's edge (touching a buffer, grazing a
        vertex) is asked of GEOS (`_geos_segments_ok`): the answers are GEOS's.
        """
        a, b = _rows(a), _rows(b)
        n = max(len(a), len(b)) if min(len(a), len(b)) else 0
        if n == 0:
            return np.zeros(0, dtype=bool)
        ends = np.empty((n, 2, 2))
        ends[:, 0], ends[:, 1] = a, b
        status = self._clearance().status(ends, TOUCH_M)
        ok = status == 1
        unsure = np.flatnonzero(status < 0)
        if len(unsure):
            ok[unsure] = self._geos_segments_ok(ends[unsure, 0], ends[unsure, 1])
        return ok

    def _clearance(self) -> ClearanceIndex:
        """The shrunk buffer zones (`_inner`) and the boundary for the compiled test, built once."""
        if "_index" not in self.__dict__:
            parts = list(shapely.get_parts(self._inner)) if self._has_inner else []
            self.__dict__["_index"] = ClearanceIndex(parts, self.boundary, 0.0)
        index: ClearanceIndex = self.__dict__["_index"]
        return index

    def _geos_segments_ok(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """`segments_ok` asked of GEOS alone.

        Long segments are tested piece by piece from their start (25 m, then pieces twice
        as long each round), and a blocked one is dropped at its first blocked piece: a
        long sight line across a map of many obstacles is usually blocked near its start,
        and GEOS's cost grows with the extent of the line it is given. The pieces cover
        the segment, so the answer is the one the whole segment would give.
        """
        a, b = _rows(a), _rows(b)
        n = max(len(a), len(b))
        if len(a) != n:
            a = np.broadcast_to(a, (n, 2))
        if len(b) != n:
            b = np.broadcast_to(b, (n, 2))
        d = b - a
        length = np.hypot(d[:, 0], d[:, 1])
        if length.max() <= FIRST_PIECE_M:
            return ~self._pieces_blocked(a, b)
        ok = np.ones(len(a), dtype=bool)
        alive = np.arange(len(a))
        lo, step = 0.0, FIRST_PIECE_M
        while len(alive):
            hi = lo + step
            last = hi >= length[alive]
            la = np.maximum(length[alive], 1e-300)[:, None]
            pa = a[alive] + np.minimum(lo / la, 1.0) * d[alive]
            pb = np.where(last[:, None], b[alive], a[alive] + (hi / la) * d[alive])
            bad = self._pieces_blocked(pa, pb)
            ok[alive[bad]] = False
            alive = alive[~bad & ~last]
            lo, step = hi, step * 2.0
        return ok

    def fan_ok(self, here: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """`segments_ok` of the segments here -> targets[i], the same answers, cheaper when most
        are blocked close to `here` (the visibility search's sight lines: on a city map about
        1 in 50 is clear). A segment that passes right through a convex buffer zone near `here`
        is blocked without asking GEOS (`_shadowed`); the others are tested as before."""
        targets = _rows(targets)
        here = np.asarray(here, dtype=float)
        ok = np.zeros(len(targets), dtype=bool)
        if len(targets) == 0:
            return ok
        if len(targets) < SHADOW_FROM_TARGETS or len(self.pieces) < SHADOW_FROM_PIECES:
            return self.segments_ok(here, targets)
        rest = np.flatnonzero(~self._shadowed(here, targets))
        if len(rest):
            ok[rest] = self.segments_ok(here, targets[rest])
        return ok

    def _shadowed(self, here: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """Which segments here -> targets[i] surely enter a buffer zone: seen from `here`, a
        convex piece of the shrunk buffers (`_inner`) spans the angles from its vertex at `lo` to
        its vertex at `hi`; a segment at an angle strictly between them has vertices of the
        piece strictly on both sides of its line, so the line crosses the piece's interior, and
        a segment longer than the piece's farthest vertex crosses all of it."""
        shadows = self._shadow_pieces()
        blocked = np.zeros(len(targets), dtype=bool)
        if shadows is None:
            return blocked
        xs, verts, centres, boxes = shadows
        # the pieces whose box comes within the reach: a slice of them in order of x, then y
        x, y = float(here[0]), float(here[1])
        band = slice(int(np.searchsorted(xs, x - SHADOW_REACH_M - boxes[1], "left")),
                     int(np.searchsorted(xs, x + SHADOW_REACH_M + boxes[1], "right")))
        box = boxes[0][band]
        near = band.start + np.flatnonzero((box[:, 0] <= x + SHADOW_REACH_M) & (box[:, 2] >= x - SHADOW_REACH_M)
                                           & (box[:, 1] <= y + SHADOW_REACH_M) & (box[:, 3] >= y - SHADOW_REACH_M))
        if len(near) == 0:
            return blocked
        v = verts[near] - here  # (m, V, 2)
        c = centres[near] - here  # (m, 2): a direction inside each piece's span (here is outside it)
        ang = np.arctan2(c[:, None, 0] * v[..., 1] - c[:, None, 1] * v[..., 0],
                         c[:, None, 0] * v[..., 0] + c[:, None, 1] * v[..., 1])
        rows = np.arange(len(near))
        lo, hi = v[rows, ang.argmin(axis=1)], v[rows, ang.argmax(axis=1)]  # (m, 2) the extreme vertices
        far = np.hypot(v[..., 0], v[..., 1]).max(axis=1) * (1.0 + 1e-9) + 1e-9
        d = targets - here
        length = np.hypot(d[:, 0], d[:, 1])
        # strictly between lo and hi (counter-clockwise, less than half a turn apart): both
        # vertices strictly on either side of the segment's line, with a margin for rounding
        right = d[:, None, 1] * lo[None, :, 0] - d[:, None, 0] * lo[None, :, 1]  # cross(lo, d)
        left = d[:, None, 0] * hi[None, :, 1] - d[:, None, 1] * hi[None, :, 0]  # cross(d, hi)
        tol = SHADOW_MARGIN * length[:, None] * far[None, :]
        through = (right > tol) & (left > tol) & (length[:, None] > far[None, :])
        return through.any(axis=1)

    def _shadow_pieces(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[np.ndarray, float]] | None:
        """The obstacles' round buffers of a hair less than the safety radius that are convex
        (every turn of the ring one way, exactly: one with the smallest dent is left to GEOS),
        in order of their boxes' centre x: (those
        x, vertices (P, V, 2) padded with each one's last vertex, vertex means, (boxes
        (P, 4), the largest half width)). Built once."""
        if "_shadows" in self.__dict__:
            return self.__dict__["_shadows"]
        # Each obstacle grown by a hair less than the safety radius: inside the round buffer,
        # so inside every buffer zone shrunk by TOUCH_M (`_inner`), here or in `grown`.
        radius = self.safety_radius_m - 2.0 * TOUCH_M
        shadows = None
        if self._has_inner and self.raw and radius > 0:
            grown = shapely.buffer(np.array(self.raw, dtype=object), radius, quad_segs=QUAD_SEGS)
            grown = grown[(shapely.get_type_id(grown) == 3) & ~shapely.is_empty(grown)
                          & (shapely.get_num_interior_rings(grown) == 0)]
            coords, ring = shapely.get_coordinates(shapely.get_exterior_ring(grown), return_index=True)
            count = np.bincount(ring, minlength=len(grown))
            first = np.concatenate([[0], np.cumsum(count)[:-1]])
            open_ = np.arange(len(coords)) - first[ring] < count[ring] - 1  # without the closing point
            xy, ring = coords[open_], ring[open_]
            n = count - 1
            start = np.concatenate([[0], np.cumsum(n)[:-1]])
            pos = np.arange(len(xy)) - start[ring]
            nxt = np.where(pos + 1 < n[ring], np.arange(len(xy)) + 1, start[ring])
            e = xy[nxt] - xy
            turn = e[:, 0] * e[nxt, 1] - e[:, 1] * e[nxt, 0]
            convex = (n >= 3) & ((np.minimum.reduceat(turn, start) >= 0.0) | (np.maximum.reduceat(turn, start) <= 0.0))
            convex &= shapely.area(grown) > 0
            keep = np.flatnonzero(convex)
            if len(keep):
                width = int(n[keep].max())
                at = start[keep][:, None] + np.minimum(np.arange(width)[None, :], n[keep][:, None] - 1)
                verts = xy[at]  # (P, width, 2), a short ring repeating its last vertex
                centres = np.add.reduceat(xy, start)[keep] / n[keep][:, None]
                boxes = np.concatenate([verts.min(axis=1), verts.max(axis=1)], axis=1)
                mid = 0.5 * (boxes[:, 0] + boxes[:, 2])
                order = np.argsort(mid, kind="stable")
                half = float(np.max(boxes[:, 2] - boxes[:, 0])) / 2.0
                shadows = (mid[order], verts[order], centres[order], (boxes[order], half))
        self.__dict__["_shadows"] = shadows
        return shadows

    def _pieces_blocked(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        coords = np.empty((len(a), 2, 2))
        coords[:, 0], coords[:, 1] = a, b
        lines = shapely.linestrings(coords)
        bad = ~shapely.covers(self._outer, lines)
        if self._has_inner:
            free = ~bad
            bad[free] = shapely.intersects(self._inner, lines[free])
        return bad

    def segment_ok(self, a: np.ndarray, b: np.ndarray) -> bool:
        """One segment a -> b, as `segments_ok` but without its array handling (the
        visibility search tests one edge at a time, tens of thousands of them)."""
        ends = np.array([[a, b]], dtype=float)
        status = self._clearance().status(ends, TOUCH_M)[0]
        if status >= 0:
            return bool(status)
        line = shapely.linestrings(ends[0])
        if not shapely.covers(self._outer, line):
            return False
        return self._inner.is_empty or not shapely.intersects(self._inner, line)

    def points_free(self, xy: np.ndarray) -> np.ndarray:
        xy = np.atleast_2d(xy)
        return shapely.contains_xy(self.free, xy[:, 0], xy[:, 1])

    def polyline_ok(self, xy: np.ndarray) -> bool:
        return bool(np.all(self.segments_ok(xy[:-1], xy[1:])))

    def check_endpoint(self, xy: tuple[float, float], latlon: tuple[float, float], what: str) -> None:
        """PlanError when a start/goal is outside the boundary or inside a buffer zone."""
        where = f"{what} {latlon[0]:.7f}, {latlon[1]:.7f}"
        p = Point(xy)
        if not self.boundary.covers(p):
            raise PlanError(f"{where} is outside the map boundary")
        for poly, name in zip(self.raw, self.names, strict=True):
            if poly.covers(p):
                raise PlanError(f"{where} is inside obstacle '{name}'")
        if not self._inner.is_empty and self._inner.contains(p):
            dist, name = min((poly.distance(p), name) for poly, name in zip(self.raw, self.names, strict=True))
            raise PlanError(
                f"{where} is inside the {self.safety_radius_m:g} m buffer zone of obstacle '{name}' "
                f"({dist:.1f} m away)"
            )


def merged_zones(zones: np.ndarray, whole_union_up_to: int = 0) -> list[Polygon]:
    """The union of `zones` (valid polygons) as its disjoint polygons: the zones that meet, directly
    or through others, united cluster by cluster (an STRtree finds the pairs that meet).
    union_all of a whole city unites the disjoint clusters with each other too, about three
    times the cost; the union of the clusters' unions is the same set (its vertices a
    picometre apart where GEOS nodes in another order). A zone that meets no other is kept as
    it is (when valid) rather than redrawn by the union: the same ring, started at another
    vertex. Up to `whole_union_up_to` clusters, the parts of union_all of all of them."""
    zones = zones[~shapely.is_empty(zones)] if len(zones) else zones
    if len(zones) == 0:
        return []
    if len(zones) <= whole_union_up_to:  # no more clusters than zones (the components cost a millisecond)
        return [g for g in shapely.get_parts(shapely.union_all(zones)) if not g.is_empty]
    pairs = shapely.STRtree(zones).query(zones, predicate="intersects")
    count, cluster = connected_components(
        coo_matrix((np.ones(pairs.shape[1]), (pairs[0], pairs[1])), shape=(len(zones), len(zones))), directed=False)
    if count <= whole_union_up_to:
        return [g for g in shapely.get_parts(shapely.union_all(zones)) if not g.is_empty]
    size = np.bincount(cluster, minlength=count)
    alone = (size[cluster] == 1) & (shapely.get_type_id(zones) == 3)
    order = np.argsort(cluster, kind="stable")
    bounds = np.searchsorted(cluster[order], np.arange(count + 1))
    out: list[Polygon] = []
    for c in range(count):
        members = order[bounds[c]:bounds[c + 1]]
        if len(members) == 1 and alone[members[0]]:
            out.append(zones[members[0]])
        else:
            united = shapely.get_parts(shapely.union_all(zones[members]))
            out.extend(g for g in united if g.geom_type == "Polygon" and not g.is_empty)
    return out


def _as_one(pieces: list[Polygon]) -> BaseGeometry:
    """The zones as one geometry: nothing, the one polygon, or their multipolygon."""
    if not pieces:
        return Polygon()
    return pieces[0] if len(pieces) == 1 else shapely.multipolygons(np.array(pieces, dtype=object))


def _shrunk(pieces: list[Polygon], by_m: float) -> BaseGeometry:
    """The buffer zones each shrunk by `by_m`, as one geometry. Each zone on its own: GEOS
    nodes the offset curves of a multipolygon's parts all together, about ten times the cost
    on a city. The zones are disjoint, so this is the same shrunk area but for the round arcs
    at their inner corners, drawn with fewer vertices (a few micrometres less deep than
    TOUCH_M); no route uses these vertices (the zones' own are those of `pieces`)."""
    parts = shapely.get_parts(shapely.buffer(np.array(pieces, dtype=object), -by_m))
    parts = parts[~shapely.is_empty(parts)]
    return shapely.multipolygons(parts) if len(parts) else Polygon()


def _rows(xy: ArrayLike) -> np.ndarray:
    """Points as an (N, 2) float array (one point: one row)."""
    xy = np.asarray(xy, dtype=float)
    return xy[None, :] if xy.ndim == 1 else xy
