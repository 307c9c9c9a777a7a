"""Reading PX4 .ulg: real logs from pyulog's test folder and logs written to order."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.errors import UserError
from gcs.logs import read_flight
from tests.analysis.conftest import SHORT


@pytest.mark.sample_logs
def test_real_log_with_two_batteries_is_read_by_battery_id(sample_ulog_dir):
    path = sample_ulog_dir / "sample_log_small.ulg"
    first = read_flight(path)
    assert first.batteries_seen == [0, 1] and first.battery_id == 0
    assert np.median(first.battery.pack_voltage_v) == pytest.approx(23.4, abs=0.3)
    assert first.current_measured and np.nanmax(first.battery.current_a) > 0.5
    second = read_flight(path, battery_id=1)
    assert np.median(second.battery.pack_voltage_v) == pytest.approx(49.8, abs=0.3)
    assert second.cell_count == 12
    # PX4 fills voltage_cell_v with pack / cell_count when it measures no cells: not cells
    assert first.pack_voltage_only and any("divided by cell_count" in n for n in first.notes)
    # no vehicle_global_position in this log: GPS position instead, said so
    assert len(first.position) > 10 and any("vehicle_gps_position" in n for n in first.notes)
    with pytest.raises(UserError, match="no battery with id 3"):
        read_flight(path, battery_id=3)


@pytest.mark.sample_logs
def test_real_px4_sitl_log_has_no_current_and_a_falling_remaining(sample_ulog_dir):
    s = read_flight(sample_ulog_dir / "sample_px4_events.ulg")
    assert not s.current_measured
    assert s.battery.remaining_pct[0] == pytest.approx(100.0)
    assert s.battery.remaining_pct[-1] < 95.0
    assert s.duration_s == pytest.approx(31, abs=1.5)
    assert "AUTO.LOITER" in set(s.modes.mode)


@pytest.mark.sample_logs
def test_every_real_log_analyses_end_to_end(sample_ulog_dir):
    from gcs.analysis import analyze_flight

    for path in sorted(sample_ulog_dir.glob("*.ulg")):
        a = analyze_flight(read_flight(path))
        f = a.figures()
        assert 0.0 <= f["soc_end_pct"] <= 110.0, path
        assert np.isfinite(f["min_cell_v"]), path


def test_generated_ulog_with_cells_and_current(cell_ulog):
    s = read_flight(cell_ulog)
    assert s.cell_count == 4 and not s.pack_voltage_only and s.current_measured
    t = s.battery.t_s[20]
    # the writer puts ULog time 1 s after the flight's t = 0
    np.testing.assert_allclose(s.battery.cell_voltages_v[20], SHORT.cell_voltages_v(t - 1.0), atol=1e-4)
    assert list(dict.fromkeys(s.modes.mode)) == ["AUTO.TAKEOFF", "AUTO.MISSION", "AUTO.LOITER", "AUTO.LAND"]
    assert s.position.z_m.max() == pytest.approx(SHORT.cruise_alt_m, abs=0.1)


def test_old_px4_field_names_are_understood(old_ulog):
    s = read_flight(old_ulog)
    assert len(s.battery) > 100 and s.pack_voltage_only and not s.current_measured
    assert np.isfinite(s.battery.consumed_mah).all()


def test_ulog_without_battery_topic_is_one_clear_error(no_battery_ulog):
    with pytest.raises(UserError, match="no battery_status topic in the .ulg"):
        read_flight(no_battery_ulog)


def test_truncated_ulog_is_partial_and_says_where(cell_ulog, tmp_path):
    data = cell_ulog.read_bytes()
    cut = int(len(data) * 0.7) + 3
    path = tmp_path / "cut.ulg"
    path.write_bytes(data[:cut])
    s = read_flight(path)
    assert s.partial and s.damage[0].kind == "truncated"
    assert cut - 200 < s.damage[0].offset_bytes < cut
    assert 0 < len(s.battery) < len(read_flight(cell_ulog).battery)


def test_ulog_cut_inside_its_header(cell_ulog, tmp_path):
    path = tmp_path / "head.ulg"
    path.write_bytes(cell_ulog.read_bytes()[:120])
    with pytest.raises(UserError, match=r"no battery_status topic in the .ulg before the damage \(truncated at byte"):
        read_flight(path)
