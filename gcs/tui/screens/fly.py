"""Fly: the connection, the vehicle, the map with the uploaded mission and the trail, the
battery, live plots, actions and warnings. The app's flight driver (`gcs.live.driver`)
folds telemetry into `app.flight.state`; this screen only shows it, redrawing on a timer
(5 Hz panels, 1 Hz plots), never per frame. Below 110 columns the plots give way and a
compact map sits under the battery panel, so an 80x24 terminal still shows SOC with its
bounds, SOP, mode and progress, the link and the warnings at a glance."""

from __future__ import annotations

from typing import ClassVar

from textual import events, on, work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Grid, Horizontal, Vertical, VerticalScroll
from textual.widgets import Button, Checkbox, Footer, Header, Input

from gcs.live.state import FlightState, History
from gcs.tui.alerts import assess
from gcs.tui.keymap import FLY_COMMANDS
from gcs.tui.map_view import FlyMap
from gcs.tui.screens.base import EeppScreen
from gcs.tui.screens.confirm import ConfirmScreen
from gcs.tui.series import Series
from gcs.tui.widgets.battery_panel import BatteryPanel
from gcs.tui.widgets.connection_panel import ConnectionPanel
from gcs.tui.widgets.decision_fly import DecisionPanel, decision_alerts
from gcs.tui.widgets.map_canvas import MapCanvas
from gcs.tui.widgets.plots import PlotGrid
from gcs.tui.widgets.recording_indicator import RecordingIndicator
from gcs.tui.widgets.vehicle_panel import VehiclePanel
from gcs.tui.widgets.warnings_panel import WarningsPanel

REFRESH_HZ = 5.0
PLOT_EVERY = 5  # plots redraw on every 5th refresh (1 Hz): plotext is the costly part
NARROW_COLUMNS = 110  # below this the plots give way and the map shrinks under the battery
ACTIONS = [
    ("upload", "Upload"), ("arm", "Arm"), ("start", "Start"), ("hold", "Hold"),
    ("resume", "Resume"), ("home", "Home"), ("rtl", "RTL"), ("land", "Land"), ("disarm", "Disarm"),
]
CONFIRM = {
    "arm": "Arm the motors?",
    "start": "Start the mission? The go / no-go judges the pack first (a NO-GO refuses to "
             "arm); then the vehicle arms (if it is not armed yet), takes off and flies the "
             "uploaded route.",
    "land": "Land here, now?",
    "disarm": "Disarm the motors?",
}
PLOTS = {"voltage": "pack V", "current": "current A", "soc": "SOC % (grey ±3σ)",
         "sop": "SOP W (green), draw (red)"}


class FlyScreen(EeppScreen):
    # ids and defaults in gcs.tui.keymap (the operator remaps them in keymap.toml); the help
    # panel shows each one's id and default key
    BINDINGS: ClassVar[list[Binding | tuple[str, str] | tuple[str, str, str]]] = [
        *(Binding(cmd.key, cmd.action, cmd.description, id=binding_id,
                  tooltip=f"{binding_id}, default {cmd.key}")
          for binding_id, cmd in FLY_COMMANDS.items()),
        # asks first (the app's set_auto_return); not a keymap id (yet): gcs.tui.keymap's
        Binding("ctrl+g", "toggle_auto_return", "Auto-return", show=False),
    ]

    def compose(self) -> ComposeResult:
        yield Header()
        with Horizontal():
            with VerticalScroll(id="fly-side"):
                yield ConnectionPanel()
                yield VehiclePanel()
                with Grid(classes="actions panel") as actions:
                    actions.border_title = "Actions"
                    for name, label in ACTIONS:
                        yield Button(label, id=f"act-{name}")
                yield RecordingIndicator()
                yield WarningsPanel()
            with Vertical(id="fly-middle"):
                canvas = MapCanvas(id="fly-map")
                canvas.border_title = "Map"
                canvas.border_subtitle = "[yellow]mission[/] [magenta]V vehicle, trail[/]"
                canvas.show_roadmap = False
                yield canvas
                yield PlotGrid(PLOTS, id="fly-plots")
            with Vertical(id="fly-right"):
                yield BatteryPanel()
                yield DecisionPanel()
                mini = MapCanvas(id="fly-minimap")
                mini.border_title = "Map"
                mini.show_roadmap = False
                yield mini
        yield Footer()

    def on_mount(self) -> None:
        self._seen_revision = -1
        self._status_seen = 0
        self._ticks = 0
        self._fly_map = FlyMap()
        self._alert_keys: set[str] = set()
        self._trail_len = -1
        flight = self.app.flight
        if self.app.session.connect_url:
            self.query_one(ConnectionPanel).set_url(self.app.session.connect_url)
        self.query_one(BatteryPanel).spec = (flight.estimator.spec if flight.estimator is not None else None)
        self.query_one("#fly-map", MapCanvas).focus()
        if self.app.live:
            self.set_interval(1.0 / REFRESH_HZ, self.refresh_view)
        self.refresh_view(force=True)

    def on_screen_resume(self) -> None:
        self._route_scene = None
        self.refresh_view(force=True)

    def on_resize(self, event: events.Resize) -> None:
        narrow = event.size.width < NARROW_COLUMNS
        self.set_class(narrow, "narrow")
        self.query_one("#fly-middle").display = not narrow
        self.query_one("#fly-minimap").display = narrow
        decision = self.query_one(DecisionPanel)
        decision.compact = narrow
        decision.show(self.app.flight)
        self._draw_map()

    def _map(self) -> MapCanvas:
        """The map on show: the big one, or the compact one of a narrow terminal."""
        big = self.query_one("#fly-map", MapCanvas)
        return big if self.query_one("#fly-middle").display else self.query_one("#fly-minimap", MapCanvas)

    # -- redraw --------------------------------------------------------------------------

    def refresh_view(self, force: bool = False) -> None:
        flight = self.app.flight
        state = flight.state
        self._ticks += 1
        if not force and state.revision == self._seen_revision:
            self.query_one(ConnectionPanel).show(state)  # heartbeat age still moves
            return
        self._seen_revision = state.revision
        battery = self.query_one(BatteryPanel)
        if battery.spec is None and flight.estimator is not None:
            battery.spec = flight.estimator.spec
        self.query_one(ConnectionPanel).show(state)
        self.query_one(VehiclePanel).show(state)
        battery.show(state)
        self.query_one(DecisionPanel).show(flight)
        self.query_one(RecordingIndicator).show(flight.recording_path)
        uploading = state.upload_fraction
        title = ("Actions" if state.phase in ("idle", "connected", "closed") else
                 f"Actions: {state.phase}")
        if uploading is not None:
            title = f"Actions: uploading {100 * uploading:.0f} %"
        actions = self.query_one(".actions")
        if actions.border_title != title:
            actions.border_title = title
        alerts = assess(state) + decision_alerts(flight.pnr)
        self.query_one(WarningsPanel).show(alerts)
        self._notify_new(alerts)
        self._notify_status_texts(state)
        self._draw_map()
        if self.query_one("#fly-middle").display and (force or self._ticks % PLOT_EVERY == 0):
            self._draw_plots()

    def _notify_new(self, alerts: list) -> None:
        keys = {a.key for a in alerts}
        for alert in alerts:
            if alert.key not in self._alert_keys:
                self.notify(alert.text, title="Warning",
                            severity="error" if alert.level == "error" else "warning")
        self._alert_keys = keys

    def _notify_status_texts(self, state: FlightState) -> None:
        """The vehicle's own errors (MAV_SEVERITY error or worse) as notifications: errors
        in flight, warnings on the ground (there they are pre-arm check results; a refused
        arm is reported as an error by the command itself)."""
        new = min(state.status_total - self._status_seen, len(state.status_texts))
        self._status_seen = state.status_total
        if new <= 0:
            return
        for severity, text in list(state.status_texts)[-new:]:
            if severity <= 3:
                self.notify(text, title="Vehicle", severity="error" if state.armed else "warning")

    def _draw_map(self) -> None:
        flight = self.app.flight
        session = self.app.session
        scene = self._fly_map.scene(session.plan, session.chosen_route, flight.mission,
                                    flight.state.trail)
        self._map().set_scene(scene)

    def _draw_plots(self) -> None:
        state = self.app.flight.state

        def series(label: str, history: History, color: str) -> Series:
            return Series(label, list(history.t_s), list(history.values), color)

        soc = series("SOC", state.soc, "cyan")
        band = list(state.soc_band.values)
        # the band as the filter states it, clipped to what a SOC can be
        upper = Series("+3σ", soc.t_s, [min(100.0, s + b) for s, b in
                                        zip(soc.values, band, strict=False)], "gray")
        lower = Series("-3σ", soc.t_s, [max(0.0, s - b) for s, b in
                                        zip(soc.values, band, strict=False)], "gray")
        self.query_one(PlotGrid).show({
            "voltage": [series("V", state.voltage, "yellow")],
            "current": [series("A", state.current, "orange")],
            "soc": [soc, upper, lower],
            "sop": [series("SOP", state.sop_w, "green"), series("draw", state.power_w, "red")],
        })

    # -- actions -------------------------------------------------------------------------

    def action_connect(self) -> None:
        url = self.query_one(ConnectionPanel).url
        if not url:
            self.notify("type the vehicle's URL first, e.g. udpin://0.0.0.0:14540",
                        severity="warning")
            return
        self.app.connect_vehicle(url)

    @on(Input.Submitted, "#url")
    @on(Button.Pressed, "#connect")
    def _connect_pressed(self) -> None:
        self.action_connect()

    def action_toggle_auto_return(self) -> None:
        self.app.set_auto_return(not self.app.flight.auto_return)

    @on(Checkbox.Changed, "#auto-return")
    def _auto_return_box(self, event: Checkbox.Changed) -> None:
        if event.value == self.app.flight.auto_return:
            return
        if event.value:  # on only once the operator confirms: the box follows the driver
            with event.checkbox.prevent(Checkbox.Changed):
                event.checkbox.value = False
        self.app.set_auto_return(event.value)

    @on(Button.Pressed, ".actions Button")
    def _action_pressed(self, event: Button.Pressed) -> None:
        self.action_vehicle((event.button.id or "").removeprefix("act-"))

    def action_vehicle(self, name: str) -> None:
        if name == "upload":
            self.app.upload_chosen_route()
            return
        if name == "home":
            self._fly_home()
            return
        question = CONFIRM.get(name)
        if question is None:
            self.app.vehicle_command(name)
            return

        def answered(yes: bool | None) -> None:
            if yes:
                self.app.vehicle_command(name)

        self.app.push_screen(ConfirmScreen(question), answered)

    @work(exclusive=True, group="home")
    async def _fly_home(self) -> None:
        """Home: the priced way home the point of no return promised (re-planned around the
        obstacles, uploaded in flight), as auto-return and `eepp fly`'s Ctrl-C fly it; the
        vehicle's RTL only when the vehicle does not take it, and then said so."""
        from gcs.errors import UserError
        from gcs.live.driver import PRICED_WAY_HOME

        self.notify("home: stopping, then the priced way home", title="home", timeout=3)
        try:
            flying = await self.app.flight.home()
        except UserError as exc:
            self.notify(str(exc), title="home", severity="error", timeout=10)
            return
        if flying == PRICED_WAY_HOME:
            self.notify(f"home: flying {flying}", title="home", timeout=5)
        else:
            self.notify(f"home: the way home was not taken, flying {flying}: "
                        "its climb to RTL_RETURN_ALT is not in the point of no return",
                        title="home", severity="warning", timeout=10)
