"""Mismatch cases: the filter's model is not the cell, and is it still honest?

A case is a truth (cell voltages, current and true SOC over time: our ECM with its
parameters changed, or any other model, e.g. PyBaMM in tests/battery) and a sensor; the
pack estimator runs on the noisy telemetry exactly as it would on a log. Scores over every
cell and every sample from the first one on (no "after convergence"): SOC RMSE, the share
of samples whose error lies inside the filter's own 3 sigma, and the number of samples
where any filter state was non-physical (SOC outside [0, 1], a capacity or resistance
outside the ranges battery.ekf.StateBounds allows, a NaN).

Used by tests/battery/test_mismatch.py (the targets) and bench/battery_accuracy.py.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from battery.ekf import CellEkf, StateBounds, VoltageOnlyEkf
from battery.estimator import PackEstimator
from battery.evaluation import SensorNoise, telemetry
from battery.flights import power_profile
from battery.ocv_bank import OcvBank
from battery.pack import Pack, PackSpec
from battery.simulate import PackTrace, simulate_power_trace

TARGET_RMSE = 0.03
TARGET_INSIDE_3SIGMA = 0.95
DEFAULT_SENSOR = SensorNoise(cell_voltage_sigma_v=0.002, current_sigma_a=0.05,
                             current_bias_a=0.0, drop_fraction=0.2)


@dataclass(frozen=True)
class CaseResult:
    name: str
    soc_rmse: float
    inside_3sigma: float
    nonphysical_samples: int
    samples: int
    final_error: float  # estimate - truth of the pack SOC at the end
    final_sigma: float
    extras: dict[str, Any] = field(default_factory=dict, compare=False)

    @property
    def met(self) -> bool:
        return (self.soc_rmse <= TARGET_RMSE and self.inside_3sigma >= TARGET_INSIDE_3SIGMA
                and self.nonphysical_samples == 0)

    def as_dict(self) -> dict[str, Any]:
        return {"case": self.name, "soc_rmse_pct": 100 * self.soc_rmse,
                "inside_3sigma_pct": 100 * self.inside_3sigma,
                "nonphysical_samples": self.nonphysical_samples, "samples": self.samples,
                "final_error_pct": 100 * self.final_error,
                "final_sigma_pct": 100 * self.final_sigma, "met": self.met}


def trace_from_arrays(t_s: np.ndarray, current_a: np.ndarray, cell_voltages_v: np.ndarray,
                      cell_soc: np.ndarray) -> PackTrace:
    """A truth from any model: row k holds the state at t_s[k] with current_a[k] flowing."""
    v = np.atleast_2d(np.asarray(cell_voltages_v, float).T).T
    z = np.atleast_2d(np.asarray(cell_soc, float).T).T
    pack_v = v.sum(axis=1)
    power = pack_v * current_a
    dt = np.diff(t_s, prepend=t_s[0])
    return PackTrace(t_s, power, current_a, pack_v, v, z, np.cumsum(current_a * dt),
                     np.cumsum(power * dt), np.zeros(t_s.size, bool))


def nonphysical(f: CellEkf | VoltageOnlyEkf | OcvBank, bounds: StateBounds) -> bool:
    """Is any state of the filter (with the bank: of any hypothesis's) outside its
    physical range (or not a number)?"""
    if isinstance(f, OcvBank):
        f = f.filters
    if not (np.all(np.isfinite(f.x)) and np.all(np.isfinite(f.p))):
        return True
    z = f.soc
    if np.any(z < 0.0) or np.any(z > 1.0):
        return True
    if isinstance(f, CellEkf):
        q = f.capacity_ah / f.model.capacity_ah
        rf = f.resistance_factor
        if np.any(q < bounds.capacity_min - 1e-12) or np.any(q > bounds.capacity_max + 1e-12):
            return True
        if np.any(rf < bounds.resistance_min - 1e-12) or np.any(rf > bounds.resistance_max + 1e-12):
            return True
        if np.any(np.abs(f.current_offset_a) > bounds.offset_max_c * f.model.capacity_ah + 1e-12):
            return True
    return False


def run_case(name: str, spec: PackSpec, trace: PackTrace, *, sensor: SensorNoise = DEFAULT_SENSOR,
             seed: int = 0, start_s: float = 0.0, **estimator_kwargs: Any) -> CaseResult:
    """Run PackEstimator(spec, **estimator_kwargs) from `start_s` on (a start from the
    first voltage unless an initial_soc is given) over the trace's telemetry."""
    rows, samples = telemetry(trace, sensor, seed)
    keep = trace.t_s[rows] >= trace.t_s[0] + start_s
    rows = rows[keep]
    samples = [m for m, k in zip(samples, keep, strict=True) if k]
    est = PackEstimator(spec, **estimator_kwargs)
    truth = trace.cell_soc[rows]
    k, ns = truth.shape
    z = np.empty((k, ns))
    s = np.empty((k, ns))
    bad = 0
    bounds = est.bounds
    for j, m in enumerate(samples):
        e = est.update(m)
        z[j], s[j] = e.cell_soc, e.cell_sigma
        assert est.filter is not None  # started by the first update
        bad += nonphysical(est.filter, bounds)
    err = z - truth
    pack = np.argmin(z, axis=1)
    last = -1
    return CaseResult(
        name=name,
        soc_rmse=float(np.sqrt(np.mean(err**2))),
        inside_3sigma=float(np.mean(np.abs(err) <= 3.0 * s)),
        nonphysical_samples=int(bad),
        samples=int(k),
        final_error=float(z[last, pack[last]] - truth[last].min()),
        final_sigma=float(s[last, pack[last]]),
        extras={"estimator": est, "t_s": trace.t_s[rows], "soc": z, "sigma": s, "truth": truth},
    )


def _ecm_truth(spec: PackSpec, seed: int, minutes: float, initial_soc: float,
               change: Callable[[Pack], None] | None = None, current_c: float | None = None
               ) -> PackTrace:
    """Our ECM as the truth, with its parameters changed by `change`; a cruise power
    profile, or a constant current of `current_c` C."""
    pack = Pack(spec, seed=seed, initial_soc=initial_soc)
    if change is not None:
        change(pack)
    if current_c is None:
        t, p = power_profile("cruise", minutes, seed=seed)
        return simulate_power_trace(spec, t, p, pack=pack)
    t = np.arange(0.0, 60.0 * minutes + 0.05, 0.1)
    current = np.full(t.size, current_c * spec.group_capacity_ah)
    z = np.empty((t.size, spec.ns))
    v = np.empty((t.size, spec.ns))
    for k in range(t.size):
        z[k] = pack.state.z
        v[k] = pack.model.terminal_voltage(pack.state, current[k])
        pack.state = pack.model.step(pack.state, current[k], 0.1)
    return trace_from_arrays(t, current, v, z)


def _scale_all(capacity: float = 1.0, resistance: float = 1.0) -> Callable[[Pack], None]:
    def change(pack: Pack) -> None:
        for c in range(pack.spec.ns):
            pack.weaken_cell(c, capacity_factor=capacity, resistance_factor=resistance)
    return change


ECM_CASE_NAMES = ("matched", "resistance +30 %", "resistance -30 %", "capacity -20 %",
                  "start under load, 1C", "voltage noise 5 mV", "current offset +50 mA")


def ecm_cases(spec: PackSpec, seed: int = 0, minutes: float = 6.0
              ) -> list[tuple[str, PackTrace, dict[str, Any]]]:
    """The cases our ECM can be the truth of: (name, truth, run_case keywords), named as
    ECM_CASE_NAMES.

    Every case starts from rest at a seeded SOC between 75 and 100 % (the filter reads its
    first voltage) unless it says otherwise; the sensor is DEFAULT_SENSOR unless changed.
    """
    rng = np.random.default_rng(seed)
    z0 = float(rng.uniform(0.75, 1.0))
    matched = _ecm_truth(spec, seed, minutes, z0)  # one truth for the three sensors
    runs: list[tuple[PackTrace, dict[str, Any]]] = [
        (matched, {}),
        (_ecm_truth(spec, seed, minutes, z0, _scale_all(resistance=1.3)), {}),
        (_ecm_truth(spec, seed, minutes, z0, _scale_all(resistance=0.7)), {}),
        (_ecm_truth(spec, seed, minutes, z0, _scale_all(capacity=0.8)), {}),
        (_ecm_truth(spec, seed, minutes + 1.0, z0, current_c=1.0), {"start_s": 60.0}),
        (matched, {"sensor": SensorNoise(0.005, DEFAULT_SENSOR.current_sigma_a, 0.0, 0.2)}),
        (matched, {"sensor": SensorNoise(DEFAULT_SENSOR.cell_voltage_sigma_v,
                                         DEFAULT_SENSOR.current_sigma_a, 0.05, 0.2)}),
    ]
    return [(name, trace, kw) for name, (trace, kw) in zip(ECM_CASE_NAMES, runs, strict=True)]
