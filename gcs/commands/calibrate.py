"""`eepp calibrate`: fit the physics power model to recorded flights, write a new profile."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from gcs.errors import UserError
from gcs.experiment.calibration import (
    FITTABLE,
    Calibration,
    calibrated_profile_text,
    fit,
    fit_names,
    profile_text,
    samples_from_series,
    write_profile,
)
from gcs.logs import read_flight
from gcs.output import format_table, print_json
from planner.profile import load_profile


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "calibrate",
        help="fit the physics energy model's coefficients to recorded flights",
        description="Fit the vehicle profile's airframe coefficients (motor/ESC efficiency, "
        "figure of merit, drag area, avionics power by default) so that the physics power "
        "model matches the measured power (voltage x current) along recorded flights, and "
        "write a calibrated profile. Shows the model's energy error before and after on "
        "held-out flights it was not fitted on.",
    )
    p.add_argument("recordings", nargs="+", type=Path, metavar="RECORDING",
                   help="flight logs with current measured (.tlog, .ulg, eepp CSV)")
    p.add_argument("--profile", type=Path, help="profile to start from (default: bundled F450)")
    p.add_argument("--out", type=Path, help="calibrated profile to write (default: <profile>-calibrated.toml here)")
    p.add_argument("--holdout", type=Path, action="append", default=[], metavar="RECORDING",
                   help="a recording to test on, not fit on (repeatable). Without it, every "
                   "third recording is held out when there are at least three")
    p.add_argument("--fit", metavar="NAMES", help=f"comma-separated coefficients to fit (from {', '.join(FITTABLE)})")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def split_holdout(recordings: list[Path], holdout: list[Path]) -> tuple[list[Path], list[Path]]:
    """Explicit hold-outs, else every third recording once there are at least three."""
    if holdout:
        return [r for r in recordings if r not in holdout], list(holdout)
    if len(recordings) >= 3:
        return (
            [r for i, r in enumerate(recordings) if i % 3 != 2],
            [r for i, r in enumerate(recordings) if i % 3 == 2],
        )
    return list(recordings), []


def run(args: argparse.Namespace) -> int:
    names = fit_names(args.fit)
    fit_paths, holdout_paths = split_holdout(list(args.recordings), list(args.holdout))
    if not fit_paths:
        raise UserError("every recording is held out: nothing left to fit on")
    profile = load_profile(args.profile)
    text = profile_text(args.profile)
    fit_on = [samples_from_series(read_flight(p)) for p in fit_paths]
    held = [samples_from_series(read_flight(p)) for p in holdout_paths]
    calibration = fit(profile.airframe, fit_on, held, names)
    stem = args.profile.stem if args.profile else "f450"
    out = args.out or Path(f"{stem}-calibrated.toml")
    write_profile(out, calibrated_profile_text(text, calibration, [str(p) for p in fit_paths]))
    result = as_dict(calibration, out)
    if args.json:
        print_json(result)
    else:
        print(describe(calibration, out))
    return 0


def _mean_abs(values: list[float]) -> float:
    return sum(abs(v) for v in values) / len(values) if values else float("nan")


def as_dict(c: Calibration, out: Path) -> dict[str, Any]:
    return {
        "profile_out": str(out),
        "fitted": list(c.fitted),
        "coefficients": c.coefficients(),
        "fit_rms_w": c.cost_w,
        "fit_flights": [
            {"before": b.as_dict(), "after": a.as_dict()} for b, a in zip(c.fit_on_before, c.fit_on, strict=True)
        ],
        "holdout_flights": [
            {"before": b.as_dict(), "after": a.as_dict()}
            for b, a in zip(c.holdout_before, c.holdout_after, strict=True)
        ],
        "holdout_energy_error_pct": {
            "mean_abs_before": _mean_abs([f.energy_error_pct for f in c.holdout_before]),
            "mean_abs_after": _mean_abs([f.energy_error_pct for f in c.holdout_after]),
        },
    }


def describe(c: Calibration, out: Path) -> str:
    coeff = format_table(
        ["coefficient", "before", "after"],
        [[n, v["before"], v["after"]] for n, v in c.coefficients().items()],
    )
    rows = []
    for label, before, after in (("fit", c.fit_on_before, c.fit_on), ("hold-out", c.holdout_before, c.holdout_after)):
        for b, a in zip(before, after, strict=True):
            rows.append([label, "/".join(Path(b.source).parts[-2:]), b.measured_energy_wh, b.model_energy_wh,
                         b.energy_error_pct, a.model_energy_wh, a.energy_error_pct,
                         b.power_rmse_w, a.power_rmse_w])
    flights = format_table(
        ["set", "recording", "flown Wh", "before Wh", "before err %", "after Wh", "after err %",
         "rmse before W", "rmse after W"],
        rows,
    )
    lines = [coeff, "", flights, ""]
    if not c.holdout_after:
        lines.append("no hold-out flight: the errors above are on the flights the fit saw")
    lines.append(f"wrote {out}")
    return "\n".join(lines)
