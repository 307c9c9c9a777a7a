"""The plan screen driven with keys and the mouse, against the real planner."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from textual.widgets import Input

from gcs.tui.app import EeppApp
from gcs.tui.screens.plan import PlanScreen
from gcs.tui.session import Session
from gcs.tui.widgets.comparison_table import ComparisonTable
from gcs.tui.widgets.map_canvas import MapCanvas
from planner.maps import load_map
from tests.tui.helpers import messages, wait_for

DEMO = load_map("demo")


def _value(app: EeppApp, field: str) -> str:
    return app.screen.query_one(f"#{field}", Input).value


async def _preview_loaded(pilot, app: EeppApp) -> None:
    await wait_for(pilot, lambda: _value(app, "takeoff") != "", what="the map preview")


async def test_plan_the_demo_map_with_keys() -> None:
    app = EeppApp(Session(map_path="demo"), live=False)
    async with app.run_test(size=(120, 40)) as pilot:
        await _preview_loaded(pilot, app)
        # every digit of the map's takeoff: the app plans from the very point `eepp plan` does
        assert _value(app, "takeoff") == f"{DEMO.takeoff[0]!r}, {DEMO.takeoff[1]!r}"
        await pilot.press("p")
        await wait_for(pilot, lambda: app.session.go_decisions, what="the plan and its go / no-go")
        plan = app.session.plan
        table = app.screen.query_one(ComparisonTable)
        assert table.row_count == 8  # five figures, needed, usable, go / no-go
        energy_row = [str(c) for c in table.get_row_at(2)]
        assert energy_row[1].strip() == f"{plan.figures['spp'].energy_wh:.2f}"
        assert energy_row[2].strip() == f"{plan.figures['eepp'].energy_wh:.2f}"
        assert plan.figures["eepp"].energy_wh <= plan.figures["spp"].energy_wh
        canvas = app.screen.query_one("#plan-map", MapCanvas)
        assert set(canvas.scene.routes) == {"spp", "eepp"} and canvas.scene.roadmap
        assert app.session.mission is plan.missions["eepp"]
        await pilot.press("s")
        assert app.session.chosen_route == "spp" and canvas.scene.chosen == "spp"
        await pilot.press("g")
        assert canvas.show_roadmap is False
        await pilot.press("f2", "f3", "f1")  # switching screens keeps the plan
        assert isinstance(app.screen, PlanScreen) and app.session.plan is plan


async def test_a_click_on_the_map_places_takeoff_then_landing() -> None:
    app = EeppApp(Session(map_path="demo"), live=False)
    async with app.run_test(size=(120, 40)) as pilot:
        await _preview_loaded(pilot, app)
        before = _value(app, "takeoff")
        await pilot.click("#plan-map", offset=(20, 20))
        after = _value(app, "takeoff")
        assert after != before
        lat, lon = (float(v) for v in after.split(","))
        assert abs(lat - DEMO.takeoff[0]) < 0.01 and abs(lon - DEMO.takeoff[1]) < 0.01
        await pilot.click("#pick-landing")
        await pilot.click("#plan-map", offset=(60, 10))
        assert _value(app, "landing") != f"{DEMO.landing[0]!r}, {DEMO.landing[1]!r}"
        assert _value(app, "takeoff") == after


async def test_open_dialog_loads_a_map_file_and_export_writes_the_mission(tmp_path: Path) -> None:
    from importlib import resources

    map_path = tmp_path / "crossing.geojson"
    shutil.copy(resources.files("planner.data.maps").joinpath("demo.geojson"), map_path)
    app = EeppApp(Session(), live=False)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.press("o")
        await pilot.pause()
        dialog_input = app.screen.query_one("#path", Input)
        dialog_input.value = str(map_path)
        await pilot.press("enter")
        await _preview_loaded(pilot, app)
        assert _value(app, "map-path") == str(map_path)
        await pilot.press("p")
        await wait_for(pilot, lambda: app.session.plan is not None, what="the plan")
        await pilot.press("x")
        out = tmp_path / "crossing-routes"
        await wait_for(pilot, lambda: any("written" in m for m in messages(app)),
                       what="the export")
        assert (out / "crossing-eepp.waypoints").read_text().startswith("QGC WPL 110")
        plan = json.loads((out / "crossing-eepp.plan").read_text())
        assert len(plan["mission"]["items"]) == len(app.session.plan.missions["eepp"].items)
        assert len(plan["geoFence"]["polygons"]) >= len(DEMO.obstacles)
        routes = json.loads((out / "crossing-routes.geojson").read_text())
        assert routes["type"] == "FeatureCollection"
        assert "<kml" in (out / "crossing-routes.kml").read_text()


@pytest.mark.parametrize(
    ("content", "expected"),
    [(None, "{path}: no such map file"),
     (b"\x89PNG\x00\xff garbage", "{path}: not a text map file (invalid start byte)"),
     (b'{"type": "FeatureCollection"}', "{path}: FeatureCollection without a 'features' list")],
)
async def test_unreadable_map_is_a_notification(tmp_path: Path, content: bytes | None,
                                                expected: str) -> None:
    bad = tmp_path / "bad.geojson"
    if content is not None:
        bad.write_bytes(content)
    app = EeppApp(Session(), live=False)
    async with app.run_test(size=(120, 40)) as pilot:
        app.screen.query_one("#map-path", Input).value = str(bad)
        app.screen.query_one("#map-path", Input).focus()
        await pilot.press("enter")
        await wait_for(pilot, lambda: messages(app, "error"), what="an error notification")
        # the whole message: a fragment like "not" matched any error at all
        assert messages(app, "error")[-1] == expected.format(path=bad)
        assert app.is_running and isinstance(app.screen, PlanScreen)


async def test_planner_error_and_bad_fields_are_notifications() -> None:
    app = EeppApp(Session(map_path="demo"), live=False)
    async with app.run_test(size=(120, 40)) as pilot:
        await _preview_loaded(pilot, app)
        obstacle = DEMO.obstacles[0].representative_point()
        app.screen.query_one("#takeoff", Input).value = f"{obstacle.y:.7f}, {obstacle.x:.7f}"
        await pilot.press("p")
        await wait_for(pilot, lambda: messages(app, "error"), what="the planner's error")
        assert "start" in messages(app, "error")[-1]
        assert app.session.plan is None
        app.screen.query_one("#takeoff", Input).value = "north of here"
        await pilot.press("p")
        await wait_for(pilot, lambda: len(messages(app, "error")) == 2, what="a field error")
        assert "takeoff" in messages(app, "error")[-1]
        app.screen.query_one("#takeoff", Input).value = f"{DEMO.takeoff[0]}, {DEMO.takeoff[1]}"
        await pilot.press("p")  # still works afterwards
        await wait_for(pilot, lambda: app.session.plan is not None, what="the plan")


def test_the_form_parses_positions_with_the_planners_one_parser() -> None:
    from gcs.errors import UserError
    from gcs.tui.plan_job import parse_latlon
    from planner.errors import PlanError
    from planner.geo import parse_latlon as one_parser

    assert parse_latlon("-33.8568, 151.2153", "takeoff") == (-33.8568, 151.2153)
    for bad in ("95, 10", "1, 2, 3", "nan, 4"):
        with pytest.raises(PlanError) as planner_says:
            one_parser(bad, what="takeoff")
        with pytest.raises(UserError) as form_says:
            parse_latlon(bad, "takeoff")
        assert str(form_says.value) == str(planner_says.value)
    with pytest.raises(UserError, match="click on the map"):
        parse_latlon("  ", "landing")


async def test_method_choice_and_the_lower_bound_are_shown() -> None:
    from textual.widgets import RadioButton, Static

    app = EeppApp(Session(map_path="demo"), live=False)
    async with app.run_test(size=(120, 40)) as pilot:
        await _preview_loaded(pilot, app)
        await pilot.press("p")
        await wait_for(pilot, lambda: app.session.plan is not None, what="the default plan")
        default = app.session.plan
        status = str(app.screen.query_one("#plan-status", Static).render())
        assert default.request.method == "optimal" and default.result.method == "optimal"
        assert status.startswith(f"EEPP within {default.gap_pct:.1f} % of the best possible")
        assert f"bound {default.lower_bound_wh:.2f} Wh" in status and "default method" in status
        assert default.lower_bound_wh <= default.eepp_mission_wh
        app.screen.query_one("#method-paper", RadioButton).value = True
        await pilot.press("p")
        await wait_for(pilot, lambda: app.session.plan is not default, what="the paper plan")
        paper = app.session.plan
        status = str(app.screen.query_one("#plan-status", Static).render())
        assert paper.request.method == "paper" and paper.result.method == "paper"
        assert "paper's method" in status and "best possible" not in status
        assert paper.lower_bound_wh is None
        # the default method's EEPP is predicted to cost less than the paper's
        assert default.figures["eepp"].energy_wh < paper.figures["eepp"].energy_wh
