"""`analyze_flight`: one recorded flight into the figures a pilot asks about afterwards."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from battery.pack import PackSpec
from gcs.analysis.energy import EnergyUse, energy_use, integrate, power_w
from gcs.analysis.estimate import SocTrack, choose_spec, run_estimator
from gcs.analysis.no_return import NO_MISSION, flight_pnr
from gcs.analysis.phases import Phase, airborne_time_s, distance_m, flight_phases
from gcs.logs.series import FlightSeries
from gcs.logs.sidecar import predicted_energy_wh, predicted_time_s, route_name

NAN = float("nan")
GAP_MIN_S, GAP_FACTOR = 5.0, 10.0  # a battery gap worth a note: longer than both


@dataclass
class FlightAnalysis:
    """Everything `eepp analyze` reports about one flight. SOC values are fractions."""

    series: FlightSeries
    spec: PackSpec
    spec_source: str
    track: SocTrack | None
    energy: EnergyUse
    phases: list[Phase]
    distance_m: float
    soc_start: float = NAN
    soc_start_sigma: float = NAN
    soc_end: float = NAN
    soc_end_sigma: float = NAN
    autopilot_start_pct: float = NAN
    autopilot_end_pct: float = NAN
    autopilot_rms_diff_pct: float = NAN  # our SOC minus the autopilot's remaining %, RMS
    autopilot_mean_diff_pct: float = NAN
    sop_start_w: float = NAN
    sop_min_w: float = NAN
    sop_peak_w: float = NAN
    predicted_energy_wh: float = NAN
    predicted_time_s: float = NAN
    route: str | None = None
    pnr: dict[str, Any] | None = None  # where the point of no return was (gcs.analysis.no_return)
    notes: list[str] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.route or Path(self.series.source).stem

    @property
    def partial(self) -> bool:
        return self.series.partial

    @property
    def energy_error_pct(self) -> float:
        """(flown - predicted) / predicted, in percent."""
        p = self.predicted_energy_wh
        return (self.energy.energy_wh - p) / p * 100.0 if p and math.isfinite(p) else NAN

    @property
    def flight_time_s(self) -> float:
        return airborne_time_s(self.phases) if self.phases else self.series.duration_s

    def phase_energy_wh(self, phase: Phase) -> float:
        """V x I integrated over one phase (NaN without a current sensor)."""
        b = self.series.battery
        if not b.current_measured:
            return NAN
        ok = np.isfinite(power_w(b))
        t, p = b.t_s[ok], power_w(b)[ok]
        if not len(t):
            return NAN
        inside = (t > phase.t_start_s) & (t < phase.t_end_s)
        # the phase's own edges, interpolated, so that the phases add up to the flight
        edges = np.clip([phase.t_start_s, phase.t_end_s], t[0], t[-1])
        grid = np.concatenate(([edges[0]], t[inside], [edges[1]]))
        return integrate(grid, np.interp(grid, t, p)) / 3600.0

    def figures(self) -> dict[str, Any]:
        """The flight's figures as one JSON-ready dict (keys carry their unit)."""
        s, e = self.series, self.energy
        t = self.track
        return {
            "source": s.source,
            "name": self.name,
            "format": s.format,
            "partial": s.partial,
            "damage": [
                {"offset_bytes": d.offset_bytes, "kind": d.kind, "detail": d.detail}
                for d in s.damage
            ],
            "system_id": s.system_id,
            "battery_id": s.battery_id,
            "time_source": s.time_source,
            "pack": self.spec.name,
            "pack_source": self.spec_source,
            "cells": self.spec.ns,
            "estimator_mode": t.mode if t else None,
            "current_mode": t.current_mode if t else None,
            "smoothed": bool(t and t.smoothed),
            "battery_samples": len(s.battery),
            "duration_s": s.duration_s,
            "flight_time_s": self.flight_time_s,
            "distance_m": self.distance_m,
            "soc_start_pct": 100 * self.soc_start,
            "soc_start_3sigma_pct": 300 * self.soc_start_sigma,
            "soc_end_pct": 100 * self.soc_end,
            "soc_end_3sigma_pct": 300 * self.soc_end_sigma,
            "soc_used_pct": 100 * (self.soc_start - self.soc_end),
            "autopilot_start_pct": self.autopilot_start_pct,
            "autopilot_end_pct": self.autopilot_end_pct,
            "autopilot_rms_diff_pct": self.autopilot_rms_diff_pct,
            "autopilot_mean_diff_pct": self.autopilot_mean_diff_pct,
            "energy_wh": e.energy_wh,
            "charge_mah": e.charge_mah,
            "energy_source": e.source,
            "predicted_energy_wh": self.predicted_energy_wh,
            "energy_error_pct": self.energy_error_pct,
            "predicted_time_s": self.predicted_time_s,
            "peak_current_a": e.peak_current_a,
            "peak_power_w": e.peak_power_w,
            "min_cell_v": e.min_cell_v,
            "min_cell_index": e.min_cell_index,
            "min_cell_source": e.min_cell_source,
            "sop_start_w": self.sop_start_w,
            "sop_min_w": self.sop_min_w,
            "sop_peak_w": self.sop_peak_w,
            "phases": [
                {"phase": p.name, "t_start_s": p.t_start_s, "t_end_s": p.t_end_s,
                 "duration_s": p.duration_s, "energy_wh": self.phase_energy_wh(p),
                 "mean_power_w": self.phase_energy_wh(p) * 3600.0 / p.duration_s
                 if p.duration_s > 0 else NAN}  # fmt: skip
                for p in self.phases
            ],
            "link_gaps_s": [list(g) for g in s.link_gaps_s],
            "pnr": self.pnr,
            "notes": self.notes,
        }


def analyze_flight(series: FlightSeries, spec: PackSpec | None = None) -> FlightAnalysis:
    """SOC/SOP over the flight (forward EKF + smoother where current is measured), energy,
    peaks, phases, the autopilot's remaining % against ours, predicted against flown."""
    spec, spec_source = choose_spec(series, spec)
    track = run_estimator(series, spec)
    phases = flight_phases(series.position)
    soc_drop = NAN
    if track is not None:
        soc_drop = track.start()[0] - track.end()[0]
    energy = energy_use(series.battery, spec.ns, soc_drop, spec.capacity_ah * spec.np)
    a = FlightAnalysis(
        series=series,
        spec=spec,
        spec_source=spec_source,
        track=track,
        energy=energy,
        phases=phases,
        distance_m=distance_m(series.position),
        predicted_energy_wh=_or_nan(predicted_energy_wh(series.sidecar)),
        predicted_time_s=_or_nan(predicted_time_s(series.sidecar)),
        route=route_name(series.sidecar),
    )
    if track is not None:
        a.soc_start, a.soc_start_sigma = track.start()
        a.soc_end, a.soc_end_sigma = track.end()
        sop = track.sop_power_w[np.isfinite(track.sop_power_w)]
        if len(sop):
            a.sop_start_w, a.sop_min_w, a.sop_peak_w = float(sop[0]), float(sop.min()), float(sop.max())
        _against_autopilot(a, track)
    a.notes = list(series.notes)
    a.pnr, no_pnr = flight_pnr(series)
    if no_pnr is not None and no_pnr != NO_MISSION:
        a.notes.append(f"no point of no return: {no_pnr}")
    gap = _telemetry_gap(series)
    if gap:
        a.notes.append(gap)
    if series.partial:
        a.notes.insert(0, f"PARTIAL: {series.describe_damage()}")
    if track is None:
        a.notes.append("no battery voltage in the log: no SOC estimate")
    if "SOC drop" in energy.source:
        a.notes.append("energy estimated from the SOC drop (nothing in the log measured it)")
    return a


def _telemetry_gap(series: FlightSeries) -> str | None:
    """Battery samples missing for much longer than their usual period: a lossy link."""
    t = series.battery.t_s
    if len(t) < 3:
        return None
    dt = np.diff(t)
    limit = max(GAP_MIN_S, GAP_FACTOR * float(np.median(dt)))
    gaps = np.flatnonzero(dt > limit)
    if not len(gaps):
        return None
    worst = gaps[np.argmax(dt[gaps])]
    return (f"battery telemetry missing {len(gaps)} time(s), longest {dt[worst]:.1f} s "
            f"from t = {t[worst]:.1f} s: the estimate only predicted across it")  # fmt: skip


def _or_nan(value: float | None) -> float:
    return NAN if value is None else float(value)


def _against_autopilot(a: FlightAnalysis, track: SocTrack) -> None:
    b, t, soc = a.series.battery, track, track.soc
    given = np.isfinite(b.remaining_pct)
    if not given.any():
        return
    finite = b.remaining_pct[given]
    a.autopilot_start_pct, a.autopilot_end_pct = float(finite[0]), float(finite[-1])
    diff = 100.0 * soc - np.interp(t.t_s, b.t_s[given], finite)
    a.autopilot_rms_diff_pct = float(np.sqrt(np.mean(diff**2)))
    a.autopilot_mean_diff_pct = float(np.mean(diff))
