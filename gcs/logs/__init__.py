"""Flight logs of every kind read into one `FlightSeries` (see `gcs.logs.series`).

`read_flight(path)` looks at the file's first bytes, not its name: a .tlog (ours with its
JSON sidecar, or QGroundControl / MAVProxy / Mission Planner), a PX4 .ulg, or our CSV
export. Anything else is refused with one line saying so.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from gcs.errors import UserError
from gcs.logs.csv_io import looks_like_series_csv, read_csv, write_csv
from gcs.logs.frames import looks_like_tlog
from gcs.logs.series import (
    BatterySamples,
    Damage,
    FlightSeries,
    MissionSamples,
    ModeSamples,
    PositionSamples,
)
from gcs.logs.sidecar import read_sidecar

__all__ = [
    "BatterySamples",
    "Damage",
    "FlightSeries",
    "MissionSamples",
    "ModeSamples",
    "PositionSamples",
    "read_flight",
    "write_csv",
    "LOG_SUFFIXES",
]

LOG_SUFFIXES = (".tlog", ".ulg", ".csv")


def read_flight(
    path: str | Path, system_id: int | None = None, battery_id: int | None = None
) -> FlightSeries:
    """Read any supported flight log; `system_id` / `battery_id` choose in multi-vehicle
    or multi-battery logs (BATTERY_STATUS.id). Raises `UserError` for what it cannot read."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: no such file")
    with path.open("rb") as f:
        head = f.read(64)
    if not head:
        raise UserError(f"{path}: empty file")
    from gcs.logs.ulog import looks_like_ulog, read_ulog

    if looks_like_ulog(head):
        series = read_ulog(path, system_id, battery_id)
    elif looks_like_tlog(head):
        from gcs.logs.tlog import read_tlog

        series = read_tlog(path, system_id, battery_id)
        series.sidecar = read_sidecar(path)
        _apply_sidecar(series)
    elif looks_like_series_csv(head):
        series = read_csv(path)
    elif path.suffix.lower() == ".json" and path.with_suffix(".tlog").is_file():
        raise UserError(f"{path}: this is a recording's sidecar; analyse {path.with_suffix('.tlog')}")
    else:
        raise UserError(
            f"{path}: not a flight log (neither a MAVLink .tlog, a PX4 .ulg, nor an eepp CSV "
            f"export; first bytes {head[:8].hex(' ')})"
        )
    if len(series.battery) == 0:
        if series.partial:
            series.note(f"no battery sample before the damage ({series.describe_damage()})")
        else:
            series.note("no battery telemetry in the log")
    return series


def _apply_sidecar(series: FlightSeries) -> None:
    sidecar = series.sidecar
    if not sidecar:
        return
    _check_complete(series, sidecar)
    gaps = sidecar.get("gaps")
    if isinstance(gaps, list) and gaps:
        for gap in gaps:
            start, end = (gap.get(k) if isinstance(gap, dict) else None
                          for k in ("start_unix_s", "end_unix_s"))  # fmt: skip
            t0 = series.vehicle_time(start) if isinstance(start, (int, float)) else None
            t1 = series.vehicle_time(end) if isinstance(end, (int, float)) else None
            if t0 is not None:
                series.link_gaps_s.append((t0, t1 if t1 is not None else float("nan")))
        series.note(f"the recorder noted {len(gaps)} link gap(s) during the flight")
    version = sidecar.get("app_version")
    if isinstance(version, str):
        series.note(f"recorded by eepp {version}")


def _count(value: object) -> int | None:
    return value if isinstance(value, int) and not isinstance(value, bool) and value >= 0 else None


def _check_complete(series: FlightSeries, sidecar: dict[str, Any]) -> None:
    """A .tlog shorter than its recorder says is truncated, even when cut at a frame boundary.

    A cut between two frames leaves nothing for the frame walk to see: only the recorder's
    count of frames and bytes (written when the recording closed) tells. The series is
    then partial (Damage "truncated"): analysed, and said so loudly.
    """
    frames = _count(sidecar.get("frames"))
    size_recorded = _count(sidecar.get("bytes"))
    size = Path(series.source).stat().st_size
    # bytes first: exact (a garbled frame the walk does not count was still written)
    if size_recorded is not None:
        short = size < size_recorded
    else:
        short = frames is not None and series.messages < frames
    if not short:
        return
    if frames is not None and series.messages < frames:
        missing = f"{frames - series.messages:,} of {frames:,} frames"
    else:
        assert size_recorded is not None  # short, and not by frames: by the byte count
        missing = f"{size_recorded - size:,} of {size_recorded:,} bytes"
    series.damage.append(Damage(size, "truncated", (
        f"the file ends early: the recording's sidecar says {missing} more were recorded "
        "(the end of the flight is missing)")))
