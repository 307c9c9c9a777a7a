"""Per-cell extended Kalman filters (paper equations 22-26), batched over all cells.

Every cell has its own filter, but the filters' states are kept together as arrays of shape
(N, n) and (N, n, n): one step updates all cells at once (`CellEkf`'s in one compiled call,
battery.ekf_kernel), which is what makes the estimator fast enough for log analysis and for
a live pack (see bench/battery_accuracy.py).

`CellEkf` (state [v_c1, v_c2, z], input the measured current) is the paper's filter, with
optional current-offset, capacity and resistance states. `VoltageOnlyEkf` adds the current
as a fourth state, a random walk, for telemetry without a current sensor (PX4 SITL reports
-1 A).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from battery.cell import CellModel
from battery.ekf_kernel import (
    C1,
    C2,
    NONE,
    OCV,
    R0,
    R1,
    R2,
    SLOPE,
    TAU1,
    TAU2,
    Siblings,
    StepConstants,
    evaluate_table,
    step_cells,
    step_pack,
)
from battery.errors import BatteryInputError
from battery.ocv import OcvCurve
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


class CellLookup:
    """OCV, dOCV/dz, R0, R1, R2, C1, C2 and tau = R C of N cells as polynomials on one grid.

    An EKF step needs the ECM at the step's start SOC and the OCV with its slope at the
    predicted SOC: all of them come from one table row each, found by one binary search
    (battery.ekf_kernel, compiled). The grid is the union of the OCV's and the ECM's table
    points; each interval holds the Taylor coefficients at its left end of the OCV curve and
    of the linearly interpolated ECM, and one row below and one above the grid hold the OCV's
    straight-line extension and the ECM held constant. The values equal `OcvCurve`'s and
    `CellModel.ecm_at`'s to rounding (~1e-15).

    `evaluate(z)` takes `points` SOCs per cell, cell after cell repeated: z[k] belongs to
    cell k % N. It returns `values` (N * points, 9) and `coef` (N * points, 9, 4), both
    overwritten by the next call; coef[:, k, 2] is row k's slope (dR0/dz for R0).
    """

    def __init__(self, model: CellModel, points: int = 1,
                 ocv_curves: Sequence[OcvCurve] | None = None) -> None:
        # one OCV curve per cell (a bank of chemistries, battery.ocv_bank): the grid is the
        # union of every curve's points, so each interval lies within one piece of each
        curves = [model.ocv] * model.n if ocv_curves is None else list(ocv_curves)
        if len(curves) != model.n:
            raise BatteryInputError(f"CellLookup: {len(curves)} OCV curves for {model.n} cells")
        distinct = list({id(c): c for c in curves}.values())
        grid = model.params.ecm_soc
        for curve in distinct:
            grid = np.union1d(curve.soc_points, grid)
        origin = np.concatenate((grid[:1], grid))  # row 0: below the grid; last row: above
        rows = origin.size
        coef = np.zeros((model.n, rows, 9, 4))
        for ocv in distinct:
            cells = [k for k, c in enumerate(curves) if c is ocv]
            lo, hi = float(ocv.soc_points[0]), float(ocv.soc_points[-1])
            for r, o in enumerate(origin):
                if 0 < r < rows - 1 and lo <= o < hi:
                    d0, d1, d2, d3 = ocv.taylor(o)  # OcvCurve's own piece (pchip or linear)
                    coef[cells, r, OCV] = (d3 / 6.0, d2 / 2.0, d1, d0)
                    coef[cells, r, SLOPE] = (0.0, d3 / 2.0, d2, d1)
                else:  # the straight-line extension
                    coef[cells, r, OCV, 2:] = (float(ocv.slope(o)), float(ocv.voltage(o)))
                    coef[cells, r, SLOPE, 3] = float(ocv.slope(o))
        at = [model.ecm_at(np.full(model.n, o)) for o in origin]
        values = np.array([[e.r0, e.r1, e.r2, e.c1, e.c2] for e in at])  # (rows, 5, N)
        slopes = np.zeros_like(values)  # zero on the rows below and above the grid
        slopes[1:-1] = np.diff(values[1:], axis=0) / np.diff(origin[1:])[:, None, None]
        coef[:, :, R0:TAU1, 3] = values.transpose(2, 0, 1)
        coef[:, :, R0:TAU1, 2] = slopes.transpose(2, 0, 1)
        for tau, r, c in ((TAU1, R1, C1), (TAU2, R2, C2)):  # (r + r' dz)(c + c' dz)
            rv, rs, cv, cs = coef[:, :, r, 3], coef[:, :, r, 2], coef[:, :, c, 3], coef[:, :, c, 2]
            coef[:, :, tau, 1:] = np.stack((rs * cs, rv * cs + rs * cv, rv * cv), axis=-1)
        self._n = model.n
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

    @property
    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(table, edges, origin): what battery.ekf_kernel's functions take for these cells."""
        return self._table, self._edges, self._origin

    def evaluate(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        z = np.asarray(z, dtype=np.float64)
        if z.shape != (self.values.shape[0],):
            raise ValueError(f"CellLookup.evaluate takes {self.values.shape[0]} SOCs, got shape {z.shape}")
        evaluate_table(self._table, self._edges, self._origin, self._n, np.ascontiguousarray(z),
                       self.values, self.coef)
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
    `ocv_curves` (one per filter; default: the model's own) lets the filters read their
    voltage through different OCV curves: the bank of chemistries (battery.ocv_bank).
    Without them a biased sensor or a cell that differs from the table makes the estimate
    drift by a few % while the filter's sigma keeps shrinking. v_c1 and v_c2 are kept at
    nominal resistance; the properties return the physical ones.

    One 4-cell pack is as much the use as many cells at once; the step is one compiled
    call for all cells (battery.ekf_kernel.step_cells). The numpy step before it is kept in
    tests/battery/test_ekf_reference.py, which checks that this one gives its numbers.
    `x` and `p` are new arrays after every step (a reference kept from before keeps its
    values); they may be changed in place between steps.
    """

    def __init__(self, model: CellModel, soc0: np.ndarray, soc_sigma0: np.ndarray,
                 noise: EkfNoise | None = None, estimate_resistance: bool = False,
                 estimate_offset: bool = False, estimate_capacity: bool = False,
                 estimate_ocv_bias: bool = False, bounds: StateBounds | None = None,
                 ocv_curves: Sequence[OcvCurve] | None = None) -> None:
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
        # the projection: lower and upper bound of every state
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
        self.lookup = lookup = CellLookup(model, ocv_curves=ocv_curves)
        # what the compiled step takes after its inputs (battery.ekf_kernel.step_cells):
        # the table, -eta / (3600 Q), the random walks and bounds, the optional states, the
        # noise, and the OCV bias's walk: per second, and per |dz| max(1, (bias / 2
        # sigma0)^2) times ocv_drift^2
        self.state_indices = np.array([_index(s) for s in (ib, ik, it, io)])  # as the kernel takes them
        self._constants: StepConstants = (
            lookup._table, lookup._edges, lookup._origin,
            np.ascontiguousarray(-model.eta / (3600.0 * model.capacity_ah), dtype=np.float64),
            np.array([q, lo, hi], dtype=np.float64), self.state_indices,
            np.array([nz.voltage_sigma_v**2, nz.current_sigma_a, ocv_rw**2, ocv_drift**2,
                      ocv_drift**2 * (0.5 / max(ocv_sigma, 1e-6)) ** 2]),
        )
        # the step's currents, one per filter (a single value is spread over all)
        self._i_prev, self._i_now = np.zeros(n), np.zeros(n)
        self._normalized = np.zeros(n)
        self._variance = np.zeros(n)
        self._no_siblings: Siblings = (np.zeros(n), 1.0, 1.0, np.zeros(n, bool), np.zeros(n, bool))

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
        return self._normalized.copy()

    @property
    def innovation_variance(self) -> np.ndarray:
        """The last step's innovation variance S (V^2) per filter (0 where no voltage was
        read); with normalized_innovation, each filter's likelihood of the sample."""
        return self._variance.copy()

    def step(self, dt_s: float, current_prev_a: float | np.ndarray,
             current_a: float | np.ndarray, voltage_v: np.ndarray, mask: np.ndarray) -> None:
        """Predict over dt with the previous current held, then fuse the cell voltages.

        Currents are one value for all filters or one per filter (shape (N,)). Where `mask`
        is False the voltage is not read (it may be NaN) and that filter only predicts.
        """
        self._i_prev[...] = current_prev_a
        self._i_now[...] = current_a
        # new arrays, stepped in place: a reference kept from before keeps its values
        x, p = self.x.copy(), self.p.copy()
        step_cells(x, p, float(dt_s), self._i_prev, self._i_now,
                   np.asarray(voltage_v, dtype=np.float64), np.asarray(mask, dtype=np.bool_),
                   self._normalized, self._variance, *self._constants)
        self.x, self.p = x, p

    def step_pack(self, dt_s: float, current_prev_a: float, current_a: float,
                  voltage_v: np.ndarray, mask: np.ndarray, siblings: Siblings | None,
                  readout: np.ndarray) -> tuple[int, int]:
        """`step` as PackEstimator takes it, one current for every filter and float64 and
        bool arrays, with what it reads after the step in the same compiled call
        (battery.ekf_kernel.step_pack: the sibling check where `siblings` is given, each
        filter's SOC and sigma into readout's rows). Returns (the lowest SOC's filter, how
        many were newly found unlike their siblings)."""
        x, p = self.x.copy(), self.p.copy()
        drift, window_s, threshold, found, newly = self._no_siblings if siblings is None \
            else siblings
        weakest, newly_found = step_pack(
            x, p, float(dt_s), float(current_prev_a), float(current_a), voltage_v, mask,
            self._normalized, self._variance, *self._constants, siblings is not None, drift,
            window_s, threshold, found, newly, readout)
        self.x, self.p = x, p
        return weakest, newly_found


def _index(state: int | None) -> int:
    """A state's index as the compiled step takes it (NONE: not estimated)."""
    return NONE if state is None else state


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
