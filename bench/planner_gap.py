"""What the gap between the default EEPP and the lower bound is made of, map by map.

The maps are bench/planner.py's (the demo, the study's seeded maps, maps not tuned on,
rectangles). For each, with L the length the bound starts from (no safe route is shorter) and E() the
model's route energy at cruise altitude (climb and landing are the same for every route,
and count in the denominator of every share, as in the bench's gap):
  bound slack = E(straight route of length L) - bound(L): what the bound gives away on
                a flight with no obstacles at all;
  length      = E(straight route of EEPP's length) - E(straight route of length L): the
                energy of the metres EEPP flies beyond L;
  turns       = E(EEPP) - E(straight route of EEPP's length): slowing for its corners
                (and the shorter plateaus of its legs);
  the three add up to the gap.
Also per map: whether EEPP's mission costs no more than the paper's EEPP, that EEPP
smoothed and the visibility path (<=min, as bench/planner.py asks for the default rule).

--px4 flies PX4's way at PX4's default parameters (planner.px4.profile_from_px4 with none
read): how PX4 SITL and the built-in vehicle fly, and what the app plans with when connected.

Usage: .venv/bin/python bench/planner_gap.py [--quick] [--px4] [--json]
Prints a table, then as its last line one JSON object (--json: only that).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import statistics
import sys

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != _HERE]

import numpy as np  # noqa: E402

from planner.plan import plan_routes  # noqa: E402
from planner.profile import load_profile  # noqa: E402
from planner.px4 import profile_from_px4  # noqa: E402


def _seeded_maps(quick: bool) -> list:
    import importlib.util

    spec = importlib.util.spec_from_file_location("bench_planner", os.path.join(_HERE, "planner.py"))
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.seeded_maps(quick)


def straight_j(model, length_m: float) -> float:
    return model.route_cost(np.array([[0.0, 0.0], [length_m, 0.0]]))[1]


def gap_parts(result) -> dict:
    """The gap of one plan split into bound slack, extra length and turns (percent of the bound)."""
    model, eepp = result.model, result.eepp
    bound = result.lower_bound_mission_j
    length = result.lower_bound_length_m
    e_l, e_len = straight_j(model, length), straight_j(model, eepp.distance_m)
    pct = 100.0 / bound
    others = ("paper_eepp", "paper_eepp_smoothed")
    least_other = min([result.mission_energy_j(result.paper[k]) for k in others if k in result.paper]
                      + [result.mission_energy_j(result.visibility)])
    return {"beats_all": bool(result.mission_energy_j(eepp) <= least_other + 1e-6), "visibility_m": length, "eepp_m": eepp.distance_m, "extra_length_pct": 100.0 * (eepp.distance_m / length - 1),
            "eepp_vertices": len(eepp.xy), "gap_pct": result.gap_pct,
            "slack_pct": (e_l - result.lower_bound_route_j) * pct, "length_pct": (e_len - e_l) * pct,
            "turns_pct": (eepp.energy_j - e_len) * pct}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer maps")
    ap.add_argument("--json", action="store_true", help="print only the JSON object")
    ap.add_argument("--px4", action="store_true", help="fly PX4's way at PX4's default parameters")
    args = ap.parse_args()
    out = io.StringIO() if args.json else sys.stdout
    profile = load_profile()
    if args.px4:
        profile = profile_from_px4({}, profile)[0]
    rows = {}
    with contextlib.redirect_stdout(out):
        way = "PX4's way (default parameters)" if args.px4 else "the profile's way"
        print(f"Gap of the default EEPP to the lower bound flown {way}, split (percent of the bound's mission energy)")
        print(f"{'map':12} {'L m':>7} {'EEPP m':>7} {'+len %':>6} {'verts':>5} {'gap %':>6} {'slack':>6} "
              f"{'length':>6} {'turns':>6} {'<=min':>5}")
        for name, m, s, g in _seeded_maps(args.quick):
            row = gap_parts(plan_routes(m, s, g, profile))
            rows[name] = row
            print(f"{name:12} {row['visibility_m']:7.1f} {row['eepp_m']:7.1f} {row['extra_length_pct']:6.2f} "
                  f"{row['eepp_vertices']:5d} {row['gap_pct']:6.2f} {row['slack_pct']:6.2f} {row['length_pct']:6.2f} "
                  f"{row['turns_pct']:6.2f} {str(row['beats_all']):>5}")
        ranked = sorted(rows, key=lambda k: rows[k]["gap_pct"])
        middle = ranked[(len(ranked) - 1) // 2: len(ranked) // 2 + 1]
        summary = {"trajectory": profile.flight.trajectory, "maps": len(rows),
                   "beats_all_maps": sum(r["beats_all"] for r in rows.values()), "median_gap_pct": statistics.median(r["gap_pct"] for r in rows.values()),
                   "max_gap_pct": max(r["gap_pct"] for r in rows.values()), "median_maps": middle}
        for part in ("slack_pct", "length_pct", "turns_pct"):
            summary[f"median_{part}"] = statistics.median(r[part] for r in rows.values())
        print(f"median gap {summary['median_gap_pct']:.2f} % (max {summary['max_gap_pct']:.2f} %), median map(s) "
              f"{', '.join(middle)}; medians of the parts: bound slack {summary['median_slack_pct']:.2f} %, "
              f"length {summary['median_length_pct']:.2f} %, turns {summary['median_turns_pct']:.2f} %; "
              f"EEPP <= min(paper EEPP, smoothed, visibility) on {summary['beats_all_maps']}/{summary['maps']} maps")
    print(json.dumps({"summary": summary, "maps": rows}))


if __name__ == "__main__":
    main()
