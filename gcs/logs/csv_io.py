"""CSV export of a `FlightSeries`, and reading it back.

One file, one row per sample of any stream, a `stream` column saying which
(battery / position / mode / mission), empty cells where a column does not apply. The first
line is a `#` comment with the series' metadata as JSON, so the file round-trips and still
opens in a spreadsheet or `pandas.read_csv(path, comment="#")`.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import numpy as np

from gcs.errors import UserError
from gcs.logs.series import (
    BatterySamples,
    Damage,
    FlightSeries,
    MissionSamples,
    ModeSamples,
    PositionSamples,
)
from planner.formats.atomic import atomic_write_bytes as atomic_write

MAGIC = "# eepp-flight-series 1 "
BATTERY_COLUMNS = ("pack_voltage_v", "current_a", "remaining_pct", "consumed_mah", "consumed_wh")
POSITION_COLUMNS = ("lat_deg", "lon_deg", "alt_m", "x_m", "y_m", "z_m")
META_FIELDS = (
    "source", "format", "system_id", "battery_id", "systems_seen", "batteries_seen",
    "cell_count", "cell_count_source", "pack_voltage_only", "time_source", "notes",
    "sidecar", "messages",
)  # fmt: skip


def looks_like_series_csv(head: bytes) -> bool:
    return head.startswith(MAGIC.encode())


def _cell_columns(series: FlightSeries) -> list[str]:
    cells = series.battery.cell_voltages_v
    return [] if cells is None else [f"cell{i}_v" for i in range(cells.shape[1])]


def _num(value: float) -> str:
    return "" if not math.isfinite(value) else repr(float(value))


def write_csv(series: FlightSeries, path: str | Path) -> Path:
    """Write `series` to `path` atomically (no half-written file on failure)."""
    path = Path(path)
    meta = {k: getattr(series, k) for k in META_FIELDS}
    meta["damage"] = [vars(d) for d in series.damage]
    cells = _cell_columns(series)
    header = ["stream", "t_s", *BATTERY_COLUMNS, *cells, *POSITION_COLUMNS]
    header += ["mode", "armed", "mission_seq", "mission_total"]
    f = io.StringIO(newline="")
    f.write(MAGIC + json.dumps(meta, default=_json_default) + "\n")
    w = csv.writer(f)
    w.writerow(header)
    blank_pos = [""] * len(POSITION_COLUMNS)
    blank_tail = [""] * 4
    b = series.battery
    for i in range(len(b)):
        row = ["battery", _num(b.t_s[i])]
        row += [_num(getattr(b, c)[i]) for c in BATTERY_COLUMNS]
        row += [] if b.cell_voltages_v is None else [_num(v) for v in b.cell_voltages_v[i]]
        w.writerow(row + blank_pos + blank_tail)
    blank_batt = [""] * (len(BATTERY_COLUMNS) + len(cells))
    p = series.position
    for i in range(len(p)):
        row = ["position", _num(p.t_s[i]), *blank_batt]
        w.writerow(row + [_num(getattr(p, c)[i]) for c in POSITION_COLUMNS] + blank_tail)
    m = series.modes
    for i in range(len(m)):
        row = ["mode", _num(m.t_s[i]), *blank_batt, *blank_pos]
        w.writerow(row + [m.mode[i], int(m.armed[i]), "", ""])
    q = series.mission
    for i in range(len(q)):
        row = ["mission", _num(q.t_s[i]), *blank_batt, *blank_pos]
        w.writerow(row + ["", "", int(q.seq[i]), int(q.total[i])])
    return atomic_write(path, f.getvalue().encode("utf-8"))


def _json_default(value: object) -> object:
    if isinstance(value, np.ndarray | np.generic):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def read_csv(path: str | Path) -> FlightSeries:
    path = Path(path)
    with path.open(newline="", encoding="utf-8") as f:
        first = f.readline()
        if not first.startswith(MAGIC):
            raise UserError(f"{path}: not an eepp flight-series CSV (no '{MAGIC.strip()}' line)")
        try:
            meta = json.loads(first[len(MAGIC) :])
        except json.JSONDecodeError as exc:
            raise UserError(f"{path}: line 1: unreadable metadata ({exc})") from None
        reader = csv.DictReader(f)
        rows: dict[str, list[dict[str, str]]] = {"battery": [], "position": [], "mode": [], "mission": []}
        for line, row in enumerate(reader, start=3):
            stream = row.get("stream")
            if stream not in rows:
                raise UserError(f"{path}: line {line}: unknown stream {stream!r}")
            rows[stream].append(row)
    series = FlightSeries(source=str(path), format="csv")
    for key in META_FIELDS:
        if key in meta and key not in ("source", "format"):
            setattr(series, key, meta[key])
    series.damage = [Damage(**d) for d in meta.get("damage", [])]
    series.note(f"exported from {meta.get('format', '?')} log {meta.get('source', '?')}")
    try:
        series.battery = _battery(rows["battery"])
        series.position = PositionSamples(
            t_s=_col(rows["position"], "t_s"),
            **{c: _col(rows["position"], c) for c in POSITION_COLUMNS},
        )
        series.modes = ModeSamples(
            t_s=_col(rows["mode"], "t_s"),
            mode=np.array([r["mode"] for r in rows["mode"]], dtype=object),
            armed=np.array([r["armed"] == "1" for r in rows["mode"]], dtype=bool),
        )
        series.mission = MissionSamples(
            t_s=_col(rows["mission"], "t_s"),
            seq=np.array([int(r["mission_seq"]) for r in rows["mission"]], dtype=int),
            total=np.array([int(r["mission_total"]) for r in rows["mission"]], dtype=int),
        )
    except (KeyError, ValueError) as exc:
        raise UserError(f"{path}: malformed flight-series CSV ({exc})") from None
    return series


def _col(rows: list[dict[str, str]], name: str) -> np.ndarray:
    return np.array([float(r[name]) if r[name] != "" else np.nan for r in rows], dtype=float)


def _battery(rows: list[dict[str, str]]) -> BatterySamples:
    if not rows:
        return BatterySamples()
    cell_names = sorted(
        (k for k in rows[0] if k.startswith("cell") and k.endswith("_v")),
        key=lambda k: int(k[4:-2]),
    )
    cells = np.column_stack([_col(rows, k) for k in cell_names]) if cell_names else None
    if cells is not None and np.isnan(cells).all():
        cells = None
    return BatterySamples(
        t_s=_col(rows, "t_s"),
        cell_voltages_v=cells,
        **{c: _col(rows, c) for c in BATTERY_COLUMNS},
    )
