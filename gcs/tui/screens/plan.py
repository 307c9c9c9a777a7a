"""Plan: a map, takeoff and landing, the vehicle's parameters -> SPP and EEPP compared.

The planner runs in a thread worker; the screen only moves values between the form, the
plain `plan_job` module and the widgets.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

from textual import on, work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.widgets import Checkbox, Footer, Header, Input, ProgressBar, RadioSet, Static

from gcs.errors import UserError
from gcs.tui import plan_job
from gcs.tui.figures import route_figures
from gcs.tui.screens.base import EeppScreen
from gcs.tui.screens.file_open import FileOpenScreen
from gcs.tui.widgets.comparison_table import ComparisonTable, Row
from gcs.tui.widgets.decision_plan import GoPolicyPanel, go_rows
from gcs.tui.widgets.map_canvas import MapCanvas
from gcs.tui.widgets.plan_form import PlanForm

if TYPE_CHECKING:
    from gcs.decision.go import GoDecision
    from gcs.decision.needed import Wind
    from planner.geo import LocalFrame

MAP_SUFFIXES = (".geojson", ".json", ".kml", ".png", ".jpg", ".jpeg")
LEGEND = ("[red3]obstacle[/] [dark_orange3]buffer[/] [grey50]roadmap[/] "
          "[dodger_blue1]SPP[/] [green3]EEPP[/]")


def plan_status(outcome: plan_job.PlanOutcome, decision: GoDecision | None = None,
                route: str = "eepp") -> str:
    """One line under the table, the most telling first (a narrow terminal cuts its end):
    a NO-GO of the chosen route, then for the default method how close EEPP is to the lower
    bound of any collision-free mission, then EEPP's saving over SPP, the method and the model."""
    spp, eepp = outcome.figures["spp"], outcome.figures["eepp"]
    parts = []
    if decision is not None and not decision.go:
        parts.append(f"{route.upper()} {decision.reason}")
    if outcome.lower_bound_wh is not None and outcome.gap_pct is not None:
        parts.append(f"EEPP within {outcome.gap_pct:.1f} % of the best possible "
                     f"(mission {outcome.eepp_mission_wh:.2f} Wh, bound {outcome.lower_bound_wh:.2f} Wh)")
    saving = plan_job.saving_pct(spp, eepp)
    if saving is not None:
        parts.append(f"{saving:.1f} % less energy than SPP")
    method = "default" if outcome.request.method == "optimal" else "paper's"
    parts.append(f"{method} method, {outcome.request.model} model")
    return "; ".join(parts + [f"[{note}]" for note in outcome.notes])


class PlanScreen(EeppScreen):
    BINDINGS = [
        Binding("o", "open_map", "Open map"),
        Binding("p", "plan", "Plan"),
        Binding("g", "toggle_roadmap", "Roadmap"),
        Binding("e", "choose('eepp')", "EEPP"),
        Binding("s", "choose('spp')", "SPP"),
        Binding("x", "export", "Export"),
        Binding("u", "upload", "Upload"),
    ]
    _frame: LocalFrame | None = None  # the open map's local frame (a click's metres -> lat, lon)

    def compose(self) -> ComposeResult:
        yield Header()
        with Horizontal():
            with Vertical(id="plan-left"):
                yield PlanForm(id="plan-side")
                yield GoPolicyPanel(id="plan-go")
            with Vertical(id="plan-main"):
                canvas = MapCanvas(id="plan-map")
                canvas.border_title = "Map"
                canvas.border_subtitle = LEGEND
                canvas.can_focus = True
                yield canvas
                yield ComparisonTable("SPP", "EEPP", id="plan-table")
                yield Static("", id="plan-status")
        yield Footer()

    @property
    def form(self) -> PlanForm:
        return self.query_one(PlanForm)

    @property
    def canvas(self) -> MapCanvas:
        return self.query_one("#plan-map", MapCanvas)

    @property
    def go_panel(self) -> GoPolicyPanel:
        return self.query_one(GoPolicyPanel)

    def on_mount(self) -> None:
        session = self.app.session
        profile = plan_job.default_profile_figures(session.profile_path)
        self.form.fill(
            map_path=str(session.map_path) if session.map_path else None,
            takeoff=session.takeoff, landing=session.landing, **profile,
        )
        self.go_panel.fill(session.reserve_pct, session.wind)
        self.canvas.focus()
        self._plan_when_shown = session.auto_plan
        if session.plan is not None:
            self._plan_done(session.plan)
            if not session.go_decisions:  # planned elsewhere (a test, a restored session)
                self._judge_in_thread(session.plan, session.reserve_pct, session.wind)
        elif session.map_path is not None:
            self._preview()

    # -- map -----------------------------------------------------------------------------

    def action_open_map(self) -> None:
        start = Path(self.query_one("#map-path", Input).value or ".").expanduser()
        self.app.push_screen(FileOpenScreen("Open a map", start, MAP_SUFFIXES), self._map_chosen)

    def _map_chosen(self, path: Path | None) -> None:
        if path is None:
            return
        self.query_one("#map-path", Input).value = str(path)
        self._preview()

    @on(Input.Submitted, "#map-path")
    def _preview(self) -> None:
        self._load_preview(self.query_one("#map-path", Input).value.strip())

    @work(thread=True, exclusive=True, group="preview")
    def _load_preview(self, path: str) -> None:
        try:
            preview = plan_job.preview_map(path)
        except UserError as exc:
            self.app.call_from_thread(self.notify, str(exc), severity="error")
            return
        self.app.call_from_thread(self._show_preview, preview)

    def _show_preview(self, preview: plan_job.MapPreview) -> None:
        self._frame = preview.frame
        self.canvas.border_title = f"Map: {preview.name}"
        self.canvas.set_scene(preview.scene)
        form_takeoff = self.query_one("#takeoff", Input)
        if not form_takeoff.value and preview.takeoff is not None:
            self.form.fill(takeoff=preview.takeoff)
        if not self.query_one("#landing", Input).value and preview.landing is not None:
            self.form.fill(landing=preview.landing)
        if self._plan_when_shown:
            self._plan_when_shown = False
            self.action_plan()

    @on(MapCanvas.Picked)
    def _picked(self, event: MapCanvas.Picked) -> None:
        frame = self._frame
        if frame is None:
            self.notify("open a map first, then click to place takeoff or landing",
                        severity="warning")
            return
        lat, lon = frame.to_gps(event.x_m, event.y_m)
        which = self.form.picking
        point = (round(float(lat), 7), round(float(lon), 7))  # 1 cm: a click is no finer
        if which == "takeoff":
            self.form.fill(takeoff=point)
        else:
            self.form.fill(landing=point)
        self.canvas.set_pick((event.x_m, event.y_m))
        self.notify(f"{which} set to {point[0]!r}, {point[1]!r}", timeout=3)

    def action_toggle_roadmap(self) -> None:
        box = self.query_one("#roadmap", Checkbox)
        box.value = not box.value

    @on(Checkbox.Changed, "#roadmap")
    def _roadmap(self, event: Checkbox.Changed) -> None:
        self.canvas.show_roadmap = event.value

    # -- planning ------------------------------------------------------------------------

    def action_plan(self) -> None:
        try:
            request = self.form.request()
            reserve_pct, wind = self.go_panel.policy()
        except UserError as exc:
            self.notify(str(exc), severity="error")
            return
        self.query_one("#progress", ProgressBar).update(progress=0)
        self._status("planning…")
        self._run_plan(request, reserve_pct, wind)

    @work(thread=True, exclusive=True, group="plan")
    def _run_plan(self, request: plan_job.PlanRequest, reserve_pct: float, wind: Wind) -> None:
        def progress(step: int, what: str) -> None:
            self.app.call_from_thread(self._progress, step, what)

        try:
            outcome = plan_job.run_plan(request, progress)
        except UserError as exc:
            self.app.call_from_thread(self._plan_failed, str(exc))
            return
        self.app.call_from_thread(self._plan_done, outcome)
        self._judge_routes(outcome, reserve_pct, wind)

    # -- go / no-go ----------------------------------------------------------------------

    @on(Input.Submitted, "#reserve, #wind")
    def _policy_changed(self) -> None:
        """A new reserve or wind re-judges the planned routes (the plan itself stands)."""
        try:
            reserve_pct, wind = self.go_panel.policy()
        except UserError as exc:
            self.notify(str(exc), severity="error")
            return
        outcome = self.app.session.plan
        if outcome is None:
            self.app.session.reserve_pct, self.app.session.wind = reserve_pct, wind
            return
        self._judge_in_thread(outcome, reserve_pct, wind)

    @work(thread=True, exclusive=True, group="judge")
    def _judge_in_thread(self, outcome: plan_job.PlanOutcome, reserve_pct: float, wind: Wind) -> None:
        self._judge_routes(outcome, reserve_pct, wind)

    def _judge_routes(self, outcome: plan_job.PlanOutcome, reserve_pct: float, wind: Wind) -> None:
        """In a worker thread: both routes' go / no-go, exactly as `eepp plan` judges them
        (gcs.decision.plan_decisions: a charged pack of the profile, the physics model)."""
        from gcs.decision import plan_decisions

        try:
            decisions = plan_decisions(outcome.result, outcome.profile, wind, reserve_pct)
        except UserError as exc:
            self.app.call_from_thread(self.notify, f"go / no-go: {exc}", title="Go / no-go",
                                      severity="error")
            return
        self.app.call_from_thread(self._judged, outcome, decisions, reserve_pct, wind)

    def _judged(self, outcome: plan_job.PlanOutcome, decisions: Mapping[str, GoDecision],
                reserve_pct: float, wind: Wind) -> None:
        session = self.app.session
        if session.plan is not outcome:
            return  # planned again meanwhile: that plan's verdicts follow
        session.go_decisions = dict(decisions)
        changed = (session.reserve_pct, session.wind) != (reserve_pct, wind)
        session.reserve_pct, session.wind = reserve_pct, wind
        if changed:
            self.app.judge_uploaded_mission()  # the uploaded mission is flown with them too
        self._show_figures(outcome)
        self.go_panel.show(decisions)
        for name in ("spp", "eepp"):
            d = decisions.get(name)
            if d is not None and not d.go:
                self.notify(f"{name.upper()} {d.reason}", title="Go / no-go", severity="warning",
                            timeout=12)
        self._status(plan_status(outcome, session.go_decisions.get(session.chosen_route),
                                 session.chosen_route))

    def _show_figures(self, outcome: plan_job.PlanOutcome) -> None:
        spp, eepp = outcome.figures["spp"], outcome.figures["eepp"]
        rows: list[Row] = [*route_figures(spp, eepp), *go_rows(self.app.session.go_decisions)]
        self.query_one(ComparisonTable).show(rows)

    def _progress(self, step: int, what: str) -> None:
        self.query_one("#progress", ProgressBar).update(progress=step)
        self._status(what)

    def _plan_failed(self, message: str) -> None:
        self.query_one("#progress", ProgressBar).update(progress=0)
        self._status(f"planning failed: {message}")
        self.notify(message, title="Planner", severity="error")

    def _plan_done(self, outcome: plan_job.PlanOutcome) -> None:
        session = self.app.session
        if session.plan is not outcome:
            session.go_decisions = {}  # judged again for this plan (its worker follows)
        session.plan = outcome
        session.takeoff, session.landing = outcome.request.takeoff, outcome.request.landing
        self._frame = outcome.frame
        self.form.fill(map_path=outcome.request.map_path, takeoff=outcome.request.takeoff,
                       landing=outcome.request.landing)
        self.query_one("#progress", ProgressBar).update(progress=3)
        self._show_figures(outcome)
        self.go_panel.show(session.go_decisions)
        self.canvas.set_pick(None)
        self._show_route_choice()
        self._status(plan_status(outcome, session.go_decisions.get(session.chosen_route),
                                 session.chosen_route))

    def _show_route_choice(self) -> None:
        outcome = self.app.session.plan
        if outcome is None:
            return
        scene = outcome.scene
        scene.chosen = self.app.session.chosen_route
        self.canvas.set_scene(scene)

    def action_choose(self, name: str) -> None:
        self.form.set_route(name)

    @on(RadioSet.Changed, "#route")
    def _route_changed(self) -> None:
        session = self.app.session
        session.chosen_route = self.form.route
        self._show_route_choice()
        if session.plan is not None:
            self._status(plan_status(session.plan, session.go_decisions.get(session.chosen_route),
                                     session.chosen_route))

    # -- results -------------------------------------------------------------------------

    def action_export(self) -> None:
        outcome = self.app.session.plan
        if outcome is None:
            self.notify("plan first (p), then export the chosen route", severity="warning")
            return
        self._export(outcome, self.app.session.chosen_route)

    @work(thread=True, exclusive=True, group="export")
    def _export(self, outcome: plan_job.PlanOutcome, route: str) -> None:
        try:
            paths = plan_job.export_route(outcome, route, plan_job.export_directory(outcome))
        except (UserError, OSError) as exc:
            self.app.call_from_thread(self.notify, f"export failed: {exc}", severity="error")
            return
        names = ", ".join(p.name for p in paths)
        self.app.call_from_thread(
            self.notify, f"{route.upper()} written to {paths[0].parent}: {names}",
            title="Export", timeout=8)

    def action_upload(self) -> None:
        session = self.app.session
        if session.plan is None:
            self.notify("plan first (p), then upload the chosen route", severity="warning")
            return
        self.app.upload_chosen_route()

    def _status(self, text: str) -> None:
        self.query_one("#plan-status", Static).update(text)
