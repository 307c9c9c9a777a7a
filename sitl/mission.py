"""The MAVLink mission protocol as PX4 runs it: upload, download, clear, with PX4's results.

Upload: MISSION_COUNT -> we request each item with MISSION_REQUEST_INT (re-requesting
every RETRY_S while it does not come) -> MISSION_ACK. Items are stored exactly as they
arrived so a download gives them back identical. Checks, with the MAV_MISSION_RESULT PX4
answers: more than MAX_ITEMS -> NO_SPACE; a command we cannot fly -> UNSUPPORTED; a frame
other than global (relative) or mission -> UNSUPPORTED_FRAME; latitude / longitude /
altitude out of range -> INVALID_PARAM5_X / INVALID_PARAM6_Y / INVALID_PARAM7; an item
out of order -> re-requested (an earlier duplicate is ignored, as PX4 does).

Fence items (mission_type FENCE: polygon vertices 5001/5002, circles 5003/5004) are stored
as they came and become a `Geofence` the autopilot checks missions and its position against.

The retry timers run on wall-clock time: they face a ground station's real-time timeouts,
not the simulated vehicle's clock.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import shapely
from pymavlink.dialects.v20 import common as mavlink
from shapely.geometry import Point, Polygon

MAX_ITEMS = 1000
# PX4 SITL stores 64 fence items (65 -> NO_SPACE, with no STATUSTEXT; we say why).
MAX_FENCE_ITEMS = 64
RETRY_S = 0.1
TIMEOUT_S = 5.0
# The final MISSION_ACK is the one message nobody asks for again: MAVSDK waits for it and
# gives up if it is lost. Repeating it a little later (a duplicate is ignored) makes an
# upload over a lossy link complete instead of failing one time in five at 20 % loss.
ACK_REPEATS_S = (0.1, 0.3)

NAV_COMMANDS = {
    mavlink.MAV_CMD_NAV_WAYPOINT,
    mavlink.MAV_CMD_NAV_LOITER_UNLIM,
    mavlink.MAV_CMD_NAV_LOITER_TIME,
    mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    mavlink.MAV_CMD_NAV_LAND,
    mavlink.MAV_CMD_NAV_TAKEOFF,
}
# Accepted and stored, executed as "nothing to fly" (camera, gimbal, ROI, servo...).
PASSIVE_COMMANDS = {
    mavlink.MAV_CMD_DO_CHANGE_SPEED,  # executed by the autopilot, but not a place to fly to
    mavlink.MAV_CMD_NAV_ROI,
    mavlink.MAV_CMD_DO_SET_ROI,
    mavlink.MAV_CMD_DO_SET_ROI_LOCATION,
    mavlink.MAV_CMD_DO_SET_ROI_NONE,
    mavlink.MAV_CMD_DO_SET_SERVO,
    mavlink.MAV_CMD_DO_DIGICAM_CONTROL,
    mavlink.MAV_CMD_DO_DIGICAM_CONFIGURE,
    mavlink.MAV_CMD_DO_MOUNT_CONTROL,
    mavlink.MAV_CMD_DO_MOUNT_CONFIGURE,
    mavlink.MAV_CMD_DO_SET_CAM_TRIGG_DIST,
    mavlink.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
    mavlink.MAV_CMD_IMAGE_START_CAPTURE,
    mavlink.MAV_CMD_IMAGE_STOP_CAPTURE,
    mavlink.MAV_CMD_VIDEO_START_CAPTURE,
    mavlink.MAV_CMD_VIDEO_STOP_CAPTURE,
    mavlink.MAV_CMD_DO_VTOL_TRANSITION,
}
GLOBAL_FRAMES = {
    mavlink.MAV_FRAME_GLOBAL,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink.MAV_FRAME_GLOBAL_INT,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
}
RELATIVE_FRAMES = {mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
# A frame -> its *_INT twin (the frames PX4 hands items back in).
INT_FRAMES: dict[int, int] = {
    mavlink.MAV_FRAME_GLOBAL: mavlink.MAV_FRAME_GLOBAL_INT,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT: mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT: mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
}


@dataclass(frozen=True)
class MissionItem:
    """One item as MISSION_ITEM_INT carries it (x, y in degE7 for global frames)."""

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
    mission_type: int = 0

    @property
    def lat_deg(self) -> float:
        return self.x * 1e-7

    @property
    def lon_deg(self) -> float:
        return self.y * 1e-7

    @property
    def is_nav(self) -> bool:
        return self.command in NAV_COMMANDS

    @property
    def has_position(self) -> bool:
        return self.frame in GLOBAL_FRAMES and not (self.x == 0 and self.y == 0)


def item_from_message(msg: mavlink.MAVLink_message) -> MissionItem:
    """MISSION_ITEM_INT as is; legacy float MISSION_ITEM converted to degE7."""
    x, y = msg.x, msg.y
    if msg.get_type() == "MISSION_ITEM":
        if msg.frame in GLOBAL_FRAMES:
            x, y = _to_int(x * 1e7), _to_int(y * 1e7)
        else:
            x, y = _to_int(x), _to_int(y)
    return MissionItem(msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue,
                       msg.param1, msg.param2, msg.param3, msg.param4, int(x), int(y), msg.z,
                       getattr(msg, "mission_type", 0))


def _to_int(v: float) -> int:
    return int(round(v)) if math.isfinite(v) else 2**31 - 1


def check_item(item: MissionItem) -> int:
    """MAV_MISSION_ACCEPTED or the MAV_MISSION_RESULT PX4 answers for this item."""
    if item.mission_type != mavlink.MAV_MISSION_TYPE_MISSION:
        return mavlink.MAV_MISSION_ACCEPTED  # fence/rally points are stored, not flown
    if item.command not in NAV_COMMANDS and item.command not in PASSIVE_COMMANDS:
        return mavlink.MAV_MISSION_UNSUPPORTED
    if item.command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
        if item.frame not in GLOBAL_FRAMES and item.frame != mavlink.MAV_FRAME_MISSION:
            return mavlink.MAV_MISSION_UNSUPPORTED_FRAME  # no position: MAVSDK sends frame MISSION
    elif item.command in NAV_COMMANDS:
        if item.frame not in GLOBAL_FRAMES:
            return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
        if not -90.0 <= item.lat_deg <= 90.0:
            return mavlink.MAV_MISSION_INVALID_PARAM5_X
        if not -180.0 <= item.lon_deg <= 180.0:
            return mavlink.MAV_MISSION_INVALID_PARAM6_Y
        if not math.isfinite(item.z) or abs(item.z) > 10000.0:
            return mavlink.MAV_MISSION_INVALID_PARAM7
    elif item.frame not in GLOBAL_FRAMES and item.frame != mavlink.MAV_FRAME_MISSION:
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    # NaN parameters mean "not set" (MAVSDK sends them): the autopilot uses its defaults.
    return mavlink.MAV_MISSION_ACCEPTED


@dataclass
class _Upload:
    partner: tuple[int, int]
    mission_type: int
    count: int
    items: list[MissionItem]
    last_activity: float
    last_request: float


Sender = Callable[[mavlink.MAVLink_message], None]


class MissionProtocol:
    """Mission storage and the transfer state machine for all mission types."""

    def __init__(self, mav: mavlink.MAVLink, send: Sender, status: Callable[[int, str], None],
                 on_mission_changed: Callable[[], None], now: Callable[[], float] = time.monotonic) -> None:
        self.mav = mav
        self.send = send
        self.status = status
        self.on_mission_changed = on_mission_changed
        self.now = now
        self.stores: dict[int, list[MissionItem]] = {0: [], 1: [], 2: []}
        self.upload: _Upload | None = None
        self._finished: tuple[tuple[int, int], int, int] | None = None  # partner, type, count
        self._ack_repeats: list[tuple[float, tuple[int, int], int]] = []  # (when, partner, type)
        self.on_fence_changed: Callable[[], None] | None = None  # the autopilot re-checks
        self.forget_missions = 0  # fault: mission uploads emptied right after their ACK

    @property
    def items(self) -> list[MissionItem]:
        return self.stores[mavlink.MAV_MISSION_TYPE_MISSION]

    # -- incoming ---------------------------------------------------------------------
    def handle(self, msg: mavlink.MAVLink_message) -> bool:
        """Process one mission-protocol message; False if it is not one."""
        kind = msg.get_type()
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = getattr(msg, "mission_type", 0)
        if kind in ("MISSION_COUNT", "MISSION_REQUEST_LIST", "MISSION_CLEAR_ALL"):
            # the GCS has moved on, so it has the last upload's ACK: a repeat sent now would
            # reach its next transfer, which MAVSDK ends on any ACCEPTED ACK (PROTOCOL_ERROR)
            self._ack_repeats = []
        if kind == "MISSION_COUNT":
            self._count(partner, msg.count, mtype)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._item(partner, msg)
        elif kind == "MISSION_REQUEST_LIST":
            store = self.stores.get(mtype)
            if store is None:
                self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, mtype)
            else:
                self.send(self.mav.mission_count_encode(partner[0], partner[1], len(store), mtype))
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._send_item(partner, msg.seq, mtype, as_int=kind == "MISSION_REQUEST_INT")
        elif kind == "MISSION_CLEAR_ALL":
            if mtype in self.stores or mtype == mavlink.MAV_MISSION_TYPE_ALL:
                for t in self.stores:
                    if mtype in (t, mavlink.MAV_MISSION_TYPE_ALL):
                        self.stores[t] = []
                self.upload = None
                self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, mtype)
                self.on_mission_changed()
                if self.on_fence_changed is not None and mtype in (mavlink.MAV_MISSION_TYPE_FENCE,
                                                                   mavlink.MAV_MISSION_TYPE_ALL):
                    self.on_fence_changed()
            else:
                self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, mtype)
        elif kind == "MISSION_ACK":
            pass  # the end of a download: nothing to do
        else:
            return False
        return True

    def _count(self, partner: tuple[int, int], count: int, mtype: int) -> None:
        if mtype not in self.stores:
            self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, mtype)
            return
        limit = MAX_FENCE_ITEMS if mtype == mavlink.MAV_MISSION_TYPE_FENCE else MAX_ITEMS
        if count > limit:
            self.status(mavlink.MAV_SEVERITY_CRITICAL, f"Mission rejected: {count} items, at most {limit}")
            self._ack(partner, mavlink.MAV_MISSION_NO_SPACE, mtype)
            self.upload = None
            return
        up = self.upload
        if up is not None and up.partner != partner:
            self._ack(partner, mavlink.MAV_MISSION_DENIED, mtype)  # another GCS is uploading
            return
        if count == 0:
            self.stores[mtype] = []
            self.upload = None
            self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, mtype)
            self._changed(mtype)
            return
        if up is not None and up.count == count and up.mission_type == mtype and not up.items:
            self._request(up)  # our first request was lost and the GCS sent the count again
            return
        t = self.now()
        self.upload = _Upload(partner, mtype, count, [], t, t)
        self._finished = None
        self._ack_repeats = []
        self._request(self.upload)

    def _item(self, partner: tuple[int, int], msg: mavlink.MAVLink_message) -> None:
        up = self.upload
        mtype = getattr(msg, "mission_type", 0)
        if up is None or up.partner != partner or up.mission_type != mtype:
            if self._finished == (partner, mtype, msg.seq + 1):
                self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, mtype)  # our ACK was lost
            return
        expected = len(up.items)
        if msg.seq != expected:
            if msg.seq > expected:
                self._request(up)  # a gap: ask again for the one we are missing
            return
        item = item_from_message(msg)
        result = check_item(item)
        if result != mavlink.MAV_MISSION_ACCEPTED:
            self.status(mavlink.MAV_SEVERITY_CRITICAL,
                        f"Mission rejected: item {msg.seq} ({_result_name(result)})")
            self._ack(partner, result, mtype)
            self.upload = None
            return
        up.items.append(replace(item, seq=msg.seq))
        up.last_activity = self.now()
        if len(up.items) == up.count:
            self.stores[mtype] = up.items
            self.upload = None
            self._finished = (partner, mtype, up.count)
            self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, mtype)
            t = self.now()
            self._ack_repeats = [(t + dt, partner, mtype) for dt in ACK_REPEATS_S]
            if mtype == mavlink.MAV_MISSION_TYPE_MISSION and self.forget_missions > 0:
                self.forget_missions -= 1
                self.stores[mtype] = []
            self._changed(mtype)
        else:
            self._request(up)

    def _send_item(self, partner: tuple[int, int], seq: int, mtype: int, as_int: bool) -> None:
        store = self.stores.get(mtype)
        if store is None or not 0 <= seq < len(store):
            self._ack(partner, mavlink.MAV_MISSION_INVALID_SEQUENCE, mtype)
            return
        it = store[seq]
        if as_int:
            # PX4 hands items back in the *_INT frames (0 -> 5, 3 -> 6, 10 -> 11), whatever frame
            # they were uploaded in (recorded: tests/px4/fixtures/px4_mission_flight.json)
            frame = INT_FRAMES.get(it.frame, it.frame)
            msg = self.mav.mission_item_int_encode(
                partner[0], partner[1], it.seq, frame, it.command, it.current, it.autocontinue,
                it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, it.mission_type)
        else:
            scale = 1e-7 if it.frame in GLOBAL_FRAMES else 1.0
            msg = self.mav.mission_item_encode(
                partner[0], partner[1], it.seq, it.frame, it.command, it.current, it.autocontinue,
                it.param1, it.param2, it.param3, it.param4, it.x * scale, it.y * scale, it.z,
                it.mission_type)
        self.send(msg)

    def _changed(self, mtype: int) -> None:
        if mtype == mavlink.MAV_MISSION_TYPE_MISSION:
            self.on_mission_changed()
        elif mtype == mavlink.MAV_MISSION_TYPE_FENCE and self.on_fence_changed is not None:
            self.on_fence_changed()

    # -- timers -----------------------------------------------------------------------
    def poll(self) -> None:
        """Re-request a missing item, or give up after TIMEOUT_S of silence."""
        t = self.now()
        while self._ack_repeats and self._ack_repeats[0][0] <= t:
            _, partner, mtype = self._ack_repeats.pop(0)
            self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, mtype)
        up = self.upload
        if up is None:
            return
        if t - up.last_activity > TIMEOUT_S:
            self.status(mavlink.MAV_SEVERITY_WARNING, "Mission upload timed out")
            self.upload = None
        elif t - up.last_request > RETRY_S:
            self._request(up)

    def _request(self, up: _Upload) -> None:
        up.last_request = self.now()
        self.send(self.mav.mission_request_int_encode(up.partner[0], up.partner[1], len(up.items),
                                                      up.mission_type))

    def _ack(self, partner: tuple[int, int], result: int, mtype: int) -> None:
        self.send(self.mav.mission_ack_encode(partner[0], partner[1], result, mtype))


def _result_name(result: int) -> str:
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(result)
    return entry.name if entry else str(result)


FENCE_INCLUSION = {mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION}
_POLYGON_VERTEX = {mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                   mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION}
_CIRCLE = {mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION}


class Geofence:
    """PX4's geofence from the stored fence items, in metres around home (`to_local`).

    Inside means: inside at least one inclusion (when there is any) and inside no exclusion,
    the test PX4's Geofence::checkPointAgainstAllGeofences makes. A polygon is the run of
    items its first vertex's param1 counts; a run that is cut short is left out (PX4 keeps
    only complete polygons)."""

    def __init__(self, items: list[MissionItem], to_local: Callable[[float, float], tuple[float, float]]) -> None:
        self.inclusions: list[Polygon] = []
        self.exclusions: list[Polygon] = []
        i = 0
        while i < len(items):
            first = items[i]
            if first.command in _CIRCLE:
                shape = Point(*to_local(first.lat_deg, first.lon_deg)).buffer(max(first.param1, 0.0), quad_segs=16)
                i += 1
            elif first.command in _POLYGON_VERTEX:
                n = int(first.param1) if math.isfinite(first.param1) else 0
                run = items[i:i + n]
                if n < 3 or len(run) < n or any(it.command != first.command for it in run):
                    i += 1
                    continue
                shape = Polygon([to_local(it.lat_deg, it.lon_deg) for it in run])
                i += n
            else:
                i += 1
                continue
            (self.inclusions if first.command in FENCE_INCLUSION else self.exclusions).append(shape)
        # one prepared geometry for the whole test: it runs every 10 ms step in flight
        self._allowed = shapely.union_all(self.inclusions) if self.inclusions else None
        self._kept_out = shapely.union_all(self.exclusions) if self.exclusions else None
        for g in (self._allowed, self._kept_out):
            if g is not None:
                shapely.prepare(g)

    @property
    def empty(self) -> bool:
        return not self.inclusions and not self.exclusions

    def inside(self, x: float, y: float) -> bool:
        if self._allowed is not None and not shapely.contains_xy(self._allowed, x, y):
            return False
        return self._kept_out is None or not shapely.contains_xy(self._kept_out, x, y)

    def violations(self, mission: list[MissionItem],
                   to_local: Callable[[float, float], tuple[float, float]]) -> list[int]:
        """The mission items (seq) with a position outside the fence: what PX4's mission
        feasibility check refuses ("Geofence violation for waypoint N", N = seq + 1). Only
        the items are checked, not the legs between them, as PX4 does."""
        if self.empty:
            return []
        return [it.seq for it in mission
                if it.is_nav and it.has_position and not self.inside(*to_local(it.lat_deg, it.lon_deg))]
