"""The Textual app's Fly screen against a real PX4 SITL, driven only as an operator does: keys
(F2, u, s + y) and what the app shows (notifications, the battery panel). The demo map is
planned by the app itself; the SPP route is chosen (s), uploaded, flown to the landing and
disarm. (The EEPP route flies on PX4 in tests/px4/test_fly.py, through `eepp fly`.)"""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.live.driver import FlightDriver
from gcs.tui.app import EeppApp
from gcs.tui.screens.confirm import ConfirmScreen
from gcs.tui.session import Session
from gcs.tui.widgets.battery_panel import BatteryPanel
from tests.px4_sitl import Px4Sitl
from tests.tui.helpers import messages, wait_for

pytestmark = [pytest.mark.px4, pytest.mark.slow]

FLIGHT_TIMEOUT_S = 600.0  # the demo mission at 2x takes one to two minutes


def _said(app: EeppApp, fragment: str) -> bool:
    return any(fragment in m for m in messages(app))


async def test_fly_screen_uploads_starts_shows_and_lands_on_px4(px4: Px4Sitl, tmp_path: Path) -> None:
    session = Session(map_path="demo", auto_plan=True, connect_url=px4.url)
    app = EeppApp(session, flight=FlightDriver(record_dir=tmp_path))
    async with app.run_test(size=(120, 40)) as pilot:
        await wait_for(pilot, lambda: session.plan is not None and _said(app, "connected to"),
                       timeout_s=120, what="the plan and the connection to PX4")
        await pilot.press("s")  # the shortest route, as an operator picks it on the Plan screen
        await wait_for(pilot, lambda: session.chosen_route == "spp", what="SPP chosen")
        await pilot.press("f2")
        panel = app.screen.query_one(BatteryPanel)
        await wait_for(pilot, lambda: panel.shown_soc is not None, timeout_s=60,
                       what="PX4's battery on the panel")
        # as an operator waits for "ready" on the vehicle panel: a mission sent while PX4 is
        # still settling after boot ("Preflight Fail: heading estimate not stable") was seen
        # judged invalid by PX4, which then refuses Mission mode (tests/px4/test_fence.py)
        await wait_for(pilot, lambda: app.flight.state.armable is True, timeout_s=60,
                       what="PX4's pre-arm checks to pass")
        await pilot.press("u")
        await wait_for(pilot, lambda: _said(app, "read-back") or messages(app, "error"),
                       timeout_s=120, what="the upload's outcome")
        said = "\n".join(messages(app))  # whole: pytest shortens a list's repr
        assert _said(app, "read-back verified"), said
        assert _said(app, "geofence uploaded and verified"), said  # the map's, first
        await pilot.press("s")
        await wait_for(pilot, lambda: isinstance(app.screen, ConfirmScreen), what="start's question")
        await pilot.press("y")
        updates, socs = panel.updates, [panel.shown_soc]

        def landed() -> bool:
            if panel.shown_soc is not None and panel.shown_soc != socs[-1]:
                socs.append(panel.shown_soc)
            # the app's own end-of-flight notification, "Flight: flight <outcome>" (not any
            # "flight ": PX4's "Preflight Fail: ..." ended this wait at once, mid-flight)
            return any(m.startswith("Flight: flight ") for m in messages(app)) or bool(messages(app, "error"))

        await wait_for(pilot, landed, timeout_s=FLIGHT_TIMEOUT_S, what="the flight to end")
        if messages(app, "error") or not _said(app, "flight completed"):
            pytest.fail("the flight did not complete; the app said:\n" + "\n".join(messages(app)))
        assert panel.updates - updates > 10  # the live panel kept redrawing in flight
        assert len(socs) > 3 and socs[-1] < socs[1]  # and PX4's draining pack showed
        assert list(tmp_path.glob("*.tlog"))  # recorded
