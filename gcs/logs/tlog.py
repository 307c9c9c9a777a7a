"""MAVLink .tlog (ours, QGroundControl, MAVProxy, Mission Planner) into a `FlightSeries`.

One pass over the file: frames are walked without decoding, and only the message types
below are decoded (with their CRC checked) by pymavlink. Each vehicle (system id) gets its
own `VehicleClock`, so BATTERY_STATUS and SYS_STATUS, which carry no timestamp, are put on
that vehicle's `time_boot_ms` clock, right even when the built-in vehicle ran faster than
real time. Only a log without any timestamped message falls back to the tlog's arrival
times, and the series says so.
"""

from __future__ import annotations

import os
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from gcs.errors import UserError  # noqa: E402
from gcs.logs.frames import Frame, FrameWalk  # noqa: E402
from gcs.logs.geo import positions_from_global, positions_from_local  # noqa: E402
from gcs.logs.series import (  # noqa: E402
    BatterySamples,
    Damage,
    FlightSeries,
    MissionSamples,
    ModeSamples,
)
from gcs.mavlink_battery import BatteryFields, battery_status_fields, sys_status_fields  # noqa: E402
from gcs.px4_modes import px4_mode_name  # noqa: E402
from gcs.vehicle_clock import VehicleClock  # noqa: E402

MSG = mavlink
# (tlog arrival time s, vehicle time s or None) -> vehicle seconds
Stamp = Callable[[float, float | None], float]
# one sample as kept: (wall_s, vehicle_s or None, boot, the message's values...)
Row = tuple[Any, ...]
BATTERY_STATUS = MSG.MAVLINK_MSG_ID_BATTERY_STATUS
SYS_STATUS = MSG.MAVLINK_MSG_ID_SYS_STATUS
HEARTBEAT = MSG.MAVLINK_MSG_ID_HEARTBEAT
GLOBAL_POSITION_INT = MSG.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
LOCAL_POSITION_NED = MSG.MAVLINK_MSG_ID_LOCAL_POSITION_NED
MISSION_CURRENT = MSG.MAVLINK_MSG_ID_MISSION_CURRENT
SYSTEM_TIME = MSG.MAVLINK_MSG_ID_SYSTEM_TIME
ATTITUDE = MSG.MAVLINK_MSG_ID_ATTITUDE
# ATTITUDE and SYSTEM_TIME only feed the clock, so (like LOCAL_POSITION_NED, which is only
# needed when there is no GLOBAL_POSITION_INT) they are decoded at most every
# CLOCK_SPACING_S of arrival time: they are the densest messages of most logs.
CLOCK_ONLY = frozenset({MSG.MAVLINK_MSG_ID_ATTITUDE, MSG.MAVLINK_MSG_ID_SYSTEM_TIME})
CLOCK_SPACING_S = 0.2
WANTED = frozenset(
    {
        BATTERY_STATUS,
        SYS_STATUS,
        HEARTBEAT,
        GLOBAL_POSITION_INT,
        LOCAL_POSITION_NED,
        MISSION_CURRENT,
        SYSTEM_TIME,
        ATTITUDE,
    }
)
MAX_CRC_REPORTS = 20
UINT16_MAX = 65535
# the messages that carry a battery's serial number: SMART_BATTERY_INFO (370), and
# BATTERY_INFO (372) once pymavlink's dialect defines it (2.4.50's does not)
BATTERY_INFO_IDS = frozenset(
    getattr(MSG, name)
    for name in ("MAVLINK_MSG_ID_SMART_BATTERY_INFO", "MAVLINK_MSG_ID_BATTERY_INFO")
    if hasattr(MSG, name)
)


@dataclass
class _Rows:
    """Rows of one stream: (wall_s, vehicle_s or None, boot index, *values)."""

    rows: list[Row] = field(default_factory=list)


@dataclass
class _Vehicle:
    clock: VehicleClock = field(default_factory=VehicleClock)
    battery: dict[int, _Rows] = field(default_factory=lambda: defaultdict(_Rows))
    sys_status: _Rows = field(default_factory=_Rows)
    position: _Rows = field(default_factory=_Rows)
    local: _Rows = field(default_factory=_Rows)
    modes: _Rows = field(default_factory=_Rows)
    mission: _Rows = field(default_factory=_Rows)
    is_vehicle: bool = False  # sent an autopilot HEARTBEAT or telemetry
    last_clock_wall_s: float = float("-inf")
    autopilot_compid: int | None = None
    local_frames: list[Frame] = field(default_factory=list)  # decoded only if needed
    first_sync: tuple[float, float] | None = None  # (wall_s, vehicle_s) at the first stamp

    def stamp(self, wall_s: float) -> tuple[float | None, int]:
        return self.clock.now(wall_s), self.clock.reboots


def read_tlog(
    path: str | Path, system_id: int | None = None, battery_id: int | None = None
) -> FlightSeries:
    """Read a .tlog; choose the vehicle by `system_id` and the battery by BATTERY_STATUS.id.

    Without a choice, the vehicle with the most battery samples and the lowest battery id
    are taken, and the series notes what else was in the file.
    """
    path = Path(path)
    data = path.read_bytes()
    walk = FrameWalk(data, wanted=WANTED)
    parser = MSG.MAVLink(None)
    vehicles: dict[int, _Vehicle] = defaultdict(_Vehicle)
    crc_damage: list[Damage] = []

    def decode(frame: Frame) -> mavlink.MAVLink_message | None:
        try:
            return parser.decode(bytearray(data[frame.start : frame.end]))
        except MSG.MAVError as exc:
            if len(crc_damage) < MAX_CRC_REPORTS:
                crc_damage.append(Damage(frame.offset, "crc", f"frame dropped ({exc})"))
            return None

    for frame in walk:
        vehicle = vehicles[frame.sysid]
        wall_s = frame.time_us / 1e6
        if frame.msgid == LOCAL_POSITION_NED:
            vehicle.local_frames.append(frame)
        if frame.msgid in CLOCK_ONLY or frame.msgid == LOCAL_POSITION_NED:
            if wall_s - vehicle.last_clock_wall_s < CLOCK_SPACING_S:
                continue
        msg = decode(frame)
        if msg is not None:
            _take(vehicle, frame.msgid, msg, wall_s, frame.compid)
    for vehicle in vehicles.values():
        if not vehicle.position.rows:  # no GLOBAL_POSITION_INT: the local position it is
            boot = vehicle.clock.reboots
            for frame in vehicle.local_frames:
                msg = decode(frame)
                if msg is not None:
                    vehicle.local.rows.append(
                        (frame.time_us / 1e6, msg.time_boot_ms / 1000.0, boot, msg.x, msg.y, msg.z)
                    )
        vehicle.local_frames.clear()
    if walk.frames == 0:
        raise UserError(f"{path}: not a MAVLink .tlog (no timestamped MAVLink frame in it)")
    series = FlightSeries(source=str(path), format="tlog", messages=walk.frames)
    series.damage = sorted(walk.damage + crc_damage, key=lambda d: d.offset_bytes)
    if walk.time_jumps:
        series.note(
            f"the tlog's own clock jumps {walk.time_jumps} time(s) (a paused recording or "
            "several sessions in one file)"
        )
    _choose(series, vehicles, system_id, battery_id)
    return series


def battery_serial(
    path: str | Path, system_id: int | None = None, battery_id: int | None = None
) -> str | None:
    """The serial number the vehicle sent for a battery (SMART_BATTERY_INFO.serial_number),
    None when it sent none or an empty one.

    `system_id` and `battery_id` are the vehicle and battery a flight was analysed for
    (`FlightSeries.system_id`, `.battery_id`); None: any vehicle, the lowest battery id.
    A separate walk of the file: only the few info frames are decoded, so it costs a small
    part of `read_tlog`; damage is read_tlog's to report, a bad frame is only passed over.
    """
    data = Path(path).read_bytes()
    parser = MSG.MAVLink(None)
    serials: dict[int, str] = {}
    for frame in FrameWalk(data, wanted=BATTERY_INFO_IDS):
        if system_id is not None and frame.sysid != system_id:
            continue
        try:
            msg = parser.decode(bytearray(data[frame.start : frame.end]))
        except MSG.MAVError:
            continue
        if msg is not None and (serial := _text(msg.serial_number)):
            serials[int(msg.id)] = serial  # the last one sent
    if not serials:
        return None
    return serials.get(battery_id if battery_id is not None else min(serials))


def _text(value: str | bytes) -> str:
    """A MAVLink char[] as text: up to the first NUL, printable characters only."""
    if isinstance(value, bytes):
        value = value.decode("ascii", "replace")
    return "".join(c for c in value.split("\0", 1)[0] if c.isprintable()).strip()


def _take(vehicle: _Vehicle, msgid: int, msg: mavlink.MAVLink_message, wall_s: float, compid: int) -> None:
    if msgid in (GLOBAL_POSITION_INT, LOCAL_POSITION_NED, SYSTEM_TIME, ATTITUDE):
        vehicle.clock.observe(int(msg.time_boot_ms), wall_s)
        vehicle.last_clock_wall_s = wall_s
        if vehicle.first_sync is None:
            vehicle.first_sync = (wall_s, msg.time_boot_ms / 1000.0)
    if msgid in CLOCK_ONLY or msgid == LOCAL_POSITION_NED:
        return
    t, boot = vehicle.stamp(wall_s)
    if msgid == BATTERY_STATUS:
        vehicle.is_vehicle = True
        vehicle.battery[int(msg.id)].rows.append((wall_s, t, boot, *_row_values(battery_status_fields(msg))))
    elif msgid == SYS_STATUS:
        vehicle.sys_status.rows.append((wall_s, t, boot, *_row_values(sys_status_fields(msg))))
    elif msgid == GLOBAL_POSITION_INT:
        vehicle.is_vehicle = True
        vehicle.position.rows.append(
            (wall_s, msg.time_boot_ms / 1000.0, boot, msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3)
        )
    elif msgid == HEARTBEAT:
        if msg.type == MSG.MAV_TYPE_GCS or msg.autopilot == MSG.MAV_AUTOPILOT_INVALID:
            return
        # one autopilot component speaks for the vehicle's mode (not a gimbal or a camera)
        if vehicle.autopilot_compid is None:
            vehicle.autopilot_compid = compid
        elif compid != vehicle.autopilot_compid:
            return
        vehicle.is_vehicle = True
        armed = bool(msg.base_mode & MSG.MAV_MODE_FLAG_SAFETY_ARMED)
        # PX4 modes under the names the live link shows (gcs.px4_modes); others as pymavlink names them
        mode = (px4_mode_name(msg.base_mode, msg.custom_mode) if msg.autopilot == MSG.MAV_AUTOPILOT_PX4
                else mavutil.mode_string_v10(msg))
        vehicle.modes.rows.append((wall_s, t, boot, mode, armed))
    elif msgid == MISSION_CURRENT:
        total = int(getattr(msg, "total", 0) or 0)
        vehicle.mission.rows.append(
            (wall_s, t, boot, int(msg.seq), -1 if total in (0, UINT16_MAX) else total)
        )


def _row_values(fields: BatteryFields) -> tuple[Any, ...]:
    """(pack V, cells V tuple or None, current A, remaining %, consumed mAh, consumed Wh)."""

    def nan_if_none(value: float | None, scale: float = 1.0) -> float:
        return float("nan") if value is None else value * scale

    return (
        nan_if_none(fields.pack_voltage_v),
        fields.cell_voltages_v,
        nan_if_none(fields.current_a),
        nan_if_none(fields.remaining_pct),
        nan_if_none(fields.consumed_mah),
        nan_if_none(fields.consumed_j, 1.0 / 3600.0),
    )


def _choose(
    series: FlightSeries,
    vehicles: dict[int, _Vehicle],
    system_id: int | None,
    battery_id: int | None,
) -> None:
    candidates = {s: v for s, v in vehicles.items() if v.is_vehicle}
    series.systems_seen = sorted(candidates)
    if system_id is not None:
        if system_id not in candidates:
            raise UserError(
                f"{series.source}: no vehicle with system id {system_id} "
                f"(vehicles in the file: {_ids(candidates)})"
            )
        chosen = system_id
    elif candidates:
        chosen = max(candidates, key=lambda s: (_battery_count(candidates[s]), -s))
        if len(candidates) > 1:
            series.note(
                f"{len(candidates)} vehicles in the file (system ids {_ids(candidates)}); "
                f"analysed system {chosen} (choose with --system-id)"
            )
    else:
        raise UserError(f"{series.source}: no vehicle telemetry in the log (only ground stations)")
    vehicle = candidates[chosen]
    series.system_id = chosen
    series.batteries_seen = sorted(vehicle.battery)
    boot = _main_boot(vehicle)
    if vehicle.clock.reboots:
        series.note(f"the vehicle rebooted during the log; analysed its boot number {boot + 1}")
    stamp = _stamper(series, vehicle)
    rows = _battery_rows(series, vehicle, battery_id)
    series.battery = _battery_samples(series, [r for r in rows if r[2] == boot], stamp)
    series.modes = _modes(vehicle.modes.rows, boot, stamp)
    series.mission = _mission(vehicle.mission.rows, boot, stamp)
    pos = [r for r in vehicle.position.rows if r[2] == boot]
    if pos:
        arr = np.array([r[1:2] + r[3:] for r in pos], dtype=float)
        series.position = positions_from_global(arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3], series)
    else:
        loc = [r for r in vehicle.local.rows if r[2] == boot]
        if loc:
            arr = np.array([r[1:2] + r[3:] for r in loc], dtype=float)
            series.position = positions_from_local(arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3], series)


def _ids(candidates: dict[int, _Vehicle]) -> str:
    return ", ".join(str(s) for s in sorted(candidates)) or "none"


def _battery_count(vehicle: _Vehicle) -> int:
    return sum(len(r.rows) for r in vehicle.battery.values()) + len(vehicle.sys_status.rows)


def _main_boot(vehicle: _Vehicle) -> int:
    """The boot (0 = first) with the most battery samples: a reboot starts a new clock."""
    counts: dict[int, int] = defaultdict(int)
    for rows in [*vehicle.battery.values(), vehicle.sys_status, vehicle.position]:
        for r in rows.rows:
            counts[r[2]] += 1
    return max(counts, key=lambda b: (counts[b], -b)) if counts else 0


def _stamper(series: FlightSeries, vehicle: _Vehicle) -> Stamp:
    """Turns (wall_s, vehicle_s or None) into vehicle seconds; before the first timestamped
    message, wall time is mapped back from the first one (at the observed rate)."""
    if vehicle.first_sync is None:
        series.time_source = "tlog"
        series.note(
            "no timestamped message (ATTITUDE, GLOBAL_POSITION_INT, SYSTEM_TIME, ...) from the "
            "vehicle: times are the tlog's arrival times, not the vehicle's clock"
        )
        starts = [r[0] for rows in vehicle.battery.values() for r in rows.rows[:1]]
        starts += [r.rows[0][0] for r in (vehicle.sys_status, vehicle.modes) if r.rows]
        origin = min(starts) if starts else 0.0
        return lambda wall, t: wall - origin
    wall0, vehicle0 = vehicle.first_sync
    rate = vehicle.clock.rate
    series.clock_map = (wall0, vehicle0, rate)

    def stamp(wall: float, t: float | None) -> float:
        return t if t is not None else vehicle0 - (wall0 - wall) * rate

    return stamp


def _battery_rows(series: FlightSeries, vehicle: _Vehicle, battery_id: int | None) -> list[Row]:
    if vehicle.battery:
        if battery_id is None:
            battery_id = min(vehicle.battery)
            if len(vehicle.battery) > 1:
                series.note(
                    f"{len(vehicle.battery)} batteries on system {series.system_id} (ids "
                    f"{', '.join(map(str, sorted(vehicle.battery)))}); analysed battery "
                    f"{battery_id} (choose with --battery-id)"
                )
        elif battery_id not in vehicle.battery:
            raise UserError(
                f"{series.source}: system {series.system_id} has no battery with id {battery_id} "
                f"(BATTERY_STATUS ids in the file: {', '.join(map(str, sorted(vehicle.battery)))})"
            )
        series.battery_id = battery_id
        return vehicle.battery[battery_id].rows
    if battery_id not in (None, 0):
        raise UserError(f"{series.source}: no BATTERY_STATUS in the log, so no battery {battery_id}")
    if vehicle.sys_status.rows:
        series.note("battery from SYS_STATUS (no BATTERY_STATUS in the log): pack voltage only")
    return vehicle.sys_status.rows


def _battery_samples(series: FlightSeries, rows: list[Row], stamp: Stamp) -> BatterySamples:
    rows = [r for r in rows if np.isfinite(r[3])]
    if not rows:
        return BatterySamples()
    t = np.array([stamp(r[0], r[1]) for r in rows])
    order = np.argsort(t, kind="stable")
    cell_counts = {len(r[4]) for r in rows if r[4] is not None}
    cells = None
    if len(cell_counts) == 1 and all(r[4] is not None for r in rows):
        cells = np.array([r[4] for r in rows], dtype=float)[order]
        series.cell_count, series.cell_count_source = cells.shape[1], "log"
    else:
        series.pack_voltage_only = True
        series.note(
            "no per-cell voltages in the log (BATTERY_STATUS slot 0 holds the whole-pack "
            "voltage, PX4 style)"
        )
    values = np.array([(r[3], *r[5:]) for r in rows], dtype=float)[order]
    samples = BatterySamples(
        t_s=t[order],
        pack_voltage_v=values[:, 0],
        current_a=values[:, 1],
        remaining_pct=values[:, 2],
        consumed_mah=values[:, 3],
        consumed_wh=values[:, 4],
        cell_voltages_v=cells,
    )
    if not samples.current_measured:
        series.note("current not measured (the autopilot reports -1): voltage-only estimate")
    return samples


def _modes(rows: list[Row], boot: int, stamp: Stamp) -> ModeSamples:
    rows = [r for r in rows if r[2] == boot]
    keep = [r for i, r in enumerate(rows) if i == 0 or r[3:] != rows[i - 1][3:]]
    return ModeSamples(
        t_s=np.array([stamp(r[0], r[1]) for r in keep], dtype=float),
        mode=np.array([r[3] for r in keep], dtype=object),
        armed=np.array([r[4] for r in keep], dtype=bool),
    )


def _mission(rows: list[Row], boot: int, stamp: Stamp) -> MissionSamples:
    rows = [r for r in rows if r[2] == boot]
    keep = [r for i, r in enumerate(rows) if i == 0 or r[3:] != rows[i - 1][3:]]
    return MissionSamples(
        t_s=np.array([stamp(r[0], r[1]) for r in keep], dtype=float),
        seq=np.array([r[3] for r in keep], dtype=int),
        total=np.array([r[4] for r in keep], dtype=int),
    )
