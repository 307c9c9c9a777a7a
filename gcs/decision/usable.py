"""Usable energy: what the pack can still deliver at a given power before its weakest cell
reaches the voltage floor, not SOC x capacity.

From each cell's estimated state (SOC, its sigma, RC voltages, resistance factor, capacity:
the EKF's, `battery.estimator.PackEstimator.filter`) a constant-power discharge of the cells'
equivalent circuit (`battery.cell.CellModel`, the same model as the plant and the filter) is
integrated until a cell's terminal voltage falls below its `v_min_v`, a cell's SOC reaches
the pack's `z_min`, or the pack cannot give the power any more. Cells in series carry one
current, so the weakest series group ends the discharge for the whole pack. The lower bound
starts every cell at SOC - 3 sigma (the filter's own doubt); for a worn cell, which the table does
not describe (found unlike its siblings, `PackEstimator.unlike_siblings`, or its resistance
read outside its prior's 3 sigma) it is also the filter's whole doubt about that cell at 3 sigma (SOC, capacity,
resistance, OCV bias and their correlations, propagated to the energy: `whole_doubt_lower_j`).

With only a `PackEstimate` (no filter at hand: a recording, a plan before flight) the RC
voltages are taken as zero (a rested pack) and the resistances as the table's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from battery.ekf import CellEkf, CellLookup
from battery.ekf_kernel import POWER_LIMIT, SOC_FLOOR, VOLTAGE_FLOOR, discharge
from battery.errors import BatteryInputError
from battery.estimator import PACK_VOLTAGE_ONLY, VOLTAGE_ONLY, PackEstimate, PackEstimator
from battery.ocv_bank import OcvBank
from battery.pack import PackSpec
from battery.validate import positive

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
    # per cell, the filter's covariance of (SOC, capacity factor, resistance factor, OCV bias)
    # where its whole doubt counts in the lower bound (cells found unlike their siblings), else None
    doubt: tuple[np.ndarray | None, ...] = ()

    @classmethod
    def from_estimator(cls, est: PackEstimator) -> CellStates:
        """The EKF's state now (per cell; with pack voltage only, the average cell Ns times)."""
        f = est.filter
        if f is None:
            raise BatteryInputError("no battery sample yet: usable energy is not available")
        ns = est.spec.ns
        e = est.estimate
        assert e is not None  # published with the filter's first sample
        # CellEkf (and a bank of them, by its likeliest curve) estimates each cell's
        # capacity; VoltageOnlyEkf keeps its model's
        cap = f.capacity_ah if isinstance(f, CellEkf | OcvBank) else f.model.capacity_ah
        cap_factor = _per_cell(cap, ns) / est.spec.group_capacity_ah
        names = f.state_names if isinstance(f, CellEkf | OcvBank) else ()
        bias = _per_cell(f.x[:, names.index("ocv_bias")], ns) if "ocv_bias" in names else None
        # the estimate's SOC and sigma (in pack-voltage-only mode they include the spread)
        return cls(np.asarray(e.cell_soc, float), np.asarray(e.cell_sigma, float),
                   _per_cell(f.v_c1, ns), _per_cell(f.v_c2, ns), _per_cell(f.resistance_factor, ns),
                   cap_factor, "filter", bias, telemetry_basis(e), _worn_cells_doubt(est, cap_factor))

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


# the parameters whose doubt counts for a worn cell, in CellStates' terms, and the filter's
# states they come from
DOUBTED = ("soc", "capacity_factor", "resistance_factor", "ocv_bias_v")
_FILTER_STATES = ("z", "capacity", "resistance", "ocv_bias")


def _worn_cells_doubt(est: PackEstimator, cap_factor: np.ndarray) -> tuple[np.ndarray | None, ...]:
    """Per cell, the covariance of DOUBTED for the worn cells (None for the others): those
    the filter found unlike their siblings, or whose resistance it reads outside 3 sigma of
    its prior for a cell as the table (1 +- 3 x EkfNoise.initial_resistance_sigma; flown,
    a cell with twice its resistance read 1.7-1.8 from its first seconds in the air without
    being found unlike). Why only those: a cell within its prior is the table's cell, whose
    capacity the pack file states; a worn one has more resistance and less capacity than
    the table, and its capacity is then barely observable in a flight (the filter's capacity
    sigma stays at 16-19 % of its 20 % prior for minutes), so the SOC's sigma alone says
    nothing about its energy: flown, a cell with 0.66 of its capacity and twice its
    resistance had 0.46 Wh less than that bound said (bench/decision_flown.py)."""
    f = est.filter
    if not isinstance(f, CellEkf | OcvBank) or not all(n in f.state_names for n in _FILTER_STATES):
        return ()
    worn = est.unlike_siblings | (np.abs(f.resistance_factor - 1.0) > SIGMAS * est.noise.initial_resistance_sigma)
    if not worn.any():
        return ()
    idx = [f.state_names.index(n) for n in _FILTER_STATES]
    kappa = f.x[:, f.state_names.index("capacity")]
    out: list[np.ndarray | None] = []
    for k in range(len(worn)):
        if not worn[k]:
            out.append(None)
            continue
        # capacity factor = Q / (1 + kappa) / Q_group: d/d kappa = -factor / (1 + kappa)
        jac = np.diag([1.0, -float(cap_factor[k]) / (1.0 + float(kappa[k])), 1.0, 1.0])
        out.append(jac @ f.p[k][np.ix_(idx, idx)] @ jac.T)
    return tuple(out)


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
    its voltage floor (or SOC floor), with every SOC moved by `soc_offset_sigmas` x sigma.

    The loop is compiled (battery.ekf_kernel.discharge, on the filter's table of the
    spec's cells): it runs once a second in flight and once per recorded second in a
    replay, and as numpy calls on a few cells it took 3-6 ms (docs/decision.md)."""
    if not (math.isfinite(power_w) and power_w > 0.0):
        raise BatteryInputError(f"power must be a finite power > 0 W, got {power_w!r}")
    table, edges, origin, v_min = _spec_tables(spec)
    ns = spec.ns
    capacity = _positive("capacity_ah", spec.group_capacity_ah * _per_cell(cells.capacity_factor, ns))
    # spec.resistance_scale is in the table already
    resistance = _positive("resistance_factor", _per_cell(cells.resistance_factor, ns))
    bias = _per_cell(0.0 if cells.ocv_bias_v is None else cells.ocv_bias_v, ns)
    energy, t, end, k = discharge(
        table, edges, origin, _per_cell(cells.soc, ns), _per_cell(cells.sigma, ns),
        float(soc_offset_sigmas), _per_cell(cells.v_c1, ns), _per_cell(cells.v_c2, ns), capacity,
        resistance, bias, v_min, float(spec.cell.coulombic_efficiency), float(spec.z_min),
        float(power_w), float(step_s), SOC_STEP, MAX_TIME_S)
    if end == VOLTAGE_FLOOR:
        return Discharge(energy, t, f"voltage floor, cell {k}")
    if end == SOC_FLOOR:
        return Discharge(energy, t, f"SOC floor, cell {k}")
    return Discharge(energy, t, "power limit" if end == POWER_LIMIT else "time bound")


# the compiled discharge's tables, per PackSpec (unhashable: its cell holds arrays), by
# identity; the entry keeps its spec so that its id is not reused while it is here
_TABLES: dict[int, tuple[PackSpec, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]] = {}
_TABLES_KEPT = 16  # a process flies or replays a few packs


def _spec_tables(spec: PackSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The CellLookup table (table, edges, origin) of the spec's cells at capacity and
    resistance factor 1, and the cells' voltage floors."""
    hit = _TABLES.get(id(spec))
    if hit is not None and hit[0] is spec:
        return hit[1]
    lookup = CellLookup(spec.cell_model())
    tables = (*lookup.arrays, _per_cell(spec.v_min_v, spec.ns))
    if len(_TABLES) >= _TABLES_KEPT:  # (all at once: safe beside a call in another thread)
        _TABLES.clear()
    _TABLES[id(spec)] = (spec, tables)
    return tables


def _per_cell(a: Any, ns: int) -> np.ndarray:
    """One float64 per cell, a new contiguous array (one value given: every cell's, as a
    pack-voltage filter's average cell), what the compiled discharge takes."""
    out = np.empty(ns)
    out[:] = a
    return out


def _positive(name: str, a: np.ndarray) -> np.ndarray:
    """The factors, each > 0 and finite (as CellModel checks them)."""
    if not (a.min() > 0.0 and a.max() < math.inf):  # (NaN fails both)
        for i, v in enumerate(a):
            positive(f"{name}[{i}]", v)
    return a


# the parameters moved towards less energy by one sigma to take the energy's slope
_HARMFUL_SIGN = {"soc": -1.0, "capacity_factor": -1.0, "resistance_factor": 1.0, "ocv_bias_v": -1.0}


def whole_doubt_lower_j(spec: PackSpec, cells: CellStates, power_w: float, mean_j: float,
                        sigmas: float = SIGMAS, step_s: float = STEP_S) -> float:
    """Mean - `sigmas` x the energy's sigma, with the doubt of the cells in `cells.doubt`
    propagated to the energy: its slope along each parameter (a secant over one sigma
    towards less energy, so a cell that would end the discharge only when worse than
    estimated counts too) and their covariance, energy sigma^2 = g' C g. Inf without doubt."""
    var = 0.0
    for k, cov in enumerate(cells.doubt):
        if cov is None:
            continue
        slope = np.zeros(len(DOUBTED))
        for j, name in enumerate(DOUBTED):
            h = math.sqrt(max(float(cov[j, j]), 0.0))
            if h <= 0.0:
                continue
            if name == "ocv_bias_v" and cells.ocv_bias_v is None:
                continue
            values = np.array(getattr(cells, name), float, copy=True)
            values[k] += _HARMFUL_SIGN[name] * h
            changed: dict[str, Any] = {name: values}
            moved = replace(cells, **changed)
            slope[j] = _HARMFUL_SIGN[name] * (discharge_energy(spec, moved, power_w, 0.0, step_s).energy_j - mean_j) / h
        var += float(slope @ cov @ slope)
    if var <= 0.0:
        return math.inf
    return max(mean_j - sigmas * math.sqrt(var), 0.0)


def lower_bound_j(spec: PackSpec, cells: CellStates, power_w: float, sigmas: float = SIGMAS,
                  step_s: float = STEP_S, mean_j: float | None = None) -> Discharge:
    """The usable energy's lower bound: every cell at SOC - `sigmas` x sigma, or, lower, the
    worn cells' whole doubt (`whole_doubt_lower_j`)."""
    low = discharge_energy(spec, cells, power_w, -sigmas, step_s)
    if not any(c is not None for c in cells.doubt):
        return low
    if mean_j is None:
        mean_j = discharge_energy(spec, cells, power_w, 0.0, step_s).energy_j
    whole = whole_doubt_lower_j(spec, cells, power_w, mean_j, sigmas, step_s)
    if whole < low.energy_j:  # the time at that energy, at the constant power
        return Discharge(whole, whole / power_w, f"{low.ended_by} (worn cell's whole doubt)")
    return low


def usable_lower_j(spec: PackSpec, cells: CellStates, power_w: float) -> float:
    """The usable energy's lower bound at `power_w` (J): what the point of no return and the
    reserve fixed at take-off are priced with, once a second in flight."""
    return lower_bound_j(spec, cells, power_w).energy_j


def usable_energy(spec: PackSpec, cells: CellStates, power_w: float, sigmas: float = SIGMAS,
                  step_s: float = STEP_S) -> UsableEnergy:
    """Usable energy at `power_w` now, and its lower bound at SOC - `sigmas` x sigma."""
    mean = discharge_energy(spec, cells, power_w, 0.0, step_s)
    low = lower_bound_j(spec, cells, power_w, sigmas, step_s, mean.energy_j)
    weakest = int(np.argmin(cells.soc))
    cap_ah = spec.group_capacity_ah * float(cells.capacity_factor[weakest])
    soc_cap = float(cells.soc[weakest]) * cap_ah * spec.nominal_voltage_v * 3600.0
    return UsableEnergy(float(power_w), mean.energy_j, low.energy_j, soc_cap, mean.time_s, low.time_s,
                        mean.ended_by, low.ended_by, cells.source, cells.basis)
