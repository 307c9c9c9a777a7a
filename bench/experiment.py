"""Benchmark of the experiment: prediction error of both energy models against flights of the
built-in vehicle, and the wall time a flight takes (how fast a study runs).

    .venv/bin/python bench/experiment.py [--method optimal] [--repeat 2] [--wind 2] [--speed 50] [--jobs 2]
    .venv/bin/python bench/experiment.py --study docs/results.md [--repeat 5] [--maps 30] [--ranking-repeat 3]

The second form runs the whole study behind docs/results.md (experiment without and with
wind, calibration, ranking over random maps, PX4-SITL-like telemetry, all with the paper's
routes; then the default method's routes on the same random maps, paired repeats) and writes it.

Targets: physics model within +-10 % of the flown energy on every flight; EEPP never
predicted to cost more than SPP; a flight at --speed 50 takes a few seconds of wall time.
Prints a readable table, then as its last line one JSON object of the figures.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

# bench/ holds scripts named like our packages (bench/planner.py): keep them off the path.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

from gcs.experiment.runner import ExperimentConfig, run_experiment  # noqa: E402
from gcs.experiment.stats import error_pct  # noqa: E402
from gcs.output import format_table, print_json  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--wind", type=float, default=2.0)
    ap.add_argument("--speed", type=float, default=50.0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--map", default="demo")
    ap.add_argument("--method", choices=("optimal", "paper"), default="optimal", help="planning method (first form)")
    ap.add_argument("--ranking-repeat", type=int, default=3,
                    help="paired repeats per map of the study's default-method ranking part")
    ap.add_argument("--study", type=Path, metavar="RESULTS_MD", help="run the full study, write this page")
    ap.add_argument("--maps", type=int, default=30, help="random maps of the study's ranking part")
    ap.add_argument("--work", type=Path, help="where the study keeps recordings (default: a temporary folder)")
    ap.add_argument("--render", type=Path, metavar="PICKLE",
                    help="with --study: rewrite the page from a finished study's WORK/study.pickle, flying nothing")
    args = ap.parse_args(argv)
    if args.study and args.render:
        import pickle

        from gcs.experiment.study import render

        with open(args.render, "rb") as fh:
            render(pickle.load(fh), args.study)
        return 0
    if args.study:
        return study(args)
    with tempfile.TemporaryDirectory() as tmp:
        config = ExperimentConfig(map=args.map, method=args.method, repeat=args.repeat, wind_mps=args.wind,
                                  speed=args.speed, jobs=args.jobs, out_dir=Path(tmp))
        result = run_experiment(config)
    rows, physics_errors = [], []
    for f in result.flights:
        p = result.predictions[f.route]
        phys = error_pct(p.mission_energy_wh, f.energy_wh)
        paper = error_pct(p.energy_wh_paper, f.energy_wh)
        if f.ok:
            physics_errors.append(phys)
        rows.append([f.route, f.repeat, "ok" if f.ok else f.error[:40], f.energy_wh, p.mission_energy_wh,
                     phys, paper, f.time_s, f.wall_s, f.time_s / f.wall_s if f.wall_s else math.nan])
    print(format_table(["route", "repeat", "status", "flown Wh", "physics Wh", "physics err %",
                        "paper err %", "flight s", "wall s", "speed-up"], rows))
    ok = [f for f in result.flights if f.ok]
    figures = {
        "flights": len(result.flights),
        "flights_ok": len(ok),
        "physics_max_abs_error_pct": max((abs(e) for e in physics_errors), default=math.nan),
        "physics_mean_error_pct": sum(physics_errors) / len(physics_errors) if physics_errors else math.nan,
        "paper_mean_error_pct": result.model_error_pct("spp", "paper").mean,
        "eepp_predicted_le_spp": result.predictions["eepp"].mission_energy_wh <= result.predictions["spp"].mission_energy_wh,
        "wall_per_flight_s": sum(f.wall_s for f in ok) / len(ok) if ok else math.nan,
        "study_wall_time_s": result.wall_s,
        "target_physics_within_pct": 10.0,
    }
    print_json(figures)
    return 0 if ok and figures["physics_max_abs_error_pct"] <= 10.0 else 1


def study(args: argparse.Namespace) -> int:
    from gcs.experiment.study import run_study

    command = (f".venv/bin/python bench/experiment.py --study {args.study} --repeat {args.repeat} "
               f"--maps {args.maps} --ranking-repeat {args.ranking_repeat} --speed {args.speed:g} --jobs {args.jobs}")
    with tempfile.TemporaryDirectory() as tmp:
        s = run_study(args.study, args.work or Path(tmp), repeat=args.repeat, maps=args.maps,
                      ranking_repeat=args.ranking_repeat, speed=args.speed, jobs=args.jobs, command=command,
                      say=lambda t: print(t, file=sys.stderr, flush=True))
    worst = {name: max(max(abs(e.min), abs(e.max)) for e in
                       (r.model_error_pct(route, "physics") for route in ("spp", "eepp")))
             for name, r in (("calm", s.calm), ("wind2", s.windy), ("calibrated", s.cal_after))}
    rows = [[name, value] for name, value in worst.items()]
    print(format_table(["experiment", "physics worst |error| %"], rows))
    print_json({
        "physics_worst_abs_error_calm_pct": worst["calm"],
        "physics_worst_abs_error_wind2_pct": worst["wind2"],
        "physics_worst_abs_error_calibrated_pct": worst["calibrated"],
        "paper_mean_error_calm_pct": s.calm.model_error_pct("spp", "paper").mean,
        "ranking_confirmed_pct": s.ranking.confirmed_pct,
        "ranking_decided_maps": len(s.ranking.decided),
        "optimal_ranking_confirmed_pct": s.ranking_optimal.confirmed_pct if s.ranking_optimal else math.nan,
        "optimal_below_paper_eepp_clear_margin_pct": (
            s.ranking_optimal.method_lower_pct(s.ranking_optimal.method_clear_margin) if s.ranking_optimal else math.nan),
        "flights": sum(len(r.flights) for r in (s.calm, s.windy, s.cal_before, s.cal_after, s.px4))
        + len(s.ranking.flights) + (len(s.ranking_optimal.flights) if s.ranking_optimal else 0),
        "target_physics_within_pct": 10.0,
        "target_ranking_confirmed_pct": 90.0,
    })
    return 0


if __name__ == "__main__":
    sys.exit(main())
