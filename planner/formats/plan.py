"""QGroundControl .plan files (JSON): mission, geofence (obstacles as exclusion polygons).

Versions as QGroundControl writes them and MAVSDK's importer accepts: file 1, mission 2,
geoFence 2, rallyPoints 2. NaN parameters are written as null, as QGroundControl does.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from planner.errors import PlanError
from planner.formats.atomic import atomic_write_text
from planner.mission import FRAME_GLOBAL_RELATIVE_ALT, Mission, MissionItem

MAV_AUTOPILOT_PX4 = 12
MAV_TYPE_QUADROTOR = 2


def _param(v: float) -> float | None:
    return None if math.isnan(v) else v


def plan_dict(
    mission: Mission,
    exclusion_polygons: Sequence[Sequence[tuple[float, float]]] = (),
    cruise_speed_mps: float = 5.0,
    inclusion_polygon: Sequence[tuple[float, float]] | None = None,
) -> dict[str, Any]:
    """The .plan document; polygons are lists of (lat, lon) vertices, not closed."""
    items = []
    for i, it in enumerate(mission.items, start=1):
        items.append({
            "AMSLAltAboveTerrain": None,
            "Altitude": it.alt,
            "AltitudeMode": 1,
            "autoContinue": it.autocontinue,
            "command": it.command,
            "doJumpId": i,
            "frame": it.frame,
            "params": [*(_param(p) for p in it.params), it.lat, it.lon, it.alt],
            "type": "SimpleItem",
        })
    polygons = [{"inclusion": False, "polygon": [[lat, lon] for lat, lon in poly], "version": 1}
                for poly in exclusion_polygons]
    if inclusion_polygon is not None:
        polygons.insert(0, {"inclusion": True, "polygon": [[lat, lon] for lat, lon in inclusion_polygon], "version": 1})
    return {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": polygons, "version": 2},
        "groundStation": "eepp-gcs",
        "mission": {
            "cruiseSpeed": cruise_speed_mps,
            "firmwareType": MAV_AUTOPILOT_PX4,
            "globalPlanAltitudeMode": 1,
            "hoverSpeed": cruise_speed_mps,
            "items": items,
            "plannedHomePosition": [mission.home_lat, mission.home_lon, mission.home_alt_m],
            "vehicleType": MAV_TYPE_QUADROTOR,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }


def write_plan(
    mission: Mission,
    path: str | Path,
    exclusion_polygons: Sequence[Sequence[tuple[float, float]]] = (),
    cruise_speed_mps: float = 5.0,
    inclusion_polygon: Sequence[tuple[float, float]] | None = None,
) -> Path:
    """`plan_dict` written to `path` (atomically)."""
    doc = plan_dict(mission, exclusion_polygons, cruise_speed_mps, inclusion_polygon)
    text = json.dumps(doc, indent=4, allow_nan=False)
    return atomic_write_text(path, text + "\n")


def loads_plan(text: str, source: str = "mission") -> Mission:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PlanError(f"{source}: not valid JSON (line {exc.lineno}: {exc.msg})") from exc
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise PlanError(f"{source}: not a QGroundControl plan (fileType is not 'Plan')")
    mission = doc.get("mission")
    if not isinstance(mission, dict) or not isinstance(mission.get("items"), list):
        raise PlanError(f"{source}: no mission items")
    home = mission.get("plannedHomePosition")
    try:
        if not isinstance(home, list):  # a JSON object here would raise KeyError below
            raise TypeError(type(home).__name__)
        result = Mission(float(home[0]), float(home[1]), float(home[2] or 0.0), [], Path(source).stem)
    except (TypeError, ValueError, IndexError) as exc:
        raise PlanError(f"{source}: mission.plannedHomePosition must be [lat, lon, alt]") from exc
    for i, item in enumerate(mission["items"]):
        where = f"{source}: mission item {i + 1}"
        if not isinstance(item, dict):
            raise PlanError(f"{where}: not an object")
        if item.get("type") != "SimpleItem":
            raise PlanError(f"{where}: {item.get('type')} items (surveys, patterns) are not supported")
        params = item.get("params")
        if not isinstance(params, list) or len(params) != 7:
            raise PlanError(f"{where}: 'params' must hold 7 values")
        try:
            p = [float("nan") if v is None else float(v) for v in params]
            cmd, frame = int(item["command"]), int(item.get("frame", FRAME_GLOBAL_RELATIVE_ALT))
        except (TypeError, ValueError, KeyError) as exc:
            raise PlanError(f"{where}: bad command, frame or parameter ({exc})") from exc
        lat = 0.0 if math.isnan(p[4]) else p[4]
        lon = 0.0 if math.isnan(p[5]) else p[5]
        alt = 0.0 if math.isnan(p[6]) else p[6]
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            raise PlanError(f"{where}: latitude {lat}, longitude {lon} out of range")
        result.items.append(MissionItem(cmd, frame, (p[0], p[1], p[2], p[3]), lat, lon, alt, bool(item.get("autoContinue", True))))
    return result


def read_plan(path: str | Path) -> Mission:
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise PlanError(f"{path}: cannot read the plan ({exc.strerror})") from exc
    except UnicodeDecodeError as exc:
        raise PlanError(f"{path}: not a text file ({exc.reason})") from exc
    return loads_plan(text, str(path))
