"""Pack health from the EKF's augmented states after the analysis's forward pass, on the
battery plant's own samples."""

from __future__ import annotations

import math

import numpy as np
import pytest

from battery.pack import Pack, load_pack_spec
from gcs.analysis.estimate import run_estimator
from gcs.analysis.health import PackHealth
from gcs.logs.series import BatterySamples, FlightSeries


def _series(spec, current_measured: bool = True, seconds: int = 900) -> tuple[FlightSeries, float]:
    """A 1 Hz battery log of the plant discharging at 1.3 C with a square wave on it."""
    pack = Pack(spec, seed=3)
    rng = np.random.default_rng(3)
    t, volts, amps = [], [], []
    i_c = 1.3 * spec.group_capacity_ah
    for k in range(seconds):
        current = i_c * (1.0 + 0.3 * (1 if (k // 30) % 2 else -1)) if k > 5 else 0.3
        state = pack.step_current(current, 1.0)
        t.append(float(k + 1))
        volts.append(np.round(state.cell_voltages_v + 0.002 * rng.standard_normal(spec.ns), 3))
        amps.append(current + 0.05 * rng.standard_normal() if current_measured else math.nan)
    cells = np.array(volts)
    b = BatterySamples(t_s=np.array(t), pack_voltage_v=cells.sum(axis=1), current_a=np.array(amps),
                       remaining_pct=np.full(len(t), np.nan), consumed_mah=np.full(len(t), np.nan),
                       consumed_wh=np.full(len(t), np.nan), cell_voltages_v=cells)  # fmt: skip
    series = FlightSeries(source="plant", format="csv", battery=b, cell_count=spec.ns)
    return series, float(np.mean(pack.capacity_factor)) * spec.group_capacity_ah


def test_parallel_pack_capacity_is_the_groups_not_np_times_it():
    spec = load_pack_spec().with_overrides({"np": 2})
    series, truth = _series(spec)
    h = pack_health(series, spec)
    assert h.nominal_capacity_ah == pytest.approx(2 * load_pack_spec().capacity_ah)
    assert h.capacity_ah == pytest.approx(truth, rel=0.05), h
    assert 0 < h.capacity_sigma_ah < 0.2 * truth
    assert h.resistance_factor == pytest.approx(1.0, abs=0.15)
    assert h.resistance_ohm > 0


def test_without_current_nothing_is_claimed():
    spec = load_pack_spec()
    series, _ = _series(spec, current_measured=False, seconds=300)
    h = pack_health(series, spec)
    assert math.isnan(h.capacity_ah) and math.isnan(h.resistance_factor)
    assert h.nominal_capacity_ah == spec.capacity_ah


def pack_health(series: FlightSeries, spec) -> PackHealth:
    track = run_estimator(series, spec)
    assert track is not None and track.health is not None
    return track.health
