"""The 2-RC equivalent-circuit cell (paper equation 21), vectorised over many cells.

v_t = OCV(z) - R0 i - v_c1 - v_c2, current positive while discharging. R0, R1, C1, R2, C2
come from a table at 10 % SOC steps, linearly interpolated (the paper's TBLI) and held
constant beyond the table's ends. The state update is the exact zero-order-hold solution
for a current held constant over dt (parameters frozen at the step's start SOC):
    v_c <- e^(-dt/tau) v_c + R (1 - e^(-dt/tau)) i,   z <- z - eta dt i / (3600 Q).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from battery.errors import BatteryInputError
from battery.ocv import OcvCurve
from battery.validate import (
    data_file,
    finite,
    increasing,
    non_negative,
    positive,
    read_toml,
    series,
    strict_section,
)

ECM_FIELDS = ("r0_ohm", "r1_ohm", "c1_f", "r2_ohm", "c2_f")


@dataclass(frozen=True)
class CellParameters:
    """A published cell parameter set (for its own reference capacity)."""

    name: str
    capacity_ah: float
    coulombic_efficiency: float
    ocv: OcvCurve
    ecm_soc: np.ndarray
    ecm: np.ndarray  # (5, m): R0, R1, C1, R2, C2 at ecm_soc
    chemistry: str = ""
    source_path: Path | None = field(default=None, compare=False)
    # how well the OCV curve is known (1-sigma, V): a published table for a cell of the
    # same type, or a table measured on this very cell (`eepp battery fit`). None: the
    # filter's default (battery.ekf.EkfNoise.ocv_sigma_v).
    ocv_sigma_v: float | None = None
    ocv_drift_per_sqrt_soc_v: float | None = None  # how far its error may change per sqrt(dz)
    ocv_rw_v_per_sqrt_s: float | None = None  # ... and per sqrt(s) (slow voltage the ECM misses)
    fit: dict | None = field(default=None, compare=False)  # provenance of a fitted set


def load_cell_parameters(name_or_path: str | Path) -> CellParameters:
    """Read a cell set from battery/data/cells/<name>.toml or a TOML path (strict keys)."""
    path = data_file("cells", name_or_path)
    try:
        return _cell_from_doc(read_toml(path), path)
    except BatteryInputError as exc:
        if str(path) in str(exc):
            raise
        raise BatteryInputError(f"{path}: {exc}") from None


def _cell_from_doc(doc: dict, path: Path) -> CellParameters:
    where = str(path)
    strict_section(where, doc, ("name", "capacity_ah", "ocv", "ecm"),
                   ("chemistry", "coulombic_efficiency", "fit"))
    ocv_doc = strict_section(f"{where} [ocv]", doc["ocv"], ("soc", "voltage_v"),
                             ("interpolation", "sigma_v", "drift_per_sqrt_soc_v",
                              "rw_v_per_sqrt_s"))
    interpolation = ocv_doc.get("interpolation", "pchip")
    ocv_sigma = None if "sigma_v" not in ocv_doc else positive("ocv.sigma_v", ocv_doc["sigma_v"])
    drift = ocv_doc.get("drift_per_sqrt_soc_v")
    drift = None if drift is None else non_negative("ocv.drift_per_sqrt_soc_v", drift)
    rw = ocv_doc.get("rw_v_per_sqrt_s")
    rw = None if rw is None else non_negative("ocv.rw_v_per_sqrt_s", rw)
    fit = doc.get("fit")
    if fit is not None and not isinstance(fit, dict):
        raise BatteryInputError(f"{where}: [fit] must be a table, got {fit!r}")
    ecm_doc = strict_section(f"{where} [ecm]", doc["ecm"], ("soc",) + ECM_FIELDS)
    ecm_soc = increasing("ecm.soc", series("ecm.soc", ecm_doc["soc"], min_len=2))
    rows = []
    for name in ECM_FIELDS:
        row = series(f"ecm.{name}", ecm_doc[name], min_len=2)
        if row.size != ecm_soc.size:
            raise BatteryInputError(
                f"{where}: ecm.{name} has {row.size} values but ecm.soc has {ecm_soc.size}"
            )
        bad = np.flatnonzero(row <= 0.0)
        if bad.size:
            raise BatteryInputError(f"{where}: ecm.{name}[{bad[0]}] must be > 0, got {row[bad[0]]!r}")
        rows.append(row)
    eta = finite("coulombic_efficiency", doc.get("coulombic_efficiency", 1.0))
    if not 0.0 < eta <= 1.0:
        raise BatteryInputError(f"{where}: coulombic_efficiency must be in (0, 1], got {eta!r}")
    return CellParameters(
        name=str(doc["name"]),
        capacity_ah=positive("capacity_ah", doc["capacity_ah"]),
        coulombic_efficiency=eta,
        ocv=OcvCurve(ocv_doc["soc"], ocv_doc["voltage_v"], str(interpolation)),
        ecm_soc=ecm_soc,
        ecm=np.vstack(rows),
        chemistry=str(doc.get("chemistry", "")),
        source_path=path,
        ocv_sigma_v=ocv_sigma,
        ocv_drift_per_sqrt_soc_v=drift,
        ocv_rw_v_per_sqrt_s=rw,
        fit=fit,
    )


@dataclass
class CellState:
    """State of N cells: RC branch voltages and SOC, each shape (N,)."""

    v_c1: np.ndarray
    v_c2: np.ndarray
    z: np.ndarray

    def copy(self) -> CellState:
        return CellState(self.v_c1.copy(), self.v_c2.copy(), self.z.copy())


@dataclass(frozen=True)
class EcmValues:
    """ECM parameters of N cells at their SOC, plus dR0/dz for the EKF Jacobian."""

    r0: np.ndarray
    r1: np.ndarray
    c1: np.ndarray
    r2: np.ndarray
    c2: np.ndarray
    dr0_dz: np.ndarray


class CellModel:
    """N cells sharing one parameter set, each with its own capacity and resistance factor.

    The capacity is the charge the cell holds, nothing else: R and C are the table's, as
    given, times the resistance factor (resistances x f, capacitances / f: the time
    constants are kept). A table published for another size of cell is scaled explicitly
    with `ecm_capacity_ah`, the capacity of the cell the ECM should describe: resistances
    x (Q_ref / ecm_capacity_ah), capacitances x (ecm_capacity_ah / Q_ref), i.e. the same
    voltage response at the same C-rate (default: the table's own Q_ref, no scaling).
    """

    def __init__(
        self,
        params: CellParameters,
        capacity_ah: np.ndarray | float,
        resistance_factor: np.ndarray | float = 1.0,
        ecm_capacity_ah: np.ndarray | float | None = None,
    ) -> None:
        cap = np.atleast_1d(np.asarray(capacity_ah, dtype=float))
        rf = np.broadcast_to(np.asarray(resistance_factor, dtype=float), cap.shape).copy()
        ecm_q = np.broadcast_to(np.asarray(
            params.capacity_ah if ecm_capacity_ah is None else ecm_capacity_ah, dtype=float),
            cap.shape).copy()
        for i, q in enumerate(cap):
            positive(f"capacity_ah[{i}]", q)
        for i, f in enumerate(rf):
            positive(f"resistance_factor[{i}]", f)
        for i, q in enumerate(ecm_q):
            positive(f"ecm_capacity_ah[{i}]", q)
        self.ecm_capacity_ah = ecm_q
        self.params = params
        self.ocv = params.ocv
        self.n = cap.size
        self.capacity_ah = cap
        self.resistance_factor = rf
        self.eta = params.coulombic_efficiency
        self._grid = params.ecm_soc
        ratio = ecm_q / params.capacity_ah  # (N,)
        r_scale = (rf / ratio)[:, None]
        c_scale = (ratio / rf)[:, None]  # a resistance factor keeps the time constants
        # per-cell tables (N, m): resistances and capacitances already scaled
        self._tables = np.stack(
            [
                params.ecm[0] * r_scale,
                params.ecm[1] * r_scale,
                params.ecm[2] * c_scale,
                params.ecm[3] * r_scale,
                params.ecm[4] * c_scale,
            ]
        )
        # per interval of every cell (flattened, N x (m-1) rows): the values at its start
        # and the slope per unit SOC, so one lookup serves all five parameters
        lo = self._tables[:, :, :-1]
        slope = np.diff(self._tables, axis=2) / np.diff(self._grid)
        self._lo = lo.transpose(1, 2, 0).reshape(-1, 5)
        self._slope = slope.transpose(1, 2, 0).reshape(-1, 5)
        self._row_base = np.arange(self.n) * (self._grid.size - 1)

    def ecm_at(self, z: np.ndarray) -> EcmValues:
        """Table-based linear interpolation (TBLI), held constant outside the table."""
        grid = self._grid
        zc = np.minimum(np.maximum(z, grid[0]), grid[-1])
        k = np.minimum(grid.searchsorted(zc, side="right") - 1, grid.size - 2)
        idx = self._row_base + k
        slope = self._slope[idx]
        vals = self._lo[idx] + slope * (zc - grid[k])[:, None]
        dr0 = slope[:, 0] * (zc == z)  # held constant outside the table: no slope there
        return EcmValues(vals[:, 0], vals[:, 1], vals[:, 2], vals[:, 3], vals[:, 4], dr0)

    def subset(self, index: np.ndarray | slice) -> CellModel:
        """The same model for some of its cells."""
        return CellModel(self.params, self.capacity_ah[index], self.resistance_factor[index],
                         self.ecm_capacity_ah[index])

    def rest_state(self, soc: np.ndarray | float) -> CellState:
        z = np.broadcast_to(np.asarray(soc, dtype=float), (self.n,)).copy()
        return CellState(np.zeros(self.n), np.zeros(self.n), z)

    def emf(self, state: CellState) -> np.ndarray:
        """OCV(z) - v_c1 - v_c2: the terminal voltage at zero current."""
        return self.ocv.voltage(state.z) - state.v_c1 - state.v_c2

    def terminal_voltage(self, state: CellState, current_a: np.ndarray | float) -> np.ndarray:
        return self.emf(state) - self.ecm_at(state.z).r0 * current_a

    def step(self, state: CellState, current_a: np.ndarray | float, dt_s: float,
             ecm: EcmValues | None = None) -> CellState:
        """Exact ZOH update over dt with the current held constant.

        `ecm` may pass the parameters at state.z when the caller already has them.
        """
        if not dt_s >= 0.0:
            raise BatteryInputError(f"dt_s must be >= 0, got {dt_s!r}")
        p = ecm if ecm is not None else self.ecm_at(state.z)
        a1 = np.exp(-dt_s / (p.r1 * p.c1))
        a2 = np.exp(-dt_s / (p.r2 * p.c2))
        return CellState(
            a1 * state.v_c1 + p.r1 * (1.0 - a1) * current_a,
            a2 * state.v_c2 + p.r2 * (1.0 - a2) * current_a,
            state.z - self.eta * dt_s * current_a / (3600.0 * self.capacity_ah),
        )


@dataclass(frozen=True)
class PowerSolution:
    """The current that draws a power from cells in series carrying the same current."""

    current_a: float
    power_limited: bool  # True: the power asked for is more than the cells can give
    max_power_w: float  # the most these cells can give right now (at current_a_max)
    current_a_max: float  # the current of maximum power, E / (2 R0)


def current_for_power(emf_v: np.ndarray, r0_ohm: np.ndarray, power_w: float) -> PowerSolution:
    """Solve sum(R0) i^2 - sum(E) i + P = 0 for the smaller root (cells share one current).

    A negative power (charging) takes the root of the same quadratic that is negative.
    When P exceeds E^2 / (4 R0) (discriminant < 0) no current delivers it: return the
    maximum-power current and flag it.
    """
    e = float(np.sum(emf_v))
    r = float(np.sum(r0_ohm))
    if e <= 0.0:  # flat cells: nothing to give
        return PowerSolution(0.0, power_w > 0.0, 0.0, 0.0)
    p_max = e * e / (4.0 * r)
    i_pmax = e / (2.0 * r)
    disc = e * e - 4.0 * r * power_w
    if disc < 0.0:
        return PowerSolution(i_pmax, True, p_max, i_pmax)
    # numerically stable form of (e - sqrt(disc)) / (2 r)
    i = 2.0 * power_w / (e + np.sqrt(disc))
    return PowerSolution(float(i), False, p_max, i_pmax)
