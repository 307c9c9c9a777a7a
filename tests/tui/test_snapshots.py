"""SVG snapshots of each screen at 120x40 and 80x24, from deterministic inputs: the demo map
planned, the fly screen fed a fixed simulated flight with its go / no-go and point of no
return (no clock, no link), the analyse screen
on two real PX4 logs. Regenerate with `pytest tests/tui --snapshot-update` after a reviewed
change of the layout (or of the planner's figures)."""

from __future__ import annotations

from pathlib import Path

import pytest

from battery.pack import PackSpec
from gcs.decision.live import FlightDecision
from gcs.tui import plan_job
from gcs.tui.app import EeppApp
from gcs.tui.session import Session
from planner.maps import load_map
from tests.conftest import REPO
from tests.tui.fixtures import fixed_flight
from tests.tui.helpers import wait_for

SIZES = [(120, 40), (80, 24)]


@pytest.fixture(scope="module")
def demo_plan() -> plan_job.PlanOutcome:
    demo = load_map("demo")
    return plan_job.run_plan(plan_job.PlanRequest("demo", demo.takeoff, demo.landing))


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_plan_screen(snap_compare, size: tuple[int, int]) -> None:
    app = EeppApp(Session(map_path="demo", auto_plan=True), live=False)

    async def planned(pilot) -> None:
        await wait_for(pilot, lambda: app.session.go_decisions, what="the plan and its go / no-go")
        # the roadmap off: its links at takeoff depend on set order (PYTHONHASHSEED) in the
        # planner, the routes and figures do not
        await pilot.press("g")
        await pilot.pause(0.2)

    assert snap_compare(app, terminal_size=size, run_before=planned)


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_fly_screen(snap_compare, size: tuple[int, int], demo_plan) -> None:
    path = [tuple(p[:2]) for p in demo_plan.result.eepp.gps]
    mission = demo_plan.missions["eepp"]
    decision = FlightDecision(mission, demo_plan.profile,
                              PackSpec.from_profile_section(demo_plan.profile.pack), demo_plan.map)
    flight = fixed_flight(path, mission=mission, decision=decision, duration_s=60.0)
    flight._recording_path = Path("flight-20260101-120000.tlog")  # as if it recorded
    app = EeppApp(Session(map_path="demo", plan=demo_plan), live=False, flight=flight)

    async def fly(pilot) -> None:
        await pilot.press("f2")
        await pilot.pause(0.2)

    assert snap_compare(app, terminal_size=size, run_before=fly)


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_analyse_screen(snap_compare, size: tuple[int, int], sample_ulog_dir,
                        monkeypatch) -> None:
    monkeypatch.chdir(REPO)  # relative paths: the same picture wherever the repo lives
    logs = [(sample_ulog_dir / name).relative_to(REPO)  # the repo's own copies (tests/conftest.py)
            for name in ("sample_log_small.ulg", "sample_px4_events.ulg")]
    app = EeppApp(Session(analyse_paths=logs), live=False)

    async def analyse(pilot) -> None:
        await pilot.press("f3")
        screen = app.screen
        await wait_for(pilot, lambda: len(getattr(screen, "_flights", {})) == 2,
                       what="both logs analysed")
        await pilot.pause(0.2)

    assert snap_compare(app, terminal_size=size, run_before=analyse)
