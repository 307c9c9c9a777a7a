"""The analysis of a recorded flight shows where the point of no return was: a mission flown
on the built-in vehicle (MAVLink over UDP through MAVSDK, the flight driver, recorded as a
.tlog with its sidecar) with a pack too weak for it, then `eepp analyze` (text, --json, the
Markdown report) and the Analyse screen on that recording."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import pytest
from textual.widgets import Input, Static

from gcs.analysis.no_return import pnr_line, pnr_summary
from gcs.tui.app import EeppApp
from gcs.tui.session import Session
from planner.profile import load_profile
from tests.decision.flying import fly_builtin
from tests.gcs.helpers import HOME, eepp, short_mission
from tests.tui.helpers import wait_for

pytestmark = pytest.mark.slow


async def _fly(folder: Path, initial_soc: float) -> Path:
    profile = load_profile()
    mission = short_mission([(0, 250), (250, 250)], alt_m=20.0)
    driver = await fly_builtin(mission, profile, record_dir=folder, record_name="weak", timeout_s=150,
                               initial_soc=initial_soc, wind="4,90")
    assert driver.recording_path is not None
    return driver.recording_path


@pytest.fixture(scope="module")
def weak_flight(tmp_path_factory) -> Path:
    """A 500 m mission flown at --initial-soc 0.62 in a 4 m/s wind from the east, which the
    vehicle estimates and sends (WIND_COV): the point of no return is crossed on the way."""
    return asyncio.run(_fly(tmp_path_factory.mktemp("pnr-flight"), 0.62))


def test_analyze_json_says_where_the_point_of_no_return_was_crossed(weak_flight):
    r = eepp("analyze", str(weak_flight), "--json", timeout=300)
    assert r.returncode == 0, r.stderr
    pnr = json.loads(r.stdout)["flights"][0]["pnr"]
    assert pnr is not None and pnr["pnr_crossed"] is True
    at, armed = pnr["pnr_crossed_at"], pnr["pnr_armed_t_s"]
    assert at["t_s"] > armed and at["item"] >= 1
    assert abs(at["lat_deg"] - HOME[0]) < 0.01 and abs(at["lon_deg"] - HOME[1]) < 0.01  # within ~1 km
    # it lay ahead when the flight started, and was seen so: before it was crossed
    ahead = pnr["pnr_first_ahead"]
    assert ahead is not None and ahead["t_s"] < at["t_s"] and ahead["time_to_pnr_s"] > 0
    assert pnr["pnr_can_finish_at_start"] is False
    assert pnr["pnr_min_margin_wh"] < 0  # past it, home meant landing into the reserve
    # priced as in flight: with the vehicle's own recorded wind estimate
    assert pnr["pnr_wind"]["source"] == "vehicle" and pnr["pnr_wind_reprices"] >= 1
    assert pnr["pnr_wind"]["estimate_speed_mps"] > 2.0


def test_analyze_text_and_report_show_the_point_of_no_return(weak_flight, tmp_path):
    r = eepp("analyze", str(weak_flight), "--out", str(tmp_path), "--format", "md", timeout=300)
    assert r.returncode == 0, r.stderr
    assert "point of no return" in r.stdout and "CROSSED" in r.stdout and "after arming, at item" in r.stdout
    assert "the vehicle's estimate (WIND_COV)" in r.stdout
    report = next(tmp_path.glob("*.md")).read_text(encoding="utf-8")
    assert "point of no return" in report and "CROSSED" in report


async def test_the_analyse_screen_says_where_the_point_of_no_return_was(weak_flight):
    app = EeppApp(Session(), live=False)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.press("f3")
        await pilot.press("o")
        await pilot.pause()
        app.screen.query_one("#path", Input).value = str(weak_flight)
        await pilot.press("enter")
        notes = app.screen.query_one("#analyse-notes", Static)
        await wait_for(pilot, lambda: "point of no return" in str(notes.render()), timeout_s=120,
                       what="the point-of-no-return line", state=lambda: str(notes.render()))
        assert "CROSSED" in str(notes.render()) and "at arming: in" in str(notes.render())


def test_a_log_without_a_mission_has_no_point_of_no_return_rows():
    assert pnr_summary(None) == [] and pnr_line(None) is None
    not_crossed = {"pnr_crossed_at": None, "pnr_min_margin_wh": 3.25, "pnr_min_margin_t_s": 80.0,
                   "pnr_armed_t_s": 10.0, "pnr_first_ahead": None, "pnr_can_finish_at_start": True,
                   "pnr_reserve_wh": 4.6, "pnr_reserve_pct": 20.0, "pnr_map_known": False}
    line = pnr_line(not_crossed)
    assert line == ("point of no return: not crossed: home could always be reached with the reserve "
                    "(closest 3.25 Wh above it, 1:10 after arming); at arming: none: the mission could "
                    "be finished with the reserve")
