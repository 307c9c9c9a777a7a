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

from dataclasses import dataclass

import numpy as np

from battery.cell import CellModel
from battery.errors import BatteryInputError

SOC_LIMITS = ("paper", "horizon")
LIMIT_NAMES = ("c_rate", "soc", "voltage")


@dataclass(frozen=True)
class SopResult:
    current_a: float  # pack discharge current limit
    power_w: float  # pack discharge power limit
    weakest_cell: int  # the cell that limits the current
    limit: str  # which limit binds that cell: c_rate, soc or voltage
    cell_current_a: np.ndarray  # each cell's own current limit
    cell_limit: tuple[str, ...]
    horizon_s: float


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
) -> SopResult:
    """SOP of cells in series given each cell's estimated state (arrays of shape (N,)).

    `resistance_factor` scales every resistance (time constants kept), e.g. the EKF's
    estimate of each cell's resistance relative to the table; `ocv_bias_v` is added to the
    table's OCV (the EKF's `ocv_bias` state), as the filter's voltage model adds it."""
    _check_soc_limit(soc_limit)
    ecm = model.ecm_at(z)
    return discharge_limits_from_ecm(
        model.capacity_ah, model.eta, z, z_sigma, v_c1, v_c2, model.ocv.voltage(z) + ocv_bias_v,
        ecm.r0, ecm.r1, ecm.c1, ecm.r2, ecm.c2, c_rate=c_rate, v_min_v=v_min_v,
        v_max_v=v_max_v, z_min=z_min, horizon_s=horizon_s, soc_limit=soc_limit,
        resistance_factor=resistance_factor,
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
) -> SopResult:
    """`discharge_limits` for a caller that has the cells' OCV and ECM parameters at z
    already (the pack estimator's lookup table): capacity (Ah) and coulombic efficiency
    of the cells, then the state and the parameters, each of shape (N,). `ocv_v` is the
    OCV the filter believes: the table's plus its OCV bias (see the module's docstring)."""
    _check_soc_limit(soc_limit)
    q = capacity_ah
    e1 = np.exp(-horizon_s / (r1 * c1))
    e2 = np.exp(-horizon_s / (r2 * c2))
    emf_h = ocv_v - v_c1 * e1 - v_c2 * e2  # the RC voltages decay over the horizon
    r_h = (r0 + r1 * (1.0 - e1) + r2 * (1.0 - e2)) * resistance_factor

    n = z.size
    limits = np.empty((3, n))  # the rows follow LIMIT_NAMES
    i_c = limits[0]
    i_c[...] = c_rate * q
    margin = np.maximum(z - 3.0 * z_sigma - z_min, 0.0)
    if soc_limit == "paper":
        np.multiply(margin * c_rate, q, out=limits[1])
    else:
        np.divide(margin * 3600.0 * q, eta * horizon_s, out=limits[1])
    np.maximum((emf_h - v_min_v) / r_h, 0.0, out=limits[2])
    which = limits.argmin(axis=0)
    cell_i = limits[which, np.arange(n)]

    weakest = int(cell_i.argmin())
    i_pack = float(cell_i[weakest])
    v_t = emf_h - r_h * i_pack
    p_sum = float((i_pack * v_t).sum())
    p_rated = n * float((v_max_v * i_c).min())
    cell_limit = tuple(LIMIT_NAMES[k] for k in which.tolist())
    return SopResult(
        current_a=i_pack,
        power_w=max(min(p_rated, p_sum), 0.0),
        weakest_cell=weakest,
        limit=cell_limit[weakest],
        cell_current_a=cell_i,
        cell_limit=cell_limit,
        horizon_s=horizon_s,
    )
