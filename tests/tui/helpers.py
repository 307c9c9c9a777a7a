"""Small helpers for driving the app in tests."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from textual.pilot import Pilot


async def wait_for(pilot: Pilot, condition: Callable[[], object], timeout_s: float = 30.0,
                   what: str = "condition", state: Callable[[], object] | None = None) -> None:
    """Let the app run until `condition()` is true; fail after `timeout_s`, saying
    `state()` (what things looked like) and what the app told the operator."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            seen = f"; state: {state()}" if state is not None else ""
            told = messages(pilot.app)[-5:] if hasattr(pilot.app, "message_log") else []
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}{seen}; "
                                 f"notifications: {told}")
        await pilot.pause(0.05)


async def click_shown(pilot: Pilot, selector: str, attempts: int = 3) -> None:
    """Click `selector` once it is laid out on the screen shown; a click that did not land
    on it (a screen still settling on a loaded machine: the ConfirmScreen's No once took no
    click in CI) is tried again, up to `attempts` times."""
    for _ in range(attempts):
        await wait_for(pilot, lambda: any(w.region.area for w in pilot.app.screen.query(selector)),
                       what=f"{selector} on the screen")
        await pilot.pause()
        if await pilot.click(selector):
            return
    raise AssertionError(f"no click landed on {selector} in {attempts} attempts")


def messages(app: object, severity: str | None = None) -> list[str]:
    """What the app told the operator (notifications), optionally of one severity."""
    return [text for sev, text in app.message_log if severity is None or sev == severity]


def describe_flight(flight: Any) -> str:
    """A FlightDriver's state in one line, for a wait that timed out."""
    s = flight.state
    return (f"phase {s.phase}, {s.mode}, armed={s.armed}, {s.landed}, outcome {flight.outcome!r}, "
            f"returning by {flight.returning_by!r}, driver said {flight.messages[-3:]}")


async def open_fly_screen_on_a_ready_vehicle(pilot: Pilot, session: Any, flight: Any) -> None:
    """As an operator starts: wait for the plan's go / no-go and the connection, open the Fly
    screen (F2), and wait until the vehicle reports a GPS fix and its battery."""
    await wait_for(pilot, lambda: session.go_decisions and flight.link is not None,
                   what="the plan, its go / no-go and the connection")
    await pilot.press("f2")
    await wait_for(pilot, lambda: (flight.state.gps_fix or 0) >= 3
                   and flight.state.estimate is not None, what="a ready vehicle")
