"""Identify a cell from the user's own data: OCV curve, capacity and the 2-RC ECM.

From a bench discharge with rests (GITT-like: full, then pulses each followed by a long
rest, down to the cut-off):
- capacity: the charge drawn from full to the cut-off (the rated definition: what the
  cell gives at the bench's rate; the SOC 0 of the fitted pack is that cut-off);
- OCV: the voltage at the end of each rest against the SOC there (1 - charge / capacity),
  SOC 1 at the first rest; made strictly increasing (a point that is not is dropped and
  counted). Its sigma: how far the rests were from relaxed (the voltage's change over the
  rest's second half, RMS), at least 2 mV;
- R0, R1, C1, R2, C2 (constant over SOC): scipy least squares of the model's voltage (the
  fitted OCV at the coulomb-counted SOC, the exact zero-order-hold RC response) against
  the measured one over the whole record; their 1-sigma from the Jacobian
  (cov = s^2 (J^T J)^-1, s^2 the residual variance) and the RMS residual.
- the 10 s pulse resistance (HPPC: R = (v before the pulse - v after 10 s) / I) of every
  discharge pulse that starts after >= 60 s at rest and holds its current for 10 s, grouped
  by rate (pulses within 10 % of each other's current): the SOP's resistance at its own
  current and horizon (battery.sop.PulseResistance). A rate needs pulses at >= 3 SOCs.
From recorded flights (no long rests): the ECM only, on the OCV curve and capacity of a
base cell, which the flights cannot identify (said in `notes`).

`write_pack` writes the pack TOML (and its cell file next to it) that load_pack_spec and
every command taking a pack read.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import lfilter

from battery.cell import CellParameters
from battery.errors import BatteryInputError
from battery.ocv import INTERPOLATIONS, OcvCurve
from battery.sop import PulseResistance
from battery.validate import increasing, positive, series

REST_CURRENT_C = 0.01  # |i| below this (in C of a first capacity guess) is a rest
MIN_REST_S = 300.0  # a rest shorter than this has not relaxed enough to read an OCV
MIN_OCV_SIGMA_V = 0.002
SLOW_S = 300.0  # the time over which the fit's residual may build up (slow diffusion)
PULSE_HORIZON_S = 10.0  # the SOP's horizon (PackSpec.sop_horizon_s) and HPPC's pulse
PULSE_REST_S = 60.0  # a pulse counts from rest after this long at |i| < REST_CURRENT_C
PULSE_STEADY = 0.03  # its current stays within this fraction of its first sample
RATE_GROUP = 1.10  # pulses up to this ratio of a group's lowest current share its rate
MIN_PULSES_PER_RATE = 3


@dataclass(frozen=True)
class CellFit:
    capacity_ah: float
    capacity_sigma_ah: float
    ocv_soc: np.ndarray
    ocv_v: np.ndarray
    ocv_sigma_v: float
    interpolation: str
    ecm: dict[str, float]  # r0_ohm, r1_ohm, c1_f, r2_ohm, c2_f
    ecm_sigma: dict[str, float]  # the same, 1-sigma
    residual_rms_v: float
    samples: int
    rests: int
    notes: tuple[str, ...] = field(default=())
    pulse: PulseResistance | None = None

    def ocv_curve(self) -> OcvCurve:
        return OcvCurve(self.ocv_soc.tolist(), self.ocv_v.tolist(), self.interpolation)


def _check_record(t_s: np.ndarray, current_a: np.ndarray, voltage_v: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = increasing("t_s", series("t_s", t_s, min_len=10))
    i = series("current_a", current_a, min_len=10)
    v = series("voltage_v", voltage_v, min_len=10)
    if not (t.size == i.size == v.size):
        raise BatteryInputError(f"t_s, current_a and voltage_v differ in length: "
                                f"{t.size}, {i.size}, {v.size}")
    if np.any(v <= 0.0) or np.any(v > 5.0):
        k = int(np.flatnonzero((v <= 0.0) | (v > 5.0))[0])
        raise BatteryInputError(f"voltage_v[{k}] = {v[k]!r} V is not a cell voltage "
                                "(give the pack's cell count to divide a pack voltage)")
    return t, i, v


def rc_response(t: np.ndarray, i: np.ndarray, r: float, tau: float) -> np.ndarray:
    """The RC branch voltage at every t[k] (i[k] held from t[k] to t[k + 1], exact ZOH),
    starting empty: one scipy lfilter per run of equal time steps (a logger's steps repeat)."""
    dt = np.diff(t)
    out = np.zeros(t.size)
    edges = np.flatnonzero(np.abs(np.diff(dt)) > 1e-9) + 1
    start = 0
    v = 0.0
    for stop in (*edges.tolist(), dt.size):
        a = math.exp(-float(dt[start]) / tau)
        seg = i[start:stop]
        y, _ = lfilter([r * (1.0 - a)], [1.0, -a], seg, zi=[a * v])
        out[start + 1:stop + 1] = y
        v = float(y[-1])
        start = stop
    return out


def _rests(t: np.ndarray, i: np.ndarray, threshold_a: float) -> list[tuple[int, int]]:
    quiet = np.abs(i) < threshold_a
    runs, k = [], 0
    while k < t.size:
        if not quiet[k]:
            k += 1
            continue
        j = k
        while j + 1 < t.size and quiet[j + 1]:
            j += 1
        if t[j] - t[k] >= MIN_REST_S:
            runs.append((k, j))
        k = j + 1
    return runs


def fit_bench_discharge(t_s: np.ndarray, current_a: np.ndarray, voltage_v: np.ndarray,
                        interpolation: str = "linear") -> CellFit:
    """Identify a cell from a bench discharge with rests (see the module's docstring)."""
    if interpolation not in INTERPOLATIONS:
        raise BatteryInputError(f"interpolation must be one of {INTERPOLATIONS}, got {interpolation!r}")
    t, i, v = _check_record(t_s, current_a, voltage_v)
    charge = np.concatenate(([0.0], np.cumsum(i[:-1] * np.diff(t)))) / 3600.0  # Ah drawn
    if charge[-1] <= 0.0:
        raise BatteryInputError("the record draws no charge: not a discharge")
    rests = _rests(t, i, REST_CURRENT_C * charge[-1])
    if len(rests) < 3:
        raise BatteryInputError(
            f"a bench discharge needs rests of >= {MIN_REST_S:g} s at |i| < "
            f"{REST_CURRENT_C:g}C to read the OCV from; found {len(rests)}")
    if rests[0][0] > 0 and charge[rests[0][0]] > 0.01 * charge[-1]:
        raise BatteryInputError("the record must start with a rest at full charge "
                                f"(charge drawn before the first rest: {charge[rests[0][0]]:.3f} Ah)")
    q_rest = np.array([charge[b] for _, b in rests])
    v_rest = np.array([v[b] for _, b in rests])
    half = [v[b] - v[a + int(np.searchsorted(t[a:b + 1], 0.5 * (t[a] + t[b])))] for a, b in rests]
    ocv_sigma = max(MIN_OCV_SIGMA_V, float(np.sqrt(np.mean(np.square(half)))))
    # keep a strictly falling OCV with charge (noise or an unrelaxed rest may break it)
    keep = [0]
    for k in range(1, q_rest.size):
        if v_rest[k] < v_rest[keep[-1]] and q_rest[k] > q_rest[keep[-1]]:
            keep.append(k)
    notes = []
    if len(keep) < q_rest.size:
        notes.append(f"{q_rest.size - len(keep)} rest(s) dropped: their voltage did not fall")
    q_rest, v_rest = q_rest[keep], v_rest[keep]
    # capacity: the charge drawn down to the cut-off (the rated definition: what the cell
    # gives at this rate); the rest after the last pulse is the OCV at SOC 0. A record that
    # ends under load gets its SOC-0 point from the two lowest rests continued.
    capacity = float(charge.max())
    soc = 1.0 - q_rest / capacity
    slope = (v_rest[-1] - v_rest[-2]) / (soc[-1] - soc[-2])  # V per unit SOC, > 0
    if soc[-1] > 0.005:  # (a rest right after the cut-off: its charge is the total)
        soc = np.append(soc, 0.0)
        v_rest = np.append(v_rest, v_rest[-1] - slope * soc[-2])
        notes.append("the record ends under load: the OCV at SOC 0 is the lowest two rests "
                     "continued")
    soc[-1] = 0.0
    ocv_soc, ocv_v = soc[::-1], v_rest[::-1]
    ocv = OcvCurve(ocv_soc.tolist(), ocv_v.tolist(), interpolation)
    z = 1.0 - charge / capacity
    # The ECM is linear: pulses at several rates (HPPC) show that the cell is not (on
    # PyBaMM's cell the 10 s resistance falls from ~29 mOhm at 1C to ~21 at 4C), and fitted
    # to them its R1/tau1 become a compromise that made the filter's SOC 4-9 % off on a
    # flight. So it is fitted without the faster pulses; their rate dependence is the
    # pulse table's, which the SOP uses.
    rest_a = REST_CURRENT_C * charge[-1]
    skip = _beyond_base_rate(t, i, v, z, capacity, rest_a)
    if skip.any():
        notes.append(f"{int(skip.sum())} samples of pulses above the slowest rate (and the "
                     "rest after each) not used for the ECM: they are the pulse table's")
    ecm, sigma, rms = _fit_ecm(t, i, v, ocv.voltage(z), capacity, ~skip)
    # capacity doubt: where the cut-off fell (the OCV doubt over the slope near empty, as
    # charge), at least the charge of one sample
    cap_sigma = max(ocv_sigma / slope * capacity,
                    float(np.max(np.abs(i)) * np.max(np.diff(t))) / 3600.0)
    pulse = pulse_resistance(t, i, v, z, capacity, rest_a)
    if pulse is None:
        notes.append(f"no rate with {MIN_PULSES_PER_RATE} discharge pulses of "
                     f">= {PULSE_HORIZON_S:g} s from rest: the SOP uses the ECM's resistance")
    return CellFit(capacity, cap_sigma, ocv_soc, ocv_v, ocv_sigma, interpolation, ecm, sigma,
                   rms, int(t.size), len(rests), tuple(notes), pulse)


def _pulses(t: np.ndarray, i: np.ndarray, v: np.ndarray, z: np.ndarray, capacity_ah: float,
            rest_a: float, horizon_s: float) -> list[tuple[float, float, float, int, int]]:
    """Every discharge pulse from rest: (rate C, SOC, R, first sample, last loaded sample).
    i[k] is held from t[k] to t[k + 1] and v[k] is read with it flowing; a tester that logs
    once a second reads the last loaded voltage before the 10 s end, so v at t0 + horizon
    is the last two loaded samples continued when the pulse's samples stop short of it."""
    quiet = np.abs(i) < rest_a
    found = []
    rest_start = 0
    for k in range(1, t.size):
        if quiet[k]:
            if not quiet[k - 1]:
                rest_start = k
            continue
        if not quiet[k - 1] or i[k] <= 0.0 or t[k] - t[rest_start] < PULSE_REST_S:
            continue
        end = k
        while end + 1 < t.size and abs(i[end + 1] - i[k]) <= PULSE_STEADY * i[k]:
            end += 1
        t_end = t[end + 1] if end + 1 < t.size else t[end]  # the current held until here
        if t_end - t[k] < horizon_s - 1e-6 or end - k < 1:
            continue
        t_h = t[k] + horizon_s
        if t[end] >= t_h:
            v_h = float(np.interp(t_h, t[k:end + 1], v[k:end + 1]))
        else:
            a, b = end - 1, end
            v_h = float(v[b] + (v[b] - v[a]) / (t[b] - t[a]) * (t_h - t[b]))
        j = int(np.searchsorted(t, t_h, side="left"))
        current = float(np.mean(i[k:max(j, k + 1)]))
        found.append((current / capacity_ah, float(z[k]), (float(v[k - 1]) - v_h) / current,
                      k, end))
    return found


def _rate_groups(found: list[tuple[float, float, float, int, int]]
                 ) -> list[list[tuple[float, float, float, int, int]]]:
    groups: list[list[tuple[float, float, float, int, int]]] = []
    for p in sorted(found):
        if groups and p[0] <= RATE_GROUP * groups[-1][0][0]:
            groups[-1].append(p)
        else:
            groups.append([p])
    return groups


def pulse_resistance(t: np.ndarray, i: np.ndarray, v: np.ndarray, z: np.ndarray,
                     capacity_ah: float, rest_a: float,
                     horizon_s: float = PULSE_HORIZON_S) -> PulseResistance | None:
    """The HPPC pulse resistance of every discharge pulse from rest (see the module's
    docstring), grouped by rate; None without MIN_PULSES_PER_RATE pulses at any rate."""
    rates, socs, rs = [], [], []
    for g in _rate_groups(_pulses(t, i, v, z, capacity_ah, rest_a, horizon_s)):
        by_soc = sorted({round(p[1], 6): p[2] for p in g}.items())
        if len(by_soc) < MIN_PULSES_PER_RATE:
            continue
        rates.append(float(np.median([p[0] for p in g])))
        socs.append(np.array([zk for zk, _ in by_soc]))
        rs.append(np.array([r for _, r in by_soc]))
    if not rates:
        return None
    return PulseResistance(horizon_s, np.array(rates), tuple(socs), tuple(rs), capacity_ah)


def _beyond_base_rate(t: np.ndarray, i: np.ndarray, v: np.ndarray, z: np.ndarray,
                      capacity_ah: float, rest_a: float) -> np.ndarray:
    """The samples of pulses faster than the record's slowest rate and of the rest after
    each (PULSE_REST_S): the linear ECM is not fitted to them (see fit_bench_discharge)."""
    out = np.zeros(t.size, dtype=bool)
    groups = _rate_groups(_pulses(t, i, v, z, capacity_ah, rest_a, PULSE_HORIZON_S))
    for g in groups[1:]:
        for _, _, _, k, end in g:
            stop = int(np.searchsorted(t, t[end] + PULSE_REST_S, side="right"))
            out[k:stop] = True
    return out


def fit_flights(records: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
                base: CellParameters, capacity_ah: float, soc0: list[float]) -> CellFit:
    """Identify R0..C2 from flights (each (t, i, v) of one cell, started at rest at SOC
    soc0[k] read from the base cell's OCV): the OCV curve and capacity stay the base's."""
    capacity_ah = positive("capacity_ah", capacity_ah)
    ts, iis, vs, ocvs = [], [], [], []
    offset = 0.0
    for (t_s, i_a, v_v), z0 in zip(records, soc0, strict=True):
        t, i, v = _check_record(t_s, i_a, v_v)
        charge = np.concatenate(([0.0], np.cumsum(i[:-1] * np.diff(t)))) / 3600.0
        ocvs.append(base.ocv.voltage(z0 - charge / capacity_ah))
        ts.append(t - t[0] + offset)
        offset = float(ts[-1][-1]) + 1e6  # far apart: the RC branches empty in between
        iis.append(i)
        vs.append(v)
    t, i, v, ocv_v = (np.concatenate(a) for a in (ts, iis, vs, ocvs))
    ecm, sigma, rms = _fit_ecm(t, i, v, ocv_v, capacity_ah)
    return CellFit(capacity_ah, math.nan, base.ocv.soc_points, base.ocv.voltage_points,
                   math.nan, base.ocv.interpolation, ecm, sigma, rms, int(t.size), 0,
                   ("flights identify the ECM only: the OCV curve and the capacity are "
                    f"the base cell's ({base.name})",))


def _fit_ecm(t: np.ndarray, i: np.ndarray, v: np.ndarray, ocv_v: np.ndarray,
             capacity_ah: float, use: np.ndarray | None = None
             ) -> tuple[dict[str, float], dict[str, float], float]:
    """Least squares of v = OCV - R0 i - v1 - v2 in log parameters (always > 0), tau1 <
    tau2 kept apart by their starting points (seconds and minutes); the model runs over
    the whole record, the residual counts where `use` (default: everywhere)."""
    keep = slice(None) if use is None else use
    names = ("r0_ohm", "r1_ohm", "c1_f", "r2_ohm", "c2_f")
    r_guess = 0.02 * 5.0 / capacity_ah  # ~20 mOhm for a 5 Ah cell
    x0 = np.log([r_guess, 0.5 * r_guess, 20.0, 0.5 * r_guess, 300.0])  # R, tau (s)

    def model(x: np.ndarray) -> np.ndarray:
        r0, r1, tau1, r2, tau2 = np.exp(x)
        out: np.ndarray = ocv_v - r0 * i - rc_response(t, i, r1, tau1) - rc_response(t, i, r2, tau2)
        return out

    def residual(x: np.ndarray) -> np.ndarray:
        out: np.ndarray = (model(x) - v)[keep]
        return out

    sol = least_squares(residual, x0, method="trf", x_scale=1.0)
    r0, r1, tau1, r2, tau2 = np.exp(sol.x)
    if tau1 > tau2:  # name the faster branch 1
        r1, tau1, r2, tau2 = r2, tau2, r1, tau1
    res = sol.fun
    dof = max(res.size - sol.x.size, 1)
    s2 = float(res @ res) / dof
    try:
        cov = np.linalg.inv(sol.jac.T @ sol.jac) * s2  # of the log parameters
        rel = np.sqrt(np.clip(np.diag(cov), 0.0, None))  # d(log p) = relative sigma
    except np.linalg.LinAlgError:
        rel = np.full(5, math.inf)
    r0s, r1s, t1s, r2s, t2s = rel
    if np.exp(sol.x[2]) > np.exp(sol.x[4]):
        r1s, t1s, r2s, t2s = r2s, t2s, r1s, t1s
    ecm = dict(zip(names, (r0, r1, tau1 / r1, r2, tau2 / r2), strict=True))
    # C = tau / R: relative sigmas add in quadrature (correlations ignored: an upper bound
    # when tau and R are positively correlated)
    sig = dict(zip(names, (r0 * r0s, r1 * r1s, ecm["c1_f"] * math.hypot(t1s, r1s),
                           r2 * r2s, ecm["c2_f"] * math.hypot(t2s, r2s)), strict=True))
    return ({k: float(x) for k, x in ecm.items()}, {k: float(x) for k, x in sig.items()},
            float(np.sqrt(np.mean(res**2))))


def _toml_list(values: np.ndarray, digits: int = 6) -> str:
    return "[" + ", ".join(f"{float(x):.{digits}g}" for x in values) + "]"


def write_pack(fit: CellFit, path: Path, *, name: str, ns: int, v_min_v: float,
               v_max_v: float, c_rate: float, sources: list[str]) -> tuple[Path, Path]:
    """Write <path> (the pack) and <path stem>_cell.toml (the fitted cell) next to it."""
    path = Path(path)
    cell_path = path.with_name(f"{path.stem}_cell.toml")
    e, s = fit.ecm, fit.ecm_sigma
    lines = [
        f"# Fitted by `eepp battery fit` from: {', '.join(sources)}",
        f"# {fit.samples} samples, {fit.rests} rests; RMS voltage residual "
        f"{1e3 * fit.residual_rms_v:.2f} mV. R/C constant over SOC (the fit's model).",
        *[f"# note: {n}" for n in fit.notes],
        f'name = "{name}_cell"',
        'chemistry = "fitted"',
        f"capacity_ah = {fit.capacity_ah:.6g}",
        "",
        "[ocv]  # measured at the end of each rest, used as measured",
        f"soc = {_toml_list(fit.ocv_soc)}",
        f"voltage_v = {_toml_list(fit.ocv_v)}",
        f'interpolation = "{fit.interpolation}"',
    ]
    if math.isfinite(fit.ocv_sigma_v):
        # how far the filter's voltage model may be off: the curve's own doubt (unrelaxed
        # rests) or, larger, what the fitted ECM leaves unexplained (its RMS residual: the
        # cell's slow diffusion, R varying with SOC and rate); the same per sqrt(SOC) as
        # the SOC moves (the residual changes sign along a discharge)
        doubt = max(fit.ocv_sigma_v, fit.residual_rms_v)
        # and in time: the slow part of the residual (diffusion) builds up over minutes
        lines += [f"sigma_v = {doubt:.4g}", f"drift_per_sqrt_soc_v = {doubt:.4g}",
                  f"rw_v_per_sqrt_s = {doubt / math.sqrt(SLOW_S):.4g}"]
    lines += ["", "[ecm]", "soc = [0.0, 1.0]"]
    lines += [f"{k} = [{e[k]:.6g}, {e[k]:.6g}]" for k in ("r0_ohm", "r1_ohm", "c1_f", "r2_ohm", "c2_f")]
    lines += ["", "[fit]", f"residual_rms_v = {fit.residual_rms_v:.6g}", f"samples = {fit.samples}",
              f"rests = {fit.rests}"]
    if math.isfinite(fit.capacity_sigma_ah):
        lines.append(f"capacity_sigma_ah = {fit.capacity_sigma_ah:.4g}")
    lines += [f"{k.split('_')[0]}_sigma = {s[k]:.4g}" for k in s]
    if fit.pulse is not None:
        p = fit.pulse
        lines += ["", "[fit.pulse_resistance]  # discharge pulses from rest (HPPC): R = dV / I "
                  "after horizon_s; the SOP's resistance at its own current (battery.sop)",
                  f"horizon_s = {p.horizon_s:g}", f"rate_c = {_toml_list(p.rate_c, 4)}",
                  "soc = [" + ", ".join(_toml_list(z, 4) for z in p.soc) + "]",
                  "r_ohm = [" + ", ".join(_toml_list(r, 5) for r in p.r_ohm) + "]"]
    cell_path.write_text("\n".join(lines) + "\n")
    pack = [
        f"# Fitted by `eepp battery fit` from: {', '.join(sources)}",
        f"# The cell is {cell_path.name} (next to this file).",
        f'name = "{name}"',
        f'cell = "{cell_path.name}"',
        f"ns = {ns}",
        "np = 1",
        f"capacity_ah = {fit.capacity_ah:.6g}",
        f"c_rate = {c_rate:g}",
        f"v_min_v = {v_min_v:g}",
        f"v_max_v = {v_max_v:g}",
        "resistance_scale = 1.0",
    ]
    path.write_text("\n".join(pack) + "\n")
    return path, cell_path
