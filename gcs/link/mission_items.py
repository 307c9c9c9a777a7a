"""`planner.mission.Mission` <-> MAVLink MISSION_ITEM_INT rows, and the read-back comparison.

PX4 numbers mission items from 0 and takes its home from the vehicle, so the home row a
QGC WPL file carries (row 0) is never uploaded: the `Mission` keeps home apart from its
items, and a leading item that merely repeats home (frame 0, NAV_WAYPOINT at home) is dropped.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

from planner.mission import Mission, MissionItem

MAV_CMD_NAV_WAYPOINT = 16
MAV_FRAME_GLOBAL = 0


@dataclass(frozen=True)
class RawItem:
    """One MISSION_ITEM_INT as sent (x/y in degrees * 1e7)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float


class MissionRow(Protocol):
    """The fields of a MISSION_ITEM_INT that the read-back compares: a `RawItem`, or an item
    the vehicle sent back (MAVSDK's MissionRaw.MissionItem)."""

    @property
    def frame(self) -> int: ...
    @property
    def command(self) -> int: ...
    @property
    def param1(self) -> float: ...
    @property
    def param2(self) -> float: ...
    @property
    def param3(self) -> float: ...
    @property
    def param4(self) -> float: ...
    @property
    def x(self) -> int: ...
    @property
    def y(self) -> int: ...
    @property
    def z(self) -> float: ...


def _params(item: MissionItem) -> tuple[float, float, float, float]:
    # a None (how JSON writes NaN, should a caller's params come from there) goes up as NaN
    p1, p2, p3, p4 = (float("nan") if v is None else float(v) for v in item.params[:4])
    return p1, p2, p3, p4


def _is_home_row(item: MissionItem, mission: Mission) -> bool:
    return (
        int(item.frame) == MAV_FRAME_GLOBAL
        and int(item.command) == MAV_CMD_NAV_WAYPOINT
        and abs(float(item.lat) - float(mission.home_lat)) < 1e-7
        and abs(float(item.lon) - float(mission.home_lon)) < 1e-7
    )


def raw_items(mission: Mission) -> list[RawItem]:
    """The rows to upload, numbered from 0, exactly as the mission says (no added items)."""
    items = list(mission.items)
    if items and _is_home_row(items[0], mission):
        items = items[1:]
    rows = []
    for seq, item in enumerate(items):
        p1, p2, p3, p4 = _params(item)
        rows.append(
            RawItem(
                seq=seq,
                frame=int(item.frame) if int(item.command) in POSITION_COMMANDS else MAV_FRAME_MISSION,
                command=int(item.command),
                current=1 if seq == 0 else 0,
                autocontinue=1 if item.autocontinue else 0,
                param1=p1,
                param2=p2,
                param3=p3,
                param4=p4,
                x=int(round(float(item.lat) * 1e7)),
                y=int(round(float(item.lon) * 1e7)),
                z=float(item.alt),
            )
        )
    return rows


# A frame and its *_INT twin mean the same thing: PX4 hands items back in the _INT frames
# (an item uploaded in frame 3 is read back in frame 6).
_FRAME_MEANING = {0: 0, 5: 0, 3: 3, 6: 3, 10: 10, 11: 10}
# Commands whose x/y/z are a position (NAV_WAYPOINT ... VTOL_LAND, DO_REPOSITION,
# DO_SET_HOME, DO_SET_ROI(_LOCATION), fence and rally points). For every other command (DO_*,
# RTL, CONDITION_*) the frame means nothing and MAVLink says MAV_FRAME_MISSION; PX4 refuses
# them in a global frame (UNSUPPORTED, with no STATUSTEXT), as Mission Planner writes them.
POSITION_COMMANDS = frozenset({16, 17, 18, 19, 21, 22, 31, 82, 84, 85, 179, 192, 195, 201,
                               5000, 5001, 5002, 5003, 5004, 5100})
MAV_FRAME_MISSION = 2
# Commands whose param4 is a yaw in degrees: PX4 keeps radians wrapped to [0, 2 pi), so
# -90 comes back as 270.
_YAW_PARAM4 = frozenset({16, 17, 21, 22, 82, 84, 85})
# LOITER_TURNS / LOITER_TIME / LOITER_TO_ALT: param4 is "exit on the cross-track line", a
# flag PX4 keeps as (param4 > 0) and returns as 0 or 1.
_XTRACK_PARAM4 = frozenset({18, 19, 31})
_LATLON_UNITS = 1  # 1e-7 degree = 1.1 cm: PX4 holds lat/lon as doubles, and may round


def _same_float(a: float, b: float) -> bool:
    if math.isnan(a) and math.isnan(b):
        return True
    return math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-4)  # float32 on the wire


def _same_angle_deg(a: float, b: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    d = (a - b + 180.0) % 360.0 - 180.0
    return abs(d) < 1e-3  # degrees -> radians -> degrees in float32


def compare_items(sent: Sequence[RawItem], got: Sequence[MissionRow]) -> list[str]:
    """Differences in MEANING between what was uploaded and what the vehicle sent back
    (empty: same). A frame equals its *_INT twin, lat/lon agree to 1e-7 degree, a yaw agrees
    modulo 360 degrees, and the frame and position of a command without a position are not
    compared."""
    if len(sent) != len(got):
        return [f"vehicle holds {len(got)} items, {len(sent)} were uploaded"]
    problems = []
    for a, b in zip(sent, got, strict=True):
        where = f"item {a.seq}"
        if int(a.command) != int(b.command):
            problems.append(f"{where}: command {a.command} != {b.command}")
            continue
        params = ["param1", "param2", "param3", "param4"]
        if int(a.command) in POSITION_COMMANDS:
            fa, fb = int(a.frame), int(b.frame)
            if _FRAME_MEANING.get(fa, fa) != _FRAME_MEANING.get(fb, fb):
                problems.append(f"{where}: frame {fa} != {fb}")
            for name in ("x", "y"):
                if abs(int(getattr(a, name)) - int(getattr(b, name))) > _LATLON_UNITS:
                    problems.append(f"{where}: {name} {getattr(a, name)} != {getattr(b, name)}")
            params.append("z")
        if int(a.command) in _YAW_PARAM4:
            params.remove("param4")
            if not _same_angle_deg(float(a.param4), float(b.param4)):
                problems.append(f"{where}: yaw (param4) {a.param4} != {b.param4}")
        if int(a.command) in _XTRACK_PARAM4:
            params.remove("param4")
            if (float(a.param4) > 0) != (float(b.param4) > 0):
                problems.append(f"{where}: cross-track flag (param4) {a.param4} != {b.param4}")
        for name in params:
            if not _same_float(float(getattr(a, name)), float(getattr(b, name))):
                problems.append(f"{where}: {name} {getattr(a, name)} != {getattr(b, name)}")
    return problems
