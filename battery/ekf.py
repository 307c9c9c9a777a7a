"""Per-cell extended Kalman filters (paper equations 22-26), batched over all cells.

Every cell has its own filter, but the filters run together as numpy arrays of shape (N,)
and (N, n, n): one Python-level step updates all cells at once, which is what makes the
estimator fast enough for log analysis (see bench/battery_accuracy.py).

`CellEkf` (state [v_c1, v_c2, z], input the measured current) is the paper's filter, with
optional current-offset, capacity and resistance states. `VoltageOnlyEkf` adds the current
as a fourth state, a random walk, for telemetry without a current sensor (PX4 SITL reports
-1 A).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import as_strided

from battery.cell import CellModel
from battery.errors import BatteryInputError
from battery.validate import non_negative, positive


@dataclass(frozen=True)
class EkfNoise:
    """Noise and prior assumptions (1-sigma). Defaults suit a 5 mV / 0.1 A sensor on the
    F450 pack; bench/battery_accuracy.py is where they were checked.

    voltage_sigma_v covers the sensor and what the ECM does not model; the random walks
    (`*_rw_per_sqrt_s`) let each state drift, their variance growing with dt, so irregular
    telemetry is weighted by its real time steps.
    """

    voltage_sigma_v: float = 0.010
    current_sigma_a: float = 0.1
    soc_rw_per_sqrt_s: float = 1.0e-4
    vc_rw_v_per_sqrt_s: float = 1.0e-4
    initial_vc_sigma_v: float = 0.002  # a start from rest: the RC branches are nearly empty
    initial_resistance_sigma: float = 0.10  # relative: the cells' resistance is known to ~10 %
    # A cell whose voltage keeps departing from the filter's prediction unlike its siblings'
    # (same current, same table: PackEstimator compares them) is one the prior is wrong
    # about, e.g. a worn cell; it is filtered again with this resistance prior (relative): a
    # cell is commonly called worn out at twice its new resistance, which lies at 3 sigma.
    # Compared over unlike_siblings_window_s, it departs when its innovation (over its own
    # sigma) stays on average unlike_siblings_threshold from the siblings' median.
    worn_resistance_sigma: float = 1.0 / 3.0
    unlike_siblings_window_s: float = 30.0
    unlike_siblings_threshold: float = 0.25
    resistance_rw_per_sqrt_s: float = 1.0e-4
    initial_offset_sigma_a: float = 0.5  # current-sensor offset
    offset_rw_a_per_sqrt_s: float = 0.001
    initial_capacity_sigma: float = 0.20  # relative: a cell may have 20 % more or less (ageing)
    capacity_rw_per_sqrt_s: float = 1.0e-4
    current_rw_a_per_sqrt_s: float = 10.0  # voltage-only filter: how fast the load changes
    # voltage-only filter: its coulomb count integrates an estimated current, so the SOC is
    # allowed to drift more (keeps each cell's 3 sigma honest in the bench)
    voltage_only_soc_rw_per_sqrt_s: float = 6.0e-4
    initial_current_sigma_a: float = 2.0  # voltage-only: telemetry starts on the ground
    # OCV-curve uncertainty (the `ocv_bias` state, V): the table is a published one, not
    # this cell's. At the start the curve may sit ocv_sigma_v off (a cell file may state
    # its own, e.g. a fitted one); as the SOC moves the error may change by
    # ocv_bias_per_sqrt_soc x sqrt(|dz|) (the curves' shapes differ, more so where dOCV/dz
    # differs); a slow time walk covers temperature.
    ocv_sigma_v: float = 0.010
    ocv_bias_per_sqrt_soc_v: float = 0.02
    ocv_bias_rw_v_per_sqrt_s: float = 2.0e-5

    def __post_init__(self) -> None:
        for name in ("voltage_sigma_v", "current_sigma_a", "current_rw_a_per_sqrt_s",
                     "initial_current_sigma_a", "unlike_siblings_window_s", "unlike_siblings_threshold"):
            positive(f"noise.{name}", getattr(self, name))
        for name in ("soc_rw_per_sqrt_s", "vc_rw_v_per_sqrt_s", "initial_vc_sigma_v",
                     "initial_resistance_sigma", "resistance_rw_per_sqrt_s",
                     "initial_offset_sigma_a", "offset_rw_a_per_sqrt_s",
                     "initial_capacity_sigma", "capacity_rw_per_sqrt_s",
                     "voltage_only_soc_rw_per_sqrt_s", "ocv_sigma_v", "ocv_bias_per_sqrt_soc_v",
                     "ocv_bias_rw_v_per_sqrt_s", "worn_resistance_sigma"):
            non_negative(f"noise.{name}", getattr(self, name))


@dataclass(frozen=True)
class StateBounds:
    """Physical ranges of the filter's states; every update is projected into them (the
    mean is clipped): a cell's SOC within [0, 1], its capacity and resistance within these
    multiples of the nominal ones, a current-sensor offset within offset_max_c x Q (A), an
    OCV error within ocv_bias_max_v. A state that leaves them is a filter gone wrong, never
    a cell."""

    capacity_min: float = 0.5
    capacity_max: float = 1.5
    resistance_min: float = 0.3
    resistance_max: float = 3.0
    offset_max_c: float = 0.2
    ocv_bias_max_v: float = 0.5

    def __post_init__(self) -> None:
        for name in ("capacity_min", "capacity_max", "resistance_min", "resistance_max",
                     "offset_max_c", "ocv_bias_max_v"):
            positive(f"bounds.{name}", getattr(self, name))
        if not (self.capacity_min < 1.0 < self.capacity_max
                and self.resistance_min < 1.0 < self.resistance_max):
            raise BatteryInputError("bounds: the nominal capacity and resistance (1.0) must "
                                    "lie inside (min, max)")


def scalar_update(
    x: np.ndarray, p: np.ndarray, innovation: np.ndarray, h_row: np.ndarray,
    r: np.ndarray, mask: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One scalar measurement per filter: x (N,n), P (N,n,n), innovation (N,), H (N,n).

    Filters where `mask` is False are left untouched. Returns x, P and the innovation
    variance S.
    """
    pht = (p @ h_row[:, :, None])[:, :, 0]
    s = (h_row * pht).sum(axis=1) + r
    gain = pht * (mask / s)[:, None]  # zero gain where nothing was measured
    x = x + gain * np.where(mask, innovation, 0.0)[:, None]
    p = p - gain[:, :, None] * pht[:, None, :]
    return x, p, s


# the polynomial rows of a CellLookup, each evaluated at [dz^3, dz^2, dz, 1]
OCV, SLOPE, R0, R1, R2, C1, C2, TAU1, TAU2 = range(9)


def _diagonal(a: np.ndarray, row: int, col: int, length: int) -> np.ndarray:
    """A writable view of a[:, row + j, col + j] for j < length (a of shape (N, r, c))."""
    s0, s1, s2 = a.strides
    return as_strided(a[:, row, col:], shape=(a.shape[0], length), strides=(s0, s1 + s2))


class CellLookup:
    """OCV, dOCV/dz, R0, R1, R2, C1, C2 and tau = R C of N cells as polynomials on one grid.

    An EKF step needs the ECM at the step's start SOC and the OCV with its slope at the
    predicted SOC. For a 4-cell pack numpy's per-call overhead, not arithmetic, is what that
    costs, so here all of them come from one searchsorted, one gather (skipped while every
    point stays in its interval) and one small product, written into buffers kept here. The grid is the union of the OCV's and the ECM's table
    points; each interval holds the Taylor coefficients at its left end of the OCV curve and
    of the linearly interpolated ECM, and one row below and one above the grid hold the OCV's
    straight-line extension and the ECM held constant. The values equal `OcvCurve`'s and
    `CellModel.ecm_at`'s to rounding (~1e-15).

    `evaluate(z)` takes `points` SOCs per cell, cell after cell repeated: z[k] belongs to
    cell k % N. It returns `values` (N * points, 9) and `coef` (N * points, 9, 4), both
    overwritten by the next call; coef[:, k, 2] is row k's slope (dR0/dz for R0).
    """

    def __init__(self, model: CellModel, points: int = 1) -> None:
        ocv = model.ocv
        grid = np.union1d(ocv.soc_points, model.params.ecm_soc)
        origin = np.concatenate((grid[:1], grid))  # row 0: below the grid; last row: above
        rows = origin.size
        lo, hi = float(ocv.soc_points[0]), float(ocv.soc_points[-1])
        coef = np.zeros((model.n, rows, 9, 4))
        for r, o in enumerate(origin):
            if 0 < r < rows - 1 and lo <= o < hi:
                d0, d1, d2, d3 = ocv.taylor(o)  # OcvCurve's own piece (pchip or linear)
                coef[:, r, OCV] = (d3 / 6.0, d2 / 2.0, d1, d0)
                coef[:, r, SLOPE] = (0.0, d3 / 2.0, d2, d1)
            else:  # the straight-line extension
                coef[:, r, OCV, 2:] = (float(ocv.slope(o)), float(ocv.voltage(o)))
                coef[:, r, SLOPE, 3] = float(ocv.slope(o))
        at = [model.ecm_at(np.full(model.n, o)) for o in origin]
        values = np.array([[e.r0, e.r1, e.r2, e.c1, e.c2] for e in at])  # (rows, 5, N)
        slopes = np.zeros_like(values)  # zero on the rows below and above the grid
        slopes[1:-1] = np.diff(values[1:], axis=0) / np.diff(origin[1:])[:, None, None]
        coef[:, :, R0:TAU1, 3] = values.transpose(2, 0, 1)
        coef[:, :, R0:TAU1, 2] = slopes.transpose(2, 0, 1)
        for tau, r, c in ((TAU1, R1, C1), (TAU2, R2, C2)):  # (r + r' dz)(c + c' dz)
            rv, rs, cv, cs = coef[:, :, r, 3], coef[:, :, r, 2], coef[:, :, c, 3], coef[:, :, c, 2]
            coef[:, :, tau, 1:] = np.stack((rs * cs, rv * cs + rs * cv, rv * cv), axis=-1)
        self._table = coef.reshape(model.n * rows, 9, 4)
        # side="right" on these edges: z < grid[0] -> row 0, grid[k] <= z < grid[k + 1] ->
        # row k + 1, z == grid[-1] -> the last interval (closed, as in OcvCurve and ecm_at),
        # z > grid[-1] -> the row above
        self._edges = np.append(grid[:-1], np.nextafter(grid[-1], np.inf))
        self._origin = origin
        self._base = np.tile(np.arange(model.n) * rows, points)
        m = model.n * points
        self.coef = np.zeros((m, 9, 4))
        self.values = np.zeros((m, 9))
        self._powers = np.ones((m, 1, 4))  # [dz^3, dz^2, dz, 1]
        self._dz3, self._dz2, self._dz = (self._powers[:, 0, k] for k in range(3))
        # the rows of the last call: a SOC stays in its table interval for many steps, so
        # the gather of coefficients is skipped while no point changed interval
        self._rows = b""
        self._row_origin = np.zeros(m)
        self._row_index = np.zeros(m, dtype=np.intp)

    def evaluate(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        row = self._edges.searchsorted(z, side="right")
        rows = row.tobytes()
        if rows != self._rows:
            self._rows = rows
            self._origin.take(row, out=self._row_origin)
            np.add(row, self._base, out=self._row_index)
            self._table.take(self._row_index, axis=0, out=self.coef)
        np.subtract(z, self._row_origin, out=self._dz)
        np.multiply(self._dz, self._dz, out=self._dz2)
        np.multiply(self._dz2, self._dz, out=self._dz3)
        np.vecdot(self.coef, self._powers, out=self.values)
        return self.values, self.coef


class CellEkf:
    """N cell filters with the measured current as input.

    The paper's state is [v_c1, v_c2, z] (all `estimate_*` False). Three optional states make
    the filter honest about what a real pack and a real sensor do to it:

    - `offset` (A): the true current is the measured one plus this (a sensor bias);
    - `capacity` (kappa): the cell's charge rate is (1 + kappa) times the nominal one, i.e.
      its capacity is Q / (1 + kappa) (cell-to-cell spread, ageing, a weak cell);
    - `resistance` (theta): every resistance is (1 + theta) times the table's (same time
      constants), so the RC voltages and the ohmic drop all scale by (1 + theta);
    - `ocv_bias` (V): the cell's OCV is the table's plus this (the OCV curve is not known
      exactly; see EkfNoise.ocv_*): a random walk in SOC (its variance grows with |dz|)
      and, slowly, in time.
    After every update the states are projected into `bounds` (StateBounds).
    Without them a biased sensor or a cell that differs from the table makes the estimate
    drift by a few % while the filter's sigma keeps shrinking. v_c1 and v_c2 are kept at
    nominal resistance; the properties return the physical ones.

    One 4-cell pack is as much the use as many cells at once, and for a few cells numpy's
    per-call overhead is the cost: a step with every state is ~60 numpy calls into buffers
    kept here (see `__init__`), ~1 us each on the shared build machine whatever the number
    of cells. The step before this one is kept in tests/battery/test_ekf_reference.py,
    which checks that this one gives its numbers. `x` and `p` are new arrays after every
    step (a reference kept from before keeps its values); they may be changed in place
    between steps.
    """

    def __init__(self, model: CellModel, soc0: np.ndarray, soc_sigma0: np.ndarray,
                 noise: EkfNoise | None = None, estimate_resistance: bool = False,
                 estimate_offset: bool = False, estimate_capacity: bool = False,
                 estimate_ocv_bias: bool = False, bounds: StateBounds | None = None) -> None:
        self.model = model
        self.noise = noise or EkfNoise()
        self.bounds = bounds = bounds or StateBounds()
        nz = self.noise
        cell = model.params  # a cell file may state how well its OCV curve is known
        ocv_sigma = nz.ocv_sigma_v if cell.ocv_sigma_v is None else cell.ocv_sigma_v
        ocv_drift = (nz.ocv_bias_per_sqrt_soc_v if cell.ocv_drift_per_sqrt_soc_v is None
                     else cell.ocv_drift_per_sqrt_soc_v)
        ocv_rw = nz.ocv_bias_rw_v_per_sqrt_s if cell.ocv_rw_v_per_sqrt_s is None else cell.ocv_rw_v_per_sqrt_s
        # a fitted cell knows its capacity (the fit's 1-sigma, at least 2 %)
        cap_sigma = nz.initial_capacity_sigma
        fit_q = (cell.fit or {}).get("capacity_sigma_ah")
        if isinstance(fit_q, (int, float)) and fit_q > 0:
            cap_sigma = max(float(fit_q) / cell.capacity_ah, 0.02)
        names = ["v_c1", "v_c2", "z"]
        p0 = [nz.initial_vc_sigma_v**2, nz.initial_vc_sigma_v**2, 0.0]
        q = [nz.vc_rw_v_per_sqrt_s**2, nz.vc_rw_v_per_sqrt_s**2, nz.soc_rw_per_sqrt_s**2]
        for on, name, sigma0, rw in (
            (estimate_offset, "offset", nz.initial_offset_sigma_a, nz.offset_rw_a_per_sqrt_s),
            (estimate_capacity, "capacity", cap_sigma, nz.capacity_rw_per_sqrt_s),
            (estimate_resistance, "resistance", nz.initial_resistance_sigma,
             nz.resistance_rw_per_sqrt_s),
            (estimate_ocv_bias, "ocv_bias", ocv_sigma, ocv_rw),
        ):
            if on:
                names.append(name)
                p0.append(sigma0**2)
                q.append(rw**2)
        self.state_names = tuple(names)
        self.n_states = n_x = len(names)
        self._ib = ib = names.index("offset") if estimate_offset else None
        self._ik = ik = names.index("capacity") if estimate_capacity else None
        self._it = it = names.index("resistance") if estimate_resistance else None
        self._io = io = names.index("ocv_bias") if estimate_ocv_bias else None
        # the projection: lower and upper bound of every state, clipped in one call
        lo, hi = np.full(n_x, -np.inf), np.full(n_x, np.inf)
        lo[2], hi[2] = 0.0, 1.0
        if ib is not None:
            lo[ib], hi[ib] = -bounds.offset_max_c * model.capacity_ah.min(), \
                bounds.offset_max_c * model.capacity_ah.min()
        if ik is not None:  # capacity Q / (1 + kappa) within [min, max] x Q
            lo[ik], hi[ik] = 1.0 / bounds.capacity_max - 1.0, 1.0 / bounds.capacity_min - 1.0
        if it is not None:
            lo[it], hi[it] = bounds.resistance_min - 1.0, bounds.resistance_max - 1.0
        if io is not None:
            lo[io], hi[io] = -bounds.ocv_bias_max_v, bounds.ocv_bias_max_v
        self._lo, self._hi = lo, hi
        self._n = n = model.n
        self.x = np.zeros((n, n_x))
        self.x[:, 2] = soc0
        self.p = np.zeros((n, n_x, n_x)) + np.diag(p0)
        self.p[:, 2, 2] = np.asarray(soc_sigma0, float) ** 2
        self._neg_k = -model.eta / (3600.0 * model.capacity_ah)
        self._var_v = nz.voltage_sigma_v**2
        self._sigma_i = nz.current_sigma_a

        # A step is ~60 numpy calls on the buffers below, each writing where the next reads
        # (for a pack's few cells a call's overhead, not its arithmetic, is the cost; every
        # state's entries are views made here, not per step).
        #
        # The prediction is one chain of two products, (G @ M) @ R:
        #   G = [F | B | sqrt(q)], M = [blockdiag(P, sigma_i^2, dt I) | (x, i_prev, 0)],
        #   R = [[G^T, 0], [0, 1]], so (G M) R = [F P F^T + sigma_i^2 B B^T + diag(q dt) | F x + B i].
        # F x + B i is the predicted state in every row but the SOC's (there F holds the
        # Jacobian of the bilinear (1 + kappa) i term), which is written after. A step writes
        # only the entries that change; G is a transposed view into R.
        k = 2 * n_x + 1
        r_buf = np.zeros((n, k + 1, n_x + 1))
        r_buf[:, k, n_x] = 1.0
        g = r_buf[:, :k, :n_x].transpose(0, 2, 1)
        g[:, :, :n_x] = np.eye(n_x)
        m = np.zeros((n, k, k + 1))
        m[:, n_x, n_x] = nz.current_sigma_a**2
        _diagonal(g, 0, n_x + 1, n_x)[...] = np.sqrt(q)
        self._g, self._m, self._r = g, m, r_buf
        self._m_dt = _diagonal(m, n_x + 1, n_x + 1, n_x)
        self._m_p, self._m_x, self._m_i = m[:, :n_x, :n_x], m[:, :n_x, k], m[:, n_x, k]
        # the prior's states the prediction reads, in M (where each step copies x)
        self._prior_z = m[:, 2, k]
        self._prior_offset = None if ib is None else m[:, ib, k]
        self._prior_kappa = None if ik is None else m[:, ik, k]
        self._prior_bias = None if io is None else m[:, io, k]
        self._g_rc = _diagonal(g, 0, 0, 2)  # e^(-dt/tau) of both branches
        self._g_b = g[:, :3, n_x]  # B: the response to the current
        self._g_b_rc, self._g_b_z = g[:, :2, n_x], g[:, 2, n_x]
        self._g_offset = None if ib is None else g[:, :3, ib]  # an offset acts like current
        self._g_capacity = None if ik is None else g[:, 2, ik]
        # the OCV bias's process noise, rewritten per step: its variance over the step in
        # M's diagonal (where the other states have dt), with 1 in G
        self._m_q_bias = None
        if io is not None:
            g[:, io, n_x + 1 + io] = 1.0
            self._m_q_bias = m[:, n_x + 1 + io, n_x + 1 + io]
        self._q_bias_t = ocv_rw**2
        self._q_bias_z = ocv_drift**2  # per |dz|, times max(1, (bias / 2 sigma0)^2)
        self._q_bias_z_wrong = self._q_bias_z * (0.5 / max(ocv_sigma, 1e-6)) ** 2
        self._dt = math.nan  # the dt that the dt-dependent entries below hold
        self._neg_dt = math.nan
        self._k_dt = np.zeros(n)  # B's SOC entry at nominal capacity: -eta dt / (3600 Q)
        # k_dt of the dts seen: with samples lost, dt changes on most steps between a few
        # values (0.1, 0.2, 0.3 s at 10 Hz)
        self._k_dt_of: dict[float, np.ndarray] = {}
        self._q_bias_dt = math.nan  # the OCV bias's time walk over dt

        # true currents (measured + the offset state): over the step and now
        self._i_prev, self._i_now = np.zeros(n), np.zeros(n)
        # the SOC at the step's start (row 0) and predicted (row 1): the lookup's points
        z2 = np.zeros((2, n))
        self._z_start, self._z_pred = z2
        self._z2_points = z2.reshape(-1)
        self._dz = np.zeros(n)
        # the ECM at the step's start SOC (first n points), the OCV at the predicted one
        lookup = self._lookup = CellLookup(model, points=2)
        vals = lookup.values
        self._r0, self._r_rc, self._tau = vals[:n, R0], vals[:n, R1:R2 + 1], vals[:n, TAU1:]
        self._dr0_dz = lookup.coef[:n, R0, 2]
        self._ocv, self._slope = vals[n:, OCV], vals[n:, SLOPE]
        self._rc_work = np.zeros((n, 2))

        # H, the measurement's row: dv_t/dv_c = -(1 + theta), the rest written per step
        h = self._h = np.zeros((n, n_x))
        h[:, :2] = -1.0
        self._h_vc, self._h_z = h[:, :2], h[:, 2]
        self._h_offset = None if ib is None else h[:, ib]
        self._h_resistance = None if it is None else h[:, it]
        if io is not None:
            h[:, io] = 1.0  # the OCV bias adds to the voltage
        self._h_row = h[:, None, :]
        self._scale = np.ones(n)  # 1 + theta, the estimated resistance factor
        self._scale_col = self._scale[:, None]
        self._scaled_r0 = self._r0 if it is None else np.zeros(n)
        self._drop = np.zeros(n)  # the voltage drop at nominal resistance
        self._work, self._work2 = np.zeros(n), np.zeros(n)
        self._r_v = np.zeros(n)  # the measurement's variance
        self._s = np.zeros(n)  # the innovation's variance
        self._inv_s = np.zeros(n)
        self._inv_s_col = self._inv_s[:, None]
        # the update [P | x] -= K [P H^T | predicted - measured voltage]^T, K = P H^T / s
        w = np.zeros((n, 1, n_x + 1))
        self._w, self._w_pht, self._w_innovation = w, w[:, 0, :n_x], w[:, 0, n_x]
        self._gain = np.zeros((n, n_x, 1))
        self._gain_rows = self._gain[:, :, 0]
        self._correction = np.zeros((n, n_x, n_x + 1))
        self._all_measured = np.ones(n, bool).tobytes()
        self._below, self._above = np.zeros((n, n_x), bool), np.zeros((n, n_x), bool)
        self._inside = self._below.tobytes()
        self._ratio = np.zeros(n)

    @property
    def soc(self) -> np.ndarray:
        return self.x[:, 2]

    @property
    def soc_sigma(self) -> np.ndarray:
        return np.sqrt(np.maximum(self.p[:, 2, 2], 0.0))

    def _state(self, index: int | None, default: float) -> np.ndarray:
        return np.full(self.model.n, default) if index is None else self.x[:, index].copy()

    @property
    def resistance_factor(self) -> np.ndarray:
        """Estimated resistance relative to the nominal model (1 + theta)."""
        return np.ones(self._n) if self._it is None else 1.0 + self.x[:, self._it]

    @property
    def capacity_ah(self) -> np.ndarray:
        """Estimated capacity, Q / (1 + kappa)."""
        return self.model.capacity_ah / (1.0 + self._state(self._ik, 0.0))

    @property
    def current_offset_a(self) -> np.ndarray:
        """Estimated true-minus-measured current (0 if not estimated)."""
        return self._state(self._ib, 0.0)

    @property
    def v_c1(self) -> np.ndarray:
        """Physical RC branch voltage (scaled by the estimated resistance factor)."""
        return self.x[:, 0] * self.resistance_factor

    @property
    def v_c2(self) -> np.ndarray:
        return self.x[:, 1] * self.resistance_factor

    @property
    def normalized_innovation(self) -> np.ndarray:
        """The last step's innovation (predicted minus measured voltage) over its sigma, per
        filter (0 where no voltage was read)."""
        return self._w_innovation / np.sqrt(self._s)

    def step(self, dt_s: float, current_prev_a: float | np.ndarray,
             current_a: float | np.ndarray, voltage_v: np.ndarray, mask: np.ndarray) -> None:
        """Predict over dt with the previous current held, then fuse the cell voltages.

        Currents are one value for all filters or one per filter (shape (N,)). Where `mask`
        is False the voltage is not read (it may be NaN) and that filter only predicts.
        """
        mask = np.asarray(mask, dtype=bool)
        if dt_s != self._dt:  # telemetry's time steps repeat
            self._set_dt(dt_s)
        self._m_p[...] = self.p
        self._m_x[...] = self.x
        self._m_i[...] = current_prev_a
        pred, i_now = self._predict(current_prev_a, current_a)
        n_x = self.n_states
        p, x = pred[:, :, :n_x], pred[:, :, n_x]
        self._update(pred, p, x, i_now, voltage_v, mask)
        self._project(x, p)
        self.x, self.p = x, p

    def _set_dt(self, dt_s: float) -> None:
        self._dt = dt_s
        self._neg_dt = -dt_s
        self._m_dt[...] = dt_s
        k_dt = self._k_dt_of.get(dt_s)
        if k_dt is None:
            if len(self._k_dt_of) >= 64:  # irregular timestamps: keep the cache small
                self._k_dt_of.clear()
            k_dt = self._k_dt_of[dt_s] = self._neg_k * dt_s
        self._k_dt = k_dt
        if self._ik is None:
            self._g_b_z[...] = self._k_dt
        self._q_bias_dt = self._q_bias_t * dt_s

    def _predict(self, current_prev_a: float | np.ndarray, current_a: float | np.ndarray
                 ) -> tuple[np.ndarray, float | np.ndarray]:
        """[P | x] predicted over the step (a new array) and the true current now; the OCV
        and its slope at the predicted SOC and the ECM at the step's start SOC are left in
        the lookup's buffers."""
        i_prev, i_now = current_prev_a, current_a
        if self._prior_offset is not None:  # the true currents
            i_prev = np.add(self._prior_offset, current_prev_a, out=self._i_prev)
            i_now = np.add(self._prior_offset, current_a, out=self._i_now)
        # B's SOC entry, -eta dt / (3600 Q), carries the charge-rate factor 1 + kappa
        b_z = self._g_b_z
        if self._prior_kappa is not None:
            np.add(self._prior_kappa, 1.0, out=b_z)
            b_z *= self._k_dt
        np.multiply(b_z, i_prev, out=self._dz)
        self._z_start[...] = self._prior_z
        np.add(self._prior_z, self._dz, out=self._z_pred)
        self._lookup.evaluate(self._z2_points)
        rc = self._rc_work
        np.divide(self._neg_dt, self._tau, out=rc)
        np.exp(rc, out=self._g_rc)
        np.subtract(1.0, self._g_rc, out=rc)
        np.multiply(self._r_rc, rc, out=self._g_b_rc)
        if self._g_offset is not None:
            self._g_offset[...] = self._g_b
        if self._g_capacity is not None:
            np.multiply(self._k_dt, i_prev, out=self._g_capacity)
        if self._m_q_bias is not None and self._prior_bias is not None:
            # the OCV error may change as much as the SOC moves, and more where the curve
            # has shown itself wrong: a bias already beyond twice its prior says the table
            # is not this cell's, so its shape is doubted as much (the drift's variance
            # q_z |dz| grows with (bias / 2 sigma0)^2)
            var = self._work
            np.multiply(self._prior_bias, self._prior_bias, out=var)
            var *= self._q_bias_z_wrong
            np.maximum(var, self._q_bias_z, out=var)
            np.abs(self._dz, out=self._work2)
            var *= self._work2
            np.add(var, self._q_bias_dt, out=self._m_q_bias)
        pred = self._g @ self._m @ self._r
        pred[:, 2, self.n_states] = self._z_pred
        return pred, i_now

    def _update(self, pred: np.ndarray, p: np.ndarray, x: np.ndarray,
                i_now: float | np.ndarray, voltage_v: np.ndarray, mask: np.ndarray) -> None:
        """Fuse the voltages into `pred` ([P | x] predicted, in place)."""
        r0, work = self._r0, self._work
        drop = self._drop
        np.add(x[:, 0], x[:, 1], out=drop)
        np.multiply(r0, i_now, out=work)
        drop += work
        it, io = self._it, self._io
        if it is None:
            scaled_drop = drop
            np.multiply(i_now, self._dr0_dz, out=work)
        else:
            scale = self._scale
            np.add(x[:, it], 1.0, out=scale)
            np.negative(self._scale_col, out=self._h_vc)
            np.multiply(scale, r0, out=self._scaled_r0)
            np.negative(drop, out=self._h_resistance)
            np.multiply(scale, i_now, out=work)
            work *= self._dr0_dz
            scaled_drop = self._work2
            np.multiply(scale, drop, out=scaled_drop)
        np.subtract(self._slope, work, out=self._h_z)
        if self._h_offset is not None:
            np.negative(self._scaled_r0, out=self._h_offset)
        r_v = self._r_v
        np.multiply(self._scaled_r0, self._sigma_i, out=r_v)
        np.square(r_v, out=r_v)
        r_v += self._var_v
        innovation = self._w_innovation  # predicted minus measured voltage
        if io is None:
            np.subtract(self._ocv, scaled_drop, out=innovation)
        else:
            np.add(self._ocv, x[:, io], out=innovation)
            innovation -= scaled_drop
        innovation -= voltage_v
        pht = self._w_pht
        np.vecdot(p, self._h_row, out=pht)
        s = self._s
        np.vecdot(self._h, pht, out=s)
        s += r_v
        if mask.tobytes() == self._all_measured:  # the usual case, tested cheaply
            np.divide(1.0, s, out=self._inv_s)
        else:  # zero gain where nothing was measured, and the voltage (maybe NaN) unused
            innovation[~mask] = 0.0
            np.divide(mask, s, out=self._inv_s)
        np.multiply(pht, self._inv_s_col, out=self._gain_rows)
        np.multiply(self._gain, self._w, out=self._correction)
        pred -= self._correction

    def _project(self, x: np.ndarray, p: np.ndarray) -> None:
        """Move a state that left its physical range back onto the bound, and the states
        correlated with it along (estimate projection, Simon & Chia 2002: x -= P e_j
        (x_j - bound) / P_jj), so that e.g. a SOC held at 1 keeps what the measurement said
        in the OCV bias instead of losing it. The covariance is kept."""
        below = np.less(x, self._lo, out=self._below)
        above = np.greater(x, self._hi, out=self._above)
        if below.tobytes() == self._inside and above.tobytes() == self._inside:
            return  # the usual case
        lo, hi = self._lo, self._hi
        np.logical_or(below, above, out=below)
        ratio = self._ratio
        for j in np.logical_or.reduce(below, axis=0).nonzero()[0].tolist():
            col = x[:, j]
            excess = col - np.minimum(np.maximum(col, lo[j]), hi[j])
            pjj = p[:, j, j]
            ratio.fill(0.0)
            np.divide(excess, pjj, out=ratio, where=pjj > 0.0)
            x -= p[:, :, j] * ratio[:, None]
        np.maximum(x, lo, out=x)  # exactly on the bounds (and any other state)
        np.minimum(x, hi, out=x)


class VoltageOnlyEkf:
    """N cell filters with state [v_c1, v_c2, z, i]: the current is estimated, not measured.

    All cells of a series string carry one current, but each filter estimates its own. We
    tried one joint filter with a shared current (with and without per-cell resistance and
    capacity states): it was less accurate and less honest in our bench, because without a
    current sensor the common scale of current and resistance is unobservable, while each
    per-cell current quietly absorbs that cell's resistance error. The filter assumes it
    starts with the vehicle on the ground (current 0 +- 2 A): the first, resting voltages
    pin the SOC; afterwards the voltage drop is read as current. A current, when one does
    arrive, is fused as a measurement of the fourth state.
    """

    n_states = 4

    def __init__(self, model: CellModel, soc0: np.ndarray, soc_sigma0: np.ndarray,
                 noise: EkfNoise | None = None) -> None:
        self.model = model
        self.noise = noise or EkfNoise()
        n = model.n
        self.x = np.zeros((n, 4))
        self.x[:, 2] = soc0
        self.p = np.zeros((n, 4, 4))
        self.p[:, 0, 0] = self.p[:, 1, 1] = self.noise.initial_vc_sigma_v**2
        self.p[:, 2, 2] = np.asarray(soc_sigma0, float) ** 2
        self.p[:, 3, 3] = self.noise.initial_current_sigma_a**2
        self._k = model.eta / (3600.0 * model.capacity_ah)
        self._f = np.zeros((n, 4, 4))
        self._f[:, 2, 2] = self._f[:, 3, 3] = 1.0

    @property
    def soc(self) -> np.ndarray:
        return self.x[:, 2]

    @property
    def soc_sigma(self) -> np.ndarray:
        return np.sqrt(np.maximum(self.p[:, 2, 2], 0.0))

    @property
    def current_a(self) -> np.ndarray:
        return self.x[:, 3]

    @property
    def resistance_factor(self) -> np.ndarray:
        return np.ones(self.model.n)

    @property
    def v_c1(self) -> np.ndarray:
        return self.x[:, 0]

    @property
    def v_c2(self) -> np.ndarray:
        return self.x[:, 1]

    def step(self, dt_s: float, voltage_v: np.ndarray, mask: np.ndarray,
             current_a: float | None = None) -> None:
        nz = self.noise
        n = self.model.n
        x, p, f = self.x, self.p, self._f
        ecm = self.model.ecm_at(x[:, 2])
        a1 = np.exp(-dt_s / (ecm.r1 * ecm.c1))
        a2 = np.exp(-dt_s / (ecm.r2 * ecm.c2))
        f[:, 0, 0], f[:, 0, 3] = a1, ecm.r1 * (1.0 - a1)
        f[:, 1, 1], f[:, 1, 3] = a2, ecm.r2 * (1.0 - a2)
        f[:, 2, 3] = -self._k * dt_s
        x = np.matmul(f, x[:, :, None])[:, :, 0]
        p = np.matmul(np.matmul(f, p), np.transpose(f, (0, 2, 1)))
        q_vc = nz.vc_rw_v_per_sqrt_s**2 * dt_s
        p[:, 0, 0] += q_vc
        p[:, 1, 1] += q_vc
        p[:, 2, 2] += nz.voltage_only_soc_rw_per_sqrt_s**2 * dt_s
        p[:, 3, 3] += nz.current_rw_a_per_sqrt_s**2 * dt_s
        ocv, slope = self.model.ocv.voltage_and_slope(x[:, 2])
        i = x[:, 3]
        predicted = ocv - x[:, 0] - x[:, 1] - ecm.r0 * i
        h_row = np.stack((-np.ones(n), -np.ones(n), slope - i * ecm.dr0_dz, -ecm.r0), axis=1)
        innovation = voltage_v - predicted
        x, p, _ = scalar_update(x, p, innovation, h_row,
                                np.full(n, nz.voltage_sigma_v**2), mask)
        if current_a is not None:
            h_i = np.zeros((n, 4))
            h_i[:, 3] = 1.0
            x, p, _ = scalar_update(x, p, current_a - x[:, 3], h_i,
                                    np.full(n, nz.current_sigma_a**2), np.ones(n, bool))
        self.x, self.p = x, p
