"""MAVLink frames -> typed telemetry events: the one translation the live and replay links share.

The live link decodes the very frames it records, and the replay link decodes the recording,
both through `TelemetryDecoder`, so a replay hands the estimator exactly what the live
session did. Frames are pymavlink message objects; arrival time is the microsecond wall
stamp the recorder writes.
"""

from __future__ import annotations

import logging
import math
import os
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field

os.environ.setdefault("MAVLINK20", "1")  # pymavlink speaks MAVLink 1 otherwise

from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from gcs.link import events as ev  # noqa: E402
from gcs.mavlink_battery import (  # noqa: E402
    BatteryFields,
    battery_status_fields,
    sys_status_fields,
)
from gcs.px4_modes import px4_mode_name  # noqa: E402,F401 - re-exported
from gcs.vehicle_clock import TIMESTAMPED_TYPES, VehicleClock  # noqa: E402

log = logging.getLogger(__name__)

LANDED_STATES = {0: "undefined", 1: "on_ground", 2: "in_air", 3: "takeoff", 4: "landing"}

PREARM_REPEAT_S = 1.0
_SYS_STATUS_FALLBACK_S = 5.0  # use SYS_STATUS only if no BATTERY_STATUS came this long
# Clock messages stamped in microseconds since boot instead of `time_boot_ms`.
_USEC_CLOCK_TYPES = frozenset({"HIGHRES_IMU"})
_STATUSTEXT_CHUNK = 50  # characters of text in one STATUSTEXT frame
STATUSTEXT_CHUNK_WAIT_S = 0.5  # a chunked text whose last chunk is this late is shown as it is


def _battery_event(
    fields: BatteryFields, wall_s: float, vehicle_s: float | None, battery_id: int, source: str
) -> ev.Battery:
    return ev.Battery(
        wall_s=wall_s,
        vehicle_s=vehicle_s,
        battery_id=battery_id,
        pack_voltage_v=fields.pack_voltage_v,
        cell_voltages_v=fields.cell_voltages_v,
        current_a=fields.current_a,
        consumed_ah=None if fields.consumed_mah is None else fields.consumed_mah / 1000.0,
        consumed_j=fields.consumed_j,
        remaining_pct=fields.remaining_pct,
        temperature_c=fields.temperature_c,
        source=source,
        note=fields.note,
    )


@dataclass
class _SeqTracker:
    """Frames lost on the way, per sender (system, component), from its 8-bit sequence numbers.

    Lost = how far a sender's sequence number advanced minus how many of its frames arrived,
    never below zero, so a duplicate or a frame one place out of order is not counted as
    loss. A jump of 128 or more is a reordering or a restart, not 200 lost frames: it
    advances nothing. (The 16 % "loss" once shown against PX4 came from frames we dropped
    ourselves, and from pymavlink's unknown messages, which lack a header: see `with_header`.)
    """

    last: dict[tuple[int, int], int] = field(default_factory=dict)
    advanced: dict[tuple[int, int], int] = field(default_factory=dict)
    arrived: dict[tuple[int, int], int] = field(default_factory=dict)
    received: int = 0

    def see(self, sysid: int, compid: int, seq: int) -> None:
        self.received += 1
        key = (sysid, compid)
        prev = self.last.get(key)
        if prev is None:  # the first frame of a sender sets its origin
            self.advanced[key] = self.arrived[key] = 0
            self.last[key] = seq
            return
        self.arrived[key] += 1
        step = (seq - prev) % 256
        if 0 < step < 128:
            self.advanced[key] += step
            self.last[key] = seq

    @property
    def lost(self) -> int:
        return sum(max(0, self.advanced[k] - self.arrived[k]) for k in self.advanced)


class TelemetryDecoder:
    """Stateful: keeps the vehicle clock, the last mode/armed/landed state and link counters.

    `ground_sysid` frames (our own GCS heartbeats forwarded back) are ignored; the vehicle
    is the first system that sends an autopilot HEARTBEAT.
    """

    def __init__(self, ground_sysid: int = 245) -> None:
        self.ground_sysid = ground_sysid
        self.vehicle_sysid: int | None = None
        self.autopilot: int | None = None
        self.vehicle_type: int | None = None
        self.clock = VehicleClock()
        self.seq = _SeqTracker()
        self.last_heartbeat_wall_s: float | None = None
        self.last_frame_wall_s: float | None = None
        self.first_frame_wall_s: float | None = None
        self.frames_from_vehicle = 0
        self._mode: tuple[int, int] | None = None
        self._armed: bool | None = None
        self._landed: int | None = None
        self._mission_total: int | None = None
        self._mission_state: int | None = None
        self._mission_reached: int | None = None
        self._mission_current: int | None = None
        self._last_battery_status_wall: float | None = None
        self._prearm_ready: bool | None = None
        self._prearm_wall_s = -math.inf
        self.recent_status: deque[ev.StatusText] = deque(maxlen=20)
        self.decode_errors: Counter[str] = Counter()  # frames by type that could not be used
        self._status_chunks: dict[int, tuple[float, int, list[str]]] = {}  # id: first, severity, parts

    def decode(self, msg: mavlink.MAVLink_message, wall_s: float) -> list[ev.TelemetryEvent]:
        """Events for one frame (often none: a frame may only move the clock).

        Never raises: a frame this decoder cannot use (a field out of range, a message
        variant it does not know) is counted in `decode_errors` by type and reported once
        in the log, and the frame is still forwarded and recorded by the caller."""
        try:
            return self._decode(msg, wall_s)
        except Exception as exc:  # noqa: BLE001 - one odd frame must not stop the link
            mtype = _type_name(msg)
            self.decode_errors[mtype] += 1
            if self.decode_errors[mtype] == 1:
                log.warning("cannot decode %s frames (%s: %s); they are still recorded",
                            mtype, type(exc).__name__, exc)
            return []

    def _decode(self, msg: mavlink.MAVLink_message, wall_s: float) -> list[ev.TelemetryEvent]:
        sysid = msg.get_srcSystem()
        if sysid == self.ground_sysid:
            return []
        mtype = msg.get_type()
        if self.vehicle_sysid is None:
            if mtype != "HEARTBEAT" or msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
                return []
            self.vehicle_sysid = sysid
            self.autopilot, self.vehicle_type = msg.autopilot, msg.type
        if sysid != self.vehicle_sysid:
            return []
        self.frames_from_vehicle += 1
        if self.first_frame_wall_s is None:
            self.first_frame_wall_s = wall_s
        self.last_frame_wall_s = wall_s
        self.seq.see(sysid, msg.get_srcComponent(), msg.get_seq())
        if mtype in TIMESTAMPED_TYPES:
            boot_ms = msg.time_usec // 1000 if mtype in _USEC_CLOCK_TYPES else msg.time_boot_ms
            self.clock.observe(int(boot_ms), wall_s)
        out: list[ev.TelemetryEvent] = []
        if self._status_chunks and mtype != "STATUSTEXT":  # a chunked text whose end never came
            out = self._flush_status_chunks(wall_s, self.clock.now(wall_s), max_age_s=STATUSTEXT_CHUNK_WAIT_S)
        handler = _HANDLERS.get(mtype)
        if handler is None:
            return out
        return out + handler(self, msg, wall_s, self.clock.now(wall_s))

    # -- handlers (one per message type) --------------------------------------------------

    def _heartbeat(self, msg: mavlink.MAVLink_message, wall_s: float, vt: float | None) -> list[ev.TelemetryEvent]:
        if msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID or msg.get_srcComponent() != 1:
            return []  # a camera, gimbal or another GCS on the vehicle's system id
        self.last_heartbeat_wall_s = wall_s
        out: list[ev.TelemetryEvent] = []
        mode = (msg.base_mode, msg.custom_mode)
        if self._mode is None or mode[1] != self._mode[1]:
            name = (
                px4_mode_name(msg.base_mode, msg.custom_mode)
                if msg.autopilot == mavlink.MAV_AUTOPILOT_PX4
                else f"custom {msg.custom_mode}"
            )
            out.append(ev.FlightMode(wall_s=wall_s, vehicle_s=vt, mode=name, custom_mode=mode[1]))
        self._mode = mode
        armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        if armed != self._armed:
            self._armed = armed
            out.append(ev.Armed(wall_s=wall_s, vehicle_s=vt, armed=armed))
        return out

    def _global_position(self, msg: mavlink.MAVLink_message, wall_s: float, vt: float | None) -> list[ev.TelemetryEvent]:
        hdg = None if msg.hdg == 65535 else msg.hdg / 100.0
        return [
            ev.Position(
                wall_s=wall_s,
                vehicle_s=vt,
                lat_deg=msg.lat / 1e7,
                lon_deg=msg.lon / 1e7,
                alt_amsl_m=msg.alt / 1000.0,
                alt_rel_m=msg.relative_alt / 1000.0,
                vel_east_mps=msg.vy / 100.0,
                vel_north_mps=msg.vx / 100.0,
                vel_up_mps=-msg.vz / 100.0,
                heading_deg=hdg,
            )
        ]

    def _home(self, msg: mavlink.MAVLink_message, wall_s: float, vt: float | None) -> list[ev.TelemetryEvent]:
        return [
            ev.Home(
                wall_s=wall_s,
                vehicle_s=vt,
                lat_deg=msg.latitude / 1e7,
                lon_deg=msg.longitude / 1e7,
                alt_amsl_m=msg.altitude / 1000.0,
            )
        ]

    def _attitude(self, msg: mavlink.MAVLink_message, wall_s: float, vt: float | None) -> list[ev.TelemetryEvent]:
        return [
            ev.Attitude(
                wall_s=wall_s, vehicle_s=vt, roll_rad=msg.roll, pitch_rad=msg.pitch, yaw_rad=msg.yaw
            )
        ]

    def _vfr_hud(self, msg: mavlink.MAVLink_message, wall_s: float, vt: float | None) -> list[ev.TelemetryEvent]:
        return [
            ev.Speed(
                wall_s=wall_s,
                vehicle_s=vt,
                groundspeed_mps=msg.groundspeed,
                airspeed_mps=msg.airspeed,
                climb_mps=msg.climb,
                throttle_pct=float(msg.throttle),
            )
        ]

    def _extended_sys_state(self, msg: mavlink.MAVLink_message, wall_s: float, vt: float | None) -> list[ev.TelemetryEvent]:
        if msg.landed_state == self._landed:
            return []
        self._landed = msg.landed_state
        state = LANDED_STATES.get(msg.landed_state, "undefined")
        return [ev.LandedState(wall_s=wall_s, vehicle_s=vt, state=state)]

    def _mission_event(self, wall_s: float, vt: float | None) -> list[ev.TelemetryEvent]:
        return [
            ev.MissionProgress(
                wall_s=wall_s,
                vehicle_s=vt,
                current=self._mission_current if self._mission_current is not None else 0,
                total=self._mission_total,
                reached=self._mission_reached,
                state=self._mission_state,
            )
        ]

    def _mission_current_msg(self, msg: mavlink.MAVLink_message, wall_s: float, vt: float | None) -> list[ev.TelemetryEvent]:
        total = getattr(msg, "total", 0)
        total = self._mission_total if total in (0, 65535) else total
        state = getattr(msg, "mission_state", 0) or None  # 0: MISSION_STATE_UNKNOWN, or not sent
        if msg.seq == self._mission_current and total == self._mission_total and state == self._mission_state:
            return []
        if self._mission_reached is not None and (total != self._mission_total or msg.seq < self._mission_reached):
            # a new mission (another count, or the current item back before the last one
            # reached): the vehicle's last MISSION_ITEM_REACHED was of the mission before, and
            # kept, it read as the end of a new 2-item mission (a way home uploaded in flight)
            self._mission_reached = None
        self._mission_current, self._mission_total, self._mission_state = msg.seq, total, state
        return self._mission_event(wall_s, vt)

    def _mission_item_reached(self, msg: mavlink.MAVLink_message, wall_s: float, vt: float | None) -> list[ev.TelemetryEvent]:
        if msg.seq == self._mission_reached:
            return []
        self._mission_reached = msg.seq
        return self._mission_event(wall_s, vt)

    def _mission_count(self, msg: mavlink.MAVLink_message, wall_s: float, vt: float | None) -> list[ev.TelemetryEvent]:
        self._mission_total = msg.count
        return []

    def _gps(self, msg: mavlink.MAVLink_message, wall_s: float, vt: float | None) -> list[ev.TelemetryEvent]:
        return [
            ev.Gps(
                wall_s=wall_s,
                vehicle_s=vt,
                fix_type=msg.fix_type,
                satellites=None if msg.satellites_visible == 255 else msg.satellites_visible,
                hdop=None if msg.eph == 65535 else msg.eph / 100.0,
            )
        ]

    def _statustext(self, msg: mavlink.MAVLink_message, wall_s: float, vt: float | None) -> list[ev.TelemetryEvent]:
        text = msg.text
        if isinstance(text, bytes):
            text = text.decode("utf-8", "replace")
        text = text.rstrip("\x00")
        # A text longer than one frame's 50 characters comes in chunks sharing a non-zero
        # `id` (PX4: "Arming denied: Resolve system health failures firs" + "t"); the last
        # chunk is the one shorter than 50. Join them, or the reason shown is "t". PX4 also
        # sends a text of exactly 50 characters with an id and no further chunk: a pending
        # text is let out when another id starts or after STATUSTEXT_CHUNK_WAIT_S.
        chunk_id = getattr(msg, "id", 0)  # MAVLink 2 extension: absent from MAVLink 1 frames
        out = self._flush_status_chunks(wall_s, vt, keep=chunk_id)
        if chunk_id:
            pending = self._status_chunks.setdefault(chunk_id, (wall_s, msg.severity, []))
            pending[2].append(text)
            if len(text) >= _STATUSTEXT_CHUNK:
                return out
            text = "".join(self._status_chunks.pop(chunk_id)[2])
        return out + [self._status_event(wall_s, vt, msg.severity, text)]

    def _status_event(self, wall_s: float, vt: float | None, severity: int, text: str) -> ev.StatusText:
        event = ev.StatusText(wall_s=wall_s, vehicle_s=vt, severity=severity, text=text.rstrip())
        self.recent_status.append(event)
        return event

    def _flush_status_chunks(self, wall_s: float, vt: float | None, keep: int = 0,
                             max_age_s: float = 0.0) -> list[ev.TelemetryEvent]:
        """Events for pending chunked texts other than `keep` (older than `max_age_s`)."""
        out: list[ev.TelemetryEvent] = []
        for chunk_id, (first_s, severity, parts) in list(self._status_chunks.items()):
            if chunk_id != keep and wall_s - first_s >= max_age_s:
                del self._status_chunks[chunk_id]
                out.append(self._status_event(first_s, vt, severity, "".join(parts)))
        return out

    def _battery_status(self, msg: mavlink.MAVLink_message, wall_s: float, vt: float | None) -> list[ev.TelemetryEvent]:
        self._last_battery_status_wall = wall_s
        return [_battery_event(battery_status_fields(msg), wall_s, vt, msg.id, "BATTERY_STATUS")]

    def _sys_status(self, msg: mavlink.MAVLink_message, wall_s: float, vt: float | None) -> list[ev.TelemetryEvent]:
        return self._prearm(msg, wall_s, vt) + self._sys_status_battery(msg, wall_s, vt)

    def _prearm(self, msg: mavlink.MAVLink_message, wall_s: float, vt: float | None) -> list[ev.TelemetryEvent]:
        bit = mavlink.MAV_SYS_STATUS_PREARM_CHECK
        reports = (msg.onboard_control_sensors_present & bit
                   or self.autopilot == mavlink.MAV_AUTOPILOT_PX4)
        ready = bool(msg.onboard_control_sensors_health & bit)
        # on a change, and once a second besides: a subscriber that joins later (the app's
        # flight driver connects first, then listens) learns it too
        if not reports or (ready == self._prearm_ready and wall_s - self._prearm_wall_s < PREARM_REPEAT_S):
            return []
        self._prearm_ready, self._prearm_wall_s = ready, wall_s
        return [ev.Prearm(wall_s=wall_s, vehicle_s=vt, ready=ready)]

    def _sys_status_battery(self, msg: mavlink.MAVLink_message, wall_s: float, vt: float | None) -> list[ev.TelemetryEvent]:
        # Only for a vehicle that sends no BATTERY_STATUS (none for a while, or none since
        # its first frame): otherwise the filter would start on the pack voltage alone.
        last = self._last_battery_status_wall
        if last is None:
            last = self.first_frame_wall_s
        if last is None or wall_s - last < _SYS_STATUS_FALLBACK_S:
            return []
        fields = sys_status_fields(msg)
        if fields.pack_voltage_v is None:
            return []
        return [_battery_event(fields, wall_s, vt, 0, "SYS_STATUS")]

    def _wind_cov(self, msg: mavlink.MAVLink_message, wall_s: float, vt: float | None) -> list[ev.TelemetryEvent]:
        wind = wind_estimate(msg, wall_s, vt)
        return [] if wind is None else [wind]

    # -- link health ------------------------------------------------------------------------

    def health(self, wall_s: float, connected: bool) -> ev.LinkHealth:
        def age(t: float | None) -> float | None:
            return None if t is None else max(0.0, wall_s - t)

        return ev.LinkHealth(
            wall_s=wall_s,
            vehicle_s=self.clock.now(wall_s),
            connected=connected,
            heartbeat_age_s=age(self.last_heartbeat_wall_s),
            last_frame_age_s=age(self.last_frame_wall_s),
            received_packets=self.seq.received,
            lost_packets=self.seq.lost,
            decode_errors=sum(self.decode_errors.values()),
        )

    def status_since(self, wall_s: float) -> str | None:
        """The most severe STATUSTEXT since `wall_s` (a refused command's reason), or None."""
        near = [s for s in self.recent_status if s.wall_s >= wall_s]
        if not near:
            return None
        worst = min(near, key=lambda s: (s.severity, -s.wall_s))
        return worst.text


def wind_estimate(msg: mavlink.MAVLink_message, wall_s: float, vehicle_s: float | None) -> ev.WindEstimate | None:
    """A WIND_COV frame as the event (None when it holds no estimate: NaN wind)."""
    north, east, down = msg.wind_x, msg.wind_y, msg.wind_z
    if not (math.isfinite(north) and math.isfinite(east)):
        return None
    var, alt = msg.var_horiz, msg.wind_alt
    return ev.WindEstimate(
        wall_s=wall_s, vehicle_s=vehicle_s, air_east_mps=float(east), air_north_mps=float(north),
        air_up_mps=-float(down) if math.isfinite(down) else 0.0,
        variance_horiz_m2s2=float(var) if math.isfinite(var) and var >= 0.0 else None,
        alt_amsl_m=float(alt) if math.isfinite(alt) else None)


def with_header(msg: mavlink.MAVLink_message) -> mavlink.MAVLink_message:
    """`msg`, with its sender and sequence number restored if pymavlink does not know its
    type: pymavlink leaves an unknown message (PX4 sends ids 8, 380, 410, 411, 436 that
    pymavlink 2.4 lacks) with system 0, component 0, seq 0, so it was taken for some other
    sender's frame and the numbers it used looked lost."""
    if not isinstance(msg, mavlink.MAVLink_unknown):
        return msg
    buf = msg.get_msgbuf()
    if len(buf) >= 10 and buf[0] == mavlink.PROTOCOL_MARKER_V2:
        msg._header = mavlink.MAVLink_header(
            buf[7] | buf[8] << 8 | buf[9] << 16, buf[2], buf[3], buf[1], buf[4], buf[5], buf[6])
    elif len(buf) >= 6 and buf[0] == mavlink.PROTOCOL_MARKER_V1:
        msg._header = mavlink.MAVLink_header(buf[5], 0, 0, buf[1], buf[2], buf[3], buf[4])
    return msg


def _type_name(msg: object) -> str:
    try:
        return str(msg.get_type())  # type: ignore[attr-defined]
    except Exception:  # noqa: BLE001 - not even a MAVLink message
        return type(msg).__name__


_Handler = Callable[[TelemetryDecoder, mavlink.MAVLink_message, float, float | None], list[ev.TelemetryEvent]]
_HANDLERS: dict[str, _Handler] = {
    "HEARTBEAT": TelemetryDecoder._heartbeat,
    "GLOBAL_POSITION_INT": TelemetryDecoder._global_position,
    "HOME_POSITION": TelemetryDecoder._home,
    "ATTITUDE": TelemetryDecoder._attitude,
    "VFR_HUD": TelemetryDecoder._vfr_hud,
    "EXTENDED_SYS_STATE": TelemetryDecoder._extended_sys_state,
    "MISSION_CURRENT": TelemetryDecoder._mission_current_msg,
    "MISSION_ITEM_REACHED": TelemetryDecoder._mission_item_reached,
    "MISSION_COUNT": TelemetryDecoder._mission_count,
    "GPS_RAW_INT": TelemetryDecoder._gps,
    "STATUSTEXT": TelemetryDecoder._statustext,
    "BATTERY_STATUS": TelemetryDecoder._battery_status,
    "SYS_STATUS": TelemetryDecoder._sys_status,
    "WIND_COV": TelemetryDecoder._wind_cov,
}
