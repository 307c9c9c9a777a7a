"""PX4's way priced from tables (planner.compiled's `_ramp_tables`, `_brake_table`): how far
the tables' ramp energies are from a fine quadrature, by the jerk tables' size, beside the
reference's rules (planner.speed.phase_energy_j: the Gauss rule on each span of constant
jerk, and the rule it had over the whole ramp, across the kinks).

Ramps are drawn as tests/planner/test_px4_pricing.py draws them (any speed to any higher one,
a third squeezed into a short leg's room), with its fine quadrature (200 slices of each span
of constant jerk), on its parameter sets "defaults", "gentle" and "stiff".

Usage: .venv/bin/python bench/px4_tables.py [--ramps N] [--sizes 201x33 101x17 ...] [--json]
Prints a table, then as its last line one JSON object (--json: only that).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import sys
import time

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != _HERE]
sys.path.insert(0, os.path.dirname(_HERE))  # the tests' helpers

import numpy as np  # noqa: E402

from planner import compiled  # noqa: E402
from planner.power import PowerModel  # noqa: E402
from planner.speed import phase_energy_j  # noqa: E402
from tests.planner.test_px4_pricing import PROFILES, _fine_ramp_j, _whole_ramp_j, drawn_phases  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ramps", type=int, default=300, help="ramps drawn a parameter set (300)")
    ap.add_argument("--sizes", nargs="*", default=[f"{compiled.JERK_SPEEDS}x{compiled.JERK_TIMES}"],
                    help="jerk tables' speeds x durations (default: planner.compiled's)")
    ap.add_argument("--json", action="store_true", help="print only the JSON object")
    args = ap.parse_args()
    out: dict = {}
    with contextlib.redirect_stdout(io.StringIO()) if args.json else contextlib.nullcontext():
        print(f"{'set':9} {'rule':18} {'max rel':>9} {'median':>9} {'build s':>8} {'floats':>7}")
        for name in ("defaults", "gentle", "stiff"):
            profile = PROFILES[name]
            power = PowerModel(profile.airframe)
            phases = drawn_phases(profile, "ramp", args.ramps, seed=5)
            exact = np.array([_fine_ramp_j(ph, profile) for ph in phases])
            rules = {"reference (spans)": [phase_energy_j(ph, power.flight_power_w, profile.flight) for ph in phases],
                     "whole ramp (old)": [_whole_ramp_j(ph, profile) for ph in phases]}
            row: dict = {}
            for rule, energies in rules.items():
                err = np.abs(np.array(energies) - exact) / exact
                print(f"{name:9} {rule:18} {err.max():9.2e} {np.median(err):9.2e}")
                row[rule] = {"max_rel": float(err.max()), "median_rel": float(np.median(err))}
            for size in args.sizes:
                speeds, times = (int(x) for x in size.split("x"))
                compiled.JERK_SPEEDS, compiled.JERK_TIMES = speeds, times
                compiled._ramp_tables.cache_clear()
                c0 = time.process_time()
                terms = compiled.px4_terms(profile)
                build_s = time.process_time() - c0
                got = np.array([compiled.px4_phase_energy_j(compiled.RAMP, ph.v0, ph.v1, ph.duration_s, terms)
                                for ph in phases])
                err = np.abs(got - exact) / exact
                print(f"{name:9} {'tables ' + size:18} {err.max():9.2e} {np.median(err):9.2e} {build_s:8.3f} {terms.size:7d}")
                row[f"tables_{size}"] = {"max_rel": float(err.max()), "median_rel": float(np.median(err)),
                                         "build_cpu_s": build_s, "floats": int(terms.size)}
            out[name] = row
    print(json.dumps(out))


if __name__ == "__main__":
    main()
