"""A `VehicleLink` that plays a recorded .tlog at any speed, through the live link's decoder.

Frames are decoded by the same `TelemetryDecoder`, stamped with the recorded arrival times,
so the events (and what the estimator is fed) are those of the live session. Playback
starts with the first `events()` subscription and the streams end at the end of the file.
Commands are refused: a recording cannot be flown.
"""

from __future__ import annotations

import asyncio
import os
from collections.abc import AsyncIterator, Sequence
from pathlib import Path
from typing import Any

from gcs.link import events as ev
from gcs.link.base import (
    CommandRefused,
    LinkError,
    ProgressCallback,
    UploadReport,
    VehicleInfo,
    VehicleLink,
)
from gcs.link.decode import TelemetryDecoder
from gcs.link.hub import HEALTH_PERIOD_S, EventHub, LinkWatch
from gcs.link.mavsdk_link import GROUND_SYSID, _autopilot_name, _vehicle_type_name
from planner.fence import FenceItem
from planner.mission import Mission

os.environ.setdefault("MAVLINK20", "1")


class ReplayLink(VehicleLink):
    """`ReplayLink(path, speed=10.0)`; speed `float("inf")` plays as fast as it can."""

    def __init__(self, path: str | Path, speed: float = 1.0) -> None:
        if not speed > 0:
            raise LinkError(f"replay speed must be positive, not {speed}")
        self.path = Path(path)
        self.speed = speed
        self.decoder = TelemetryDecoder(ground_sysid=GROUND_SYSID)
        self.watch = LinkWatch(self.decoder)
        self._hub = EventHub()
        self._task: asyncio.Task[None] | None = None
        self._reader: Any = None
        self.info: VehicleInfo | None = None
        self.frames_played = 0

    async def connect(self, url: str = "", timeout_s: float = 10.0) -> VehicleInfo:
        if url:
            self.path = Path(url.removeprefix("file://"))
        if not self.path.is_file():
            raise LinkError(f"{self.path}: no such recording")
        from pymavlink import mavutil

        try:
            self._reader = mavutil.mavlink_connection(str(self.path), robust_parsing=True)
        except OSError as exc:
            raise LinkError(f"{self.path}: cannot read: {exc.strerror}") from None
        self.info = VehicleInfo(url=f"file://{self.path}", system_id=0, autopilot="replay",
                                vehicle_type="unknown")  # fmt: skip
        self._task = asyncio.create_task(self._play())
        return self.info

    async def _play(self) -> None:
        await self._hub.subscribed.wait()
        start_wall: float | None = None
        start_rec: float | None = None
        next_health: float | None = None
        loop = asyncio.get_running_loop()
        try:
            while True:
                msg = self._reader.recv_msg()
                if msg is None:
                    break
                if msg.get_type() == "BAD_DATA":
                    continue
                rec_s = round(msg._timestamp * 1e6) / 1e6  # the recorder's microseconds
                if start_rec is None:
                    start_wall, start_rec, next_health = loop.time(), rec_s, rec_s
                if self.speed != float("inf"):
                    delay = start_wall + (rec_s - start_rec) / self.speed - loop.time()
                    if delay > 0:
                        await asyncio.sleep(delay)
                elif self.frames_played % 500 == 0:
                    await asyncio.sleep(0)  # let consumers run
                while next_health is not None and next_health + HEALTH_PERIOD_S <= rec_s:
                    next_health += HEALTH_PERIOD_S
                    self._hub.publish(self.watch.tick(next_health))
                self.frames_played += 1
                decoded = self.decoder.decode(msg, rec_s)
                sysid = self.decoder.vehicle_sysid
                if sysid is not None and msg.get_srcSystem() == sysid:
                    back = self.watch.frame_arrived(rec_s)
                    if back is not None:
                        self._hub.publish(back)
                    if self.info is not None and self.info.system_id == 0:
                        self.info = VehicleInfo(
                            url=self.info.url,
                            system_id=sysid,
                            autopilot=_autopilot_name(self.decoder.autopilot),
                            vehicle_type=_vehicle_type_name(self.decoder.vehicle_type),
                        )
                for event in decoded:
                    self._hub.publish(event)
        finally:
            self._hub.close()

    @property
    def connected(self) -> bool:
        return self.watch.connected

    @property
    def gaps(self) -> list[tuple[float, float | None]]:
        return self.watch.gaps

    def events(self) -> AsyncIterator[ev.TelemetryEvent]:
        return self._hub.subscribe()

    async def wait_finished(self) -> None:
        if self._task is not None:
            await self._task

    async def close(self) -> None:
        if self._task is not None and not self._task.done():
            self._task.cancel()
            await asyncio.gather(self._task, return_exceptions=True)
        self._hub.close()
        if self._reader is not None:
            self._reader.close()
            self._reader = None

    def _refuse(self, what: str) -> CommandRefused:
        # the same error type a vehicle's refusal raises, so callers handle one kind
        return CommandRefused(what, "UNSUPPORTED", f"{self.path.name} is a recording, it cannot be commanded")

    async def read_parameters(self, names: Sequence[str]) -> dict[str, float]:
        """The parameter values the recording holds (PARAM_VALUE frames the session read),
        the last value of each; names it never saw are left out."""
        from pymavlink import mavutil

        wanted = set(names)
        found: dict[str, float] = {}
        try:
            reader = mavutil.mavlink_connection(str(self.path), robust_parsing=True)
        except OSError as exc:
            raise LinkError(f"{self.path}: cannot read: {exc.strerror}") from None
        try:
            while (msg := reader.recv_match(type="PARAM_VALUE")) is not None:
                name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else msg.param_id
                if name in wanted:
                    found[name] = float(_param_value(msg))
        finally:
            reader.close()
        return found

    async def upload(self, mission: Mission, progress: ProgressCallback | None = None) -> UploadReport:
        raise self._refuse("upload")

    async def upload_fence(self, items: Sequence[FenceItem]) -> UploadReport:
        raise self._refuse("upload a geofence")

    async def clear(self) -> None:
        raise self._refuse("clear")

    async def arm(self) -> None:
        raise self._refuse("arm")

    async def takeoff(self) -> None:
        raise self._refuse("takeoff")

    async def start(self) -> None:
        raise self._refuse("start")

    async def hold(self) -> None:
        raise self._refuse("hold")

    async def resume(self) -> None:
        raise self._refuse("resume")

    async def rtl(self) -> None:
        raise self._refuse("rtl")

    async def land(self) -> None:
        raise self._refuse("land")

    async def disarm(self) -> None:
        raise self._refuse("disarm")





def _param_value(msg: Any) -> float:
    """PARAM_VALUE's float field carries an integer parameter's bytes (PX4 and MAVSDK use
    the bytewise encoding), so reinterpret it for the integer types."""
    import struct

    from pymavlink.dialects.v20 import common as mavlink

    ints = {mavlink.MAV_PARAM_TYPE_INT32: "<i", mavlink.MAV_PARAM_TYPE_UINT32: "<I"}  # PX4's two
    fmt = ints.get(msg.param_type)
    if fmt is None:
        return float(msg.param_value)
    return float(struct.unpack(fmt, struct.pack("<f", msg.param_value))[0])
