"""The ground station's own end of a UDP vehicle link, with MAVSDK behind it.

MAVSDK exposes no raw frames, and its forwarding keeps back the frames the vehicle
addresses to MAVSDK itself (COMMAND_ACK, the mission protocol), so a recording made from
forwarded traffic misses exactly the frames that explain a refusal. For UDP links we
therefore own the vehicle's socket (opened once, here) and relay datagrams unchanged to
and from MAVSDK on a private loopback port; every frame that passes is handed over raw,
with its arrival time, in both directions.

    udpin://HOST:PORT   we listen on HOST:PORT and answer whoever sent to us (like PX4's GCS)
    udpout://HOST:PORT  we send to HOST:PORT and accept its replies
"""

from __future__ import annotations

import asyncio
import logging
import socket
import time
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from gcs.link.builtin import free_udp_port
from gcs.link.decode import with_header

log = logging.getLogger(__name__)

# (wall_us, frame, from_vehicle)
FrameSink = Callable[[int, Any, bool], None]


RECEIVE_BUFFER_BYTES = 4 << 20  # what Linux allows by default (net.core.rmem_max)


def _grow_receive_buffer(transport: asyncio.DatagramTransport) -> None:
    """A bigger kernel buffer for the vehicle's socket: PX4 SITL at 5x sends over 1,000
    frames a second, and on a busy machine a pause of our event loop of a few tens of
    milliseconds overflowed the default 208 KiB (the kernel's drop count for the socket
    matched the lost frames). The kernel caps the request at rmem_max: best effort."""
    sock = transport.get_extra_info("socket")
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
    except OSError as exc:
        log.debug("cannot grow the receive buffer: %s", exc)


class _Side(asyncio.DatagramProtocol):
    def __init__(self, proxy: UdpProxy, outer: bool) -> None:
        self.proxy = proxy
        self.outer = outer

    def datagram_received(self, data: bytes, addr: Any) -> None:
        if self.outer:
            self.proxy._from_vehicle(data, addr)
        else:
            self.proxy._from_mavsdk(data, addr)

    def error_received(self, exc: Exception) -> None:
        self.proxy.errors.append(f"{type(exc).__name__}: {exc}")


class UdpProxy:
    """`await proxy.start(kind, host, port)`; then point MAVSDK at `proxy.mavsdk_url`."""

    def __init__(self, sink: FrameSink) -> None:
        self.sink = sink
        self.errors: list[str] = []
        self.bad_frames = 0
        self.sink_errors = 0  # frames whose handling raised (reported once, see _hand_over)
        self.datagrams_in = 0
        self._outer: asyncio.DatagramTransport | None = None
        self._inner: asyncio.DatagramTransport | None = None
        self._vehicle_addr: Any = None
        self._mavsdk_addr: tuple[str, int] | None = None
        self._parse_vehicle = mavlink.MAVLink(None)
        self._parse_vehicle.robust_parsing = True
        self._parse_ground = mavlink.MAVLink(None)
        self._parse_ground.robust_parsing = True
        self.mavsdk_url = ""

    async def start(self, kind: str, host: str, port: int) -> None:
        loop = asyncio.get_running_loop()
        if kind == "udpin":
            local: tuple[str, int] = (host or "0.0.0.0", port)
        else:
            local = ("127.0.0.1" if host.startswith("127.") else "0.0.0.0", 0)
            self._vehicle_addr = (socket.gethostbyname(host), port)
        self._outer, _ = await loop.create_datagram_endpoint(
            lambda: _Side(self, True), local_addr=local
        )
        _grow_receive_buffer(self._outer)
        self._inner, _ = await loop.create_datagram_endpoint(
            lambda: _Side(self, False), local_addr=("127.0.0.1", 0)
        )
        if kind == "udpin":  # the vehicle speaks first; we pass it on to MAVSDK listening
            mavsdk_port = free_udp_port()
            self._mavsdk_addr = ("127.0.0.1", mavsdk_port)
            self.mavsdk_url = f"udpin://127.0.0.1:{mavsdk_port}"
        else:  # the vehicle waits to be spoken to: MAVSDK speaks first, to us
            inner_port = self._inner.get_extra_info("sockname")[1]
            self.mavsdk_url = f"udpout://127.0.0.1:{inner_port}"

    def _frames(self, parser: Any, data: bytes) -> list:
        try:
            msgs = parser.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - MAVError, or struct errors from a malformed frame
            self.bad_frames += 1
            return []
        good = [with_header(m) for m in msgs if not isinstance(m, mavlink.MAVLink_bad_data)]
        self.bad_frames += len(msgs) - len(good)
        return good

    def _from_vehicle(self, data: bytes, addr: Any) -> None:
        self.datagrams_in += 1
        if self._vehicle_addr is None or addr != self._vehicle_addr:
            self._vehicle_addr = addr  # udpin: answer whoever talks to us (the latest)
        wall_us = time.time_ns() // 1000
        # Relay first: whatever happens to our copy, MAVSDK gets the datagram unchanged.
        if self._inner is not None and self._mavsdk_addr is not None:
            self._inner.sendto(data, self._mavsdk_addr)
        self._hand_over(wall_us, self._frames(self._parse_vehicle, data), True)

    def _from_mavsdk(self, data: bytes, addr: Any) -> None:
        self._mavsdk_addr = addr
        if self._vehicle_addr is None or self._outer is None:
            return  # nobody to send to yet (udpin before the vehicle spoke)
        wall_us = time.time_ns() // 1000
        self._outer.sendto(data, self._vehicle_addr)
        self._hand_over(wall_us, self._frames(self._parse_ground, data), False)

    def _hand_over(self, wall_us: int, msgs: list, from_vehicle: bool) -> None:
        """Each frame to the sink on its own: an exception there must not escape the
        datagram handler (asyncio would print a traceback per datagram) nor cost the
        datagram's other frames."""
        for msg in msgs:
            try:
                self.sink(wall_us, msg, from_vehicle)
            except Exception:  # noqa: BLE001 - counted and reported once, never per frame
                self.sink_errors += 1
                if self.sink_errors == 1:
                    log.exception("handling a %s frame failed (further failures are only counted)",
                                  msg.get_type())

    def close(self) -> None:
        for transport in (self._outer, self._inner):
            if transport is not None:
                transport.close()
