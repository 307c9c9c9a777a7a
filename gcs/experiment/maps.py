"""Seeded random obstacle maps for the ranking study.

A map is a rectangular boundary, a start on its west side, a goal on its east side and
10-16 random star-shaped polygon obstacles (fewer when they do not fit), most of them across
the straight line between start and goal so that both routes have to bend, with passages
between them wider than the planner's safety buffers. Maps are built in a local metric frame
(x east, y north, metres, origin at the start) and converted to the same GeoJSON the
planner reads from a file, so a random map goes through exactly the planner's input path.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from shapely.geometry import Point, Polygon, box
from shapely.ops import unary_union

from planner.geo import LocalFrame
from planner.maps import ObstacleMap, parse_geojson

DEFAULT_ORIGIN = (35.0, 126.5)  # south-west Korea, open ground; any origin works


@dataclass(frozen=True)
class RandomMap:
    """One generated map in local metres; `origin_latlon` is where (0, 0) is on Earth."""

    seed: int
    boundary: Polygon
    obstacles: tuple[Polygon, ...]
    start_xy: tuple[float, float]
    goal_xy: tuple[float, float]
    origin_latlon: tuple[float, float]

    @property
    def name(self) -> str:
        return f"random-{self.seed}"


def _star_polygon(rng: np.random.Generator, centre: tuple[float, float], radius: float) -> Polygon:
    """A random simple polygon: vertices at sorted angles with jittered radii."""
    n = int(rng.integers(5, 10))
    angles = np.sort(rng.uniform(0.0, 2.0 * math.pi, n))
    radii = radius * rng.uniform(0.55, 1.0, n)
    pts = [(centre[0] + r * math.cos(a), centre[1] + r * math.sin(a)) for a, r in zip(angles, radii, strict=True)]
    poly = Polygon(pts)
    return poly if poly.is_valid else poly.convex_hull


def random_map(
    seed: int,
    *,
    length_m: float = 200.0,
    width_m: float = 140.0,
    n_obstacles: tuple[int, int] = (10, 16),
    clearance_m: float = 10.0,
    radius_m: tuple[float, float] = (8.0, 18.0),
    gap_m: float = 14.0,
    origin_latlon: tuple[float, float] = DEFAULT_ORIGIN,
) -> RandomMap:
    """A map drawn from `seed` (the same seed always gives the same map).

    No obstacle comes within `clearance_m` of start or goal (so the planner's safety buffer
    never swallows an endpoint) and obstacles are at least `gap_m` apart.
    """
    rng = np.random.default_rng(seed)
    margin = 10.0
    boundary = box(-margin, -width_m / 2, length_m + margin, width_m / 2)
    start = (0.0, float(rng.uniform(-0.2, 0.2) * width_m))
    goal = (length_m, float(rng.uniform(-0.2, 0.2) * width_m))
    keep_clear = unary_union([Point(start).buffer(clearance_m), Point(goal).buffer(clearance_m)])
    wanted = int(rng.integers(n_obstacles[0], n_obstacles[1] + 1))
    inner = boundary.buffer(-clearance_m)
    obstacles: list[Polygon] = []
    for _ in range(400):  # bounded: rejection sampling of obstacle placements
        if len(obstacles) >= wanted:
            break
        t = rng.uniform(0.2, 0.8)
        along = (start[0] + t * (goal[0] - start[0]), start[1] + t * (goal[1] - start[1]))
        # most obstacles sit near the straight line, a few elsewhere
        spread = 0.10 if rng.uniform() < 0.75 else 0.35
        centre = (along[0], float(np.clip(along[1] + rng.normal(0.0, spread * width_m), -width_m / 2, width_m / 2)))
        radius = float(rng.uniform(*radius_m))
        poly = _star_polygon(rng, centre, radius)
        if poly.area < 0.3 * math.pi * radius**2:
            continue  # a sliver, not a building
        if poly.intersects(keep_clear) or not inner.contains(poly):
            continue
        if any(poly.distance(o) < gap_m for o in obstacles):
            continue  # leave passages between obstacles wider than the planner's buffers
        obstacles.append(poly)
    return RandomMap(seed, boundary, tuple(obstacles), start, goal, origin_latlon)


def latlon_of(rmap: RandomMap, xy: tuple[float, float]) -> tuple[float, float]:
    """(lat, lon) of a local point of the map."""
    lat, lon = LocalFrame(*rmap.origin_latlon).to_gps(*xy)
    return float(lat), float(lon)


def to_geojson(rmap: RandomMap) -> dict[str, Any]:
    """The map as the planner's GeoJSON: lon, lat order, roles boundary/obstacle/takeoff/landing."""
    frame = LocalFrame(*rmap.origin_latlon)

    def ring(poly: Polygon) -> list[list[float]]:
        xs, ys = poly.exterior.coords.xy
        lats, lons = frame.to_gps(np.asarray(xs), np.asarray(ys))
        return [[float(lo), float(la)] for lo, la in zip(lons, lats, strict=True)]

    def point(xy: tuple[float, float]) -> list[float]:
        lat, lon = frame.to_gps(*xy)
        return [float(lon), float(lat)]

    features = [
        {"type": "Feature", "properties": {"role": "boundary", "name": "operating area"},
         "geometry": {"type": "Polygon", "coordinates": [ring(rmap.boundary)]}},
        {"type": "Feature", "properties": {"role": "takeoff"},
         "geometry": {"type": "Point", "coordinates": point(rmap.start_xy)}},
        {"type": "Feature", "properties": {"role": "landing"},
         "geometry": {"type": "Point", "coordinates": point(rmap.goal_xy)}},
    ]
    for i, obstacle in enumerate(rmap.obstacles):
        features.append(
            {"type": "Feature", "properties": {"role": "obstacle", "name": f"obstacle {i + 1}"},
             "geometry": {"type": "Polygon", "coordinates": [ring(obstacle)]}}
        )
    return {"type": "FeatureCollection", "properties": {"name": rmap.name}, "features": features}


def to_obstacle_map(rmap: RandomMap) -> ObstacleMap:
    """The map read through the planner's own GeoJSON reader, as if from a file."""
    return parse_geojson(json.dumps(to_geojson(rmap)), rmap.name)
