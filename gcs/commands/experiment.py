"""`eepp experiment`: the paper's experiment end to end on the built-in vehicle."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcs.output import format_table, print_json

if TYPE_CHECKING:  # imported when the command runs (`eepp --help` stays fast)
    from gcs.experiment.results import FlightResult
    from gcs.experiment.runner import ExperimentConfig


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "experiment",
        help="plan SPP and EEPP, fly both on the built-in vehicle, compare with the prediction",
        description="Plan the shortest (SPP) and energy-efficient (EEPP) routes, fly each "
        "REPEAT times on the built-in simulated vehicle through the real MAVLink link (a new "
        "seed and wind direction per repeat, the same for both routes), record and analyse "
        "every flight, and write a report (Markdown + PNG) like the paper's tables 2-5 and "
        "figures 12-18. With --random-maps N, run the ranking study instead: N seeded random "
        "maps, each route flown, how often the flights confirm EEPP's predicted saving; with the "
        "optimal method the paper's EEPP is flown too, in the same repeats, to compare the methods.",
    )
    p.add_argument("--map", default="demo", help="demo (bundled) or a map file (GeoJSON, KML, image)")
    p.add_argument("--method", choices=("optimal", "paper"), default="optimal",
                   help="planning method of the routes (default optimal; paper: the paper's Voronoi "
                   "SPP/EEPP, as docs/results.md's paper tables)")
    p.add_argument("--repeat", type=int, default=3, help="flights per route (default 3)")
    p.add_argument("--wind", type=float, default=2.0, metavar="SPEED",
                   help="wind speed in m/s (default 2, the paper's experiment day); its direction is drawn per repeat")
    p.add_argument("--out", type=Path, default=Path("experiment"), metavar="DIR", help="report folder (default ./experiment)")
    p.add_argument("--flights", type=Path, metavar="DIR",
                   help="where the recordings and vehicle truth go (default OUT/flights)")
    p.add_argument("--speed", type=float, default=50.0, help="simulation speed-up (default 50)")
    p.add_argument("--jobs", type=int, default=2, help="flights at the same time (default 2)")
    p.add_argument("--seed", type=int, default=1, help="base seed of the repeats (default 1)")
    p.add_argument("--profile", type=Path, help="vehicle profile the planner predicts with (default: bundled F450)")
    p.add_argument("--vehicle-profile", type=Path,
                   help="profile the simulated vehicle really flies with (default: the same); "
                   "a different one shows what calibration is for")
    p.add_argument("--battery", choices=("model", "px4sitl"), default="model",
                   help="vehicle battery telemetry: full pack model, or PX4 SITL's (no current, pack voltage only)")
    p.add_argument("--random-maps", type=int, metavar="N",
                   help="run the ranking study: fly N random maps on which EEPP and SPP differ")
    p.add_argument("--first-map-seed", type=int, default=1, help="seed of the first random map (default 1)")
    p.add_argument("--flight-timeout", type=float, metavar="SECONDS",
                   help="wall time one flight (with its analysis) may take before it counts as failed "
                   "(default: from its predicted time and --speed; raise it on a busy machine)")
    p.add_argument("--time-limit", type=float, metavar="MINUTES",
                   help="start no flight after this many minutes (wall); the rest are listed as not flown")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def _config(args: argparse.Namespace) -> ExperimentConfig:
    from gcs.experiment.runner import ExperimentConfig

    return ExperimentConfig(
        map=args.map, method=args.method, repeat=args.repeat, wind_mps=args.wind, speed=args.speed, jobs=args.jobs,
        seed=args.seed, out_dir=args.out, flights_dir=args.flights, profile=args.profile, vehicle_profile=args.vehicle_profile,
        battery=args.battery, timeout_s=args.flight_timeout, time_limit_s=None if args.time_limit is None else 60.0 * args.time_limit,
        command="eepp " + " ".join(sys.argv[1:]) if sys.argv[1:2] == ["experiment"] else "",
    )


def _say(text: str, quiet: bool) -> None:
    if not quiet:
        print(text, file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    config = _config(args)
    config.check()
    if args.random_maps is not None:
        return _run_ranking(args, config)
    from gcs.experiment.report import write_report
    from gcs.experiment.runner import run_experiment

    def progress(f: FlightResult) -> None:
        status = f"{f.energy_wh:.2f} Wh in {f.time_s:.0f} s" if f.ok else f"failed: {f.error}"
        _say(f"  {f.route} repeat {f.repeat}: {status} ({f.wall_s:.0f} s wall)", args.json)

    _say(f"planning on {config.map} ({config.method} method), then {2 * config.repeat} flights at {config.speed:g}x, {config.jobs} at a time", args.json)
    result = run_experiment(config, progress)
    paths = write_report(result, config.out_dir)
    summary = result.summary() | {"report": str(paths["report"]), "figures": {k: str(v) for k, v in paths.items()}}
    if args.json:
        print_json(summary)
    else:
        print(_describe(summary))
        print(f"\nreport: {paths['report']}")
    return 0 if summary["flights_ok"] == summary["flights"] else 1


def _cell(spread: dict[str, Any]) -> str:
    mean, sd, n = spread["mean"], spread["sd"], spread["n"]
    if not n or mean is None or not math.isfinite(mean):
        return "-"
    return f"{mean:.2f}" if n == 1 else f"{mean:.2f} ± {sd:.2f}"


def _describe(s: dict[str, Any]) -> str:
    rows = []
    for route, r in s["routes"].items():
        p, f, e = r["predicted"], r["flown"], r["energy_error_pct"]
        rows.append([route.upper(), p["distance_m"], _cell(f["distance_m"]), p["mission_energy_wh"],
                     _cell(f["energy_wh"]), _cell(e["physics"]), _cell(e["paper"]), p["soc_left_pct"],
                     _cell(f["soc_left_pct"])])
    table = format_table(
        ["route", "plan m", "flown m", "physics Wh", "flown Wh", "physics err %", "paper err %",
         "plan SOC %", "flown SOC %"],
        rows,
    )
    d = s["difference_pct"]
    return (
        f"{s['flights_ok']}/{s['flights']} flights ok, wind {s['wind_mps']:g} m/s\n{table}\n"
        f"(SPP - EEPP)/SPP: predicted energy {d['predicted_energy']:.2f} %, flown energy "
        f"{_cell(d['flown_energy_wh'])} %"
    )


def _run_ranking(args: argparse.Namespace, config: ExperimentConfig) -> int:
    from gcs.experiment.ranking import run_ranking, save_ranking, write_ranking

    result = run_ranking(config, args.random_maps, args.first_map_seed, lambda t: _say(t, args.json))
    save_ranking(result, config.flights_dir or config.out_dir / "flights")
    paths = write_ranking(result, config.out_dir)
    summary = result.summary() | {"report": str(paths["report"])}
    if args.json:
        print_json(summary)
    else:
        print(
            f"{config.method} routes, {summary['decided_maps']} maps with different routes of {summary['maps']}: "
            f"EEPP's saving over SPP confirmed on {summary['confirmed_pct']:.1f} % "
            f"(prediction scatter {summary['prediction_scatter_pct']:.2f} %)"
        )
        m = summary["method_comparison"]
        if m is not None:
            print(f"default EEPP below the paper's EEPP on {m['default_lower_pct']:.1f} % of {m['decided_maps']} maps "
                  f"({m['default_lower_clear_margin_pct']:.1f} % of the {m['clear_margin_maps']} predicted to "
                  "differ by more than the flight noise)")
        print(f"report: {paths['report']}")
    flights_ok = all(f.ok for f in result.flights)
    return 0 if flights_ok else 1
