"""PX4 .ulg (through pyulog) into a `FlightSeries`.

Field names differ between PX4 versions; each value is looked up by the names it has had
(`voltage_v` or `voltage_filtered_v`, `vehicle_gps_position.lat` as 1e-7 degrees or
`latitude_deg`, ...). ULog timestamps are microseconds since boot, the same clock as
MAVLink's `time_boot_ms`.

Battery choice: `battery_id` is the MAVLink BATTERY_STATUS id PX4 would send for that
battery (`battery_status.id - 1`, or the topic instance when there is no `id` field), so
the same number picks the same battery in a .tlog and a .ulg of one flight.
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import numpy as np
from pyulog import ULog

from gcs.errors import UserError
from gcs.logs.geo import positions_from_global, positions_from_local
from gcs.logs.series import BatterySamples, Damage, FlightSeries, MissionSamples, ModeSamples
from gcs.px4_modes import NAV_STATE_NAMES

ULOG_MAGIC = b"ULog\x01\x12\x35"
TOPICS = [
    "battery_status",
    "vehicle_global_position",
    "vehicle_gps_position",
    "sensor_gps",
    "vehicle_local_position",
    "vehicle_status",
    "mission_result",
]
ARMING_STATE_ARMED = 2
# pyulog's data of one topic instance (field name -> values), and every instance by
# (topic name, multi id)
TopicData = dict[str, np.ndarray]
Topics = dict[tuple[str, int], TopicData]
# ULog message types (https://docs.px4.io/main/en/dev_log/ulog_file_format.html)
_ULOG_TYPES = frozenset(b"BFIMPQARDLCSO")


def looks_like_ulog(head: bytes) -> bool:
    return head.startswith(ULOG_MAGIC)


def read_ulog(
    path: str | Path, system_id: int | None = None, battery_id: int | None = None
) -> FlightSeries:
    path = Path(path)
    chatter = io.StringIO()
    try:
        with contextlib.redirect_stdout(chatter):  # pyulog prints its warnings
            ulog = ULog(str(path), TOPICS)
    except Exception as exc:  # noqa: BLE001 - pyulog raises bare exceptions on bad headers
        raise UserError(f"{path}: unreadable .ulg ({type(exc).__name__}: {exc})") from None
    series = FlightSeries(source=str(path), format="ulog")
    if system_id is not None:
        series.note(f"a .ulg holds one vehicle: system id {system_id} not used")
    series.messages = sum(len(d.data["timestamp"]) for d in ulog.data_list)
    series.damage = scan_ulog(path.read_bytes())
    if ulog.file_corruption and not series.damage:
        series.damage.append(
            Damage(path.stat().st_size, "corrupt", "pyulog found corrupt data; it skipped it")
        )
    topics = {(d.name, d.multi_id): d.data for d in ulog.data_list}
    series.modes = _modes(topics.get(("vehicle_status", 0)))
    series.mission = _mission(topics.get(("mission_result", 0)))
    series.battery = _battery(series, topics, battery_id)
    _position(series, topics)
    return series


def scan_ulog(data: bytes) -> list[Damage]:
    """Walk the ULog message headers (uint16 size, uint8 type) to find where a file is cut
    or stops being ULog: pyulog reads what it can but does not say where it stopped."""
    pos, n = 16, len(data)
    while pos < n:
        if pos + 3 > n:
            return [Damage(pos, "truncated", f"{n - pos} trailing bytes, too short for a message")]
        size = data[pos] | data[pos + 1] << 8
        kind = data[pos + 2]
        if kind not in _ULOG_TYPES:
            return [Damage(pos, "corrupt", f"byte {kind:#04x} is not a ULog message type")]
        if pos + 3 + size > n:
            return [Damage(pos, "truncated", f"last message cut: {n - pos - 3} of {size} bytes")]
        pos += 3 + size
    return []


def _field(data: TopicData, *names: str) -> np.ndarray | None:
    for name in names:
        if name in data:
            return np.asarray(data[name])
    return None


def _battery_instances(topics: Topics) -> dict[int, TopicData]:
    """battery_status instances by the MAVLink battery id PX4 sends for them."""
    instances = {}
    for (name, multi_id), data in topics.items():
        if name != "battery_status":
            continue
        ids = _field(data, "id")
        mav_id = int(ids[0]) - 1 if ids is not None and len(ids) and ids[0] > 0 else multi_id
        instances[mav_id] = data
    return instances


def battery_serial(path: str | Path, battery_id: int | None = None) -> str | None:
    """battery_status.serial_number of a battery (`FlightSeries.battery_id`; None: the
    lowest id), None when PX4 logged 0 (no serial: a battery that is not a smart one).

    Reads only the battery_status topic; an unreadable file is read_ulog's to report.
    """
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            ulog = ULog(str(path), ["battery_status"])
    except Exception:  # noqa: BLE001 - pyulog raises bare exceptions on bad headers
        return None
    instances = _battery_instances({(d.name, d.multi_id): d.data for d in ulog.data_list})
    if not instances:
        return None
    data = instances.get(battery_id if battery_id is not None else min(instances))
    serials = _field(data, "serial_number") if data is not None else None
    if serials is None:
        return None
    known = serials[serials > 0]
    return str(int(known[-1])) if len(known) else None


def _battery(series: FlightSeries, topics: Topics, battery_id: int | None) -> BatterySamples:
    instances = _battery_instances(topics)
    series.batteries_seen = sorted(instances)
    if not instances:
        where = f" before the damage ({series.describe_damage()})" if series.partial else ""
        raise UserError(f"{series.source}: no battery_status topic in the .ulg{where}: nothing to analyse")
    if battery_id is None:
        battery_id = min(instances)
        if len(instances) > 1:
            series.note(
                f"{len(instances)} batteries in the log (ids {', '.join(map(str, sorted(instances)))});"
                f" analysed battery {battery_id} (choose with --battery-id)"
            )
    elif battery_id not in instances:
        raise UserError(
            f"{series.source}: no battery with id {battery_id} "
            f"(battery ids in the log: {', '.join(map(str, sorted(instances)))})"
        )
    series.battery_id = battery_id
    data = instances[battery_id]
    voltage = _field(data, "voltage_v", "voltage_filtered_v")
    if voltage is None:
        raise UserError(f"{series.source}: battery_status has no voltage field")
    keep = voltage > 0.0  # 0 V: no battery connected on that instance
    connected = _field(data, "connected")
    if connected is not None:
        keep &= connected.astype(bool)
    t = data["timestamp"][keep] / 1e6
    voltage = voltage[keep].astype(float)
    current = _field(data, "current_a", "current_filtered_a")
    current = np.full(len(t), np.nan) if current is None else current[keep].astype(float)
    current[current == -1.0] = np.nan  # PX4: -1 = not measured
    remaining = _field(data, "remaining")
    remaining = (
        np.full(len(t), np.nan) if remaining is None else remaining[keep].astype(float) * 100.0
    )
    remaining[remaining < 0] = np.nan
    discharged = _field(data, "discharged_mah")
    discharged = np.full(len(t), np.nan) if discharged is None else discharged[keep].astype(float)
    discharged[discharged < 0] = np.nan
    cells = _cells(series, data, keep, voltage)
    if not np.isfinite(current).any():
        series.note("current not measured (battery_status.current_a = -1): voltage-only estimate")
    return BatterySamples(
        t_s=t,
        pack_voltage_v=voltage,
        current_a=current,
        remaining_pct=remaining,
        consumed_mah=discharged,
        consumed_wh=np.full(len(t), np.nan),
        cell_voltages_v=cells,
    )


def _cells(series: FlightSeries, data: TopicData, keep: np.ndarray,
           voltage: np.ndarray) -> np.ndarray | None:
    count = _field(data, "cell_count")
    columns = []
    i = 0
    while f"voltage_cell_v[{i}]" in data:
        columns.append(np.asarray(data[f"voltage_cell_v[{i}]"])[keep].astype(float))
        i += 1
    n = int(count[keep][0]) if count is not None and keep.any() else 0
    if n <= 0:
        n = sum(1 for c in columns if (c > 0).all())
    if n > 0:
        series.cell_count, series.cell_count_source = n, "log (battery_status.cell_count)"
    if n <= 0 or len(columns) < n or not keep.any():
        series.pack_voltage_only = True
        series.note("no per-cell voltages in the log: pack voltage only")
        return None
    cells = np.column_stack(columns[:n])
    if (cells <= 0).any():
        series.pack_voltage_only = True
        series.note("battery_status.voltage_cell_v is empty: pack voltage only")
        return None
    spread = cells.max(axis=1) - cells.min(axis=1)
    if (spread < 1e-6).all() and np.allclose(cells[:, 0] * n, voltage, rtol=0.02):
        # PX4 fills every cell with pack voltage / cell_count when it measures no cells.
        series.pack_voltage_only = True
        series.note(
            "battery_status.voltage_cell_v holds the pack voltage divided by cell_count "
            "(not measured per cell): pack voltage only"
        )
        return None
    return cells


def _position(series: FlightSeries, topics: Topics) -> None:
    gp = topics.get(("vehicle_global_position", 0))
    if gp is not None and len(gp["timestamp"]):
        series.position = positions_from_global(
            gp["timestamp"] / 1e6,
            gp["lat"].astype(float),
            gp["lon"].astype(float),
            gp["alt"].astype(float),
            series,
        )
        return
    for topic in ("vehicle_gps_position", "sensor_gps"):
        gps = topics.get((topic, 0))
        if gps is None or not len(gps["timestamp"]):
            continue
        fix = _field(gps, "fix_type")
        ok = fix >= 3 if fix is not None else np.ones(len(gps["timestamp"]), dtype=bool)
        if "latitude_deg" in gps:
            lat, lon = gps["latitude_deg"], gps["longitude_deg"]
            alt = gps["altitude_msl_m"]
        else:  # PX4 before 1.14: integers in 1e-7 degrees and millimetres
            lat, lon, alt = gps["lat"] * 1e-7, gps["lon"] * 1e-7, gps["alt"] * 1e-3
        series.note(f"position from {topic} (no vehicle_global_position in the log)")
        series.position = positions_from_global(
            gps["timestamp"][ok] / 1e6,
            np.asarray(lat, dtype=float)[ok],
            np.asarray(lon, dtype=float)[ok],
            np.asarray(alt, dtype=float)[ok],
            series,
        )
        return
    lp = topics.get(("vehicle_local_position", 0))
    if lp is not None and len(lp["timestamp"]):
        series.position = positions_from_local(
            lp["timestamp"] / 1e6,
            lp["x"].astype(float),
            lp["y"].astype(float),
            lp["z"].astype(float),
            series,
        )
        return
    series.note("no position topic in the log: no flight phases or track")


def _modes(data: TopicData | None) -> ModeSamples:
    if data is None or not len(data["timestamp"]):
        return ModeSamples()
    nav = _field(data, "nav_state")
    arming = _field(data, "arming_state")
    n = len(data["timestamp"])
    modes = np.array(
        [NAV_STATE_NAMES.get(int(v), f"NAV_STATE_{int(v)}") for v in nav]  # the live link's names
        if nav is not None
        else ["UNKNOWN"] * n,
        dtype=object,
    )
    armed = arming == ARMING_STATE_ARMED if arming is not None else np.zeros(n, dtype=bool)
    return ModeSamples(t_s=data["timestamp"] / 1e6, mode=modes, armed=armed.astype(bool))


def _mission(data: TopicData | None) -> MissionSamples:
    if data is None or not len(data["timestamp"]):
        return MissionSamples()
    seq = _field(data, "seq_current")
    total = _field(data, "seq_total")
    n = len(data["timestamp"])
    return MissionSamples(
        t_s=data["timestamp"] / 1e6,
        seq=seq.astype(int) if seq is not None else np.full(n, -1),
        total=total.astype(int) if total is not None else np.full(n, -1),
    )
