"""State of power: discharge current and power limits (paper equations 28-34, METHOD.md §5).

Per cell, the discharge current is limited by
  - the C-rate:  i = C_rate Q                                              (equation 28)
  - the SOC:     i = (z - 3 sigma - z_min) C_rate Q                         (equation 29, "paper")
                 or the current that reaches z_min + 3 sigma within dT       ("horizon")
  - the voltage over a horizon dT (equation 30 is garbled; the standard form):
      i = (OCV(z) + b - v_min - v_c1 e1 - v_c2 e2) / (R0 + R1 (1 - e1) + R2 (1 - e2)),
      e_k = exp(-dT / tau_k), b the filter's OCV bias (0 for the paper's filter)
and the pack current by its weakest cell. The pack power is
  min(Ns x min_k(v_max_k C_rate Q)  (equation 33),  sum_k i_pack v_t,k(i_pack)),
with v_t,k the cell's terminal voltage predicted at the end of the horizon. A "cell" is a
series position (Np cells in parallel), so the paper's factor Np is already in Q.

The voltage limit must use the filter's own voltage model: OCV + bias with the resistance
factor it estimated. The two come together: on a real cell (PyBaMM's SPMe) the filter
explains the slow diffusion polarisation by a negative OCV bias (-0.04 to -0.13 V after
5-15 min of flight) and the smaller step response to the flight's current changes by a
resistance factor of 0.6-0.8. The factor without the bias put the SOP 60-110 % above what
the cell delivers for 10 s (tests/battery/test_sop_pybamm.py, docs/battery.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

from battery.cell import CellModel, CellParameters
from battery.ekf_kernel import binding_limits, cell_limits, pack_limits
from battery.errors import BatteryInputError
from battery.validate import fraction, increasing, positive, series

SOC_LIMITS = ("paper", "horizon")
LIMIT_NAMES = ("c_rate", "soc", "voltage")
ECM = "ecm"
PULSE = "pulse"


@dataclass(frozen=True)
class PulseResistance:
    """The cell's measured discharge pulse resistance R = dV / I after `horizon_s` of a
    pulse from rest (HPPC), at several rates (C, of the cell file's capacity), each over
    SOC: the cell file's [fit.pulse_resistance] (written by `eepp battery fit`).

    The voltage drop a pulse at rate c gives is D(c) = R(c) c Q, the same for Np cells in
    parallel at the same C-rate; between the measured rates it is interpolated linearly
    (through D(0) = 0), beyond the highest one continued with the last segment's slope.
    The filter's resistance factor is not applied to it: on PyBaMM's cell that factor
    reads 0.6-0.8 in flight from the cell's nonlinearity, not from ageing (re-fit an aged
    pack)."""

    horizon_s: float
    rate_c: np.ndarray  # (k,), increasing
    soc: tuple[np.ndarray, ...]  # per rate: the SOCs of its pulses, increasing
    r_ohm: tuple[np.ndarray, ...]  # per rate: R at those SOCs
    capacity_ah: float  # the cell's capacity the rates are of

    @classmethod
    def from_cell(cls, cell: CellParameters) -> PulseResistance | None:
        """The cell's table, or None when its file has none (the SOP then uses the ECM)."""
        doc = (cell.fit or {}).get("pulse_resistance")
        if doc is None:
            return None
        where = f"{cell.source_path or cell.name}: [fit.pulse_resistance]"
        return cls.from_doc(doc, where, cell.capacity_ah)

    @classmethod
    def from_doc(cls, doc: Any, where: str, capacity_ah: float) -> PulseResistance:
        if not isinstance(doc, dict) or not {"horizon_s", "rate_c", "soc", "r_ohm"} <= set(doc):
            raise BatteryInputError(f"{where} needs horizon_s, rate_c, soc and r_ohm")
        rate = increasing(f"{where} rate_c", series(f"{where} rate_c", doc["rate_c"]))
        socs, rs = doc["soc"], doc["r_ohm"]
        if not (isinstance(socs, list) and isinstance(rs, list)
                and len(socs) == len(rs) == rate.size):
            raise BatteryInputError(f"{where}: soc and r_ohm need one list per rate "
                                    f"({rate.size} rates)")
        soc_rows, r_rows = [], []
        for k, (zs, rk) in enumerate(zip(socs, rs, strict=True)):
            z = increasing(f"{where} soc[{k}]", series(f"{where} soc[{k}]", zs))
            r = series(f"{where} r_ohm[{k}]", rk)
            if r.size != z.size:
                raise BatteryInputError(f"{where}: r_ohm[{k}] has {r.size} values, "
                                        f"soc[{k}] {z.size}")
            for j in range(z.size):
                fraction(f"{where} soc[{k}][{j}]", z[j])
                positive(f"{where} r_ohm[{k}][{j}]", r[j])
            soc_rows.append(z)
            r_rows.append(r)
        if rate[0] <= 0.0:
            raise BatteryInputError(f"{where}: rate_c must be > 0, got {rate[0]!r}")
        return cls(positive(f"{where} horizon_s", doc["horizon_s"]), rate, tuple(soc_rows),
                   tuple(r_rows), positive("capacity_ah", capacity_ah))

    def as_doc(self) -> dict[str, Any]:
        return {"horizon_s": self.horizon_s, "rate_c": self.rate_c.tolist(),
                "soc": [z.tolist() for z in self.soc], "r_ohm": [r.tolist() for r in self.r_ohm]}

    def drops_v(self, z: float) -> tuple[np.ndarray, np.ndarray]:
        """(rates in C, the 10 s voltage drops there in V) at SOC z, from (0, 0) on; the
        drops made non-decreasing (a noisy table must not let more current drop less)."""
        d = [float(np.interp(z, zk, rk)) * c * self.capacity_ah
             for c, zk, rk in zip(self.rate_c.tolist(), self.soc, self.r_ohm, strict=True)]
        return (np.concatenate(([0.0], self.rate_c)),
                np.maximum.accumulate(np.concatenate(([0.0], d))))


def _piecewise(x: float, xs: np.ndarray, ys: np.ndarray) -> float:
    """ys(x), linear between the points and continued with the end segments' slopes."""
    if x <= xs[-1] and x >= xs[0]:
        return float(np.interp(x, xs, ys))
    a, b = (0, 1) if x < xs[0] else (-2, -1)
    slope = (ys[b] - ys[a]) / (xs[b] - xs[a])
    return float(ys[b] + slope * (x - xs[b]))


@dataclass(frozen=True)
class SopResult:
    current_a: float  # pack discharge current limit
    power_w: float  # pack discharge power limit
    weakest_cell: int  # the cell that limits the current
    limit: str  # which limit binds that cell: c_rate, soc or voltage
    cell_current_a: np.ndarray  # each cell's own current limit
    cell_limit: tuple[str, ...]
    horizon_s: float
    resistance: str = ECM  # ecm | pulse: what the voltage limit's resistance came from


def discharge_limits(
    model: CellModel,
    z: np.ndarray,
    z_sigma: np.ndarray,
    v_c1: np.ndarray,
    v_c2: np.ndarray,
    *,
    c_rate: float,
    v_min_v: np.ndarray,
    v_max_v: np.ndarray,
    z_min: float = 0.0,
    horizon_s: float = 10.0,
    soc_limit: str = "paper",
    resistance_factor: np.ndarray | float = 1.0,
    ocv_bias_v: np.ndarray | float = 0.0,
    pulse: PulseResistance | None = None,
    current_a: np.ndarray | float = 0.0,
) -> SopResult:
    """SOP of cells in series given each cell's estimated state (arrays of shape (N,)).

    `resistance_factor` scales every resistance (time constants kept), e.g. the EKF's
    estimate of each cell's resistance relative to the table; `ocv_bias_v` is added to the
    table's OCV (the EKF's `ocv_bias` state), as the filter's voltage model adds it.
    With a `pulse` table for this horizon, the resistance of the step from the present
    `current_a` (per cell, A) to the limit's is the measured one (see `_pulse_limit`)."""
    _check_soc_limit(soc_limit)
    n = np.size(z)
    z, z_sigma, v_c1, v_c2 = (_per_cell(a, n) for a in (z, z_sigma, v_c1, v_c2))
    ecm = model.ecm_at(z)
    return discharge_limits_from_ecm(
        model.capacity_ah, model.eta, z, z_sigma, v_c1, v_c2,
        _per_cell(model.ocv.voltage(z) + ocv_bias_v, n), ecm.r0, ecm.r1, ecm.c1, ecm.r2,
        ecm.c2, c_rate=c_rate, v_min_v=v_min_v,
        v_max_v=v_max_v, z_min=z_min, horizon_s=horizon_s, soc_limit=soc_limit,
        resistance_factor=resistance_factor, pulse=pulse, current_a=current_a,
    )


def _check_soc_limit(soc_limit: str) -> None:
    if soc_limit not in SOC_LIMITS:
        raise BatteryInputError(f"soc_limit must be one of {SOC_LIMITS}, got {soc_limit!r}")


def discharge_limits_from_ecm(
    capacity_ah: np.ndarray,
    eta: float,
    z: np.ndarray,
    z_sigma: np.ndarray,
    v_c1: np.ndarray,
    v_c2: np.ndarray,
    ocv_v: np.ndarray,
    r0: np.ndarray,
    r1: np.ndarray,
    c1: np.ndarray,
    r2: np.ndarray,
    c2: np.ndarray,
    *,
    c_rate: float,
    v_min_v: np.ndarray,
    v_max_v: np.ndarray,
    z_min: float = 0.0,
    horizon_s: float = 10.0,
    soc_limit: str = "paper",
    resistance_factor: np.ndarray | float = 1.0,
    pulse: PulseResistance | None = None,
    current_a: np.ndarray | float = 0.0,
) -> SopResult:
    """`discharge_limits` for a caller that has the cells' OCV and ECM parameters at z
    already (the pack estimator's lookup table): capacity (Ah) and coulombic efficiency
    of the cells, then the state and the parameters, each a float64 array of shape (N,)
    (the compiled limits take nothing else). `ocv_v` is the OCV the filter believes: the
    table's plus its OCV bias (see the module's docstring)."""
    _check_soc_limit(soc_limit)
    n = z.size
    q = capacity_ah
    rf, v_min = _per_cell(resistance_factor, n), _per_cell(v_min_v, n)
    emf_h, r_h = np.empty(n), np.empty(n)
    limits = np.empty((3, n))  # the rows follow LIMIT_NAMES
    cell_limits(q, eta, z, z_sigma, v_c1, v_c2, ocv_v, r0, r1, c1, r2, c2, rf, v_min, c_rate,
                 z_min, horizon_s, soc_limit == "paper", emf_h, r_h, limits)
    use_pulse = pulse is not None and abs(pulse.horizon_s - horizon_s) < 1e-9
    if use_pulse:
        assert pulse is not None
        i_now = np.broadcast_to(np.asarray(current_a, dtype=float), (n,))
        v_now = emf_h - r_h * i_now  # the voltage at the horizon if i_now went on
        tables = [pulse.drops_v(float(zk)) for zk in z]
        for k, (c, d) in enumerate(tables):
            limits[2, k] = max(_pulse_limit(c, d, float(q[k]), float(v_now[k]), float(i_now[k]),
                                            float(v_min[k])), 0.0)
    which, cell_i, v_t = np.empty(n, dtype=np.int64), np.empty(n), np.empty(n)
    if use_pulse:  # the pack current first: the cells' drops at it are the pulse table's
        i_pack = float(cell_i[binding_limits(limits, which, cell_i)])
        v_t[:] = [vn - _piecewise(i_pack / qk, c, d) + _piecewise(i0 / qk, c, d)
                  for vn, i0, qk, (c, d) in zip(v_now.tolist(), i_now.tolist(), q.tolist(),
                                                tables, strict=True)]
    i_pack, power, weakest = pack_limits(limits, which, cell_i, emf_h, r_h,
                                         _per_cell(v_max_v, n), v_t, use_pulse)
    cell_limit = tuple(LIMIT_NAMES[k] for k in which.tolist())
    return unchecked(
        SopResult,
        current_a=i_pack,
        power_w=power,
        weakest_cell=weakest,
        limit=cell_limit[weakest],
        cell_current_a=cell_i,
        cell_limit=cell_limit,
        horizon_s=horizon_s,
        resistance=PULSE if use_pulse else ECM,
    )


_T = TypeVar("_T")


def unchecked(cls: type[_T], **fields: object) -> _T:
    """`cls(**fields)` of a frozen dataclass given every field, without its
    object.__setattr__ per field: the estimator makes one a sample (its estimate) and one a
    second (its SOP), where those calls were ~6 us of a 4-cell pack's ~40 us update."""
    made = object.__new__(cls)
    made.__dict__.update(fields)
    return made


def _per_cell(value: np.ndarray | float, n: int) -> np.ndarray:
    """`value` as n float64s for the compiled limits (one value is every cell's)."""
    a = np.asarray(value, dtype=np.float64)
    return a if a.shape == (n,) else np.full(n, a)


def _pulse_limit(rate_c: np.ndarray, drop_v: np.ndarray, q_ah: float, v_now: float,
                 i_now: float, v_min: float) -> float:
    """The current whose step from i_now ends the horizon at v_min: the filter's voltage
    if i_now went on (v_now), less the measured drop of the step, D(i) - D(i_now). D is
    piecewise linear and non-decreasing, so the inverse is read off it (no iteration)."""
    target = v_now - v_min + _piecewise(i_now / q_ah, rate_c, drop_v)
    if target <= 0.0:
        return 0.0
    return q_ah * _piecewise(target, drop_v, rate_c) if drop_v[-1] > drop_v[-2] or \
        target <= drop_v[-1] else math.inf
