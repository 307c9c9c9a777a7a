"""What the map canvas shows, in the local ENU frame (metres), and how it fits on screen.

`MapScene` is plain data (obstacles, buffer zones, roadmap, routes, markers, the vehicle
and its trail); `Viewport` maps metres to braille dots and back (for mouse picks);
`draw_scene` paints a scene onto a `BrailleCanvas` with a scale bar and a north arrow.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import shapely

from gcs.tui.braille import BrailleCanvas

if TYPE_CHECKING:  # plan_job imports this module; pyproj (planner.geo) is loaded on first use
    from gcs.tui.plan_job import PlanOutcome
    from planner.geo import LocalFrame
    from planner.mission import Mission

STYLES = {
    "boundary": "grey50",
    "obstacle": "bold red3",
    "buffer": "dark_orange3",
    "roadmap": "grey35",
    "spp": "bold dodger_blue1",
    "eepp": "bold green3",
    "trail": "bold magenta",
    "mission": "bold yellow",
    "flight a": "bold cyan",
    "flight b": "bold green3",
    "vehicle": "bold reverse magenta",
    "takeoff": "bold reverse green3",
    "landing": "bold reverse red3",
    "pick": "bold reverse yellow",
    "scale": "white",
    "north": "bold white",
}
ROUTE_NAMES = ("spp", "eepp")


@dataclass
class MapScene:
    """Everything drawable, in ENU metres centred on takeoff."""

    obstacles: list[shapely.Polygon] = field(default_factory=list)
    buffers: list[shapely.Polygon] = field(default_factory=list)
    boundary: shapely.Polygon | None = None
    roadmap: list[np.ndarray] = field(default_factory=list)  # edge polylines, (N, 2) xy
    routes: dict[str, np.ndarray] = field(default_factory=dict)  # name -> (N, 2) xy
    takeoff: tuple[float, float] | None = None
    landing: tuple[float, float] | None = None
    vehicle: tuple[float, float] | None = None
    trail: np.ndarray | None = None  # (N, 2) xy
    mission: np.ndarray | None = None  # (N, 2) xy of the uploaded mission's items
    chosen: str | None = None  # the route drawn last (on top)

    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) of everything in the scene, at least 20 m across."""
        geoms: list[shapely.Geometry] = [*self.obstacles, *self.buffers]
        if self.boundary is not None:
            geoms.append(self.boundary)
        points = [p for p in (self.takeoff, self.landing, self.vehicle) if p is not None]
        for xy in [*self.routes.values(), *([] if self.mission is None else [self.mission])]:
            points.extend(map(tuple, np.asarray(xy)[:, :2]))
        if geoms:
            x0, y0, x1, y1 = shapely.GeometryCollection(geoms).bounds
            points += [(x0, y0), (x1, y1)]
        if not points:
            return (-50.0, -50.0, 50.0, 50.0)
        arr = np.asarray(points, dtype=float)
        (x0, y0), (x1, y1) = arr.min(axis=0), arr.max(axis=0)
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        half_w, half_h = max(10.0, (x1 - x0) / 2), max(10.0, (y1 - y0) / 2)
        return (cx - half_w, cy - half_h, cx + half_w, cy + half_h)


@dataclass(frozen=True)
class Viewport:
    """A uniform scale from metres to dots, centred, y up in the world and down on screen."""

    metres_per_dot: float
    centre_x: float
    centre_y: float
    dot_width: int
    dot_height: int

    @classmethod
    def fit(cls, extent: tuple[float, float, float, float], dot_width: int, dot_height: int,
            margin: float = 0.06) -> Viewport:
        x0, y0, x1, y1 = extent
        usable_w = max(1.0, dot_width * (1 - 2 * margin))
        usable_h = max(1.0, dot_height * (1 - 2 * margin))
        scale = max((x1 - x0) / usable_w, (y1 - y0) / usable_h, 1e-6)
        return cls(scale, (x0 + x1) / 2, (y0 + y1) / 2, dot_width, dot_height)

    def to_dots(self, xy: np.ndarray) -> np.ndarray:
        """World (N, 2) -> dot coordinates (N, 2), x right, y down."""
        arr = np.asarray(xy, dtype=float).reshape(-1, 2)
        dx = (arr[:, 0] - self.centre_x) / self.metres_per_dot + self.dot_width / 2
        dy = self.dot_height / 2 - (arr[:, 1] - self.centre_y) / self.metres_per_dot
        return np.column_stack([dx, dy])

    def cell_to_world(self, col: int, row: int) -> tuple[float, float]:
        """The world point under the centre of terminal cell (col, row)."""
        dot_x, dot_y = col * 2 + 1.0, row * 4 + 2.0
        x = (dot_x - self.dot_width / 2) * self.metres_per_dot + self.centre_x
        y = (self.dot_height / 2 - dot_y) * self.metres_per_dot + self.centre_y
        return (x, y)


def nice_length(max_m: float) -> float:
    """The largest 1, 2 or 5 x 10^k metres not above `max_m`."""
    if max_m <= 0:
        return 0.0
    exponent = math.floor(math.log10(max_m))
    for mantissa in (5, 2, 1):
        value = mantissa * 10**exponent
        if value <= max_m:
            return float(value)
    return float(10 ** (exponent - 1) * 5)


def format_metres(value: float) -> str:
    return f"{value / 1000:g} km" if value >= 1000 else f"{value:g} m"


def _rings(polygon: shapely.Geometry) -> list[shapely.Polygon]:
    if isinstance(polygon, shapely.MultiPolygon):
        return list(polygon.geoms)
    return [polygon] if isinstance(polygon, shapely.Polygon) else []


def draw_scene(canvas: BrailleCanvas, scene: MapScene, show_roadmap: bool = True,
               pick: tuple[float, float] | None = None) -> Viewport:
    """Paint `scene` onto `canvas`; returns the viewport used (for mouse picks)."""
    view = draw_static(canvas, scene, show_roadmap)
    draw_moving(canvas, scene, view, pick)
    return view


def draw_static(canvas: BrailleCanvas, scene: MapScene, show_roadmap: bool = True) -> Viewport:
    """What does not move during a flight: boundary, buffers, roadmap, obstacles, routes,
    takeoff and landing, the scale bar and north."""
    view = Viewport.fit(scene.extent(), canvas.dot_width, canvas.dot_height)
    if canvas.width < 4 or canvas.height < 2:
        return view

    def ring(coords: object) -> np.ndarray:
        return view.to_dots(np.asarray(coords)[:, :2])

    if scene.boundary is not None:
        for part in _rings(scene.boundary):
            canvas.polyline(ring(part.exterior.coords), STYLES["boundary"], dash=2)
    for buffer in scene.buffers:
        for part in _rings(buffer):
            canvas.polyline(ring(part.exterior.coords), STYLES["buffer"])
    if show_roadmap:
        for edge in scene.roadmap:
            canvas.polyline(view.to_dots(edge[:, :2]), STYLES["roadmap"], dash=1)
    for obstacle in scene.obstacles:
        for part in _rings(obstacle):
            canvas.fill_polygon(ring(part.exterior.coords), STYLES["obstacle"],
                                holes=[ring(h.coords) for h in part.interiors])
    order = sorted(scene.routes, key=lambda name: name == scene.chosen)
    for name in order:
        canvas.polyline(view.to_dots(scene.routes[name][:, :2]), STYLES.get(name, "white"))
    if scene.mission is not None and len(scene.mission) > 1:
        # what the vehicle really holds: the uploaded items, dashed over the planned route
        canvas.polyline(view.to_dots(scene.mission[:, :2]), STYLES["mission"], dash=2)
    _marker(canvas, view, scene.takeoff, "T", STYLES["takeoff"])
    _marker(canvas, view, scene.landing, "L", STYLES["landing"])
    _draw_scale_and_north(canvas, view)
    return view


def draw_moving(canvas: BrailleCanvas, scene: MapScene, view: Viewport,
                pick: tuple[float, float] | None = None) -> None:
    """The trail, the vehicle and the point just picked with the mouse."""
    if canvas.width < 4 or canvas.height < 2:
        return
    if scene.trail is not None and len(scene.trail) > 1:
        canvas.polyline(view.to_dots(scene.trail[:, :2]), STYLES["trail"])
    _marker(canvas, view, pick, "+", STYLES["pick"])
    _marker(canvas, view, scene.vehicle, "V", STYLES["vehicle"])


def _marker(canvas: BrailleCanvas, view: Viewport, point: tuple[float, float] | None,
            char: str, style: str) -> None:
    if point is None:
        return
    (dx, dy), = view.to_dots(np.array([point]))
    col, row = canvas.cell_of_dot(dx, dy)
    canvas.label(col, row, char, style)


def _draw_scale_and_north(canvas: BrailleCanvas, view: Viewport) -> None:
    bar_m = nice_length(view.metres_per_dot * canvas.dot_width / 4)
    bar_dots = bar_m / view.metres_per_dot
    y = canvas.dot_height - 3
    canvas.line(2, y, 2 + bar_dots, y, STYLES["scale"])
    canvas.line(2, y - 2, 2, y + 1, STYLES["scale"])
    canvas.line(2 + bar_dots, y - 2, 2 + bar_dots, y + 1, STYLES["scale"])
    label = format_metres(bar_m)
    label_col = int((2 + bar_dots) // 2) + 2
    canvas.label(label_col, canvas.height - 1, label, STYLES["scale"])
    canvas.label(canvas.width - 2, 0, "N", STYLES["north"])
    canvas.label(canvas.width - 2, 1, "↑", STYLES["north"])


class FlyMap:
    """The Fly map's scene: the planned map and chosen route (if planned in this session),
    the mission the vehicle really holds (as uploaded), the trail and the vehicle, all in
    the plan's frame (or one centred on the mission's home, or on the first fix)."""

    def __init__(self) -> None:
        self._mission: tuple[Mission, LocalFrame, np.ndarray | None] | None = None
        self._home: tuple[Mission, LocalFrame] | None = None  # (mission, frame on its home)

    def scene(self, plan: PlanOutcome | None, chosen: str, mission: Mission | None,
              trail: Sequence[tuple[float, float]]) -> MapScene:
        """`plan` and `mission` None when nothing was planned or uploaded, `trail` (lat,
        lon) pairs."""
        from planner.geo import LocalFrame

        scene = MapScene()
        frame: LocalFrame | None = None
        if plan is not None:
            base = plan.scene
            frame = plan.frame
            scene = MapScene(obstacles=base.obstacles, buffers=base.buffers,
                             boundary=base.boundary, takeoff=base.takeoff,
                             landing=base.landing, chosen=chosen,
                             routes={chosen: base.routes[chosen]} if chosen in base.routes
                             else {})
        if frame is None and mission is not None:
            if self._home is None or self._home[0] is not mission:
                self._home = (mission, LocalFrame(mission.home_lat, mission.home_lon))
            frame = self._home[1]
        if frame is None and trail:
            frame = LocalFrame(*trail[0])
        if frame is not None and mission is not None:
            scene.mission = self._mission_xy(mission, frame)
        if frame is not None and trail:
            arr = np.asarray(trail, dtype=float)
            scene.trail = np.column_stack(frame.to_local(arr[:, 0], arr[:, 1]))
            scene.vehicle = (float(scene.trail[-1, 0]), float(scene.trail[-1, 1]))
        return scene

    def _mission_xy(self, mission: Mission, frame: LocalFrame) -> np.ndarray | None:
        """The items with a position, in `frame`; the same array while nothing changed
        (the canvas keeps its static layer for it)."""
        cached = self._mission
        if cached is not None and cached[0] is mission and cached[1] is frame:
            return cached[2]
        points = [(it.lat, it.lon) for _, it in mission.positions()]
        xy = None
        if len(points) > 1:
            arr = np.asarray(points, dtype=float)
            xy = np.column_stack(frame.to_local(arr[:, 0], arr[:, 1]))
        self._mission = (mission, frame, xy)
        return xy
