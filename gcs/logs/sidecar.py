"""The JSON sidecar our recorder writes next to each .tlog (same stem, `.json`).

It carries what the MAVLink stream cannot: the mission flown, the vehicle profile, the
planner's prediction, the app version and the link's gaps. Every part is optional: a
recording without a sidecar (or a foreign .tlog) reads the same, just with less context.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcs.errors import UserError

if TYPE_CHECKING:  # the types only: reading a log needs none of the planner loaded
    from shapely.geometry import Polygon

    from planner.maps import ObstacleMap
    from planner.mission import Mission
    from planner.profile import VehicleProfile


def sidecar_path(log_path: str | Path) -> Path:
    return Path(log_path).with_suffix(".json")


def read_sidecar(log_path: str | Path) -> dict[str, Any] | None:
    """The sidecar of `log_path` as a dict, None when there is none."""
    path = sidecar_path(log_path)
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UserError(f"{path}: the recording's sidecar is not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise UserError(f"{path}: the recording's sidecar is not a JSON object")
    return data


def _number(d: dict[str, Any], *keys: str) -> float | None:
    for key in keys:
        value = d.get(key)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    return None


# Predictions recorded before the keys said what they cover: only the whole-mission ones
# compare with a flown flight (the planner's route-only energy misses takeoff and landing).
_WHOLE_MISSION_SOURCES = ("whole mission", "planner.predict")


def _prediction(sidecar: dict[str, Any] | None) -> dict[str, Any] | None:
    prediction = (sidecar or {}).get("prediction")
    return prediction if isinstance(prediction, dict) else None


def _legacy_whole_mission(prediction: dict[str, Any]) -> bool:
    source = prediction.get("source")
    return isinstance(source, str) and any(s in source for s in _WHOLE_MISSION_SOURCES)


def predicted_energy_wh(sidecar: dict[str, Any] | None) -> float | None:
    """The planner's predicted energy of the whole mission flown (takeoff, climb, route,
    descent, landing), in Wh; None when the sidecar has no such prediction (a route-only
    figure is not comparable with a flight, so it is not returned)."""
    prediction = _prediction(sidecar)
    if prediction is None:
        return None
    wh = _number(prediction, "mission_energy_wh")
    if wh is None and _legacy_whole_mission(prediction):
        wh = _number(prediction, "energy_wh")
    return wh


def predicted_time_s(sidecar: dict[str, Any] | None) -> float | None:
    """The planner's predicted time of the whole mission, like `predicted_energy_wh`."""
    prediction = _prediction(sidecar)
    if prediction is None:
        return None
    t = _number(prediction, "mission_time_s")
    if t is None and _legacy_whole_mission(prediction):
        t = _number(prediction, "time_s", "duration_s")
    return t


# `eepp plan` writes <map>-spp.plan / <map>-eepp.plan (and .waypoints); a mission read from
# a file is named by the file's stem, so the kind ends the name of a mission flown from one
_KIND_ENDING_NAME = re.compile(r"(?:^|[-_ .])(spp|eepp)$", re.IGNORECASE)


def route_name(sidecar: dict[str, Any] | None) -> str | None:
    """Which route was flown ("spp", "eepp", ...), as the sidecar names it: a route key; else
    the prediction's source (`eepp fly --map ... --route eepp`: "planned eepp route"); else
    the mission's name (`eepp fly demo-eepp.plan`: the mission file's stem)."""
    if not sidecar:
        return None
    for holder in (sidecar, sidecar.get("prediction"), sidecar.get("mission")):
        if isinstance(holder, dict):
            for key in ("route", "route_name", "kind"):
                value = holder.get(key)
                if isinstance(value, str):
                    return value
    prediction = sidecar.get("prediction")
    if isinstance(prediction, dict) and isinstance(prediction.get("source"), str):
        found = re.search(r"\b(spp|eepp)\b", prediction["source"], re.IGNORECASE)
        if found:
            return found.group(1).lower()
    mission = sidecar.get("mission")
    name = mission.get("name") if isinstance(mission, dict) else None
    if isinstance(name, str) and (found := _KIND_ENDING_NAME.search(name.strip())):
        return found.group(1).lower()
    return None


def pack_section(sidecar: dict[str, Any] | None) -> dict[str, Any] | None:
    """The vehicle profile's [pack] section, if the sidecar carries the profile."""
    profile = (sidecar or {}).get("profile")
    pack = profile.get("pack") if isinstance(profile, dict) else None
    return pack if isinstance(pack, dict) else None


def profile_note(profile: VehicleProfile) -> dict[str, Any]:
    """What the sidecar keeps of a vehicle profile: where it came from and its [pack]
    section as data, so an analysis of the recording uses the pack that flew."""
    return {"source": profile.source or "bundled f450",
            "pack": dict(profile.pack)}


def mission_note(mission: Mission) -> dict[str, Any]:
    """A `planner.mission.Mission` as data: home and every item's MAVLink fields."""
    return {
        "name": mission.name,
        "home": [mission.home_lat, mission.home_lon, mission.home_alt_m],
        "items": [
            {"command": it.command, "frame": it.frame, "params": list(it.params),
             "lat": it.lat, "lon": it.lon, "alt": it.alt, "autocontinue": it.autocontinue}
            for it in mission.items
        ],
    }


def map_note(obstacle_map: ObstacleMap) -> dict[str, Any]:
    """The obstacles and boundary a mission was planned around, as [lat, lon] rings, so an
    analysis (the app's Analyse track) can draw them under the flown track."""

    def ring(polygon: Polygon) -> list[list[float]]:
        return [[float(lat), float(lon)] for lon, lat in polygon.exterior.coords[:-1]]

    return {"name": obstacle_map.name or "",
            "obstacles": [ring(p) for p in obstacle_map.obstacles],
            "boundary": ring(obstacle_map.boundary) if obstacle_map.boundary is not None else None}


def map_rings(sidecar: dict[str, Any] | None) -> tuple[list[list[tuple[float, float]]],
                                                       list[tuple[float, float]] | None]:
    """(obstacle rings, boundary ring) as (lat, lon) pairs from `map_note`, empty if none."""
    note = (sidecar or {}).get("map")
    if not isinstance(note, dict):
        return [], None

    def ring(value: Any) -> list[tuple[float, float]] | None:
        try:
            points = [(float(lat), float(lon)) for lat, lon in value]
        except (TypeError, ValueError):
            return None
        return points if len(points) >= 3 else None

    obstacles = [r for r in (ring(v) for v in note.get("obstacles") or []) if r is not None]
    return obstacles, ring(note.get("boundary"))
