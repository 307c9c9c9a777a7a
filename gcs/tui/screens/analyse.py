"""Analyse: open a recording (or any .tlog/.ulg), see SOC, SOP, voltage, current and the
flown track among the obstacles it was planned around; open a second flight to compare
them (SPP vs EEPP) in the paper's table. Reading and analysing run in a thread worker."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import shapely
from textual import on, work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.widgets import Button, Footer, Header, Input, Label, Static

from gcs.analysis.no_return import pnr_line
from gcs.errors import UserError
from gcs.logs.sidecar import map_note, map_rings
from gcs.tui import analyse_job
from gcs.tui.map_view import MapScene
from gcs.tui.screens.base import EeppScreen
from gcs.tui.screens.file_open import FileOpenScreen
from gcs.tui.widgets.comparison_table import ComparisonTable
from gcs.tui.widgets.map_canvas import MapCanvas
from gcs.tui.widgets.plots import PlotGrid
from planner.geo import LocalFrame

LOG_SUFFIXES = (".tlog", ".ulg", ".csv")
PLOTS = {"soc": "SOC (%) ±3σ", "sop": "SOP and draw (W)", "voltage": "pack voltage (V)",
         "current": "current (A)"}


class AnalyseScreen(EeppScreen):
    BINDINGS = [
        Binding("o", "open('a')", "Open flight"),
        Binding("b", "open('b')", "Open 2nd flight"),
        Binding("w", "swap", "Swap A/B"),
        Binding("l", "last_recording", "Last recording"),
    ]

    def compose(self) -> ComposeResult:
        yield Header()
        with Vertical(id="analyse-files", classes="panel") as files:
            files.border_title = "Flights"
            for slot in ("a", "b"):
                with Horizontal(classes="row"):
                    yield Label(f"flight {slot.upper()}", classes="key")
                    yield Input(placeholder=".tlog, .ulg or .csv", id=f"path-{slot}",
                                classes="compact")
                    yield Button(f"Open… ({'o' if slot == 'a' else 'b'})", id=f"open-{slot}",
                                 classes="small")
        with VerticalScroll(id="analyse-scroll"):
            with Horizontal(id="analyse-body"):
                track = MapCanvas(id="analyse-track")
                track.border_title = "Track"
                track.border_subtitle = "[cyan]A[/] [green3]B[/]"
                track.can_focus = True
                yield track
                yield PlotGrid(PLOTS, id="analyse-plots")
            yield ComparisonTable("A", "B", id="analyse-table")
            yield Static("open a flight log (o), or the last recording (l)",
                         id="analyse-notes")
        yield Footer()

    def on_mount(self) -> None:
        self._flights: dict[str, analyse_job.AnalysedFlight] = {}
        self.query_one("#analyse-track", MapCanvas).focus()
        for slot, path in zip(("a", "b"), self.app.session.analyse_paths, strict=False):
            self.query_one(f"#path-{slot}", Input).value = str(path)
            self._load(slot, str(path))

    def action_open(self, slot: str) -> None:
        current = self.query_one(f"#path-{slot}", Input).value.strip()
        start = Path(current).expanduser() if current else analyse_job.recordings_dir()
        self.app.push_screen(FileOpenScreen(f"Open flight {slot.upper()}", start, LOG_SUFFIXES),
                             lambda path: self._chosen(slot, path))

    @on(Button.Pressed, "#open-a")
    def _open_a(self) -> None:
        self.action_open("a")

    @on(Button.Pressed, "#open-b")
    def _open_b(self) -> None:
        self.action_open("b")

    def action_last_recording(self) -> None:
        path = self.app.session.last_recording or analyse_job.latest_recording()
        if path is None:
            self.notify("no recording yet: fly first, or open a log (o)", severity="warning")
            return
        self._chosen("a", path)

    def action_swap(self) -> None:
        a, b = self._flights.get("a"), self._flights.get("b")
        if a is None or b is None:
            self.notify("open two flights to swap them", severity="warning")
            return
        self._flights = {"a": b, "b": a}
        for slot, flight in self._flights.items():
            self.query_one(f"#path-{slot}", Input).value = str(flight.path)
        self._show()

    def _chosen(self, slot: str, path: Path | None) -> None:
        if path is None:
            return
        self.query_one(f"#path-{slot}", Input).value = str(path)
        self._load(slot, str(path))

    @on(Input.Submitted, "#path-a, #path-b")
    def _submitted(self, event: Input.Submitted) -> None:
        slot = (event.input.id or "path-a")[-1]
        self._load(slot, event.value.strip())

    @work(thread=True, group="analyse")
    def _load(self, slot: str, path: str) -> None:
        self.app.call_from_thread(self._note, f"reading {path}…")
        try:
            flight = analyse_job.analyse(path)
        except UserError as exc:
            self.app.call_from_thread(self._failed, str(exc))
            return
        self.app.call_from_thread(self._loaded, slot, flight)

    def _failed(self, message: str) -> None:
        self._note(message)
        self.notify(message, title="Analyse", severity="error", timeout=10)

    def _loaded(self, slot: str, flight: analyse_job.AnalysedFlight) -> None:
        self._flights[slot] = flight
        self._show()

    def _show(self) -> None:
        a, b = self._flights.get("a"), self._flights.get("b")
        shown = [f for f in (a, b) if f is not None]
        if not shown:
            return
        scene = analyse_job.track_scene(shown)
        self._add_obstacles(scene, shown[0])
        self.query_one("#analyse-track", MapCanvas).set_scene(scene)
        self.query_one(PlotGrid).show(analyse_job.plot_series(shown))
        table = self.query_one(ComparisonTable)
        if a is not None and b is not None:
            table.show(analyse_job.compare(a, b), a.label, b.label)
        else:
            only = shown[0]
            table.show(analyse_job.summary(only), only.label, "")
        lines = [" | ".join(f.describe() for f in shown)]
        for f in shown:  # where turning back stopped being possible, for our recordings of a mission
            pnr = pnr_line(f.analysis.pnr)
            if pnr is not None:
                lines.append(f"{f.label}: {pnr}")
        self._note("\n".join(lines))

    def _add_obstacles(self, scene: MapScene, flight: analyse_job.AnalysedFlight) -> None:
        """The obstacles (and boundary) the flight was planned around, from its recording,
        else from the map planned in this session, in the track's frame."""
        obstacles, boundary = map_rings(flight.series.sidecar)
        plan = self.app.session.plan
        if not obstacles and plan is not None:
            obstacles, boundary = map_rings({"map": map_note(plan.map)})
        pos = flight.series.position
        ok = np.isfinite(pos.lat_deg) & np.isfinite(pos.x_m) if len(pos) else np.array([])
        if not obstacles or not ok.any():
            return
        k = int(np.argmax(ok))  # the track is in metres from its first fix: same origin here
        frame = LocalFrame(float(pos.lat_deg[k]), float(pos.lon_deg[k]))
        offset = np.array([pos.x_m[k], pos.y_m[k]], dtype=float)

        def polygon(ring: list[tuple[float, float]]) -> shapely.Polygon:
            arr = np.asarray(ring, dtype=float)
            return shapely.Polygon(np.column_stack(frame.to_local(arr[:, 0], arr[:, 1])) + offset)

        scene.obstacles = [polygon(r) for r in obstacles]
        if boundary is not None:
            scene.boundary = polygon(boundary)

    def _note(self, text: str) -> None:
        self.query_one("#analyse-notes", Static).update(text)
