"""The go / no-go and the point of no return on the Plan and Fly screens (no vehicle here:
tests/decision/test_app_no_go.py flies the built-in one). The Plan screen's verdicts are
`eepp plan --json`'s, for the same reserve and wind (one computation, gcs.decision)."""

from __future__ import annotations

import json

import pytest
from textual.widgets import Checkbox, Input, Static

from battery.pack import PackSpec
from gcs.decision.live import FlightDecision
from gcs.decision.needed import Wind
from gcs.tui import plan_job
from gcs.tui.app import EeppApp
from gcs.tui.screens.confirm import ConfirmScreen
from gcs.tui.session import Session
from gcs.tui.widgets.comparison_table import ComparisonTable
from gcs.tui.widgets.decision_fly import decision_alerts, render_compact, render_decision
from gcs.tui.widgets.decision_plan import parse_policy
from planner.maps import load_map
from tests.gcs.helpers import eepp
from tests.tui.fixtures import fixed_flight
from tests.tui.helpers import messages, wait_for


@pytest.fixture(scope="module")
def demo_plan() -> plan_job.PlanOutcome:
    demo = load_map("demo")
    return plan_job.run_plan(plan_job.PlanRequest("demo", demo.takeoff, demo.landing))


def _cli_go(*options: str) -> dict:
    r = eepp("plan", "demo", "--no-files", "--json", *options)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)["go_routes"]


async def _set_policy(pilot, app: EeppApp, reserve: str, wind: str) -> None:
    app.screen.query_one("#wind", Input).value = wind
    field = app.screen.query_one("#reserve", Input)
    field.value = reserve
    field.focus()
    before = app.session.go_decisions
    await pilot.press("enter")
    await wait_for(pilot, lambda: app.session.go_decisions is not before, what="the routes judged again")


async def test_the_plan_screen_judges_both_routes_as_eepp_plan_does() -> None:
    app = EeppApp(Session(map_path="demo", auto_plan=True), live=False)
    async with app.run_test(size=(120, 40)) as pilot:
        await wait_for(pilot, lambda: app.session.go_decisions, what="the plan and its go / no-go")
        calm = app.session.go_decisions
        assert all(d.go for d in calm.values()), {n: d.reason for n, d in calm.items()}
        # a reserve no charged F450 pack keeps for the demo trip, and a wind from the west
        await _set_policy(pilot, app, "95", "6,270")
        judged = app.session.go_decisions
        assert app.session.reserve_pct == 95.0 and app.session.wind == Wind(6.0, 270.0)
        cli = _cli_go("--reserve", "95", "--wind", "6,270")
        for name in ("spp", "eepp"):
            d = judged[name]
            assert not d.go and d.reason == cli[name]["go_reason"]
            # another process plans the same routes to within shapely's rounding (a few 1e-5)
            assert d.needed.upper_wh == pytest.approx(cli[name]["needed_upper_wh"], rel=1e-4)
            assert d.usable.lower_wh == pytest.approx(cli[name]["usable_lower_wh"], rel=1e-4)
        assert judged["eepp"].needed.upper_wh > calm["eepp"].needed.upper_wh  # the wind costs
        table = app.screen.query_one(ComparisonTable)
        rows = {str(table.get_row_at(i)[0]).strip(): [str(c).strip() for c in table.get_row_at(i)[1:3]]
                for i in range(table.row_count)}
        assert rows["go (95 % kept)"] == ["NO-GO", "NO-GO"]
        assert rows["needed ≤ (Wh)"] == [f"{judged[n].needed.upper_wh:.2f}" for n in ("spp", "eepp")]
        assert rows["usable ≥ (Wh)"] == [f"{judged[n].usable.lower_wh:.2f}" for n in ("spp", "eepp")]
        status = str(app.screen.query_one("#plan-status", Static).render())
        assert status.startswith("EEPP NO-GO: needs up to")
        warned = [m for m in messages(app, "warning") if "NO-GO" in m]
        assert any(m.startswith("Go / no-go: EEPP NO-GO") for m in warned), messages(app)
        verdicts = str(app.screen.query_one("#go-verdicts", Static).render())
        assert "SPP  NO-GO" in verdicts and "Wh short" in verdicts


async def test_bad_reserve_and_wind_are_one_line_notifications() -> None:
    app = EeppApp(Session(map_path="demo", auto_plan=True), live=False)
    async with app.run_test(size=(120, 40)) as pilot:
        await wait_for(pilot, lambda: app.session.go_decisions, what="the plan and its go / no-go")
        before = app.session.go_decisions
        for reserve, wind, field in (("150", "", "reserve %"), ("lots", "", "reserve %"),
                                     ("20", "fast", "wind")):
            app.screen.query_one("#reserve", Input).value = reserve
            app.screen.query_one("#wind", Input).value = wind
            app.screen.query_one("#wind", Input).focus()
            count = len(messages(app, "error"))
            await pilot.press("enter")
            await wait_for(pilot, lambda c=count: len(messages(app, "error")) > c, what=f"{field}'s error")
            said = messages(app, "error")[-1]
            assert said.startswith(f"{field}") and "\n" not in said and "--" not in said, said
        assert app.session.go_decisions is before and app.session.reserve_pct == 20.0  # unchanged
        await pilot.press("escape", "p")  # planning with a bad field is refused the same way
        await wait_for(pilot, lambda: messages(app, "error")[-1].startswith("wind"), what="p refused")


def test_the_policy_fields_default_to_the_decisions_own_defaults() -> None:
    assert parse_policy("", "") == (20.0, Wind())
    assert parse_policy(" 30 ", "5") == (30.0, Wind(5.0, None))


def _flight(demo_plan: plan_job.PlanOutcome, soc: float) -> object:
    plan = demo_plan
    spec = PackSpec.from_profile_section(plan.profile.pack)
    decision = FlightDecision(plan.missions["eepp"], plan.profile, spec, plan.map)
    path = [tuple(p[:2]) for p in plan.result.eepp.gps]
    return fixed_flight(path, mission=plan.missions["eepp"], decision=decision, duration_s=60.0,
                        initial_soc=soc)


def test_the_fly_panel_shows_the_drivers_decision(demo_plan) -> None:
    charged = _flight(demo_plan, 0.9)
    st = charged.pnr
    assert st is not None and not st.crossed and st.can_finish
    text = str(render_decision(charged))
    assert text.startswith("go/no-go  GO ") and "to spare" in text
    assert f"finish    {st.finish_j / 3600:.2f} Wh with the reserve" in text
    assert f"home      {st.home_j / 3600:.2f} Wh" in text
    assert f"usable    {charged.pnr_usable_j / 3600:.2f} Wh, ≥{st.usable_lower_j / 3600:.2f} (3σ)" in text
    assert "PNR       none before the end" in text
    assert charged.pnr_usable_j >= st.usable_lower_j
    assert decision_alerts(st) == []
    weak = _flight(demo_plan, 0.5)
    st = weak.pnr
    assert st.crossed and not st.can_finish
    text = str(render_decision(weak))
    assert "NO-GO" in text and "(overridden)" in text and "PAST" in text and "reserve not kept" in text
    (alert,) = decision_alerts(st)
    assert alert.level == "error" and alert.text.startswith("PAST the point of no return: ")
    assert alert.text.endswith(st.action)
    compact = str(render_compact(weak)).splitlines()
    assert len(compact) == 2 and compact[0].startswith("NO-GO -") and "PNR PAST" in compact[0]


def test_a_point_of_no_return_ahead_warns_with_its_time_and_item(demo_plan) -> None:
    from dataclasses import replace

    st = replace(_flight(demo_plan, 0.9).pnr, time_to_pnr_s=42.0, pnr_item=3, can_finish=False)
    (alert,) = decision_alerts(st)
    assert alert.level == "warning" and alert.text.startswith("point of no return in 0:42 at item 3: ")
    assert decision_alerts(replace(st, time_to_pnr_s=300.0)) == []  # far ahead: the panel says it


def test_past_the_point_with_a_mission_that_ends_with_the_reserve_is_no_alert(demo_plan) -> None:
    from dataclasses import replace

    st = _flight(demo_plan, 0.9).pnr
    assert st is not None and st.can_finish
    # a route that ends away from home: home is past the budget, finishing keeps the reserve
    assert decision_alerts(replace(st, crossed=True)) == []
    (alert,) = decision_alerts(replace(st, crossed=True, can_finish=False))
    assert alert.level == "error"


async def test_auto_return_is_turned_on_only_once_confirmed(demo_plan) -> None:
    flight = _flight(demo_plan, 0.9)
    app = EeppApp(Session(map_path="demo", plan=demo_plan), live=False, flight=flight)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.press("f2")
        box = app.screen.query_one("#auto-return", Checkbox)
        await pilot.click("#auto-return")
        await wait_for(pilot, lambda: isinstance(app.screen, ConfirmScreen), what="the question")
        assert flight.auto_return is False and box.value is False  # not before the answer
        await pilot.press("n")
        await pilot.pause(0.1)
        assert flight.auto_return is False
        await pilot.press("ctrl+g")
        await wait_for(pilot, lambda: isinstance(app.screen, ConfirmScreen), what="the question again")
        await pilot.press("y")
        await wait_for(pilot, lambda: flight.auto_return, what="auto-return on")
        app.screen.refresh_view(force=True)
        assert box.value is True
        await pilot.press("ctrl+g")  # off at once: the point of no return only warns
        await wait_for(pilot, lambda: not flight.auto_return, what="auto-return off")
        assert any("auto-return off" in m for m in messages(app))


async def test_a_new_reserve_or_wind_is_the_uploaded_missions_until_it_flies(demo_plan) -> None:
    from gcs.live.driver import FlightDriver

    flight = FlightDriver(record=False)
    flight.mission = demo_plan.missions["eepp"]  # as the upload leaves it (no vehicle here)
    app = EeppApp(Session(map_path="demo", plan=demo_plan), live=False, flight=flight)
    async with app.run_test(size=(120, 40)) as pilot:
        await wait_for(pilot, lambda: app.session.go_decisions, what="the plan's go / no-go")
        assert flight.decision is None  # nothing uploaded through the app yet: judged on upload
        app.judge_uploaded_mission()
        assert flight.decision.reserve_pct == 20.0 and flight.decision.mission is flight.mission
        await _set_policy(pilot, app, "30", "4")
        assert flight.decision.reserve_pct == 30.0 and flight.decision.wind == Wind(4.0, None)
        flight.state.phase = "following"  # in flight the decision keeps the reserve it started with
        await _set_policy(pilot, app, "25", "")
        assert flight.decision.reserve_pct == 30.0
