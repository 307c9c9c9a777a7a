"""The plan screen's work, without Textual: read the form, load the map, run the planner
(and the battery model for "SOC left"), and turn the results into a map scene, the
comparison figures and the missions. Runs in a worker thread."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import shapely

from gcs.errors import UserError
from gcs.tui.map_view import MapScene
from planner.errors import PlanError
from planner.geo import parse_latlon as geo_parse_latlon

Progress = Callable[[int, str], None]  # (step 0..3, what is happening)
PLAN_STEPS = 3


@dataclass(frozen=True)
class PlanRequest:
    map_path: str  # a file or "demo"
    takeoff: tuple[float, float]
    landing: tuple[float, float]
    profile_path: str | None = None
    safety_radius_m: float | None = None
    v_max_mps: float | None = None
    cruise_alt_m: float | None = None
    model: str = "physics"
    method: str = "optimal"  # planner.plan.METHODS: "optimal" (the default) or "paper"


@dataclass(frozen=True)
class RouteFigures:
    """One route's predictions, in the units the table shows."""

    distance_m: float
    time_s: float
    energy_wh: float
    soc_left_pct: float | None
    peak_power_w: float


@dataclass
class MapPreview:
    name: str
    frame: Any  # planner.geo.LocalFrame
    scene: MapScene
    takeoff: tuple[float, float] | None
    landing: tuple[float, float] | None


@dataclass
class PlanOutcome:
    request: PlanRequest
    profile: Any
    frame: Any
    scene: MapScene
    result: Any  # planner.plan.PlanResult
    figures: dict[str, RouteFigures]
    missions: dict[str, Any]  # route name -> planner.mission.Mission
    map: Any  # planner.maps.ObstacleMap
    elapsed_s: float = 0.0
    notes: list[str] = field(default_factory=list)
    # The lower bound of any collision-free mission's energy and EEPP's mission energy
    # (climb, route, landing; Wh) and the gap between them (%): None for --method paper
    # or a model without a power model.
    lower_bound_wh: float | None = None
    eepp_mission_wh: float | None = None
    gap_pct: float | None = None
    # The geofence uploaded before either route (`planner.fence.plan_fence(result).items()`:
    # the map's boundary and its obstacles as drawn, as `eepp fly` sends); None, with
    # `no_fence_why`, when the map has more vertices than the vehicle stores
    fence: list[Any] | None = None
    no_fence_why: str | None = None

    def prediction(self, route: str) -> dict[str, Any]:
        """The planner's figures for `route`, for the flight recording's sidecar."""
        f = self.figures[route]
        return {"route": route, "model": self.request.model, "method": self.request.method,
                "distance_m": f.distance_m,
                "time_s": f.time_s, "energy_wh": f.energy_wh, "soc_left_pct": f.soc_left_pct,
                "peak_power_w": f.peak_power_w}


def parse_latlon(text: str, what: str) -> tuple[float, float]:
    """A form's 'lat, lon' through the one parser (planner.geo.parse_latlon); UserError
    naming `what` if it is not one, with the app's hint for an empty field."""
    if not text.strip():
        raise UserError(f"{what}: no position: type 'lat, lon' or click on the map")
    try:
        lat, lon = geo_parse_latlon(text, what=what)[:2]
    except PlanError as exc:
        raise UserError(str(exc)) from None
    return lat, lon


def parse_number(text: str, what: str, minimum: float | None = None) -> float | None:
    """A number or None for an empty field (the profile's own value)."""
    if not text.strip():
        return None
    try:
        value = float(text)
    except ValueError:
        raise UserError(f"{what}: '{text}' is not a number") from None
    if not math.isfinite(value) or (minimum is not None and value < minimum):
        raise UserError(f"{what}: {text} is out of range (at least {minimum:g})")
    return value


def load_profile(path: str | Path | None) -> Any:
    from planner.profile import load_profile as _load

    return _load(path)


def default_profile_figures(path: str | Path | None) -> dict[str, float]:
    """The profile's safety radius, top speed and altitude, to prefill the form."""
    try:
        flight = load_profile(path).flight
    except PlanError:
        return {}
    return {"safety_m": flight.safety_radius_m, "vmax_mps": flight.v_max_mps,
            "alt_m": flight.cruise_alt_m}


def _load_map(path: str) -> Any:
    from planner.maps import load_map

    if not path:
        raise UserError("no map: open a KML, GeoJSON or image map first (o)")
    if path != "demo" and not Path(path).expanduser().exists():
        raise UserError(f"{path}: no such map file")
    try:
        return load_map(str(Path(path).expanduser()) if path != "demo" else path)
    except PlanError as exc:
        raise UserError(str(exc)) from exc
    except OSError as exc:
        raise UserError(f"{path}: cannot read the map ({exc.strerror or exc})") from exc


def _frame_for(obstacle_map: Any, origin: tuple[float, float] | None) -> Any:
    from planner.geo import LocalFrame

    if origin is None:
        centre = obstacle_map.boundary.centroid
        origin = (centre.y, centre.x)
    return LocalFrame(origin[0], origin[1])


def _to_local(frame: Any, polygon: shapely.Geometry) -> shapely.Geometry:
    """A (lon, lat) polygon into the local ENU frame."""

    def project(coords: np.ndarray) -> np.ndarray:
        x, y = frame.to_local(coords[:, 1], coords[:, 0])
        return np.column_stack([x, y])

    return shapely.transform(polygon, project)


def _map_scene(obstacle_map: Any, frame: Any) -> MapScene:
    scene = MapScene(
        obstacles=[_to_local(frame, p) for p in obstacle_map.obstacles],
        boundary=_to_local(frame, obstacle_map.boundary),
    )
    for attr in ("takeoff", "landing"):
        point = getattr(obstacle_map, attr)
        if point is not None:
            x, y = frame.to_local(point[0], point[1])
            setattr(scene, attr, (float(x), float(y)))
    return scene


def preview_map(path: str) -> MapPreview:
    """The map alone (before planning), centred on its takeoff point if it has one."""
    obstacle_map = _load_map(path)
    frame = _frame_for(obstacle_map, obstacle_map.takeoff)
    name = obstacle_map.name or Path(obstacle_map.source).name
    return MapPreview(name, frame, _map_scene(obstacle_map, frame),
                      obstacle_map.takeoff, obstacle_map.landing)


def saving_pct(spp: RouteFigures, eepp: RouteFigures) -> float | None:
    if spp.energy_wh <= 0:
        return None
    return 100.0 * (spp.energy_wh - eepp.energy_wh) / spp.energy_wh


def _profile_for(request: PlanRequest) -> Any:
    try:
        profile = load_profile(request.profile_path)
        changes = {k: v for k, v in (("safety_radius_m", request.safety_radius_m),
                                     ("v_max_mps", request.v_max_mps),
                                     ("cruise_alt_m", request.cruise_alt_m)) if v is not None}
        return profile.with_flight(**changes) if changes else profile
    except PlanError as exc:
        raise UserError(str(exc)) from exc


def _plan_scene(result: Any, obstacle_map: Any) -> MapScene:
    free = result.free
    roadmap = result.roadmap
    edges = [np.asarray(data["xy"], dtype=float)
             for _, _, data in roadmap.graph.edges(data=True) if "xy" in data]
    return MapScene(
        obstacles=list(free.raw),
        buffers=list(free.pieces),
        boundary=free.boundary,
        roadmap=edges,
        routes={"spp": result.spp.xy, "eepp": result.eepp.xy},
        takeoff=(float(roadmap.start_xy[0]), float(roadmap.start_xy[1])),
        landing=(float(roadmap.goal_xy[0]), float(roadmap.goal_xy[1])),
    )


def run_plan(request: PlanRequest, progress: Progress | None = None) -> PlanOutcome:
    """Load, plan both routes, predict their SOC left; `UserError` with the planner's line."""
    from planner.mission import Mission
    from planner.plan import plan_routes

    report = progress or (lambda step, what: None)
    started = time.perf_counter()
    report(0, "loading the map…")
    obstacle_map = _load_map(request.map_path)
    profile = _profile_for(request)
    report(1, "planning SPP and EEPP…")
    try:
        result = plan_routes(obstacle_map, request.takeoff, request.landing, profile,
                             model=request.model, method=request.method)
    except PlanError as exc:
        raise UserError(str(exc)) from exc
    report(2, "predicting the battery…")
    from battery.pack import PackSpec
    from gcs.planning import route_figures

    spec = PackSpec.from_profile_section(profile.pack)
    figures, missions = {}, {}
    for name in ("spp", "eepp"):
        route = getattr(result, name)
        f = route_figures(route, profile, spec)
        figures[name] = RouteFigures(float(f["distance_m"]), float(f["time_s"]),
                                     float(f["energy_wh"]), float(f["soc_left_pct"]),
                                     float(f["peak_power_w"]))
        try:
            missions[name] = Mission.from_route(route, profile, name=name.upper())
        except PlanError as exc:
            raise UserError(str(exc)) from exc
    from planner.fence import plan_fence_or_why

    planned_fence, no_fence_why = plan_fence_or_why(result)
    fence = None if planned_fence is None else planned_fence.items()
    report(PLAN_STEPS, "done")
    bound = result.lower_bound_mission_j
    return PlanOutcome(request, profile, result.frame, _plan_scene(result, obstacle_map), result,
                       figures, missions, obstacle_map, time.perf_counter() - started,
                       notes=list(result.notes),
                       lower_bound_wh=None if bound is None else bound / 3600.0,
                       eepp_mission_wh=result.mission_energy_j(result.eepp) / 3600.0,
                       gap_pct=result.gap_pct, fence=fence, no_fence_why=no_fence_why)


def export_directory(outcome: PlanOutcome) -> Path:
    """Next to the map file, or the current folder for the bundled demo map."""
    source = Path(outcome.request.map_path).expanduser()
    base = source.parent if outcome.request.map_path != "demo" else Path.cwd()
    return base / f"{_stem(outcome)}-routes"


def _stem(outcome: PlanOutcome) -> str:
    return "demo" if outcome.request.map_path == "demo" else Path(outcome.request.map_path).stem


def export_route(outcome: PlanOutcome, route: str, directory: Path) -> list[Path]:
    """The mission files of both routes (QGC WPL, .plan with the geofence it uploads) and
    the map with every route (GeoJSON, KML), by `gcs.planning.write_outputs`; the chosen
    route's mission files first in the list."""
    from gcs.planning import write_outputs

    written = write_outputs(outcome.result, outcome.profile, directory, _stem(outcome))
    first = [written[f"{route}_wpl"], written[f"{route}_plan"]]
    return [Path(p) for p in first + [p for p in written.values() if p not in first]]
