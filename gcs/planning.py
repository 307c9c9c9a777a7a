"""The planner composed with the battery model: figures of planned routes, files written.

`planner` imports nothing of ours, so the "SOC left" of a route (the pack model of
`battery` run over the route's power trace, from a full pack) is computed here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from battery.pack import PackSpec
from battery.simulate import simulate_power_trace
from planner.formats import geojson as geojson_format
from planner.formats import kml as kml_format
from planner.formats import write_plan, write_wpl
from planner.mission import Mission
from planner.plan import PlanResult
from planner.profile import VehicleProfile
from planner.route import Route

COMPARED = ("spp", "eepp")
# The pack model steps in Python; power along a route changes on the scale of seconds, so
# half-second steps give the SOC at landing to well under 0.1 % of SOC.
SOC_STEP_S = 0.5


def soc_left_pct_of_trace(spec: PackSpec, t_s: np.ndarray, power_w: np.ndarray) -> float:
    """Pack SOC (weakest cell, %) the pack model leaves after drawing this power trace
    from a full pack: the one computation of "SOC left" (plan, app, experiment)."""
    trace = simulate_power_trace(spec, np.asarray(t_s, float), np.asarray(power_w, float))
    return 100.0 * trace.final_soc


def soc_left_pct(route: Route, spec: PackSpec) -> float:
    """Pack SOC (weakest cell) after flying the route's whole mission from a full pack."""
    t_s, power_w = route.power_trace(SOC_STEP_S)
    return soc_left_pct_of_trace(spec, t_s, power_w)


def mission_energy_time(route: Route) -> tuple[float, float]:
    """(Wh, s) of the route flown as a mission: climb to cruise altitude, the route,
    descent and landing (`Route.power_trace`), what a flight's log can be compared with."""
    t_s, power_w = route.power_trace()
    if len(t_s) < 2:
        return 0.0, 0.0
    return float(np.trapezoid(power_w, t_s) / 3600.0), float(t_s[-1] - t_s[0])


def mission_prediction(route: Route, source: str) -> dict[str, Any]:
    """The prediction a flight records (sidecar, summary): always the whole mission, the
    key names say so; the route-only energy is kept beside it under its own name."""
    energy_wh, time_s = mission_energy_time(route)
    return {"source": source, "route": route.name, "model": route.model.name,
            "mission_energy_wh": energy_wh, "mission_time_s": time_s,
            "route_energy_wh": float(route.energy_wh), "route_time_s": float(route.time_s),
            "distance_m": float(route.distance_m)}


def route_figures(route: Route, profile: VehicleProfile, spec: PackSpec | None = None) -> dict[str, Any]:
    """Distance, time, energy, SOC left, peak power of one route (JSON-ready, units in keys)."""
    spec = spec or PackSpec.from_profile_section(profile.pack)
    t_s, power_w = route.power_trace()
    return {
        "distance_m": route.distance_m,
        "time_s": float(route.time_s),
        "energy_wh": float(route.energy_wh),
        "mission_energy_wh": mission_energy_time(route)[0],
        "soc_left_pct": soc_left_pct(route, spec),
        "peak_power_w": route.peak_power_w,
        "mission_peak_power_w": float(np.max(power_w)) if len(power_w) else 0.0,
        "waypoints": route.n_waypoints,
    }


def compare(result: PlanResult, profile: VehicleProfile) -> dict[str, Any]:
    """Both routes' figures, the visibility lower bound and the savings, as in tables 2-5."""
    spec = PackSpec.from_profile_section(profile.pack)
    routes = {name: route_figures(r, profile, spec) for name, r in result.routes().items()}
    spp, eepp = routes["spp"], routes["eepp"]
    return {
        "model": result.model.name,
        "routes": routes,
        "saving_pct": _pct(spp["energy_wh"], eepp["energy_wh"]),
        "distance_diff_pct": _pct(spp["distance_m"], eepp["distance_m"]),
        "soc_left_diff_pct": _pct(spp["soc_left_pct"], eepp["soc_left_pct"]),
        "peak_power_diff_pct": _pct(spp["peak_power_w"], eepp["peak_power_w"]),
        "visibility_lower_bound_m": result.visibility.distance_m,
        "planning_time_s": {k: float(v) for k, v in result.timings_s.items()},
        "roadmap": {"nodes": result.roadmap.graph.number_of_nodes(),
                    "edges": result.roadmap.graph.number_of_edges(),
                    "sites": result.roadmap.sites},
    }


def _pct(spp: float, eepp: float) -> float:
    return 100.0 * (spp - eepp) / spp if spp else float("nan")


def write_outputs(result: PlanResult, profile: VehicleProfile, out_dir: str | Path, stem: str,
                  home_alt_m: float = 0.0) -> dict[str, str]:
    """Mission files of both routes (WPL, .plan) and the map with every route (GeoJSON, KML)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    from planner.fence import plan_fence_or_why

    exclusions = [[(lat, lon) for lon, lat in poly.exterior.coords[:-1]] for poly in result.map.obstacles]
    boundary = [(lat, lon) for lon, lat in result.map.boundary.exterior.coords[:-1]]
    # the .plan's geoFence is what `eepp fly` uploads from it; with more vertices than PX4
    # stores, none: the obstacles as drawn, for QGroundControl to show, and `eepp fly` of
    # that .plan then refuses the fence in one line (or --no-fence)
    fence, _ = plan_fence_or_why(result)
    written: dict[str, str] = {}
    for name in COMPARED:
        mission = Mission.from_route(result.routes()[name], profile, home_alt_m=home_alt_m, name=name)
        written[f"{name}_wpl"] = str(write_wpl(mission, out / f"{stem}-{name}.waypoints"))
        written[f"{name}_plan"] = str(write_plan(
            mission, out / f"{stem}-{name}.plan", exclusion_polygons=exclusions,
            inclusion_polygon=boundary, cruise_speed_mps=profile.flight.v_max_mps, fence=fence))
    written["geojson"] = str(geojson_format.write_routes(result, out / f"{stem}-routes.geojson"))
    written["kml"] = str(kml_format.write_routes(result, out / f"{stem}-routes.kml"))
    return written


def vehicle_parameter_names() -> tuple[str, ...]:
    """The PX4 parameters that shape how a mission is flown (read before each flight)."""
    from planner.px4 import PX4_FLIGHT_PARAMETERS

    return PX4_FLIGHT_PARAMETERS


def preflight_prediction(mission: Mission, profile: VehicleProfile,
                         params: dict[str, float]) -> tuple[VehicleProfile, dict[str, Any]]:
    """The mission re-predicted with the vehicle's own flight parameters (as read over
    MAVLink): the profile to predict the rest of the flight with, and what to show and
    record (the prediction and every parameter value used, read or PX4's default)."""
    from planner.predict import predict_remaining
    from planner.px4 import profile_from_px4

    vehicle_profile, used = profile_from_px4(params, profile)
    home = (mission.home_lat, mission.home_lon, 0.0)
    r = predict_remaining(mission, 0, home, vehicle_profile, "physics")
    return vehicle_profile, {
        "source": "planner.predict with the vehicle's flight parameters, whole mission",
        "mission_energy_wh": float(r.energy_j) / 3600.0,
        "mission_time_s": float(r.time_s),
        "parameters_read": sorted(params),
        "parameters_used": used,
        "defaults_used": sorted(set(used) - set(params)),
    }
