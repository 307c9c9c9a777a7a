"""`eepp battery ...`: simulate a flight and score the SOC estimators; print the OCV curve;
fit a pack to the user's own data.

The battery package is imported when an action runs (the pack model alone brings scipy, most
of a second): `eepp --help`, which registers every command, does not pay for it.
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from battery.errors import BatteryInputError
from gcs.output import format_table, print_json

if TYPE_CHECKING:
    import numpy as np

    from battery.evaluation import FlightRun
    from battery.pack import Pack, PackSpec


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    from battery.flights import FLIGHTS  # numpy, not the pack model

    parser = subparsers.add_parser(
        "battery", help="battery model and SOC/SOP estimators (simulate, ocv)",
        description="The pack model, the per-cell EKF and the PX4-style baseline.",
    )
    sub = parser.add_subparsers(dest="battery_command", metavar="ACTION", required=True)

    sim = sub.add_parser(
        "simulate", help="fly a simulated power profile and report the SOC estimation",
        description="Simulate a flight on the pack model (the truth), feed noisy telemetry "
        "to the per-cell EKF and to the PX4-style baseline, and report how each did.",
    )
    _pack_options(sim)
    sim.add_argument("--flight", choices=FLIGHTS, default="cruise", help="power profile (default cruise)")
    sim.add_argument("--minutes", type=float, default=10.0, help="flight length (default 10)")
    sim.add_argument("--seed", type=int, default=0, help="seed of the pack spread, profile and noise")
    sim.add_argument("--start-error-pct", type=float, default=-30.0,
                     help="our EKF starts this far from the true SOC (default -30); the "
                     "PX4-style baseline starts from the voltage, as PX4 does")
    sim.add_argument("--initial-soc-pct", type=float, default=100.0, help="true SOC at take-off")
    sim.add_argument("--noise-mv", type=float, default=5.0, help="cell voltage noise, 1-sigma mV")
    sim.add_argument("--current-noise-a", type=float, default=0.1, help="current noise, 1-sigma A")
    sim.add_argument("--current-bias-a", type=float, default=0.2, help="current sensor offset, A")
    sim.add_argument("--drop-pct", type=float, default=20.0,
                     help="share of the 10 Hz telemetry samples lost at random (default 20)")
    sim.add_argument("--no-current", action="store_true",
                     help="no current sensor (like PX4 SITL): voltage-only estimate")
    sim.add_argument("--pack-voltage-only", action="store_true",
                     help="no cell voltages, only the pack voltage")
    sim.add_argument("--weak-cell", type=int, default=None, metavar="I",
                     help="give cell I 85%% capacity and 130%% resistance")
    sim.add_argument("--json", action="store_true", help="print one JSON object")
    sim.set_defaults(func=run_simulate)

    ocv = sub.add_parser("ocv", help="print the cell's OCV curve and ECM parameters")
    _pack_options(ocv)
    ocv.add_argument("--json", action="store_true", help="print one JSON object")
    ocv.set_defaults(func=run_ocv)

    fit = sub.add_parser(
        "fit", help="identify a pack (OCV, capacity, R0/R1/C1/R2/C2) from your own data",
        description="From a bench discharge CSV with rests (columns t_s,current_a,voltage_v; "
        "start at rest when full, pulses each followed by >= 5 min of rest, down to the "
        "cut-off): the OCV curve, the capacity and the 2-RC ECM with their 1-sigma and the "
        "fit residual; 10 s discharge pulses from >= 60 s of rest (HPPC; several rates, e.g. "
        "1C, 2C and 4C at every 10 %% of SOC) give the pulse resistance per rate that the SOP "
        "then uses at its own current. From recorded flights (.tlog/.ulg/our CSV, started at rest): the ECM "
        "only, on the base pack's OCV and capacity. Writes a pack TOML (and its cell file "
        "next to it) that plan, fly and analyze take with --pack / the profile's [pack].",
    )
    fit.add_argument("inputs", nargs="+", metavar="RECORDING|DISCHARGE.csv")
    fit.add_argument("--out", required=True, metavar="PACK.toml", help="the pack file to write")
    fit.add_argument("--name", default=None, help="pack name (default: the file's stem)")
    fit.add_argument("--ns", type=int, default=None,
                     help="cells in series of the pack written (default: the base pack's)")
    fit.add_argument("--csv-cells", type=int, default=1, metavar="N",
                     help="the CSV's voltage_v is of N cells in series (default 1)")
    fit.add_argument("--interpolation", choices=("linear", "pchip"), default="linear",
                     help="how the measured OCV table is interpolated (default linear)")
    fit.add_argument("--v-min", type=float, default=None, help="per-cell minimum voltage "
                     "for SOP (default: the base pack's lowest)")
    fit.add_argument("--v-max", type=float, default=None, help="per-cell maximum voltage")
    fit.add_argument("--c-rate", type=float, default=None, help="the pack's C-rate limit")
    _pack_options(fit)
    fit.add_argument("--json", action="store_true", help="print one JSON object")
    fit.set_defaults(func=run_fit)


def _pack_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--profile-pack", "--pack", dest="pack", default=None, metavar="NAME",
                        help="pack spec: a name in battery/data/packs or a TOML path "
                        "(default: the vehicle profile's [pack] section)")
    parser.add_argument("--profile", default=None, metavar="FILE",
                        help="vehicle profile TOML whose [pack] section to use")


def _spec(args: argparse.Namespace) -> PackSpec:
    from battery.pack import PackSpec, load_pack_spec

    if args.pack is not None:
        return load_pack_spec(args.pack)
    from planner.profile import load_profile  # gcs may use the planner's profile loader

    return PackSpec.from_profile_section(load_profile(args.profile).pack)


def _fraction_pct(name: str, value: float, lo: float, hi: float) -> float:
    if not math.isfinite(value) or not lo <= value <= hi:
        raise BatteryInputError(f"{name} must be within [{lo}, {hi}], got {value!r}")
    return value / 100.0


def run_simulate(args: argparse.Namespace) -> int:
    from battery.evaluation import SensorNoise, run_flight

    if not math.isfinite(args.minutes) or not 0.0 < args.minutes <= 60.0:
        raise BatteryInputError(f"--minutes must be in (0, 60], got {args.minutes!r}")
    spec = _spec(args)
    initial = _fraction_pct("--initial-soc-pct", args.initial_soc_pct, 0.0, 100.0)
    start_error = _fraction_pct("--start-error-pct", args.start_error_pct, -100.0, 100.0)
    for name in ("noise_mv", "current_noise_a", "current_bias_a"):
        value = getattr(args, name)
        if not math.isfinite(value) or (name != "current_bias_a" and value < 0):
            raise BatteryInputError(f"--{name.replace('_', '-')} must be a finite number >= 0, got {value!r}")
    weaken = None
    if args.weak_cell is not None:
        if not 0 <= args.weak_cell < spec.ns:
            raise BatteryInputError(f"--weak-cell must be in 0..{spec.ns - 1}, got {args.weak_cell}")

        def weaken(pack: Pack, index: int = args.weak_cell) -> None:
            pack.weaken_cell(index, capacity_factor=0.85, resistance_factor=1.3)

    args.drop = _fraction_pct("--drop-pct", args.drop_pct, 0.0, 95.0)
    sensor = SensorNoise(args.noise_mv / 1000.0, args.current_noise_a, args.current_bias_a,
                         args.drop)
    run = run_flight(spec, args.flight, args.minutes, args.seed, initial_soc=initial,
                     start_error=start_error, sensor=sensor, cells=not args.pack_voltage_only,
                     current=not args.no_current, weaken=weaken)
    report = _report(spec, run, args)
    if args.json:
        print_json(report)
    else:
        print(_text(spec, run, report, args))
    return 0


def _report(spec: PackSpec, run: FlightRun, args: argparse.Namespace) -> dict[str, Any]:
    import numpy as np

    tr = run.trace
    return {
        "pack": spec.name,
        "flight": run.flight,
        "minutes": run.minutes,
        "seed": args.seed,
        "samples": int(run.t_s.size),
        "mode": run.extras["mode"],
        "current_mode": run.extras["current_mode"],
        "energy_wh": float(tr.energy_drawn_j[-1] / 3600.0),
        "charge_ah": float(tr.charge_drawn_c[-1] / 3600.0),
        "peak_power_w": float(tr.power_w.max()),
        "power_limited_samples": int(tr.power_limited.sum()),
        "min_cell_voltage_v": float(tr.cell_voltages_v.min()),
        "ekf": run.ekf.as_dict(),
        "ekf_cells": [s.as_dict() for s in run.ekf_cells],
        "baseline_px4": run.baseline.as_dict(),
        "true_cell_soc_pct": (100.0 * tr.cell_soc[-1]).tolist(),
        "weakest_cell_true": int(np.argmin(tr.cell_soc[-1])),
        "weakest_cell_estimated": run.weakest_cell,
        "final_sop_power_w": run.final_sop_power_w,
        "ekf_time_s": run.ekf_seconds,
    }


def _text(spec: PackSpec, run: FlightRun, r: dict[str, Any], args: argparse.Namespace) -> str:
    lines = [
        f"{r['flight']} flight, {r['minutes']:g} min on {spec.name} ({spec.ns}S{spec.np}P "
        f"{spec.capacity_ah:g} Ah), seed {r['seed']}: {r['energy_wh']:.1f} Wh, "
        f"{r['charge_ah']:.2f} Ah, peak {r['peak_power_w']:.0f} W, "
        f"lowest cell {r['min_cell_voltage_v']:.3f} V",
        f"estimator mode: {r['mode']}, {r['current_mode']}; {r['samples']} samples "
        f"({100 * args.drop:g} % of 10 Hz lost at random); "
        f"EKF started {100 * (run.ekf_soc[0] - run.truth_soc[0]):+.0f} % off",
    ]
    if r["power_limited_samples"]:
        lines.append(f"warning: the pack could not give the power asked for in "
                     f"{r['power_limited_samples']} samples (it ran flat)")
    headers = ["estimator", "RMSE %", "max err %", "converged s", "in 3σ %", "final %", "true %"]
    rows = []

    def row(name: str, s: dict[str, Any]) -> list[Any]:
        return [name, s["soc_rmse_pct"], s["soc_max_error_pct"], s["converge_time_s"],
                s["inside_3sigma_pct"], s["final_soc_pct"], s["final_truth_pct"]]

    rows.append(row("EKF pack (min)", r["ekf"]))
    if r["mode"] == "per_cell":
        for k, s in enumerate(r["ekf_cells"]):
            rows.append(row(f"EKF cell {k}", s))
    rows.append(row("PX4-style", r["baseline_px4"]))
    lines += ["", format_table(headers, rows), ""]
    lines.append(
        f"weakest cell: true {r['weakest_cell_true']}, estimated "
        f"{'-' if r['weakest_cell_estimated'] is None else r['weakest_cell_estimated']}; "
        f"SOP at the end {r['final_sop_power_w']:.0f} W"
    )
    lines.append("RMSE and max error count from convergence (|error| <= 2 % from then on); "
                 "'-' = never converged.")
    return "\n".join(lines)


def run_ocv(args: argparse.Namespace) -> int:
    import numpy as np

    spec = _spec(args)
    model = spec.cell_model()
    points = []
    for z in np.round(np.arange(0.0, 1.0001, 0.1), 2):
        e = model.ecm_at(np.full(spec.ns, z))
        points.append({
            "soc_pct": 100.0 * z,
            "ocv_v": float(model.ocv.voltage(z)),
            "docv_dsoc_v": float(model.ocv.slope(z)),
            "r0_mohm": 1e3 * float(e.r0[0]),
            "r1_mohm": 1e3 * float(e.r1[0]),
            "tau1_s": float(e.r1[0] * e.c1[0]),
            "r2_mohm": 1e3 * float(e.r2[0]),
            "tau2_s": float(e.r2[0] * e.c2[0]),
        })
    if args.json:
        print_json({"pack": spec.name, "cell": spec.cell.name,
                    "cell_capacity_ah": spec.group_capacity_ah, "points": points})
        return 0
    print(f"{spec.cell.name} scaled to {spec.group_capacity_ah:g} Ah "
          f"(resistance x {spec.resistance_scale:g}) for pack {spec.name}")
    print(format_table(["SOC %", "OCV V", "dOCV/dz V", "R0 mΩ", "R1 mΩ", "τ1 s", "R2 mΩ", "τ2 s"],
                       [list(p.values()) for p in points]))
    return 0


def _read_discharge_csv(path: Path, cells: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """t_s, current_a, voltage_v (per cell) of a bench CSV; bad rows named by line."""
    import numpy as np

    try:
        with open(path, newline="") as fh:
            rows = list(csv.reader(line for line in fh if not line.startswith("#")))
    except OSError as exc:
        raise BatteryInputError(f"{path}: cannot read: {exc.strerror}") from None
    if not rows:
        raise BatteryInputError(f"{path}: empty file")
    header = [h.strip() for h in rows[0]]
    need = ("t_s", "current_a", "voltage_v")
    missing = [c for c in need if c not in header]
    if missing:
        raise BatteryInputError(f"{path}: line 1: missing column {missing[0]!r} "
                                f"(need {', '.join(need)}; got {', '.join(header)})")
    cols = [header.index(c) for c in need]
    out = np.empty((len(rows) - 1, 3))
    for k, row in enumerate(rows[1:]):
        for j, c in enumerate(cols):
            try:
                value = float(row[c])
            except (IndexError, ValueError):
                raise BatteryInputError(
                    f"{path}: line {k + 2}: {need[j]} is not a number: "
                    f"{row[c] if c < len(row) else ''!r}") from None
            if not math.isfinite(value):
                raise BatteryInputError(f"{path}: line {k + 2}: {need[j]} = {value!r} is not finite")
            out[k, j] = value
    return out[:, 0], out[:, 1], out[:, 2] / cells


def _is_discharge_csv(path: Path) -> bool:
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096)
    except OSError:
        return False
    lines = [ln for ln in head.decode("utf-8", "replace").splitlines()
             if ln.strip() and not ln.startswith("#")]
    return bool(lines) and lines[0].replace(" ", "").startswith("t_s,")


def _flight_record(path: Path, spec: PackSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    import numpy as np

    from gcs.logs import read_flight  # gcs may use its own log reader

    b = read_flight(path).battery
    keep = np.isfinite(b.current_a) & np.isfinite(b.pack_voltage_v) & (b.pack_voltage_v > 0)
    if keep.sum() < 10:
        raise BatteryInputError(f"{path}: fewer than 10 battery samples with a measured "
                                "current and voltage: nothing to fit")
    t = b.t_s[keep]
    _, first = np.unique(t, return_index=True)  # one sample per time
    v = b.pack_voltage_v[keep][first] / spec.ns  # the average cell
    return t[first], b.current_a[keep][first], v


def run_fit(args: argparse.Namespace) -> int:
    import numpy as np

    from battery.fit import fit_bench_discharge, fit_flights, write_pack
    from battery.pack import load_pack_spec

    base = _spec(args)
    paths = [Path(p) for p in args.inputs]
    for p in paths:
        if not p.is_file():
            raise BatteryInputError(f"{p}: no such file")
    if args.csv_cells < 1:
        raise BatteryInputError(f"--csv-cells must be >= 1, got {args.csv_cells}")
    csvs = [p for p in paths if _is_discharge_csv(p)]
    if csvs and len(paths) > 1:
        raise BatteryInputError("give one bench discharge CSV, or one or more flight recordings")
    if csvs:
        t, i, v = _read_discharge_csv(csvs[0], args.csv_cells)
        result = fit_bench_discharge(t, i, v, interpolation=args.interpolation)
    else:
        records = [_flight_record(p, base) for p in paths]
        soc0 = [float(np.clip(base.cell.ocv.soc(r[2][0]), 0.0, 1.0)) for r in records]
        result = fit_flights(records, base.cell, base.group_capacity_ah, soc0)
    out = Path(args.out)
    ns = args.ns if args.ns is not None else base.ns
    if ns < 1:
        raise BatteryInputError(f"--ns must be >= 1, got {ns}")
    v_min = args.v_min if args.v_min is not None else min(base.v_min_v)
    v_max = args.v_max if args.v_max is not None else max(base.v_max_v)
    c_rate = args.c_rate if args.c_rate is not None else base.c_rate
    for name, value in (("--v-min", v_min), ("--v-max", v_max), ("--c-rate", c_rate)):
        if not math.isfinite(value) or value <= 0:
            raise BatteryInputError(f"{name} must be a number > 0, got {value!r}")
    if v_min >= v_max:
        raise BatteryInputError(f"--v-min {v_min} must be below --v-max {v_max}")
    pack_path, cell_path = write_pack(
        result, out, name=args.name or out.stem, ns=ns, v_min_v=v_min, v_max_v=v_max,
        c_rate=c_rate, sources=[p.name for p in paths])
    load_pack_spec(pack_path)  # what we wrote reads back (or this raises, naming the key)
    report = {
        "pack_file": str(pack_path), "cell_file": str(cell_path),
        "capacity_ah": result.capacity_ah, "capacity_sigma_ah": result.capacity_sigma_ah,
        "ocv_points": len(result.ocv_soc), "ocv_sigma_v": result.ocv_sigma_v,
        "interpolation": result.interpolation, "ecm": result.ecm, "ecm_sigma": result.ecm_sigma,
        "residual_rms_v": result.residual_rms_v, "samples": result.samples,
        "rests": result.rests, "notes": list(result.notes),
        "sop_resistance": "pulse" if result.pulse is not None else "ecm",
        "pulse_resistance": None if result.pulse is None else result.pulse.as_doc(),
    }
    if args.json:
        print_json({k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                    for k, v in report.items()})
        return 0
    print(f"wrote {pack_path} and {cell_path.name}: {result.samples} samples, "
          f"{result.rests} rests, RMS residual {1e3 * result.residual_rms_v:.2f} mV")
    rows = [["capacity Ah", f"{result.capacity_ah:.4g}", f"{result.capacity_sigma_ah:.2g}"]]
    for k in ("r0_ohm", "r1_ohm", "c1_f", "r2_ohm", "c2_f"):
        rows.append([k, f"{result.ecm[k]:.4g}", f"{result.ecm_sigma[k]:.2g}"])
    print(format_table(["parameter", "value", "1-sigma"], rows))
    pulse = result.pulse
    if pulse is not None:
        print(f"SOP resistance: the {pulse.horizon_s:g} s pulse resistance measured at "
              f"{len(pulse.rate_c)} rate(s) (HPPC)")
        print(format_table(["rate C", "pulses", "SOC %", "R mΩ (min-max)"], [
            [f"{c:.2f}", z.size, f"{100 * z[0]:.0f}-{100 * z[-1]:.0f}",
             f"{1e3 * r.min():.1f}-{1e3 * r.max():.1f}"]
            for c, z, r in zip(pulse.rate_c, pulse.soc, pulse.r_ohm, strict=True)]))
    else:
        print("SOP resistance: the ECM's (no 10 s discharge pulses from rest in the data)")
    for note in result.notes:
        print(f"note: {note}")
    return 0
