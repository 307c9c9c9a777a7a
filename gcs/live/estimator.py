"""Live battery estimation: telemetry events in, per-cell SOC/SOP and "will it make it" out.

`LiveEstimator.feed(event)` takes every event of a `VehicleLink` stream. Battery events go
through `battery.estimator.PackEstimator` on the vehicle's clock (irregular steps, dropouts,
missing cells and unmeasured current are the estimator's business: we pass what the vehicle
said, and None for what it did not). Position and mission-progress events update where the
vehicle is on the uploaded mission, so each estimate also says how much energy and time the
rest of the mission needs and what reserve that leaves.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any, cast

import numpy as np

from battery.estimator import PackEstimate, PackEstimator
from battery.measurement import Measurement
from battery.pack import PackSpec
from gcs.link import events as ev
from gcs.live.remaining import RemainingMission, remaining_mission
from planner.mission import Mission
from planner.profile import VehicleProfile


def measurement_from_battery(event: ev.Battery, spec: PackSpec) -> Measurement | None:
    """The estimator's input for one Battery event, or None if it has no vehicle time.

    Cell voltages are used only when the event has exactly the pack's series count
    (otherwise the pack voltage is used, and the estimator says `pack_voltage_only`).
    """
    if event.vehicle_s is None:
        return None
    cells = event.cell_voltages_v
    if cells is not None and len(cells) != spec.ns:
        cells = None
    if cells is None and event.pack_voltage_v is None:
        return None
    return Measurement(
        t_s=event.vehicle_s,
        current_a=event.current_a,
        cell_voltages_v=cells,
        pack_voltage_v=event.pack_voltage_v,
    )

REPREDICT_S = 1.0


@dataclass(frozen=True)
class LiveEstimate:
    """One estimate, as the app and `eepp fly` show it."""

    battery: ev.Battery
    measurement: Measurement
    estimate: PackEstimate
    remaining: RemainingMission | None
    mean_power_w: float | None
    flight_time_left_s: float | None

    @property
    def soc(self) -> float:
        return float(self.estimate.soc)

    @property
    def soc_3sigma(self) -> float:
        return 3.0 * float(self.estimate.soc_sigma)


# The filter's first sample sets its prior (read from the pack voltage alone: SOC +-45 % at
# 3 sigma), the next ones measure (+-17 % after the second): a verdict on the pack waits for
# this many samples
SETTLED_AFTER_SAMPLES = 3


class LiveEstimator:
    """Feed it a link's events; read `latest` (or the return of `feed`) for the figures.

    `spec` is the pack (`PackSpec.from_profile_section(profile.pack)`); `profile` and
    `mission` (optional) enable the remaining-mission prediction. `pack_estimator` is the
    per-cell filter itself (its cell states are what the go / no-go and the point of no
    return judge the pack by, `gcs.decision.usable.CellStates.from_estimator`).
    """

    def __init__(
        self,
        spec: PackSpec,
        *,
        profile: VehicleProfile | None = None,
        mission: Mission | None = None,
        power_window_s: float = 30.0,
        **estimator_options: Any,
    ) -> None:
        self.spec = spec
        self.profile = profile
        self.mission = mission
        self.pack_estimator = PackEstimator(spec, **estimator_options)
        self._power_window_s = power_window_s
        self._power: deque[tuple[float, float]] = deque()
        self._position: ev.Position | None = None
        self._progress: ev.MissionProgress | None = None
        self._remaining: RemainingMission | None = None
        self._remaining_key: tuple[int, float] | None = None
        self.latest: LiveEstimate | None = None
        self.fed: list[Measurement] = []  # every measurement given to the EKF, in order
        self.keep_fed = False
        self.samples = 0  # battery samples the filter has taken

    @property
    def settled(self) -> bool:
        """Whether the filter has measured the pack, not only set its prior from it."""
        return self.samples >= SETTLED_AFTER_SAMPLES

    def set_mission(self, mission: Mission | None) -> None:
        self.mission = mission
        self._remaining_key = None

    def feed(self, event: ev.TelemetryEvent) -> LiveEstimate | None:
        """Take any event; returns a new estimate for Battery events, else None."""
        if isinstance(event, ev.Battery):
            return self._on_battery(event)
        if isinstance(event, ev.Position):
            self._position = event
        elif isinstance(event, ev.MissionProgress):
            self._progress = event
        return None

    def _on_battery(self, event: ev.Battery) -> LiveEstimate | None:
        m = measurement_from_battery(event, self.spec)
        if m is None:
            return None
        if self.latest is not None and m.t_s <= self.latest.measurement.t_s:
            return None  # a duplicate or reordered frame: the EKF needs time to move forward
        estimate = self.pack_estimator.update(m)
        self.samples += 1
        if self.keep_fed:
            self.fed.append(m)
        mean_power = self._mean_power(m)
        remaining = self._remaining_now(estimate)
        time_left = None
        if mean_power and mean_power > 1.0:
            time_left = _usable_energy_j(self.spec, estimate) / mean_power
        self.latest = LiveEstimate(event, m, estimate, remaining, mean_power, time_left)
        return self.latest

    def _mean_power(self, m: Measurement) -> float | None:
        if m.current_a is None:
            return None
        voltage = m.pack_voltage_v
        if voltage is None and m.cell_voltages_v is not None:
            # from measurement_from_battery: the event's cells, all numbers
            voltage = float(sum(cast(tuple[float, ...], m.cell_voltages_v)))
        if voltage is None:
            return None
        self._power.append((m.t_s, voltage * m.current_a))
        while self._power and self._power[0][0] < m.t_s - self._power_window_s:
            self._power.popleft()
        return sum(p for _, p in self._power) / len(self._power)

    def _remaining_now(self, estimate: PackEstimate) -> RemainingMission | None:
        if self.mission is None or self.profile is None:
            return None
        index = self._progress.current if self._progress is not None else 0
        t = float(estimate.t_s)
        last = self._remaining_key
        # The prediction (~2 ms) changes slowly: redo it on a new item or once a vehicle second.
        if last is None or last[0] != index or t - last[1] >= REPREDICT_S or t < last[1]:
            self._remaining_key = (index, t)
            self._remaining = remaining_mission(self.mission, index, self._position, self.profile)
        assert self._remaining is not None  # priced whenever _remaining_key was set
        return self._remaining.with_available(_usable_energy_j(self.spec, estimate))


def _usable_energy_j(spec: PackSpec, estimate: PackEstimate) -> float:
    """Energy the pack can still give: Ns x the weakest cell's OCV integrated from its SOC
    down to the pack's floor (`z_min`), since the pack is done when that cell is."""
    z_hi = float(estimate.soc)
    z_lo = float(spec.z_min)
    if not z_hi > z_lo:
        return 0.0
    z = np.linspace(z_lo, z_hi, 41)
    ocv = np.asarray(spec.cell.ocv.voltage(z), dtype=float)
    per_cell_j = float(np.trapezoid(ocv, z)) * spec.group_capacity_ah * 3600.0
    return per_cell_j * spec.ns
