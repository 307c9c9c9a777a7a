"""The app's Logbook screen (F4) on a real logbook: flights, packs, trend, open in Analyse."""

from __future__ import annotations

from textual.widgets import DataTable

from gcs.logbook import Logbook, import_logs
from gcs.tui.app import EeppApp
from gcs.tui.screens.analyse import AnalyseScreen
from gcs.tui.screens.logbook import LogbookScreen
from gcs.tui.session import Session
from gcs.tui.widgets.plots import TimePlot
from tests.tui.helpers import wait_for


async def test_logbook_screen_lists_flights_packs_and_opens_analyse(tmp_path, few_logs):
    db = tmp_path / "lb.sqlite"
    with Logbook.open(db) as book:
        import_logs(book, few_logs[:4], pack="blue", jobs=1)
        import_logs(book, few_logs[4:], vehicle="other", jobs=1)  # no pack name
    session = Session()
    session.logbook_path = db
    app = EeppApp(session, live=False)
    async with app.run_test(size=(160, 45)) as pilot:
        await pilot.press("f4")
        assert isinstance(app.screen, LogbookScreen)
        flights = app.screen.query_one("#lb-flights", DataTable)
        await wait_for(pilot, lambda: flights.row_count == len(few_logs), what="flights")
        packs = app.screen.query_one("#lb-packs", DataTable)
        assert packs.row_count == 1 and str(packs.get_row_at(0)[0]) == "blue"
        assert app.screen.query_one("#lb-capacity", TimePlot).border_subtitle == "pack blue"
        # filter by vehicle: only the unnamed pack's flights
        app.screen.query_one("#lb-vehicle").value = "other"
        app.screen.query_one("#lb-vehicle").focus()
        await pilot.press("enter")
        await wait_for(pilot, lambda: flights.row_count == len(few_logs) - 4, what="filtered")
        flights.focus()
        await pilot.press("a")
        await wait_for(pilot, lambda: isinstance(app.screen, AnalyseScreen), what="analyse")
        await wait_for(pilot, lambda: "a" in getattr(app.screen, "_flights", {}), what="flight A")
        assert app.screen._flights["a"].path.name in {p.name for p in few_logs[4:]}


async def test_logbook_screen_bad_logbook_is_a_notification(tmp_path):
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"no database here" * 64)
    session = Session()
    session.logbook_path = junk
    app = EeppApp(session, live=False)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.press("f4")
        await wait_for(pilot, lambda: any("not a logbook" in t for _, t in app.message_log),
                       what="the error notification")
