"""The analyse screen on real PX4 logs, driven with keys; bad files are notifications."""

from __future__ import annotations

from pathlib import Path

import pytest
from textual.widgets import Input

from gcs.tui.app import EeppApp
from gcs.tui.screens.analyse import AnalyseScreen
from gcs.tui.session import Session
from gcs.tui.widgets.comparison_table import ComparisonTable
from gcs.tui.widgets.map_canvas import MapCanvas
from gcs.tui.widgets.plots import TimePlot
from tests.tui.helpers import messages, wait_for


def _flights(app: EeppApp) -> dict:
    return getattr(app.screen, "_flights", {})


async def _open(pilot, app: EeppApp, key: str, path: Path) -> None:
    await pilot.press(key)
    await pilot.pause()
    app.screen.query_one("#path", Input).value = str(path)
    await pilot.press("enter")


async def test_open_one_log_then_a_second_and_compare(sample_ulog_dir: Path) -> None:
    app = EeppApp(Session(), live=False)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.press("f3")
        assert isinstance(app.screen, AnalyseScreen)
        await _open(pilot, app, "o", sample_ulog_dir / "sample_log_small.ulg")
        await wait_for(pilot, lambda: "a" in _flights(app), what="flight A")
        table = app.screen.query_one(ComparisonTable)
        assert table.row_count == 7
        labels = [str(c.label).strip() for c in table.columns.values()]
        assert labels[2:] == ["", ""]  # one flight: nothing to compare it with
        soc_plot = app.screen.query_one("#plot-soc", TimePlot)
        assert len(soc_plot._series) == 3  # SOC and its 3-sigma band
        track = app.screen.query_one("#analyse-track", MapCanvas)
        assert "flight a" in track.scene.routes
        await _open(pilot, app, "b", sample_ulog_dir / "sample_px4_events.ulg")
        await wait_for(pilot, lambda: "b" in _flights(app), what="flight B")
        cells = [str(c) for c in table.get_row_at(0)]
        a, b = _flights(app)["a"].analysis, _flights(app)["b"].analysis
        assert cells[1].strip() == f"{a.distance_m:,.1f}" and cells[2].strip() == f"{b.distance_m:,.1f}"
        expected = 100 * (a.distance_m - b.distance_m) / a.distance_m
        assert cells[3].strip() == f"{expected:,.1f}"
        await pilot.press("w")
        assert _flights(app)["a"].analysis is b


@pytest.mark.parametrize(("content", "expected"),
                         [(None, "no such file"), (b"hello, not a log\n" * 10, "not a flight log")])
async def test_unreadable_log_is_a_notification(tmp_path: Path, content: bytes | None,
                                                expected: str) -> None:
    path = tmp_path / "flight.tlog"
    if content is not None:
        path.write_bytes(content)
    app = EeppApp(Session(), live=False)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.press("f3")
        await _open(pilot, app, "o", path)
        await wait_for(pilot, lambda: messages(app, "error"), what="the error")
        assert expected in messages(app, "error")[-1]
        assert app.is_running and not _flights(app)


@pytest.fixture
def recordings(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The recorder's per-user folder (platformdirs: $XDG_DATA_HOME/eepp-gcs/flights) in tmp,
    never the user's real recordings."""
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))
    from gcs.tui import analyse_job

    folder = analyse_job.recordings_dir()
    assert folder == tmp_path / "data" / "eepp-gcs" / "flights"
    return folder


async def test_last_recording_without_any_says_so(recordings: Path) -> None:
    app = EeppApp(Session(), live=False)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.press("f3")
        await pilot.press("l")
        await wait_for(pilot, lambda: messages(app, "warning"), what="the warning")
        assert messages(app, "warning")[-1] == "no recording yet: fly first, or open a log (o)"
        assert not _flights(app)


async def test_last_recording_opens_the_newest_in_the_recordings_folder(recordings: Path) -> None:
    import os

    from tests.analysis.logfactory import Flight, write_tlog

    recordings.mkdir(parents=True)
    older = write_tlog(recordings / "older.tlog", Flight(duration_s=30.0), speed=10.0)
    newer = write_tlog(recordings / "newer.tlog", Flight(duration_s=40.0), speed=10.0)
    os.utime(older, (1_000_000, 1_000_000))
    app = EeppApp(Session(), live=False)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.press("f3")
        await pilot.press("l")
        await wait_for(pilot, lambda: "a" in _flights(app), what="the last recording")
        assert Path(_flights(app)["a"].path) == newer
