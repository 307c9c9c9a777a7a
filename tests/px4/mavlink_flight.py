"""Fly one mission over plain MAVLink (pymavlink) and record what the vehicle sends.

The same driver flies PX4 SITL and the built-in vehicle, so their behaviour can be compared
frame for frame (tests/sitl/test_px4_conformance.py), a fixture of PX4's behaviour can be
recorded (tests/px4/record_fixture.py), and flown times can be measured on the vehicle's own
clock without any ground-station latency in them (bench/px4.py).

It does what a ground station does: wait for the vehicle's heartbeat and a position, upload the
mission (MISSION_COUNT / MISSION_REQUEST_INT / MISSION_ITEM_INT / MISSION_ACK), download it
back, arm (MAV_CMD_COMPONENT_ARM_DISARM, retried while the vehicle says it is not ready, as
MAVSDK's users do), start it (MAV_CMD_DO_SET_MODE to AUTO.MISSION, as MAVSDK's
`mission.start_mission` does) and listen until the vehicle has landed and disarmed. Every loop
is bounded by a count and a deadline in wall-clock seconds.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

# PX4 custom mode: main mode in bits 16..23, sub mode in bits 24..31 (px4_custom_mode.h).
PX4_MAIN_AUTO = 4
PX4_SUB_MISSION = 4
MODE_NAMES = {
    (1, 0): "MANUAL", (2, 0): "ALTCTL", (3, 0): "POSCTL", (3, 1): "POSCTL", (5, 0): "ACRO",
    (6, 0): "OFFBOARD", (7, 0): "STABILIZED", (4, 1): "AUTO.READY", (4, 2): "AUTO.TAKEOFF",
    (4, 3): "AUTO.LOITER", (4, 4): "AUTO.MISSION", (4, 5): "AUTO.RTL", (4, 6): "AUTO.LAND",
    (4, 8): "AUTO.FOLLOW", (4, 9): "AUTO.PRECLAND",
}


def mode_name(custom_mode: int) -> str:
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    return MODE_NAMES.get((main, sub), MODE_NAMES.get((main, 0), f"{main}.{sub}"))


class FlightError(RuntimeError):
    pass


@dataclass
class Sample:
    t_s: float  # vehicle time since boot
    x_m: float  # LOCAL_POSITION_NED turned to ENU
    y_m: float
    z_m: float
    vx_mps: float
    vy_mps: float
    vz_mps: float


@dataclass
class FlightRecord:
    """What one flight showed (vehicle times in seconds since the vehicle's boot)."""

    counts: Counter = field(default_factory=Counter)  # message type -> frames while armed
    first_t_s: float | None = None
    armed_t_s: float | None = None
    disarmed_t_s: float | None = None
    takeoff_t_s: float | None = None  # first climb above 0.3 m
    landed_t_s: float | None = None  # EXTENDED_SYS_STATE says on ground again
    modes: list[str] = field(default_factory=list)  # mode sequence (changes only)
    landed_states: list[int] = field(default_factory=list)  # EXTENDED_SYS_STATE changes
    acks: list[dict[str, Any]] = field(default_factory=list)  # COMMAND_ACKs we got
    status_texts: list[tuple[int, str]] = field(default_factory=list)
    upload_ack: int | None = None
    download: list[dict[str, Any]] = field(default_factory=list)  # items read back
    download_count: int | None = None
    reached: list[int] = field(default_factory=list)  # MISSION_ITEM_REACHED seqs
    track: list[Sample] = field(default_factory=list)
    params: dict[str, float] = field(default_factory=dict)

    @property
    def flight_time_s(self) -> float | None:
        """Armed to disarmed, on the vehicle's clock (what `eepp fly` reports)."""
        if self.armed_t_s is None or self.disarmed_t_s is None:
            return None
        return self.disarmed_t_s - self.armed_t_s

    @property
    def armed_duration_s(self) -> float:
        return (self.disarmed_t_s or 0.0) - (self.armed_t_s or 0.0)

    def rates_hz(self) -> dict[str, float]:
        d = self.armed_duration_s
        return {k: v / d for k, v in sorted(self.counts.items())} if d > 0 else {}


class MavlinkFlight:
    """A ground station on UDP `port` (the vehicle sends there), talking to the first autopilot it hears."""

    def __init__(self, port: int, *, wall_timeout_s: float = 600.0) -> None:
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=245,
                                               source_component=190, dialect="common")
        self.deadline = time.monotonic() + wall_timeout_s
        self.rec = FlightRecord()
        self.t_s = 0.0  # latest vehicle time seen
        self.armed = False
        self.custom_mode = 0
        self.landed_state = 0
        self.have_position = False
        self._last_hb = 0.0
        self._recording = False
        self.sysid: int | None = None  # the vehicle's system id (from its heartbeat)

    def close(self) -> None:
        self.conn.close()

    # -- receiving ---------------------------------------------------------------------
    def _recv(self, timeout_s: float = 0.2) -> Any:
        if time.monotonic() > self.deadline:
            raise FlightError("flight driver: wall-clock deadline passed")
        now = time.monotonic()
        if now - self._last_hb > 1.0:  # a GCS heartbeat at 1 Hz, like QGC and MAVSDK
            self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self._last_hb = now
        msg = self.conn.recv_match(blocking=True, timeout=timeout_s)
        if msg is None:
            return None
        if self.sysid is None:
            # PX4 SITL instance I is system I + 1: take the first autopilot heartbeat's
            if msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 1 and msg.type != mavlink.MAV_TYPE_GCS:
                self.sysid = msg.get_srcSystem()
            else:
                return None
        if msg.get_srcSystem() != self.sysid:
            return None
        self._observe(msg)
        return msg

    def _observe(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return
        r = self.rec
        tb = getattr(msg, "time_boot_ms", None)
        if tb is not None and msg.get_srcComponent() == 1:
            self.t_s = tb / 1000.0
            if r.first_t_s is None:
                r.first_t_s = self.t_s
        if self._recording:
            r.counts[kind] += 1
        if kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
            # HEARTBEAT comes at 1 Hz: its armed flag is a second late at worst, so the arming
            # ACK and the "Disarmed" STATUSTEXT time the flight when they came (both are sent
            # the moment it happens, and a 50-100 Hz message stamps the vehicle clock).
            armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            if armed and not self.armed:
                r.armed_t_s = r.armed_t_s if r.armed_t_s is not None else self.t_s
                self._recording = True
            if self.armed and not armed and r.disarmed_t_s is None:
                r.disarmed_t_s = self.t_s
            self.armed = armed
            self.custom_mode = msg.custom_mode
            name = mode_name(msg.custom_mode)
            if not r.modes or r.modes[-1] != name:
                r.modes.append(name)
        elif kind == "EXTENDED_SYS_STATE":
            if not r.landed_states or r.landed_states[-1] != msg.landed_state:
                r.landed_states.append(msg.landed_state)
            if (msg.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND and r.takeoff_t_s is not None
                    and r.landed_t_s is None):
                r.landed_t_s = self.t_s
            self.landed_state = msg.landed_state
        elif kind == "STATUSTEXT":
            r.status_texts.append((msg.severity, msg.text))
            if msg.text.startswith("Disarmed") and r.armed_t_s is not None and r.disarmed_t_s is None:
                r.disarmed_t_s = self.t_s
        elif kind == "COMMAND_ACK":
            r.acks.append({"command": msg.command, "result": msg.result})
            if (msg.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM and msg.result == mavlink.MAV_RESULT_ACCEPTED
                    and r.armed_t_s is None):
                r.armed_t_s = self.t_s
                self._recording = True
        elif kind == "MISSION_ITEM_REACHED":
            if not r.reached or r.reached[-1] != msg.seq:
                r.reached.append(msg.seq)
        elif kind == "GLOBAL_POSITION_INT":
            self.have_position = True
        elif kind == "LOCAL_POSITION_NED":
            if self.armed:
                r.track.append(Sample(msg.time_boot_ms / 1000.0, msg.y, msg.x, -msg.z, msg.vy, msg.vx, -msg.vz))
                if r.takeoff_t_s is None and -msg.z > 0.3:
                    r.takeoff_t_s = msg.time_boot_ms / 1000.0

    def _wait(self, pred: Any, what: str, timeout_s: float) -> Any:
        end = time.monotonic() + timeout_s
        for _ in range(1_000_000):
            if time.monotonic() > end:
                raise FlightError(f"flight driver: no {what} within {timeout_s:.0f} s")
            msg = self._recv()
            if msg is not None and pred(msg):
                return msg
        raise FlightError(f"flight driver: no {what}")

    # -- the steps -----------------------------------------------------------------------
    def wait_ready(self, timeout_s: float = 60.0) -> None:
        self._wait(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1, "heartbeat", timeout_s)
        self._wait(lambda m: self.have_position and m.get_type() == "GLOBAL_POSITION_INT", "position", timeout_s)

    def read_params(self, names: tuple[str, ...], timeout_s: float = 10.0) -> dict[str, float]:
        """PARAM_REQUEST_READ by name, floats as sent (REAL32 parameters only are meaningful)."""
        out: dict[str, float] = {}
        for name in names:
            for _ in range(3):
                self.conn.mav.param_request_read_send(self.sysid, 1, name.encode(), -1)
                try:
                    msg = self._wait(lambda m, n=name: m.get_type() == "PARAM_VALUE" and m.param_id == n,
                                     f"value of {name}", timeout_s / 3)
                except FlightError:
                    continue
                out[name] = float(msg.param_value)
                break
        return out

    def upload(self, rows: list[Any], timeout_s: float = 30.0) -> None:
        mav = self.conn.mav
        mav.mission_count_send(self.sysid, 1, len(rows), mavlink.MAV_MISSION_TYPE_MISSION)
        end = time.monotonic() + timeout_s
        for _ in range(100_000):
            if time.monotonic() > end:
                raise FlightError("flight driver: mission upload timed out")
            msg = self._recv()
            if msg is None:
                continue
            kind = msg.get_type()
            if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and msg.seq < len(rows):
                r = rows[msg.seq]
                mav.mission_item_int_send(self.sysid, 1, r.seq, r.frame, r.command, r.current, r.autocontinue,
                                          r.param1, r.param2, r.param3, r.param4, r.x, r.y, r.z,
                                          mavlink.MAV_MISSION_TYPE_MISSION)
            elif kind == "MISSION_ACK":
                self.rec.upload_ack = msg.type
                if msg.type != mavlink.MAV_MISSION_ACCEPTED:
                    raise FlightError(f"flight driver: mission refused (MAV_MISSION_RESULT {msg.type})")
                return
        raise FlightError("flight driver: mission upload did not finish")

    def download(self, timeout_s: float = 30.0) -> list[dict[str, Any]]:
        mav = self.conn.mav
        mav.mission_request_list_send(self.sysid, 1, mavlink.MAV_MISSION_TYPE_MISSION)
        count = self._wait(lambda m: m.get_type() == "MISSION_COUNT", "MISSION_COUNT", timeout_s).count
        self.rec.download_count = count
        items: list[dict[str, Any]] = []
        for seq in range(count):
            for attempt in range(3):
                mav.mission_request_int_send(self.sysid, 1, seq, mavlink.MAV_MISSION_TYPE_MISSION)
                try:
                    m = self._wait(lambda m, s=seq: m.get_type() in ("MISSION_ITEM_INT", "MISSION_ITEM")
                                   and m.seq == s, f"mission item {seq}", timeout_s / 3)
                except FlightError:
                    if attempt == 2:
                        raise
                    continue
                items.append({"seq": m.seq, "type": m.get_type(), "frame": m.frame, "command": m.command,
                              "current": m.current, "autocontinue": m.autocontinue,
                              "params": [_num(m.param1), _num(m.param2), _num(m.param3), _num(m.param4)],
                              "x": m.x, "y": m.y, "z": round(float(m.z), 3)})
                break
        mav.mission_ack_send(self.sysid, 1, mavlink.MAV_MISSION_ACCEPTED, mavlink.MAV_MISSION_TYPE_MISSION)
        self.rec.download = items
        return items

    def command(self, command: int, *params: float, timeout_s: float = 5.0) -> int:
        p = list(params) + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(self.sysid, 1, command, 0, *p)
        ack = self._wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == command,
                         f"COMMAND_ACK for {command}", timeout_s)
        return int(ack.result)

    def arm(self, attempts: int = 30) -> None:
        for _ in range(attempts):
            if self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED:
                return
            self._pause(1.0)
        raise FlightError(f"flight driver: the vehicle refused to arm {attempts} times")

    def start_mission(self) -> int:
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        return self.command(mavlink.MAV_CMD_DO_SET_MODE, base, PX4_MAIN_AUTO, PX4_SUB_MISSION)

    def _pause(self, wall_s: float) -> None:
        end = time.monotonic() + wall_s
        while time.monotonic() < end:
            self._recv(0.05)

    def follow(self, timeout_s: float = 600.0) -> None:
        """Listen until the vehicle has been armed and its heartbeat says disarmed again."""
        self._wait(lambda m: self.rec.disarmed_t_s is not None and not self.armed and m.get_type() == "HEARTBEAT",
                   "landing and disarm", timeout_s)
        self._pause(0.5)  # the last STATUSTEXTs after disarming


def fly(port: int, mission: Any = None, *, rows: list[Any] | None = None, wall_timeout_s: float = 900.0,
        params: tuple[str, ...] = ()) -> FlightRecord:
    """Upload (a planner Mission, or `rows` as gcs.link.mission_items.RawItem), verify by
    download, arm, start, follow to disarm; return what was seen."""
    from gcs.link.mission_items import raw_items

    flight = MavlinkFlight(port, wall_timeout_s=wall_timeout_s)
    try:
        flight.wait_ready()
        if params:
            flight.rec.params.update(flight.read_params(params))
        flight.upload(rows if rows is not None else raw_items(mission))
        flight.download()
        flight.arm()
        result = flight.start_mission()
        if result != mavlink.MAV_RESULT_ACCEPTED:
            raise FlightError(f"flight driver: mission start refused (MAV_RESULT {result})")
        flight.follow(wall_timeout_s)
        return flight.rec
    finally:
        flight.close()


def _num(v: float) -> float | None:
    """JSON-safe float (NaN -> None), rounded like the wire's float32."""
    return None if not math.isfinite(v) else round(float(v), 4)
