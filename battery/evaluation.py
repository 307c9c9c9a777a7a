"""Estimation experiments: a simulated flight as truth, noisy telemetry, estimators, scores.

Used by `eepp battery simulate` and bench/battery_accuracy.py, so both report the same
figures the same way.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from battery.baseline import Px4StyleEstimator
from battery.ekf import CellEkf, EkfNoise
from battery.errors import BatteryInputError
from battery.estimator import PackEstimator
from battery.flights import power_profile
from battery.measurement import Measurement
from battery.pack import Pack, PackSpec
from battery.simulate import PackTrace, simulate_power_trace
from battery.validate import fraction, non_negative, positive

CONVERGED_WITHIN = 0.02  # |SOC error| that counts as converged


@dataclass(frozen=True)
class SensorNoise:
    cell_voltage_sigma_v: float = 0.005
    current_sigma_a: float = 0.1
    current_bias_a: float = 0.2  # a constant sensor offset, unknown to the filters
    drop_fraction: float = 0.2  # share of the 10 Hz samples lost: irregular time steps
    current_gain: float = 1.0  # measured = gain x true + bias + noise (a cheap sensor's scale)

    def __post_init__(self) -> None:
        non_negative("cell_voltage_sigma_v", self.cell_voltage_sigma_v)
        non_negative("current_sigma_a", self.current_sigma_a)
        if not 0.0 <= self.drop_fraction < 1.0:
            raise BatteryInputError(f"drop_fraction must be in [0, 1), got {self.drop_fraction!r}")


@dataclass(frozen=True)
class Scores:
    """How one estimator did against the truth (SOC as fractions)."""

    rmse: float  # after convergence (NaN if it never converged)
    rmse_all: float  # over the whole flight, the start included
    max_error: float  # after convergence
    converge_time_s: float  # first time after which |error| stays within 2 % (NaN: never)
    coverage_3sigma: float  # share of samples with |error| <= 3 sigma (NaN: no sigma)
    final_soc: float
    final_truth: float

    def as_dict(self) -> dict[str, float]:
        return {
            "soc_rmse_pct": 100.0 * self.rmse,
            "soc_rmse_whole_flight_pct": 100.0 * self.rmse_all,
            "soc_max_error_pct": 100.0 * self.max_error,
            "converge_time_s": self.converge_time_s,
            "inside_3sigma_pct": 100.0 * self.coverage_3sigma,
            "final_soc_pct": 100.0 * self.final_soc,
            "final_truth_pct": 100.0 * self.final_truth,
        }


@dataclass
class FlightRun:
    flight: str
    minutes: float
    trace: PackTrace  # every 0.1 s row of the truth
    t_s: np.ndarray  # the sample times the estimators saw
    truth_cell_soc: np.ndarray  # (K, ns) at those times
    ekf_cell_soc: np.ndarray  # (K, ns)
    ekf_cell_sigma: np.ndarray
    ekf_soc: np.ndarray  # pack (min of cells)
    ekf_sigma: np.ndarray
    baseline_soc: np.ndarray
    ekf: Scores
    ekf_cells: list[Scores]
    baseline: Scores
    ekf_seconds: float  # wall time of the EKF alone
    ekf_cpu_seconds: float  # CPU time of this process for it (robust to a busy machine)
    final_sop_power_w: float
    weakest_cell: int | None
    extras: dict[str, Any] = field(default_factory=dict)

    @property
    def truth_soc(self) -> np.ndarray:
        soc: np.ndarray = self.truth_cell_soc.min(axis=1)
        return soc

    @property
    def cell_steps_per_s(self) -> float:
        return self.ekf_cell_soc.size / self.ekf_seconds if self.ekf_seconds > 0 else float("nan")

    @property
    def cell_steps_per_cpu_s(self) -> float:
        return self.ekf_cell_soc.size / max(self.ekf_cpu_seconds, 1e-9)


def score(t_s: np.ndarray, estimate: np.ndarray, truth: np.ndarray,
          sigma: np.ndarray | None = None) -> Scores:
    err = np.abs(estimate - truth)
    outside = np.flatnonzero(~(err <= CONVERGED_WITHIN))
    if outside.size == 0:
        k0 = 0
    elif outside[-1] + 1 < err.size:
        k0 = int(outside[-1]) + 1
    else:
        k0 = None
    if k0 is None:
        rmse = max_err = conv = float("nan")
    else:
        rmse = float(np.sqrt(np.mean(err[k0:] ** 2)))
        max_err = float(np.max(err[k0:]))
        conv = float(t_s[k0] - t_s[0])
    cover = float("nan") if sigma is None else float(np.mean(err <= 3.0 * sigma))
    rmse_all = float(np.sqrt(np.mean(err**2)))
    return Scores(rmse, rmse_all, max_err, conv, cover, float(estimate[-1]), float(truth[-1]))


def sample_rows(k_rows: int, drop_fraction: float, seed: int) -> np.ndarray:
    """The trace rows that reach the estimator: the first and last always, others at random."""
    rng = np.random.default_rng(seed + 2_000_003)
    keep = rng.random(k_rows) >= drop_fraction
    keep[0] = keep[-1] = True
    return np.flatnonzero(keep)


def telemetry(trace: PackTrace, noise: SensorNoise, seed: int, cells: bool = True,
              current: bool = True, rows: np.ndarray | None = None
              ) -> tuple[np.ndarray, list[Measurement]]:
    """Noisy, biased, gappy samples of a trace: (the rows used, the measurements)."""
    rng = np.random.default_rng(seed + 1_000_003)
    k, ns = trace.cell_voltages_v.shape
    if rows is None:
        rows = sample_rows(k, noise.drop_fraction, seed)
    v = trace.cell_voltages_v + noise.cell_voltage_sigma_v * rng.standard_normal((k, ns))
    i = (noise.current_gain * trace.current_a + noise.current_bias_a
         + noise.current_sigma_a * rng.standard_normal(k))
    pack_v = v.sum(axis=1)
    return rows, [
        Measurement(float(trace.t_s[j]), float(i[j]) if current else None,
                    v[j].tolist() if cells else None, float(pack_v[j]))
        for j in rows
    ]


def run_flight(
    spec: PackSpec,
    flight: str = "cruise",
    minutes: float = 10.0,
    seed: int = 0,
    *,
    initial_soc: float = 1.0,
    start_error: float = -0.3,
    sensor: SensorNoise | None = None,
    noise: EkfNoise | None = None,
    dt_s: float = 0.1,
    cells: bool = True,
    current: bool = True,
    weaken: Callable[[Pack], None] | None = None,
) -> FlightRun:
    """Fly a synthetic power profile on a seeded pack and score both estimators.

    Both estimators start at initial_soc + start_error with sigma |start_error| (ours).
    """
    initial_soc = fraction("initial_soc", initial_soc)
    minutes = positive("minutes", minutes)
    sensor = sensor or SensorNoise()
    t, p = power_profile(flight, minutes, seed=seed, dt_s=dt_s)
    pack = Pack(spec, seed=seed, initial_soc=initial_soc)
    if weaken is not None:
        weaken(pack)
    trace = simulate_power_trace(spec, t, p, pack=pack)
    rows, samples = telemetry(trace, sensor, seed, cells=cells, current=current)
    t = trace.t_s[rows]
    truth_cells = trace.cell_soc[rows]
    start = float(np.clip(initial_soc + start_error, 0.0, 1.0))
    sigma0 = max(abs(start_error), 0.02)
    est = PackEstimator(spec, initial_soc=start, initial_soc_sigma=sigma0, noise=noise)
    k, ns = truth_cells.shape
    cell_soc = np.empty((k, ns))
    cell_sigma = np.empty((k, ns))
    t0, c0 = time.perf_counter(), time.process_time()
    for j, m in enumerate(samples):
        e = est.update(m)
        cell_soc[j] = e.cell_soc
        cell_sigma[j] = e.cell_sigma
    ekf_seconds, ekf_cpu_seconds = time.perf_counter() - t0, time.process_time() - c0
    base = Px4StyleEstimator(spec)  # PX4 starts from the voltage: it cannot be told a SOC
    base_soc = np.array([base.update(m).soc for m in samples])
    truth_pack = truth_cells.min(axis=1)
    weakest = np.argmin(cell_soc, axis=1)
    pack_soc = cell_soc[np.arange(k), weakest]
    pack_sigma = cell_sigma[np.arange(k), weakest]
    return FlightRun(
        flight=flight, minutes=minutes, trace=trace, t_s=t, truth_cell_soc=truth_cells,
        ekf_cell_soc=cell_soc, ekf_cell_sigma=cell_sigma, ekf_soc=pack_soc, ekf_sigma=pack_sigma,
        baseline_soc=base_soc,
        ekf=score(t, pack_soc, truth_pack, pack_sigma),
        ekf_cells=[score(t, cell_soc[:, c], truth_cells[:, c], cell_sigma[:, c])
                   for c in range(ns)],
        baseline=score(t, base_soc, truth_pack),
        ekf_seconds=ekf_seconds,
        ekf_cpu_seconds=ekf_cpu_seconds,
        final_sop_power_w=e.sop_power_w,
        weakest_cell=e.weakest_cell,
        extras={"mode": e.mode, "current_mode": e.current_mode, "estimator": est},
    )


@dataclass
class BatchRun:
    """Many seeded packs flying the same kind of profile, filtered by one batched EKF."""

    flight: str
    seeds: tuple[int, ...]
    cell_scores: list[Scores]  # one per cell of every pack
    pack_scores: list[Scores]  # one per pack (its weakest cell)
    cell_steps: int
    ekf_cpu_seconds: float

    @property
    def cell_steps_per_cpu_s(self) -> float:
        return self.cell_steps / max(self.ekf_cpu_seconds, 1e-9)


def run_batch(
    spec: PackSpec,
    flight: str,
    minutes: float,
    seeds: Sequence[int],
    *,
    initial_soc: float = 1.0,
    start_error: float = -0.3,
    sensor: SensorNoise | None = None,
    noise: EkfNoise | None = None,
    dt_s: float = 0.1,
) -> BatchRun:
    """Monte-Carlo accuracy and throughput: len(seeds) packs x Ns cells in one CellEkf.

    The filter is configured like PackEstimator's default (offset, capacity and
    resistance states); each pack's cells get that pack's measured current.
    """
    sensor = sensor or SensorNoise()
    ns = spec.ns
    traces, volts, amps = [], [], []
    rows = None  # every pack loses the same samples, so the filters share their time steps
    for seed in seeds:
        t, p = power_profile(flight, minutes, seed=seed, dt_s=dt_s)
        trace = simulate_power_trace(spec, t, p, seed=seed, initial_soc=initial_soc)
        rows, samples = telemetry(trace, sensor, seed, rows=rows)
        traces.append(trace)
        volts.append(np.array([m.cell_voltages_v for m in samples]))
        amps.append(np.array([m.current_a for m in samples]))
    v = np.concatenate(volts, axis=1)  # (K, P * ns)
    i = np.repeat(np.stack(amps, axis=1), ns, axis=1)  # (K, P * ns)
    n = v.shape[1]
    model = spec.cell_model().subset(np.zeros(n, dtype=int))  # n nominal cells
    start = float(np.clip(initial_soc + start_error, 0.0, 1.0))
    ekf = CellEkf(model, np.full(n, start), np.full(n, max(abs(start_error), 0.02)), noise,
                  estimate_resistance=True, estimate_offset=True, estimate_capacity=True)
    k_rows = v.shape[0]
    z = np.empty((k_rows, n))
    s = np.empty((k_rows, n))
    z[0], s[0] = ekf.soc, ekf.soc_sigma
    mask = np.ones(n, bool)
    t_s = traces[0].t_s[rows]
    c0 = time.process_time()
    for k in range(1, k_rows):
        ekf.step(float(t_s[k] - t_s[k - 1]), i[k - 1], i[k], v[k], mask)
        z[k] = ekf.soc
        s[k] = ekf.soc_sigma
    seconds = time.process_time() - c0
    truth = np.concatenate([tr.cell_soc[rows] for tr in traces], axis=1)
    cell_scores = [score(t_s, z[:, c], truth[:, c], s[:, c]) for c in range(n)]
    pack_scores = []
    for j in range(len(seeds)):
        cols = slice(j * ns, (j + 1) * ns)
        weakest = np.argmin(z[:, cols], axis=1)
        rows = np.arange(k_rows)
        pack_scores.append(score(t_s, z[:, cols][rows, weakest], truth[:, cols].min(axis=1),
                                 s[:, cols][rows, weakest]))
    return BatchRun(flight, tuple(seeds), cell_scores, pack_scores, (k_rows - 1) * n, seconds)
