"""Logbook: the flights of the logbook in a table (filtered by pack, vehicle, date), the
packs with their health, a pack's capacity and resistance trend; `a` opens the selected
flight in Analyse. The logbook is read in a thread worker (its own SQLite connection)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from textual import on, work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.widgets import DataTable, Footer, Header, Input, Label, Static

from gcs.errors import UserError
from gcs.tui.screens.analyse import AnalyseScreen
from gcs.tui.screens.base import EeppScreen
from gcs.tui.widgets.plots import Series, TimePlot

if TYPE_CHECKING:  # the logbook package is loaded by the worker, when the screen reads
    from gcs.logbook.trend import PackSummary

MAX_ROWS = 2000  # the table's cost grows with rows; the filters narrow a big logbook down
FLIGHT_COLUMNS = (("id", "id"), ("started_utc", "started (UTC)"), ("vehicle", "vehicle"),
                  ("pack", "pack"), ("route", "route"), ("energy_wh", "Wh"),
                  ("predicted_energy_wh", "pred Wh"), ("flight_time_s", "time s"),
                  ("soc_start_pct", "SOC start"), ("soc_end_pct", "SOC end"),
                  ("peak_power_w", "peak W"), ("capacity_ah", "cap Ah"))  # fmt: skip
PACK_COLUMNS = ("pack", "flights", "cycles", "capacity %", "fade %/flight", "R %", "warning")


def _fmt(value: object) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if isinstance(value, float):
        return f"{value:.3g}" if abs(value) < 100 else f"{value:.0f}"
    return str(value)


@dataclass(frozen=True)
class LogbookView:
    """Everything the screen shows, read in one go."""

    path: Path
    flights: list[dict[str, Any]]  # `Logbook.flights` rows, at most MAX_ROWS
    packs: list[PackSummary]
    pack: str | None  # the pack whose trend is drawn
    points: list[dict[str, Any]]  # `pack_points` of that pack
    total: int  # flights in the logbook


def read_logbook(path: Path | None, filters: dict[str, str | None],
                 pack: str | None) -> LogbookView:
    """The logbook at `path` (None: the user's), in the worker thread."""
    from gcs.logbook.store import Logbook
    from gcs.logbook.trend import pack_points, pack_summaries

    with Logbook.open(path) as book:
        flights = book.flights(limit=MAX_ROWS, **filters)
        packs = pack_summaries(book)
        if pack is None and packs:
            pack = packs[0].name
        points = pack_points(book, pack) if pack else []
        return LogbookView(book.path, flights, packs, pack, points, book.count())


class LogbookScreen(EeppScreen):
    BINDINGS = [
        Binding("r", "refresh_logbook", "Refresh"),
        Binding("a", "open_in_analyse", "Open in Analyse"),
        Binding("t", "trend_of_flight", "Pack trend"),
    ]

    def compose(self) -> ComposeResult:
        yield Header()
        with Horizontal(id="logbook-filters", classes="row"):
            yield Label("pack", classes="key")
            yield Input(placeholder="any", id="lb-pack", classes="compact")
            yield Label("vehicle", classes="key")
            yield Input(placeholder="any", id="lb-vehicle", classes="compact")
            yield Label("since", classes="key")
            yield Input(placeholder="2026-05-01", id="lb-since", classes="compact")
        with Horizontal(id="logbook-body"):
            flights: DataTable[str] = DataTable(id="lb-flights", cursor_type="row",
                                                zebra_stripes=True)
            flights.border_title = "Flights"
            yield flights
            with Vertical(id="logbook-side"):
                packs: DataTable[str | int] = DataTable(id="lb-packs", cursor_type="row")
                packs.border_title = "Packs"
                yield packs
                yield TimePlot("capacity (Ah) per flight", id="lb-capacity")
                yield TimePlot("resistance (x nominal) per flight", id="lb-resistance")
        yield Static("reading the logbook…", id="lb-notes")
        yield Footer()

    def on_mount(self) -> None:
        self._data: LogbookView | None = None
        self._pack: str | None = None
        flights = self.query_one("#lb-flights", DataTable)
        flights.add_columns(*(title for _, title in FLIGHT_COLUMNS))
        self.query_one("#lb-packs", DataTable).add_columns(*PACK_COLUMNS)
        for table_id, width in (("#lb-flights", "2fr"), ("#logbook-side", "1fr")):
            self.query_one(table_id).styles.width = width
        self.action_refresh_logbook()

    def _path(self) -> Path | None:
        return self.app.session.logbook_path

    def _filters(self) -> dict[str, str | None]:
        value = {k: self.query_one(f"#lb-{k}", Input).value.strip() or None
                 for k in ("pack", "vehicle", "since")}  # fmt: skip
        return value

    def action_refresh_logbook(self) -> None:
        self._read(self._path(), self._filters(), self._pack)

    @on(Input.Submitted, "#lb-pack, #lb-vehicle, #lb-since")
    def _filter(self, event: Input.Submitted) -> None:
        if event.input.id == "lb-pack" and event.value.strip():
            self._pack = event.value.strip()
        self.action_refresh_logbook()

    @work(thread=True, exclusive=True, group="logbook")
    def _read(self, path: Path | None, filters: dict[str, str | None], pack: str | None) -> None:
        try:
            data = read_logbook(path, filters, pack)
        except UserError as exc:
            self.app.call_from_thread(self._failed, str(exc))
            return
        self.app.call_from_thread(self._show, data)

    def _failed(self, message: str) -> None:
        self.query_one("#lb-notes", Static).update(message)
        self.notify(message, title="Logbook", severity="error", timeout=10)

    def _show(self, data: LogbookView) -> None:
        self._data, self._pack = data, data.pack
        flights = self.query_one("#lb-flights", DataTable)
        flights.clear()
        for f in data.flights:
            flights.add_row(*(_fmt(f[k]) for k, _ in FLIGHT_COLUMNS), key=str(f["id"]))
        packs = self.query_one("#lb-packs", DataTable)
        packs.clear()
        for s in data.packs:
            d = s.as_dict()
            packs.add_row(s.name, s.flights, _fmt(s.cycles), _fmt(d["capacity_now_pct_of_baseline"]),
                          _fmt(d["capacity_slope_pct_per_flight"]),
                          _fmt(d["resistance_now_pct_of_baseline"]),
                          "; ".join(s.warnings) or "-", key=s.name)  # fmt: skip
        self._draw_trend(data.points)
        shown, total = len(data.flights), data.total
        warnings = [f"{s.name}: {w}" for s in data.packs for w in s.warnings]
        note = f"{shown} of {total} flights shown ({data.path})"
        if shown >= MAX_ROWS:
            note += f"; the first {MAX_ROWS} only: narrow the filters"
        self.query_one("#lb-notes", Static).update(" | ".join([note, *warnings]))
        for w in warnings:
            self.notify(w, title="Pack health", severity="warning", timeout=8)

    def _draw_trend(self, points: list[dict[str, Any]]) -> None:
        for key, widget_id, colour in (("capacity_ah", "#lb-capacity", "cyan"),
                                       ("resistance_factor", "#lb-resistance", "orange")):  # fmt: skip
            pts = [p for p in points if p[key] is not None]
            series = [Series(f"pack {self._pack}", [p["flight"] for p in pts],
                             [p[key] for p in pts], colour)] if pts else []  # fmt: skip
            plot = self.query_one(widget_id, TimePlot)
            plot.border_subtitle = f"pack {self._pack}" if self._pack else "no named pack"
            plot.set_series(series)

    @on(DataTable.RowSelected, "#lb-packs")
    def _pack_selected(self, event: DataTable.RowSelected) -> None:
        self._pack = str(event.row_key.value)
        self.action_refresh_logbook()

    def _selected_flight(self) -> dict[str, Any] | None:
        table = self.query_one("#lb-flights", DataTable)
        if not table.row_count:
            return None
        key = table.coordinate_to_cell_key(table.cursor_coordinate).row_key.value
        flights = self._data.flights if self._data is not None else []
        return next((f for f in flights if str(f["id"]) == key), None)

    def action_trend_of_flight(self) -> None:
        flight = self._selected_flight()
        if flight is None or not flight["pack"]:
            self.notify("select a flight of a named pack", severity="warning")
            return
        self._pack = flight["pack"]
        self.action_refresh_logbook()

    async def action_open_in_analyse(self) -> None:
        flight = self._selected_flight()
        if flight is None:
            self.notify("no flight selected", severity="warning")
            return
        path = Path(flight["path"])
        if not path.is_file():
            self.notify(f"{path}: the log is no longer there", title="Logbook", severity="error")
            return
        await self.app.switch_mode("analyse")
        screen = self.app.screen
        if isinstance(screen, AnalyseScreen):
            screen._chosen("a", path)
