"""Plumbing shared by the links: event fan-out to subscribers, and link-loss bookkeeping."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator

from gcs.link import events as ev
from gcs.link.decode import TelemetryDecoder

LINK_LOSS_S = 2.0  # no frame for this long = link lost (so it is shown within 3 s)
HEALTH_PERIOD_S = 0.5

# Events that describe a state rather than a sample: the latest goes to a new subscriber.
_STATE_EVENTS = (ev.FlightMode, ev.Armed, ev.LandedState, ev.Home, ev.MissionProgress)


class EventHub:
    """Every subscriber gets every event from the moment it subscribes, in order."""

    def __init__(self) -> None:
        self._queues: set[asyncio.Queue[ev.TelemetryEvent | None]] = set()  # None: the end
        self._state: dict[type, ev.TelemetryEvent] = {}
        self.closed = False
        self.subscribed = asyncio.Event()

    def publish(self, event: ev.TelemetryEvent) -> None:
        if isinstance(event, _STATE_EVENTS):
            self._state[type(event)] = event
        for queue in self._queues:
            queue.put_nowait(event)

    async def subscribe(self) -> AsyncIterator[ev.TelemetryEvent]:
        queue: asyncio.Queue[ev.TelemetryEvent | None] = asyncio.Queue()
        for latest in self._state.values():
            queue.put_nowait(latest)
        if self.closed:
            queue.put_nowait(None)
        self._queues.add(queue)
        self.subscribed.set()
        try:
            while True:
                event = await queue.get()
                if event is None:
                    return
                yield event
        finally:
            self._queues.discard(queue)

    def backlog(self) -> int:
        """Events waiting for the slowest subscriber (growing = it is falling behind)."""
        return max((q.qsize() for q in self._queues), default=0)

    def close(self) -> None:
        """End every stream (after the events already queued)."""
        self.closed = True
        for queue in self._queues:
            queue.put_nowait(None)


class LinkWatch:
    """Decides "link lost" / "link back" from frame arrival times, and keeps the gaps."""

    def __init__(self, decoder: TelemetryDecoder) -> None:
        self.decoder = decoder
        self.connected = False
        self.gaps: list[tuple[float, float | None]] = []  # (last frame before, first after)

    def frame_arrived(self, wall_s: float) -> ev.LinkHealth | None:
        """Call for each vehicle frame; a LinkHealth when this frame ends a loss."""
        if self.connected:
            return None
        self.connected = True
        if self.gaps and self.gaps[-1][1] is None:
            self.gaps[-1] = (self.gaps[-1][0], wall_s)
        return self.decoder.health(wall_s, True)

    def tick(self, now_s: float) -> ev.LinkHealth:
        """Call periodically; the health to publish (connected flips after LINK_LOSS_S)."""
        last = self.decoder.last_frame_wall_s
        if self.connected and (last is None or now_s - last > LINK_LOSS_S):
            self.connected = False
            self.gaps.append((last if last is not None else now_s, None))
        return self.decoder.health(now_s, self.connected)
