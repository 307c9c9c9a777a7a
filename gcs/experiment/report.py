"""The experiment report: Markdown tables like the paper's tables 2-5 and PNG figures like
its figures 12-18, written into one folder (report.md, results.json, *.png).

Everything is written to a temporary name first and renamed at the end, so a failed run
never leaves a half-written report.
"""

from __future__ import annotations

import math
from functools import partial
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only, no display
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from gcs.experiment.results import FIGURES, PHASES, ROUTES, ExperimentResult  # noqa: E402
from gcs.experiment.stats import error_pct  # noqa: E402
from gcs.output import print_json  # noqa: E402
from planner.formats.atomic import atomic_write_text, atomic_write_with  # noqa: E402

COLOURS = {"spp": "tab:blue", "eepp": "tab:green"}
LABELS = {"spp": "SPP", "eepp": "EEPP"}

FIGURE_FILES = {
    "trajectories": "trajectories.png",
    "current_voltage": "current_voltage.png",
    "soc_sop": "soc_sop.png",
    "difference": "difference_pct.png",
    "energy": "energy_prediction.png",
}


def _fmt(value: float, digits: int = 2) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def _table(headers: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def comparison_table(result: ExperimentResult) -> str:
    """Prediction against flight per route (the paper's table 2 / table 4)."""
    rows = []
    for pkey, fkey, label in FIGURES:
        row = [label]
        for route in ROUTES:
            p = result.predictions[route]
            row.append(_fmt(getattr(p, pkey)) if pkey else "-")
            if fkey is None:
                row.append(_fmt(getattr(p, pkey)) if pkey in ("min_speed_mps", "mass_kg") else "-")
            else:
                row.append(result.flown(route, fkey).text())
        rows.append(row)
    return _table(["", "SPP predicted", "SPP flown", "EEPP predicted", "EEPP flown"], rows)


def difference_table(result: ExperimentResult) -> str:
    """(SPP - EEPP)/SPP % of every figure (the paper's table 3 / table 5)."""
    rows = []
    for pkey, fkey, label in FIGURES:
        predicted = _fmt(result.predicted_difference_pct(pkey)) if pkey else "-"
        flown = result.flown_difference_pct(fkey).text() if fkey else "-"
        rows.append([label, predicted, flown])
    return _table(["(SPP - EEPP) / SPP x 100 (%)", "predicted", "flown (paired repeats)"], rows)


def energy_error_table(result: ExperimentResult) -> str:
    """Each energy model's mission prediction against each flight."""
    rows = []
    for route in ROUTES:
        flown = result.flown(route, "energy_wh")
        truth = result.flown(route, "energy_truth_wh")
        for model in ("physics", "paper"):
            predicted = result.predicted_energy_wh(route, model)
            err = result.model_error_pct(route, model)
            rows.append([
                LABELS[route], model, _fmt(predicted), flown.text(), truth.text(),
                err.text(1), f"{_fmt(err.min, 1)} .. {_fmt(err.max, 1)}",
            ])
    return _table(
        ["route", "model", "predicted (Wh)", "flown, recorded (Wh)", "flown, vehicle truth (Wh)",
         "error (%)", "error range (%)"],
        rows,
    )


def phase_table(result: ExperimentResult) -> str:
    """Where the physics model's error comes from: each flight phase predicted against flown."""
    rows = []
    for route in ROUTES:
        p = result.predictions[route]
        for phase in PHASES:
            pt, pe = p.phases.get(phase, (math.nan, math.nan))
            ft, fe = result.flown_phase(route, phase, 0), result.flown_phase(route, phase, 1)
            rows.append([LABELS[route], phase, _fmt(pt, 1), ft.text(1), _fmt(pe), fe.text(),
                         _fmt(error_pct(pe, fe.mean), 1)])
    return _table(["route", "phase", "predicted s", "flown s", "predicted Wh", "flown Wh", "energy error (%)"], rows)


def flights_table(result: ExperimentResult) -> str:
    rows = []
    for f in result.flights:
        rows.append([
            LABELS[f.route], str(f.repeat), str(f.seed), f"{f.wind_mps:g} @ {f.wind_dir_deg:.0f}°",
            "ok" if f.ok else f"failed: {f.error}", _fmt(f.energy_wh), _fmt(f.energy_truth_wh),
            _fmt(f.time_s, 1), _fmt(f.distance_m, 1), _fmt(f.soc_left_pct, 1),
            _fmt(f.soc_left_truth_pct, 1), _fmt(f.sop_peak_w, 0),
        ])
    return _table(
        ["route", "repeat", "seed", "wind (m/s @ from)", "status", "energy (Wh)", "truth (Wh)",
         "time (s)", "distance (m)", "SOC left EKF (%)", "SOC left truth (%)", "SOP peak (W)"],
        rows,
    )


def _trajectory_figure(result: ExperimentResult) -> Figure:
    fig, ax = plt.subplots(figsize=(8, 5.5))
    if result.boundary_xy:
        xs, ys = zip(*result.boundary_xy, strict=True)
        ax.plot(xs, ys, color="0.5", lw=0.8)
    for ring in result.obstacles_xy:
        xs, ys = zip(*ring, strict=True)
        ax.fill(xs, ys, color="gold", alpha=0.6, ec="darkgoldenrod")
    for route in ROUTES:
        plan = result.predictions[route].xy_m
        if plan:
            xs, ys = zip(*plan, strict=True)
            ax.plot(xs, ys, "--", color="k", lw=1.0, alpha=0.7, zorder=2)
            ax.plot(xs, ys, "o", color=COLOURS[route], ms=3, zorder=2)
        for k, f in enumerate(result.ok_flights(route)):
            ax.plot(f.series.x_m, f.series.y_m, color=COLOURS[route], lw=1.0, alpha=0.8, zorder=3,
                    label=f"{LABELS[route]} flown" if k == 0 else None)
    ax.plot([], [], "--", color="k", lw=1.0, label="planned (waypoints as dots)")
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title("Planned and flown trajectories (cf. paper fig. 18)")
    ax.legend(loc="lower right", fontsize=8)
    return fig


def _time_figure(result: ExperimentResult, panels: list[tuple[str, str]], title: str) -> Figure:
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 2.6 * len(panels)), sharex=True)
    for ax, (key, label) in zip(axes, panels, strict=True):
        for route in ROUTES:
            for k, f in enumerate(result.ok_flights(route)):
                values = getattr(f.series, key)
                t = f.series.soc_t_s if key in ("soc_pct", "sop_w") else f.series.t_s
                if not values:
                    continue
                ax.plot(t, values, color=COLOURS[route], lw=1.2 if k == 0 else 0.5,
                        alpha=1.0 if k == 0 else 0.5, label=LABELS[route] if k == 0 else None)
                if key == "soc_pct" and f.series.soc_3sigma_pct and k == 0:
                    lo = [s - d for s, d in zip(values, f.series.soc_3sigma_pct, strict=True)]
                    hi = [s + d for s, d in zip(values, f.series.soc_3sigma_pct, strict=True)]
                    ax.fill_between(t, lo, hi, color=COLOURS[route], alpha=0.15)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[0].set_title(title)
    axes[-1].set_xlabel("time since arming (s, vehicle clock)")
    fig.tight_layout()
    return fig


def _difference_figure(result: ExperimentResult) -> Figure:
    keys = [(fkey, label) for _, fkey, label in FIGURES if fkey is not None]
    spreads = [result.flown_difference_pct(k) for k, _ in keys]
    fig, ax = plt.subplots(figsize=(8, 4))
    means = [s.mean if s.n else 0.0 for s in spreads]
    errs = [s.sd if s.n > 1 else 0.0 for s in spreads]
    ax.bar(range(len(keys)), means, yerr=errs, color="tab:purple", alpha=0.7, capsize=3)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xticks(range(len(keys)), [label.split(" (")[0] for _, label in keys], rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("(SPP - EEPP) / SPP (%)")
    ax.set_title("Flown differences, mean ± sd over repeats (cf. paper figs. 14 and 17)")
    fig.tight_layout()
    return fig


def _energy_figure(result: ExperimentResult) -> Figure:
    fig, ax = plt.subplots(figsize=(7, 4))
    width = 0.25
    for i, route in enumerate(ROUTES):
        flown = result.flown(route, "energy_wh")
        bars = [
            ("paper model", result.predicted_energy_wh(route, "paper"), 0.0, "tab:red"),
            ("physics model", result.predictions[route].mission_energy_wh, 0.0, "tab:orange"),
            ("flown", flown.mean, flown.sd if flown.n > 1 else 0.0, "tab:gray"),
        ]
        for j, (label, value, err, colour) in enumerate(bars):
            ax.bar(i + (j - 1) * width, value, width, yerr=err, color=colour, capsize=3,
                   label=label if i == 0 else None)
    ax.set_xticks(range(len(ROUTES)), [LABELS[r] for r in ROUTES])
    ax.set_ylabel("mission energy (Wh)")
    ax.set_title("Predicted against flown energy")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def render_figures(result: ExperimentResult) -> dict[str, Figure]:
    return {
        "trajectories": _trajectory_figure(result),
        "current_voltage": _time_figure(
            result, [("current_a", "current (A)"), ("voltage_v", "pack voltage (V)")],
            "Current and voltage (cf. paper figs. 12 and 15)",
        ),
        "soc_sop": _time_figure(
            result, [("soc_pct", "pack SOC (%) ± 3σ"), ("sop_w", "SOP (W)")],
            "SOC and SOP from the per-cell EKF (cf. paper figs. 13 and 16)",
        ),
        "difference": _difference_figure(result),
        "energy": _energy_figure(result),
    }


def markdown(result: ExperimentResult, figure_prefix: str = "") -> str:
    s = result.summary()
    lines = [
        f"# Experiment: {result.map_name}, {result.method} routes, wind {result.wind_mps:g} m/s, {result.repeat} repeat(s)",
        "",
        f"Regenerate: `{result.command}`" if result.command else "",
        "",
        f"{s['flights_ok']} of {s['flights']} flights completed; simulation speed {result.speed:g}x; "
        f"wall time {result.wall_s:.0f} s. Flown figures are mean ± sample sd over the repeats.",
        "",
        "## Prediction against flight (cf. paper tables 2 and 4)",
        "",
        comparison_table(result),
        "",
        "Predicted UEC is the whole uploaded mission (takeoff, route, landing) under the physics "
        "model; flown UEC is the integral of recorded pack voltage × current from arming to disarming.",
        "",
        "## SPP against EEPP (cf. paper tables 3 and 5)",
        "",
        difference_table(result),
        "",
        "## Energy models against the flights",
        "",
        energy_error_table(result),
        "",
        "The `paper` model is compared as the paper did: its route energy alone (its equation 2 "
        "has no take-off or landing, and no hover power), against the whole flight.",
        "",
        "### Where the physics model's error comes from",
        "",
        phase_table(result),
        "",
        "Phases are cut from the recording: arming to reaching cruise altitude, the route, leaving "
        "cruise altitude to disarming.",
        "",
        "## Figures",
        "",
    ]
    for key, name in FIGURE_FILES.items():
        lines.append(f"![{key}]({figure_prefix}{name})")
        lines.append("")
    lines += ["## Flights", "", flights_table(result), ""]
    return "\n".join(lines)


def write_report(result: ExperimentResult, out_dir: Path) -> dict[str, Path]:
    """Write report.md, results.json and the figures into `out_dir`; returns the paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}
    for key, fig in render_figures(result).items():
        path = out_dir / FIGURE_FILES[key]
        atomic_write_with(path, partial(fig.savefig, dpi=110, format="png"))
        plt.close(fig)
        paths[key] = path
    summary = result.summary()
    paths["json"] = out_dir / "results.json"
    atomic_write_with(paths["json"], lambda p: _write_json(p, summary))
    paths["report"] = out_dir / "report.md"
    atomic_write_text(paths["report"], markdown(result))
    return paths


def _write_json(path: Path, obj: dict[str, Any]) -> None:
    with open(path, "w", encoding="utf-8") as fh:
        print_json(obj, fh)
