"""QGroundControl .plan files (JSON): mission, geofence (obstacles as exclusion polygons).

Versions as QGroundControl writes them and MAVSDK's importer accepts: file 1, mission 2,
geoFence 2, rallyPoints 2. NaN parameters are written as null, as QGroundControl does.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from planner.errors import PlanError
from planner.formats.atomic import atomic_write_text
from planner.mission import FRAME_GLOBAL_RELATIVE_ALT, Mission, MissionItem

if TYPE_CHECKING:
    from planner.fence import Fence

MAV_AUTOPILOT_PX4 = 12
MAV_TYPE_QUADROTOR = 2


def _param(v: float) -> float | None:
    return None if math.isnan(v) else v


def plan_dict(
    mission: Mission,
    exclusion_polygons: Sequence[Sequence[tuple[float, float]]] = (),
    cruise_speed_mps: float = 5.0,
    inclusion_polygon: Sequence[tuple[float, float]] | None = None,
    fence: Fence | None = None,
) -> dict[str, Any]:
    """The .plan document; polygons are lists of (lat, lon) vertices, not closed. `fence`
    (`planner.fence.plan_fence`: what the vehicle is sent) replaces both polygon arguments,
    so the file's geoFence is the fence that `eepp fly` uploads from it."""
    if fence is not None:
        exclusion_polygons, inclusion_polygon = fence.exclusions, fence.inclusion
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
    fence: Fence | None = None,
) -> Path:
    """`plan_dict` written to `path` (atomically)."""
    doc = plan_dict(mission, exclusion_polygons, cruise_speed_mps, inclusion_polygon, fence)
    text = json.dumps(doc, indent=4, allow_nan=False)
    return atomic_write_text(path, text + "\n")


def _document(text: str, source: str) -> dict[str, Any]:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PlanError(f"{source}: not valid JSON (line {exc.lineno}: {exc.msg})") from exc
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise PlanError(f"{source}: not a QGroundControl plan (fileType is not 'Plan')")
    return doc


def loads_plan_fence(text: str, source: str = "mission") -> Fence | None:
    """The plan's geoFence as `planner.fence.Fence` (None: the plan has no fence polygons).
    A fence this project cannot send as it is drawn is refused with one line: circles (the
    polygon fence is all the built-in vehicle stores), or more than one inclusion polygon."""
    from planner.fence import Fence

    doc = _document(text, source)
    fence = doc.get("geoFence")
    if fence is None:
        return None
    if not isinstance(fence, dict):
        raise PlanError(f"{source}: geoFence must be an object")
    if fence.get("circles"):
        raise PlanError(f"{source}: geoFence has {len(fence['circles'])} circle(s): only polygon fences "
                        "are uploaded (draw them as polygons, or fly with --no-fence)")
    polygons = fence.get("polygons") or []
    if not isinstance(polygons, list):
        raise PlanError(f"{source}: geoFence.polygons must be a list")
    inclusion: list[tuple[float, float]] | None = None
    exclusions: list[list[tuple[float, float]]] = []
    for i, entry in enumerate(polygons):
        where = f"{source}: geoFence polygon {i + 1}"
        try:
            ring = [(float(lat), float(lon)) for lat, lon in entry["polygon"]]
        except (TypeError, ValueError, KeyError) as exc:
            raise PlanError(f"{where}: 'polygon' must be a list of [lat, lon] ({exc})") from None
        if len(ring) < 3:
            raise PlanError(f"{where}: {len(ring)} vertices, a polygon needs at least 3")
        if any(not (-90 <= lat <= 90 and -180 <= lon <= 180) for lat, lon in ring):
            raise PlanError(f"{where}: a vertex is not a latitude, longitude")
        if entry.get("inclusion", True):
            if inclusion is not None:
                raise PlanError(f"{where}: a second inclusion polygon (one is uploaded; merge them, "
                                "or fly with --no-fence)")
            inclusion = ring
        else:
            exclusions.append(ring)
    return Fence(inclusion, exclusions) if inclusion is not None or exclusions else None


def read_plan_fence(path: str | Path) -> Fence | None:
    """`loads_plan_fence` of the .plan file at `path`."""
    return loads_plan_fence(_read_text(path), str(path))


def loads_plan(text: str, source: str = "mission") -> Mission:
    doc = _document(text, source)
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


def _read_text(path: str | Path) -> str:
    try:
        return Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise PlanError(f"{path}: cannot read the plan ({exc.strerror})") from exc
    except UnicodeDecodeError as exc:
        raise PlanError(f"{path}: not a text file ({exc.reason})") from exc


def read_plan(path: str | Path) -> Mission:
    return loads_plan(_read_text(path), str(path))
