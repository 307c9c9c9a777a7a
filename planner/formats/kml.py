"""KML export for Google Earth (as the paper's figure 18): obstacles, boundary, routes."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING
from xml.sax.saxutils import escape

from shapely.geometry import Polygon

from planner.formats.atomic import atomic_write_text
from planner.maps import ObstacleMap

if TYPE_CHECKING:  # the types only: writing a file needs none of the planning modules loaded
    from planner.plan import PlanResult
    from planner.route import Route

# KML colours are aabbggrr.
STYLES = {
    "obstacle": ("7f00ffff", "ff00ffff"),  # yellow, as the paper's imaginary obstacles
    "boundary": ("00000000", "ffffffff"),
    "spp": (None, "ffb4771f"),
    "eepp": (None, "ff2ca02c"),
    "visibility": (None, "ff7f7f7f"),
    "spp_smoothed": (None, "ffe8c7ae"),
    "eepp_smoothed": (None, "ff8adf98"),
}


def _ring(coords: Iterable[tuple[float, ...]]) -> str:
    return " ".join(f"{lon:.8f},{lat:.8f},0" for lon, lat in coords)


def _polygon(poly: Polygon) -> str:
    inner = "".join(
        f"<innerBoundaryIs><LinearRing><coordinates>{_ring(r.coords)}</coordinates></LinearRing></innerBoundaryIs>"
        for r in poly.interiors
    )
    return (f"<Polygon><outerBoundaryIs><LinearRing><coordinates>{_ring(poly.exterior.coords)}"
            f"</coordinates></LinearRing></outerBoundaryIs>{inner}</Polygon>")


def kml_document(m: ObstacleMap, routes: Mapping[str, Route]) -> str:
    styles = []
    for name, (fill, line) in STYLES.items():
        poly = f"<PolyStyle><color>{fill}</color></PolyStyle>" if fill else ""
        styles.append(f'<Style id="{name}"><LineStyle><color>{line}</color><width>3</width></LineStyle>{poly}</Style>')
    marks = [f"<Placemark><name>boundary</name><styleUrl>#boundary</styleUrl>{_polygon(m.boundary)}</Placemark>"]
    for i, poly in enumerate(m.obstacles):
        name = m.obstacle_names[i] if i < len(m.obstacle_names) else f"obstacle {i}"
        marks.append(f"<Placemark><name>{escape(name)}</name><styleUrl>#obstacle</styleUrl>{_polygon(poly)}</Placemark>")
    for name, point in (("takeoff", m.takeoff), ("landing", m.landing)):
        if point is not None:
            marks.append(f"<Placemark><name>{name}</name><Point><coordinates>{point[1]:.8f},{point[0]:.8f},0"
                         "</coordinates></Point></Placemark>")
    for name, route in routes.items():
        coords = " ".join(f"{lon:.8f},{lat:.8f},{alt:.2f}" for lat, lon, alt in route.gps)
        desc = f"{route.distance_m:.1f} m, {route.time_s:.0f} s, {route.energy_wh:.2f} Wh ({route.model.name} model)"
        marks.append(
            f"<Placemark><name>{escape(name)}</name><description>{escape(desc)}</description>"
            f'<styleUrl>#{name if name in STYLES else "spp"}</styleUrl>'
            f"<LineString><altitudeMode>relativeToGround</altitudeMode><coordinates>{coords}</coordinates></LineString></Placemark>"
        )
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<kml xmlns="http://www.opengis.net/kml/2.2"><Document>'
            f"<name>{escape(m.name or 'eepp routes')}</name>" + "".join(styles) + "".join(marks) + "</Document></kml>\n")


def write_kml(path: str | Path, m: ObstacleMap, routes: Mapping[str, Route]) -> Path:
    return atomic_write_text(path, kml_document(m, routes))


def write_routes(result: PlanResult, path: str | Path) -> Path:
    """A PlanResult's map and every route as one KML file for Google Earth."""
    return write_kml(path, result.map, result.routes())
