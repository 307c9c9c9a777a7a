"""Warnings for the operator, from the fly screen's state. Plain rules, no Textual.

Each alert has a stable `key` so the app notifies once when it appears, and keeps showing
it in the warnings panel while it holds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from gcs.live.state import FlightState


@dataclass(frozen=True)
class Limits:
    low_soc: float = 0.25  # warn below this pack SOC (fraction)
    critical_soc: float = 0.15
    min_reserve: float = 0.10  # warn when the mission would leave less than this fraction
    sop_headroom: float = 0.2  # warn when present power is within 20 % of the SOP
    cell_spread_v: float = 0.10  # warn when cells differ by more than this
    cell_spread_soc: float = 0.05


@dataclass(frozen=True)
class Alert:
    key: str
    level: str  # "warning" | "error"
    text: str


def assess(state: FlightState, limits: Limits = Limits()) -> list[Alert]:
    alerts: list[Alert] = []
    if state.link_lost:
        # The link's own verdict (no frame of any kind for gcs.link.hub.LINK_LOSS_S), not a
        # second rule on HEARTBEAT alone: the vehicle sends one per *vehicle* second, and a
        # ground station that falls behind drops datagrams, so heartbeats can be missing
        # for seconds of wall time while the rest of the telemetry keeps arriving.
        age = state.health.last_frame_age_s if state.health is not None else None
        since = f" (no frame for {age:.0f} s)" if age is not None else ""
        alerts.append(Alert("link", "error", f"link lost{since}"))
    if state.failsafe:
        alerts.append(Alert("failsafe", "error", f"failsafe: {state.failsafe}"))
    if state.preflight_problem and not state.armed:
        alerts.append(Alert("preflight", "warning", f"not ready to arm: {state.preflight_problem}"))
    live = state.estimate
    if live is not None:
        alerts.extend(_battery_alerts(state, live, limits))
    return alerts


def _battery_alerts(state: FlightState, live: Any, limits: Limits) -> list[Alert]:
    alerts: list[Alert] = []
    est = live.estimate
    soc = float(est.soc)
    if soc < limits.critical_soc:
        alerts.append(Alert("soc", "error", f"battery critical: SOC {100 * soc:.0f} %"))
    elif soc < limits.low_soc:
        alerts.append(Alert("soc", "warning", f"battery low: SOC {100 * soc:.0f} %"))
    remaining = live.remaining
    if remaining is not None and remaining.will_make_it is False:
        alerts.append(Alert("reserve", "error",
                            "the rest of the mission needs more energy than is left"))
    elif remaining is not None and remaining.reserve_pct is not None:
        if remaining.reserve_pct < 100 * limits.min_reserve:
            alerts.append(Alert("reserve", "warning",
                                f"mission reserve only {remaining.reserve_pct:.0f} %"))
    sop = est.sop_power_w
    power = state.power_w.values[-1] if len(state.power_w) else None
    if sop is not None and power is not None and math.isfinite(sop) and sop > 0 and power > 0:
        if power > (1 - limits.sop_headroom) * sop:
            alerts.append(Alert("sop", "warning",
                                f"small power headroom: {power:.0f} W of {sop:.0f} W available"))
    cells = state.battery.cell_voltages_v if state.battery is not None else None
    if cells and len(cells) > 1 and max(cells) - min(cells) > limits.cell_spread_v:
        alerts.append(Alert("imbalance", "warning",
                            f"cell imbalance: {1000 * (max(cells) - min(cells)):.0f} mV"))
    else:
        cell_soc = est.cell_soc
        if len(cell_soc) > 1:
            spread = float(max(cell_soc) - min(cell_soc))
            if spread > limits.cell_spread_soc:
                alerts.append(Alert("imbalance", "warning",
                                    f"cell imbalance: SOC spread {100 * spread:.0f} %"))
    return alerts
