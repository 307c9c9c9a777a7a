"""gcs.decision.usable.discharge_energy's loop as numpy calls on the cells' arrays: its code
before it was compiled (battery.ekf_kernel.discharge), kept as the reference the compiled one
is checked against (tests/decision/test_discharge_compiled.py) and timed beside
(bench/decision.py --discharge)."""

from __future__ import annotations

import numpy as np

from battery.cell import CellModel, CellState, current_for_power
from battery.pack import PackSpec
from gcs.decision.usable import MAX_TIME_S, SOC_STEP, STEP_S, CellStates, Discharge


def reference_discharge(spec: PackSpec, cells: CellStates, power_w: float,
                        soc_offset_sigmas: float = 0.0, step_s: float = STEP_S) -> Discharge:
    """The energy drawing `power_w` to the first floor, as discharge_energy (see there)."""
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
            m0, dt = prev
            back = dt * (-margin) / (m0 - margin)
            return Discharge(energy - power_w * back, t - back, f"voltage floor, cell {k}")
        dt = min(step_s, SOC_STEP * 3600.0 * q_min / (model.eta * max(sol.current_a, 1e-6)))
        nxt = model.step(state, sol.current_a, dt, ecm)
        below = nxt.z < spec.z_min
        if below.any():
            dz = np.maximum(state.z - nxt.z, 1e-12)
            frac = float(np.clip(np.min(np.where(below, (state.z - spec.z_min) / dz, 1.0)), 0.0, 1.0))
            return Discharge(energy + power_w * dt * frac, t + dt * frac,
                             f"SOC floor, cell {int(np.flatnonzero(below)[0])}")
        prev = (margin, dt)
        energy += power_w * dt
        t += dt
        state = nxt
    return Discharge(energy, t, "time bound")
