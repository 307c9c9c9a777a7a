"""Plan both routes of an experiment and put the planner's predictions side by side.

The predictions are the planner's own: route distance, time and energy from the plan,
the uploaded mission's energy and time (takeoff, route, landing) from
`planner.predict.predict_remaining`, the `paper` model's energy of the same route, and the
SOC the pack model expects to be left after the mission's predicted power trace.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from shapely.geometry import Polygon

from battery.pack import PackSpec
from gcs.errors import UserError
from gcs.experiment.results import ROUTES, RoutePrediction
from gcs.planning import soc_left_pct_of_trace
from planner.energy import PhysicsModel, make_model
from planner.geo import LocalFrame
from planner.maps import ObstacleMap, load_map
from planner.mission import Mission
from planner.profile import VehicleProfile, load_profile
from planner.route import Route, vertical_cost

if TYPE_CHECKING:  # planner.plan is imported when planning (it loads the whole planner)
    from planner.plan import PlanResult


@dataclass
class PlannedExperiment:
    map_name: str
    home: tuple[float, float, float]
    predictions: dict[str, RoutePrediction]
    missions: dict[str, Mission]
    obstacles_xy: list[list[list[float]]] = field(default_factory=list)
    boundary_xy: list[list[float]] = field(default_factory=list)
    pack: dict[str, Any] = field(default_factory=dict)  # the profile's [pack] section
    plan: PlanResult | None = None


def _endpoints(omap: ObstacleMap) -> tuple[tuple[float, float], tuple[float, float]]:
    if omap.takeoff is None or omap.landing is None:
        raise UserError(f"{omap.source}: the map gives no takeoff and landing points (roles takeoff/landing)")
    return omap.takeoff, omap.landing


def _ring_xy(frame: LocalFrame, poly: Polygon) -> list[list[float]]:
    lons, lats = poly.exterior.coords.xy
    x, y = frame.to_local(np.asarray(lats), np.asarray(lons))
    return [[float(a), float(b)] for a, b in zip(x, y, strict=True)]


def predict_route(route: Route, profile: VehicleProfile, plan_time_s: float) -> RoutePrediction:
    """The planner's figures for a route flown as a mission (climb, route, descent)."""
    f = profile.flight
    xy = np.asarray(route.xy, float)
    _, paper_e = make_model("paper", profile).route_cost(xy)
    _, physics_e = make_model("physics", profile).route_cost(xy)  # route only
    physics = PhysicsModel(profile)
    climb_t, climb_e = vertical_cost(physics, f.climb_legs(0.0, route.alt_m))
    descent_t, descent_e = vertical_cost(physics, f.descent_legs(route.alt_m))
    phases = {  # the planner's own legs (Route.vertical_energy_j, Route.power_trace)
        "climb": (climb_t, climb_e / 3600.0),
        "route": (float(route.time_s), physics_e / 3600.0),
        "descent": (descent_t, descent_e / 3600.0),
    }
    t, p = route.power_trace()  # with the climb to and descent from cruise altitude
    return RoutePrediction(
        route=route.name,
        distance_m=float(route.distance_m),
        time_s=float(route.time_s),
        energy_wh=float(route.energy_j) / 3600.0,
        energy_wh_physics=physics_e / 3600.0,
        energy_wh_paper=paper_e / 3600.0,
        mission_energy_wh=(physics_e + climb_e + descent_e) / 3600.0,
        mission_time_s=sum(t for t, _ in phases.values()),
        peak_power_w=float(np.max(p)),
        max_speed_mps=float(np.max(route.speed_profile.plateau_mps)),
        min_speed_mps=f.v_min_mps,
        mass_kg=profile.airframe.mass_kg,
        soc_left_pct=soc_left_pct_of_trace(PackSpec.from_profile_section(profile.pack), t, p),
        plan_time_s=plan_time_s,
        waypoints=len(xy),
        xy_m=[[float(a), float(b)] for a, b in xy],
        phases=phases,
    )


def plan_map(omap: ObstacleMap, profile: VehicleProfile, name: str,
             method: str, with_paper_eepp: bool = False) -> PlannedExperiment:
    """Plan SPP and EEPP on a map with `method` and predict both missions.

    `with_paper_eepp` (optimal method only) also predicts the paper's EEPP the optimal
    method compared against, as route `paper_eepp` (the method comparison of the study).
    """
    from planner.plan import plan_routes

    if with_paper_eepp and method != "optimal":
        raise ValueError("the paper's EEPP is compared against only with the optimal method")
    start, goal = _endpoints(omap)
    plan = plan_routes(omap, start, goal, profile, model="physics", method=method)
    frame = LocalFrame(start[0], start[1])
    predictions, missions = {}, {}
    for route_name in (*ROUTES, "paper_eepp") if with_paper_eepp else ROUTES:
        route = plan.paper[route_name] if route_name == "paper_eepp" else getattr(plan, route_name)
        # The paper's "algorithm run time": roadmap plus that route's own search.
        p = predict_route(route, profile, float(plan.timings_s.get(f"{route_name}_s", math.nan)))
        p.route = route_name
        predictions[route_name] = p
        missions[route_name] = Mission.from_route(route, profile, name=route_name)
    return PlannedExperiment(
        map_name=name,
        home=(start[0], start[1], 0.0),
        predictions=predictions,
        missions=missions,
        obstacles_xy=[_ring_xy(frame, o) for o in omap.obstacles],
        boundary_xy=_ring_xy(frame, omap.boundary),
        pack=dict(profile.pack),
        plan=plan,
    )


def plan_experiment(map_source: str | Path, profile_path: Path | None, method: str) -> PlannedExperiment:
    omap = load_map(map_source)
    profile = load_profile(profile_path)
    name = "demo" if str(map_source) == "demo" else Path(map_source).name
    planned = plan_map(omap, profile, name, method)
    if not all(math.isfinite(p.mission_energy_wh) for p in planned.predictions.values()):
        raise UserError(f"{map_source}: the planner gave no finite energy for a route")
    return planned
