"""The eepp terminal app: Plan, Fly and Analyse screens over one shared session.

`eepp` opens it empty; `eepp demo` opens it on the demo map connected to the built-in
vehicle. Screens are Textual modes, so each keeps its state while another is shown.
"""

from __future__ import annotations

import asyncio
from collections import deque
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

from textual import work
from textual.app import App, SystemCommand
from textual.binding import Binding
from textual.notifications import SeverityLevel
from textual.screen import Screen

from gcs.errors import UserError
from gcs.live.driver import (
    FLYING_PHASES,
    FenceCrossing,
    FlightDriver,
    MissionRejected,
    NoGo,
    Unacknowledged,
)
from gcs.tui.keymap import load_keymap
from gcs.tui.screens.analyse import AnalyseScreen
from gcs.tui.screens.confirm import ConfirmScreen
from gcs.tui.screens.fly import FlyScreen
from gcs.tui.screens.logbook import LogbookScreen
from gcs.tui.screens.plan import PlanScreen
from gcs.tui.session import Session

if TYPE_CHECKING:
    from gcs.decision.live import FlightDecision

class EeppApp(App[int]):
    CSS_PATH = "app.tcss"
    TITLE = "eepp"
    SUB_TITLE = "energy-efficient path planning ground station"
    MODES = {"plan": PlanScreen, "fly": FlyScreen, "analyse": AnalyseScreen,
             "logbook": LogbookScreen}
    DEFAULT_MODE = "plan"
    BINDINGS = [
        Binding("f1", "switch_mode('plan')", "Plan"),
        Binding("f2", "switch_mode('fly')", "Fly"),
        Binding("f3", "switch_mode('analyse')", "Analyse"),
        # not in the footer (yet): that would change every screen's snapshot
        Binding("f4", "switch_mode('logbook')", "Logbook", show=False),
        Binding("ctrl+q", "quit", "Quit", priority=True),
        Binding("escape", "leave_field", "Leave field", show=False),
    ]

    def __init__(self, session: Session | None = None, *, live: bool = True,
                 flight: FlightDriver | None = None) -> None:
        """`live=False` stops the screens' refresh timers (snapshot tests drive them).
        `flight` is the one flight driver (`gcs.live.driver`), as `eepp fly` uses it: the
        app only shows what it does."""
        super().__init__()
        self.session = session or Session()
        self.live = live
        self.flight = flight or FlightDriver(app_version="terminal app")
        if self.flight.on_message is None:
            self.flight.on_message = self._driver_said
        self.flight.override_hint = "the override is offered in the next question"
        self.flight.override_fence_hint = "the override is offered in the next question"
        self.message_log: deque[tuple[str, str]] = deque(maxlen=200)  # (severity, text)
        self.keymap_file: Path | None = None

    def notify(self, message: str, *, title: str = "", severity: SeverityLevel = "information",
               timeout: float | None = None, markup: bool = False) -> None:
        """Show a notification and keep it in `message_log` (what the operator was told)."""
        self.message_log.append((severity, f"{title}: {message}" if title else message))
        super().notify(message, title=title, severity=severity, timeout=timeout,
                       markup=markup)

    def _driver_said(self, text: str) -> None:
        """The driver's running commentary, as short notifications; the vehicle's own
        texts are the Fly screen's (it shows errors and keeps the rest in its panel)."""
        if not text.startswith("vehicle: "):
            self.notify(text, title="Flight", timeout=4)

    def on_mount(self) -> None:
        self._apply_keymap()
        if self.session.connect_url:
            self.connect_vehicle(self.session.connect_url)

    def _apply_keymap(self) -> None:
        """The operator's keys (keymap.toml); any problem is said, and the defaults stay."""
        reserved = {b.key for b in self.BINDINGS if isinstance(b, Binding)} | {"ctrl+p"}
        keymap = load_keymap(reserved=frozenset(reserved))
        self.keymap_file = keymap.path
        for problem in keymap.problems:
            self.notify(f"{problem}; the default keys are used", title="Keymap",
                        severity="error", timeout=15)
        if keymap.keys:
            self.set_keymap(keymap.keys)

    # -- vehicle work, shared by the plan and fly screens ---------------------------------

    @work(exclusive=True, group="connect")
    async def connect_vehicle(self, url: str) -> None:
        self.notify(f"connecting to {url}…", timeout=3)
        try:
            await self.flight.connect(url)
        except UserError as exc:
            self.notify(str(exc), title="Connection", severity="error", timeout=10)
            return
        self.notify(f"connected to {url}", title="Connection")
        if self.flight.recording_path is not None:
            self.session.last_recording = self.flight.recording_path

    @work(exclusive=True, group="vehicle")
    async def upload_chosen_route(self, override_fence: bool = False) -> None:
        """Upload the chosen route's mission; `override_fence`: even with a leg across the
        geofence (the operator confirmed it after the refusal), for this upload only."""
        from gcs.logs.sidecar import map_note
        from gcs.planning import mission_prediction

        session = self.session
        plan = session.plan
        if plan is None or session.mission is None:
            self.notify("nothing to upload: plan a route first (F1, p)", severity="warning")
            return
        route = session.chosen_route
        # the power trace takes a moment on long routes: not on the event loop
        prediction = await asyncio.to_thread(
            mission_prediction, plan.result.routes()[route],
            f"planned {route} route in the app, whole mission")
        self.notify(f"uploading the {route.upper()} mission…", timeout=3)
        self.flight.note("map", map_note(plan.map))  # the Analyse track draws it later
        # the map's geofence goes up first, as `eepp fly` sends it (the ground check refuses
        # a leg across it); a map too big for the vehicle's fence is said, never silent
        self.flight.fence = plan.fence
        if plan.fence is None:
            self.notify(f"no geofence goes up with this mission: {plan.no_fence_why}",
                        title="Upload", severity="warning", timeout=10)
        self.flight.override_fence = override_fence
        try:
            report = await self.flight.upload(session.mission, prediction=prediction,
                                              profile=plan.profile)
        except FenceCrossing as exc:  # the ground check, before anything went up: it may be overridden
            self.notify(str(exc), title="Upload", severity="error", timeout=20)
            self._offer_fence_override(exc.line)
            return
        except MissionRejected as exc:
            self.notify(str(exc), title="Upload", severity="error", timeout=10)
            return
        except UserError as exc:
            self.notify(str(exc), title="Upload", severity="error", timeout=10)
            return
        finally:
            self.flight.override_fence = False  # an override is for one upload of one mission
        checked = "verified" if report.verified else "NOT verified"
        self.notify(f"{route.upper()} uploaded: {report.items} items, read-back {checked}",
                    title="Upload", severity="information" if report.verified else "warning")
        self.flight.override_no_go = False  # an override is for one start of one mission
        self.judge_uploaded_mission()

    def judge_uploaded_mission(self) -> None:
        """Give the flight driver the go / no-go before arming and the point of no return of
        the uploaded mission, with the Plan screen's reserve and wind, as `eepp fly` sets
        them up (again when they change, until the flight starts)."""
        from battery.pack import PackSpec
        from gcs.decision.live import FlightDecision
        from planner.errors import PlanError

        plan, mission = self.session.plan, self.flight.mission
        if plan is None or mission is None or self.flight.state.phase in FLYING_PHASES:
            return
        if not any(mission is m for m in plan.missions.values()):
            return  # not a mission of this plan (planned again since): its upload judges it
        try:
            decision = FlightDecision(
                mission, plan.profile, PackSpec.from_profile_section(plan.profile.pack), plan.map,
                self.session.wind, self.session.reserve_pct)
        except (UserError, PlanError) as exc:
            self.flight.decision = None
            self.notify(f"no go / no-go for this mission ({exc}): start will not judge the pack",
                        title="Go / no-go", severity="error", timeout=15)
            return
        self.flight.decision = decision
        self._judge_now(decision)

    @work(exclusive=True, group="verdict")
    async def _judge_now(self, decision: FlightDecision) -> None:
        """The verdict on the pack as it reads now, before Start is pressed (the driver judges
        again before it arms): a NO-GO is said at once, not only when Start is refused."""
        await asyncio.to_thread(lambda: decision.planner)  # the homes re-planned, off the loop
        pack = await self.flight.settled_pack()
        if pack is None or pack.filter is None or self.flight.decision is not decision:
            return  # no battery telemetry yet: the driver waits for it before arming
        try:
            verdict = decision.pre_arm(pack)
        except UserError:
            return  # said by the driver when Start is pressed
        if not verdict.go:
            self.notify(f"{verdict.reason}. Start will refuse to arm unless you override it",
                        title="Go / no-go", severity="warning", timeout=15)

    @work(exclusive=True, group="flight")
    async def fly_mission(self) -> None:
        """Start: the driver arms (if needed), starts and follows the mission to the
        landing and the disarm, exactly as `eepp fly` does."""
        try:
            summary = await self.flight.fly()
        except Unacknowledged as exc:
            self.notify(str(exc), title="start", severity="warning", timeout=10)
            return
        except NoGo as exc:
            self.notify(exc.reason, title="Start refused before arming", severity="error", timeout=20)
            self._offer_override(exc.reason)
            return
        except UserError as exc:
            self.notify(str(exc), title="start", severity="error", timeout=10)
            return
        finally:
            self.flight.override_no_go = False
        outcome = summary.get("outcome", "")
        self.notify(f"flight {outcome}", title="Flight",
                    severity="information" if outcome == "completed" else "warning")

    def _offer_override(self, reason: str) -> None:
        """After a refusal: the operator may fly anyway, explicitly, for this one start."""

        def answered(yes: bool | None) -> None:
            if yes:
                self.flight.override_no_go = True
                self.notify("NO-GO overridden by the operator: starting", title="Flight",
                            severity="warning")
                self.fly_mission()

        reserve = (self.flight.decision.reserve_pct if self.flight.decision is not None
                   else self.session.reserve_pct)
        self.push_screen(ConfirmScreen(
            f"The go / no-go refused to arm for this mission ({reserve:g} % reserve). "
            "Override it, arm and start anyway?",
            detail=reason, yes_label="Override and start", danger=True), answered)

    def _offer_fence_override(self, refusal: str) -> None:
        """After the ground check refused a leg across the geofence: the operator may upload
        it anyway, explicitly, for this one upload (the vehicle flies such a leg until the
        breach, then takes its geofence action)."""

        def answered(yes: bool | None) -> None:
            if yes:
                self.notify("geofence crossing overridden by the operator: uploading",
                            title="Upload", severity="warning")
                self.upload_chosen_route(override_fence=True)

        route = self.session.chosen_route.upper()
        self.push_screen(ConfirmScreen(
            f"The {route} mission has a leg across the geofence: the vehicle would fly it "
            "until the breach, then take its geofence action. Override and upload it anyway?",
            detail=refusal,
            yes_label="Override and upload", danger=True), answered)

    def set_auto_return(self, on: bool) -> None:
        """`--auto-return` in the app: at the point of no return the driver flies the priced
        way home (re-planned around the obstacles, uploaded in flight), the vehicle's RTL only
        if the vehicle does not take it. Turning it on asks first; off is at once."""
        if not on:
            self.flight.auto_return = False
            self.notify("auto-return off: the point of no return only warns", title="Auto-return")
            return

        def answered(yes: bool | None) -> None:
            self.flight.auto_return = bool(yes)
            if yes:
                self.notify("auto-return on: at the point of no return the vehicle flies the "
                            "priced way home (its RTL only if it refuses that way)",
                            title="Auto-return", severity="warning")

        self.push_screen(ConfirmScreen(
            "Return home automatically at the point of no return? When the rest of the mission "
            "can no longer be flown with the reserve, the vehicle is sent home along the way "
            "the point of no return priced (around the obstacles, at the mission's altitude); "
            "its own RTL, which flies straight, only if it refuses that way.",
            yes_label="Auto-return on"), answered)

    @work(exclusive=True, group="vehicle")
    async def vehicle_command(self, name: str) -> None:
        if name == "start":
            phase = self.flight.state.phase
            if phase in FLYING_PHASES:
                self.notify(f"the mission is under way ({phase}): h holds, r resumes, t returns",
                            title="start", severity="warning")
                return
            self.fly_mission()
            return
        try:
            await self.flight.command(name)
        except Unacknowledged as exc:
            self.notify(str(exc), title=name, severity="warning", timeout=10)
            return
        except UserError as exc:
            self.notify(str(exc), title=name, severity="error", timeout=10)
            return
        self.notify(f"{name}: accepted", timeout=3)

    def get_system_commands(self, screen: Screen) -> Iterable[SystemCommand]:
        yield from super().get_system_commands(screen)
        yield SystemCommand("Plan screen", "Maps, routes and mission files (F1)",
                            lambda: self.switch_mode("plan"))
        yield SystemCommand("Fly screen", "Connection, battery, actions (F2)",
                            lambda: self.switch_mode("fly"))
        yield SystemCommand("Analyse screen", "Recorded flights and comparisons (F3)",
                            lambda: self.switch_mode("analyse"))

    def action_leave_field(self) -> None:
        """Escape leaves a text field, so the screen's single-letter keys work again."""
        self.screen.set_focus(None)

    async def action_quit(self) -> None:
        """Quit; with a vehicle still armed, first ask, then tell it what to do (return to
        launch in the air, disarm on the ground: `FlightDriver.leave`) before the link closes."""
        what = self.flight.needs_instruction()
        if what is None:
            self.exit(0)
            return
        if isinstance(self.screen, ConfirmScreen):
            return  # the question is on the screen already

        def answered(yes: bool | None) -> None:
            if yes:
                self._leave_vehicle(what)

        phase = self.flight.state.phase
        self.push_screen(ConfirmScreen(f"The vehicle is armed ({phase}). Quit and command it "
                                       f"to {what}?"), answered)

    @work(exclusive=True, group="quit")
    async def _leave_vehicle(self, what: str) -> None:
        self.notify(f"commanding {what} before quitting…", title="Quit", timeout=3)
        await self.flight.leave()
        self.exit(0)

    async def on_unmount(self) -> None:
        """However the app ends, the link (and MAVSDK, and the recording, with the flight's
        summary) is closed."""
        await self.flight.close(self.flight.summary())


def run_app(
    map_path: Path | None = None,
    *,
    connect_url: str | None = None,
    takeoff: tuple[float, float] | None = None,
    landing: tuple[float, float] | None = None,
    auto_plan: bool = False,
) -> int:
    """Run the app in this terminal until the operator quits; returns the exit code."""
    session = Session(map_path=map_path, takeoff=takeoff, landing=landing,
                      connect_url=connect_url, auto_plan=auto_plan)
    app = EeppApp(session)
    result = app.run()
    return int(result or 0)
