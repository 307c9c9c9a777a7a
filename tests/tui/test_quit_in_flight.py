"""Quitting the app with the vehicle in the air: the operator is asked first, and a "yes"
tells the vehicle to return to launch (through the flight driver) before the link closes.
Against the built-in vehicle (a real `python -m sitl` over UDP, through MAVSDK)."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.live.driver import FlightDriver
from gcs.live.state import mode_is
from gcs.tui.app import EeppApp
from gcs.tui.screens.confirm import ConfirmScreen
from gcs.tui.session import Session
from tests.gcs.helpers import HOME, short_mission
from tests.tui.helpers import wait_for
from tests.vehicle import running_vehicle

pytestmark = pytest.mark.slow

SPEED = 6


async def test_quit_in_the_air_asks_then_commands_return_to_launch(tmp_path: Path) -> None:
    with running_vehicle(speed=SPEED, home=",".join(map(str, HOME)),
                         param="COM_DISARM_PRFLT=60") as vehicle:
        flight = FlightDriver(record_dir=tmp_path, logbook=tmp_path / "book.sqlite")
        app = EeppApp(Session(connect_url=vehicle.url), flight=flight)
        async with app.run_test(size=(120, 40)) as pilot:
            await wait_for(pilot, lambda: flight.link is not None, what="the connection")
            await pilot.press("ctrl+q")  # connected, on the ground, disarmed: just quits
            assert app.return_value is None or app.return_value == 0
        assert app.return_value == 0  # nothing to tell the vehicle, no question

        flight = FlightDriver(record_dir=tmp_path, logbook=tmp_path / "book.sqlite")
        app = EeppApp(Session(connect_url=vehicle.url), flight=flight)
        async with app.run_test(size=(120, 40)) as pilot:
            await wait_for(pilot, lambda: flight.link is not None, what="the connection")
            await flight.upload(short_mission([(0, 300), (300, 300)], alt_m=15.0))
            app.fly_mission()
            await wait_for(pilot, lambda: flight.state.landed == "in_air" and flight.state.armed,
                           timeout_s=60, what="the vehicle in the air",
                           state=lambda: (flight.state.mode, flight.state.landed))
            await pilot.press("ctrl+q")
            await wait_for(pilot, lambda: isinstance(app.screen, ConfirmScreen), what="the question")
            await pilot.press("n")  # no: the app stays, the mission goes on
            await wait_for(pilot, lambda: not isinstance(app.screen, ConfirmScreen), what="no")
            assert app.return_value is None and mode_is(flight.state.mode, "MISSION")
            await pilot.press("ctrl+q")
            await wait_for(pilot, lambda: isinstance(app.screen, ConfirmScreen), what="again")
            await pilot.press("y")
            await wait_for(pilot, lambda: app.return_value == 0, timeout_s=30, what="the exit",
                           state=lambda: (flight.state.mode, flight.messages[-3:]))
        assert mode_is(flight.state.mode, "RTL"), flight.messages
        assert flight.outcome == "operator left: returning to launch"
        assert "return refused" not in " ".join(flight.messages)
        assert flight.link is None  # and then the link was closed
