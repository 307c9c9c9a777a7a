"""GeoJSON export of the map (boundary, obstacles, buffer zones) and the planned routes."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely
from shapely.geometry import Polygon, mapping

from planner.formats.atomic import atomic_write_text
from planner.maps import ObstacleMap, obstacles_geojson_features

if TYPE_CHECKING:  # the types only: writing a file needs none of the planning modules loaded
    from planner.freespace import FreeSpace
    from planner.plan import PlanResult
    from planner.route import Route

ROUTE_COLORS = {"spp": "#1f77b4", "eepp": "#2ca02c", "visibility": "#7f7f7f",
                "spp_smoothed": "#aec7e8", "eepp_smoothed": "#98df8a"}


def routes_feature_collection(m: ObstacleMap, routes: Mapping[str, Route],
                              buffers_lonlat: list[Polygon] | None = None) -> dict[str, Any]:
    """Features: boundary, obstacles, buffer zones (if given), one LineString per route."""
    feats = obstacles_geojson_features(m)
    for poly in buffers_lonlat or []:
        feats.append({"type": "Feature", "properties": {"role": "buffer"}, "geometry": mapping(poly)})
    for name, route in routes.items():
        gps = route.gps
        feats.append({
            "type": "Feature",
            "properties": {"role": "route", "name": name, "stroke": ROUTE_COLORS.get(name, "#d62728"),
                           **{k: v for k, v in route.summary().items() if k != "name"}},
            "geometry": {"type": "LineString",
                         "coordinates": [[round(float(lon), 8), round(float(lat), 8), float(alt)] for lat, lon, alt in gps]},
        })
    props: dict[str, Any] = {"name": m.name}
    if m.takeoff:
        props["takeoff"] = list(m.takeoff)
    if m.landing:
        props["landing"] = list(m.landing)
    return {"type": "FeatureCollection", "properties": props, "features": feats}


def _jsonable(obj: object) -> Any:
    if isinstance(obj, np.ndarray | np.generic):
        return obj.tolist()
    raise TypeError(type(obj).__name__)


def write_geojson(path: str | Path, m: ObstacleMap, routes: Mapping[str, Route],
                  buffers_lonlat: list[Polygon] | None = None) -> Path:
    doc = routes_feature_collection(m, routes, buffers_lonlat)
    return atomic_write_text(path, json.dumps(doc, default=_jsonable) + "\n")


def buffers_to_lonlat(free: FreeSpace) -> list[Polygon]:
    """The merged buffer zones of a FreeSpace, back in (lon, lat)."""
    frame = free.frame
    return [shapely.transform(p, lambda c: frame.xy_to_latlon(c)[:, ::-1]) for p in free.pieces]


def write_routes(result: PlanResult, path: str | Path) -> Path:
    """A PlanResult's map, buffer zones and every route as one GeoJSON file."""
    return write_geojson(path, result.map, result.routes(), buffers_to_lonlat(result.free))
