"""Go / no-go and point of no return: the cost of the per-second update and the seeded study.

1. Per-second cost: a flight of the long test mission (tests/decision/sim.py: the battery
   plant drawing the planner's power model, the EKF reading it once a second); each second
   the decision's update is timed: the usable energy's lower bound from the filter's state
   (gcs.decision.usable) and the point of no return (gcs.decision.pnr.PnrPlanner.update,
   the home re-plans cached per sample). Target: p99 < 50 ms. The one-off set-up (every
   home re-plan) is timed beside it. Wall time and this process's CPU time are both shown:
   on a loaded machine the wall time includes waiting for a core. Included in each update:
   the wind fitted to the power residual (gcs.decision.wind_residual) over the last two
   minutes of 5 Hz samples of the flight (the legs' ground velocity and power, 2 W of
   sensor noise), as a vehicle without WIND_COV would have it refitted every second; the
   mission's route has too few distinct legs for it to run whole, so each update is timed
   again with the fit run whole on a six-leg window (the worst case). The whole update is
   timed again with seed 25's worn cell, whose whole doubt the usable bound then carries.
2. The discharge alone (gcs.decision.usable.discharge_energy, compiled) beside the numpy loop
   it replaced (tests/decision/discharge_reference.py), CPU ms per call in the same run, from
   a filter's state at 3.9 V per cell at 150 and 300 W (`--discharge`: this row only).
3. Seeded study: weak pack, headwind home, sagging cells (the issue's cases), then weak
   cells drawn at random that the fix was not tuned on (UNSEEN); for each, where the warning
   came, where the real point was (the plant flown out and back from each sample), the energy
   the return started by the warning landed with, and without acting on it. A case whose
   mission could be finished with the reserve (not acting >= reserve) needed no warning: one
   there comes from the bound's doubt, and its return is only early.

Usage: python bench/decision.py [--quick | --discharge]. Table first, one JSON object last.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from battery.estimator import PackEstimator  # noqa: E402
from battery.measurement import Measurement  # noqa: E402
from gcs.decision.needed import Wind  # noqa: E402
from gcs.decision.pnr import PnrPlanner  # noqa: E402
from gcs.decision.usable import CellStates, discharge_energy, usable_lower_j  # noqa: E402
from gcs.decision.wind_residual import PowerCurve, PowerSamples, ResidualWind, fit_residual_wind  # noqa: E402
from gcs.output import format_table, print_json  # noqa: E402
from tests.decision.discharge_reference import reference_discharge  # noqa: E402
from tests.decision.sim import fly, long_mission, path_legs, run_case, start_flight  # noqa: E402

STUDY = [  # name, wind, initial SOC, seed, weak cell (index, capacity factor, resistance factor)
    ("weak pack", Wind(0.0), 0.72, 2, None),
    ("weak pack", Wind(0.0), 0.70, 1, None),
    ("headwind home 8 m/s", Wind(8.0, 270.0), 0.68, 3, None),
    ("headwind home 10 m/s", Wind(10.0, 270.0), 0.70, 4, None),
    ("sagging cell", Wind(0.0), 0.90, 5, (2, 0.85, 1.5)),
    ("sagging cell + wind", Wind(6.0, 250.0), 0.80, 6, (1, 0.8, 1.3)),
    ("badly sagging cell", Wind(0.0), 0.90, 7, (2, 0.7, 2.0)),
]
# Weak cells the fix was not looked at with: drawn once (numpy default_rng(2026)) over
# cell index 0-3, capacity 0.6-0.9, resistance 1.2-2.5x, SOC 0.80-0.95, wind 0/5/8 m/s.
UNSEEN = [
    ("unseen weak cell", Wind(0.0), 0.86, 20, (3, 0.79, 1.81)),
    ("unseen weak cell + wind", Wind(8.0, 107.0), 0.90, 21, (3, 0.87, 1.43)),
    ("unseen weak cell + wind", Wind(8.0, 185.0), 0.91, 22, (0, 0.88, 2.03)),
    ("unseen weak cell + wind", Wind(8.0, 81.0), 0.84, 23, (2, 0.73, 1.64)),
    ("unseen weak cell + wind", Wind(5.0, 161.0), 0.80, 24, (3, 0.73, 2.06)),
    ("unseen weak cell", Wind(0.0), 0.87, 25, (3, 0.66, 1.97)),
    ("unseen weak cell", Wind(0.0), 0.89, 26, (3, 0.86, 2.24)),
    ("unseen weak cell + wind", Wind(8.0, 115.0), 0.94, 27, (1, 0.77, 1.76)),
]


def per_second_cost(result, mission, profile, spec, soc0: float = 0.9, seed: int = 0, weak=None) -> dict:
    """The whole update's cost per second along the mission; with `weak` (a worn cell) the
    usable bound carries that cell's whole doubt from the moment the filter reads it worn."""
    t0 = time.perf_counter()
    pl = PnrPlanner(mission, profile, result.free, Wind(5.0, 270.0))
    setup_s = time.perf_counter() - t0
    pack, est = start_flight(spec, soc0, seed, weak)
    reserve = 0.2 * usable_lower_j(spec, CellStates.from_estimator(est), pl.power_w)
    costs: list[float] = []
    cpu: list[float] = []
    fit_ms: list[float] = []
    legs = path_legs(pl, pl.vertices, Wind(5.0, 270.0), pl.vertex_item, 0.0, True)
    samples = power_samples(legs)
    curve = PowerCurve(pl.model.power)
    residual: list[ResidualWind] = []

    six_legs = six_leg_window(curve)
    whole: list[ResidualWind] = []
    with_whole: list[float] = []
    with_whole_cpu: list[float] = []

    def each(t, xy, alt, item):
        a, b = time.perf_counter(), time.process_time()
        u = usable_lower_j(spec, CellStates.from_estimator(est), pl.power_w)
        pl.update((*pl.frame.to_gps(*xy), alt), item, u, reserve)
        c = time.perf_counter()
        upto = samples.t_s <= t
        residual.append(fit_residual_wind(curve, PowerSamples(samples.t_s[upto], samples.vel_enu_mps[upto],
                                                              samples.power_w[upto]),
                                          previous=residual[-1] if residual else None))
        fit_ms.append(1000.0 * (time.perf_counter() - c))
        costs.append(time.perf_counter() - a)
        cpu.append(time.process_time() - b)
        # the worst case: the same update with the fit run whole (a six-leg window)
        a, b = time.perf_counter(), time.process_time()
        whole.append(fit_residual_wind(curve, six_legs, previous=whole[-1] if whole else None))
        with_whole.append(costs[-1] + time.perf_counter() - a - fit_ms[-1] / 1000.0)
        with_whole_cpu.append(cpu[-1] + time.process_time() - b)
        return False

    fly(pack, legs, est, on_second=each)
    observable = [r for r in residual if r.observable]
    c = np.array(costs) * 1000.0
    cc = np.array(cpu) * 1000.0
    return {"update_cpu_p50_ms": float(np.percentile(cc, 50)), "update_cpu_p99_ms": float(np.percentile(cc, 99)),
            "setup_s": setup_s, "samples": int(len(pl.samples_s)), "updates": int(len(c)),
            "update_p50_ms": float(np.percentile(c, 50)), "update_p99_ms": float(np.percentile(c, 99)),
            "update_max_ms": float(c.max()), "residual_fit_p50_ms": float(np.percentile(fit_ms, 50)),
            "residual_fit_p99_ms": float(np.percentile(fit_ms, 99)),
            "residual_observable_updates": len(observable),
            "residual_last_speed_mps": observable[-1].speed_mps if observable else None,
            "residual_last_from_deg": observable[-1].from_deg if observable else None,
            "residual_last_reason": residual[-1].reason if residual else None,
            "update_whole_fit_p50_ms": float(np.percentile(with_whole, 50)) * 1000.0,
            "update_whole_fit_p99_ms": float(np.percentile(with_whole, 99)) * 1000.0,
            "update_whole_fit_cpu_p99_ms": float(np.percentile(with_whole_cpu, 99)) * 1000.0,
            "whole_fit_observable": whole[-1].observable, "whole_fit_speed_mps": whole[-1].speed_mps,
            "whole_fit_from_deg": whole[-1].from_deg, "whole_fit_direction_known": whole[-1].direction_known}


def bound_cost(result, mission, profile, spec, weak) -> dict:
    """CPU time of the usable energy's lower bound alone, per second along the mission:
    with a worn cell (its whole doubt: four more discharges of that cell) and without."""
    pl = PnrPlanner(mission, profile, result.free, Wind(0.0))
    pack, est = start_flight(spec, 0.87, 25, weak)
    cpu: list[float] = []
    worn: list[bool] = []

    def each(t, xy, alt, item):
        b = time.process_time()
        cells = CellStates.from_estimator(est)
        usable_lower_j(spec, cells, pl.power_w)
        cpu.append(1000.0 * (time.process_time() - b))
        worn.append(any(c is not None for c in cells.doubt))
        return False

    fly(pack, path_legs(pl, pl.vertices, Wind(0.0), pl.vertex_item, 0.0, True), est, on_second=each)
    c, w = np.array(cpu), np.array(worn)
    return {"bound_cpu_p50_ms": float(np.percentile(c[~w], 50)) if (~w).any() else None,
            "bound_worn_cpu_p50_ms": float(np.percentile(c[w], 50)) if w.any() else None,
            "bound_worn_cpu_p99_ms": float(np.percentile(c[w], 99)) if w.any() else None,
            "bound_worn_updates": int(w.sum())}


def discharge_cost(spec, powers_w=(150.0, 300.0), calls: int = 200) -> dict:
    """CPU ms per call of the compiled discharge and of the numpy reference, alternated in
    one run, from the filter's state after 5 s at 3.9 V per cell and 10 A."""
    est = PackEstimator(spec)
    for k in range(50):
        est.update(Measurement(k * 0.1, 10.0, [3.9] * spec.ns, 3.9 * spec.ns))
    cells = CellStates.from_estimator(est)
    out: dict = {}
    for p in powers_w:
        discharge_energy(spec, cells, p)  # the spec's table built once, outside the timing
        got, want = discharge_energy(spec, cells, p), reference_discharge(spec, cells, p)
        ms = {}
        for name, f in (("discharge", discharge_energy), ("discharge_ref", reference_discharge)):
            b = time.process_time()
            for _ in range(calls):
                f(spec, cells, p)
            ms[name] = 1000.0 * (time.process_time() - b) / calls
        w = int(p)
        out.update({f"discharge_{w}w_ms": ms["discharge"], f"discharge_ref_{w}w_ms": ms["discharge_ref"],
                    f"discharge_speedup_{w}w_ratio": ms["discharge_ref"] / ms["discharge"],
                    f"discharge_{w}w_relative_difference": abs(got.energy_j - want.energy_j) / want.energy_j,
                    f"discharge_{w}w_ended_by": got.ended_by})
    return out


def discharge_table(cost: dict, powers_w=(150.0, 300.0)) -> str:
    rows = []
    for p in powers_w:
        w = int(p)
        rows.append((f"discharge at {w} W (CPU ms per call): numpy reference / compiled",
                     f"{cost[f'discharge_ref_{w}w_ms']:.3f} / {cost[f'discharge_{w}w_ms']:.4f} "
                     f"({cost[f'discharge_speedup_{w}w_ratio']:.0f}x, energy equal to "
                     f"{cost[f'discharge_{w}w_relative_difference']:.0e})"))
    return format_table(["discharge to the floor", "value"], rows)


def six_leg_window(curve: PowerCurve) -> PowerSamples:
    """Two minutes of a six-leg loop (six headings, 8 and 5 m/s) in 7 m/s from 270 deg with
    gusts of 1 m/s: a window the residual fit runs whole on."""
    rng = np.random.default_rng(1)
    air = np.array([7.0, 0.0])
    rows, t = [], 0.0
    for heading, speed in [(0, 8.0), (60, 8.0), (120, 8.0), (180, 5.0), (240, 5.0), (300, 5.0)]:
        v = speed * np.array([np.sin(np.radians(heading)), np.cos(np.radians(heading))])
        for _ in range(100):  # 20 s at 5 Hz
            gust = rng.normal(0.0, 1.0, 2)
            rows.append((t, v[0], v[1], 0.0, float(curve.model.flight_power_w(float(np.hypot(*(v - air - gust)))))
                         + rng.normal(0.0, 2.0)))
            t += 0.2
    return PowerSamples.from_rows(rows)


def power_samples(legs, rate_hz: float = 5.0, noise_w: float = 2.0) -> PowerSamples:
    """5 Hz (t, ground velocity, V x I) rows of the level legs, as the flight state keeps
    them: the power the plant draws there, with sensor noise."""
    rng = np.random.default_rng(0)
    rows, t = [], 0.0
    for leg in legs:
        if leg.duration_s <= 1e-6:
            continue
        if leg.alt0 == leg.alt1:
            v = (leg.b - leg.a) / leg.duration_s
            for k in np.arange(0.0, leg.duration_s, 1.0 / rate_hz):
                rows.append((t + k, v[0], v[1], 0.0, leg.power_w + rng.normal(0.0, noise_w)))
        t += leg.duration_s
    return PowerSamples.from_rows(rows)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the cost only, no study")
    ap.add_argument("--discharge", action="store_true", help="the discharge's cost only")
    args = ap.parse_args()
    result, mission, profile, spec = long_mission()
    discharge = discharge_cost(spec)
    if args.discharge:
        print(discharge_table(discharge))
        print_json(discharge)
        return 0
    cost = per_second_cost(result, mission, profile, spec)
    _, _, soc_worn, seed_worn, weak_worn = UNSEEN[5]
    worn = per_second_cost(result, mission, profile, spec, soc_worn, seed_worn, weak_worn)
    cost.update({f"worn_{k}": worn[k] for k in ("update_p99_ms", "update_cpu_p99_ms", "update_whole_fit_p99_ms",
                                                "update_whole_fit_cpu_p99_ms")})
    cost.update(bound_cost(result, mission, profile, spec, weak_worn))
    cost.update(discharge)
    print(format_table(["per-second update", "value"], [
        ("set-up, home re-planned from every sample (s)", cost["setup_s"]),
        ("samples along the mission", cost["samples"]), ("updates timed", cost["updates"]),
        ("update p50 (ms)", cost["update_p50_ms"]), ("update p99 (ms)", cost["update_p99_ms"]),
        ("update max (ms)", cost["update_max_ms"]),
        ("update p50, CPU time of this process (ms)", cost["update_cpu_p50_ms"]),
        ("update p99, CPU time of this process (ms)", cost["update_cpu_p99_ms"]),
        ("of which the power-residual wind fit, p50 (ms)", cost["residual_fit_p50_ms"]),
        ("of which the power-residual wind fit, p99 (ms)", cost["residual_fit_p99_ms"]),
        ("updates with an observable residual wind", cost["residual_observable_updates"]),
        ("  (why not, at the end)", cost["residual_last_reason"] or "-"),
        ("update with the fit run whole (six-leg window), p50 (ms)", cost["update_whole_fit_p50_ms"]),
        ("update with the fit run whole (six-leg window), p99 (ms)", cost["update_whole_fit_p99_ms"]),
        ("  the same, CPU time of this process, p99 (ms)", cost["update_whole_fit_cpu_p99_ms"]),
        ("usable lower bound alone, healthy cells, CPU p50 (ms)", cost["bound_cpu_p50_ms"]),
        ("  with a worn cell's whole doubt (seed 25's cell), CPU p50 / p99 (ms)",
         f"{cost['bound_worn_cpu_p50_ms']:.2f} / {cost['bound_worn_cpu_p99_ms']:.2f}"),
        ("update with seed 25's worn cell, p99 wall / CPU (ms)",
         f"{cost['worn_update_p99_ms']:.2f} / {cost['worn_update_cpu_p99_ms']:.2f}"),
        ("  the same with the fit run whole, p99 wall / CPU (ms)",
         f"{cost['worn_update_whole_fit_p99_ms']:.2f} / {cost['worn_update_whole_fit_cpu_p99_ms']:.2f}")]))
    print()
    print(discharge_table(cost))
    rows, cases = [], []
    study = [] if args.quick else [("issue", c) for c in STUDY] + [("unseen", c) for c in UNSEEN]
    for which, (name, wind, soc0, seed, weak) in study:
        pl = PnrPlanner(mission, profile, result.free, wind)
        o = run_case(spec, pl, wind, soc0, seed, weak)
        before = o.warned_at_s is not None and o.warned_at_s <= o.truth_pnr_s
        kept = o.landed_left_j >= o.reserve_j
        cases.append({"set": which, "case": name, "seed": seed, "initial_soc": soc0, "wind_mps": wind.speed_mps,
                      "weak_cell": None if weak is None else {"index": weak[0], "capacity_factor": weak[1],
                                                              "resistance_factor": weak[2]},
                      "warned_at_m": o.warned_at_s, "true_pnr_m": o.truth_pnr_s,
                      "reserve_wh": o.reserve_j / 3600, "landed_left_wh": o.landed_left_j / 3600,
                      "unacted_left_wh": o.unacted_left_j / 3600, "warning_before_point": before,
                      "reserve_kept": kept})
        rows.append((which, name, seed, soc0, "-" if weak is None else f"{weak[0]}: {weak[1]:.2f} Q, {weak[2]:.2f} R",
                     "-" if o.warned_at_s is None else round(o.warned_at_s), round(o.truth_pnr_s),
                     o.reserve_j / 3600, o.landed_left_j / 3600, o.unacted_left_j / 3600,
                     "yes" if before and kept else "NO"))
    if rows:
        print()
        print(format_table(["set", "case", "seed", "SOC0", "weak cell", "warned at (m)", "true point (m)",
                            "reserve (Wh)", "landed with (Wh)", "not acting (Wh)", "ok"], rows))
        for which in ("issue", "unseen"):
            part = [c for c in cases if c["set"] == which]
            ok = sum(1 for c in part if c["warning_before_point"] and c["reserve_kept"])
            print(f"{which} cases, warning before the point and the reserve kept: {ok} of {len(part)}")
    print_json({**cost, "target_p99_ms": 50.0, "cases": cases,
                "cases_ok": sum(1 for c in cases if c["warning_before_point"] and c["reserve_kept"]),
                "cases_total": len(cases)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
