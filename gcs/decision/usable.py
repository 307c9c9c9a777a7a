"""Usable energy: what the pack can still deliver at a given power before its weakest cell
reaches the voltage floor, not SOC x capacity.

From each cell's estimated state (SOC, its sigma, RC voltages, resistance factor, capacity:
the EKF's, `battery.estimator.PackEstimator.filter`) a constant-power discharge of the cells'
equivalent circuit (`battery.cell.CellModel`, the same model as the plant and the filter) is
integrated until a cell's terminal voltage falls below its `v_min_v`, a cell's SOC reaches
the pack's `z_min`, or the pack cannot give the power any more. Cells in series carry one
current, so the weakest series group ends the discharge for the whole pack. The lower bound
starts every cell at SOC - 3 sigma (the filter's own doubt).

With only a `PackEstimate` (no filter at hand: a recording, a plan before flight) the RC
voltages are taken as zero (a rested pack) and the resistances as the table's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from battery.cell import CellModel, CellState, current_for_power
from battery.ekf import CellEkf
from battery.errors import BatteryInputError
from battery.estimator import PACK_VOLTAGE_ONLY, VOLTAGE_ONLY, PackEstimate, PackEstimator
from battery.pack import PackSpec

# Integration steps of the discharge: at most STEP_S seconds and at most SOC_STEP of SOC
# (the ECM's parameters are held over a step; its RC update is exact for a held current).
# 1 % of SOC per step gives the energy within 0.5 % of 0.5 s steps
# (tests/decision/test_usable.py) in about 50 steps from a full pack to the floor.
STEP_S = 30.0
SOC_STEP = 0.01
MAX_TIME_S = 4 * 3600.0  # a bound on the loop: no multirotor pack lasts longer at flight power
SIGMAS = 3.0  # the lower bound: SOC - 3 sigma


@dataclass(frozen=True)
class CellStates:
    """What the discharge starts from, per series position (arrays of shape (ns,))."""

    soc: np.ndarray
    sigma: np.ndarray
    v_c1: np.ndarray
    v_c2: np.ndarray
    resistance_factor: np.ndarray  # relative to the spec's cells (1 = as the table)
    capacity_factor: np.ndarray  # relative to the spec's group capacity
    source: str  # "filter" (full EKF state) or "estimate" (SOC and sigma only)
    ocv_bias_v: np.ndarray | None = None  # the filter's OCV error estimate (OCV = table + this)
    basis: str = ""  # what the telemetry lacked, said with every figure ("" = per cell, with current)

    @classmethod
    def from_estimator(cls, est: PackEstimator) -> CellStates:
        """The EKF's state now (per cell; with pack voltage only, the average cell Ns times)."""
        f = est.filter
        if f is None:
            raise BatteryInputError("no battery sample yet: usable energy is not available")
        ns = est.spec.ns
        e = est.estimate
        assert e is not None  # published with the filter's first sample
        # CellEkf estimates each cell's capacity; VoltageOnlyEkf keeps its model's
        cap = f.capacity_ah if isinstance(f, CellEkf) else f.model.capacity_ah

        def per_cell(a: float | np.ndarray) -> np.ndarray:
            a = np.atleast_1d(np.asarray(a, dtype=float))
            return np.repeat(a, ns) if a.size == 1 and ns > 1 else a.copy()

        cap_factor = per_cell(cap) / est.spec.group_capacity_ah
        names = f.state_names if isinstance(f, CellEkf) else ()
        bias = per_cell(f.x[:, names.index("ocv_bias")]) if "ocv_bias" in names else None
        # the estimate's SOC and sigma (in pack-voltage-only mode they include the spread)
        return cls(np.asarray(e.cell_soc, float), np.asarray(e.cell_sigma, float),
                   per_cell(f.v_c1), per_cell(f.v_c2), per_cell(f.resistance_factor),
                   cap_factor, "filter", bias, telemetry_basis(e))

    @classmethod
    def from_estimate(cls, e: PackEstimate) -> CellStates:
        n = len(e.cell_soc)
        return cls(np.asarray(e.cell_soc, float), np.asarray(e.cell_sigma, float), np.zeros(n),
                   np.zeros(n), np.ones(n), np.ones(n), "estimate", basis=telemetry_basis(e))

    @classmethod
    def rested(cls, spec: PackSpec, soc: float, sigma: float) -> CellStates:
        """A rested pack at `soc` (every cell), e.g. a charged pack before the flight."""
        n = spec.ns
        return cls(np.full(n, float(soc)), np.full(n, float(sigma)), np.zeros(n), np.zeros(n),
                   np.ones(n), np.ones(n), "rested")


def telemetry_basis(e: PackEstimate) -> str:
    """What the estimate could not see, for the operator: a verdict read from the voltage
    alone (PX4 SITL, a vehicle without a current sensor) is wider and must say so."""
    gaps = []
    if e.current_mode == VOLTAGE_ONLY:
        gaps.append("no current")
    if e.mode == PACK_VOLTAGE_ONLY:
        gaps.append("the pack voltage only (no cell voltages: the weakest cell is not known)")
    if not gaps:
        return ""
    what = "voltage only" if e.current_mode == VOLTAGE_ONLY else "pack voltage only"
    return (f"{what}: the vehicle reports {' and '.join(gaps)}, so the SOC "
            f"({100 * e.soc:.0f} % +-{300 * e.soc_sigma:.0f} at 3 sigma) is read from the voltage")


@dataclass(frozen=True)
class Discharge:
    energy_j: float
    time_s: float
    ended_by: str  # "voltage floor, cell k" | "SOC floor, cell k" | "power limit" | "empty"


@dataclass(frozen=True)
class UsableEnergy:
    """Usable energy at `power_w`: the estimate and its lower bound (SOC - 3 sigma)."""

    power_w: float
    energy_j: float
    lower_j: float
    soc_capacity_j: float  # SOC x capacity x nominal voltage: what "SOC x capacity" would say
    time_s: float
    lower_time_s: float
    ended_by: str
    lower_ended_by: str
    source: str
    basis: str = ""  # CellStates.basis: what the telemetry lacked

    @property
    def energy_wh(self) -> float:
        return self.energy_j / 3600.0

    @property
    def lower_wh(self) -> float:
        return self.lower_j / 3600.0

    def as_dict(self) -> dict[str, Any]:
        return {"power_w": self.power_w, "usable_wh": self.energy_wh, "usable_lower_wh": self.lower_wh,
                "soc_capacity_wh": self.soc_capacity_j / 3600.0, "usable_time_s": self.time_s,
                "usable_lower_time_s": self.lower_time_s, "ended_by": self.ended_by,
                "lower_ended_by": self.lower_ended_by, "source": self.source, "basis": self.basis}


def discharge_energy(spec: PackSpec, cells: CellStates, power_w: float, soc_offset_sigmas: float = 0.0,
                     step_s: float = STEP_S) -> Discharge:
    """Energy delivered drawing `power_w` from the cells' state until the first cell reaches
    its voltage floor (or SOC floor), with every SOC moved by `soc_offset_sigmas` x sigma."""
    if not (math.isfinite(power_w) and power_w > 0.0):
        raise BatteryInputError(f"power must be a finite power > 0 W, got {power_w!r}")
    model: CellModel = spec.cell_model(cells.capacity_factor, cells.resistance_factor)
    z = np.clip(cells.soc + soc_offset_sigmas * cells.sigma, 0.0, 1.0)
    state = CellState(cells.v_c1.copy(), cells.v_c2.copy(), z)
    v_min = np.asarray(spec.v_min_v, float)
    q_min = float(model.capacity_ah.min())
    bias = 0.0 if cells.ocv_bias_v is None else cells.ocv_bias_v
    energy = t = 0.0
    prev: tuple[float, float] | None = None  # (voltage margin, step length) of the last step
    while t < MAX_TIME_S:
        ecm = model.ecm_at(state.z)
        emf = model.ocv.voltage(state.z) + bias - state.v_c1 - state.v_c2
        sol = current_for_power(emf, ecm.r0, power_w)
        if sol.power_limited:
            return Discharge(energy, t, "power limit")
        margins = emf - ecm.r0 * sol.current_a - v_min
        margin = float(margins.min())
        if margin < 0.0:
            k = int(margins.argmin())
            if prev is None:
                return Discharge(0.0, 0.0, f"voltage floor, cell {k}")
            # back to where, within the last step, the weakest cell crossed its floor
            m0, dt = prev
            back = dt * (-margin) / (m0 - margin)
            return Discharge(energy - power_w * back, t - back, f"voltage floor, cell {k}")
        # a step moves the SOC by at most SOC_STEP (the ECM's parameters are held over it)
        dt = min(step_s, SOC_STEP * 3600.0 * q_min / (model.eta * max(sol.current_a, 1e-6)))
        nxt = model.step(state, sol.current_a, dt, ecm)
        below = nxt.z < spec.z_min
        if below.any():
            # the part of the step until the first cell reaches z_min (SOC is linear in time)
            dz = np.maximum(state.z - nxt.z, 1e-12)
            frac = float(np.clip(np.min(np.where(below, (state.z - spec.z_min) / dz, 1.0)), 0.0, 1.0))
            return Discharge(energy + power_w * dt * frac, t + dt * frac,
                             f"SOC floor, cell {int(np.flatnonzero(below)[0])}")
        prev = (margin, dt)
        energy += power_w * dt
        t += dt
        state = nxt
    return Discharge(energy, t, "time bound")


def usable_lower_j(spec: PackSpec, cells: CellStates, power_w: float) -> float:
    """The usable energy's lower bound at `power_w` (J): what the point of no return and the
    reserve fixed at take-off are priced with, once a second in flight."""
    return discharge_energy(spec, cells, power_w, -SIGMAS).energy_j


def usable_energy(spec: PackSpec, cells: CellStates, power_w: float, sigmas: float = SIGMAS,
                  step_s: float = STEP_S) -> UsableEnergy:
    """Usable energy at `power_w` now, and its lower bound at SOC - `sigmas` x sigma."""
    mean = discharge_energy(spec, cells, power_w, 0.0, step_s)
    low = discharge_energy(spec, cells, power_w, -sigmas, step_s)
    weakest = int(np.argmin(cells.soc))
    cap_ah = spec.group_capacity_ah * float(cells.capacity_factor[weakest])
    soc_cap = float(cells.soc[weakest]) * cap_ah * spec.nominal_voltage_v * 3600.0
    return UsableEnergy(float(power_w), mean.energy_j, low.energy_j, soc_cap, mean.time_s, low.time_s,
                        mean.ended_by, low.ended_by, cells.source, cells.basis)
