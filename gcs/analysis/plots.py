"""Figures of a flight and of a comparison, as PNG bytes (matplotlib, no display needed).

The object-oriented API (`matplotlib.figure.Figure`) is used rather than pyplot: no global
state, so figures can be drawn in worker processes and in the app's threads alike.
"""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")  # before any backend is chosen: headless everywhere
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from gcs.analysis.compare import Comparison  # noqa: E402
from gcs.analysis.flight import FlightAnalysis  # noqa: E402
from gcs.analysis.phases import label_samples  # noqa: E402

PHASE_COLOURS = {"ground": "#bbbbbb", "takeoff": "#2ca02c", "cruise": "#1f77b4",
                 "hover": "#ff7f0e", "landing": "#d62728"}  # fmt: skip
DPI = 100


def _png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, bbox_inches="tight")
    return buf.getvalue()


def _shade_phases(ax: Axes, a: FlightAnalysis) -> None:
    for ph in a.phases:
        if ph.name != "ground":
            ax.axvspan(ph.t_start_s, ph.t_end_s, color=PHASE_COLOURS[ph.name], alpha=0.08, lw=0)


def soc_png(a: FlightAnalysis) -> bytes | None:
    """Pack SOC with its 3-sigma band, each cell, the smoothed SOC, the autopilot's %."""
    t = a.track
    if t is None:
        return None
    fig = Figure(figsize=(8, 4))
    ax = fig.add_subplot()
    _shade_phases(ax, a)
    soc, band = 100 * t.soc, 300 * t.soc_sigma
    ax.fill_between(t.t_s, soc - band, soc + band, color="#1f77b4", alpha=0.2, label="pack SOC ±3σ")
    ax.plot(t.t_s, soc, color="#1f77b4", lw=1.8, label=f"pack SOC (EKF, {t.mode})")
    if t.mode == "per_cell":
        for i in range(t.cell_soc.shape[1]):
            ax.plot(t.t_s, 100 * t.cell_soc[:, i], lw=0.7, alpha=0.7, label=f"cell {i + 1}")
    if t.soc_smooth is not None:
        ax.plot(t.t_s, 100 * t.soc_smooth, "k--", lw=1.0, label="pack SOC (smoothed)")
    b = a.series.battery
    if np.isfinite(b.remaining_pct).any():
        ax.plot(b.t_s, b.remaining_pct, color="#9467bd", ls=":", lw=1.5, label="autopilot remaining")
    # the first samples' wide start-up band would squash the flight into a line
    lo, hi = np.nanpercentile(soc - band, 2), np.nanpercentile(soc + band, 98)
    ax.set_ylim(max(-5.0, lo - 2.0), min(115.0, hi + 2.0))
    ax.set_xlabel("vehicle time (s)")
    ax.set_ylabel("SOC (%)")
    ax.set_title(f"{a.name}: state of charge" + (" (PARTIAL)" if a.partial else ""))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    return _png(fig)


def power_png(a: FlightAnalysis) -> bytes | None:
    """Pack voltage; current and power drawn against the state of power (SOP)."""
    b = a.series.battery
    if not len(b):
        return None
    fig = Figure(figsize=(8, 5))
    ax_v, ax_p = fig.subplots(2, 1, sharex=True)
    _shade_phases(ax_v, a)
    ax_v.plot(b.t_s, b.pack_voltage_v, color="#2ca02c", lw=1.2, label="pack voltage")
    ax_v.set_ylabel("V")
    ax_v.grid(alpha=0.3)
    if b.current_measured:
        ax_i = ax_v.twinx()
        ax_i.plot(b.t_s, b.current_a, color="#d62728", lw=0.9, label="current")
        ax_i.set_ylabel("A")
    ax_v.set_title(f"{a.name}: voltage, current, power and SOP")
    _shade_phases(ax_p, a)
    if b.current_measured:
        ax_p.plot(b.t_s, b.pack_voltage_v * b.current_a, color="#ff7f0e", lw=1.0, label="power drawn")
    if a.track is not None:
        ax_p.plot(a.track.t_s, a.track.sop_power_w, color="#1f77b4", lw=1.4, label="SOP (max power)")
    ax_p.set_ylabel("W")
    ax_p.set_xlabel("vehicle time (s)")
    ax_p.grid(alpha=0.3)
    ax_p.legend(fontsize=7, loc="best")
    return _png(fig)


def track_png(a: FlightAnalysis) -> bytes | None:
    """The flown track in the local frame coloured by phase, and the height over time."""
    p = a.series.position
    if len(p) < 2:
        return None
    labels = label_samples(p)
    fig = Figure(figsize=(8, 3.8))
    ax_xy, ax_z = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1, 1.4]})
    step = max(1, len(p) // 4000)
    for name, colour in PHASE_COLOURS.items():
        sel = labels[::step] == name
        if sel.any():
            ax_xy.scatter(p.x_m[::step][sel], p.y_m[::step][sel], s=2, color=colour, label=name)
            ax_z.scatter(p.t_s[::step][sel], p.z_m[::step][sel], s=2, color=colour)
    ax_xy.set_aspect("equal", adjustable="datalim")
    ax_xy.set_xlabel("east (m)")
    ax_xy.set_ylabel("north (m)")
    ax_xy.legend(fontsize=7, markerscale=4)
    ax_xy.grid(alpha=0.3)
    ax_z.set_xlabel("vehicle time (s)")
    ax_z.set_ylabel("height above takeoff (m)")
    ax_z.grid(alpha=0.3)
    fig.suptitle(f"{a.name}: track and phases ({a.distance_m:.0f} m flown)")
    return _png(fig)


def flight_pngs(a: FlightAnalysis) -> dict[str, bytes]:
    """All figures of one flight that its data allows, by short name."""
    out = {"soc": soc_png(a), "power": power_png(a), "track": track_png(a)}
    return {k: v for k, v in out.items() if v is not None}


def comparison_energy_png(c: Comparison) -> bytes:
    """Predicted against flown energy per flight (the paper's tables 2/4 as bars)."""
    names = [r["name"] for r in c.rows]
    x = np.arange(len(names))
    fig = Figure(figsize=(max(5, 1.3 * len(names) + 2), 3.8))
    ax = fig.add_subplot()
    pred = [r["predicted_energy_wh"] for r in c.rows]
    flown = [r["energy_wh"] for r in c.rows]
    ax.bar(x - 0.2, np.nan_to_num(np.array(pred, float)), 0.4, label="predicted", color="#aec7e8")
    ax.bar(x + 0.2, np.nan_to_num(np.array(flown, float)), 0.4, label="flown", color="#1f77b4")
    ax.set_xticks(x, names, rotation=20, fontsize=8)
    ax.set_ylabel("energy (Wh)")
    ax.set_title(f"energy per flight (reference: {c.reference_name})")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8)
    return _png(fig)


def comparison_series_png(c: Comparison) -> bytes:
    """SOC, power drawn and SOP of every flight over time since its first battery sample
    (the paper's figures 15-17 side by side)."""
    fig = Figure(figsize=(8, 7))
    ax_s, ax_p, ax_sop = fig.subplots(3, 1, sharex=True)
    for a in c.flights:
        if a.track is not None:
            t0 = a.track.t_s[0]
            ax_s.plot(a.track.t_s - t0, 100 * a.track.soc, lw=1.2, label=a.name)
            ax_sop.plot(a.track.t_s - t0, a.track.sop_power_w, lw=1.0, label=a.name)
        b = a.series.battery
        if len(b) and b.current_measured:
            ax_p.plot(b.t_s - b.t_s[0], b.pack_voltage_v * b.current_a, lw=0.8, label=a.name)
    for ax, label in ((ax_s, "SOC (%)"), (ax_p, "power drawn (W)"), (ax_sop, "SOP (W)")):
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    ax_s.legend(fontsize=7)
    ax_s.set_title("SOC, power drawn and SOP, flight by flight")
    ax_sop.set_xlabel("time since first battery sample (s)")
    return _png(fig)


def comparison_track_png(c: Comparison) -> bytes | None:
    """The flown tracks over each other (the paper's figures 13/14)."""
    flights = [a for a in c.flights if len(a.series.position) > 1]
    if not flights:
        return None
    fig = Figure(figsize=(6, 5))
    ax = fig.add_subplot()
    for a in flights:
        p = a.series.position
        ax.plot(p.x_m, p.y_m, lw=1.2, label=f"{a.name} ({a.distance_m:.0f} m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east of takeoff (m)")
    ax.set_ylabel("north of takeoff (m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("flown tracks")
    return _png(fig)


def comparison_pngs(c: Comparison) -> dict[str, bytes]:
    out = {"energy": comparison_energy_png(c), "series": comparison_series_png(c),
           "tracks": comparison_track_png(c)}  # fmt: skip
    return {k: v for k, v in out.items() if v is not None}
