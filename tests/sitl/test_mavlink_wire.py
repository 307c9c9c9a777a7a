"""The vehicle on the wire, through pymavlink: the right answer to good and bad input."""

from __future__ import annotations

import os
import socket
import struct
import time

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from tests.vehicle import free_udp_port, running_vehicle  # noqa: E402

pytestmark = pytest.mark.timeout(60)


RCVBUF_BYTES = 4 << 20  # Linux's usual rmem_max; the kernel clamps a larger request to it


class Gcs:
    """A pymavlink ground station listening where the vehicle sends.

    At 10x the vehicle streams ~900 datagrams a wall second. The default UDP receive buffer
    (rmem_default, ~208 KiB; a small datagram costs ~1 KiB of it) holds a fraction of a
    second of that, and the kernel silently drops what arrives while it is full, a
    COMMAND_ACK as readily as an ATTITUDE. So the socket asks for a few MiB: seconds of
    telemetry may wait while the test is busy elsewhere.
    """

    def __init__(self, port: int) -> None:
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=250,
                                               source_component=190)
        self.conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
        hb = self.conn.wait_heartbeat(timeout=10)
        assert hb is not None, "no HEARTBEAT from the vehicle"
        self.heartbeat = hb
        self.mav = self.conn.mav

    def recv(self, kind: str | list[str], timeout_s: float = 3.0, where=lambda m: True):
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            m = self.conn.recv_match(type=kind, blocking=True, timeout=max(0.01, end - time.monotonic()))
            if m is not None and where(m):
                return m
        return None

    def command(self, cmd: int, *params: float):
        p = list(params) + [0.0] * (7 - len(params))
        self.mav.command_long_send(1, 1, cmd, 0, *p)
        return self.recv("COMMAND_ACK", where=lambda m: m.command == cmd)

    @property
    def vehicle_address(self) -> tuple[str, int]:
        return next(iter(self.conn.clients))

    def close(self) -> None:
        self.conn.close()


@pytest.fixture
def gcs():
    with running_vehicle(speed=5) as v:
        g = Gcs(v.port)
        try:
            yield g
        finally:
            g.close()


def test_mavutil_connects_and_sees_a_px4_quadrotor(gcs):
    hb = gcs.heartbeat
    assert hb.type == mavlink.MAV_TYPE_QUADROTOR and hb.autopilot == mavlink.MAV_AUTOPILOT_PX4
    assert hb.custom_mode == (4 << 16) | (3 << 24)  # AUTO.LOITER (Hold)
    gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
    got = {m.get_type(): m for m in (gcs.recv(["COMMAND_ACK", "AUTOPILOT_VERSION"]) for _ in range(2)) if m}
    assert got["COMMAND_ACK"].result == mavlink.MAV_RESULT_ACCEPTED
    version = got["AUTOPILOT_VERSION"]
    assert version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    for kind in ("ATTITUDE", "GLOBAL_POSITION_INT", "GPS_RAW_INT", "SYS_STATUS", "VFR_HUD",
                 "EXTENDED_SYS_STATE", "LOCAL_POSITION_NED", "BATTERY_STATUS", "SYSTEM_TIME"):
        assert gcs.recv(kind) is not None, kind


def test_unknown_command_is_unsupported_and_malformed_frames_are_survived(gcs):
    assert gcs.command(31999).result == mavlink.MAV_RESULT_UNSUPPORTED
    # Garbage, a truncated frame and a frame with a broken CRC, straight at the vehicle.
    good = mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
    frame = bytearray(good.pack(gcs.mav))
    broken = bytearray(frame)
    broken[-1] ^= 0xFF
    peer = gcs.conn.port
    for junk in (b"\xfd\x09", os.urandom(300), bytes(frame[:7]), bytes(broken), b"\xfe" + os.urandom(40)):
        peer.sendto(junk, gcs.vehicle_address)
    assert gcs.command(31998).result == mavlink.MAV_RESULT_UNSUPPORTED  # still alive, still right
    cmd_int = gcs.mav.command_int_send
    cmd_int(1, 1, 0, 31997, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    assert gcs.recv("COMMAND_ACK", where=lambda m: m.command == 31997).result == mavlink.MAV_RESULT_UNSUPPORTED


def _upload_first_item(gcs, count: int, item) -> int:
    gcs.mav.mission_count_send(1, 1, count, 0)
    if count > 1000:
        return gcs.recv("MISSION_ACK").type
    req = gcs.recv(["MISSION_REQUEST_INT", "MISSION_ACK"])
    assert req.get_type() == "MISSION_REQUEST_INT" and req.seq == 0
    gcs.mav.send(item)
    return gcs.recv("MISSION_ACK").type


def _item(seq=0, frame=6, command=16, lat=47.3978, lon=8.5456, alt=10.0):
    return mavlink.MAVLink_mission_item_int_message(1, 1, seq, frame, command, 0, 1, 0, 2, 0, 0,
                                                    int(lat * 1e7), int(lon * 1e7), alt, 0)


def test_bad_missions_are_refused_with_px4_results(gcs):
    assert _upload_first_item(gcs, 5000, None) == mavlink.MAV_MISSION_NO_SPACE
    assert _upload_first_item(gcs, 2, _item(lat=95.0)) == mavlink.MAV_MISSION_INVALID_PARAM5_X
    assert _upload_first_item(gcs, 2, _item(lon=-190.0)) == mavlink.MAV_MISSION_INVALID_PARAM6_Y
    assert _upload_first_item(gcs, 2, _item(command=31000)) == mavlink.MAV_MISSION_UNSUPPORTED
    assert _upload_first_item(gcs, 2, _item(frame=mavlink.MAV_FRAME_LOCAL_NED)) == mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    # Nothing was stored, and a good one-item mission still goes through.
    assert _upload_first_item(gcs, 1, _item()) == mavlink.MAV_MISSION_ACCEPTED
    gcs.mav.mission_request_list_send(1, 1, 0)
    assert gcs.recv("MISSION_COUNT").count == 1
    gcs.mav.mission_set_current_send(1, 1, 0)
    assert gcs.recv("MISSION_CURRENT", where=lambda m: m.total == 1).seq == 0
    ack = gcs.command(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 5)
    assert ack.result == mavlink.MAV_RESULT_DENIED  # no item 5 in a one-item mission
    gcs.mav.mission_clear_all_send(1, 1, 0)
    assert gcs.recv("MISSION_ACK").type == mavlink.MAV_MISSION_ACCEPTED
    gcs.mav.mission_request_list_send(1, 1, 0)
    assert gcs.recv("MISSION_COUNT").count == 0


def test_parameters_read_and_set_with_px4_int_encoding(gcs):
    gcs.mav.param_request_read_send(1, 1, b"BAT_LOW_THR", -1)
    p = gcs.recv("PARAM_VALUE", where=lambda m: m.param_id == "BAT_LOW_THR")
    assert p.param_value == pytest.approx(0.15) and p.param_type == mavlink.MAV_PARAM_TYPE_REAL32
    gcs.mav.param_request_read_send(1, 1, b"COM_LOW_BAT_ACT", -1)
    p = gcs.recv("PARAM_VALUE", where=lambda m: m.param_id == "COM_LOW_BAT_ACT")
    assert p.param_type == mavlink.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", p.param_value))[0] == 3  # bytewise, as PX4
    raw0 = struct.unpack("<f", struct.pack("<i", 0))[0]
    gcs.mav.param_set_send(1, 1, b"COM_LOW_BAT_ACT", raw0, mavlink.MAV_PARAM_TYPE_INT32)
    p = gcs.recv("PARAM_VALUE", where=lambda m: m.param_id == "COM_LOW_BAT_ACT")
    assert struct.unpack("<i", struct.pack("<f", p.param_value))[0] == 0
    gcs.mav.param_request_list_send(1, 1)
    first = gcs.recv("PARAM_VALUE")
    assert first.param_count >= 20


def test_message_interval_changes_battery_status_rate_in_vehicle_time(gcs):
    ack = gcs.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_BATTERY_STATUS, 50_000)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    boot_ms, count, end = [], 0, time.monotonic() + 3.0
    last = None
    while time.monotonic() < end and count < 60:
        m = gcs.recv(["ATTITUDE", "BATTERY_STATUS"], timeout_s=1.0)
        if m is None:
            continue
        if m.get_type() == "ATTITUDE":
            last = m.time_boot_ms
        elif last is not None:
            boot_ms.append(last)
            count += 1
    span_s = (boot_ms[-1] - boot_ms[10]) / 1000.0
    rate = (len(boot_ms) - 11) / span_s
    assert rate == pytest.approx(20.0, rel=0.25)
    gcs.mav.timesync_send(0, 123456789)
    sync = gcs.recv("TIMESYNC", where=lambda m: m.ts1 == 123456789)
    assert sync.tc1 > 0


def test_denied_and_ignored_commands():
    with running_vehicle(speed=5, deny_command=[400], ignore_command=[22]) as v:
        g = Gcs(v.port)
        try:
            assert g.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mavlink.MAV_RESULT_DENIED
            g.mav.command_long_send(1, 1, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 0)
            assert g.recv("COMMAND_ACK", timeout_s=1.0, where=lambda m: m.command == 22) is None
        finally:
            g.close()


def test_two_ground_stations_at_once_and_a_peer_that_only_talks_to_us():
    second = free_udp_port()
    with running_vehicle(speed=5, connect=[f"udpout://127.0.0.1:{second}"]) as v:
        a, b = Gcs(v.port), Gcs(second)
        try:
            assert b.command(31999).result == mavlink.MAV_RESULT_UNSUPPORTED
            # A third station that nobody configured: it writes first, then gets telemetry.
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                s.bind(("127.0.0.1", 0))
                s.settimeout(2.0)
                hb = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
                s.sendto(hb.pack(mavlink.MAVLink(None, 251, 190)), b.vehicle_address)
                data, _ = s.recvfrom(4096)
                assert data[0] == 0xFD  # MAVLink 2 frames from the vehicle
            assert a.recv("HEARTBEAT") is not None
        finally:
            a.close()
            b.close()


def test_listening_endpoint_for_a_ground_station_that_sends_first():
    port = free_udp_port()
    proc_port = free_udp_port()
    with running_vehicle(speed=5, port=proc_port, connect=[f"udpin://127.0.0.1:{port}"]) as v:
        assert v.url == f"udpin://127.0.0.1:{proc_port}"  # the first --connect is the default udpout
        conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=252)
        try:
            conn.mav.heartbeat_send(6, 8, 0, 0, 4)
            hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
            assert hb is not None and hb.autopilot == mavlink.MAV_AUTOPILOT_PX4
        finally:
            conn.close()
