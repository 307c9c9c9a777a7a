"""The go / no-go in the terminal app, against the built-in vehicle (a real `python -m sitl`
over UDP through MAVSDK, as the app flies): a pack at 50 % SOC cannot fly the demo mission
with the reserve, so Start is refused before arming, with the reason as a notification and
the override offered in the next question; the override arms and flies, and the Fly
screen then shows the point of no return, once a second, with its warning."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.decision.live import FlightDecision
from gcs.link import events as ev
from gcs.live.driver import FlightDriver
from gcs.tui.app import EeppApp
from gcs.tui.screens.confirm import ConfirmScreen
from gcs.tui.session import Session
from gcs.tui.widgets.decision_fly import DecisionPanel
from gcs.tui.widgets.warnings_panel import WarningsPanel
from planner.maps import load_map
from tests.tui.helpers import (
    describe_flight,
    messages,
    open_fly_screen_on_a_ready_vehicle,
    wait_for,
)
from tests.vehicle import running_vehicle

pytestmark = pytest.mark.slow

SPEED = 5
WEAK_SOC = 0.5  # armable (PX4's BAT_LOW_THR is 15 %), NO-GO for the demo mission (4.5 Wh short)



def _override_asked(app) -> bool:
    """The override question is up and composed (a ConfirmScreen just pushed has no buttons
    yet: querying one then raised NoMatches in CI)."""
    return isinstance(app.screen, ConfirmScreen) and any(
        "Override" in str(b.label) for b in app.screen.query("#yes"))


async def test_a_no_go_start_is_refused_before_arming_and_the_override_flies(tmp_path: Path) -> None:
    lat, lon = load_map("demo").takeoff
    armed_seen: list[bool] = []

    def on_event(event: ev.TelemetryEvent) -> None:
        if isinstance(event, ev.Armed):
            armed_seen.append(event.armed)

    with running_vehicle(speed=SPEED, home=f"{lat},{lon},0", initial_soc=WEAK_SOC,
                         param="COM_DISARM_PRFLT=60") as vehicle:
        flight = FlightDriver(record_dir=tmp_path, on_event=on_event)
        session = Session(map_path="demo", auto_plan=True, connect_url=vehicle.url)
        app = EeppApp(session, flight=flight)
        async with app.run_test(size=(120, 40)) as pilot:
            await open_fly_screen_on_a_ready_vehicle(pilot, session, flight)
            await pilot.press("u")
            await wait_for(pilot, lambda: any("read-back" in m for m in messages(app))
                           or messages(app, "error"), what="the upload's outcome")
            assert isinstance(flight.decision, FlightDecision), messages(app)
            assert flight.decision.reserve_pct == session.reserve_pct == 20.0
            assert flight.decision.map_known  # the way home is re-planned around the obstacles
            # said once uploaded, on the pack as the vehicle reports it, before Start is pressed
            await wait_for(pilot, lambda: any("Start will refuse to arm" in m for m in messages(app, "warning")),
                           timeout_s=30, what="the NO-GO said after the upload")

            await pilot.press("s")
            await wait_for(pilot, lambda: isinstance(app.screen, ConfirmScreen), what="start's question")
            await pilot.press("y")
            await wait_for(pilot, lambda: _override_asked(app),
                           timeout_s=60, what="the refusal and the override question",
                           state=lambda: describe_flight(flight))
            refusals = [m for m in messages(app, "error") if m.startswith("Start refused")]
            assert len(refusals) == 1 and "NO-GO" in refusals[0] and "Wh short" in refusals[0], messages(app)
            assert flight.decision.decision is not None and not flight.decision.decision.go
            assert not any(armed_seen) and not flight.state.armed, "armed despite the NO-GO"
            assert flight.outcome == "refused to arm: NO-GO"
            panel = app.screen_stack[-2].query_one(DecisionPanel)  # the Fly screen under the question
            panel.show(flight)
            assert "NO-GO" in str(panel.query_one("#decision-rows").render())

            await pilot.press("y")  # the explicit override: arm and fly anyway
            await wait_for(pilot, lambda: flight.state.armed and flight.state.flew, timeout_s=60,
                           what="the override to arm and take off", state=lambda: describe_flight(flight))
            assert any("NO-GO overridden" in m for m in messages(app))
            # in flight: the point of no return, once a second, shown with its warning (a pack
            # this weak is past it soon after take-off)
            await wait_for(pilot, lambda: flight.pnr is not None and flight.pnr.crossed, timeout_s=90,
                           what="the point of no return crossed", state=lambda: describe_flight(flight))
            await pilot.pause(0.5)  # the 5 Hz redraw
            rows = str(app.screen.query_one(DecisionPanel).query_one("#decision-rows").render())
            assert "PAST" in rows and "usable" in rows and "home" in rows and "finish" in rows
            warnings = str(app.screen.query_one(WarningsPanel).render())
            assert "PAST the point of no return" in warnings
            assert any("PAST the point of no return" in m for m in messages(app, "error"))
        await flight.close()


async def test_auto_return_confirmed_in_the_app_flies_home_at_the_point_of_no_return(tmp_path: Path) -> None:
    from planner.geo import LocalFrame

    lat, lon = load_map("demo").takeoff
    with running_vehicle(speed=SPEED, home=f"{lat},{lon},0", initial_soc=0.62,
                         param="COM_DISARM_PRFLT=60") as vehicle:
        flight = FlightDriver(record_dir=tmp_path)
        session = Session(map_path="demo", auto_plan=True, connect_url=vehicle.url)
        app = EeppApp(session, flight=flight)
        async with app.run_test(size=(120, 40)) as pilot:
            await open_fly_screen_on_a_ready_vehicle(pilot, session, flight)
            await pilot.press("u")
            await wait_for(pilot, lambda: flight.decision is not None, what="the upload")
            await pilot.press("ctrl+g")  # the toggle asks first
            await wait_for(pilot, lambda: isinstance(app.screen, ConfirmScreen), what="auto-return's question")
            await pilot.press("y")
            await wait_for(pilot, lambda: flight.auto_return, what="auto-return on")
            await pilot.press("s")
            await wait_for(pilot, lambda: isinstance(app.screen, ConfirmScreen), what="start's question")
            await pilot.press("y")
            await wait_for(pilot, lambda: _override_asked(app),
                           timeout_s=60, what="the NO-GO's override question", state=lambda: describe_flight(flight))
            await pilot.press("y")
            await wait_for(pilot, lambda: flight.outcome.startswith("returned home at the point of no return"),
                           timeout_s=150, what="the return at the point of no return and the landing",
                           state=lambda: describe_flight(flight))
            assert any("returning home (auto-return)" in m for m in flight.messages)
            s = flight.state
            x, y = LocalFrame(lat, lon).to_local(s.lat_deg, s.lon_deg)
            assert (x * x + y * y) ** 0.5 < 10.0, "landed away from home"
        await flight.close()
