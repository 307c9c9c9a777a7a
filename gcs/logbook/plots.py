"""A pack's trend as a PNG: capacity (±1σ) and resistance per flight, the fitted line, the
warning thresholds (matplotlib's object API, no pyplot state, as gcs.analysis.plots)."""

from __future__ import annotations

import io
import math
from typing import Any

import matplotlib

matplotlib.use("Agg")
from matplotlib.figure import Figure  # noqa: E402

from gcs.logbook.trend import CAPACITY_FADE_LIMIT, RESISTANCE_RISE_LIMIT, PackSummary  # noqa: E402


def _finite(v: Any) -> bool:
    return v is not None and math.isfinite(v)


def trend_png(summary: PackSummary, points: list[dict[str, Any]]) -> bytes:
    """Capacity and resistance of each flight of one pack, against its flight number."""
    fig = Figure(figsize=(8, 6))
    ax_c, ax_r = fig.subplots(2, 1, sharex=True)
    for ax, key, sigma, trend, base, limit, label in (
        (ax_c, "capacity_ah", "capacity_sigma_ah", summary.capacity_trend,
         summary.capacity_baseline_ah, CAPACITY_FADE_LIMIT, "capacity (Ah)"),
        (ax_r, "resistance_factor", "resistance_factor_sigma", summary.resistance_trend,
         summary.resistance_baseline, RESISTANCE_RISE_LIMIT, "resistance (x nominal)"),
    ):  # fmt: skip
        pts = [p for p in points if _finite(p[key])]
        x = [p["flight"] for p in pts]
        y = [p[key] for p in pts]
        err = [p[sigma] if _finite(p[sigma]) else 0.0 for p in pts]
        if pts:
            ax.errorbar(x, y, yerr=err, fmt="o", ms=3, lw=0.6, alpha=0.6, label="EKF estimate ±1σ")
        if trend is not None and pts:
            xs = [x[0], x[-1]]
            ax.plot(xs, [trend.intercept + trend.slope * (v - 1) for v in xs], "k-", lw=1.2,
                    label=f"trend {100 * trend.slope / trend.intercept:+.3f} %/flight")
        if base:
            ax.axhline(base * limit, color="#d62728", ls="--", lw=1.0,
                       label=f"warning ({100 * limit:.0f} % of the first flights)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8, loc="best")
        else:
            ax.text(0.5, 0.5, "no estimate (no current measured, or flights too short)",
                    ha="center", va="center", transform=ax.transAxes, color="#777777")
    ax_c.set_title(f"pack {summary.name}: {summary.flights} flights, "
                   f"{summary.cycles or 0:.1f} equivalent full cycles")  # fmt: skip
    ax_r.set_xlabel("flight of the pack")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, bbox_inches="tight")
    return buf.getvalue()
