"""The recorder's files: a .tlog pymavlink reads (while it is still being written) + sidecar."""

from __future__ import annotations

import json
import time

from pymavlink.dialects.v20 import common as mavlink

from gcs.link import events as ev
from gcs.recorder import Recorder
from tests.gcs.helpers import tlog_frames

MAV = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)


def _frames(n: int) -> list[bytes]:
    out = []
    for i in range(n):
        out.append(mavlink.MAVLink_attitude_message(i * 20, 0.1, 0.2, 0.3, 0, 0, 0).pack(MAV))
        MAV.seq = (MAV.seq + 1) % 256
    return out


def test_tlog_round_trip_with_timestamps(tmp_path):
    frames = _frames(300)
    t0 = 1_800_000_000_000_000
    with Recorder.open(tmp_path, name="rt") as rec:
        for i, f in enumerate(frames):
            rec.write_frame(t0 + 1000 * i, f)
    back = tlog_frames(rec.tlog_path)
    assert [bytes(m.get_msgbuf()) for m in back] == frames
    assert [round(m._timestamp * 1e6) for m in back] == [t0 + 1000 * i for i in range(300)]
    meta = json.loads(rec.sidecar_path.read_text())
    assert meta["frames"] == 300 and meta["app_version"]


def test_frames_reach_the_disk_within_a_second_while_recording(tmp_path):
    rec = Recorder.open(tmp_path, name="live")
    frames = _frames(50)
    for f in frames[:40]:
        rec.write_frame(time.time_ns() // 1000, f)
    time.sleep(0.6)
    rec.on_event(ev.LinkHealth(wall_s=time.time(), vehicle_s=None, connected=True,
                               heartbeat_age_s=0.1, last_frame_age_s=0.6,
                               received_packets=40, lost_packets=0))  # fmt: skip
    assert len(tlog_frames(rec.tlog_path)) == 40  # read by another reader, file still open
    rec.close()


def test_gaps_and_notes_in_the_sidecar(tmp_path):
    rec = Recorder.open(tmp_path, name="gaps")

    def health(t: float, connected: bool, age: float) -> ev.LinkHealth:
        return ev.LinkHealth(wall_s=t, vehicle_s=None, connected=connected, heartbeat_age_s=age,
                             last_frame_age_s=age, received_packets=1, lost_packets=0)  # fmt: skip

    rec.note("mission", {"items": [1, 2]})
    rec.write_frame(99_000_000, _frames(1)[0])
    rec.on_event(health(100.0, False, 2.5))
    rec.on_event(health(104.0, True, 0.0))
    rec.close()
    meta = json.loads(rec.sidecar_path.read_text())
    assert meta["mission"] == {"items": [1, 2]}
    assert meta["gaps"] == [{"start_unix_s": 97.5, "end_unix_s": 104.0, "duration_s": 6.5}]
    assert not list(tmp_path.glob("*.tmp"))


def test_never_overwrites_and_discard_leaves_nothing(tmp_path):
    a = Recorder.open(tmp_path, name="same")
    b = Recorder.open(tmp_path, name="same")
    assert a.tlog_path != b.tlog_path
    a.write_frame(1_000_000, _frames(1)[0])
    a.close()
    b.discard()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["same.json", "same.tlog"]


def test_a_session_that_recorded_nothing_leaves_no_files(tmp_path):
    """Ctrl-C before connecting, a bad option, an unreachable vehicle: no empty .tlog."""
    rec = Recorder.open(tmp_path, name="aborted")
    rec.note("url", "udpin://0.0.0.0:14540")
    rec.close(summary={"outcome": "interrupted"})
    assert list(tmp_path.iterdir()) == []
