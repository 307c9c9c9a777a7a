"""What was flown: the figures of one recorded flight, read back from its .tlog.

Everything the report says about a flight comes from the recording (what the ground
station received), read with `gcs.logs.read_flight` and analysed with `gcs.analysis`
(per-cell EKF SOC and SOP), exactly as `eepp analyze` would. The vehicle's ground-truth
CSV is read only to cross-check (energy and SOC the vehicle really had), never to fill in.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from battery.pack import PackSpec
from gcs.analysis import analyze_flight
from gcs.analysis.energy import integrate, power_w
from gcs.analysis.flight import FlightAnalysis
from gcs.experiment.results import FlightResult, FlownSeries, downsample
from gcs.logs import read_flight
from gcs.logs.series import FlightSeries

# (t_s, pack SOC 0..1, SOC sigma, SOP W) of one EKF run
EstimateSeries = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def armed_interval(series: FlightSeries) -> tuple[float, float]:
    """Vehicle times of the first arming and the last disarming (whole log if unknown)."""
    b = series.battery
    t0, t1 = float(b.t_s[0]), float(b.t_s[-1])
    modes = series.modes
    if len(modes):
        armed = np.asarray(modes.armed, dtype=bool)
        t = np.asarray(modes.t_s, dtype=float)
        on = np.flatnonzero(armed)
        if on.size:
            t0 = float(t[on[0]])
            off = np.flatnonzero(~armed & (t > t0))
            if off.size:
                t1 = float(t[off[-1]])
    return t0, t1


def recorded_energy_wh(series: FlightSeries, interval: tuple[float, float] | None = None) -> float:
    """Integral of recorded pack voltage x current from arming to disarming (vehicle clock).

    The recording also holds the minutes before arming (connecting and uploading at 50x
    is minutes of vehicle time), which are not part of the flight."""
    b = series.battery
    t0, t1 = interval or armed_interval(series)
    sel = (b.t_s >= t0) & (b.t_s <= t1)
    return integrate(b.t_s[sel], power_w(b)[sel]) / 3600.0


def flown_distance_m(series: FlightSeries, interval: tuple[float, float]) -> float:
    p = series.position
    sel = (p.t_s >= interval[0]) & (p.t_s <= interval[1])
    if sel.sum() < 2:
        return math.nan
    return float(np.hypot(np.diff(p.x_m[sel]), np.diff(p.y_m[sel])).sum())


def max_speed_mps(series: FlightSeries, interval: tuple[float, float]) -> float:
    """Highest ground speed, 1 s average (on a 10 Hz grid: telemetry stamps are irregular
    and a derivative over a near-zero step is noise)."""
    p = series.position
    sel = (p.t_s >= interval[0]) & (p.t_s <= interval[1])
    t, x, y = p.t_s[sel], p.x_m[sel], p.y_m[sel]
    if len(t) < 5 or t[-1] - t[0] < 2.0:
        return math.nan
    order = np.argsort(t, kind="stable")
    grid = np.arange(t[order][0], t[order][-1], 0.1)
    gx, gy = np.interp(grid, t[order], x[order]), np.interp(grid, t[order], y[order])
    speed = np.hypot(np.gradient(gx, grid), np.gradient(gy, grid))
    return float(np.convolve(speed, np.ones(10) / 10, mode="valid").max())


def flight_phases(series: FlightSeries, interval: tuple[float, float], cruise_alt_m: float) -> dict[str, tuple[float, float]]:
    """(time s, energy Wh) of the climb (arming to cruise altitude), the route (until the
    descent starts) and the descent (to disarming), from the recording."""
    p, b = series.position, series.battery
    sel = (p.t_s >= interval[0]) & (p.t_s <= interval[1])
    t, z = p.t_s[sel], p.z_m[sel]
    high = np.flatnonzero(z > cruise_alt_m - 1.0)
    if high.size == 0:
        return {}
    edges = [interval[0], float(t[high[0]]), float(t[high[-1]]), interval[1]]
    out = {}
    for name, a, c in zip(("climb", "route", "descent"), edges[:-1], edges[1:], strict=True):
        m = (b.t_s >= a) & (b.t_s <= c)
        out[name] = (c - a, integrate(b.t_s[m], power_w(b)[m]) / 3600.0)
    return out


def read_truth(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        return {}
    return {k: np.array([float(r[k]) if r[k] not in ("", None) else math.nan for r in rows]) for k in rows[0]}


def truth_figures(path: Path | None, interval: tuple[float, float]) -> tuple[float, float]:
    """(energy Wh over the interval, pack SOC % at its end) from the vehicle's truth CSV."""
    if path is None or not Path(path).is_file():
        return math.nan, math.nan
    truth = read_truth(Path(path))
    if "t_s" not in truth or len(truth["t_s"]) < 2:
        return math.nan, math.nan
    t = truth["t_s"]
    energy = math.nan
    if "energy_j" in truth:
        e = np.interp(list(interval), t, truth["energy_j"])
        energy = float(e[1] - e[0]) / 3600.0
    soc = float(np.interp(interval[1], t, truth["soc_pack"])) * 100.0 if "soc_pack" in truth else math.nan
    return energy, soc


def analyse_recording(
    recording: Path, truth: Path | None, result: FlightResult, spec: PackSpec | None = None,
    cruise_alt_m: float = 30.0
) -> FlightResult:
    """Fill `result` with the figures of a recorded flight (`spec`: the pack, else the
    recording's sidecar profile or the default pack)."""
    series = read_flight(recording)
    interval = armed_interval(series)
    result.recording = str(recording)
    result.energy_wh = recorded_energy_wh(series, interval)
    result.energy_truth_wh, result.soc_left_truth_pct = truth_figures(truth, interval)
    result.time_s = interval[1] - interval[0]
    result.distance_m = flown_distance_m(series, interval)
    result.phases = flight_phases(series, interval, cruise_alt_m)
    result.max_speed_mps = max_speed_mps(series, interval)
    b = series.battery
    sel = (b.t_s >= interval[0]) & (b.t_s <= interval[1])
    power = power_w(b)[sel]
    result.current_measured = series.current_measured
    result.pack_voltage_only = series.pack_voltage_only
    if np.isfinite(power).any():
        result.peak_power_w = float(np.nanmax(power))
        result.mean_power_w = result.energy_wh * 3600.0 / result.time_s if result.time_s > 0 else math.nan
    est = _estimate_series(analyze_flight(series, spec))
    if est is not None:
        t, soc, sigma, sop = est
        inside = (t >= interval[0]) & (t <= interval[1])
        if inside.any():
            result.soc_left_pct = float(soc[inside][-1]) * 100.0
            result.sop_peak_w = float(np.nanmax(sop[inside]))
    result.notes = list(series.notes)
    result.series = _figure_series(series, interval, est)
    result.ok = math.isfinite(result.energy_wh) or not result.current_measured
    if not result.ok:
        result.error = "no battery energy in the recording"
    return result


def _estimate_series(analysis: FlightAnalysis) -> EstimateSeries | None:
    """(t_s, pack SOC 0..1, SOC sigma, SOP W) of the analysis' EKF run (smoothed SOC where
    the current was measured, as `eepp analyze` reports it)."""
    track = analysis.track
    if track is None:
        return None
    smoothed = track.soc_smooth is not None and track.soc_smooth_sigma is not None
    soc = track.soc_smooth if smoothed else track.soc
    sigma = track.soc_smooth_sigma if smoothed else track.soc_sigma
    return (
        np.asarray(track.t_s, dtype=float),
        np.asarray(soc, dtype=float),
        np.asarray(sigma, dtype=float),
        np.asarray(track.sop_power_w, dtype=float),
    )


def _figure_series(series: FlightSeries, interval: tuple[float, float],
                   est: EstimateSeries | None) -> FlownSeries:
    t0, t1 = interval
    b, p = series.battery, series.position
    out = FlownSeries()
    sel = np.flatnonzero((b.t_s >= t0) & (b.t_s <= t1))
    idx = sel[downsample(b.t_s[sel])]
    out.t_s = (b.t_s[idx] - t0).tolist()
    out.voltage_v = b.pack_voltage_v[idx].tolist()
    out.current_a = b.current_a[idx].tolist()
    if est is not None:
        t, soc, sigma, sop = est
        k = np.flatnonzero((t >= t0) & (t <= t1))
        k = k[downsample(t[k])]
        out.soc_t_s = (t[k] - t0).tolist()
        out.soc_pct = (soc[k] * 100.0).tolist()
        out.soc_3sigma_pct = (3.0 * sigma[k] * 100.0).tolist()
        out.sop_w = sop[k].tolist()
    sel = np.flatnonzero((p.t_s >= t0) & (p.t_s <= t1))
    idx = sel[downsample(p.t_s[sel], 600)]
    out.track_t_s = (p.t_s[idx] - t0).tolist()
    out.x_m, out.y_m, out.z_m = p.x_m[idx].tolist(), p.y_m[idx].tolist(), p.z_m[idx].tolist()
    return out
