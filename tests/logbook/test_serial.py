"""A flight's pack from the battery serial the autopilot sent, when nobody named the pack.

The .tlog files are fleet logs with SMART_BATTERY_INFO frames encoded by pymavlink put in
front (autopilots send it when a ground station connects); the .ulg are pyulog's real PX4
sample logs (their battery_status.serial_number is 0: no serial) and a log written by the
analysis tests' ULog writer with a serial, read back by pyulog.
"""

from __future__ import annotations

import os
import sqlite3
import struct

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from gcs.logbook import Logbook, import_logs  # noqa: E402
from gcs.logbook.schema import MIGRATIONS, SCHEMA_VERSION, _statements  # noqa: E402
from gcs.logs import read_flight  # noqa: E402
from gcs.logs.frames import FrameWalk  # noqa: E402
from gcs.logs.tlog import battery_serial as tlog_serial  # noqa: E402
from gcs.logs.ulog import battery_serial as ulog_serial  # noqa: E402
from tests.analysis.logfactory import UlogTopic, write_ulog  # noqa: E402
from tests.logbook.fleet import distinct_flights  # noqa: E402


def _with_battery_info(src, dst, infos: list[tuple[int, int, bytes]]):
    """`src` with one SMART_BATTERY_INFO per (system id, battery id, serial) in front."""
    data = src.read_bytes()
    first_us = next(iter(FrameWalk(data))).time_us
    head = b""
    for sysid, battery_id, serial in infos:
        enc = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
        msg = mavlink.MAVLink_smart_battery_info_message(
            battery_id, 1, 1, 3300, 3200, 12, serial, b"F450 pack", 350, 3300, 3000, 3500)
        head += struct.pack(">Q", first_us) + msg.pack(enc)
    dst.write_bytes(head + data)
    return dst


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    return distinct_flights(tmp_path_factory.mktemp("serial"), 5, duration_s=40.0, seed=3000)


def test_tlog_serial_of_the_analysed_vehicle_and_battery(tmp_path, flights):
    log = _with_battery_info(flights[0], tmp_path / "info.tlog", [
        (1, 0, b"LP3300-0042"), (1, 1, b"SECOND-1"), (2, 0, b"OTHER-VEHICLE"), (1, 2, b"")])  # fmt: skip
    series = read_flight(log)
    assert (series.system_id, series.battery_id) == (1, 0)
    assert tlog_serial(log, series.system_id, series.battery_id) == "LP3300-0042"
    assert tlog_serial(log, 1, 1) == "SECOND-1"
    assert tlog_serial(log, 2, 0) == "OTHER-VEHICLE"
    assert tlog_serial(log, 1, 2) is None  # an all-zero serial is "not provided"
    assert tlog_serial(log, 3, 0) is None
    assert tlog_serial(flights[0]) is None  # no info message at all


def test_ulog_serial_zero_in_the_px4_samples_is_no_serial(sample_ulog_dir):
    for path in sorted(sample_ulog_dir.glob("*.ulg")):
        assert ulog_serial(path, read_flight(path).battery_id) is None, path.name


def test_ulog_serial_of_the_chosen_battery(tmp_path):
    fields = [("uint64_t", "timestamp"), ("float", "voltage_v"), ("float", "current_a"),
              ("uint16_t", "serial_number"), ("uint8_t", "id")]  # fmt: skip
    topics = [UlogTopic("battery_status", fields, [(1_000_000 + k * 500_000, 16.0 - 0.01 * k, 10.0,
                                                    serial, battery)
                                                   for k in range(20)], multi_id=battery - 1)
              for battery, serial in ((1, 4242), (2, 77))]  # fmt: skip
    log = write_ulog(tmp_path / "smart.ulg", topics)
    series = read_flight(log)
    assert series.battery_id == 0 and series.batteries_seen == [0, 1]
    assert ulog_serial(log, series.battery_id) == "4242"
    assert ulog_serial(log, 1) == "77"
    assert ulog_serial(tmp_path / "missing.ulg") is None


def test_pack_from_the_serial_when_no_pack_is_given(tmp_path, flights):
    s, s2 = b"LP3300-0042", b"LP3300-0099"
    named = _with_battery_info(flights[0], tmp_path / "a.tlog", [(1, 0, s)])
    again = _with_battery_info(flights[1], tmp_path / "b.tlog", [(1, 0, s)])
    swapped = _with_battery_info(flights[2], tmp_path / "c.tlog", [(1, 0, s2)])
    plain = flights[3]  # no serial: the vehicle's remembered pack
    with Logbook.open(tmp_path / "lb.sqlite") as book:
        assert not import_logs(book, [named], pack="blue-1", jobs=1).failed
        for log in (again, swapped, plain):
            assert not import_logs(book, [log], jobs=1).failed
        rows = {r["path"].rsplit("/", 1)[-1]: r for r in book.flights()}
        packs = dict(book.conn.execute("SELECT name, serial FROM packs").fetchall())
    got = {name: (r["pack"], r["pack_source"], r["battery_serial"]) for name, r in rows.items()}
    assert got == {
        "a.tlog": ("blue-1", "given", "LP3300-0042"),  # the name the user gave takes the serial
        "b.tlog": ("blue-1", "serial", "LP3300-0042"),
        "c.tlog": ("serial LP3300-0099", "serial", "LP3300-0099"),  # another battery flew
        plain.name: ("blue-1", "remembered", None),
    }
    assert packs == {"blue-1": "LP3300-0042", "serial LP3300-0099": "LP3300-0099"}


def test_a_version_2_logbook_gains_the_serial_column(tmp_path, flights):
    db = tmp_path / "v2.sqlite"
    with sqlite3.connect(db) as conn:
        for step in MIGRATIONS[:2]:
            for statement in _statements(step):
                conn.execute(statement)
        conn.execute("PRAGMA user_version = 2")
    with Logbook.open(db) as book:
        columns = {r[1] for r in book.conn.execute("PRAGMA table_info(flights)")}
        log = _with_battery_info(flights[4], tmp_path / "d.tlog", [(1, 0, b"SN-1")])
        assert not import_logs(book, [log], jobs=1).failed
        (row,) = book.flights()
    assert "battery_serial" in columns and SCHEMA_VERSION == 3
    assert (row["pack"], row["battery_serial"]) == ("serial SN-1", "SN-1")
