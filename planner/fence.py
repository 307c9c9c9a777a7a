"""The plan's free space as a MAVLink geofence: the map's boundary as an inclusion polygon,
the obstacles grown (merged) as exclusion polygons: by the safety radius the planner keeps,
less the acceptance radius the vehicle cuts corners by (`plan_fence`).

One mission item per vertex (MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION / _EXCLUSION,
param1 = the polygon's vertex count, frame GLOBAL, z 0), as QGroundControl uploads a
.plan's geoFence and PX4 stores it. Polygons are (lat, lon) vertex lists, not closed: the
form `planner.formats.plan.plan_dict` writes into a .plan's geoFence.

Planned routes run along the safety radius (touching is allowed), and a vertex is sent
rounded to 1e-7 degree (about 1 cm): an exclusion drawn exactly at the radius would put a
route's corners inside it half the time. So exclusions are drawn EDGE_MARGIN_M inside the
radius and the inclusion that much outside the boundary (mitred: no vertices added).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import TYPE_CHECKING

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon

from planner.freespace import QUAD_SEGS
from planner.geo import LocalFrame

if TYPE_CHECKING:
    from planner.mission import Mission
    from planner.plan import PlanResult

MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION = 5001
MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION = 5002
MAV_FRAME_GLOBAL = 0
EDGE_MARGIN_M = 0.05
# Fence items PX4 stores: 64 accepted, 65 refused (MAV_MISSION_NO_SPACE), seen on PX4 SITL
# (SIH quadrotor, /work/shared/px4-sitl) with one polygon and with several.
PX4_FENCE_ITEMS_MAX = 64

LatLon = tuple[float, float]


@dataclass(frozen=True)
class FenceItem:
    """One fence vertex as MISSION_ITEM_INT carries it (mission_type FENCE)."""

    seq: int
    command: int
    vertex_count: int  # param1
    x: int  # latitude, degrees * 1e7
    y: int  # longitude, degrees * 1e7
    frame: int = MAV_FRAME_GLOBAL

    @property
    def inclusion(self) -> bool:
        return self.command == MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION


@dataclass(frozen=True)
class Fence:
    """Polygons in (lat, lon), open rings."""

    inclusion: list[LatLon] | None
    exclusions: list[list[LatLon]]

    def items(self) -> list[FenceItem]:
        """The fence items in upload order, numbered from 0: the inclusion, then each exclusion."""
        polygons: list[tuple[int, Sequence[LatLon]]] = []
        if self.inclusion is not None:
            polygons.append((MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, self.inclusion))
        polygons += [(MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, p) for p in self.exclusions]
        items: list[FenceItem] = []
        for command, poly in polygons:
            if len(poly) < 3:
                raise ValueError(f"a fence polygon needs at least 3 vertices, this one has {len(poly)}")
            for lat, lon in poly:
                items.append(FenceItem(len(items), command, len(poly),
                                       int(round(lat * 1e7)), int(round(lon * 1e7))))
        return items


def polygons_from_items(items: Sequence[FenceItem]) -> Fence:
    """The inverse of `Fence.items` (what a vehicle hands back), checking that every
    polygon has as many vertices as its items say; ValueError otherwise."""
    inclusion: list[LatLon] | None = None
    exclusions: list[list[LatLon]] = []
    i = 0
    while i < len(items):
        first = items[i]
        n = first.vertex_count
        group = items[i:i + n]
        if n < 3 or len(group) < n or any(it.command != first.command or it.vertex_count != n for it in group):
            raise ValueError(f"fence item {first.seq}: a polygon of {n} vertices is not followed by "
                             f"{n} items of command {first.command}")
        poly = [(it.x * 1e-7, it.y * 1e-7) for it in group]
        if first.inclusion:
            if inclusion is not None:
                raise ValueError(f"fence item {first.seq}: a second inclusion polygon (only one is made)")
            inclusion = poly
        else:
            exclusions.append(poly)
        i += n
    return Fence(inclusion, exclusions)


def _ring_latlon(poly: Polygon, frame: LocalFrame) -> list[LatLon]:
    xy = np.asarray(poly.exterior.coords)[:-1]
    return [(float(lat), float(lon)) for lat, lon in frame.xy_to_latlon(xy)]


def _largest(geom: object) -> Polygon | None:
    parts = [g for g in getattr(geom, "geoms", [geom]) if isinstance(g, Polygon) and not g.is_empty]
    return max(parts, key=lambda g: g.area) if parts else None


def fence_from_free_space(boundary: Polygon, obstacles: Sequence[Polygon], safety_radius_m: float,
                          frame: LocalFrame, margin_m: float = EDGE_MARGIN_M,
                          max_items: int = PX4_FENCE_ITEMS_MAX) -> Fence:
    """The fence of a map in local metres: its boundary, and its obstacles as drawn grown
    by the safety radius and merged (`planner.freespace.FreeSpace`'s boundary, raw and
    safety_radius_m), in at most `max_items` vertices.

    Every route keeps at least the safety radius from every obstacle (the paper's routes
    keep the larger circumscribed buffer): the exclusions are the round buffers drawn from
    inside (vertices on the circle, chords within it), so no planned route enters them.
    To fit the vehicle's fence store the arcs get fewer chords (3, 2, then 1 per quarter
    circle: still inside the circle, still around the obstacle), and as a last resort the
    obstacles are fenced as drawn (no safety margin); more vertices than that -> ValueError.
    A buffer's holes (free space ringed by obstacles) are kept out with it: a polygon
    fence has no holes."""
    grown = _largest(boundary.buffer(margin_m, join_style="mitre")) if margin_m > 0 else boundary
    inclusion = _ring_latlon(grown, frame) if grown is not None else None
    radius = max(safety_radius_m - margin_m, 0.0)
    for quad_segs in (QUAD_SEGS, 2, 1, 0):
        exclusions = _exclusions(obstacles, radius if quad_segs else 0.0, max(quad_segs, 1), frame)
        fence = Fence(inclusion, exclusions)
        count = len(inclusion or []) + sum(len(p) for p in exclusions)
        if count <= max_items:
            return fence
    raise ValueError(f"the map's geofence needs {count} vertices even with its obstacles as drawn; "
                     f"the vehicle stores at most {max_items} (fly with --no-fence, or a simpler map)")


def _exclusions(obstacles: Sequence[Polygon], radius_m: float, quad_segs: int,
                frame: LocalFrame) -> list[list[LatLon]]:
    buffers = [o.buffer(radius_m, quad_segs=quad_segs) if radius_m > 0 else o for o in obstacles]
    merged = shapely.union_all(buffers) if buffers else Polygon()
    # union_all leaves collinear vertices where buffers met: they cost fence items for nothing
    return [_ring_latlon(Polygon(piece.exterior).simplify(0.0), frame)
            for piece in getattr(merged, "geoms", [merged])
            if isinstance(piece, Polygon) and not piece.is_empty]


def plan_fence(result: PlanResult, max_items: int = PX4_FENCE_ITEMS_MAX) -> Fence:
    """The fence of a plan: its map's boundary, and its obstacles as drawn.

    The planner keeps the safety radius; the fence is the autopilot's hard limit round the
    obstacle itself. A fence nearer the route trips the autopilot: grown by the safety
    radius less the acceptance radius (3 m, leaving 2 m to the route), PX4 SITL flying the
    demo EEPP said "Geofence: approaching or outside geofence" (its breach prediction,
    GF_PREDICT, looks ahead by its braking distance), took the failsafe and landed where it
    was; at the full radius the built-in vehicle, which turns inside NAV_ACC_RAD, was held
    4.33 m from an obstacle. As drawn, both routes were flown through on PX4 SITL."""
    free = result.free
    return fence_from_free_space(free.boundary, free.raw, 0.0, free.frame, max_items=max_items)


def plan_fence_or_why(result: PlanResult) -> tuple[Fence | None, str | None]:
    """`plan_fence(result)`, or None and why there is none (more vertices than the vehicle
    stores): each caller says it its own way (a warning, an error line, a .plan without)."""
    try:
        return plan_fence(result), None
    except ValueError as exc:
        return None, str(exc)


# A leg that only grazes a fence polygon is not refused: planned routes run along the safety
# radius and a vertex is rounded to about 1 cm when sent (see EDGE_MARGIN_M).
LEG_GRAZE_M = 0.01


@dataclass(frozen=True)
class LegCrossing:
    """A straight leg of a mission that leaves the fence: items `start` -> `end` (mission
    sequence numbers, from 0), through exclusion `exclusion` (its index in `Fence.exclusions`)
    or out of the inclusion (`exclusion` None), `inside_m` metres of it outside the fence."""

    start: int
    end: int
    exclusion: int | None
    centre: LatLon  # of the exclusion crossed (or of the inclusion left)
    inside_m: float

    def line(self) -> str:
        """One line for the operator, numbering items from 1 as PX4 and QGroundControl do."""
        where = (f"geofence exclusion {self.exclusion + 1} (the obstacle at "
                 f"{self.centre[0]:.6f}, {self.centre[1]:.6f})" if self.exclusion is not None
                 else "the geofence inclusion (the map's boundary)")
        verb = "crosses" if self.exclusion is not None else "leaves"
        leg = (f"the way from where the vehicle is to item {self.end + 1}" if self.start == FROM_VEHICLE
               else f"mission leg from item {self.start + 1} to item {self.end + 1}")
        return f"{leg} {verb} {where} for {self.inside_m:.1f} m"


FROM_VEHICLE = -1  # LegCrossing.start of the way from the vehicle's position to the first item


def leg_crossings(mission: Mission, fence: Fence, vehicle: LatLon | None = None) -> list[LegCrossing]:
    """Every straight leg between consecutive positioned items of `mission` that enters an
    exclusion of `fence` or leaves its inclusion by more than LEG_GRAZE_M; with `vehicle`
    (where it is), the way from there to the first item too: a vehicle landed elsewhere
    (the end of its last mission) flies that straight (seen on PX4 SITL: its breach
    prediction stopped it). Neither PX4 nor the built-in vehicle checks legs before flight
    (only the items): such a leg is flown until the breach, then GF_ACTION. A takeoff at
    0, 0 is taken where the vehicle is (at the mission's home if not given)."""
    frame = LocalFrame(mission.home_lat, mission.home_lon)
    points: list[tuple[int, tuple[float, float]]] = []
    if vehicle is not None:
        x, y = frame.to_local(*vehicle)
        points.append((FROM_VEHICLE, (float(x), float(y))))
    for seq, it in mission.positions():
        lat, lon = ((vehicle or (mission.home_lat, mission.home_lon)) if (it.lat, it.lon) == (0.0, 0.0)
                    else (it.lat, it.lon))
        x, y = frame.to_local(lat, lon)
        points.append((seq, (float(x), float(y))))
    if len(points) < 2:
        return []

    def local(poly: Sequence[LatLon]) -> Polygon:
        return Polygon(frame.latlon_to_xy(np.asarray(poly, dtype=float)))

    zones = [(i, local(p), p) for i, p in enumerate(fence.exclusions)]
    inside = local(fence.inclusion) if fence.inclusion is not None else None
    found: list[LegCrossing] = []
    for (a, pa), (b, pb) in pairwise(points):
        if pa == pb:
            continue
        leg = LineString([pa, pb])
        if inside is not None:
            out = leg.difference(inside).length
            if out > LEG_GRAZE_M:
                found.append(LegCrossing(a, b, None, _centre(fence.inclusion), out))
        for i, zone, poly in zones:
            cut = leg.intersection(zone).length
            if cut > LEG_GRAZE_M:
                found.append(LegCrossing(a, b, i, _centre(poly), cut))
    return found


def _centre(poly: Sequence[LatLon] | None) -> LatLon:
    pts = np.asarray(poly or [(0.0, 0.0)], dtype=float)
    return float(pts[:, 0].mean()), float(pts[:, 1].mean())
