"""The Fly screen's Home (`t`): the priced way home the point of no return promised, as
auto-return and `eepp fly`'s Ctrl-C fly it (re-planned around the obstacles, uploaded in
flight and started), not the vehicle's RTL, which keeps its own key (`T`). Against the
built-in vehicle (a real `python -m sitl` over UDP, through MAVSDK), as the app flies."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.live.driver import PRICED_WAY_HOME, FlightDriver
from gcs.live.state import mode_is
from gcs.tui.app import EeppApp
from gcs.tui.keymap import FLY_COMMANDS
from gcs.tui.screens.confirm import ConfirmScreen
from gcs.tui.session import Session
from gcs.tui.widgets.decision_fly import DecisionPanel
from planner.geo import LocalFrame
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



def test_home_is_the_default_return_and_rtl_keeps_its_name() -> None:
    assert FLY_COMMANDS["fly.return"].action == "vehicle('home')"
    assert FLY_COMMANDS["fly.rtl"].action == "vehicle('rtl')"
    assert FLY_COMMANDS["fly.rtl"].description == "RTL"


async def test_home_flies_the_priced_way_home_and_says_so(tmp_path: Path) -> None:
    lat, lon = load_map("demo").takeoff
    with running_vehicle(speed=SPEED, home=f"{lat},{lon},0", param="COM_DISARM_PRFLT=60") as vehicle:
        flight = FlightDriver(record_dir=tmp_path)
        session = Session(map_path="demo", auto_plan=True, connect_url=vehicle.url)
        app = EeppApp(session, flight=flight)
        async with app.run_test(size=(120, 40)) as pilot:
            await open_fly_screen_on_a_ready_vehicle(pilot, session, flight)
            await pilot.press("t")  # on the ground: nothing to return from, said
            await wait_for(pilot, lambda: any("not in the air" in m for m in messages(app, "error")),
                           what="home refused on the ground")
            await pilot.press("u")
            await wait_for(pilot, lambda: flight.decision is not None, what="the upload")
            await pilot.press("s")
            await wait_for(pilot, lambda: isinstance(app.screen, ConfirmScreen), what="start's question")
            await pilot.press("y")
            await wait_for(pilot, lambda: flight.pnr is not None and (flight.state.alt_rel_m or 0) > 20,
                           timeout_s=90, what="the vehicle in the air, the PNR updated",
                           state=lambda: describe_flight(flight))
            await pilot.press("t")
            await wait_for(pilot, lambda: flight.returning_by is not None and mode_is(flight.state.mode, "MISSION"),
                           timeout_s=60, what="the way home started", state=lambda: describe_flight(flight))
            assert flight.returning_by == PRICED_WAY_HOME, describe_flight(flight)
            assert flight.mission.name.endswith("-return")  # the re-planned way home, uploaded
            assert any(m.startswith("flying home ") for m in flight.messages), flight.messages
            await wait_for(pilot, lambda: any(f"flying {PRICED_WAY_HOME}" in m for m in messages(app)),
                           what="the notification of which return flies")
            await pilot.pause(0.5)  # the 5 Hz redraw
            rows = str(app.screen.query_one(DecisionPanel).query_one("#decision-rows").render())
            assert f"flying {PRICED_WAY_HOME}" in rows
            assert flight.needs_instruction() is None  # quitting now: it flies home already
            await wait_for(pilot, lambda: flight.outcome == "returned home on the operator's command",
                           timeout_s=150, what="the landing at home", state=lambda: describe_flight(flight))
            s = flight.state
            x, y = LocalFrame(lat, lon).to_local(s.lat_deg, s.lon_deg)
            assert (x * x + y * y) ** 0.5 < 10.0, "landed away from home"
            assert "RTL" not in " ".join(flight.messages), flight.messages
        await flight.close()
