"""plan_routes: the whole pipeline from a map and two GPS points to SPP and EEPP routes.

Two methods: `optimal` (the default, planner.optimal: SPP the shortest path through free
space, EEPP the cheapest safe route found there, with a lower bound of any route's energy)
and `paper` (the paper's Voronoi roadmap routes, exactly as the paper plans them).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import networkx as nx
import numpy as np

from planner.energy import EnergyModel, make_model
from planner.errors import PlanError
from planner.freespace import CIRCUMSCRIBE, FreeSpace
from planner.geo import LocalFrame
from planner.maps import ObstacleMap
from planner.profile import VehicleProfile
from planner.roadmap import Roadmap, build_roadmap
from planner.route import Route
from planner.search import DirectedEdges, energy_optimal_path, join, shortest_path
from planner.speed import turn_angles
from planner.visibility import holding_bound_m, visibility_path

MIN_TRIP_M = 1.0
METHODS = ("optimal", "paper")
# The optimal method plans the paper's roadmap routes as candidates up to this many merged
# buffer zones (a 1000-obstacle map has about 500).
ROADMAP_MAX_PIECES = 1500
# The lower bound's length is searched round the obstacles within this many safety radii
# plus metres of the visibility path (any subset gives a valid bound; these are the ones a
# path a little off the visibility path would meet).
BOUND_REACH_RADII, BOUND_REACH_M = 3.0, 10.0
# Roadmap routes other than the shortest offered as EEPP candidates (planner.optimal), and
# how much longer the edges of the routes found before are made to find the next.
ALTERNATIVES, ALTERNATIVE_PENALTY = 6, 2.0


@dataclass
class PlanResult:
    spp: Route
    eepp: Route
    visibility: Route
    spp_smoothed: Route | None
    eepp_smoothed: Route | None
    map: ObstacleMap
    free: FreeSpace
    roadmap: Roadmap
    edges: DirectedEdges
    model: EnergyModel
    profile: VehicleProfile
    timings_s: dict[str, float] = field(default_factory=dict)
    method: str = "paper"
    # `optimal` only: the paper's routes it compared against, the energy of every candidate
    # it priced (J), the free space its routes keep (buffers grown for cut corners) and the
    # lower bound of any collision-free route's energy at cruise altitude (J).
    paper: dict[str, Route] = field(default_factory=dict)
    candidates_j: dict[str, float] = field(default_factory=dict)
    corner_free: FreeSpace | None = None
    lower_bound_route_j: float | None = None
    lower_bound_length_m: float | None = None  # no safe route is shorter (the bound's length)
    eepp_from: str = ""  # the candidate EEPP was optimised from
    notes: list[str] = field(default_factory=list)  # what the user should know about this plan

    @property
    def frame(self) -> LocalFrame:
        return self.free.frame

    @property
    def lower_bound_mission_j(self) -> float | None:
        """No collision-free mission (climb, route, landing) can cost less (None: no bound
        for this energy model, or the `paper` method)."""
        if self.lower_bound_route_j is None:
            return None
        return self.lower_bound_route_j + self.eepp.vertical_energy_j()

    def mission_energy_j(self, route: Route) -> float:
        """The model's energy of the route plus climb and landing (the same for every route)."""
        return route.energy_j + route.vertical_energy_j()

    @property
    def gap_pct(self) -> float | None:
        """How much more EEPP's mission is predicted to cost than the lower bound, in %."""
        bound = self.lower_bound_mission_j
        if not bound:
            return None
        return 100.0 * (self.mission_energy_j(self.eepp) - bound) / bound

    @property
    def saving_pct(self) -> float:
        """(SPP - EEPP) / SPP energy, in percent (the paper's tables 3 and 5)."""
        return 100.0 * (self.spp.energy_j - self.eepp.energy_j) / self.spp.energy_j if self.spp.energy_j else 0.0

    def routes(self) -> dict[str, Route]:
        out = {"spp": self.spp, "eepp": self.eepp, "visibility": self.visibility}
        if self.spp_smoothed is not None:
            out["spp_smoothed"] = self.spp_smoothed
        if self.eepp_smoothed is not None:
            out["eepp_smoothed"] = self.eepp_smoothed
        out.update(self.paper)
        return out


def plan_routes(
    obstacle_map: ObstacleMap,
    start_latlon: tuple[float, float],
    goal_latlon: tuple[float, float],
    profile: VehicleProfile,
    model: str | EnergyModel = "physics",
    smooth: bool = True,
    spacing_m: float | None = None,
    safety_radius_m: float | None = None,
    method: str = "optimal",
) -> PlanResult:
    """Plan SPP and EEPP (plus the visibility lower bound and, for `paper`, smoothed variants).

    Raises PlanError when an endpoint is outside the boundary or in a buffer zone, when no
    route exists, or for an unknown method.
    """
    if method not in METHODS:
        raise PlanError(f"unknown planning method '{method}' (use {' or '.join(METHODS)})")
    clock = _Clock()
    energy = model if isinstance(model, EnergyModel) else make_model(model, profile)
    radius = profile.flight.safety_radius_m if safety_radius_m is None else safety_radius_m
    frame = LocalFrame(start_latlon[0], start_latlon[1])
    fs = FreeSpace.from_map(obstacle_map, frame, radius)
    start = np.array(frame.to_local(*start_latlon), dtype=float)
    goal = np.array(frame.to_local(*goal_latlon), dtype=float)
    fs.check_endpoint(tuple(start), start_latlon, "start")
    fs.check_endpoint(tuple(goal), goal_latlon, "goal")
    if np.hypot(*(goal - start)) < MIN_TRIP_M:
        raise PlanError(f"start and goal are less than {MIN_TRIP_M:g} m apart: nothing to plan")
    spacing = spacing_m if spacing_m is not None else max(radius / 2.0, 1.0)
    alt = profile.flight.cruise_alt_m
    if method == "optimal" and len(fs.pieces) > ROADMAP_MAX_PIECES:
        # The paper's routes are only compared against here; on a map this large their
        # roadmap would cost more than the whole plan (and its sites too sparse for streets).
        rm = Roadmap(nx.MultiGraph(), start, goal, 0, 0)
        basis = _Basis(obstacle_map, fs, rm, DirectedEdges.from_roadmap(rm), energy, profile)
        note = (f"{len(fs.pieces)} buffer zones: the paper's roadmap routes were not planned to "
                f"compare with (only up to {ROADMAP_MAX_PIECES})")
        clock.mark("roadmap")
        return _plan_optimal(None, basis, start, goal, (start_latlon, goal_latlon), clock, [note])
    rm = build_roadmap(fs, start, goal, spacing)
    edges = DirectedEdges.from_roadmap(rm)
    clock.mark("roadmap")
    prefix = "paper_" if method == "optimal" else ""  # the optimal method's own searches come later
    spp_path, _ = shortest_path(edges)
    clock.mark(f"{prefix}spp_search")
    eepp_path, _ = energy_optimal_path(edges, energy)
    clock.mark(f"{prefix}eepp_search")
    spp = Route("spp", join(edges, spp_path), alt, frame, energy)
    eepp = Route("eepp", join(edges, eepp_path), alt, frame, energy)
    if method == "optimal":
        return _plan_optimal((spp, eepp), _Basis(obstacle_map, fs, rm, edges, energy, profile), start, goal,
                             (start_latlon, goal_latlon), clock, [])
    spp_s = eepp_s = None
    if smooth:
        spp_s = Route("spp_smoothed", shortcut(spp.xy, fs), alt, frame, energy)
        eepp_s = Route("eepp_smoothed", shortcut(eepp.xy, fs), alt, frame, energy)
    clock.mark("smoothing")
    # Any collision-free route bounds the shortest one: the shortest we have limits the search.
    bound = min(r.distance_m for r in (spp, eepp, spp_s, eepp_s) if r is not None)
    vis = Route("visibility", visibility_path(fs, start, goal, bound), alt, frame, energy)
    clock.mark("visibility")
    timings = clock.timings()
    return PlanResult(spp, eepp, vis, spp_s, eepp_s, obstacle_map, fs, rm, edges, energy, profile, timings)


@dataclass(frozen=True)
class _Basis:
    """What a plan is made from, shared by every method's result."""

    map: ObstacleMap
    free: FreeSpace
    roadmap: Roadmap
    edges: DirectedEdges
    model: EnergyModel
    profile: VehicleProfile


def _plan_optimal(paper_routes: tuple[Route, Route] | None, basis: _Basis, start: np.ndarray, goal: np.ndarray,
                  ends_latlon: tuple[tuple[float, float], tuple[float, float]], clock: _Clock,
                  notes: list[str]) -> PlanResult:
    """The `optimal` method (planner.optimal), given the paper's (SPP, EEPP) roadmap routes as
    candidates (None: not planned)."""
    from planner import optimal

    fs = basis.free
    energy, profile, frame = basis.model, basis.profile, fs.frame
    flight = profile.flight
    alt = flight.cruise_alt_m
    r_acc = 0.0 if flight.corner_speed_rule == "stop" else flight.acceptance_radius_m
    corner_fs = fs.grown(optimal.corner_allowance_m(flight))
    for what, xy, latlon in (("start", start, ends_latlon[0]), ("goal", goal, ends_latlon[1])):
        if not corner_fs.point_free(xy) and fs.point_free(xy):
            raise PlanError(
                f"{what} {latlon[0]:.7f}, {latlon[1]:.7f} is within {corner_fs.safety_radius_m:.2f} m of an "
                f"obstacle: the default method keeps {corner_fs.safety_radius_m - fs.safety_radius_m:.2f} m more "
                "than the safety radius so that corners cut inside the acceptance radius stay clear "
                "(move the point, or plan with --method paper)")
    check = optimal._Checker(fs, r_acc)
    papers = {"paper_spp": paper_routes[0].xy, "paper_eepp": paper_routes[1].xy} if paper_routes is not None else {}
    clock.mark("corner_space")
    # The paper's routes keep the plain buffer: the shortest of them bounds its visibility
    # search. The corner free space is a little smaller: its shortest path is rarely much
    # longer, so a bound of a few per cent more prunes its search; only when that finds no
    # path is the search repeated without a bound (it stays exact either way).
    paper_len = min(r.distance_m for r in paper_routes) if paper_routes is not None else None
    vis = Route("visibility", visibility_path(fs, start, goal, paper_len), alt, frame, energy)
    clock.mark("visibility")
    # Wrapping the same corners a margin further out lengthens a path by about the margin
    # times its total turn: a first guess of the corner space's shortest length.
    turns = float(np.sum(turn_angles(vis.xy))) if len(vis.xy) > 2 else 0.0
    margin = corner_fs.safety_radius_m - fs.safety_radius_m
    guess = vis.distance_m + 2.0 * margin * CIRCUMSCRIBE * turns + 1.0
    spp_xy = visibility_path(corner_fs, start, goal, first_bound_m=guess)
    clock.mark("spp_search")
    smoothed = {f"{k}_smoothed": shortcut(xy, corner_fs) for k, xy in papers.items()}
    others = {f"roadmap_alt{i}_smoothed": shortcut(xy, corner_fs)
              for i, xy in enumerate(alternative_routes(basis.edges), start=1)} if paper_routes is not None else {}
    candidates = {"spp": spp_xy, **papers, **smoothed, "visibility": vis.xy}
    name, eepp_xy, priced = optimal.best_route(candidates, check, energy, others=others)
    clock.mark("eepp_search")
    spp = Route("spp", spp_xy, alt, frame, energy)
    eepp = Route("eepp", eepp_xy, alt, frame, energy)
    for route in (spp, eepp):
        bad = optimal.route_violations(route.xy, fs, flight)
        if bad:  # never hand out a route that cuts into a buffer (a bug if it happens)
            raise PlanError(f"the {route.name.upper()} route found {bad[0]}: refusing it")
    paper = {}
    if paper_routes is not None:
        paper_spp, paper_eepp = paper_routes
        paper_eepp_s = Route("paper_eepp_smoothed", shortcut(paper_eepp.xy, fs), alt, frame, energy)
        paper = {"paper_spp": _renamed(paper_spp, "paper_spp"), "paper_eepp": _renamed(paper_eepp, "paper_eepp"),
                 "paper_eepp_smoothed": paper_eepp_s}
    clock.mark("smoothing")
    # The bound's length: the shortest path round buffers no larger than the checks allow
    # (planner.optimal.bound_space) of the obstacles near the visibility path; that path is
    # one of its paths, so its length is the first ellipse searched, and almost always the
    # only one.
    near = optimal.bound_space(fs, vis.xy, BOUND_REACH_RADII * fs.safety_radius_m + BOUND_REACH_M)
    shortest = visibility_path(near, start, goal, first_bound_m=holding_bound_m(vis.distance_m))
    shortest_m = optimal.polyline_length_m(shortest)
    lower_bound_j = optimal.lower_bound_route_j(energy, shortest_m)
    if lower_bound_j is None:
        notes.append("no lower bound of the mission energy for this energy model (it needs the physics model)")
    clock.mark("lower_bound")
    timings = clock.timings(spp=("corner_space", "spp_search"), eepp=None)
    return PlanResult(spp, eepp, vis, None, None, basis.map, fs, basis.roadmap, basis.edges, energy, profile,
                      timings, method="optimal", paper=paper, candidates_j=priced, corner_free=corner_fs,
                      lower_bound_route_j=lower_bound_j, lower_bound_length_m=shortest_m, eepp_from=name,
                      notes=notes)


def alternative_routes(edges: DirectedEdges, count: int = ALTERNATIVES, penalty: float = ALTERNATIVE_PENALTY
                       ) -> list[np.ndarray]:
    """Up to `count` roadmap routes other than the shortest, each the shortest once the
    edges of the routes before it are made `penalty` times longer (the penalty method of
    alternative routes): they pass the obstacles on other sides, where a route with fewer
    or gentler turns may lie that no local search from the shortest one reaches."""
    length = edges.length.copy()
    seen: set[tuple[int, ...]] = set()
    out = []
    for _ in range(count + 1):
        path, _ = shortest_path(replace(edges, length=length))
        key = tuple(sorted({d >> 1 for d in path}))  # the undirected edges (d, d ^ 1 are one)
        if key in seen:  # the penalties found no new way round: nor would the next try
            break
        if seen:  # the first is the paper's SPP, a candidate already
            out.append(join(edges, path))
        seen.add(key)
        both = np.array([d for e in key for d in (2 * e, 2 * e + 1)])
        length[both] *= penalty
    return out


def _renamed(route: Route, name: str) -> Route:
    route.name = name
    return route


class _Clock:
    """Wall and CPU time of each planning phase (CPU time: what the planner itself used,
    whatever else runs on the machine)."""

    def __init__(self) -> None:
        self._last = self._first = (time.perf_counter(), time.process_time())
        self.phases: dict[str, tuple[float, float]] = {}

    def mark(self, phase: str) -> None:
        now = (time.perf_counter(), time.process_time())
        self.phases[phase] = (now[0] - self._last[0], now[1] - self._last[1])
        self._last = now

    def timings(self, spp: tuple[str, ...] = ("roadmap", "spp_search"),
                eepp: tuple[str, ...] | None = ("roadmap", "eepp_search")) -> dict[str, float]:
        """Every phase, plus `spp_s` and `eepp_s` (the phases each route needs; eepp=None:
        all of them) and `total_s`."""
        out: dict[str, float] = {}
        for which, prefix in ((0, ""), (1, "cpu_")):
            ph = {name: v[which] for name, v in self.phases.items()}
            out.update({f"{prefix}{name}_s": v for name, v in ph.items()})
            out[f"{prefix}spp_s"] = sum(ph[k] for k in spp)
            out[f"{prefix}eepp_s"] = sum(ph[k] for k in eepp) if eepp else sum(ph.values())
            out[f"{prefix}total_s"] = sum(ph.values())
        return out


def shortcut(xy: np.ndarray, fs: FreeSpace) -> np.ndarray:
    """Greedy clearance-keeping shortcut: from each vertex, jump to the farthest visible one."""
    xy = np.asarray(xy, dtype=float)
    out = [0]
    i = 0
    while i < len(xy) - 1:
        later = np.arange(i + 1, len(xy))
        ok = fs.segments_ok(np.repeat(xy[i][None, :], len(later), axis=0), xy[later])
        i = int(later[ok][-1]) if ok.any() else i + 1
        out.append(i)
    return xy[out]
