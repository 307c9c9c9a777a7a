"""`eepp plan MAP`: plan SPP and EEPP between two GPS points, compare them, write the files.

Prints the comparison of the paper's tables 2-5 (distance, time, predicted energy, SOC
left with the profile's pack, peak power, (SPP-EEPP)/SPP in %) and the visibility-graph
lower bound of distance; writes both missions (QGC WPL 110 and .plan) and the map with
every route (GeoJSON, KML). `--json` prints one JSON object instead of the table.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcs.cli import bounds_type, latlon_type
from gcs.errors import UserError
from gcs.output import format_table, print_json

if TYPE_CHECKING:
    from planner.plan import PlanResult

MODELS = ("physics", "paper")
METHODS = ("optimal", "paper")


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "plan",
        help="plan SPP and EEPP routes around obstacles and write the mission files",
        description="Plan the shortest (SPP) and the energy-efficient (EEPP) route between two "
        "GPS points on a map of obstacles (GeoJSON, KML, georeferenced PNG/JPEG, or 'demo'), "
        "print their comparison and write QGC WPL, .plan, GeoJSON and KML files.",
    )
    p.add_argument("map", metavar="MAP", help="map file (.geojson, .kml, .png/.jpg) or 'demo'")
    p.add_argument("--from", dest="start", type=latlon_type(), metavar="LAT,LON", help="takeoff point (default: the map's takeoff)")
    p.add_argument("--to", dest="goal", type=latlon_type(), metavar="LAT,LON", help="landing point (default: the map's landing)")
    p.add_argument("--model", choices=MODELS, default="physics", help="energy model (default physics)")
    p.add_argument("--method", choices=METHODS, default="optimal",
                   help="optimal (default): the shortest and the cheapest safe route in free space, with a "
                   "lower bound of any route's energy; paper: the paper's Voronoi roadmap routes")
    p.add_argument("--profile", metavar="FILE", help="vehicle profile TOML (default: the F450)")
    p.add_argument("--safety-radius", type=float, metavar="M", help="buffer zone radius, m (default: the profile's)")
    p.add_argument("--out", metavar="DIR", default=".", help="folder for the files written (default: .)")
    p.add_argument("--no-files", action="store_true", help="print the figures, write nothing")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--reserve", type=float, default=20.0, metavar="PCT",
                   help="go / no-go: energy kept in reserve, %% of the usable energy (default 20)")
    p.add_argument("--wind", metavar="SPEED[,FROM_DEG]",
                   help="go / no-go: wind in m/s, blowing from FROM_DEG (default: the worst direction)")
    img = p.add_argument_group("georeferenced image maps")
    img.add_argument("--bounds", type=bounds_type, metavar="S,W,N,E", help="image extent in degrees (else a world file beside it)")
    img.add_argument("--color", metavar="#RRGGBB", help="obstacle colour in the image (default #ffff00)")
    img.add_argument("--tolerance", type=float, metavar="N", help="colour distance accepted, 0-441 (default 60)")
    img.add_argument("--image-crs", metavar="CRS", help="CRS of the world file (default EPSG:4326)")
    p.set_defaults(func=run)


def _image_options(args: argparse.Namespace) -> dict[str, Any]:
    opts: dict[str, Any] = {}
    if args.bounds:
        opts["bounds"] = args.bounds
    if args.color:
        opts["color"] = args.color
    if args.tolerance is not None:
        opts["tolerance"] = args.tolerance
    if args.image_crs:
        opts["crs"] = args.image_crs
    return opts


def _check_out(out: Path) -> None:
    """--out must be a folder we can write in (or one we can create): say so before planning."""
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: is a file, not a folder")
    if out.is_dir() and not os.access(out, os.W_OK | os.X_OK):
        raise UserError(f"--out {out}: the folder is not writable")
    parent = next((p for p in out.parents if p.exists()), Path("."))
    if not out.exists() and not parent.is_dir():
        raise UserError(f"--out {out}: {parent} is a file, not a folder")


def run(args: argparse.Namespace) -> int:
    from gcs.planning import compare, write_outputs
    from planner.formats.atomic import atomic_set
    from planner.maps import load_map
    from planner.plan import plan_routes
    from planner.profile import load_profile

    if not args.no_files:
        _check_out(Path(args.out))
    profile = load_profile(args.profile)
    if args.safety_radius is not None:
        if not (math.isfinite(args.safety_radius) and args.safety_radius >= 0):
            raise UserError(f"--safety-radius {args.safety_radius}: must be a distance >= 0")
        profile = profile.with_flight(safety_radius_m=args.safety_radius)
    obstacle_map = load_map(args.map, **_image_options(args))
    start = args.start or obstacle_map.takeoff
    goal = args.goal or obstacle_map.landing
    if start is None or goal is None:
        missing = "--from" if start is None else "--to"
        raise UserError(f"{args.map}: the map has no default takeoff/landing point: give {missing} LAT,LON")
    from gcs.decision import plan_decisions, plan_go_figures
    from gcs.decision.go import check_reserve
    from gcs.decision.needed import parse_wind

    wind = parse_wind(args.wind) if args.wind else None
    reserve = check_reserve(args.reserve)
    result = plan_routes(obstacle_map, start, goal, profile, model=args.model, method=args.method)
    figures = {**compare(result, profile), **bound_figures(result)}
    figures.update(plan_go_figures(plan_decisions(result, profile, wind, reserve), wind))
    files: dict[str, str] = {}
    if not args.no_files:
        stem = "demo" if args.map == "demo" else Path(args.map).stem
        out = Path(args.out)
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"--out {out}: cannot create the folder ({exc.strerror})") from None
        with atomic_set():  # the six files appear together or none does (Ctrl-C included)
            files = write_outputs(result, profile, out, stem)
    if args.json:
        print_json({"map": str(args.map), "from": list(start), "to": list(goal), **figures, "files": files})
        return 0
    print(render(figures, files))
    return 0


def bound_figures(result: PlanResult) -> dict[str, Any]:
    """The method, and how close EEPP is to the best any collision-free route could do."""
    bound = result.lower_bound_mission_j
    route_bound = result.lower_bound_route_j  # None exactly when `bound` is
    out: dict[str, Any] = {
        "method": result.method,
        "lower_bound_energy_wh": bound / 3600.0 if bound is not None else None,
        "lower_bound_route_energy_wh": route_bound / 3600.0 if route_bound is not None else None,
        "eepp_mission_energy_wh": result.mission_energy_j(result.eepp) / 3600.0,
        "gap_pct": result.gap_pct}
    if result.method == "optimal":
        out["eepp_optimised_from"] = result.eepp_from
        out["notes"] = list(result.notes)
    return out


def render(fig: dict[str, Any], files: dict[str, str]) -> str:
    spp, eepp = fig["routes"]["spp"], fig["routes"]["eepp"]

    def pct(key: str) -> float:
        a, b = spp[key], eepp[key]
        return 100.0 * (a - b) / a if a else float("nan")

    rows: list[tuple[str, Any, Any, float | str]] = [
        ("Total trajectory distance (m)", spp["distance_m"], eepp["distance_m"], pct("distance_m")),
        ("Flight time, route (s)", spp["time_s"], eepp["time_s"], pct("time_s")),
        (f"Predicted energy, route (Wh, {fig['model']})", spp["energy_wh"], eepp["energy_wh"], pct("energy_wh")),
        ("Energy incl. climb/descent (Wh)", spp["mission_energy_wh"], eepp["mission_energy_wh"], pct("mission_energy_wh")),
        ("SOC left (%)", spp["soc_left_pct"], eepp["soc_left_pct"], pct("soc_left_pct")),
        ("Peak power, route (W)", spp["peak_power_w"], eepp["peak_power_w"], pct("peak_power_w")),
        ("Waypoints", spp["waypoints"], eepp["waypoints"], pct("waypoints")),
    ]
    go = fig.get("go_routes")
    if go:  # go / no-go (gcs.decision): needed upper bound vs usable lower bound
        rows += [("Needed, upper bound (Wh)", go["spp"]["needed_upper_wh"], go["eepp"]["needed_upper_wh"], ""),
                 ("Usable, lower bound (Wh)", go["spp"]["usable_lower_wh"], go["eepp"]["usable_lower_wh"], ""),
                 (f"Go / no-go (reserve {go['eepp']['reserve_pct']:g} %)", go["spp"]["verdict"], go["eepp"]["verdict"], "")]
    lines = [format_table(["", "SPP", "EEPP", "(SPP-EEPP)/SPP %"], rows)]
    if go:
        for name in ("spp", "eepp"):
            lines.append(f"{name.upper()} {go[name]['go_reason']}")
    vis = fig["visibility_lower_bound_m"]
    lines.append(f"Visibility-graph lower bound of distance: {vis:.1f} m "
                 f"(SPP {100.0 * (spp['distance_m'] / vis - 1):.1f} % longer)")
    for name in ("spp_smoothed", "eepp_smoothed"):
        r = fig["routes"].get(name)
        if r:
            lines.append(f"{name.replace('_', ' ')} (shortcut, not flown by default): {r['distance_m']:.1f} m, "
                         f"{r['time_s']:.0f} s, {r['energy_wh']:.2f} Wh")
    for name in ("paper_eepp", "paper_eepp_smoothed", "visibility"):
        r = fig["routes"].get(name) if fig.get("method") == "optimal" else None
        if r:
            lines.append(f"{name.replace('_', ' ')} (compared, not flown): {r['distance_m']:.1f} m, "
                         f"{r['energy_wh']:.2f} Wh, mission {r['mission_energy_wh']:.2f} Wh")
    if fig.get("lower_bound_energy_wh") is not None:
        lines.append(f"Lower bound of any collision-free mission: {fig['lower_bound_energy_wh']:.2f} Wh "
                     f"(EEPP {fig['eepp_mission_energy_wh']:.2f} Wh is within {fig['gap_pct']:.1f} % of the best possible)")
    lines.append(f"Method: {fig.get('method', 'paper')}")
    lines.extend(f"Note: {note}" for note in fig.get("notes", []))
    t = fig["planning_time_s"]
    lines.append(f"Planning time: SPP {t['spp_s'] * 1000:.0f} ms, EEPP {t['eepp_s'] * 1000:.0f} ms "
                 f"(roadmap {t['roadmap_s'] * 1000:.0f} ms, {fig['roadmap']['nodes']} nodes, {fig['roadmap']['edges']} edges)")
    for what, path in files.items():
        lines.append(f"wrote {what}: {path}")
    return "\n".join(lines)
