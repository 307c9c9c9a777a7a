"""The plan screen's side panel: map, takeoff and landing, profile and parameters, and the
route actions. It only holds the fields; the screen runs the planner."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.containers import Horizontal, VerticalScroll
from textual.widget import Widget
from textual.widgets import (
    Button,
    Checkbox,
    Input,
    Label,
    ProgressBar,
    RadioButton,
    RadioSet,
)

from gcs.tui.plan_job import PlanRequest, parse_latlon, parse_number


def _row(label: str, *widgets: Widget) -> Horizontal:
    return Horizontal(Label(label, classes="key"), *widgets, classes="row")


class PlanForm(VerticalScroll):
    def compose(self) -> ComposeResult:
        with VerticalScroll(classes="panel", id="plan-inputs") as box:
            box.border_title = "Map and points"
            yield _row("map", Input(placeholder="KML, GeoJSON or image", id="map-path",
                                    classes="compact"))
            yield Button("Open map… (o)", id="open-map", classes="small")
            yield _row("takeoff", Input(placeholder="lat, lon", id="takeoff", classes="compact"))
            yield _row("landing", Input(placeholder="lat, lon", id="landing", classes="compact"))
            with Horizontal(classes="row"):
                yield Label("click", classes="key")
                with RadioSet(id="pick", classes="compact"):
                    yield RadioButton("takeoff", value=True, id="pick-takeoff")
                    yield RadioButton("landing", id="pick-landing")
        with VerticalScroll(classes="panel", id="plan-params") as box:
            box.border_title = "Vehicle"
            yield _row("profile", Input(placeholder="default F450 4S", id="profile",
                                        classes="compact"))
            yield _row("safety m", Input(id="safety", classes="compact"))
            yield _row("v max m/s", Input(id="vmax", classes="compact"))
            yield _row("alt m", Input(id="alt", classes="compact"))
            with Horizontal(classes="row"):
                yield Label("model", classes="key")
                with RadioSet(id="model", classes="compact"):
                    yield RadioButton("physics", value=True, id="model-physics")
                    yield RadioButton("paper", id="model-paper")
            with Horizontal(classes="row"):
                yield Label("method", classes="key")
                with RadioSet(id="method", classes="compact"):
                    yield RadioButton("default", value=True, id="method-optimal")
                    yield RadioButton("paper", id="method-paper")
        with VerticalScroll(classes="panel", id="plan-actions") as box:
            box.border_title = "Routes"
            yield Horizontal(Button("Plan (p)", id="plan", variant="primary", classes="small"),
                             Checkbox("roadmap (g)", value=True, id="roadmap",
                                      classes="compact"), classes="row")
            yield ProgressBar(total=3, show_eta=False, show_percentage=False, id="progress")
            with Horizontal(classes="row"):
                yield Label("route", classes="key")
                with RadioSet(id="route", classes="compact"):
                    yield RadioButton("EEPP", value=True, id="route-eepp")
                    yield RadioButton("SPP", id="route-spp")
            yield Horizontal(Button("Export (x)", id="export", classes="small"),
                             Button("Upload (u)", id="upload", classes="small"), classes="row")

    def fill(self, *, map_path: str | None = None, takeoff: tuple[float, float] | None = None,
             landing: tuple[float, float] | None = None, safety_m: float | None = None,
             vmax_mps: float | None = None, alt_m: float | None = None) -> None:
        """Put values into the fields (only those given)."""
        if map_path is not None:
            self.query_one("#map-path", Input).value = map_path
        # every digit the map gave: rounded to 6 decimals the demo's landing moved 2 cm and
        # the app planned another route than `eepp plan` from the same map
        if takeoff is not None:
            self.query_one("#takeoff", Input).value = f"{takeoff[0]!r}, {takeoff[1]!r}"
        if landing is not None:
            self.query_one("#landing", Input).value = f"{landing[0]!r}, {landing[1]!r}"
        for field_id, value in (("#safety", safety_m), ("#vmax", vmax_mps), ("#alt", alt_m)):
            if value is not None:
                self.query_one(field_id, Input).value = f"{value:g}"

    @property
    def picking(self) -> str:
        return "landing" if self.query_one("#pick-landing", RadioButton).value else "takeoff"

    @property
    def route(self) -> str:
        return "spp" if self.query_one("#route-spp", RadioButton).value else "eepp"

    def set_route(self, name: str) -> None:
        self.query_one(f"#route-{name}", RadioButton).value = True

    def request(self) -> PlanRequest:
        """The fields as a planner request; raises UserError naming the bad field."""

        def text(field_id: str) -> str:
            return self.query_one(field_id, Input).value.strip()

        map_text = text("#map-path")
        if not map_text:
            from gcs.errors import UserError

            raise UserError("no map: open a KML, GeoJSON or image map first (o)")
        return PlanRequest(
            map_path=map_text,
            takeoff=parse_latlon(text("#takeoff"), "takeoff"),
            landing=parse_latlon(text("#landing"), "landing"),
            profile_path=text("#profile") or None,
            safety_radius_m=parse_number(text("#safety"), "safety radius", minimum=0.0),
            v_max_mps=parse_number(text("#vmax"), "v max", minimum=0.1),
            cruise_alt_m=parse_number(text("#alt"), "altitude", minimum=1.0),
            model="paper" if self.query_one("#model-paper", RadioButton).value else "physics",
            method="paper" if self.query_one("#method-paper", RadioButton).value else "optimal",
        )
