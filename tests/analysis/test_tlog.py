"""Reading .tlog files: timing on the vehicle clock, vehicle/battery choice, PX4 quirks, damage."""

from __future__ import annotations

import re
import struct

import numpy as np
import pytest

from gcs.errors import UserError
from gcs.logs import read_flight
from tests.analysis.conftest import SHORT, SPEED
from tests.analysis.logfactory import QGC_RATES, _schedule


def battery_truth_times() -> np.ndarray:
    return np.array([t for t, name in _schedule(QGC_RATES, SHORT.duration_s) if name == "BATTERY_STATUS"])


def test_battery_samples_are_on_the_vehicle_clock_of_a_sped_up_vehicle(qgc_tlog):
    s = read_flight(qgc_tlog)
    assert s.time_source == "vehicle"
    # The tlog's arrival times run 10x slower than the vehicle: stamping by arrival time
    # would put the last sample at ~12 s instead of ~119 s.
    np.testing.assert_allclose(s.battery.t_s, battery_truth_times(), atol=5e-3)
    assert s.cell_count == 4 and not s.pack_voltage_only
    t = s.battery.t_s[10]
    np.testing.assert_allclose(s.battery.cell_voltages_v[10], SHORT.cell_voltages_v(t), atol=2e-3)
    np.testing.assert_allclose(s.battery.current_a[10], SHORT.current_a(t), atol=0.01)
    assert s.battery.remaining_pct[0] == pytest.approx(100 * SHORT.pack_soc(s.battery.t_s[0]), abs=1)


def test_position_mode_and_mission_progress(qgc_tlog):
    s = read_flight(qgc_tlog)
    p = s.position
    assert len(p) == pytest.approx(50 * SHORT.duration_s, rel=0.01)  # every GLOBAL_POSITION_INT
    i = len(p) // 3
    x, y, z, *_ = SHORT.position(p.t_s[i])
    assert (p.x_m[i], p.y_m[i], p.z_m[i]) == pytest.approx((x, y, z), abs=0.3)
    assert list(s.modes.mode[:3]) == ["AUTO.TAKEOFF", "AUTO.MISSION", "AUTO.LOITER"]  # PX4 names (gcs.px4_modes)
    assert s.modes.armed[0] and not s.modes.armed[-1]
    assert list(s.mission.seq) == [0, 1, 2, 3, 4, 5] and set(s.mission.total) == {6}


def test_several_vehicles_and_batteries_are_chosen_by_id(multi_tlog):
    default = read_flight(multi_tlog)
    assert default.systems_seen == [1, 2] and default.batteries_seen == [0, 1]
    assert default.system_id == 1 and default.battery_id == 0
    assert any("--system-id" in n for n in default.notes)
    assert any("--battery-id" in n for n in default.notes)
    second = read_flight(multi_tlog, system_id=2, battery_id=1)
    assert second.system_id == 2 and second.battery_id == 1
    # battery 1 of the factory draws 1.25x the current of battery 0
    ratio = np.nanmedian(second.battery.current_a / default.battery.current_a)
    assert ratio == pytest.approx(1.25, rel=0.01)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [({"system_id": 7}, "no vehicle with system id 7 (vehicles in the file: 1, 2)"),
     ({"battery_id": 5}, "no battery with id 5")],
)  # fmt: skip
def test_asking_for_an_absent_vehicle_or_battery_says_what_is_there(multi_tlog, kwargs, message):
    with pytest.raises(UserError, match=re.escape(message)):
        read_flight(multi_tlog, **kwargs)


def test_px4_sitl_pack_voltage_in_slot_0_and_current_minus_one(px4_sitl_tlog):
    s = read_flight(px4_sitl_tlog)
    assert s.pack_voltage_only and s.battery.cell_voltages_v is None
    assert not s.current_measured and np.isnan(s.battery.current_a).all()
    assert s.battery.pack_voltage_v[0] == pytest.approx(sum(SHORT.cell_voltages_v(s.battery.t_s[0])), abs=0.01)
    assert any("whole-pack voltage" in n for n in s.notes)
    assert any("current not measured" in n for n in s.notes)


def test_without_timestamped_messages_the_tlog_clock_is_used_and_said(untimed_tlog):
    s = read_flight(untimed_tlog)
    assert s.time_source == "tlog"
    assert any("tlog's arrival times" in n for n in s.notes)
    # arrival time of a 10x vehicle: the flight looks 10x shorter, as it was on the ground
    assert s.battery.t_s[-1] == pytest.approx(battery_truth_times()[-1] / SPEED, abs=0.2)


def test_truncated_tlog_is_read_up_to_the_cut_and_says_where(qgc_tlog, tmp_path):
    data = qgc_tlog.read_bytes()
    cut = len(data) // 2 + 5
    path = tmp_path / "cut.tlog"
    path.write_bytes(data[:cut])
    s = read_flight(path)
    assert s.partial
    (damage,) = s.damage
    assert damage.kind == "truncated" and cut - 300 < damage.offset_bytes < cut
    assert 0.4 * len(battery_truth_times()) < len(s.battery) < 0.6 * len(battery_truth_times())


def test_corrupt_bytes_in_the_middle_are_skipped_and_located(qgc_tlog, tmp_path):
    data = bytearray(qgc_tlog.read_bytes())
    start = len(data) // 3
    data[start : start + 700] = b"\x55" * 700
    path = tmp_path / "corrupt.tlog"
    path.write_bytes(bytes(data))
    s = read_flight(path)
    assert s.partial
    corrupt = [d for d in s.damage if d.kind == "corrupt"]
    # found at the first frame boundary that does not hold a frame: inside the garbage
    assert corrupt and start - 300 < corrupt[0].offset_bytes < start + 700
    assert "resumed at byte" in corrupt[0].detail
    # everything after the damage is still read
    assert len(s.battery) >= len(battery_truth_times()) - 2


def test_a_frame_with_a_bad_crc_is_dropped_and_reported(qgc_tlog, tmp_path):
    data = bytearray(qgc_tlog.read_bytes())
    # find the first BATTERY_STATUS frame (MAVLink 2, msgid 147) and flip a payload byte
    pos = 0
    while True:
        if data[pos + 8] == 0xFD and data[pos + 15] == 147:
            break
        pos += 8 + 12 + data[pos + 9]
    data[pos + 8 + 12] ^= 0xFF
    path = tmp_path / "crc.tlog"
    path.write_bytes(bytes(data))
    s = read_flight(path)
    assert [d.kind for d in s.damage] == ["crc"] and s.damage[0].offset_bytes == pos
    assert len(s.battery) == len(battery_truth_times()) - 1


def test_a_file_that_is_no_log_is_refused_in_one_line(tmp_path):
    junk = tmp_path / "notes.tlog"
    junk.write_bytes(b"this is a shopping list, not telemetry\n" * 20)
    with pytest.raises(UserError, match=r"notes.tlog: not a flight log"):
        read_flight(junk)
    empty = tmp_path / "empty.tlog"
    empty.write_bytes(b"")
    with pytest.raises(UserError, match="empty file"):
        read_flight(empty)


def test_frames_of_a_ground_station_only_are_no_vehicle(tmp_path):
    from pymavlink.dialects.v20 import common as mavlink

    enc = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    hb = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
    path = tmp_path / "gcs.tlog"
    path.write_bytes(b"".join(struct.pack(">Q", 1_760_000_000_000_000 + k) + hb.pack(enc) for k in range(5)))
    with pytest.raises(UserError, match="no vehicle telemetry"):
        read_flight(path)


def test_mission_planner_style_mavlink1_ardupilot_log(tmp_path):
    from pymavlink.dialects.v20 import common as mavlink

    from tests.analysis.logfactory import TlogWriter

    path = tmp_path / "ardupilot.tlog"
    with TlogWriter(path) as w:
        for k in range(20):
            wall = 1_760_000_000.0 + k
            # ArduCopter (autopilot 3, quadrotor) in AUTO (custom mode 3), armed
            w.write(mavlink.MAVLink_heartbeat_message(2, 3, 129, 3, 4, 3), wall, mavlink1=True)
            w.write(mavlink.MAVLink_system_time_message(0, 5000 + 1000 * k), wall + 0.1, mavlink1=True)
            cells = [4100 - k, 4090 - k, 4095 - k, 4080 - k] + [65535] * 6
            w.write(mavlink.MAVLink_battery_status_message(0, 0, 0, 2500, cells, 1200, 10 * k, -1, 90, 0, 0,
                                                           [0] * 4, 0, 0), wall + 0.2, mavlink1=True)  # fmt: skip
    s = read_flight(path)
    assert set(s.modes.mode) == {"AUTO"} and s.modes.armed.all()
    assert s.cell_count == 4 and s.battery.cell_voltages_v[0, 0] == pytest.approx(4.1)
    np.testing.assert_allclose(s.battery.t_s[:3], [5.1, 6.1, 7.1], atol=0.01)  # 0.1 s after SYSTEM_TIME
    assert s.battery.current_a[0] == pytest.approx(12.0)


def test_a_recording_paused_for_hours_is_a_time_jump_not_damage(qgc_tlog, tmp_path):
    data = qgc_tlog.read_bytes()
    half = len(read_flight(qgc_tlog).battery)
    # the same file appended with its timestamps 5 hours later: two sessions in one file
    later = bytearray(data)
    pos = 0
    while pos < len(later):
        ts = struct.unpack_from(">Q", later, pos)[0]
        struct.pack_into(">Q", later, pos, ts + 5 * 3600 * 10**6)
        pos += 8 + (12 + later[pos + 9] if later[pos + 8] == 0xFD else 8 + later[pos + 9])
    path = tmp_path / "two-sessions.tlog"
    path.write_bytes(data + bytes(later))
    s = read_flight(path)
    assert not s.partial
    # the vehicle clock went back to 0 at the second session: a reboot, the busier boot kept
    assert any("rebooted" in n for n in s.notes) and len(s.battery) == half
    assert any("clock jumps 1 time(s)" in n for n in s.notes)


def test_the_sidecar_given_instead_of_the_tlog_points_to_it(qgc_tlog, tmp_path):
    import shutil

    tlog = tmp_path / "flight.tlog"
    shutil.copy(qgc_tlog, tlog)
    tlog.with_suffix(".json").write_text('{"app_version": "0.1.0", "gaps": []}')
    assert any("recorded by eepp 0.1.0" in n for n in read_flight(tlog).notes)
    with pytest.raises(UserError, match=r"flight.json: this is a recording's sidecar; analyse .*flight.tlog"):
        read_flight(tlog.with_suffix(".json"))


def _cut_at_a_frame_boundary(tlog, tmp_path, with_bytes: bool):
    """The first half of `tlog`, cut exactly between two frames, with our recorder's sidecar."""
    import json

    from gcs.logs.frames import FrameWalk

    data = tlog.read_bytes()
    frames = list(FrameWalk(data))
    keep = frames[len(frames) // 2]
    path = tmp_path / "cut.tlog"
    path.write_bytes(data[: keep.offset])
    meta = {"frames": len(frames), "app_version": "test"}
    if with_bytes:
        meta = {"bytes": len(data)}
    path.with_suffix(".json").write_text(json.dumps(meta))
    return path, len(frames), len(frames) // 2


def test_a_tlog_cut_at_a_frame_boundary_is_truncated_by_its_sidecar_count(qgc_tlog, tmp_path):
    # nothing in the bytes shows the cut: it read as complete ("flown vs predicted -50.98 %")
    path, total, kept = _cut_at_a_frame_boundary(qgc_tlog, tmp_path, with_bytes=False)
    s = read_flight(path)
    assert s.messages == kept
    assert s.partial
    (damage,) = s.damage
    assert damage.kind == "truncated" and damage.offset_bytes == path.stat().st_size
    assert f"{total - kept:,} of {total:,} frames" in damage.detail
    # the sidecar's byte count tells too, when it has no frame count
    path, total, kept = _cut_at_a_frame_boundary(qgc_tlog, tmp_path, with_bytes=True)
    (damage,) = read_flight(path).damage
    assert damage.kind == "truncated" and "bytes more were recorded" in damage.detail


def test_a_complete_recording_is_not_truncated(qgc_tlog, tmp_path):
    import json
    import shutil

    path = tmp_path / "whole.tlog"
    shutil.copy(qgc_tlog, path)
    n = read_flight(path).messages
    path.with_suffix(".json").write_text(json.dumps({"frames": n, "bytes": path.stat().st_size}))
    assert not read_flight(path).partial
