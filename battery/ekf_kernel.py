"""The cell filters' step compiled with numba: one call steps every cell of `CellEkf`.

For one 4-cell pack the step's arithmetic is a few thousand flops; as numpy calls on
arrays of 4 it was ~60 calls of ~1 us, whatever the number of cells. Compiled, the whole
step is one call whose cost is the arithmetic (and ~2 us of argument passing).

The functions are compiled when this module is imported, for the one signature
`CellEkf` calls them with (no compile on a live sample), and cached on disk; IEEE as
numpy, so the step gives the numpy step's numbers to rounding
(tests/battery/test_ekf_reference.py). See battery.compiled for both, and docs/battery.md
for the measured cold and warm costs. Numba's generic array routines (np.sort,
np.searchsorted, array-to-array copies) are written out as loops where they made the
first compile seconds longer.

`step_pack` is PackEstimator's whole per-sample work on a CellEkf (the step, the sibling
check, what the estimate reads) and `sop_inputs` what its SOP reads of the filter, each one
call a sample or a second; the SOP's cell and pack limits (battery.sop) are here too, and
`discharge` is gcs.decision.usable's constant-power discharge on the same table: they live
here because they call table_row, polynomial and each other, and numba's cache of a
function is not renewed when a compiled function it calls changes in another file.
"""

from __future__ import annotations

import math

import numpy as np

from battery.compiled import compiled

# the polynomial rows of a CellLookup table, each evaluated at [dz^3, dz^2, dz, 1]
OCV, SLOPE, R0, R1, R2, C1, C2, TAU1, TAU2 = range(9)
# the states every CellEkf has (the optional ones follow, at indices given per filter)
V_C1, V_C2, SOC = 0, 1, 2
NONE = -1  # the index of a state the filter does not estimate

# x (N, n) and P (N, n, n): the filter's own arrays, C-contiguous; the inputs of a step may
# be any float64 / bool vector (layout A), e.g. a row of a recorded array
STEP_SIGNATURE = (
    "void(float64[:, ::1], float64[:, :, ::1], float64, float64[::1], float64[::1], "
    "float64[:], boolean[:], float64[::1], float64[::1], "
    "float64[:, :, ::1], float64[::1], float64[::1], float64[::1], float64[:, ::1], int64[::1], "
    "float64[::1])"
)
# what step_cells takes after its inputs, in its order (CellEkf makes it once): the table
# (table, edges, origin), -eta / (3600 Q) per cell, per state its random walk per second and
# bounds (rows q, lo, hi), the optional states' indices and the noises (entries below). Few
# arrays rather than 16 arguments: numba's dispatch costs ~0.2 us an argument, on every step
StepConstants = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                      np.ndarray]
# the entries of StepConstants' `states` and `noises`
OFFSET, CAPACITY, RESISTANCE, OCV_BIAS = range(4)
VOLTAGE_VAR, CURRENT_SIGMA, BIAS_RW_VAR, BIAS_SOC_VAR, BIAS_SOC_VAR_WRONG = range(5)
SIBLINGS_SIGNATURE = ("int64(float64[::1], boolean[:], float64[::1], float64, float64, "
                      "boolean[::1], boolean[::1])")
EVALUATE_SIGNATURE = ("void(float64[:, :, ::1], float64[::1], float64[::1], int64, "
                      "float64[::1], float64[:, ::1], float64[:, :, ::1])")


@compiled()
def table_row(edges: np.ndarray, origin: np.ndarray, z: float) -> tuple[int, float]:
    """The table interval of SOC z (row 0 below the grid, the last row above it) and z's
    distance from the interval's left end (see CellLookup).

    np.searchsorted(edges, z, side="right") written out (NaN last, as numpy sorts it):
    numba's generic one adds ~0.6 s to the first compile."""
    lo, hi = 0, edges.size
    while lo < hi:
        mid = (lo + hi) // 2
        if z < edges[mid]:
            hi = mid
        else:
            lo = mid + 1
    return lo, z - origin[lo]


@compiled()
def polynomial(coef: np.ndarray, dz: float) -> float:
    """coef . [dz^3, dz^2, dz, 1]: one row of the table at distance dz from its origin."""
    dz2 = dz * dz
    return float(coef[0] * (dz2 * dz) + coef[1] * dz2 + coef[2] * dz + coef[3])


@compiled(EVALUATE_SIGNATURE)
def evaluate_table(table: np.ndarray, edges: np.ndarray, origin: np.ndarray, n_cells: int,
                   z: np.ndarray, values: np.ndarray, coef: np.ndarray) -> None:
    """CellLookup.evaluate: every row at z[k] for cell k % n_cells, into values (m, 9),
    and the interval's coefficients into coef (m, 9, 4)."""
    rows = origin.size
    for k in range(z.size):
        row, dz = table_row(edges, origin, z[k])
        piece = table[(k % n_cells) * rows + row]
        for r in range(piece.shape[0]):
            for j in range(piece.shape[1]):
                coef[k, r, j] = piece[r, j]
            values[k, r] = polynomial(piece[r], dz)


@compiled()
def predicted_covariance(f: np.ndarray, p: np.ndarray, b: np.ndarray, current_var: float,
                         q: np.ndarray, out: np.ndarray, fp: np.ndarray) -> None:
    """out = F P F^T + var_i B B^T + diag(q): the prior's doubt carried over the step, the
    current sensor's noise entering through B, the states' random walks (fp: room for F P,
    allocated once per step rather than per cell)."""
    n = p.shape[0]
    for i in range(n):
        for j in range(n):
            fp[i, j] = 0.0
    for i in range(n):
        for k in range(n):
            if f[i, k] != 0.0:  # F is the identity but for a few entries
                for j in range(n):
                    fp[i, j] += f[i, k] * p[k, j]
    # (F P) F^T: a column of it whose row of F is the identity's is F P's own column (the
    # full sum would add only zeros to it); one test per row, not one per term (a branch in
    # the sum's loop made the step slower)
    for j in range(n):
        identity = True
        for k in range(n):
            if f[j, k] != (1.0 if k == j else 0.0):
                identity = False
        if identity:
            for i in range(n):
                out[i, j] = fp[i, j]
        else:
            for i in range(n):
                acc = 0.0
                for k in range(n):
                    acc += fp[i, k] * f[j, k]
                out[i, j] = acc
    for i in range(n):
        for j in range(n):
            out[i, j] += current_var * b[i] * b[j]
        out[i, i] += q[i]


@compiled()
def fuse_voltage(x: np.ndarray, p: np.ndarray, h: np.ndarray, innovation: float,
                 variance: float, pht: np.ndarray) -> float:
    """The scalar measurement update of one cell in place (innovation = predicted minus
    measured voltage); returns the innovation's variance S = H P H^T + R (pht: room for
    P H^T)."""
    n = x.size
    for i in range(n):
        pht[i] = 0.0
    for i in range(n):
        for j in range(n):
            pht[i] += p[i, j] * h[j]
    s = 0.0
    for i in range(n):
        s += h[i] * pht[i]
    s += variance
    inv_s = 1.0 / s
    for i in range(n):
        gain = pht[i] * inv_s
        x[i] -= gain * innovation
        for j in range(n):
            p[i, j] -= gain * pht[j]
    return s


@compiled()
def clip(value: float, lo: float, hi: float) -> float:
    """np.clip of one value (NaN stays NaN, as in numpy; Python's min and max would not)."""
    return float(np.minimum(np.maximum(value, lo), hi))


@compiled()
def project_onto_bounds(x: np.ndarray, p: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
    """Move every state that left [lo, hi] back onto its bound, and the states correlated
    with it along (estimate projection, Simon & Chia 2002: x -= P e_j (x_j - bound) / P_jj),
    so that e.g. a SOC held at 1 keeps what the measurement said in the OCV bias instead of
    losing it; then clip every state exactly onto the bounds. The covariance is kept.

    The states projected are those outside in any cell, in index order, as the numpy step
    did for all cells at once (a projection may move another state of the same cell)."""
    n_cells, n = x.shape
    outside = np.zeros(n, np.bool_)
    any_outside = False
    for c in range(n_cells):
        for j in range(n):
            if x[c, j] < lo[j] or x[c, j] > hi[j]:
                outside[j] = any_outside = True
    if not any_outside:
        return  # the usual case
    for c in range(n_cells):
        for j in range(n):
            if not outside[j]:
                continue
            excess = x[c, j] - clip(x[c, j], lo[j], hi[j])
            pjj = p[c, j, j]
            ratio = excess / pjj if pjj > 0.0 else 0.0
            for i in range(n):
                x[c, i] -= p[c, i, j] * ratio
        for j in range(n):
            x[c, j] = clip(x[c, j], lo[j], hi[j])


@compiled(STEP_SIGNATURE)
def step_cells(x: np.ndarray, p: np.ndarray, dt: float, current_prev: np.ndarray,
               current_now: np.ndarray, voltage: np.ndarray, measured: np.ndarray,
               normalized_innovation: np.ndarray, innovation_variance: np.ndarray,
               table: np.ndarray, edges: np.ndarray, origin: np.ndarray,
               neg_k: np.ndarray, per_state: np.ndarray, states: np.ndarray,
               noises: np.ndarray) -> None:
    """One CellEkf step of every cell, x and P in place (see CellEkf for the states).

    Predict over dt with the previous current held, fuse the cell's voltage where
    `measured`, project onto [lo, hi] (step_pack: the same with what the estimator reads). The measured currents are per cell;
    normalized_innovation gets each cell's innovation over its sigma and
    innovation_variance its variance S (both 0 where not measured). The filter's constants
    follow (StepConstants): its CellLookup table (table, edges, origin), neg_k = -eta /
    (3600 Q) per cell, the states' random-walk variances per second and bounds (per_state's
    rows q, lo, hi), the optional states' indices (`states`: offset, capacity, resistance,
    ocv_bias; NONE: absent), the voltage's and the current's noise; the OCV bias walks
    bias_rw_var per second plus, per |dz| of SOC moved, max(bias_soc_var,
    bias_soc_var_wrong bias^2) (`noises`)."""
    q_rate, lo, hi = per_state[0], per_state[1], per_state[2]
    offset, capacity = states[OFFSET], states[CAPACITY]
    resistance, ocv_bias = states[RESISTANCE], states[OCV_BIAS]
    voltage_var, current_sigma = noises[VOLTAGE_VAR], noises[CURRENT_SIGMA]
    bias_rw_var, bias_soc_var = noises[BIAS_RW_VAR], noises[BIAS_SOC_VAR]
    bias_soc_var_wrong = noises[BIAS_SOC_VAR_WRONG]
    n_cells, n = x.shape
    rows = origin.size
    f = np.empty((n, n))
    b = np.zeros(n)
    q = np.empty(n)
    h = np.empty(n)
    prior = np.empty((n, n))
    fp = np.empty((n, n))
    pht = np.empty(n)
    for c in range(n_cells):
        xc, pc = x[c], p[c]
        true_offset = xc[offset] if offset != NONE else 0.0
        i_prev = current_prev[c] + true_offset
        i_now = current_now[c] + true_offset
        # B's SOC entry, -eta dt / (3600 Q), carries the charge-rate factor 1 + kappa
        k_dt = neg_k[c] * dt
        b_z = k_dt * (1.0 + xc[capacity]) if capacity != NONE else k_dt
        z_start = xc[SOC]
        dz = b_z * i_prev
        z_pred = z_start + dz

        # the ECM at the step's start SOC
        row, d = table_row(edges, origin, z_start)
        ecm = table[c * rows + row]
        r0, r1, r2 = polynomial(ecm[R0], d), polynomial(ecm[R1], d), polynomial(ecm[R2], d)
        a1 = math.exp(-dt / polynomial(ecm[TAU1], d))
        a2 = math.exp(-dt / polynomial(ecm[TAU2], d))
        dr0_dz = ecm[R0, 2]  # the ECM is linear in each interval

        # F (the Jacobian), B (the response to the current), Q (the random walks)
        f[...] = 0.0
        for i in range(n):
            f[i, i] = 1.0
            q[i] = q_rate[i] * dt
        f[V_C1, V_C1], f[V_C2, V_C2] = a1, a2
        b[V_C1], b[V_C2], b[SOC] = r1 * (1.0 - a1), r2 * (1.0 - a2), b_z
        if offset != NONE:  # an offset acts like current
            f[V_C1, offset], f[V_C2, offset], f[SOC, offset] = b[V_C1], b[V_C2], b[SOC]
        if capacity != NONE:  # the bilinear (1 + kappa) i term
            f[SOC, capacity] = k_dt * i_prev
        if ocv_bias != NONE:
            # the OCV error may change as much as the SOC moves, and more where the curve
            # has shown itself wrong: a bias already beyond twice its prior says the table
            # is not this cell's, so its shape is doubted as much
            bias = xc[ocv_bias]
            q[ocv_bias] = (max(bias * bias * bias_soc_var_wrong, bias_soc_var) * abs(dz)
                           + bias_rw_var * dt)
        for i in range(n):  # (not prior[...] = pc: numba's array copy adds ~6 s to the compile)
            for j in range(n):
                prior[i, j] = pc[i, j]
        predicted_covariance(f, prior, b, current_sigma * current_sigma, q, pc, fp)
        xc[V_C1] = a1 * xc[V_C1] + b[V_C1] * i_prev
        xc[V_C2] = a2 * xc[V_C2] + b[V_C2] * i_prev
        xc[SOC] = z_pred

        # the measurement: v = OCV(z) + bias - (1 + theta) (v_c1 + v_c2 + R0(z) i)
        row, d = table_row(edges, origin, z_pred)
        curve = table[c * rows + row]
        ocv, slope = polynomial(curve[OCV], d), polynomial(curve[SLOPE], d)
        drop = xc[V_C1] + xc[V_C2] + r0 * i_now  # at nominal resistance
        scale = 1.0 + xc[resistance] if resistance != NONE else 1.0
        h[...] = 0.0
        h[V_C1] = h[V_C2] = -scale
        h[SOC] = slope - scale * i_now * dr0_dz
        if resistance != NONE:
            h[resistance] = -drop
        if offset != NONE:
            h[offset] = -scale * r0
        predicted = ocv - scale * drop
        if ocv_bias != NONE:
            h[ocv_bias] = 1.0  # the OCV bias adds to the voltage
            predicted = ocv + xc[ocv_bias] - scale * drop
        # the current sensor's noise reaches the voltage through R0
        variance = voltage_var + (scale * r0 * current_sigma) ** 2
        if measured[c]:
            innovation = predicted - voltage[c]
            s = fuse_voltage(xc, pc, h, innovation, variance, pht)
            normalized_innovation[c] = innovation / math.sqrt(s)
            innovation_variance[c] = s
        else:  # the voltage (maybe NaN) is not read: that filter only predicts
            normalized_innovation[c] = 0.0
            innovation_variance[c] = 0.0
    project_onto_bounds(x, p, lo, hi)


@compiled(SIBLINGS_SIGNATURE)
def drift_from_siblings(normalized_innovation: np.ndarray, measured: np.ndarray,
                        drift: np.ndarray, weight: float, threshold: float, found: np.ndarray,
                        newly_found: np.ndarray) -> int:
    """PackEstimator's sibling check (see PackEstimator._compare_siblings): each cell's
    drift, its normalized innovation minus the median of the measured cells' (0 where not
    measured), averaged with `weight` per step; a cell whose |drift| passes `threshold`
    for the first time is marked in `found` and `newly_found`. Returns how many were.
    Fewer than 3 cells measured: nothing is compared (which of two is unlike the other?)."""
    n_cells = drift.size
    read = np.empty(n_cells)  # the measured cells' innovations, in increasing order
    n = 0
    for c in range(n_cells):
        if measured[c]:
            # insertion sort: a pack's few cells (numba's np.sort adds ~3 s to the first compile)
            k = n
            while k > 0 and read[k - 1] > normalized_innovation[c]:
                read[k] = read[k - 1]
                k -= 1
            read[k] = normalized_innovation[c]
            n += 1
    newly_found[:] = False
    if n < 3:
        return 0
    median = read[n // 2] if n % 2 else 0.5 * (read[n // 2 - 1] + read[n // 2])
    count = 0
    for c in range(n_cells):
        apart = normalized_innovation[c] - median if measured[c] else 0.0
        drift[c] += weight * (apart - drift[c])
        if abs(drift[c]) > threshold and not found[c]:
            found[c] = newly_found[c] = True
            count += 1
    return count


# battery.sop's limits (discharge_limits_from_ecm): the estimator refreshes its SOP once a
# second, and as ~25 numpy calls on a pack's few cells the SOP was ~40 us, a tenth of every
# sample's budget
@compiled("void(" + "float64[:], float64, " + "float64[:], " * 12
          + "float64, float64, float64, boolean, float64[::1], float64[::1], float64[:, ::1])")
def cell_limits(q: np.ndarray, eta: float, z: np.ndarray, z_sigma: np.ndarray,
                v_c1: np.ndarray, v_c2: np.ndarray, ocv_v: np.ndarray, r0: np.ndarray,
                r1: np.ndarray, c1: np.ndarray, r2: np.ndarray, c2: np.ndarray,
                resistance_factor: np.ndarray, v_min: np.ndarray, c_rate: float, z_min: float,
                horizon_s: float, paper_soc_limit: bool, emf_h: np.ndarray, r_h: np.ndarray,
                limits: np.ndarray) -> None:
    """Each cell's three current limits (rows of `limits`, as LIMIT_NAMES; the voltage one
    from the ECM), and the EMF and resistance it shows at the end of the horizon."""
    for k in range(z.size):
        e1 = np.exp(-horizon_s / (r1[k] * c1[k]))
        e2 = np.exp(-horizon_s / (r2[k] * c2[k]))
        emf_h[k] = ocv_v[k] - v_c1[k] * e1 - v_c2[k] * e2  # the RC voltages decay
        r_h[k] = (r0[k] + r1[k] * (1.0 - e1) + r2[k] * (1.0 - e2)) * resistance_factor[k]
        limits[0, k] = c_rate * q[k]
        margin = np.maximum(z[k] - 3.0 * z_sigma[k] - z_min, 0.0)
        if paper_soc_limit:
            limits[1, k] = margin * c_rate * q[k]
        else:
            limits[1, k] = margin * 3600.0 * q[k] / (eta * horizon_s)
        limits[2, k] = np.maximum((emf_h[k] - v_min[k]) / r_h[k], 0.0)


@compiled()
def first_lowest(values: np.ndarray) -> int:
    """np.argmin (the first of equal values; the first NaN if there is one) written out:
    numba's own adds ~0.4 s per array layout to the first compile."""
    best = 0
    for i in range(1, values.size):
        if values[best] != values[best]:
            break
        if values[i] < values[best] or values[i] != values[i]:
            best = i
    return best


@compiled("int64(float64[:, ::1], int64[::1], float64[::1])")
def binding_limits(limits: np.ndarray, which: np.ndarray, cell_i: np.ndarray) -> int:
    """Per cell the limit that binds (its row, the first of equal ones) and its current;
    returns the weakest cell, the one whose current is the lowest (the first of equal)."""
    for k in range(cell_i.size):
        which[k] = first_lowest(limits[:, k])
        cell_i[k] = limits[which[k], k]
    return first_lowest(cell_i)



@compiled()
def numpy_sum(a: np.ndarray) -> float:
    """np.sum of a float64 vector in numpy's order (pairwise: 8 partial sums, then the
    rest), so that a compiled sum gives numpy's last bit; exactly numpy's up to 128 values
    (beyond, numpy splits into halves first: within rounding)."""
    n = a.size
    if n < 8:
        total = 0.0
        for i in range(n):
            total += a[i]
        return total
    r = np.empty(8)
    for j in range(8):
        r[j] = a[j]
    for i in range(8, n - n % 8, 8):
        for j in range(8):
            r[j] += a[i + j]
    total = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    for i in range(n - n % 8, n):
        total += a[i]
    return float(total)


@compiled("Tuple((float64, float64, int64))(float64[:, ::1], int64[::1], float64[::1], float64[::1], "
          "float64[::1], float64[::1], float64[::1], boolean)")
def pack_limits(limits: np.ndarray, which: np.ndarray, cell_i: np.ndarray, emf_h: np.ndarray,
                r_h: np.ndarray, v_max: np.ndarray, v_t: np.ndarray,
                v_t_given: bool) -> tuple[float, float, int]:
    """battery.sop.discharge_limits_from_ecm's pack limits from its cells' (cell_limits):
    binding_limits into which and cell_i, the pack current (the weakest cell's), each cell's
    voltage at the horizon (v_t: the ECM's, emf_h - r_h i, unless `v_t_given`) and the pack
    power, min(N min_k(v_max_k C_rate Q_k), sum_k i v_t,k) and at least 0, as numpy and
    Python gave them. Returns (the pack current, the pack power, the weakest cell)."""
    n = cell_i.size
    weakest = binding_limits(limits, which, cell_i)
    i_pack = cell_i[weakest]
    power = np.empty(n)
    rated = v_max[0] * limits[0, 0]
    for k in range(n):
        if not v_t_given:
            v_t[k] = emf_h[k] - r_h[k] * i_pack
        power[k] = i_pack * v_t[k]
        rated = np.minimum(rated, v_max[k] * limits[0, k])  # NaN wins, as in np.min
    p_sum = numpy_sum(power)
    p_rated = n * rated
    pack = p_sum if p_sum < p_rated else p_rated  # Python's min(p_rated, p_sum)
    return i_pack, 0.0 if 0.0 > pack else pack, weakest  # and max(pack, 0.0)


# step_pack: a CellEkf step as PackEstimator takes it (one current for every cell), and
# PackEstimator's sibling check: (drift, window s, threshold, found, newly found)
Siblings = tuple[np.ndarray, float, float, np.ndarray, np.ndarray]
PACK_SIGNATURE = (
    "UniTuple(int64, 2)(float64[:, ::1], float64[:, :, ::1], float64, float64, float64, "
    "float64[:], boolean[:], float64[::1], float64[::1], "
    "float64[:, :, ::1], float64[::1], float64[::1], float64[::1], float64[:, ::1], int64[::1], "
    "float64[::1], boolean, float64[::1], float64, float64, boolean[::1], boolean[::1], "
    "float64[:, ::1])"
)


@compiled(PACK_SIGNATURE)
def step_pack(x: np.ndarray, p: np.ndarray, dt: float, current_prev: float, current_now: float,
              voltage: np.ndarray, measured: np.ndarray, normalized_innovation: np.ndarray,
              innovation_variance: np.ndarray, table: np.ndarray, edges: np.ndarray,
              origin: np.ndarray, neg_k: np.ndarray, per_state: np.ndarray, states: np.ndarray,
              noises: np.ndarray, compare: bool, drift: np.ndarray, window_s: float,
              threshold: float, found: np.ndarray, newly_found: np.ndarray,
              readout: np.ndarray) -> tuple[int, int]:
    """PackEstimator's per-sample work on a CellEkf in one call (each call from Python costs
    more than a pack's arithmetic): step_cells with one current for every cell; where
    `compare`, drift_from_siblings with the weight dt / window_s (at most 1); then what the
    estimate publishes, each cell's SOC and its sigma (rows of `readout`). Returns (the
    weakest cell, as np.argmin of the SOCs; how many cells were newly found unlike their
    siblings: the caller filters those again, so its readout is then stale)."""
    n_cells = x.shape[0]
    i_prev = np.empty(n_cells)
    i_now = np.empty(n_cells)
    for c in range(n_cells):
        i_prev[c], i_now[c] = current_prev, current_now
    step_cells(x, p, dt, i_prev, i_now, voltage, measured, normalized_innovation,
               innovation_variance, table, edges, origin, neg_k, per_state, states, noises)
    newly = 0
    if compare:
        newly = drift_from_siblings(normalized_innovation, measured, drift,
                                    min(1.0, dt / window_s), threshold, found, newly_found)
    for c in range(n_cells):
        readout[0, c] = x[c, SOC]
        readout[1, c] = np.sqrt(np.maximum(p[c, SOC, SOC], 0.0))
    return first_lowest(readout[0]), newly


# sop_inputs: the rows it writes, each a value per cell
SOP_Z, SOP_SIGMA, SOP_V_C1, SOP_V_C2, SOP_OCV, SOP_R0, SOP_R1, SOP_C1, SOP_R2, SOP_C2, \
    SOP_RESISTANCE_FACTOR, SOP_CURRENT = range(12)
SOP_ROWS = 12
SOP_INPUTS_SIGNATURE = ("void(float64[:, ::1], float64[:, :, ::1], float64, float64[:, :, ::1], "
                        "float64[::1], float64[::1], int64[::1], float64[:, ::1])")


@compiled(SOP_INPUTS_SIGNATURE)
def sop_inputs(x: np.ndarray, p: np.ndarray, current: float, table: np.ndarray,
               edges: np.ndarray, origin: np.ndarray, states: np.ndarray, out: np.ndarray) -> None:
    """What battery.sop.discharge_limits_from_ecm takes of a CellEkf's cells (x, P, the
    measured current; their table and their optional states' indices as step_cells takes
    them), as rows of `out` (SOP_Z...): SOC and sigma, the physical RC voltages, the OCV the
    filter believes (the table's plus its bias), the table's R0, R1, C1, R2, C2 at the SOC,
    the resistance factor and the true current (measured plus offset). One call for what
    were ~20 numpy calls of CellEkf's properties and the lookup, once a second."""
    offset, resistance, ocv_bias = states[OFFSET], states[RESISTANCE], states[OCV_BIAS]
    rows = origin.size
    for c in range(x.shape[0]):
        z = x[c, SOC]
        rf = 1.0 + x[c, resistance] if resistance != NONE else 1.0
        row, d = table_row(edges, origin, z)
        piece = table[c * rows + row]
        out[SOP_Z, c] = z
        out[SOP_SIGMA, c] = np.sqrt(np.maximum(p[c, SOC, SOC], 0.0))
        out[SOP_V_C1, c] = x[c, V_C1] * rf
        out[SOP_V_C2, c] = x[c, V_C2] * rf
        ocv = polynomial(piece[OCV], d)
        out[SOP_OCV, c] = ocv + x[c, ocv_bias] if ocv_bias != NONE else ocv + 0.0
        out[SOP_R0, c] = polynomial(piece[R0], d)
        out[SOP_R1, c] = polynomial(piece[R1], d)
        out[SOP_C1, c] = polynomial(piece[C1], d)
        out[SOP_R2, c] = polynomial(piece[R2], d)
        out[SOP_C2, c] = polynomial(piece[C2], d)
        out[SOP_RESISTANCE_FACTOR, c] = rf
        out[SOP_CURRENT, c] = current + x[c, offset] if offset != NONE else current + 0.0


# gcs.decision.usable's discharge: energy and time to the end, why it ended and which cell
DISCHARGE_SIGNATURE = (
    "Tuple((float64, float64, int64, int64))(float64[:, :, ::1], float64[::1], float64[::1], "
    "float64[::1], float64[::1], float64, float64[::1], float64[::1], float64[::1], "
    "float64[::1], float64[::1], float64[::1], float64, float64, float64, float64, float64, "
    "float64)"
)
# why a discharge ended (the cell, where there is one, is returned beside it)
POWER_LIMIT, VOLTAGE_FLOOR, SOC_FLOOR, TIME_BOUND = range(4)


@compiled(DISCHARGE_SIGNATURE)
def discharge(table: np.ndarray, edges: np.ndarray, origin: np.ndarray, soc: np.ndarray,
              sigma: np.ndarray, soc_offset_sigmas: float, v_c1_0: np.ndarray, v_c2_0: np.ndarray, capacity_ah: np.ndarray,
              resistance_factor: np.ndarray, ocv_bias: np.ndarray, v_min: np.ndarray,
              eta: float, z_min: float, power_w: float, step_s: float, soc_step: float,
              max_time_s: float) -> tuple[float, float, int, int]:
    """gcs.decision.usable.discharge_energy's loop: series cells (their CellLookup table,
    one per cell, at resistance factor 1) drawing power_w from SOC soc + soc_offset_sigmas
    x sigma (clipped into [0, 1]) and RC voltages
    v_c1_0, v_c2_0 until one reaches its voltage floor v_min (back-interpolated within the
    last step) or z_min (the step's fraction until then), the cells cannot give the power,
    or max_time_s has passed. Each step is at most step_s and moves the SOC by at most
    soc_step; the ECM is held over it (exact ZOH, as CellModel.step). A resistance factor
    scales the resistances and keeps the time constants (as CellModel). Returns (energy J,
    time s, one of POWER_LIMIT..TIME_BOUND, the cell, -1 without one); a voltage floor
    before the first step is (0, 0, VOLTAGE_FLOOR, cell)."""
    n = soc.size
    rows = origin.size
    z = np.empty(n)
    v_c1 = np.empty(n)
    v_c2 = np.empty(n)
    emf = np.empty(n)
    r0 = np.empty(n)
    r1 = np.empty(n)
    r2 = np.empty(n)
    tau1 = np.empty(n)
    tau2 = np.empty(n)
    q_min = capacity_ah[0]
    for c in range(n):
        z[c] = clip(soc[c] + soc_offset_sigmas * sigma[c], 0.0, 1.0)
        v_c1[c], v_c2[c] = v_c1_0[c], v_c2_0[c]
        q_min = min(q_min, capacity_ah[c])
    energy = t = 0.0
    prev_margin = prev_dt = 0.0
    first = True
    while t < max_time_s:
        e_sum = r_sum = 0.0
        for c in range(n):
            row, d = table_row(edges, origin, z[c])
            piece = table[c * rows + row]
            rf = resistance_factor[c]
            r0[c] = polynomial(piece[R0], d) * rf
            r1[c] = polynomial(piece[R1], d) * rf
            r2[c] = polynomial(piece[R2], d) * rf
            tau1[c] = polynomial(piece[TAU1], d)
            tau2[c] = polynomial(piece[TAU2], d)
            emf[c] = polynomial(piece[OCV], d) + ocv_bias[c] - v_c1[c] - v_c2[c]
            e_sum += emf[c]
            r_sum += r0[c]
        # battery.cell.current_for_power: the smaller root of sum(R0) i^2 - sum(E) i + P
        disc = e_sum * e_sum - 4.0 * r_sum * power_w
        if e_sum <= 0.0 or disc < 0.0:
            return energy, t, POWER_LIMIT, -1
        current = 2.0 * power_w / (e_sum + math.sqrt(disc))
        weakest = 0
        margin = math.inf
        for c in range(n):
            m = emf[c] - r0[c] * current - v_min[c]
            if m < margin:  # the first cell of the lowest margin, as np.argmin
                margin, weakest = m, c
        if margin < 0.0:
            if first:
                return 0.0, 0.0, VOLTAGE_FLOOR, weakest
            back = prev_dt * (-margin) / (prev_margin - margin)
            return energy - power_w * back, t - back, VOLTAGE_FLOOR, weakest
        dt = min(step_s, soc_step * 3600.0 * q_min / (eta * max(current, 1e-6)))
        frac = 1.0
        below = -1
        for c in range(n):
            z_next = z[c] - eta * dt * current / (3600.0 * capacity_ah[c])
            if z_next < z_min:
                if below < 0:
                    below = c
                dz = max(z[c] - z_next, 1e-12)
                frac = min(frac, (z[c] - z_min) / dz)
            a1 = math.exp(-dt / tau1[c])
            a2 = math.exp(-dt / tau2[c])
            v_c1[c] = a1 * v_c1[c] + r1[c] * (1.0 - a1) * current
            v_c2[c] = a2 * v_c2[c] + r2[c] * (1.0 - a2) * current
            z[c] = z_next
        if below >= 0:
            frac = clip(frac, 0.0, 1.0)
            return energy + power_w * dt * frac, t + dt * frac, SOC_FLOOR, below
        prev_margin, prev_dt = margin, dt
        first = False
        energy += power_w * dt
        t += dt
    return energy, t, TIME_BOUND, -1
