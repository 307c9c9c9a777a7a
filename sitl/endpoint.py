"""The vehicle's MAVLink 2 endpoint: telemetry streams, commands, parameters, time sync.

System 1, component 1 (autopilot), as PX4. Streams are scheduled in vehicle time at
PX4-like rates; SET_MESSAGE_INTERVAL changes them and MAV_CMD_REQUEST_MESSAGE sends one
at once. Every command gets exactly one COMMAND_ACK (never IN_PROGRESS, which makes MAVSDK's
start_mission fail with BUSY), unknown ones MAV_RESULT_UNSUPPORTED, except those the
--ignore-command fault swallows. Frames that do not parse (bad CRC, truncated, garbage)
are counted and dropped.
"""

from __future__ import annotations

import math
import random
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from sitl import autopilot as ap
from sitl.autopilot import Autopilot
from sitl.dynamics import G, RigidBody
from sitl.geo import Home
from sitl.link import Link
from sitl.params import ParamError, Params, encode
from sitl.powertrain import BatteryReport, PowerTrain
from sitl.wind import WindEstimate

SYSID, COMPID = 1, 1
FLIGHT_SW_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | 255  # 1.15.0 official
CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)
# Sensors reported in SYS_STATUS (present = enabled; health bits cleared on failure).
S = mavlink
SENSORS = (S.MAV_SYS_STATUS_SENSOR_3D_GYRO | S.MAV_SYS_STATUS_SENSOR_3D_ACCEL | S.MAV_SYS_STATUS_SENSOR_3D_MAG
           | S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | S.MAV_SYS_STATUS_SENSOR_GPS
           | S.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | S.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
           | S.MAV_SYS_STATUS_SENSOR_YAW_POSITION | S.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
           | S.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
           | S.MAV_SYS_STATUS_AHRS | S.MAV_SYS_STATUS_SENSOR_BATTERY | S.MAV_SYS_STATUS_PREARM_CHECK)

# Default stream intervals in vehicle seconds (PX4's GCS link sends ATTITUDE and
# GLOBAL_POSITION_INT at ~50 Hz; 10 Hz keeps a 20x simulation light and is still the rate
# a ground station's vehicle clock needs).
DEFAULT_INTERVALS = {
    "HEARTBEAT": 1.0,
    "SYS_STATUS": 0.2,  # PX4 SITL: 5 Hz (as recorded in tests/px4/fixtures/px4_mission_flight.json)
    "BATTERY_STATUS": 0.2,
    "ATTITUDE": 0.1,
    "GLOBAL_POSITION_INT": 0.1,
    "LOCAL_POSITION_NED": 0.1,
    "GPS_RAW_INT": 0.2,
    "VFR_HUD": 0.25,
    "EXTENDED_SYS_STATE": 0.2,  # PX4 SITL: 5 Hz
    # Sent by PX4 and used by clients (MAVSDK's telemetry/imu, our decoder); PX4 sends them at
    # 10-50 Hz. 2 Hz exercises every client path: at 10 Hz they were 30 of the 88 messages a
    # vehicle second, encoded, sent, relayed, parsed and recorded by every flight's processes.
    "HIGHRES_IMU": 0.5,
    "ATTITUDE_QUATERNION": 0.5,
    "ALTITUDE": 0.5,
    "ESTIMATOR_STATUS": 1.0,
    "SYSTEM_TIME": 1.0,
    "MISSION_CURRENT": 1.0,
    "HOME_POSITION": 2.0,
    # PX4 sends it only while EKF2 estimates the wind (sent at 10 Hz on the API link, 0.5 Hz on
    # the GCS link, when the vehicle_wind topic is published); 1 Hz here, as the decision reads it.
    "WIND_COV": 1.0,
}
MAX_RATE_HZ = 50.0


def u16_mv(volts: float) -> int:
    """A voltage for a uint16 millivolt field: clamped to 0..65534 (65535 is MAVLink's
    "not sent"); a reading cannot go below 0 V, however drained the pack."""
    if volts != volts:  # NaN: no reading
        return 65535
    return max(0, min(int(round(volts * 1000.0)), 65534))


def i16_ca(amps: float) -> int:
    """A current for an int16 centiampere field: clamped to -32767..32767 (-1 is "not measured",
    so a real reading never lands on it by rounding)."""
    ca = max(-32767, min(int(round(amps * 100.0)), 32767))
    return 0 if ca == -1 else ca


@dataclass
class Faults:
    deny: frozenset[int] = frozenset()
    ignore: frozenset[int] = frozenset()
    gps_failed: bool = False
    battery_failed: bool = False
    current_failed: bool = False
    cells_failed: bool = False
    gps_noise_m: float = 0.0


class _Sink:
    def __init__(self, link: Link) -> None:
        self.link = link

    def write(self, data: bytes) -> None:
        self.link.broadcast(bytes(data))


def encoder(link: Link) -> mavlink.MAVLink:
    """The vehicle's MAVLink 2 encoder (system 1, component 1); what it sends goes to `link`."""
    return mavlink.MAVLink(_Sink(link), srcSystem=SYSID, srcComponent=COMPID)


def send_statustext(mav: mavlink.MAVLink, severity: int, text: str) -> None:
    mav.send(mav.statustext_encode(severity, text[:50].encode()))


class Endpoint:
    def __init__(self, mav: mavlink.MAVLink, link: Link, body: RigidBody, autopilot: Autopilot,
                 power: PowerTrain, params: Params, home: Home, faults: Faults, seed: int,
                 battery_interval_s: float) -> None:
        self.mav = mav
        self.link = link
        self.body = body
        self.ap = autopilot
        self.power = power
        self.params = params
        self.home = home
        self.faults = faults
        self.rng = random.Random(seed * 31 + 5)
        self.wind = (0.0, 0.0, 0.0)
        self.wind_estimate = WindEstimate()  # stepped by the simulation while EKF2_DRAG_CTRL is set
        self.bad_frames = 0
        self.t = 0.0
        self.wall_unix0 = time.time()
        self.builders: dict[int, Callable[[], Any]] = {}
        self.intervals: dict[int, float] = {}
        self.defaults: dict[int, float] = {}
        self.next_due: dict[int, float] = {}
        for name, interval in DEFAULT_INTERVALS.items():
            msg_id = getattr(mavlink, f"MAVLINK_MSG_ID_{name}")
            self.builders[msg_id] = getattr(self, f"_msg_{name.lower()}")
            self.defaults[msg_id] = interval
            self.intervals[msg_id] = interval
            self.next_due[msg_id] = 0.0
        bat = mavlink.MAVLINK_MSG_ID_BATTERY_STATUS
        self.defaults[bat] = self.intervals[bat] = battery_interval_s
        self._next_any = 0.0
        self._last_mission_current = (-1, -1)
        self._status_queue: list[tuple[int, str]] = []

    # -- outgoing --------------------------------------------------------------------------
    def send(self, msg: Any) -> None:
        self.mav.send(msg)

    def statustext(self, severity: int, text: str) -> None:
        send_statustext(self.mav, severity, text)

    def tick(self, t: float) -> None:
        """Send every stream that is due at vehicle time t, and the event messages."""
        self.t = t
        while self.ap.reached:
            self.send(self.mav.mission_item_reached_encode(self.ap.reached.pop(0)))
        key = (self._mission_seq(), self.ap.mission_state)
        if key != self._last_mission_current:
            self._last_mission_current = key
            self.send(self._msg_mission_current())
            self.next_due[mavlink.MAVLINK_MSG_ID_MISSION_CURRENT] = t + self.intervals[mavlink.MAVLINK_MSG_ID_MISSION_CURRENT]
        if t < self._next_any:
            return
        nxt = math.inf
        for msg_id, due in self.next_due.items():
            interval = self.intervals[msg_id]
            if interval <= 0:
                continue
            if t >= due:
                if not (msg_id == mavlink.MAVLINK_MSG_ID_BATTERY_STATUS and self.faults.battery_failed):
                    msg = self.builders[msg_id]()
                    if msg is not None:  # a stream with nothing to say (no wind estimate)
                        self.send(msg)
                due = max(due + interval, t)
                self.next_due[msg_id] = due
            nxt = min(nxt, due)
        self._next_any = nxt

    def _time_boot_ms(self) -> int:
        return int(self.t * 1000.0)

    def _mission_seq(self) -> int:
        n = len(self.ap.missions.items)
        return min(self.ap.mission_index, n)

    def _msg_heartbeat(self) -> Any:
        a = self.ap
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
        if a.mode[0] == ap.MAIN_AUTO:
            base |= mavlink.MAV_MODE_FLAG_AUTO_ENABLED | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        if a.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        if a.battery_warning >= ap.WARN_CRITICAL:
            status = mavlink.MAV_STATE_CRITICAL
        else:
            status = mavlink.MAV_STATE_ACTIVE if a.armed else mavlink.MAV_STATE_STANDBY
        return self.mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, base,
                                         a.custom_mode, status)

    def _battery_report(self) -> BatteryReport:
        f = self.faults
        return self.power.report(current_failed=f.current_failed, cells_failed=f.cells_failed)

    def _msg_sys_status(self) -> Any:
        health = SENSORS
        if not self.ap.gps_fix:
            health &= ~mavlink.MAV_SYS_STATUS_SENSOR_GPS
        if self.faults.battery_failed:
            health &= ~mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
        if self.ap.prearm_failure() is not None:
            health &= ~mavlink.MAV_SYS_STATUS_PREARM_CHECK
        r = self._battery_report()
        if self.faults.battery_failed:
            voltage, current, remaining = 0, -1, -1
        else:
            voltage = u16_mv(r.pack_voltage_v)
            current = -1 if r.current_a is None else i16_ca(r.current_a)
            remaining = max(0, min(int(r.remaining_pct), 100))
        return self.mav.sys_status_encode(SENSORS, SENSORS, health, 200, voltage, current, remaining,
                                          0, 0, 0, 0, 0, 0)

    def _msg_battery_status(self) -> Any:
        r = self._battery_report()
        if r.cell_voltages_v is None:
            cells_mv = [u16_mv(r.pack_voltage_v)]
        else:
            cells_mv = [u16_mv(v) for v in r.cell_voltages_v]
        voltages = (cells_mv[:10] + [65535] * 10)[:10]
        ext = (cells_mv[10:14] + [0] * 4)[:4]
        current = -1 if r.current_a is None else i16_ca(r.current_a)
        consumed = -1 if r.consumed_mah is None else int(round(r.consumed_mah))
        warning = self.ap.battery_warning
        charge_state = {ap.WARN_NONE: mavlink.MAV_BATTERY_CHARGE_STATE_OK,
                        ap.WARN_LOW: mavlink.MAV_BATTERY_CHARGE_STATE_LOW,
                        ap.WARN_CRITICAL: mavlink.MAV_BATTERY_CHARGE_STATE_CRITICAL,
                        ap.WARN_EMERGENCY: mavlink.MAV_BATTERY_CHARGE_STATE_EMERGENCY}[warning]
        if self.power.model == "px4sitl":
            temperature, time_remaining = 32767, 0
        else:
            temperature = 2500
            i = self.power.state.current_a
            cap_c = self.params["BAT1_CAPACITY"] * 3.6
            time_remaining = int(r.remaining * cap_c / i) if i > 0.5 else 0
        return self.mav.battery_status_encode(
            0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO, temperature, voltages,
            current, consumed, r.energy_consumed_hj, max(0, min(int(r.remaining_pct), 100)),
            max(0, min(time_remaining, 2**31 - 1)), charge_state, ext,
            mavlink.MAV_BATTERY_MODE_UNKNOWN, 0)

    def _position_reading(self) -> tuple[float, float, float]:
        b, n = self.body, self.faults.gps_noise_m
        if n > 0:
            g = self.rng.gauss
            return self.home.to_geodetic(b.x + g(0, n), b.y + g(0, n), b.z + g(0, n))
        return self.home.to_geodetic(b.x, b.y, b.z)

    def _msg_attitude(self) -> Any:
        b = self.body
        return self.mav.attitude_encode(self._time_boot_ms(), b.roll, -b.pitch, _yaw_ned(b.yaw),
                                        b.roll_rate, -b.pitch_rate, -b.yaw_rate)

    def _msg_global_position_int(self) -> Any:
        b = self.body
        lat, lon, alt = self._position_reading()
        hdg = int(math.degrees(_yaw_ned(b.yaw)) % 360.0 * 100)
        return self.mav.global_position_int_encode(
            self._time_boot_ms(), int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
            int(round((alt - self.home.alt_m) * 1000)), int(round(b.vy * 100)), int(round(b.vx * 100)),
            int(round(-b.vz * 100)), hdg)

    def _msg_local_position_ned(self) -> Any:
        b = self.body
        return self.mav.local_position_ned_encode(self._time_boot_ms(), b.y, b.x, -b.z, b.vy, b.vx, -b.vz)

    def _msg_gps_raw_int(self) -> Any:
        b = self.body
        lat, lon, alt = self._position_reading()
        fix = mavlink.GPS_FIX_TYPE_3D_FIX if self.ap.gps_fix else mavlink.GPS_FIX_TYPE_NO_FIX
        sats = 10 if fix else 0
        vel = int(round(math.hypot(b.vx, b.vy) * 100))
        cog = int(round(math.degrees(math.atan2(b.vx, b.vy)) % 360.0 * 100)) if vel > 20 else 65535
        if not fix:
            lat = lon = alt = 0.0
        return self.mav.gps_raw_int_encode(int(self.t * 1e6), fix, int(round(lat * 1e7)), int(round(lon * 1e7)),
                                           int(round(alt * 1000)), 80, 120, vel, cog, sats)

    def _msg_vfr_hud(self) -> Any:
        b = self.body
        air = math.hypot(b.vx - self.wind[0], b.vy - self.wind[1])
        throttle = int(round(100.0 * b.thrust_n / b.max_thrust_n))
        heading = int(round(math.degrees(_yaw_ned(b.yaw)))) % 360
        return self.mav.vfr_hud_encode(air, math.hypot(b.vx, b.vy), heading, throttle,
                                       self.home.alt_m + b.z, b.vz)

    def _msg_highres_imu(self) -> Any:
        """Body-frame specific force and rates, as PX4 (FRD: x forward, y right, z down)."""
        b = self.body
        cy, sy, cr, sr = math.cos(b.yaw), math.sin(b.yaw), math.cos(b.roll), math.sin(b.roll)
        cp, spp = math.cos(b.pitch), math.sin(b.pitch)
        # specific force in ENU (acceleration minus gravity), rotated into the body frame
        fx, fy, fz = (0.0, 0.0, G) if b.on_ground else (b.ax, b.ay, b.az + G)  # the ground holds it up
        hx, hy = cy * fx + sy * fy, -sy * fx + cy * fy  # heading frame
        bx = cp * hx - spp * fz
        by = sr * spp * hx + cr * hy + sr * cp * fz
        bz = cr * spp * hx - sr * hy + cr * cp * fz
        alt = self.home.alt_m + b.z
        pressure_hpa = 1013.25 * (1.0 - 2.25577e-5 * alt) ** 5.25588  # ISA barometric formula
        return self.mav.highres_imu_encode(int(self.t * 1e6), bx, -by, -bz, b.roll_rate, -b.pitch_rate,
                                           -b.yaw_rate, 0.2, 0.0, 0.4, pressure_hpa, 0.0, alt, 25.0,
                                           0x1FFF, 0)

    def _msg_attitude_quaternion(self) -> Any:
        b = self.body
        r, p, y = b.roll, -b.pitch, _yaw_ned(b.yaw)
        cr, sr, cp, sp_, cy, sy = (math.cos(r / 2), math.sin(r / 2), math.cos(p / 2), math.sin(p / 2),
                                   math.cos(y / 2), math.sin(y / 2))
        q = (cr * cp * cy + sr * sp_ * sy, sr * cp * cy - cr * sp_ * sy,
             cr * sp_ * cy + sr * cp * sy, cr * cp * sy - sr * sp_ * cy)
        return self.mav.attitude_quaternion_encode(self._time_boot_ms(), *q, b.roll_rate, -b.pitch_rate,
                                                   -b.yaw_rate, [0.0, 0.0, 0.0, 0.0])

    def _msg_altitude(self) -> Any:
        b, h = self.body, self.home
        amsl = h.alt_m + b.z
        return self.mav.altitude_encode(int(self.t * 1e6), amsl, amsl, b.z, b.z, max(b.z, 0.0), float("nan"))

    def _msg_estimator_status(self) -> Any:
        ok = self.ap.gps_fix
        flags = (mavlink.ESTIMATOR_ATTITUDE | mavlink.ESTIMATOR_VELOCITY_HORIZ | mavlink.ESTIMATOR_VELOCITY_VERT
                 | mavlink.ESTIMATOR_POS_VERT_ABS | mavlink.ESTIMATOR_PRED_POS_HORIZ_REL)
        if ok:
            flags |= (mavlink.ESTIMATOR_POS_HORIZ_REL | mavlink.ESTIMATOR_POS_HORIZ_ABS
                      | mavlink.ESTIMATOR_PRED_POS_HORIZ_ABS)
        return self.mav.estimator_status_encode(int(self.t * 1e6), flags, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.0, 0.0)

    def _msg_extended_sys_state(self) -> Any:
        return self.mav.extended_sys_state_encode(mavlink.MAV_VTOL_STATE_UNDEFINED, self.ap.landed_state)

    def _msg_wind_cov(self) -> Any:
        """As PX4's WIND_COV stream: north/east of the estimate, var_horiz the sum of both
        axes' variances, no vertical wind, the altitude AMSL, no accuracies (0)."""
        w = self.wind_estimate
        if not w.active:
            return None
        return self.mav.wind_cov_encode(int(self.t * 1e6), w.north, w.east, 0.0, 2.0 * w.var_axis, 0.0,
                                        self.home.alt_m + self.body.z, 0.0, 0.0)

    def _msg_system_time(self) -> Any:
        return self.mav.system_time_encode(int((self.wall_unix0 + self.t) * 1e6), self._time_boot_ms())

    def _msg_mission_current(self) -> Any:
        a = self.ap
        return self.mav.mission_current_encode(self._mission_seq(), len(a.missions.items), a.mission_state,
                                               1 if a.mode == ap.MISSION else 0)

    def _msg_home_position(self) -> Any:
        h = self.home
        return self.mav.home_position_encode(int(round(h.lat_deg * 1e7)), int(round(h.lon_deg * 1e7)),
                                             int(round(h.alt_m * 1000)), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                                             0.0, 0.0, 0.0, int(self.t * 1e6))

    def _msg_autopilot_version(self) -> Any:
        return self.mav.autopilot_version_encode(CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8,
                                                 [0] * 8, 0, 0, 0x4545505053494C31, [0] * 18)

    # -- incoming --------------------------------------------------------------------------
    def receive(self) -> None:
        for sock, addr, data in self.link.receive():
            # A datagram carries whole frames: parse each on its own, so a truncated or
            # corrupt one cannot swallow the frames that follow it.
            parser = mavlink.MAVLink(None, srcSystem=SYSID, srcComponent=COMPID)
            parser.robust_parsing = True
            try:
                msgs = parser.parse_buffer(data) or []
            except Exception:  # noqa: BLE001 - a malformed frame must never stop the vehicle
                self.bad_frames += 1
                continue
            for msg in msgs:
                if msg.get_type() == "BAD_DATA":
                    self.bad_frames += 1
                    continue
                if msg.get_srcSystem() == SYSID:
                    continue  # our own echo, or another vehicle with our id
                self.link.remember_peer(sock, addr)
                try:
                    self.handle(msg)
                except Exception as exc:  # noqa: BLE001 - one bad message must not stop the vehicle
                    self.bad_frames += 1
                    self.statustext(mavlink.MAV_SEVERITY_ERROR, f"Bad {msg.get_type()}: {type(exc).__name__}")

    def handle(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            if _for_us(msg):
                self._command(msg)
        elif kind == "MISSION_SET_CURRENT":
            if _for_us(msg) and not self.ap.set_current(msg.seq):
                self.statustext(mavlink.MAV_SEVERITY_WARNING, f"Mission item {msg.seq} does not exist")
            self.send(self._msg_mission_current())
        elif kind.startswith("MISSION_"):
            if _for_us(msg):
                self.ap.missions.handle(msg)
        elif kind == "SET_MODE":
            if msg.target_system == SYSID and msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                self.ap.set_mode((msg.custom_mode >> 16) & 0xFF, (msg.custom_mode >> 24) & 0xFF)
        elif kind == "PARAM_REQUEST_LIST":
            if _for_us(msg):
                for i in range(len(self.params)):
                    self._send_param(i)
        elif kind == "PARAM_REQUEST_READ":
            if _for_us(msg):
                index = msg.param_index
                if index < 0:
                    p = self.params.get(_param_name(msg.param_id))
                    index = self.params.index_of(p.name) if p else -1
                if 0 <= index < len(self.params):
                    self._send_param(index)
        elif kind == "PARAM_SET":
            if _for_us(msg):
                name = _param_name(msg.param_id)
                try:
                    self.params.set_from_wire(name, msg.param_value, msg.param_type)
                except ParamError as exc:
                    self.statustext(mavlink.MAV_SEVERITY_WARNING, str(exc))
                    return
                self._send_param(self.params.index_of(name))
        elif kind == "HEARTBEAT":
            if msg.type == mavlink.MAV_TYPE_GCS:
                self.ap.gcs_heartbeat()
        elif kind == "TIMESYNC":
            if msg.tc1 == 0:
                self.send(self.mav.timesync_encode(int(self.t * 1e9), msg.ts1))

    def _send_param(self, index: int) -> None:
        p = self.params.at(index)
        if p is None:
            return
        self.send(self.mav.param_value_encode(p.name.encode(), encode(p), p.kind, len(self.params), index))

    def _command(self, msg: Any) -> None:
        cmd = msg.command
        if cmd in self.faults.ignore:
            return
        if cmd in self.faults.deny:
            self._ack(msg, mavlink.MAV_RESULT_DENIED)
            return
        if msg.get_type() == "COMMAND_INT":
            p = [msg.param1, msg.param2, msg.param3, msg.param4, msg.x * 1e-7, msg.y * 1e-7, msg.z]
        else:
            p = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
        self._ack(msg, self._execute(cmd, p))

    def _execute(self, cmd: int, p: list[float]) -> int:
        a = self.ap
        M = mavlink
        if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            force = _int(p[1]) == ap.FORCE_MAGIC
            return a.arm(force) if _int(p[0]) == 1 else a.disarm(force)
        if cmd == M.MAV_CMD_NAV_TAKEOFF:
            return a.takeoff(p[6])
        if cmd == M.MAV_CMD_NAV_LAND:
            return a.set_mode(*ap.LAND)
        if cmd == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return a.set_mode(*ap.RTL)
        if cmd == M.MAV_CMD_DO_SET_MODE:
            if not _int(p[0]) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return M.MAV_RESULT_DENIED
            return a.set_mode(_int(p[1]), _int(p[2]))
        if cmd == M.MAV_CMD_MISSION_START:
            if a.missions.items and 0 < _int(p[0]) < len(a.missions.items):
                a.set_current(_int(p[0]))
            return a.set_mode(*ap.MISSION)
        if cmd == M.MAV_CMD_DO_PAUSE_CONTINUE:
            return a.set_mode(*(ap.MISSION if _int(p[0]) == 1 else ap.HOLD))
        if cmd == M.MAV_CMD_DO_CHANGE_SPEED:
            return a.change_speed(p[1])
        if cmd == M.MAV_CMD_DO_REPOSITION:
            return a.goto(p[4], p[5], p[6])
        if cmd == M.MAV_CMD_DO_SET_MISSION_CURRENT:
            return M.MAV_RESULT_ACCEPTED if a.set_current(_int(p[0])) else M.MAV_RESULT_DENIED
        if cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(_int(p[0]), p[1])
        if cmd == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            msg_id = _int(p[0])
            if msg_id not in self.intervals:
                return M.MAV_RESULT_UNSUPPORTED
            interval = self.intervals[msg_id]
            self.send(self.mav.message_interval_encode(msg_id, int(interval * 1e6) if interval > 0 else -1))
            return M.MAV_RESULT_ACCEPTED
        if cmd == M.MAV_CMD_REQUEST_MESSAGE:
            return self._request_message(_int(p[0]))
        if cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self.send(self._msg_autopilot_version())
            return M.MAV_RESULT_ACCEPTED
        return M.MAV_RESULT_UNSUPPORTED

    def _request_message(self, msg_id: int) -> int:
        if msg_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            self.send(self._msg_autopilot_version())
        elif msg_id in self.builders:
            self.send(self.builders[msg_id]())
        else:
            return mavlink.MAV_RESULT_UNSUPPORTED
        return mavlink.MAV_RESULT_ACCEPTED

    def _set_interval(self, msg_id: int, interval_us: float) -> int:
        if msg_id not in self.builders:
            return mavlink.MAV_RESULT_UNSUPPORTED
        if interval_us < 0:
            interval = 0.0  # disabled
        elif interval_us == 0:
            interval = self.defaults[msg_id]
        else:
            interval = max(interval_us * 1e-6, 1.0 / MAX_RATE_HZ)
        self.set_interval(msg_id, interval)
        return mavlink.MAV_RESULT_ACCEPTED

    def set_interval(self, msg_id: int, interval_s: float) -> None:
        self.intervals[msg_id] = interval_s
        self.next_due[msg_id] = self.t
        self._next_any = self.t
        if msg_id == mavlink.MAVLINK_MSG_ID_BATTERY_STATUS and interval_s > 0:
            self.power.set_report_period(interval_s)

    def _ack(self, msg: Any, result: int) -> None:
        self.send(self.mav.command_ack_encode(msg.command, result, 0, 0, msg.get_srcSystem(),
                                              msg.get_srcComponent()))


def _for_us(msg: Any) -> bool:
    return getattr(msg, "target_system", SYSID) in (0, SYSID) and getattr(msg, "target_component", COMPID) in (0, COMPID)


def _int(value: float) -> int:
    """A command parameter as an integer; NaN ("unused", as MAVSDK sends it) is -1."""
    return int(round(value)) if math.isfinite(value) else -1


def _param_name(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.rstrip("\x00")


def _yaw_ned(yaw_enu: float) -> float:
    return (math.pi / 2.0 - yaw_enu + math.pi) % (2.0 * math.pi) - math.pi

