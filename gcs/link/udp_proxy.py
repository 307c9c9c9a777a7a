"""The ground station's own end of a UDP vehicle link, with MAVSDK behind it.

MAVSDK exposes no raw frames, and its forwarding keeps back the frames the vehicle
addresses to MAVSDK itself (COMMAND_ACK, the mission protocol), so a recording made from
forwarded traffic misses exactly the frames that explain a refusal. For UDP links we
therefore own the vehicle's socket (opened once, here) and relay datagrams unchanged to
and from MAVSDK on a private loopback port; every frame that passes is handed over raw,
with its arrival time, in both directions.

    udpin://HOST:PORT   we listen on HOST:PORT and answer whoever sent to us (like PX4's GCS)
    udpout://HOST:PORT  we send to HOST:PORT and accept its replies

The relay runs in a thread of its own, not on the asyncio loop: a PX4 re-requests a mission
item after 250 ms of its own clock (50 ms of wall time in SITL at 5x), and a loop busy
drawing the Textual app, decoding 1,000 frames a second on a loaded machine, answered later
than that, so MAVSDK counted the repeats as retries and gave the upload up (TIMEOUT). The
thread passes every datagram on at once; parsing, recording and decoding happen on the loop,
in arrival order, from a queue it drains.
"""

from __future__ import annotations

import asyncio
import logging
import selectors
import socket
import threading
import time
from collections import deque
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink

from gcs.link.builtin import free_udp_port
from gcs.link.decode import with_header

log = logging.getLogger(__name__)

# (wall_us, frame, from_vehicle)
FrameSink = Callable[[int, mavlink.MAVLink_message, bool], None]

RECEIVE_BUFFER_BYTES = 4 << 20  # what Linux allows by default (net.core.rmem_max)
_POLL_S = 0.1  # how often the relay thread looks whether it should stop
_DRAIN_BATCH = 200  # datagrams handled per turn of the loop


def _grow_receive_buffer(sock: socket.socket) -> None:
    """A bigger kernel buffer for the vehicle's socket: PX4 SITL at 5x sends over 1,000
    frames a second, and on a busy machine the default 208 KiB overflowed (the kernel's
    drop count for the socket matched the lost frames). The kernel caps the request at
    rmem_max: best effort."""
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
    except OSError as exc:
        log.debug("cannot grow the receive buffer: %s", exc)


class UdpProxy:
    """`await proxy.start(kind, host, port)`; then point MAVSDK at `proxy.mavsdk_url`."""

    def __init__(self, sink: FrameSink) -> None:
        self.sink = sink
        self.errors: list[str] = []
        self.bad_frames = 0
        self.sink_errors = 0  # frames whose handling raised (reported once, see _hand_over)
        self.datagrams_in = 0
        self._outer: socket.socket | None = None
        self._inner: socket.socket | None = None
        self._vehicle_addr: tuple[str, int] | None = None
        self._mavsdk_addr: tuple[str, int] | None = None
        self._parse_vehicle = mavlink.MAVLink(None)
        self._parse_vehicle.robust_parsing = True
        self._parse_ground = mavlink.MAVLink(None)
        self._parse_ground.robust_parsing = True
        self._pending: deque[tuple[int, bytes, bool]] = deque()  # relay thread -> loop
        self._lock = threading.Lock()
        self._drain_scheduled = False
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.mavsdk_url = ""

    async def start(self, kind: str, host: str, port: int) -> None:
        self._loop = asyncio.get_running_loop()
        if kind == "udpin":
            local: tuple[str, int] = (host or "0.0.0.0", port)
        else:
            local = ("127.0.0.1" if host.startswith("127.") else "0.0.0.0", 0)
            self._vehicle_addr = (socket.gethostbyname(host), port)
        outer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        inner = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            outer.bind(local)
            inner.bind(("127.0.0.1", 0))
        except OSError:
            outer.close()
            inner.close()
            raise
        _grow_receive_buffer(outer)
        self._outer, self._inner = outer, inner
        if kind == "udpin":  # the vehicle speaks first; we pass it on to MAVSDK listening
            mavsdk_port = free_udp_port()
            self._mavsdk_addr = ("127.0.0.1", mavsdk_port)
            self.mavsdk_url = f"udpin://127.0.0.1:{mavsdk_port}"
        else:  # the vehicle waits to be spoken to: MAVSDK speaks first, to us
            self.mavsdk_url = f"udpout://127.0.0.1:{inner.getsockname()[1]}"
        self._thread = threading.Thread(target=self._relay, name="eepp-udp-relay", daemon=True)
        self._thread.start()

    # -- the relay thread --------------------------------------------------------------------

    def _relay(self) -> None:
        outer, inner = self._outer, self._inner
        assert outer is not None and inner is not None
        with selectors.DefaultSelector() as sel:
            sel.register(outer, selectors.EVENT_READ, True)
            sel.register(inner, selectors.EVENT_READ, False)
            while not self._stop.is_set():
                for key, _ in sel.select(_POLL_S):
                    from_vehicle: bool = key.data
                    # from the vehicle on the outer socket, on to MAVSDK by the inner; and back
                    here, onward = (outer, inner) if from_vehicle else (inner, outer)
                    try:
                        data, addr = here.recvfrom(65535)
                    except OSError as exc:
                        self._error(exc)
                        continue
                    self._pass_on(data, addr, from_vehicle, onward)

    def _pass_on(self, data: bytes, addr: tuple[str, int], from_vehicle: bool, onward: socket.socket) -> None:
        """Relay at once (by the `onward` socket); queue a copy for the loop."""
        wall_us = time.time_ns() // 1000
        try:
            if from_vehicle:
                self.datagrams_in += 1
                if self._vehicle_addr is None or addr != self._vehicle_addr:
                    self._vehicle_addr = addr  # udpin: answer whoever talks to us (the latest)
                if self._mavsdk_addr is not None:
                    onward.sendto(data, self._mavsdk_addr)
            else:
                self._mavsdk_addr = addr
                if self._vehicle_addr is None:
                    return  # nobody to send to yet (udpin before the vehicle spoke)
                onward.sendto(data, self._vehicle_addr)
        except OSError as exc:
            self._error(exc)
        with self._lock:
            self._pending.append((wall_us, data, from_vehicle))
            if self._drain_scheduled or self._loop is None:
                return
            self._drain_scheduled = True
        try:
            self._loop.call_soon_threadsafe(self._drain)
        except RuntimeError:  # the loop is closed: nobody left to hand frames to
            pass

    def _error(self, exc: OSError) -> None:
        if len(self.errors) < 100:
            self.errors.append(f"{type(exc).__name__}: {exc}")

    # -- on the asyncio loop ---------------------------------------------------------------

    def _drain(self) -> None:
        for _ in range(_DRAIN_BATCH):
            with self._lock:
                if not self._pending:
                    self._drain_scheduled = False
                    return
                wall_us, data, from_vehicle = self._pending.popleft()
            parser = self._parse_vehicle if from_vehicle else self._parse_ground
            self._hand_over(wall_us, self._frames(parser, data), from_vehicle)
        assert self._loop is not None
        self._loop.call_soon(self._drain)  # a backlog: let the rest of the loop (the app) run too

    def _frames(self, parser: mavlink.MAVLink, data: bytes) -> list[mavlink.MAVLink_message]:
        try:
            msgs = parser.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - MAVError, or struct errors from a malformed frame
            self.bad_frames += 1
            return []
        good = [with_header(m) for m in msgs if not isinstance(m, mavlink.MAVLink_bad_data)]
        self.bad_frames += len(msgs) - len(good)
        return good

    def _hand_over(self, wall_us: int, msgs: list[mavlink.MAVLink_message], from_vehicle: bool) -> None:
        """Each frame to the sink on its own: an exception there must not escape (asyncio
        would print a traceback per datagram) nor cost the datagram's other frames."""
        for msg in msgs:
            try:
                self.sink(wall_us, msg, from_vehicle)
            except Exception:  # noqa: BLE001 - counted and reported once, never per frame
                self.sink_errors += 1
                if self.sink_errors == 1:
                    log.exception("handling a %s frame failed (further failures are only counted)",
                                  msg.get_type())

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5 * _POLL_S + 1.0)
        for sock in (self._outer, self._inner):
            if sock is not None:
                sock.close()
        self._pending.clear()
