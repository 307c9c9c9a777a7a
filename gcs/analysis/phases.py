"""Flight phases (ground, takeoff, cruise, hover, landing) from altitude and speed.

Each position sample gets a label from its height above the takeoff point, climb rate and
horizontal speed (both smoothed over about a second, GPS noise would flip labels
otherwise); runs shorter than `min_phase_s` merge into the phase before them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from gcs.logs.series import PositionSamples

AIRBORNE_M = 1.0  # above the takeoff point
CLIMB_MPS = 0.4
MOVING_MPS = 1.0


@dataclass(frozen=True)
class Phase:
    name: str  # "ground" | "takeoff" | "cruise" | "hover" | "landing"
    t_start_s: float
    t_end_s: float

    @property
    def duration_s(self) -> float:
        return self.t_end_s - self.t_start_s


def _smooth(t: np.ndarray, v: np.ndarray, window_s: float) -> np.ndarray:
    if len(t) < 3:
        return v
    dt = float(np.median(np.diff(t))) or window_s
    n = max(1, int(round(window_s / dt)))
    if n <= 1:
        return v
    kernel = np.ones(n) / n
    padded = np.pad(v, (n // 2, n - 1 - n // 2), mode="edge")
    return np.convolve(padded, kernel, mode="valid")


def label_samples(p: PositionSamples) -> np.ndarray:
    """One phase name per position sample."""
    t = p.t_s
    if len(t) < 3:
        return np.array(["ground"] * len(t), dtype=object)
    z = _smooth(t, p.z_m, 1.0)
    x, y = _smooth(t, p.x_m, 1.0), _smooth(t, p.y_m, 1.0)
    vz = np.gradient(z, t)
    speed = np.hypot(np.gradient(x, t), np.gradient(y, t))
    labels = np.where(speed > MOVING_MPS, "cruise", "hover").astype(object)
    labels[vz > CLIMB_MPS] = "takeoff"
    labels[vz < -CLIMB_MPS] = "landing"
    labels[(z < AIRBORNE_M) & (np.abs(vz) <= CLIMB_MPS)] = "ground"
    # A climb after the first cruise is a climb in cruise, a descent before the last one too.
    moving = np.flatnonzero(labels == "cruise")
    if len(moving):
        first, last = moving[0], moving[-1]
        mid = np.arange(len(labels))
        labels[(labels == "takeoff") & (mid > first) & (mid < last)] = "cruise"
        labels[(labels == "landing") & (mid > first) & (mid < last)] = "cruise"
    return labels


def flight_phases(p: PositionSamples, min_phase_s: float = 3.0) -> list[Phase]:
    labels = label_samples(p)
    if not len(labels):
        return []
    runs: list[list[Any]] = []  # [name, first index, last index]
    for i, name in enumerate(labels):
        if runs and runs[-1][0] == name:
            runs[-1][2] = i
        else:
            runs.append([name, i, i])
    t = p.t_s
    merged: list[list[Any]] = []
    for name, i0, i1 in runs:
        short = t[i1] - t[i0] < min_phase_s
        if merged and (short or merged[-1][0] == name):
            merged[-1][2] = i1
        else:
            merged.append([name, i0, i1])
    # Re-merge neighbours that became equal after absorbing short runs.
    phases: list[Phase] = []
    for k, (name, i0, i1) in enumerate(merged):
        end = t[merged[k + 1][1]] if k + 1 < len(merged) else t[i1]
        if phases and phases[-1].name == name:
            phases[-1] = Phase(name, phases[-1].t_start_s, float(end))
        else:
            phases.append(Phase(name, float(t[i0]), float(end)))
    return phases


def airborne_time_s(phases: list[Phase]) -> float:
    return sum(ph.duration_s for ph in phases if ph.name != "ground")


def distance_m(p: PositionSamples) -> float:
    """3-D length of the flown track, from positions thinned to about 1 Hz (less GPS jitter)."""
    if len(p) < 2:
        return 0.0
    dt = float(np.median(np.diff(p.t_s))) or 1.0
    step = max(1, int(round(1.0 / dt)))
    pts = np.column_stack((p.x_m, p.y_m, p.z_m))[::step]
    if len(p) and (len(p) - 1) % step:
        pts = np.vstack((pts, [p.x_m[-1], p.y_m[-1], p.z_m[-1]]))
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
