"""SOC estimation accuracy and filter throughput on simulated flights (issue 2's targets).

Truth: the pack model (seeded cell-to-cell spread of capacity, resistance, SOC) flying a
synthetic hover / cruise-with-bursts / aggressive power profile. Telemetry: cell voltages
with 5 mV Gaussian noise, current with 0.1 A noise and a +0.2 A sensor bias, at 10 Hz with
20 % of the samples lost at random (irregular steps). Our EKF starts 30 % below the true
SOC (sigma 30 %); the PX4-style baseline starts the way PX4 does, from the voltage. Scores are for the pack SOC (the weakest cell, equation 27) and for
the worst single cell.

Then issue 14's mismatch cases (battery.mismatch; the PyBaMM ones need the `test` extra),
and the throughput: the compiled step (battery.ekf_kernel) beside the numpy step it replaced
(tests/battery/test_ekf_reference.py), and what compiling costs a process that starts.

Usage: .venv/bin/python bench/battery_accuracy.py [--minutes 10] [--seed 0] [--throughput-only]
       [--mismatch-only]
       [--reference-step]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

# the repository root, for tests.battery (the reference step, the PyBaMM truth)
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


from battery.ekf import CellEkf
from battery.estimator import PackEstimator
from battery.evaluation import SensorNoise, run_batch, run_flight, telemetry
from battery.flights import FLIGHTS, power_profile
from battery.pack import load_pack_spec
from battery.simulate import simulate_power_trace

TARGETS = {"rmse_pct": 1.0, "inside_3sigma_pct": 99.0, "converge_s": 60.0,
           "baseline_ratio": 3.0, "cell_steps_per_s": 100_000}


REPEATS = 5  # throughput: the best of 5 runs (the build machine is shared)


def _reference_step():
    """The EKF step in numpy, as it was before the compiled one (tests/battery, a frozen
    copy), or None where the tests are not installed."""
    try:
        from tests.battery.test_ekf_reference import ReferenceCellEkf
    except ImportError as exc:
        print(f"(reference step not available: {exc})")
        return None
    return ReferenceCellEkf


class GenericPathEkf(CellEkf):
    """CellEkf under another name: PackEstimator takes its compiled per-sample path
    (CellEkf.step_pack, the SOP's compiled inputs) only for CellEkf itself, so this runs the
    update as it was before that path: the compiled step, then the sibling check, the
    readout and the SOP's inputs from Python."""


def best_rates(run_once, filters: dict) -> dict:
    """{name: best cell-steps per CPU-second} of run_once(filter_class) -> (cell-steps,
    CPU s), the filters taking turns in every repeat so that both see the same load."""
    best = dict.fromkeys(filters, 0.0)
    for _ in range(REPEATS):
        for name, cls in filters.items():
            steps, seconds = run_once(cls)
            best[name] = max(best[name], steps / max(seconds, 1e-9))
    return best


def throughput(spec, cells: int, filters: dict, steps: int = 3000) -> dict:
    """Cell-steps per CPU-second of the EKF step alone (`cells` filtered together).

    CPU time of this process, not wall time: the build machine is shared, and wall time
    there measures the other jobs as much as this filter.
    """
    model = spec.cell_model().subset(np.zeros(cells, dtype=int))  # nominal cells
    rng = np.random.default_rng(0)
    volts = 3.9 + 0.005 * rng.standard_normal((steps, cells))
    mask = np.ones(cells, bool)

    def run_once(cls):
        ekf = cls(model, np.full(cells, 0.8), np.full(cells, 0.3), estimate_resistance=True,
                  estimate_offset=True, estimate_capacity=True)
        t0 = time.process_time()
        for k in range(steps):
            ekf.step(0.1, 15.0, 15.0, volts[k], mask)
        return steps * cells, time.process_time() - t0

    return best_rates(run_once, filters)


def update_throughput(spec, sensor: SensorNoise, seed: int, filters: dict,
                      minutes: float = 5.0) -> dict:
    """Cell-steps per CPU-second of `PackEstimator.update` on one pack: a cruise's 10 Hz
    telemetry with samples lost (irregular steps), parsing, the filter, SOP (once per
    second) and the published estimate; the Measurements are made beforehand."""
    import battery.estimator

    t, p = power_profile("cruise", minutes, seed=seed)
    _, samples = telemetry(simulate_power_trace(spec, t, p, seed=seed), sensor, seed)

    def run_once(cls):
        battery.estimator.CellEkf = cls  # the estimator's filter class, for this run
        try:
            est = PackEstimator(spec, initial_soc=0.7, initial_soc_sigma=0.3)
            t0 = time.process_time()
            for m in samples:
                est.update(m)
            return len(samples) * spec.ns, time.process_time() - t0
        finally:
            battery.estimator.CellEkf = CellEkf

    return best_rates(run_once, filters)


# a process that starts the estimator: imports it, makes one, and fuses its first samples
_START = """
import json, sys, time
cpu0, wall0 = time.process_time(), time.perf_counter()
from battery.estimator import PackEstimator
from battery.measurement import Measurement
from battery.pack import load_pack_spec
cpu1, wall1 = time.process_time(), time.perf_counter()
est = PackEstimator(load_pack_spec(), initial_soc=0.8, initial_soc_sigma=0.1)
est.update(Measurement(0.0, 10.0, [3.9, 3.91, 3.9, 3.89], None))
wall2 = time.perf_counter()
est.update(Measurement(0.1, 10.0, [3.9, 3.91, 3.9, 3.89], None))
wall3 = time.perf_counter()
print(json.dumps({"import_cpu_s": cpu1 - cpu0, "import_wall_s": wall1 - wall0,
                  "first_sample_s": wall2 - wall1, "second_sample_s": wall3 - wall2}))
"""


def startup_section() -> dict:
    """What the compiled step costs a process at start: importing battery.estimator with
    numba's cache empty (the first run after an install: everything is compiled) and full
    (every later run), and the first two samples after it (no compile: the signatures are
    compiled at import). Fresh processes, cache in a temporary NUMBA_CACHE_DIR; CPU time
    is the child's (its wall time counts the machine's other jobs)."""
    root = Path(__file__).resolve().parents[1]
    runs = {}
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for name in ("cold", "warm"):
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            out = subprocess.run([sys.executable, "-c", _START], cwd=root, env=env, check=True,
                                 capture_output=True, text=True).stdout
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            runs[name] = {**json.loads(out.splitlines()[-1]),
                          "process_cpu_s": (after.ru_utime + after.ru_stime)
                          - (before.ru_utime + before.ru_stime)}
    print("\nstart-up (fresh process: import battery.estimator, then its first two samples)")
    print(f"{'numba cache':<14}{'import CPU s':>13}{'import wall s':>14}{'1st sample ms':>15}"
          f"{'2nd sample ms':>15}{'process CPU s':>15}")
    for name, r in runs.items():
        print(f"{name:<14}{r['import_cpu_s']:>13.2f}{r['import_wall_s']:>14.2f}"
              f"{1e3 * r['first_sample_s']:>15.2f}{1e3 * r['second_sample_s']:>15.2f}"
              f"{r['process_cpu_s']:>15.2f}")
    return {f"{name}_cache_{key}": value for name, r in runs.items() for key, value in r.items()}


def throughput_section(spec, sensor: SensorNoise, seed: int, batch_rate: float | None) -> tuple:
    """The throughput table, the numpy step beside the compiled one: (rates, checks)."""
    filters = {"compiled": CellEkf}
    reference = _reference_step()
    if reference is not None:
        filters = {"numpy": reference, "compiled": CellEkf}
    update = update_throughput(spec, sensor, seed, {**filters, "generic": GenericPathEkf})
    rows = [
        (f"one {spec.ns}-cell pack: PackEstimator.update (incl. SOP)", "cell_steps_per_s",
         {k: v for k, v in update.items() if k != "generic"}, True),
        ("  the same, its generic path (no step_pack, no sop_inputs)",
         "generic_path_cell_steps_per_s",
         {"compiled": update["generic"]}, False),
        (f"one {spec.ns}-cell pack: EKF step", "ekf_step_cell_steps_per_s",
         throughput(spec, spec.ns, filters), True),
        ("batched EKF step, 64 cells", "batched_64_cells_cell_steps_per_s",
         throughput(spec, 64, filters), True),
        ("batched EKF step, 256 cells", "batched_256_cells_cell_steps_per_s",
         throughput(spec, 256, filters, steps=1000), False),
        # the bank of OCV curves (battery.ocv_bank): every curve's filters in one step
        (f"one {spec.ns}-cell pack: update, OCV bank on", "ocv_bank_cell_steps_per_s",
         update_throughput(spec.with_overrides({"ocv_candidates": "chemistries"}), sensor,
                           seed, {"compiled": CellEkf}), False),
    ]
    if batch_rate is not None:
        rows.append(("Monte-Carlo run, one batched EKF (compiled step)",
                     "batched_monte_carlo_cell_steps_per_s", {"compiled": batch_rate}, False))
    target = TARGETS["cell_steps_per_s"]
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"\nthroughput, cell-steps per CPU-second (best of {REPEATS}, the steps taking turns; "
          f"target {target:,}; load average {load}); numpy: the step before the compiled one")
    print(f"{'what':<54}{'numpy':>11}{'compiled':>11}{'speed-up':>10}{'target':>8}")
    rates, checks = {"load_average_1min": os.getloadavg()[0]}, {}
    for label, key, rate, checked in rows:
        fast, ref = rate["compiled"], rate.get("numpy", math.nan)
        met = ("yes" if fast >= target else "NO") if checked else ""
        ref_s = "-" if math.isnan(ref) else f"{ref:,.0f}"
        gain = "-" if math.isnan(ref) else f"{fast / ref:.2f}x"
        print(f"{label:<54}{ref_s:>11}{fast:>11,.0f}{gain:>10}{met:>8}")
        rates[key] = fast
        if "numpy" in rate:
            rates[f"numpy_{key}"] = ref
        if checked:
            checks[{"cell_steps_per_s": "throughput_one_pack_update",
                    "ekf_step_cell_steps_per_s": "throughput_one_pack_step",
                    "batched_64_cells_cell_steps_per_s": "throughput_batched_64"}[key]] = fast >= target
    return rates, checks


def mismatch_section(spec, seed: int) -> dict:
    """Issue 14: the filter's model is not the cell. Our ECM with changed parameters, a
    start under load, noise, an offset (battery.mismatch.ecm_cases), and, where PyBaMM is
    installed (the `test` extra), a cell of another chemistry (Chen2020 NMC811 SPMe) read
    through our LiPo table, from full, and the same cell with a pack fitted to its bench
    discharge (`eepp battery fit`), on flights the fit did not see."""
    from battery.mismatch import TARGET_INSIDE_3SIGMA, TARGET_RMSE, ecm_cases, run_case

    results = []
    for name, trace, kw in ecm_cases(spec, seed=seed):
        results.append(run_case(name, spec, trace, seed=seed, **kw))
        # the same with the bank of OCV curves (battery.ocv_bank)
        results.append(run_case(f"{name}, OCV bank", spec, trace, seed=seed, ocv_bank=True, **kw))
    try:
        results += _pybamm_cases(spec)
    except ImportError as exc:  # PyBaMM is a test dependency
        print(f"(PyBaMM cases skipped: {exc})")
    print(f"\nmismatch cases (issue 14), seed {seed}: targets SOC RMSE <= {100 * TARGET_RMSE:g} %, "
          f">= {100 * TARGET_INSIDE_3SIGMA:g} % inside 3σ, no non-physical state")
    print(f"{'case':<52}{'RMSE %':>8}{'in 3σ %':>9}{'bad':>6}{'end err %':>11}{'end σ %':>9}{'met':>5}")
    out = {}
    for r in results:
        print(f"{r.name:<52}{fmt(100 * r.soc_rmse):>8}{fmt(100 * r.inside_3sigma, 1):>9}"
              f"{r.nonphysical_samples:>6}{fmt(100 * r.final_error):>11}{fmt(100 * r.final_sigma):>9}"
              f"{'yes' if r.met else 'NO':>5}")
        name = r.name.lower().replace("+", "plus ").replace("-", "minus ")
        key = "mismatch_" + "_".join("".join(c if c.isalnum() else " " for c in name).split())
        out[f"{key}_soc_rmse_pct"] = 100 * r.soc_rmse
        out[f"{key}_inside_3sigma_pct"] = 100 * r.inside_3sigma
        out[f"{key}_nonphysical_samples"] = r.nonphysical_samples
    out["mismatch_cases_met"] = sum(r.met for r in results)
    out["mismatch_cases"] = len(results)
    return out


def _pybamm_cases(spec) -> list:
    import tempfile
    from pathlib import Path

    from battery.fit import fit_bench_discharge, write_pack
    from battery.mismatch import run_case, trace_from_arrays
    from battery.pack import load_pack_spec
    from tests.battery import pybamm_truth as pt

    chem = spec.with_overrides({"ns": 1, "capacity_ah": 5.0, "ecm_capacity_ah": 5.0,
                                "resistance_scale": 1.0, "v_min_v": 2.5, "v_max_v": 4.2,
                                "c_rate": 3.0})
    bench = pt.bench_discharge()
    i, v = bench.noisy(11, voltage_sigma_v=0.001, current_sigma_a=0.005)
    with tempfile.TemporaryDirectory() as tmp:
        path, _ = write_pack(fit_bench_discharge(bench.t_s, i, v), Path(tmp) / "m50.toml",
                             name="m50", ns=1, v_min_v=2.5, v_max_v=4.2, c_rate=3.0,
                             sources=["PyBaMM bench"])
        fitted = load_pack_spec(path)
    out = []
    for label, pack, seed, soc0, minutes in (
        ("NMC, LiPo table, from full", chem, 1, 1.0, 20.0),
        ("NMC, LiPo table, from full", chem, 2, 1.0, 20.0),
        ("NMC, LiPo table, from full", chem, 3, 1.0, 20.0),
        ("NMC, LiPo table, from full", chem, 5, 1.0, 25.0),
        ("NMC, fitted pack", fitted, 21, 1.0, 20.0),
        ("NMC, fitted pack", fitted, 22, 0.9, 15.0),
        ("NMC, fitted pack", fitted, 23, 0.7, 15.0),
    ):
        run = pt.flight(seed, minutes, soc0)
        trace = trace_from_arrays(run.t_s, run.current_a, run.voltage_v[:, None], run.soc[:, None])
        out.append(run_case(f"{label} (flight {seed})", pack, trace, seed=seed))
        if pack is chem:  # a fitted pack runs its measured table alone
            out.append(run_case(f"{label}, OCV bank (flight {seed})", pack, trace, seed=seed,
                                ocv_bank=True))
    return out


def fmt(x: float, digits: int = 2) -> str:
    return "-" if not math.isfinite(x) else f"{x:.{digits}f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--packs", type=int, default=8,
                        help="seeded packs per profile in the Monte-Carlo run (default 8)")
    parser.add_argument("--throughput-only", action="store_true",
                        help="only the throughput table (and its JSON line)")
    parser.add_argument("--mismatch-only", action="store_true",
                        help="only the mismatch cases (issue 14), with and without the OCV bank")
    parser.add_argument("--reference-step", action="store_true",
                        help="the accuracy figures with the EKF step before the fast one "
                             "(to compare: they are the same to rounding)")
    args = parser.parse_args()
    if args.reference_step:
        import battery.estimator
        import battery.evaluation
        import battery.mismatch

        reference = _reference_step()
        if reference is None:
            raise SystemExit("--reference-step: the reference step needs tests/battery")
        for module in (battery.estimator, battery.evaluation, battery.mismatch):
            module.CellEkf = reference  # every place that makes or checks a CellEkf
        print(f"(accuracy figures with the reference step, {reference.__name__})")
    spec = load_pack_spec()
    sensor = SensorNoise(cell_voltage_sigma_v=0.005, current_sigma_a=0.1, current_bias_a=0.2,
                         drop_fraction=0.2)
    if args.mismatch_only:
        print(json.dumps({"seed": args.seed, **mismatch_section(spec, args.seed)}))
        return
    if args.throughput_only:
        rates, checks = throughput_section(spec, sensor, args.seed, None)
        rates.update(startup_section())
        print(json.dumps({"seed": args.seed, **rates,
                          **{f"target_{k}_met": v for k, v in checks.items()}}))
        return
    rows, figures = [], {}
    for flight in FLIGHTS:
        run = run_flight(spec, flight, args.minutes, args.seed, initial_soc=1.0,
                         start_error=-0.3, sensor=sensor)
        worst = max(run.ekf_cells, key=lambda s: s.rmse if math.isfinite(s.rmse) else 1e9)
        # whole-flight RMSE for both (the baseline never gets within 2 % to "converge")
        ratio = run.baseline.rmse_all / run.ekf.rmse_all
        rows.append((flight, "EKF pack (min)", run.ekf))
        rows.append((flight, "EKF worst cell", worst))
        rows.append((flight, "PX4-style", run.baseline))
        figures[flight] = {
            "soc_rmse_pct": 100 * run.ekf.rmse,
            "soc_max_error_pct": 100 * run.ekf.max_error,
            "converge_time_s": run.ekf.converge_time_s,
            "inside_3sigma_pct": 100 * run.ekf.coverage_3sigma,
            "worst_cell_soc_rmse_pct": 100 * worst.rmse,
            "worst_cell_inside_3sigma_pct": 100 * min(c.coverage_3sigma for c in run.ekf_cells),
            "soc_rmse_whole_flight_pct": 100 * run.ekf.rmse_all,
            "baseline_soc_rmse_pct": 100 * run.baseline.rmse,
            "baseline_soc_rmse_whole_flight_pct": 100 * run.baseline.rmse_all,
            "baseline_soc_max_error_pct": 100 * float(np.max(np.abs(run.baseline_soc - run.truth_soc))),
            "baseline_converge_time_s": run.baseline.converge_time_s,
            "baseline_ratio": ratio,
        }
    # a harder start: mid-SOC, where the OCV curve is flat and one voltage says little
    mid = run_flight(spec, "cruise", 5.0, args.seed, initial_soc=0.65, start_error=-0.3,
                     sensor=sensor)
    rows.append(("cruise*", "EKF pack (min)", mid.ekf))
    rows.append(("cruise*", "PX4-style", mid.baseline))
    figures["midstart"] = {
        "soc_rmse_pct": 100 * mid.ekf.rmse, "soc_max_error_pct": 100 * mid.ekf.max_error,
        "converge_time_s": mid.ekf.converge_time_s,
        "inside_3sigma_pct": 100 * mid.ekf.coverage_3sigma,
        "baseline_soc_rmse_whole_flight_pct": 100 * mid.baseline.rmse_all,
    }
    # telemetry without a current sensor (PX4 SITL reports -1 A) and without cell voltages
    for key, label, kwargs in (("voltage_only", "cruise-noI", {"current": False}),
                               ("pack_voltage_only", "cruise-pack", {"cells": False})):
        r = run_flight(spec, "cruise", args.minutes, args.seed, initial_soc=1.0,
                       start_error=-0.3, sensor=sensor, **kwargs)
        rows.append((label, "EKF pack (min)", r.ekf))
        rows.append((label, "PX4-style", r.baseline))
        figures[key] = {
            "soc_rmse_pct": 100 * r.ekf.rmse, "soc_max_error_pct": 100 * r.ekf.max_error,
            "converge_time_s": r.ekf.converge_time_s,
            "inside_3sigma_pct": 100 * r.ekf.coverage_3sigma,
            "worst_cell_inside_3sigma_pct": 100 * min(c.coverage_3sigma for c in r.ekf_cells),
            "baseline_soc_rmse_whole_flight_pct": 100 * r.baseline.rmse_all,
        }
    print(f"SOC estimation, {args.minutes:g} min flights on {spec.name}, seed {args.seed}: "
          f"5 mV / 0.1 A noise, +0.2 A current bias, EKF started 30 % low")
    print(f"{'flight':<12}{'estimator':<16}{'RMSE %':>8}{'max %':>8}{'conv s':>8}{'in 3σ %':>9}"
          f"{'RMSE all %':>11}")
    for flight, name, s in rows:
        print(f"{flight:<12}{name:<16}{fmt(100 * s.rmse):>8}{fmt(100 * s.max_error):>8}"
              f"{fmt(s.converge_time_s, 1):>8}{fmt(100 * s.coverage_3sigma, 1):>9}"
              f"{fmt(100 * s.rmse_all):>11}")
    print("cruise-noI: no current sensor (voltage-only filter); cruise-pack: pack voltage only")
    print("cruise*: 5 min from 65 % true SOC (EKF started at 35 %): the flat middle of the OCV curve")
    print("EKF/baseline whole-flight RMSE ratio: "
          + ", ".join(f"{f} {fmt(figures[f]['baseline_ratio'], 1)}x" for f in FLIGHTS))
    print("RMSE/max count from convergence (|error| <= 2 % from then on to the end); "
          "'-': never converged. PX4-style max error over the whole flight:",
          ", ".join(f"{f} {fmt(figures[f]['baseline_soc_max_error_pct'], 1)} %" for f in FLIGHTS))

    print(f"\nMonte Carlo: {args.packs} seeded packs per profile ({args.packs * spec.ns} cells) "
          "in one batched EKF")
    print(f"{'flight':<11}{'pack RMSE % (mean/max)':>24}{'cell RMSE % max':>17}"
          f"{'conv s max':>12}{'cells in 3σ % min':>19}")
    batch_rates = []
    for flight in FLIGHTS:
        b = run_batch(spec, flight, args.minutes, range(args.seed, args.seed + args.packs),
                      sensor=sensor)
        batch_rates.append(b.cell_steps_per_cpu_s)
        pr = np.array([x.rmse for x in b.pack_scores])
        cr = np.array([x.rmse for x in b.cell_scores])
        conv = np.array([x.converge_time_s for x in b.cell_scores])
        cov = min(x.coverage_3sigma for x in b.cell_scores)
        never = int(np.sum(~np.isfinite(conv)))
        print(f"{flight:<11}{fmt(100 * np.nanmean(pr)):>13} / {fmt(100 * np.nanmax(pr)):<8}"
              f"{fmt(100 * np.nanmax(cr)):>17}{fmt(np.nanmax(conv), 1):>12}{fmt(100 * cov, 1):>19}"
              + (f"  ({never} cells never within 2 %)" if never else ""))
        figures[flight].update({
            "mc_pack_soc_rmse_mean_pct": 100 * float(np.nanmean(pr)),
            "mc_pack_soc_rmse_max_pct": 100 * float(np.nanmax(pr)),
            "mc_cell_soc_rmse_max_pct": 100 * float(np.nanmax(cr)),
            "mc_cell_converge_time_max_s": float(np.nanmax(conv)) if never == 0 else math.inf,
            "mc_cell_inside_3sigma_min_pct": 100 * cov,
        })

    figures_mismatch = mismatch_section(spec, args.seed)

    batch_rate = float(np.mean(batch_rates))
    rates, throughput_checks = throughput_section(spec, sensor, args.seed, batch_rate)
    rates.update(startup_section())
    checks = {
        "rmse": all(figures[f]["soc_rmse_pct"] <= TARGETS["rmse_pct"] for f in FLIGHTS),
        "inside_3sigma": all(figures[f]["inside_3sigma_pct"] >= TARGETS["inside_3sigma_pct"] for f in FLIGHTS),
        "converge": all(figures[f]["converge_time_s"] <= TARGETS["converge_s"] for f in FLIGHTS),
        "baseline_3x": all(figures[f]["baseline_ratio"] >= TARGETS["baseline_ratio"] for f in FLIGHTS),
        "cells_inside_3sigma": all(figures[f]["mc_cell_inside_3sigma_min_pct"] >= TARGETS["inside_3sigma_pct"] for f in FLIGHTS),
        **throughput_checks,
    }
    print("targets met: " + ", ".join(f"{k} {'yes' if v else 'NO'}" for k, v in checks.items()))
    out = {"minutes": args.minutes, "seed": args.seed}
    for f in (*FLIGHTS, "midstart", "voltage_only", "pack_voltage_only"):
        for k, v in figures[f].items():
            out[f"{f}_{k}"] = v
    # one pack: the full update (the live and log-analysis path) and the filter step; many
    # cells filtered together; reference_*: the same with the step before the fast one
    out.update(rates)
    out.update(figures_mismatch)
    out.update({f"target_{k}_met": v for k, v in checks.items()})
    print(json.dumps({k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                      for k, v in out.items()}))


if __name__ == "__main__":
    main()
