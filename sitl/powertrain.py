"""Rotor power -> battery pack, and what the vehicle's battery sensors report.

The electrical power of every physics step comes from the planner's `physics` power model
(one implementation for prediction and simulation) evaluated on the simulated thrust,
airspeed and climb rate. The pack (battery's ECM plant, with cell spread) is stepped as a
constant-power load with the mean power of its interval; that interval is at most 0.1 s
and never longer than the BATTERY_STATUS period, so the energy drawn is the integral of
the electrical power exactly and every report sees a fresh pack state.

Two reporting models:
- `model` (default): per-cell voltages and current as a balance-lead monitor and a power
  module measure them (configurable noise and current bias), consumed charge integrated
  from the measured current, remaining % as a coulomb-counting fuel gauge started from the
  pack's true SOC at boot (like PX4 with BAT1_CAPACITY set; it knows nothing of the cells).
- `px4sitl`: exactly what PX4 SITL's simulated battery sends (../shared/notes/mavsdk-4.md):
  current -1 A (-100 cA) with the consumed charge integrating it, the pack voltage in slot 0, a linear drain while armed from 100 % to
  SIM_BAT_MIN_PCT over SIM_BAT_DRAIN seconds per 100 %, back to full on disarm.
"""

from __future__ import annotations

import random
from dataclasses import dataclass

import numpy as np

from battery.pack import Pack, PackSpec, PackState
from planner.power import PowerModel
from planner.profile import Airframe
from sitl.params import Params

BATTERY_MODELS = ("model", "px4sitl")
# A LiPo cell under load below this is exhausted: the ESCs' low-voltage protection cuts the
# motors (BLHeli_S/BLHeli_32 offer 2.5-4.0 V per cell; 2.5 V is the lowest setting, i.e. the
# last moment a real pack still turns the rotors). From then on the pack is left with the
# avionics load: a drained pack browns out, its voltage never runs negative.
BROWNOUT_CELL_V = 2.5
PX4SITL_CURRENT_A = -1.0
MAX_BATTERY_STEP_S = 0.1


@dataclass(frozen=True)
class SensorNoise:
    """1-sigma noise and fixed biases of the simulated sensors."""

    cell_v: float = 0.002  # V, per cell reading
    current_a: float = 0.05  # A
    current_bias_a: float = 0.0  # A, added to every current reading
    gps_m: float = 0.0  # m, horizontal and vertical position noise of GPS_RAW_INT / GLOBAL_POSITION_INT

    @classmethod
    def parse(cls, text: str) -> SensorNoise:
        """'cell_v=0.003,current_a=0.1' -> SensorNoise (unknown names are errors)."""
        values: dict[str, float] = {}
        names = cls.__dataclass_fields__
        for part in filter(None, (p.strip() for p in text.split(","))):
            name, sep, value = part.partition("=")
            if not sep or name not in names:
                raise ValueError(f"--noise: '{part}' is not NAME=VALUE with NAME one of {', '.join(names)}")
            try:
                v = float(value)
            except ValueError:
                raise ValueError(f"--noise: '{value}' is not a number in '{part}'") from None
            if name != "current_bias_a" and v < 0:
                raise ValueError(f"--noise: {name} must be >= 0")
            values[name] = v
        return cls(**values)


@dataclass(frozen=True)
class BatteryReport:
    """One BATTERY_STATUS worth of readings (None: not measured)."""

    cell_voltages_v: list[float] | None
    pack_voltage_v: float
    current_a: float | None
    consumed_mah: float | None
    energy_consumed_hj: int  # -1: not measured
    remaining_pct: int
    remaining: float  # the fuel gauge, fraction (what the failsafes act on)


class PowerTrain:
    def __init__(self, airframe: Airframe, spec: PackSpec, params: Params, seed: int,
                 initial_soc: float, model: str, noise: SensorNoise,
                 weak_cell: tuple[int, float, float] | None, report_period_s: float) -> None:
        self.power_model = PowerModel(airframe)
        self.pack = Pack.with_weak_cell(spec, seed, initial_soc, weak_cell)
        self.spec = spec
        self.params = params
        self.model = model
        self.noise = noise
        # Separate streams: what the fuel gauge integrates must not depend on how many
        # reports a ground station happened to ask for.
        self.rng = random.Random(seed * 7919 + 17)
        self.gauge_rng = random.Random(seed * 7919 + 23)
        self.step_s = min(MAX_BATTERY_STEP_S, report_period_s)
        self._thrust: list[float] = []
        self._airspeed: list[float] = []
        self._climb: list[float] = []
        self._time_acc = 0.0
        self.state: PackState = self.pack.step_power(self.power_model.electrical_power_w(0.0, 0.0, 0.0), 0.0)
        self._gauge_start = float(min(self.pack.cell_soc))
        self._measured_charge_c = 0.0
        self._px4_pct = 100.0
        self._elapsed_s = 0.0
        self.browned_out = False  # the motors were cut by a drained pack (until disarmed)

    def set_report_period(self, period_s: float) -> None:
        self.step_s = min(MAX_BATTERY_STEP_S, period_s)

    def accumulate(self, thrust_n: float, airspeed_mps: float, climb_mps: float, dt: float,
                   armed: bool) -> bool:
        """Add one physics step of load; True when the pack was stepped.

        The power model is evaluated for every physics step, in one vectorised call per
        battery step (a scalar numpy call per step would cost more than the physics).
        """
        self._thrust.append(thrust_n)
        self._airspeed.append(airspeed_mps)
        self._climb.append(climb_mps)
        self._time_acc += dt
        self._elapsed_s += dt
        if armed:
            drain = self.params["SIM_BAT_DRAIN"]
            if drain > 0:
                self._px4_pct = max(self.params["SIM_BAT_MIN_PCT"], self._px4_pct - 100.0 * dt / drain)
        else:
            self._px4_pct = 100.0
            self.browned_out = False
        if self._time_acc + 1e-9 < self.step_s:
            return False
        powers = self.power_model.electrical_power_w(np.array(self._thrust), np.array(self._airspeed),
                                                     np.array(self._climb))
        mean = float(np.mean(powers))  # equal steps: the mean power is energy / interval
        if self.browned_out:
            mean = self.power_model.airframe.avionics_power_w  # motors cut: avionics only
        self.state = self.pack.step_power(mean, self._time_acc)
        if self.state.power_limited or float(np.min(self.state.cell_voltages_v)) < BROWNOUT_CELL_V:
            self.browned_out = armed
        measured = self.state.current_a + self.noise.current_bias_a + self.gauge_rng.gauss(0.0, self.noise.current_a)
        self._measured_charge_c += measured * self._time_acc
        self._thrust.clear()
        self._airspeed.clear()
        self._climb.clear()
        self._time_acc = 0.0
        return True

    @property
    def accumulated_steps(self) -> int:
        return len(self._thrust)

    @property
    def soc_pack(self) -> float:
        return float(min(self.state.cell_soc))

    def gauge(self) -> float:
        """Remaining fraction as the vehicle estimates it."""
        if self.model == "px4sitl":
            return self._px4_pct / 100.0
        capacity_c = self.params["BAT1_CAPACITY"] * 3.6
        return max(0.0, min(1.0, self._gauge_start - self._measured_charge_c / capacity_c))

    def report(self, current_failed: bool = False, cells_failed: bool = False) -> BatteryReport:
        if self.model == "px4sitl":
            p = self.params
            n = int(p["BAT1_N_CELLS"])
            v_empty, v_full = p["BAT1_V_EMPTY"], p["BAT1_V_CHARGED"]
            pack_v = n * (v_empty + self._px4_pct / 100.0 * (v_full - v_empty))
            # PX4 SITL reports a current of -1 A (-100 cA: "not measured" in its own way)
            # and integrates it, so the consumed charge drifts slightly negative.
            consumed_mah = PX4SITL_CURRENT_A * self._elapsed_s / 3.6
            return BatteryReport(None, pack_v, PX4SITL_CURRENT_A, consumed_mah, -1,
                                 int(round(self._px4_pct)), self.gauge())
        cells = [v + self.rng.gauss(0.0, self.noise.cell_v) for v in self.state.cell_voltages_v]
        current = None if current_failed else (
            self.state.current_a + self.noise.current_bias_a + self.rng.gauss(0.0, self.noise.current_a))
        consumed = None if current_failed else self._measured_charge_c / 3.6
        energy_hj = -1 if current_failed else int(self.state.energy_drawn_j / 100.0)
        remaining = self.gauge()
        return BatteryReport(None if cells_failed else cells, sum(cells), current, consumed, energy_hj,
                             int(round(100.0 * remaining)), remaining)
