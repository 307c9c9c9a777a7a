"""Pack health targets: an ageing pack's fade rate recovered, the warning at the right flight."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.logbook import Logbook, import_logs
from gcs.logbook.trend import (
    BASELINE_FLIGHTS,
    CAPACITY_FADE_LIMIT,
    RUNNING_FLIGHTS,
    pack_points,
    pack_summaries,
)
from tests.logbook.conftest import FADE_PER_FLIGHT


def _import(tmp_path, logs, pack):
    book = Logbook.open(tmp_path / "logbook.sqlite")
    report = import_logs(book, [p for p, _ in logs], pack=pack, jobs=2)
    assert not report.failed and len(report.added) == len(logs)
    return book


def _true_flag_flight(capacities: list[float]) -> int | None:
    """The logbook's rule applied to the plant's true capacities."""
    base = float(np.mean(capacities[:BASELINE_FLIGHTS]))
    for j in range(BASELINE_FLIGHTS, len(capacities)):
        run = np.mean(capacities[max(0, j - RUNNING_FLIGHTS + 1) : j + 1])
        if run < CAPACITY_FADE_LIMIT * base:
            return j + 1
    return None


def test_fade_rate_recovered_within_20_percent(tmp_path, fade_logs):
    with _import(tmp_path, fade_logs, "pack-7") as book:
        (s,) = pack_summaries(book)
        points = pack_points(book, "pack-7")
    d = s.as_dict()
    assert s.flights == 50 and d["capacity_estimates"] == 50
    fade_pct = -d["capacity_slope_pct_per_flight"]
    print(f"fade {fade_pct:.4f} ± {d['capacity_slope_se_pct_per_flight']:.4f} %/flight (truth "
          f"{100 * FADE_PER_FLIGHT}), first {s.capacity_trend.intercept:.4f} Ah (truth "
          f"{fade_logs[0][1]:.4f}), resistance {d['resistance_slope_pct_per_flight']:+.4f} %/flight")
    assert fade_pct == pytest.approx(100 * FADE_PER_FLIGHT, rel=0.20), d
    # the line starts where the pack started (measured: 1.9 % low with the OCV-bias EKF)
    true_first = fade_logs[0][1]
    assert s.capacity_trend.intercept == pytest.approx(true_first, rel=0.03)
    # 5 % fade in 50 flights is far from the 80 % warning, and the resistance did not change
    assert s.capacity_flag_flight is None and s.resistance_flag_flight is None
    assert s.warnings == []
    # cycles = charge / capacity, summed; energy throughput = the flights' energy, summed
    assert d["cycles"] == pytest.approx(sum(p["cycles"] for p in points))
    assert 0.5 * 50 < d["cycles"] < 1.0 * 50  # each flight draws 60-90 % of the pack
    assert [p["flight"] for p in points] == list(range(1, 51))


def test_capacity_warning_at_the_right_flight(tmp_path, flag_logs):
    truth = [c for _, c in flag_logs]
    expected = _true_flag_flight(truth)
    assert expected is not None and expected < len(truth)  # the scenario crosses 80 %
    with _import(tmp_path, flag_logs, "pack-3") as book:
        (s,) = pack_summaries(book)
    print(f"flagged at flight {s.capacity_flag_flight}, the truth's rule at {expected}; fade "
          f"{-s.as_dict()['capacity_slope_pct_per_flight']:.3f} %/flight (truth 1.0)")
    assert s.capacity_flag_flight is not None, s.as_dict()
    assert abs(s.capacity_flag_flight - expected) <= 1, (s.capacity_flag_flight, expected)
    assert any("capacity below 80 %" in w for w in s.warnings)
    assert -s.as_dict()["capacity_slope_pct_per_flight"] == pytest.approx(1.0, rel=0.20)
