"""UDP datagrams to and from every ground station, with injectable link faults.

Like PX4, the vehicle sends to fixed addresses (`udpout://HOST:PORT`, what a ground
station listening with `udpin://` receives) and answers any peer that has sent to it; it can
also listen itself (`udpin://HOST:PORT`, for a ground station using `udpout://`). Faults
(loss, duplication, reordering, latency, the link dropped for a while) are applied to each
datagram in both directions with their own seeded random stream, so a run is repeatable.
"""

from __future__ import annotations

import heapq
import random
import socket
import time
from dataclasses import dataclass

Address = tuple[str, int]


class LinkError(ValueError):
    """A --connect URL that cannot be used; the message says which and why."""


@dataclass(frozen=True)
class Endpoint:
    kind: str  # "udpout" or "udpin"
    host: str
    port: int

    @property
    def gcs_url(self) -> str:
        """The URL a ground station uses to reach this endpoint."""
        if self.kind == "udpout":
            return f"udpin://{self.host}:{self.port}"
        host = "127.0.0.1" if self.host == "0.0.0.0" else self.host  # where a local GCS sends
        return f"udpout://{host}:{self.port}"


def parse_url(url: str) -> Endpoint:
    scheme, sep, rest = url.partition("://")
    if not sep or scheme not in ("udpout", "udpin"):
        raise LinkError(f"--connect {url}: use udpout://HOST:PORT or udpin://HOST:PORT")
    host, sep, port_text = rest.rpartition(":")
    if not sep or not host:
        raise LinkError(f"--connect {url}: missing HOST:PORT")
    try:
        port = int(port_text)
    except ValueError:
        raise LinkError(f"--connect {url}: port '{port_text}' is not a number") from None
    if not 0 < port < 65536:
        raise LinkError(f"--connect {url}: port {port} out of range")
    try:
        socket.inet_aton(host)
    except OSError:
        try:
            host = socket.gethostbyname(host)
        except OSError:
            raise LinkError(f"--connect {url}: unknown host '{host}'") from None
    return Endpoint(scheme, host, port)


@dataclass(frozen=True)
class LinkFaults:
    loss: float = 0.0  # probability a datagram is lost (each direction)
    duplicate: float = 0.0  # probability it arrives twice
    reorder: float = 0.0  # probability it is held back behind the next one
    latency_s: float = 0.0  # one-way delay (wall clock)

    @property
    def any(self) -> bool:
        return self.loss > 0 or self.duplicate > 0 or self.reorder > 0 or self.latency_s > 0


class Link:
    def __init__(self, endpoints: list[Endpoint], faults: LinkFaults, seed: int) -> None:
        self.faults = faults
        self.rng = random.Random(seed * 104729 + 3)
        self.down = False
        self.out_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.out_sock.bind(("127.0.0.1" if all(e.host.startswith("127.") for e in endpoints) else "0.0.0.0", 0))
        self.out_sock.setblocking(False)
        self.sockets = [self.out_sock]
        self.fixed: list[tuple[socket.socket, Address]] = []
        for e in endpoints:
            if e.kind == "udpout":
                self.fixed.append((self.out_sock, (e.host, e.port)))
            else:
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                try:
                    s.bind((e.host, e.port))
                except OSError as exc:
                    raise LinkError(f"--connect udpin://{e.host}:{e.port}: cannot listen ({exc.strerror})") from exc
                s.setblocking(False)
                self.sockets.append(s)
        self.peers: dict[tuple[int, Address], socket.socket] = {}
        self._targets: list[tuple[socket.socket, Address]] | None = None
        self._delayed: list[tuple[float, int, str, socket.socket, Address, bytes]] = []
        self._held: tuple[str, socket.socket, Address, bytes] | None = None
        self._counter = 0
        self._inbox: list[tuple[socket.socket, Address, bytes]] = []
        self.sent = self.received = self.dropped = 0

    def close(self) -> None:
        for s in self.sockets:
            s.close()

    def targets(self) -> list[tuple[socket.socket, Address]]:
        if self._targets is None:  # made again only when a peer is new: every datagram asks
            seen = set()
            out = []
            for sock, addr in self.fixed + [(s, a) for (_, a), s in self.peers.items()]:
                key = (sock.fileno(), addr)
                if key not in seen:
                    seen.add(key)
                    out.append((sock, addr))
            self._targets = out
        return self._targets

    # -- sending -------------------------------------------------------------------------
    def broadcast(self, data: bytes) -> None:
        for sock, addr in self.targets():
            self._impaired("out", sock, addr, data)

    def _impaired(self, direction: str, sock: socket.socket, addr: Address, data: bytes) -> None:
        if self.down:
            self.dropped += 1
            return
        f = self.faults
        if not f.any:
            self._deliver(direction, sock, addr, data)
            return
        rng = self.rng
        if f.loss and rng.random() < f.loss:
            self.dropped += 1
            return
        copies = 2 if f.duplicate and rng.random() < f.duplicate else 1
        for _ in range(copies):
            if f.reorder and self._held is None and rng.random() < f.reorder:
                self._held = (direction, sock, addr, data)
                continue
            self._schedule(direction, sock, addr, data)
            if self._held is not None:
                held, self._held = self._held, None
                self._schedule(*held)

    def _schedule(self, direction: str, sock: socket.socket, addr: Address, data: bytes) -> None:
        if self.faults.latency_s <= 0:
            self._deliver(direction, sock, addr, data)
            return
        self._counter += 1
        heapq.heappush(self._delayed, (time.monotonic() + self.faults.latency_s, self._counter,
                                       direction, sock, addr, data))

    def _deliver(self, direction: str, sock: socket.socket, addr: Address, data: bytes) -> None:
        if direction == "out":
            try:
                sock.sendto(data, addr)
                self.sent += 1
            except OSError:
                self.dropped += 1  # nobody listening yet (ICMP refused) or buffer full
        else:
            self._inbox.append((sock, addr, data))

    # -- receiving -----------------------------------------------------------------------
    def receive(self) -> list[tuple[socket.socket, Address, bytes]]:
        """Every datagram that has arrived (after the faults), oldest first."""
        for sock in self.sockets:
            for _ in range(1000):
                try:
                    data, addr = sock.recvfrom(65535)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    continue  # ICMP port unreachable from an earlier send: not data
                self.received += 1
                self._impaired("in", sock, addr, data)
        self.flush_delayed()
        inbox, self._inbox = self._inbox, []
        return inbox

    def flush_delayed(self) -> None:
        now = time.monotonic()
        while self._delayed and self._delayed[0][0] <= now:
            _, _, direction, sock, addr, data = heapq.heappop(self._delayed)
            self._deliver(direction, sock, addr, data)

    def next_delayed_s(self) -> float | None:
        """Wall seconds until the next delayed datagram is due (None: nothing waiting)."""
        if not self._delayed:
            return None
        return max(0.0, self._delayed[0][0] - time.monotonic())

    def remember_peer(self, sock: socket.socket, addr: Address) -> None:
        key = (sock.fileno(), addr)
        if key not in self.peers:
            self.peers[key] = sock
            self._targets = None
