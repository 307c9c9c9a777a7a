"""One analysed flight into one logbook row (a plain dict: small, picklable, JSON-ready).

Runs in the worker (a local process or a Dask worker), so only the row travels back, not
the flight's time series. The pack's name is decided by the importer (it needs the
logbook: a given name, the pack that has the battery's serial, the vehicle's remembered
pack); everything else comes from the log and `gcs.analysis`.
"""

from __future__ import annotations

import hashlib
import math
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from gcs.analysis.health import PackHealth

HASH_CHUNK = 1 << 20


def file_sha256(path: str | Path) -> str:
    """The content hash a flight is known by (the same file under another name is the same
    flight)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(HASH_CHUNK):
            h.update(chunk)
    return h.hexdigest()


def _num(value: Any) -> float | None:
    """SQLite has no NaN: NULL says "not known"."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def vehicle_name(series: Any) -> str:
    """Who flew: our recordings name the autopilot; any log has its MAVLink system id."""
    info = (series.sidecar or {}).get("vehicle")
    sysid = series.system_id
    if isinstance(info, dict) and info.get("system_id") is not None:
        sysid = info["system_id"]
        kind = " ".join(str(info[k]) for k in ("autopilot", "type") if info.get(k))
        return f"{kind} system {sysid}".strip()
    return f"system {sysid}" if sysid is not None else "unknown vehicle"


def started_utc(series: Any) -> str | None:
    """When the flight began: our recorder's start, else the tlog's arrival time of the
    first battery sample (through the vehicle clock map), else unknown."""
    sidecar = series.sidecar or {}
    if isinstance(sidecar.get("started_utc"), str):
        return sidecar["started_utc"]
    if series.clock_map is not None and len(series.battery):
        wall_s, vehicle_s, rate = series.clock_map
        t0 = wall_s + (float(series.battery.t_s[0]) - vehicle_s) / (rate or 1.0)
        return datetime.fromtimestamp(t0, UTC).isoformat(timespec="seconds")
    return None


def point_of_no_return_s(sidecar: dict | None) -> float | None:
    """The live estimator's point of no return, when the recording noted one."""
    value = (sidecar or {}).get("point_of_no_return")
    if isinstance(value, dict):
        value = value.get("t_s", value.get("time_s"))
    return _num(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None


def battery_serial(path: Path, series: Any) -> str | None:
    """The serial number the autopilot sent for the analysed battery (None: it sent none)."""
    if series.format == "tlog":
        from gcs.logs.tlog import battery_serial as tlog_serial

        return tlog_serial(path, series.system_id, series.battery_id)
    if series.format == "ulog":
        from gcs.logs.ulog import battery_serial as ulog_serial

        return ulog_serial(path, series.battery_id)
    return None  # our CSV export has no serial


def mission_name(sidecar: dict | None) -> str | None:
    mission = (sidecar or {}).get("mission")
    if isinstance(mission, dict):
        name = mission.get("name") or None
        items = mission.get("items")
        if isinstance(items, list):
            return f"{name or 'mission'} ({len(items)} items)"
        return name
    return mission if isinstance(mission, str) else None


def flight_row(path: Path, file_hash: str, analysis: Any) -> dict[str, Any]:
    """The logbook's columns for one `FlightAnalysis` (pack name and import time excluded)."""
    a, s = analysis, analysis.series
    fig = a.figures()
    health = (a.track.health if a.track is not None else None) or PackHealth(
        nominal_capacity_ah=a.spec.group_capacity_ah)
    charge_ah = _num(fig["charge_mah"])
    charge_ah = charge_ah / 1000.0 if charge_ah is not None else None
    capacity = _num(health.capacity_ah) or _num(health.nominal_capacity_ah)
    return {
        "file_sha256": file_hash,
        "path": str(Path(path).resolve()),
        "format": s.format,
        "started_utc": started_utc(s),
        "vehicle": vehicle_name(s),
        "battery_serial": battery_serial(Path(path), s),
        "pack_spec": a.spec.name,
        "mission": mission_name(s.sidecar),
        "route": a.route,
        "predicted_energy_wh": _num(fig["predicted_energy_wh"]),
        "energy_wh": _num(fig["energy_wh"]),
        "energy_source": fig["energy_source"],
        "predicted_time_s": _num(fig["predicted_time_s"]),
        "flight_time_s": _num(fig["flight_time_s"]),
        "duration_s": _num(fig["duration_s"]),
        "distance_m": _num(fig["distance_m"]),
        "soc_start_pct": _num(fig["soc_start_pct"]),
        "soc_start_3sigma_pct": _num(fig["soc_start_3sigma_pct"]),
        "soc_end_pct": _num(fig["soc_end_pct"]),
        "soc_end_3sigma_pct": _num(fig["soc_end_3sigma_pct"]),
        "peak_power_w": _num(fig["peak_power_w"]),
        "peak_current_a": _num(fig["peak_current_a"]),
        "sop_min_w": _num(fig["sop_min_w"]),
        "min_cell_v": _num(fig["min_cell_v"]),
        "pnr_s": point_of_no_return_s(s.sidecar),
        "charge_ah": charge_ah,
        "cycles": charge_ah / capacity if charge_ah is not None and capacity else None,
        "capacity_ah": _num(health.capacity_ah),
        "capacity_sigma_ah": _num(health.capacity_sigma_ah),
        "resistance_factor": _num(health.resistance_factor),
        "resistance_factor_sigma": _num(health.resistance_factor_sigma),
        "resistance_ohm": _num(health.resistance_ohm),
        "nominal_capacity_ah": _num(health.nominal_capacity_ah),
        "partial": int(bool(s.partial)),
        "notes": list(a.notes),
    }
