"""The production `VehicleLink`: a live vehicle over MAVLink through MAVSDK 4.x.

MAVSDK runs the command and mission protocols (Action, MissionRaw). The frames themselves
are ours: on a UDP link our own socket is the vehicle's end (`gcs.link.udp_proxy`) and
relays every datagram unchanged to MAVSDK on a private loopback port; on a serial or TCP
link MAVSDK owns the port and forwards what it receives to a loopback socket of ours
(MAVSDK keeps back frames addressed to itself, so such recordings lack COMMAND_ACK and the
mission handshake). Either way each frame is handed raw to the recorder and decoded
(pymavlink) into typed events on the asyncio loop, so what is recorded and what the
estimator sees are the same frames. The vehicle's port is opened once.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections import deque
from collections.abc import AsyncIterator, Awaitable, Callable, Sequence
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from gcs.link import events as ev
from gcs.link.base import (
    CommandRefused,
    LinkError,
    ProgressCallback,
    UploadReport,
    VehicleInfo,
    VehicleLink,
    check_url,
)
from gcs.link.decode import TelemetryDecoder, with_header
from gcs.link.hub import HEALTH_PERIOD_S, EventHub, LinkWatch
from gcs.link.mission_items import RawItem, compare_items, raw_items
from gcs.link.udp_proxy import UdpProxy
from planner.fence import FenceItem
from planner.mission import Mission

log = logging.getLogger(__name__)

GROUND_SYSID = 245
UPLOAD_ATTEMPTS = 2
READBACK_ATTEMPTS = 2  # uploads of a mission whose read-back differed
RESTARTED_UPLOAD_RESULTS = ("TIMEOUT", "PROTOCOL_ERROR")
PARAM_TIMEOUT_S = 10.0
PARAM_ATTEMPTS = 2
TRANSFER_QUIET_S = 2.0  # no item request for this long: the vehicle dropped the transfer
TRANSFER_END_WAIT_S = 15.0
STATUS_WAIT_S = 1.5
MAV_MISSION_TYPE_FENCE = 1
_SEVERITY_WARNING = 4  # MAV_SEVERITY_WARNING
_MISSION_REQUESTS = frozenset({"MISSION_REQUEST_INT", "MISSION_REQUEST"})
FrameListener = Callable[[int, bytes], object]  # what it returns is ignored

# MAVSDK's own log goes to Python logging; its warnings are kept to explain a failure.
_mavsdk_warnings: deque[str] = deque(maxlen=20)
_mavsdk_log_hooked = False


def _hook_mavsdk_log() -> None:
    global _mavsdk_log_hooked
    if _mavsdk_log_hooked:
        return
    from mavsdk.logging import LogLevel, log_subscribe

    def on_log(level: LogLevel, message: str, file: str | None, line: int) -> bool:
        if level >= LogLevel.WARN:
            _mavsdk_warnings.append(message)
        log.log(logging.DEBUG if level < LogLevel.WARN else logging.INFO, "mavsdk: %s", message)
        return True  # keep stderr clean: the CLI prints its own one-line messages

    log_subscribe(on_log)
    _mavsdk_log_hooked = True


class _Tap(asyncio.DatagramProtocol):
    def __init__(self, link: MavsdkLink) -> None:
        self.link = link
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        wall_us = time.time_ns() // 1000
        try:
            msgs = self.parser.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - MAVError, or struct errors from a malformed frame
            self.link._bad_frames += 1
            return
        for msg in msgs:
            if isinstance(msg, mavlink.MAVLink_bad_data):
                self.link._bad_frames += 1
                continue
            try:
                self.link._on_frame(wall_us, with_header(msg))
            except Exception:  # noqa: BLE001 - as in UdpProxy._hand_over: counted, reported once
                self.link._frame_errors += 1
                if self.link._frame_errors == 1:
                    log.exception("handling a %s frame failed (further failures are only counted)",
                                  msg.get_type())


class MavsdkLink(VehicleLink):
    """`await link.connect("udpin://0.0.0.0:14540")`, then commands and `events()`."""

    def __init__(self) -> None:
        self._mavsdk: Any = None
        self._system: Any = None
        self._action: Any = None
        self._mission: Any = None
        self._param: Any = None
        self._geofence: Any = None
        self._tap_transport: asyncio.DatagramTransport | None = None
        self._health_task: asyncio.Task[None] | None = None
        self._hub = EventHub()
        self._frame_listeners: list[FrameListener] = []
        self._closed = False
        self._uploading = False
        self.decoder = TelemetryDecoder(ground_sysid=GROUND_SYSID)
        self.watch = LinkWatch(self.decoder)
        self.info: VehicleInfo | None = None
        self._bad_frames = 0
        self._frame_errors = 0
        self._mission_request_wall_s: float | None = None  # the vehicle's last MISSION_REQUEST*
        self._mission_ack_wall_s: float | None = None  # and its last MISSION_ACK
        self._proxy: UdpProxy | None = None

    @property
    def bad_frames(self) -> int:
        """Datagrams or frames that were not MAVLink (garbage on the port)."""
        return self._bad_frames + (self._proxy.bad_frames if self._proxy is not None else 0)

    @property
    def frame_errors(self) -> int:
        """Frames whose handling (recording, events) raised: reported once in the log."""
        return self._frame_errors + (self._proxy.sink_errors if self._proxy is not None else 0)

    @property
    def decode_errors(self) -> dict[str, int]:
        """Vehicle frames, by message type, the decoder could not use (still recorded)."""
        return dict(self.decoder.decode_errors)

    # -- connection ---------------------------------------------------------------------------

    async def connect(self, url: str, timeout_s: float = 10.0) -> VehicleInfo:
        url = check_url(url)
        from mavsdk.asyncio import (
            ComponentType,
            Configuration,
            ForwardingOption,
            Mavsdk,
            MavsdkConnectionError,
        )

        _hook_mavsdk_log()
        _mavsdk_warnings.clear()
        loop = asyncio.get_running_loop()
        cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        self._mavsdk = Mavsdk(cfg)
        udp = _udp_endpoint(url)
        try:
            if udp is not None:  # our socket, MAVSDK behind it: every frame passes through us
                self._proxy = UdpProxy(self._on_proxied)
                await self._proxy.start(*udp)
                await self._mavsdk.add_any_connection(self._proxy.mavsdk_url)
            else:  # serial / TCP: MAVSDK owns the port; frames come to us forwarded
                self._tap_transport, _ = await loop.create_datagram_endpoint(
                    lambda: _Tap(self), local_addr=("127.0.0.1", 0)
                )
                tap_port = self._tap_transport.get_extra_info("sockname")[1]
                await self._mavsdk.add_any_connection(url, ForwardingOption.ON)
                await self._mavsdk.add_any_connection(
                    f"udpout://127.0.0.1:{tap_port}", ForwardingOption.ON
                )
        except (MavsdkConnectionError, OSError) as exc:
            await self.close()
            raise LinkError(f"cannot open {url}: {_one_line(exc)}") from None
        waited = loop.time()
        system = await self._first_autopilot(url, timeout_s)
        if system is None:
            # the time really waited: MAVSDK's wait also ends early (Ctrl-C on the terminal)
            why = self._silence_reason(url, loop.time() - waited)
            await self.close()
            raise LinkError(why)
        from mavsdk.asyncio.plugins.action import ActionAsync
        from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
        from mavsdk.asyncio.plugins.param import ParamAsync

        self._system = system
        self._action = ActionAsync(system)
        self._mission = MissionRawAsync(system)
        self._param = ParamAsync(system)
        # The forwarding tap may lag MAVSDK by a frame or two: wait for its first heartbeat.
        deadline = loop.time() + 3.0
        while self.decoder.vehicle_sysid is None and loop.time() < deadline:
            await asyncio.sleep(0.02)
        if self.decoder.vehicle_sysid is None:
            await self.close()
            raise LinkError(f"{url}: vehicle found, but no telemetry reached the frame tap")
        self.watch.connected = True
        self._health_task = asyncio.create_task(self._watch_health())
        self.info = VehicleInfo(
            url=url,
            system_id=self.decoder.vehicle_sysid,
            autopilot=_autopilot_name(self.decoder.autopilot),
            vehicle_type=_vehicle_type_name(self.decoder.vehicle_type),
        )
        return self.info

    async def _first_autopilot(self, url: str, timeout_s: float) -> Any:
        """MAVSDK's wait for an autopilot, cut short when MAVSDK reports the connection refused."""
        wait = asyncio.ensure_future(self._mavsdk.first_autopilot(timeout_s=timeout_s))
        while not wait.done():
            await asyncio.wait({wait}, timeout=0.1)
            refused = [w for w in _mavsdk_warnings if "refused" in w.lower()]
            if refused and not wait.done():
                wait.cancel()
                await asyncio.gather(wait, return_exceptions=True)
                await self.close()
                raise LinkError(f"{url}: unreachable ({refused[-1]})")
        return wait.result()

    def _silence_reason(self, url: str, timeout_s: float) -> str:
        said = [w for w in _mavsdk_warnings if "heartbeat" not in w.lower()]
        if self._proxy is not None:
            said += self._proxy.errors
        hint = f" ({said[-1]})" if said else ""
        if any("refused" in w.lower() for w in said):
            return f"{url}: unreachable{hint}"
        if self.bad_frames or any("crc" in w.lower() or "drop" in w.lower() for w in said):
            return f"{url}: data arrives but it is not MAVLink from an autopilot{hint}"
        if url.startswith(("udpin", "tcpin")):
            return (
                f"no vehicle heard on {url} within {timeout_s:.1f} s: nothing sends MAVLink "
                f"there (wrong port, or the vehicle is not running){hint}"
            )
        return (
            f"no vehicle answered at {url} within {timeout_s:.1f} s: unreachable or wrong "
            f"port{hint}"
        )

    @property
    def connected(self) -> bool:
        return self.watch.connected

    @property
    def gaps(self) -> list[tuple[float, float | None]]:
        """Link losses so far: (last frame before, first frame after or None) in wall s."""
        return self.watch.gaps

    # -- frames and events ---------------------------------------------------------------

    def add_frame_listener(self, listener: FrameListener) -> None:
        """`listener(wall_us, frame_bytes)` for every frame the tap receives (the recorder)."""
        self._frame_listeners.append(listener)

    def remove_frame_listener(self, listener: FrameListener) -> None:
        self._frame_listeners.remove(listener)

    def _on_proxied(self, wall_us: int, msg: mavlink.MAVLink_message, from_vehicle: bool) -> None:
        self._on_frame(wall_us, msg)

    def _on_frame(self, wall_us: int, msg: mavlink.MAVLink_message) -> None:
        frame = bytes(msg.get_msgbuf())
        for listener in self._frame_listeners:
            listener(wall_us, frame)
        wall_s = wall_us / 1e6
        mtype = msg.get_type()
        if mtype in _MISSION_REQUESTS and msg.get_srcSystem() != GROUND_SYSID:
            self._mission_request_wall_s = wall_s
        elif mtype == "MISSION_ACK" and msg.get_srcSystem() != GROUND_SYSID:
            self._mission_ack_wall_s = wall_s
        decoded = self.decoder.decode(msg, wall_s)
        if self.info is not None and msg.get_srcSystem() == self.decoder.vehicle_sysid:
            back = self.watch.frame_arrived(wall_s)
            if back is not None:
                self._hub.publish(back)
        for event in decoded:
            self._hub.publish(event)

    async def _watch_health(self) -> None:
        while not self._closed:
            await asyncio.sleep(HEALTH_PERIOD_S)
            self._hub.publish(self.watch.tick(time.time()))

    def events(self) -> AsyncIterator[ev.TelemetryEvent]:
        return self._hub.subscribe()

    def backlog(self) -> int:
        """Events waiting in the slowest subscriber's queue (a growing number = falling behind)."""
        return self._hub.backlog()

    # -- mission ---------------------------------------------------------------------------

    async def upload(self, mission: Mission, progress: ProgressCallback | None = None) -> UploadReport:
        """Upload `mission`, read it back and compare item for item. A read-back that
        differs is uploaded once more: PX4 SITL under load once held 0 items right after
        ACCEPTING 6, just after the fence's upload (the cause in PX4 is not known). The
        report keeps what the first read-back found."""
        self._require_vehicle()
        rows = raw_items(mission)
        if not rows:
            raise LinkError("the mission has no items to upload")
        t0 = time.monotonic()
        first: list[str] = []
        for attempt in range(1, READBACK_ATTEMPTS + 1):
            since = time.time()
            await self._restarted("mission upload", lambda: self._upload_once(rows, progress))
            mismatches = compare_items(rows, await self._read_back(len(rows), since))
            if not mismatches:
                break
            if attempt == READBACK_ATTEMPTS:
                raise LinkError(
                    f"mission read-back differs from the upload: {'; '.join(mismatches[:3])}"
                )
            log.warning("mission read-back differs (%s): uploading again", "; ".join(mismatches[:3]))
            first = mismatches
        if progress is not None:
            progress(1.0)
        return UploadReport(len(rows), True, first, time.monotonic() - t0)

    async def _read_back(self, count: int, since: float) -> list[Any]:
        from mavsdk.asyncio.plugins.mission_raw import MissionRawError

        try:
            return list(await asyncio.wait_for(self._mission.download_mission(), 20.0 + count))
        except MissionRawError as exc:
            raise self._refusal("mission read-back", exc.result.name, since) from None
        except TimeoutError:
            await asyncio.shield(self._cancel_download())
            raise LinkError("mission read-back timed out: the upload is not verified") from None

    async def _restarted(self, name: str, transfer: Callable[[], Awaitable[None]]) -> None:
        """`transfer()`, started over once when a lossy link defeated MAVSDK's own per-item
        retries (TIMEOUT), or a stray ACK ended it: MAVSDK takes a MISSION_ACK ACCEPTED of
        any mission type as the end of an upload, so a late duplicate of the fence's ACK,
        just before, ends the mission's as PROTOCOL_ERROR (seen once under heavy load, the
        fence then the mission to the built-in vehicle). The fence's own upload timed out
        so too, to PX4 SITL and to the built-in vehicle, on a loaded machine."""
        for attempt in range(1, UPLOAD_ATTEMPTS + 1):
            try:
                await transfer()
                return
            except CommandRefused as exc:
                if exc.result not in RESTARTED_UPLOAD_RESULTS or attempt == UPLOAD_ATTEMPTS:
                    raise
                log.info("%s ended %s, attempt %d of %d", name, exc.result, attempt, UPLOAD_ATTEMPTS)
                await self._vehicle_transfer_over()

    async def _vehicle_transfer_over(self) -> None:
        """Wait (bounded) until the vehicle has left the transfer MAVSDK gave up on: it ended
        it with a MISSION_ACK, or stopped requesting items. A new MISSION_COUNT sent while a
        slow PX4 (SITL at 5x on a busy machine) still requests the old items is refused
        ("WPM: REJ. CMD: Busy") and MAVSDK reports PROTOCOL_ERROR."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + TRANSFER_END_WAIT_S
        while loop.time() < deadline:
            request, ack = self._mission_request_wall_s, self._mission_ack_wall_s
            if request is None or (ack is not None and ack > request):
                return
            if time.time() - request > TRANSFER_QUIET_S:
                return
            await asyncio.sleep(0.1)

    async def _upload_once(self, rows: list[RawItem], progress: ProgressCallback | None) -> None:
        from mavsdk.asyncio.plugins.mission_raw import MissionPlan, MissionRawError

        since = time.time()
        plan = MissionPlan([_to_mavsdk_item(r) for r in rows])
        timeout_s = 20.0 + 2.0 * len(rows)
        stream = self._mission.upload_mission_with_progress(plan)
        self._uploading = True
        done = False
        try:
            async with asyncio.timeout(timeout_s):
                async for _result, data in stream:
                    if progress is not None and data is not None and data.progress == data.progress:
                        progress(min(1.0, max(0.0, float(data.progress))))
            done = True
        except MissionRawError as exc:
            done = True  # the transfer is over on MAVSDK's side
            raise self._refusal("mission upload", exc.result.name, since) from None
        except TimeoutError:
            loss = self.decoder.health(time.time(), self.watch.connected).loss_pct
            raise LinkError(
                f"mission upload of {len(rows)} items did not finish within {timeout_s:g} s "
                f"(link loss {loss:.0f} %)"
            ) from None
        finally:
            self._uploading = False
            if not done:  # a transfer still running would hang MAVSDK's destruction
                await asyncio.shield(self._cancel_upload())
            await stream.aclose()

    async def _cancel_upload(self) -> None:
        try:
            await self._mission.cancel_mission_upload()
        except Exception as exc:  # noqa: BLE001 - nothing was uploading any more
            log.debug("cancel upload: %s", exc)

    async def _cancel_download(self) -> None:
        try:
            await self._mission.cancel_mission_download()
        except Exception as exc:  # noqa: BLE001
            log.debug("cancel download: %s", exc)

    async def upload_fence(self, items: Sequence[FenceItem]) -> UploadReport:
        """MissionRaw's geofence transfer (mission_type FENCE), then its download compared
        item for item as a mission's is. An empty list clears the vehicle's fence."""
        from mavsdk.asyncio.plugins.mission_raw import MissionRawError

        self._require_vehicle()
        rows = _fence_rows(items)
        t0 = time.monotonic()
        since = time.time()
        timeout_s = 20.0 + 2.0 * len(rows)
        from mavsdk.asyncio.plugins.geofence import GeofenceAsync, GeofenceError

        async def upload() -> None:
            try:
                await asyncio.wait_for(self._mission.upload_geofence(
                    [_to_mavsdk_item(r, MAV_MISSION_TYPE_FENCE) for r in rows]), timeout_s)
            except MissionRawError as exc:
                await self._status_after(since)  # PX4 says why (STATUSTEXT) after its MISSION_ACK
                raise self._refusal("geofence upload", exc.result.name, since) from None

        try:
            if rows:
                await self._restarted("geofence upload", upload)
            else:  # MAVSDK uploads no empty list (NO_MISSION_AVAILABLE): clear it instead
                if self._geofence is None:
                    self._geofence = GeofenceAsync(self._system)
                await asyncio.wait_for(self._geofence.clear_geofence(), timeout_s)
            got = await self._download_fence(timeout_s)
        except (MissionRawError, GeofenceError) as exc:
            await self._status_after(since)  # PX4 says why (STATUSTEXT) after its MISSION_ACK
            raise self._refusal("geofence upload", exc.result.name, since) from None
        except TimeoutError:
            await asyncio.shield(self._cancel_upload())
            raise LinkError(f"geofence upload of {len(rows)} items did not finish within "
                            f"{timeout_s:g} s") from None
        mismatches = compare_items(rows, got)
        if mismatches:
            raise LinkError(f"geofence read-back differs from the upload: {'; '.join(mismatches[:3])}")
        return UploadReport(len(rows), True, [], time.monotonic() - t0)

    async def _download_fence(self, timeout_s: float) -> list[Any]:
        from mavsdk.asyncio.plugins.mission_raw import MissionRawError, MissionRawResult

        try:
            return list(await asyncio.wait_for(self._mission.download_geofence(), timeout_s))
        except MissionRawError as exc:
            if exc.result == MissionRawResult.NO_MISSION_AVAILABLE:
                return []  # MAVSDK's word for a vehicle holding no fence
            raise

    async def clear(self) -> None:
        await self._run("clear mission", self._mission.clear_mission)

    # -- parameters ------------------------------------------------------------------------

    async def read_parameters(self, names: Sequence[str]) -> dict[str, float]:
        """PARAM_REQUEST_READ per name through MAVSDK's Param plugin (float first, then int:
        MAVSDK answers WRONG_TYPE for the other one)."""
        from mavsdk.asyncio.plugins.param import ParamError, ParamResult

        self._require_vehicle()
        values: dict[str, float] = {}
        for name in names:
            getters = [self._param.get_param_float, self._param.get_param_int]
            attempts = PARAM_ATTEMPTS
            while getters:
                try:
                    # MAVSDK retries and times out by itself; this only bounds a stuck call
                    values[name] = float(await asyncio.wait_for(getters[0](name), PARAM_TIMEOUT_S))
                    break
                except ParamError as exc:
                    if exc.result in (ParamResult.WRONG_TYPE, ParamResult.TYPE_MISMATCH):
                        getters.pop(0)
                    elif exc.result == ParamResult.DOES_NOT_EXIST:
                        break
                    elif exc.result == ParamResult.TIMEOUT and attempts > 1:
                        attempts -= 1  # a busy PX4 answers PARAM_REQUEST_READ late: ask again
                    elif exc.result == ParamResult.TIMEOUT and self.watch.connected:
                        # the MAVLink parameter protocol answers nothing for a name the
                        # vehicle does not have (the built-in vehicle; with PX4 MAVSDK says
                        # DOES_NOT_EXIST at once)
                        log.info("parameter %s: no answer while the link is up: not on this vehicle", name)
                        break
                    else:
                        raise self._refusal(f"read parameter {name}", exc.result.name, time.time()) from None
                except TimeoutError:
                    raise LinkError(f"read parameter {name}: no answer within {PARAM_TIMEOUT_S:g} s") from None
        return values

    # -- commands --------------------------------------------------------------------------

    async def arm(self) -> None:
        await self._run("arm", self._action.arm)

    async def takeoff(self) -> None:
        await self._run("takeoff", self._action.takeoff)

    async def start(self) -> None:
        await self._run("start mission", self._mission.start_mission)

    async def hold(self) -> None:
        await self._run("hold", self._action.hold)

    async def resume(self) -> None:
        await self._run("resume mission", self._mission.start_mission)

    async def rtl(self) -> None:
        await self._run("return to launch", self._action.return_to_launch)

    async def land(self) -> None:
        await self._run("land", self._action.land)

    async def disarm(self) -> None:
        await self._run("disarm", self._action.disarm)

    async def _run(self, name: str, call: Callable[[], Any]) -> None:
        from mavsdk.asyncio.plugins.action import ActionError
        from mavsdk.asyncio.plugins.mission_raw import MissionRawError

        self._require_vehicle()
        since = time.time()
        try:
            await call()
        except (ActionError, MissionRawError) as exc:
            await self._status_after(since)  # the vehicle's STATUSTEXT often trails its ACK
            raise self._refusal(name, exc.result.name, since) from None

    async def _status_after(self, since: float) -> None:
        """Wait (at most STATUS_WAIT_S) for a warning STATUSTEXT sent since `since`: PX4
        under load sends its reason a few hundred milliseconds after the COMMAND_ACK."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + STATUS_WAIT_S
        def warned() -> bool:  # a warning or worse: the reason, not "[logger] ... .ulg"
            return any(st.severity <= _SEVERITY_WARNING and st.wall_s >= since - 0.2
                       for st in self.decoder.recent_status)

        while not warned() and loop.time() < deadline:
            await asyncio.sleep(0.05)

    def _refusal(self, name: str, result: str, since: float) -> LinkError:
        if result in ("TIMEOUT", "NO_SYSTEM", "CONNECTION_ERROR") and not self.watch.connected:
            return LinkError(f"{name}: no answer from the vehicle (link lost)")
        return CommandRefused(name, result, self.decoder.status_since(since - 0.2))

    def _require_vehicle(self) -> None:
        if self._closed or self._system is None:
            raise LinkError("not connected to a vehicle")

    # -- shutdown ----------------------------------------------------------------------------

    async def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self.watch.connected = False
        self._hub.close()
        if self._health_task is not None:
            self._health_task.cancel()
            await asyncio.gather(self._health_task, return_exceptions=True)
        if self._uploading and self._mission is not None:
            await self._cancel_upload()
        for plugin in (self._action, self._mission, self._param, self._geofence):
            if plugin is not None:
                plugin.destroy()
        if self._mavsdk is not None:
            await asyncio.to_thread(self._mavsdk.destroy)
        if self._tap_transport is not None:
            self._tap_transport.close()
        if self._proxy is not None:
            self._proxy.close()


def _udp_endpoint(url: str) -> tuple[str, str, int] | None:
    """(kind, host, port) for a UDP URL, None for serial/TCP. MAVSDK's `udp://` is udpin
    without a host and udpout with one."""
    scheme, _, rest = url.partition("://")
    if scheme not in ("udpin", "udpout", "udp"):
        return None
    host, _, port = rest.rpartition(":")
    if scheme == "udp":
        scheme = "udpin" if host in ("", "0.0.0.0") else "udpout"
    return scheme, host, int(port)


def _to_mavsdk_item(r: RawItem, mission_type: int = 0) -> Any:
    from mavsdk.asyncio.plugins.mission_raw import MissionItem

    return MissionItem(
        seq=r.seq, frame=r.frame, command=r.command, current=r.current,
        autocontinue=r.autocontinue, param1=r.param1, param2=r.param2, param3=r.param3,
        param4=r.param4, x=r.x, y=r.y, z=r.z, mission_type=mission_type,
    )  # fmt: skip


def _fence_rows(items: Sequence[FenceItem]) -> list[RawItem]:
    # param2-4 and z are zero, as QGroundControl sends a fence vertex
    return [RawItem(seq=i, frame=it.frame, command=it.command, current=0, autocontinue=0,
                    param1=float(it.vertex_count), param2=0.0, param3=0.0, param4=0.0,
                    x=it.x, y=it.y, z=0.0) for i, it in enumerate(items)]


def _one_line(exc: BaseException) -> str:
    return " ".join((str(exc) or type(exc).__name__).split())


def _autopilot_name(code: int | None) -> str:
    return {
        mavlink.MAV_AUTOPILOT_PX4: "px4",
        mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA: "ardupilot",
        mavlink.MAV_AUTOPILOT_GENERIC: "generic",
    }.get(code, f"autopilot {code}")


def _vehicle_type_name(code: int | None) -> str:
    return {
        mavlink.MAV_TYPE_QUADROTOR: "quadrotor",
        mavlink.MAV_TYPE_HEXAROTOR: "hexarotor",
        mavlink.MAV_TYPE_OCTOROTOR: "octorotor",
        mavlink.MAV_TYPE_FIXED_WING: "fixed wing",
    }.get(code, f"type {code}")
