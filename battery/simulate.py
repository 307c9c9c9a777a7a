"""Run the pack model over a power trace: the truth for benchmarks and "SOC left" of a route."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from battery.cell import current_for_power
from battery.errors import BatteryInputError
from battery.pack import Pack, PackSpec
from battery.validate import increasing, series

# what a trace's times and powers may be given as: the planner's power traces are arrays
Samples = Sequence[float] | np.ndarray


@dataclass(frozen=True)
class PackTrace:
    """Row k: the state at t_s[k] and the current that starts flowing at t_s[k].

    The power of row k is held until t_s[k+1]; the voltages are the terminal voltages at
    t_s[k] with that current (so power_w = pack_voltage_v x current_a row by row).
    """

    t_s: np.ndarray
    power_w: np.ndarray  # delivered (less than asked where power_limited)
    current_a: np.ndarray
    pack_voltage_v: np.ndarray
    cell_voltages_v: np.ndarray  # (K, ns)
    cell_soc: np.ndarray  # (K, ns)
    charge_drawn_c: np.ndarray  # up to t_s[k]
    energy_drawn_j: np.ndarray
    power_limited: np.ndarray  # (K,) bool

    @property
    def soc(self) -> np.ndarray:
        """Pack SOC (the weakest cell) per row."""
        return self.cell_soc.min(axis=1)

    @property
    def final_soc(self) -> float:
        return float(self.soc[-1])

    @property
    def any_power_limited(self) -> bool:
        return bool(self.power_limited.any())


def check_trace(t_s: Samples, power_w: Samples) -> tuple[np.ndarray, np.ndarray]:
    t = increasing("t_s", series("t_s", t_s, min_len=1))
    p = series("power_w", power_w, min_len=1)
    if p.size != t.size:
        raise BatteryInputError(f"power_w has {p.size} values but t_s has {t.size}")
    return t, p


def simulate_power_trace(
    spec: PackSpec,
    t_s: Samples,
    power_w: Samples,
    *,
    seed: int | None = 0,
    initial_soc: float = 1.0,
    pack: Pack | None = None,
) -> PackTrace:
    """Draw power_w[k] from t_s[k] to t_s[k+1] (the last one for zero time).

    `pack` lets a caller use a prepared (e.g. weakened) pack; otherwise a new seeded one.
    """
    t, p = check_trace(t_s, power_w)
    pack = pack or Pack(spec, seed=seed, initial_soc=initial_soc)
    k_rows = t.size
    out_i = np.empty(k_rows)
    out_p = np.empty(k_rows)
    out_cells = np.empty((k_rows, spec.ns))
    out_soc = np.empty((k_rows, spec.ns))
    out_q = np.empty(k_rows)
    out_e = np.empty(k_rows)
    limited = np.zeros(k_rows, dtype=bool)
    model = pack.model
    charge = energy = 0.0
    dts = np.diff(t, append=t[-1])
    for k in range(k_rows):
        state = pack.state
        ecm = model.ecm_at(state.z)
        emf = model.ocv.voltage(state.z) - state.v_c1 - state.v_c2
        sol = current_for_power(emf, ecm.r0, p[k])
        i = sol.current_a
        cells = emf - ecm.r0 * i
        out_i[k] = i
        out_cells[k] = cells
        out_soc[k] = pack.state.z
        out_p[k] = float(cells.sum()) * i
        out_q[k] = charge
        out_e[k] = energy
        limited[k] = sol.power_limited
        pack.state = model.step(state, i, dts[k], ecm)
        charge += i * dts[k]
        energy += out_p[k] * dts[k]
    pack.t_s += float(t[-1] - t[0])
    pack.charge_drawn_c += charge
    pack.energy_drawn_j += energy
    return PackTrace(t, out_p, out_i, out_cells.sum(axis=1), out_cells, out_soc, out_q, out_e,
                     limited)
