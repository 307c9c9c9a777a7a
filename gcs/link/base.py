"""The one interface the app, the CLI and the tests use to talk to a vehicle (or a log).

Implementations: `gcs.link.mavsdk_link.MavsdkLink` (a live vehicle over MAVLink through
MAVSDK 4.x) and `gcs.link.replay.ReplayLink` (a recorded .tlog played at any speed).
Screens never call MAVSDK: they hold a `VehicleLink`.
"""

from __future__ import annotations

import re
from abc import ABC, abstractmethod
from collections.abc import AsyncIterator, Callable, Sequence
from dataclasses import dataclass, field

from gcs.errors import UserError
from gcs.link.events import TelemetryEvent
from planner.fence import FenceItem
from planner.mission import Mission


class LinkError(UserError):
    """The link cannot do what was asked: unreachable vehicle, bad URL, lost link, ..."""


class CommandRefused(LinkError):
    """The vehicle answered a command with something other than ACCEPTED.

    `result` is the MAV_RESULT / MAVSDK result name, `status_text` what the vehicle said
    around that moment (STATUSTEXT), so the operator sees the vehicle's own reason.
    """

    def __init__(self, command: str, result: str, status_text: str | None = None) -> None:
        reason = f": {status_text}" if status_text else ""
        super().__init__(f"vehicle refused {command} ({result}){reason}")
        self.command = command
        self.result = result
        self.status_text = status_text


_URL = re.compile(r"^(udpin|udpout|udp|tcpin|tcpout|tcp)://([^:/]*):(\d{1,5})$|^serial://.+$")


def check_url(url: str) -> str:
    """The connection URL as MAVSDK takes it, or LinkError saying what is wrong with it
    (checked before any socket or recording is opened)."""
    m = _URL.match(url)
    if not m:
        raise LinkError(
            f"connection URL {url!r} is not valid: use udpin://HOST:PORT (listen), "
            "udpout://HOST:PORT, tcpout://HOST:PORT or serial:///dev/DEVICE:BAUD"
        )
    if m.group(3) is not None and not 1 <= int(m.group(3)) <= 65535:
        raise LinkError(f"connection URL {url!r}: port {int(m.group(3))} is out of range (1-65535)")
    if url.startswith("udpin://:"):
        url = "udpin://0.0.0.0:" + url.rsplit(":", 1)[1]  # MAVSDK rejects an empty host
    return url


@dataclass(frozen=True)
class VehicleInfo:
    """What we learnt about the vehicle on connecting."""

    url: str
    system_id: int
    autopilot: str  # "px4", "ardupilot", "generic", ...
    vehicle_type: str


@dataclass(frozen=True)
class UploadReport:
    """Outcome of `upload`: how many items went up, and whether the read-back matched."""

    items: int
    verified: bool
    mismatches: list[str] = field(default_factory=list)  # a first read-back's, sent again
    time_s: float = 0.0


ProgressCallback = Callable[[float], object]  # called with 0..1; what it returns is ignored


class VehicleLink(ABC):
    """A connection to one vehicle. All methods are coroutines except `events`.

    Commands raise `CommandRefused` (with the vehicle's reason) or `LinkError`; they never
    return a silent failure.
    """

    @abstractmethod
    async def connect(self, url: str, timeout_s: float = 10.0) -> VehicleInfo:
        """Connect to `url` and wait (at most `timeout_s`) for the vehicle's heartbeat."""

    @abstractmethod
    async def upload(self, mission: Mission, progress: ProgressCallback | None = None) -> UploadReport:
        """Upload the mission item for item, then read it back and compare."""

    @abstractmethod
    async def upload_fence(self, items: Sequence[FenceItem]) -> UploadReport:
        """Replace the vehicle's geofence with `items` (`planner.fence.Fence.items`; empty:
        no fence), then read it back and compare. A vehicle that refuses it raises
        `CommandRefused` with its reason."""

    @abstractmethod
    async def clear(self) -> None: ...

    @abstractmethod
    async def arm(self) -> None: ...

    @abstractmethod
    async def takeoff(self) -> None: ...

    @abstractmethod
    async def start(self) -> None:
        """Start (or restart from the current item) the uploaded mission."""

    @abstractmethod
    async def hold(self) -> None:
        """Hold position (PX4 AUTO.LOITER); `resume` continues the mission."""

    @abstractmethod
    async def resume(self) -> None: ...

    @abstractmethod
    async def rtl(self) -> None: ...

    @abstractmethod
    async def land(self) -> None: ...

    @abstractmethod
    async def disarm(self) -> None: ...

    @abstractmethod
    async def read_parameters(self, names: Sequence[str]) -> dict[str, float]:
        """The vehicle's values of the named parameters (e.g. PX4's MPC_XY_CRUISE), ints as
        floats. A name the vehicle does not have is left out of the result (firmware versions
        differ: the caller says which defaults it used instead); any other failure raises."""

    @abstractmethod
    def events(self) -> AsyncIterator[TelemetryEvent]:
        """A new subscription to every telemetry event from now on, in arrival order.

        Each call gives an independent stream (the app and the recorder can both listen);
        it ends when the link is closed. Leave it with `await stream.aclose()`.
        """

    @abstractmethod
    async def close(self) -> None:
        """Stop everything the link started; safe to call twice."""

    @property
    @abstractmethod
    def connected(self) -> bool:
        """True while frames are arriving from the vehicle."""

    async def __aenter__(self) -> VehicleLink:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()
