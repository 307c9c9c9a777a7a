"""Obstacle maps: the operating area (boundary) and obstacle polygons in WGS84.

Readers: GeoJSON (a FeatureCollection; the polygon feature with `"role": "boundary"` in
its properties is the operating area, every other polygon an obstacle; Point features with
`"role": "takeoff"` / `"landing"` give default endpoints), KML as Google Earth saves it
(`Placemark/Polygon/outerBoundaryIs/LinearRing/coordinates`; the placemark named
`boundary`, or with ExtendedData role=boundary, is the area) and georeferenced images
(planner.imagemap). `load_map("demo")` is the bundled demo crossing.

Polygons are shapely geometries in (lon, lat) order, as GeoJSON and KML write them.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import shapely
import shapely.errors
from shapely.geometry import Polygon, shape
from shapely.validation import explain_validity

from planner.errors import PlanError

DEMO = "demo"
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
EXPORT_ONLY_ROLES = ("route", "buffer")


@dataclass
class ObstacleMap:
    boundary: Polygon
    obstacles: list[Polygon]
    source: str
    name: str = ""
    takeoff: tuple[float, float] | None = None  # (lat, lon)
    landing: tuple[float, float] | None = None
    obstacle_names: list[str] = field(default_factory=list)


def load_map(source: str | Path, **image_options: Any) -> ObstacleMap:
    """Read a map file (GeoJSON, KML or georeferenced image) or the word `demo`."""
    if str(source) == DEMO:
        ref = resources.files("planner.data.maps").joinpath("demo.geojson")
        return parse_geojson(ref.read_text(encoding="utf-8"), "demo map")
    path = Path(source)
    suffix = path.suffix.lower()
    if suffix in IMAGE_SUFFIXES:
        from planner.imagemap import load_image_map

        return load_image_map(path, **image_options)
    if image_options and any(v is not None for v in image_options.values()):
        raise PlanError(f"{path}: image options given but the map is not an image")
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise PlanError(f"{path}: cannot read the map ({exc.strerror})") from exc
    except UnicodeDecodeError as exc:
        raise PlanError(f"{path}: not a text map file ({exc.reason})") from exc
    if suffix in (".geojson", ".json"):
        return parse_geojson(text, str(path))
    if suffix == ".kml":
        return parse_kml(text, str(path))
    raise PlanError(f"{path}: unknown map type '{suffix}' (use .geojson, .kml, .png or .jpg)")


def parse_geojson(text: str, source: str) -> ObstacleMap:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PlanError(f"{source}: not valid JSON (line {exc.lineno}: {exc.msg})") from exc
    if not isinstance(data, dict) or data.get("type") != "FeatureCollection":
        raise PlanError(f"{source}: not a GeoJSON FeatureCollection")
    features = data.get("features")
    if not isinstance(features, list):
        raise PlanError(f"{source}: FeatureCollection without a 'features' list")
    props = data.get("properties") or {}
    boundary, obstacles, names = None, [], []
    takeoff = _latlon_prop(props.get("takeoff"), f"{source}: properties.takeoff")
    landing = _latlon_prop(props.get("landing"), f"{source}: properties.landing")
    for i, feat in enumerate(features):
        where = f"{source}: feature {i}"
        if not isinstance(feat, dict) or not isinstance(feat.get("geometry"), dict):
            raise PlanError(f"{where}: not a GeoJSON Feature with a geometry")
        fprops = feat.get("properties") or {}
        role = fprops.get("role", "obstacle")
        name = str(fprops.get("name", "boundary" if role == "boundary" else f"obstacle {i}"))
        gtype = feat["geometry"].get("type")
        if role in EXPORT_ONLY_ROLES:
            continue  # routes and buffer zones of our own export: not part of the map
        if gtype == "Point" and role in ("takeoff", "landing"):
            coords = feat["geometry"].get("coordinates")
            point = _latlon_prop(coords[1::-1] if isinstance(coords, list) else None, where)
            if role == "takeoff":
                takeoff = point
            else:
                landing = point
            continue
        if gtype not in ("Polygon", "MultiPolygon"):
            raise PlanError(f"{where}: {gtype} is not a polygon (obstacles and the boundary are polygons)")
        _check_rings(feat["geometry"].get("coordinates"), gtype, f"{where} ({name})")
        try:
            geom = shape(feat["geometry"])
        except (ValueError, TypeError, AttributeError, IndexError, shapely.errors.GEOSException) as exc:
            raise PlanError(f"{where}: unparsable polygon ({exc})") from exc
        polys = _valid_polygons(geom, f"{where} ({name})")
        if role == "boundary":
            if boundary is not None or len(polys) != 1:
                raise PlanError(f"{where}: there must be exactly one boundary polygon")
            boundary = polys[0]
        elif role == "obstacle":
            obstacles.extend(polys)
            names.extend([name] * len(polys))
        else:
            raise PlanError(f"{where}: unknown role '{role}' (boundary, obstacle, takeoff, landing, route, buffer)")
    if boundary is None:
        raise PlanError(f'{source}: no boundary polygon (a feature with "role": "boundary")')
    return ObstacleMap(boundary, obstacles, source, str(props.get("name", "")), takeoff, landing, names)


KML_NS = "{http://www.opengis.net/kml/2.2}"


def parse_kml(text: str, source: str) -> ObstacleMap:
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise PlanError(f"{source}: not valid KML/XML ({exc})") from exc
    ns = KML_NS if root.tag.startswith(KML_NS) else ""
    boundary, obstacles, names = None, [], []
    ends: dict[str, tuple[float, float]] = {}
    for i, placemark in enumerate(root.iter(f"{ns}Placemark")):
        name = (placemark.findtext(f"{ns}name") or f"placemark {i}").strip()
        role = "boundary" if name.lower() == "boundary" else "obstacle"
        for data in placemark.iter(f"{ns}Data"):
            if data.get("name") == "role":
                role = (data.findtext(f"{ns}value") or "").strip() or role
        where = f"{source}: placemark {i} ({name})"
        point = placemark.find(f"{ns}Point/{ns}coordinates")
        if name.lower() in ("takeoff", "landing") and point is not None:
            lon, lat = _kml_coord(point.text or "", where)
            ends[name.lower()] = (lat, lon)
            continue
        polys: list[Polygon] = []
        for poly in placemark.iter(f"{ns}Polygon"):
            outer = poly.find(f"{ns}outerBoundaryIs/{ns}LinearRing/{ns}coordinates")
            if outer is None:
                raise PlanError(f"{where}: Polygon without outerBoundaryIs coordinates")
            holes = [
                _kml_ring(c.text, where)
                for c in poly.findall(f"{ns}innerBoundaryIs/{ns}LinearRing/{ns}coordinates")
            ]
            try:
                geom = Polygon(_kml_ring(outer.text, where), holes)
            except ValueError as exc:
                raise PlanError(f"{where}: unparsable polygon ({exc})") from exc
            polys.extend(_valid_polygons(geom, where))
        if not polys:
            continue  # points, paths and folders' own styling: not obstacles
        if role == "boundary":
            if boundary is not None or len(polys) != 1:
                raise PlanError(f"{where}: there must be exactly one boundary polygon")
            boundary = polys[0]
        else:
            obstacles.extend(polys)
            names.extend([name] * len(polys))
    if boundary is None:
        raise PlanError(f"{source}: no boundary polygon (a placemark named 'boundary')")
    return ObstacleMap(boundary, obstacles, source, "", ends.get("takeoff"), ends.get("landing"), names)


def _kml_coord(token: str, where: str) -> tuple[float, float]:
    parts = token.strip().split(",")
    try:
        lon, lat = float(parts[0]), float(parts[1])
    except (ValueError, IndexError) as exc:
        raise PlanError(f"{where}: bad KML coordinate '{token.strip()}' (lon,lat[,alt])") from exc
    if not (-180 <= lon <= 180 and -90 <= lat <= 90):  # NaN fails this too
        raise PlanError(f"{where}: coordinate '{token.strip()}' outside longitude/latitude range")
    return lon, lat


def _kml_ring(text: str | None, where: str) -> list[tuple[float, float]]:
    points = [_kml_coord(token, where) for token in (text or "").split()]
    if len(points) < 3:
        raise PlanError(f"{where}: a polygon ring needs at least 3 points")
    return points


def _check_rings(coords: Any, gtype: str, where: str) -> None:
    """Every vertex a finite [lon, lat(, alt)] in range, before shapely sees it.

    shapely turns a NaN in a ring's first vertex into "ring not closed" deep inside GEOS
    (an internal error to the user); checking here names the feature, ring and vertex.
    """
    polygons = [coords] if gtype == "Polygon" else coords
    if not isinstance(polygons, list):
        raise PlanError(f"{where}: {gtype} coordinates must be a list")
    for p, rings in enumerate(polygons):
        if not isinstance(rings, list) or not rings:
            raise PlanError(f"{where}: polygon {p}: expected a list of rings")
        for r, ring in enumerate(rings):
            if not isinstance(ring, list):
                raise PlanError(f"{where}: polygon {p} ring {r}: expected a list of [lon, lat]")
            for v, pos in enumerate(ring):
                at = f"{where}: polygon {p} ring {r} vertex {v}"
                if not (isinstance(pos, list) and 2 <= len(pos) <= 3
                        and all(isinstance(c, int | float) and not isinstance(c, bool) for c in pos)):
                    raise PlanError(f"{at}: expected [lon, lat], got {json.dumps(pos)[:40]}")
                if not all(math.isfinite(c) for c in pos):
                    raise PlanError(f"{at}: {pos} is not a finite number")
                lon, lat = pos[0], pos[1]
                if not (-180 <= lon <= 180 and -90 <= lat <= 90):
                    raise PlanError(f"{at}: {lon}, {lat} is outside longitude/latitude range (lon, lat order?)")


def _valid_polygons(geom: Any, where: str) -> list[Polygon]:
    if geom.is_empty:
        raise PlanError(f"{where}: empty polygon")
    polys = list(geom.geoms) if geom.geom_type == "MultiPolygon" else [geom]
    for p in polys:
        minx, miny, maxx, maxy = p.bounds
        if not (-180 <= minx and maxx <= 180 and -90 <= miny and maxy <= 90):
            raise PlanError(f"{where}: coordinates outside longitude/latitude range (lon, lat order?)")
        if not p.is_valid:
            raise PlanError(f"{where}: invalid polygon: {explain_validity(p)}")
        if p.area <= 0:
            raise PlanError(f"{where}: polygon has no area")
    return polys


def _latlon_prop(value: Any, where: str) -> tuple[float, float] | None:
    if value is None:
        return None
    try:
        lat, lon = float(value[0]), float(value[1])
    except (TypeError, ValueError, IndexError) as exc:
        raise PlanError(f"{where}: expected [lat, lon]") from exc
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise PlanError(f"{where}: {lat}, {lon} is not a latitude, longitude")
    return lat, lon


def obstacles_geojson_features(m: ObstacleMap) -> list[dict[str, Any]]:
    """The map as GeoJSON features (boundary first), for export beside routes."""
    feats = [{"type": "Feature", "properties": {"role": "boundary", "name": "boundary"},
              "geometry": shapely.geometry.mapping(m.boundary)}]
    for i, poly in enumerate(m.obstacles):
        name = m.obstacle_names[i] if i < len(m.obstacle_names) else f"obstacle {i}"
        feats.append({"type": "Feature", "properties": {"role": "obstacle", "name": name},
                      "geometry": shapely.geometry.mapping(poly)})
    return feats
