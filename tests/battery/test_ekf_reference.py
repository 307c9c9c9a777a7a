"""The compiled EKF step (issue 14's throughput) against the numpy step, on seeded flights.

`ReferenceCellEkf` is `battery.ekf.CellEkf` as it was at commit 2b93b7a, in numpy, kept
verbatim with its lookup evaluation (`ReferenceLookup`) and its strided-view helper
(`_diagonal`): the oracle of the tests here, and the numpy throughput that
bench/battery_accuracy.py prints beside the compiled step (battery.ekf_kernel). Do not
optimise it; `battery.ekf` is where speed goes. It takes its lookup table from
`battery.ekf.CellLookup`, whose values tests/battery/test_ekf_fast_path.py checks against
`OcvCurve` and `CellModel.ecm_at` directly.

Two more pieces of the update were compiled with it and are kept here as they were, in
numpy and Python, as the oracles of theirs: the SOP's ECM limits (`reference_ecm_limits`,
battery.sop.discharge_limits_from_ecm without a pulse table) and PackEstimator's sibling
check (`reference_drift_from_siblings`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.lib.stride_tricks import as_strided

from battery.cell import CellModel
from battery.ekf import OCV, R0, R1, R2, SLOPE, TAU1, CellLookup, EkfNoise, StateBounds


def _diagonal(a: np.ndarray, row: int, col: int, length: int) -> np.ndarray:
    """A writable view of a[:, row + j, col + j] for j < length (a of shape (N, r, c))."""
    s0, s1, s2 = a.strides
    return as_strided(a[:, row, col:], shape=(a.shape[0], length), strides=(s0, s1 + s2))


class ReferenceLookup(CellLookup):
    """`CellLookup` evaluated as before: the rows' origins and coefficients gathered on
    every call, the polynomials by one matmul."""

    def __init__(self, model: CellModel, points: int = 1) -> None:
        super().__init__(model, points)
        m = model.n * points
        self.coef = np.zeros((m, 9, 4))
        self._column = np.zeros((m, 9, 1))
        self.values = self._column[:, :, 0]
        self._powers_col = np.ones((m, 4, 1))  # [dz^3, dz^2, dz, 1]
        self._p3, self._p2, self._p1 = (self._powers_col[:, k, 0] for k in range(3))

    def evaluate(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        row = self._edges.searchsorted(z, side="right")
        np.subtract(z, self._origin.take(row), out=self._p1)
        np.multiply(self._p1, self._p1, out=self._p2)
        np.multiply(self._p2, self._p1, out=self._p3)
        self._table.take(row + self._base, axis=0, out=self.coef)
        np.matmul(self.coef, self._powers_col, out=self._column)
        return self.values, self.coef


class ReferenceCellEkf:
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
    per-call overhead is the cost: a step is ~45 numpy calls into buffers kept here (see
    `__init__`). `x` and `p` are new arrays after every step (a reference kept from before
    keeps its values); they may be changed in place between steps.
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
        self._k = model.eta / (3600.0 * model.capacity_ah)
        self._neg_k = -self._k
        self._var_v = nz.voltage_sigma_v**2
        self._sigma_i = nz.current_sigma_a

        # the ECM at the step's start SOC (first n points), the OCV at the predicted one
        lookup = self._lookup = ReferenceLookup(model, points=2)
        self._z2 = np.zeros(2 * n)
        self._z_start, self._z_pred = self._z2[:n], self._z2[n:]
        vals = lookup.values
        self._r0, self._r_rc, self._tau = vals[:n, R0], vals[:n, R1:R2 + 1], vals[:n, TAU1:]
        self._dr0_dz = lookup.coef[:n, R0, 2]
        self._ocv, self._slope = vals[n:, OCV], vals[n:, SLOPE]

        # The prediction is one chain of two products, (G @ M) @ R, in buffers kept here:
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
        self._g_rc = _diagonal(g, 0, 0, 2)  # e^(-dt/tau) of both branches
        self._g_b = g[:, :3, n_x]  # B: the response to the current
        self._g_b_rc, self._g_b_z = g[:, :2, n_x], g[:, 2, n_x]
        self._g_offset = None if ib is None else g[:, :3, ib]  # an offset acts like current
        self._g_capacity = None if ik is None else g[:, 2, ik]
        # the OCV bias's process noise: sqrt of its variance rate, rewritten per step
        self._g_q_bias = None if io is None else g[:, io, n_x + 1 + io]
        self._q_bias_t = ocv_rw**2
        self._q_bias_z = ocv_drift**2
        self._half_inv_sigma0 = 0.5 / max(ocv_sigma, 1e-6)
        self._dt = math.nan  # the dt that _m_dt and _k_dt hold
        self._k_dt = self._neg_k

        # H, the measurement's row: dv_t/dv_c = -(1 + theta), the rest written per step
        h = np.zeros((n, n_x))
        h[:, :2] = -1.0
        self._h_col, self._h_row = h[:, :, None], h[:, None, :]
        self._h_vc1, self._h_vc2, self._h_z = h[:, 0], h[:, 1], h[:, 2]
        self._h_offset = None if ib is None else h[:, ib]
        self._h_resistance = None if it is None else h[:, it]
        if io is not None:
            h[:, io] = 1.0  # the OCV bias adds to the voltage
        # the update [P | x] -= K [P H^T | predicted - measured voltage]^T
        w = np.zeros((n, 1, n_x + 1))
        self._w, self._w_pht, self._w_innovation = w, w[:, 0, :n_x], w[:, 0, n_x]
        self._all_measured = np.ones(n, bool).tobytes()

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
        return 1.0 + self._state(self._it, 0.0)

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
        """Added with battery.ekf.CellEkf's (issue 15: PackEstimator compares the cells'
        innovations); not part of the step as it was."""
        return self._w_innovation / np.sqrt(self._s)

    def step(self, dt_s: float, current_prev_a: float | np.ndarray,
             current_a: float | np.ndarray, voltage_v: np.ndarray, mask: np.ndarray) -> None:
        """Predict over dt with the previous current held, then fuse the cell voltages.

        Currents are one value for all filters or one per filter (shape (N,)). Where `mask`
        is False the voltage is not read (it may be NaN) and that filter only predicts.
        """
        x, n, n_x = self.x, self._n, self.n_states
        ib, ik, it = self._ib, self._ik, self._it
        mask = np.asarray(mask, dtype=bool)
        i_prev, i_now = current_prev_a, current_a
        self._m_i[...] = i_prev
        if ib is not None:  # the true currents
            offset = x[:, ib]
            i_prev = i_prev + offset
            i_now = i_now + offset
        if dt_s != self._dt:  # telemetry's time steps repeat
            self._m_dt[...] = dt_s
            self._k_dt = self._neg_k * dt_s
            self._dt = dt_s
        # B's SOC entry, -eta dt / (3600 Q), carries the charge-rate factor 1 + kappa
        k_dt = self._k_dt
        b_z = k_dt if ik is None else k_dt * (1.0 + x[:, ik])
        z = self._z_start
        z[...] = x[:, 2]
        np.add(z, b_z * i_prev, out=self._z_pred)
        self._lookup.evaluate(self._z2)
        r_rc = self._r_rc
        a = np.exp(-dt_s / self._tau)
        self._g_rc[...] = a
        self._g_b_rc[...] = r_rc * (1.0 - a)
        self._g_b_z[...] = b_z
        if ib is not None:
            self._g_offset[...] = self._g_b
        if ik is not None:
            np.multiply(k_dt, i_prev, out=self._g_capacity)
        io = self._io
        if io is not None:  # the OCV error may change as much as the SOC moves
            # ... and more where the curve has shown itself wrong: a bias already beyond
            # twice its prior says the table is not this cell's, so its shape is doubted
            # as much (the drift's variance grows with (bias / 2 sigma0)^2)
            wrong = np.maximum(1.0, (x[:, io] * self._half_inv_sigma0) ** 2)
            np.sqrt(self._q_bias_t + self._q_bias_z * wrong * np.abs(b_z * i_prev) / dt_s,
                    out=self._g_q_bias)
        self._m_p[...] = self.p
        self._m_x[...] = x
        pred = self._g @ self._m @ self._r  # [P | x] predicted
        pred[:, 2, n_x] = self._z_pred
        p, x_new = pred[:, :, :n_x], pred[:, :, n_x]

        r0 = self._r0
        drop = x_new[:, 0] + x_new[:, 1] + r0 * i_now  # the voltage drop at nominal resistance
        if it is None:
            scale, scaled_r0 = 1.0, r0
        else:
            scale = 1.0 + x_new[:, it]
            np.negative(scale, out=self._h_vc1)
            self._h_vc2[...] = self._h_vc1
            scaled_r0 = scale * r0
            np.negative(drop, out=self._h_resistance)
        np.subtract(self._slope, scale * i_now * self._dr0_dz, out=self._h_z)
        if ib is not None:
            np.negative(scaled_r0, out=self._h_offset)
        r = self._var_v + (scaled_r0 * self._sigma_i) ** 2
        predicted = self._ocv - scale * drop if io is None else self._ocv + x_new[:, io] - scale * drop
        np.subtract(predicted, voltage_v, out=self._w_innovation)
        pht = p @ self._h_col
        self._w_pht[...] = pht[:, :, 0]
        s = self._h_row @ pht + r.reshape(n, 1, 1)
        self._s = s[:, 0, 0]  # kept (not in the verbatim step) for normalized_innovation
        if mask.tobytes() == self._all_measured:  # the usual case, tested cheaply
            gain = pht * (1.0 / s)
        else:  # zero gain where nothing was measured, and the voltage (maybe NaN) unused
            self._w_innovation[~mask] = 0.0
            gain = pht * (mask.reshape(n, 1, 1) / s)
        pred -= gain @ self._w
        self._project(x_new, p)
        self.x, self.p = x_new, p

    def _project(self, x: np.ndarray, p: np.ndarray) -> None:
        """Move a state that left its physical range back onto the bound, and the states
        correlated with it along (estimate projection, Simon & Chia 2002: x -= P e_j
        (x_j - bound) / P_jj), so that e.g. a SOC held at 1 keeps what the measurement said
        in the OCV bias instead of losing it. The covariance is kept."""
        out = np.less(x, self._lo)
        out |= np.greater(x, self._hi)
        if not out.any():  # the usual case: three cheap calls
            return
        for j in np.flatnonzero(out.any(axis=0)):
            excess = x[:, j] - np.clip(x[:, j], self._lo[j], self._hi[j])
            pjj = p[:, j, j]
            x -= p[:, :, j] * np.where(pjj > 0.0, excess / np.where(pjj > 0.0, pjj, 1.0), 0.0)[:, None]
        np.clip(x, self._lo, self._hi, out=x)  # exactly on the bounds (and any other state)




def reference_ecm_limits(q, eta, z, z_sigma, v_c1, v_c2, ocv_v, r0, r1, c1, r2, c2, *, c_rate,
                         v_min_v, v_max_v, z_min, horizon_s, soc_limit, resistance_factor):
    """battery.sop.discharge_limits_from_ecm's ECM path as it was in numpy (commit 0a5621e):
    (cell limits (3, N), the binding row per cell, weakest cell, pack current, pack power)."""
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
    return limits, which, weakest, i_pack, max(min(p_rated, p_sum), 0.0)


def reference_drift_from_siblings(r, measured, unlike, found, a, threshold):
    """PackEstimator._compare_siblings as it was in Python (commit 0a5621e), without the
    refilter: the cells found unlike their siblings this step, in order."""
    read = sorted(x for x, m in zip(r, measured, strict=True) if m)
    n = len(read)
    if n < 3:  # with two cells, which one is unlike the other?
        return []
    median = read[n // 2] if n % 2 else 0.5 * (read[n // 2 - 1] + read[n // 2])
    newly = []
    for k, (x, m) in enumerate(zip(r, measured, strict=True)):
        unlike[k] += a * ((x - median if m else 0.0) - unlike[k])
        if abs(unlike[k]) > threshold and not found[k]:
            newly.append(k)
            found[k] = True
    return newly


# -- the compiled step against the reference ---------------------------------------------------

import dataclasses  # noqa: E402  (the tests below; the reference above needs nothing else)

import pytest  # noqa: E402

from battery.ekf import CellEkf  # noqa: E402
from battery.estimator import PackEstimate, PackEstimator  # noqa: E402
from battery.evaluation import SensorNoise, telemetry  # noqa: E402
from battery.flights import power_profile  # noqa: E402
from battery.pack import Pack, load_pack_spec  # noqa: E402
from battery.simulate import simulate_power_trace  # noqa: E402

SENSOR = SensorNoise(cell_voltage_sigma_v=0.005, current_sigma_a=0.1, current_bias_a=0.2,
                     drop_fraction=0.2)
# (resistance, offset, capacity, ocv_bias): the paper's filter, each state alone,
# run_batch's, PackEstimator's default
CONFIGS = [(False, False, False, False), (True, False, False, False),
           (False, True, False, False), (False, False, True, False),
           (False, False, False, True), (True, True, True, False), (True, True, True, True)]


@pytest.fixture(scope="module")
def spec():
    return load_pack_spec()


def _flight(spec, seed: int, minutes: float = 4.0, packs: int = 1) -> list[tuple]:
    """Inputs of a seeded cruise with 20 % of the samples lost, `packs` packs side by side
    (each its own current): (dt, previous current, current, cell voltages, mask) per step.
    The first pack's cell 2 is weak (its capacity and resistance states have something to
    find) and one cell in ten goes unmeasured (NaN) at random."""
    rng = np.random.default_rng(seed)
    volts, amps, rows = [], [], None
    for j in range(packs):
        t, power = power_profile("cruise", minutes, seed=seed + j)
        pack = Pack(spec, seed=seed + j, initial_soc=0.95)
        if j == 0:
            pack.weaken_cell(2, capacity_factor=0.8, resistance_factor=1.3)
        trace = simulate_power_trace(spec, t, power, pack=pack)
        rows, samples = telemetry(trace, SENSOR, seed + j, rows=rows)
        volts.append(np.array([m.cell_voltages_v for m in samples]))
        amps.append(np.array([m.current_a for m in samples]))
    t_s = trace.t_s[rows]
    v = np.concatenate(volts, axis=1)
    i = np.repeat(np.stack(amps, axis=1), spec.ns, axis=1) if packs > 1 else amps[0]
    mask = rng.random(v.shape) > 0.1
    v = np.where(mask, v, np.nan)
    dt = np.diff(t_s)
    return [(float(dt[k - 1]), i[k - 1], i[k], v[k], mask[k]) for k in range(1, len(t_s))]


def _same(compiled, ref, where: str) -> None:
    np.testing.assert_allclose(compiled.x, ref.x, rtol=1e-9, atol=1e-12, err_msg=where)
    np.testing.assert_allclose(compiled.normalized_innovation, ref.normalized_innovation, rtol=1e-9,
                               atol=1e-9, err_msg=where)
    scale = np.sqrt(np.abs(np.einsum("nii->ni", ref.p)))  # each state's sigma
    np.testing.assert_allclose(compiled.p, ref.p, rtol=0.0,
                               atol=1e-9 * (scale[:, :, None] * scale[:, None, :]).max(),
                               err_msg=where)


@pytest.mark.parametrize("states", CONFIGS)
def test_the_compiled_step_equals_the_reference_on_a_seeded_flight(spec, states):
    model = spec.cell_model()
    soc0, sigma0 = np.full(spec.ns, 0.65), np.full(spec.ns, 0.3)  # 30 % low
    compiled = CellEkf(model, soc0, sigma0, None, *states)
    ref = ReferenceCellEkf(model, soc0, sigma0, None, *states)
    for k, (dt, i_prev, i, v, mask) in enumerate(_flight(spec, seed=3)):
        compiled.step(dt, i_prev, i, v, mask)
        ref.step(dt, i_prev, i, v, mask)
        _same(compiled, ref, f"step {k}")
    assert compiled.state_names == ref.state_names


def test_many_packs_with_their_own_currents_filtered_together(spec):
    flight = _flight(spec, seed=5, minutes=2.0, packs=3)
    model = spec.cell_model().subset(np.zeros(3 * spec.ns, dtype=int))
    soc0, sigma0 = np.full(model.n, 0.7), np.full(model.n, 0.3)
    compiled = CellEkf(model, soc0, sigma0, None, True, True, True, True)
    ref = ReferenceCellEkf(model, soc0, sigma0, None, True, True, True, True)
    for k, (dt, i_prev, i, v, mask) in enumerate(flight):
        compiled.step(dt, i_prev, i, v, mask)
        ref.step(dt, i_prev, i, v, mask)
        _same(compiled, ref, f"step {k}")


def test_irregular_timestamps_every_step_a_new_dt(spec):
    """A log whose time steps never repeat (the filter keeps a few dts' constants)."""
    model = spec.cell_model()
    rng = np.random.default_rng(2)
    flight = _flight(spec, seed=4, minutes=1.0)
    compiled = CellEkf(model, np.full(4, 0.9), np.full(4, 0.1), None, True, True, True, True)
    ref = ReferenceCellEkf(model, np.full(4, 0.9), np.full(4, 0.1), None, True, True, True, True)
    for k, (_, i_prev, i, v, mask) in enumerate(flight):
        dt = float(rng.uniform(0.05, 0.3))
        compiled.step(dt, i_prev, i, v, mask)
        ref.step(dt, i_prev, i, v, mask)
        _same(compiled, ref, f"step {k}")
    assert len(flight) > 100


def test_states_held_on_their_bounds_are_projected_alike(spec):
    """Voltages no cell with this current would show (bench/battery_accuracy.py's throughput
    input): the capacity, offset and resistance states run into their bounds and the
    projection acts on most steps."""
    model = spec.cell_model()
    rng = np.random.default_rng(0)
    compiled = CellEkf(model, np.full(4, 0.8), np.full(4, 0.3), None, True, True, True, True)
    ref = ReferenceCellEkf(model, np.full(4, 0.8), np.full(4, 0.3), None, True, True, True, True)
    on_bound = 0
    for k in range(1500):
        v = 3.9 + 0.005 * rng.standard_normal(4)
        compiled.step(0.1, 15.0, 15.0, v, np.ones(4, bool))
        ref.step(0.1, 15.0, 15.0, v, np.ones(4, bool))
        _same(compiled, ref, f"step {k}")
        on_bound += bool(np.any((compiled.x == compiled._lo) | (compiled.x == compiled._hi)))
    assert on_bound > 500


@pytest.mark.parametrize("start", ["given SOC, 30 % low", "first voltage, under load"])
def test_the_pack_estimator_publishes_the_same_estimates(spec, start, monkeypatch):
    """The whole update (parsing, filter, SOP, the published estimate) with the compiled step
    and with the reference one, on the same telemetry."""
    t, power = power_profile("aggressive", 4.0, seed=7)
    trace = simulate_power_trace(spec, t, power, seed=7, initial_soc=0.9)
    _, samples = telemetry(trace, SENSOR, 7)
    if start == "first voltage, under load":
        samples = [m for m in samples if m.t_s >= 60.0]
        kwargs = {}
    else:
        kwargs = {"initial_soc": 0.6, "initial_soc_sigma": 0.3}
    compiled = PackEstimator(spec, **kwargs)
    compiled_estimates = [compiled.update(m) for m in samples]
    import battery.estimator

    monkeypatch.setattr(battery.estimator, "CellEkf", ReferenceCellEkf)
    ref = PackEstimator(spec, **kwargs)
    for k, (m, got) in enumerate(zip(samples, compiled_estimates, strict=True)):
        want = ref.update(m)
        assert got.cell_soc == pytest.approx(want.cell_soc, rel=1e-9, abs=1e-12), k
        assert got.cell_sigma == pytest.approx(want.cell_sigma, rel=1e-9, abs=1e-12), k
        assert got.sop_power_w == pytest.approx(want.sop_power_w, rel=1e-9), k
        assert (got.weakest_cell, got.sop_limit, got.flags) == (
            want.weakest_cell, want.sop_limit, want.flags)
    assert isinstance(ref.filter, ReferenceCellEkf) and type(compiled.filter) is CellEkf
    # the estimates were made without the dataclass's __init__: the same records it makes
    last = compiled_estimates[-1]
    names = [f.name for f in dataclasses.fields(PackEstimate)]
    assert sorted(vars(last)) == sorted(names)
    assert last == PackEstimate(**{n: getattr(last, n) for n in names})


@pytest.mark.parametrize("soc_limit", ["paper", "horizon"])
def test_the_compiled_sop_limits_equal_the_numpy_ones(spec, soc_limit):
    """Random cell states (empty and full cells, high and low voltage limits, cells with no
    SOC margin) through the compiled limits and the numpy ones."""
    from battery.ekf import C1, C2, R0, R1, R2
    from battery.sop import LIMIT_NAMES, discharge_limits_from_ecm

    rng = np.random.default_rng(11)
    n = 6
    model = spec.cell_model().subset(np.arange(n) % spec.ns)
    bound = {"c_rate": 0, "soc": 0, "voltage": 0}
    for k in range(300):
        z = rng.uniform(0.0, 1.0, n)
        z[k % n] = 0.0 if k % 3 == 0 else z[k % n]  # a cell with no SOC margin
        sigma = rng.uniform(0.0, 0.05, n)
        v1, v2 = rng.uniform(0.0, 0.1, n), rng.uniform(0.0, 0.05, n)
        ocv = rng.uniform(3.3, 4.2, n)
        rf = rng.uniform(0.5, 2.0, n)
        v_min = rng.uniform(3.0, 3.8, n)
        values = CellLookup(model).evaluate(z)[0]
        args = (model.capacity_ah, model.eta, z, sigma, v1, v2, ocv, values[:, R0],
                values[:, R1], values[:, C1], values[:, R2], values[:, C2])
        kw = {"c_rate": float(rng.uniform(0.2, 15.0)), "v_min_v": v_min,
              "v_max_v": np.full(n, 4.2), "z_min": 0.05, "horizon_s": float(rng.uniform(2, 30)),
              "soc_limit": soc_limit, "resistance_factor": rf}
        got = discharge_limits_from_ecm(*args, **kw)
        limits, which, weakest, i_pack, power = reference_ecm_limits(*args, **kw)
        np.testing.assert_allclose(got.cell_current_a, limits[which, np.arange(n)], rtol=1e-12)
        assert got.cell_limit == tuple(LIMIT_NAMES[j] for j in which)
        assert (got.weakest_cell, got.limit) == (weakest, LIMIT_NAMES[which[weakest]])
        assert got.current_a == pytest.approx(i_pack, rel=1e-12)
        assert got.power_w == pytest.approx(power, rel=1e-12, abs=1e-12)
        for name in got.cell_limit:
            bound[name] += 1
    # each limit bound cells somewhere (the C-rate one only with the horizon SOC limit: the
    # paper's SOC limit is the C-rate one times a margin below 1)
    assert bound["soc"] > 50 and bound["voltage"] > 50, bound
    assert (bound["c_rate"] > 50) == (soc_limit == "horizon"), bound


def test_the_compiled_sibling_check_equals_the_python_one():
    """Innovations of 5 cells with cells unmeasured at random (some steps fewer than three
    measured, where nothing is compared), one cell drifting apart, then another."""
    from battery.ekf_kernel import drift_from_siblings

    rng = np.random.default_rng(5)
    n = 5
    drift, found, newly = np.zeros(n), np.zeros(n, bool), np.zeros(n, bool)
    ref_drift, ref_found = [0.0] * n, [False] * n
    events = []
    for k in range(2000):
        r = rng.standard_normal(n)
        r[1] += 0.6 if k > 300 else 0.0
        r[3] -= 0.8 if k > 1200 else 0.0
        measured = rng.random(n) > (0.6 if k % 50 == 0 else 0.1)
        a = float(rng.uniform(0.002, 0.01))
        count = drift_from_siblings(r, measured, drift, a, 0.25, found, newly)
        want = reference_drift_from_siblings(r.tolist(), measured.tolist(), ref_drift, ref_found,
                                             a, 0.25)
        assert list(np.flatnonzero(newly)) == want and count == len(want), k
        np.testing.assert_allclose(drift, ref_drift, rtol=1e-12, atol=1e-15, err_msg=str(k))
        events += [(k, c) for c in want]
    assert [c for _, c in events] == [1, 3]  # both drifting cells, once each
