"""The fly screen's bad inputs: a vehicle that does not answer, a URL MAVSDK refuses, and
actions without a connection. Each is a notification and the app keeps running."""

from __future__ import annotations

from gcs.live.driver import FlightDriver
from gcs.tui.app import EeppApp
from gcs.tui.screens.confirm import ConfirmScreen
from gcs.tui.screens.fly import FlyScreen
from gcs.tui.session import Session
from tests.conftest import free_udp_port
from tests.tui.helpers import messages, wait_for


async def test_unreachable_vehicle_is_a_notification() -> None:
    url = f"udpin://127.0.0.1:{free_udp_port()}"  # nobody sends there
    app = EeppApp(Session(), live=False, flight=FlightDriver(record=False, connect_timeout_s=2.0))
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.press("f2")
        screen = app.screen
        screen.query_one("#url").value = url
        await pilot.press("c")
        await wait_for(pilot, lambda: messages(app, "error"), timeout_s=30, what="the error")
        assert "Connection" in messages(app, "error")[-1]
        assert app.flight.state.link_state == "not connected"
        assert app.is_running and isinstance(app.screen, FlyScreen)


async def test_malformed_url_is_a_notification() -> None:
    app = EeppApp(Session(), live=False, flight=FlightDriver(record=False, connect_timeout_s=2.0))
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.press("f2")
        app.screen.query_one("#url").value = "carrier-pigeon://loft"
        await pilot.press("c")
        await wait_for(pilot, lambda: messages(app, "error"), timeout_s=30, what="the error")
        (error,) = messages(app, "error")
        # the link's own line: which URL, and what a valid one looks like
        assert error.startswith("Connection: connection URL 'carrier-pigeon://loft' is not valid")
        assert "udpin://HOST:PORT" in error
        assert app.flight.state.link_state == "not connected"
        assert app.is_running


async def test_actions_without_a_vehicle_say_so() -> None:
    app = EeppApp(Session(), live=False, flight=FlightDriver(record=False))
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.press("f2")
        await pilot.press("u")  # nothing planned
        await wait_for(pilot, lambda: messages(app, "warning"), what="the upload warning")
        assert "plan a route first" in messages(app, "warning")[-1]
        await pilot.press("a")  # arming asks first
        await wait_for(pilot, lambda: isinstance(app.screen, ConfirmScreen), what="the question")
        await pilot.press("n")
        await pilot.pause()
        assert isinstance(app.screen, FlyScreen) and not messages(app, "error")
        await pilot.press("a")
        await wait_for(pilot, lambda: isinstance(app.screen, ConfirmScreen), what="the question")
        await pilot.press("y")
        await wait_for(pilot, lambda: messages(app, "error"), what="the refusal")
        assert "not connected" in messages(app, "error")[-1]
        await pilot.press("h")  # hold needs no confirmation
        await wait_for(pilot, lambda: len(messages(app, "error")) == 2, what="the refusal")
