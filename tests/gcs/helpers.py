"""Shared pieces of the link tests: a short mission, the built-in vehicle, tlog/truth readers."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from shapely.geometry import Point, Polygon

from planner.formats import write_wpl
from planner.geo import LocalFrame
from planner.maps import ObstacleMap
from planner.mission import (
    DO_CHANGE_SPEED,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_MISSION,
    NAV_LAND,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    Mission,
    MissionItem,
)
from tests.vehicle import running_vehicle

os.environ.setdefault("MAVLINK20", "1")

HOME = (47.397742, 8.545594, 488.0)
REPO = Path(__file__).resolve().parents[2]
NAN = float("nan")


def short_mission(legs_m: list[tuple[float, float]], alt_m: float = 10.0, speed_mps: float = 8.0,
                  home: tuple[float, float, float] = HOME) -> Mission:
    """Take off at home, fly to each (east, north) point in metres, land at the last one."""
    frame = LocalFrame(home[0], home[1])
    items = [
        MissionItem(NAV_TAKEOFF, FRAME_GLOBAL_RELATIVE_ALT, (0, 0, 0, NAN), home[0], home[1], alt_m),
        MissionItem(DO_CHANGE_SPEED, FRAME_MISSION, (1, speed_mps, -1, 0)),
    ]
    for east, north in legs_m:
        lat, lon = (float(v) for v in frame.to_gps(east, north))
        items.append(MissionItem(NAV_WAYPOINT, FRAME_GLOBAL_RELATIVE_ALT, (0, 2, 0, NAN), lat, lon, alt_m))
    items.append(MissionItem(NAV_LAND, FRAME_GLOBAL_RELATIVE_ALT, (0, 0, 0, NAN), lat, lon, 0.0))
    return Mission(home[0], home[1], home[2], items, "test")


# A block east of home that stands between all but the first 25 m of BLOCKED_LEGS and home:
# from 13 m into the second leg on, the straight line home (RTL) crosses it (buffer included).
BLOCK_XY = [(10, -60), (60, -60), (60, 15), (10, 15)]
BLOCKED_LEGS = [(0, 25), (120, 25), (120, -80)]


def blocked_way_home(home: tuple[float, float, float] = HOME) -> tuple[ObstacleMap, Mission]:
    """The map with BLOCK_XY around `home` and the mission of BLOCKED_LEGS at 20 m."""
    frame = LocalFrame(home[0], home[1])

    def ring(points: list[tuple[float, float]]) -> Polygon:  # shapely rings are (lon, lat)
        return Polygon([tuple(reversed([float(v) for v in frame.to_gps(e, n)])) for e, n in points])

    area = ObstacleMap(boundary=ring([(-400, -400), (400, -400), (400, 500), (-400, 500)]),
                       obstacles=[ring(BLOCK_XY)], source="test block east of home")
    return area, short_mission(BLOCKED_LEGS, alt_m=20.0, home=home)


def points_inside_block(recording: Path) -> list[tuple[float, float]]:
    """Recorded positions (local metres from home) inside BLOCK_XY itself."""
    from gcs.logs import read_flight

    track, block = read_flight(recording).position, Polygon(BLOCK_XY)
    return [(a, b) for a, b in zip(track.x_m, track.y_m, strict=True) if block.contains(Point(a, b))]


def mission_file(tmp_path: Path, legs_m: list[tuple[float, float]], **kw) -> Path:
    return write_wpl(short_mission(legs_m, **kw), tmp_path / "mission.txt")


def vehicle(port: int, speed: float, truth: Path | None = None, **options):
    """The built-in vehicle (`python -m sitl`, its own process) sending to 127.0.0.1:port,
    started by the sitl area's fixture (waits for its ready line, always stops it)."""
    if truth is not None:
        options["truth"] = str(truth)
    return running_vehicle(port=port, speed=speed, home=",".join(map(str, HOME)), **options)


def eepp(*args: str, timeout: float = 120.0, **popen) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env.pop("EEPP_DEBUG", None)
    return subprocess.run([sys.executable, "-m", "gcs", *args], capture_output=True, text=True,
                          timeout=timeout, env=env, **popen)  # fmt: skip


def tlog_frames(path: Path, sysid: int | None = 1) -> list:
    """Every frame from `sysid` (None: from any system) in a .tlog, read back with pymavlink."""
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(path))
    out = []
    try:
        while (m := log.recv_msg()) is not None:
            if m.get_type() != "BAD_DATA" and (sysid is None or m.get_srcSystem() == sysid):
                out.append(m)
    finally:
        log.close()
    return out


def read_truth(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in ("t_s", "soc_pack")}


def assert_every_frame_between(recorded: list, sent: list) -> None:
    """The recording is exactly the frames the vehicle sent from its first to its last one:
    none missing, none added, in order (before eepp listened and after it closed, the
    vehicle's frames had nobody to reach)."""
    assert len(recorded) > 500
    starts = [i for i in range(len(sent) - len(recorded) + 1) if sent[i] == recorded[0]]
    assert any(sent[i : i + len(recorded)] == recorded for i in starts), (
        f"{len(recorded)} recorded frames are not a gap-free run of the {len(sent)} sent"
    )
