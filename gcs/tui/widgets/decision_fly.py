"""The Fly screen's decision (gcs.decision through the flight driver): the pre-arm go / no-go,
and in flight once a second the energy to finish the mission, to return home, to land here,
the usable energy with its lower bound, the point of no return ("in 1:20 at item 7", or
PAST it) and the recommended action; the auto-return toggle. The warnings it raises join
the Warnings panel's."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from rich.text import Text
from textual.app import ComposeResult
from textual.containers import Vertical
from textual.widgets import Checkbox, Static

from gcs.tui.alerts import Alert
from gcs.tui.text_rows import Rows

if TYPE_CHECKING:
    from gcs.decision.pnr import PnrStatus
    from gcs.live.driver import FlightDriver

WARN_AHEAD_S = 60.0  # the point of no return this close (and the mission short): a warning


def _wh(joules: float | None) -> str:
    return "-" if joules is None or not math.isfinite(joules) else f"{joules / 3600.0:.2f} Wh"


def _mmss(seconds: float) -> str:
    m, s = divmod(int(round(seconds)), 60)
    return f"{m}:{s:02d}"


def pnr_text(st: PnrStatus) -> str:
    """Where the point of no return is: ahead ('in 1:20 at item 7'), PAST, or none."""
    if st.crossed:
        return "PAST: returning home now leaves less than the reserve"
    if st.time_to_pnr_s is None:
        return "none before the end"
    return f"in {_mmss(st.time_to_pnr_s)} at item {st.pnr_item}"


def pnr_style(st: PnrStatus) -> str:
    """Red only when the reserve is at stake: past the point with a mission that cannot end
    with the reserve; yellow past it (home no longer, the mission's end still) or before it
    on a mission that cannot be finished; green otherwise."""
    if not st.can_finish:
        return "bold red" if st.crossed else "yellow"
    return "yellow" if st.crossed else "green"


def returning_text(returning_by: str) -> tuple[str, str]:
    """Which return flies: the priced way home (green), or the vehicle's RTL (yellow: its
    climb is not priced)."""
    from gcs.live.driver import PRICED_WAY_HOME

    return (f"flying {returning_by}", "green" if returning_by == PRICED_WAY_HOME else "yellow")


def render_compact(flight: FlightDriver) -> Text:
    """Two lines for a narrow terminal: the verdict and the point of no return, the action."""
    decision, st = flight.decision, flight.pnr
    text = Text(no_wrap=True, overflow="ellipsis")
    if decision is None:
        text.append("go/no-go: upload a planned route", style="dim")
        return text
    pre = decision.decision
    if pre is None:
        text.append(f"go/no-go before arming ({decision.reserve_pct:g} % reserve)", style="dim")
    else:
        text.append(pre.verdict, style="bold green" if pre.go else "bold red")
        text.append(f" {pre.margin_j / 3600.0:+.2f} Wh")
    if flight.returning_by is not None:
        what, style = returning_text(flight.returning_by)
        text.append(f"; {what}", style=style)
    if st is None:
        return text
    style = pnr_style(st)
    text.append("; PNR ")
    text.append(pnr_text(st).split(":")[0] if st.crossed else pnr_text(st), style=style)
    text.append("\n")
    text.append(st.action, style=style)
    return text


def render_decision(flight: FlightDriver) -> Text:
    """The panel's rows for the driver's decision, its last point-of-no-return update."""
    decision = flight.decision
    rows = Rows(key_width=9)
    if decision is None:
        rows.add("go/no-go", ("upload a planned route (F1: p, u) to judge it", "dim"))
        return rows.text
    pre = decision.decision
    if pre is None:
        rows.add("go/no-go", (f"judged before arming, {decision.reserve_pct:g} % reserve", "dim"))
    else:
        style = "bold green" if pre.go else "bold red"
        spare = pre.margin_j / 3600.0
        after = f"{spare:.2f} Wh to spare" if pre.go else f"{-spare:.2f} Wh short"
        overridden = " (overridden)" if not pre.go and (flight.state.armed or flight.state.flew) else ""
        rows.add("go/no-go", (pre.verdict, style), f" {after}{overridden}")
    rows.add("wind", (decision.wind_used.short(), "dim"))
    if flight.returning_by is not None:
        rows.add("return", returning_text(flight.returning_by))
    st = flight.pnr
    if st is None:
        rows.add("PNR", ("in flight, once a second", "dim"))
        return rows.text
    finish_style = "green" if st.can_finish else "red"
    rows.add("finish", (_wh(st.finish_j), finish_style),
             (" with the reserve" if st.can_finish else " reserve not kept", finish_style))
    here = "-" if not math.isfinite(st.land_here_j) else f"{st.land_here_j / 3600.0:.2f}"
    rows.add("home", f"{_wh(st.home_j)} (land here {here})")
    lower = "-" if not math.isfinite(st.usable_lower_j) else f"{st.usable_lower_j / 3600.0:.2f}"
    rows.add("usable", f"{_wh(flight.pnr_usable_j)}, ≥{lower} (3σ)")
    rows.add("reserve", _wh(st.reserve_j))
    style = pnr_style(st)
    rows.add("PNR", (pnr_text(st), style))
    rows.add("action", (st.action, style))
    return rows.text


def decision_alerts(st: PnrStatus | None) -> list[Alert]:
    """The point of no return as warnings: crossed (an error), or near with a mission that
    cannot be finished with the reserve (a warning), each with the recommended action. Past
    it with a mission that ends with the reserve kept is no alert: on a route that ends away
    from home the way home grows past the budget while finishing stays the right action
    (seen on PX4 SITL: "PAST the point of no return: continue", as an error, mid-flight)."""
    if st is None or st.can_finish:
        return []
    if st.crossed:
        return [Alert("pnr-crossed", "error", f"PAST the point of no return: {st.action}")]
    if not st.can_finish and st.time_to_pnr_s is not None and st.time_to_pnr_s <= WARN_AHEAD_S:
        return [Alert("pnr-ahead", "warning",
                      f"point of no return {pnr_text(st)}: {st.action}")]
    return []


class DecisionPanel(Vertical):
    """Go / no-go and point of no return, and the auto-return toggle (the screen asks the
    app to set it, which confirms first; the box then follows the driver)."""

    DEFAULT_CSS = """
    DecisionPanel #decision-rows { text-wrap: nowrap; text-overflow: ellipsis; }
    """

    def compose(self) -> ComposeResult:
        yield Static(Text("no decision yet", style="dim"), id="decision-rows")
        yield Checkbox("auto-return at PNR (ctrl+g)", id="auto-return", classes="compact")

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.add_class("panel")
        self.border_title = "Go / no-go, point of no return"
        self._shown: Any = None
        self._lines = 0
        self.compact = False  # a narrow terminal: two lines (the fly screen sets it)

    def show(self, flight: FlightDriver) -> None:
        key = (id(flight.decision), (flight.decision.decision if flight.decision is not None else None), flight.pnr,
               flight.pnr_usable_j, flight.state.armed, flight.state.flew, flight.returning_by, self.compact)
        if key != self._shown:  # redrawn when the decision moved, not 5 times a second
            self._shown = key
            render = render_compact if self.compact else render_decision
            text = render(flight)
            lines = text.plain.count("\n") + 1  # its rows never wrap: the height
            # a new layout of the whole screen (76 ms of CPU on the Fly screen) only when the
            # height changed: the point of no return moves once a second in flight
            self.query_one("#decision-rows", Static).update(text, layout=lines != self._lines)
            self._lines = lines
        box = self.query_one("#auto-return", Checkbox)
        if box.value != flight.auto_return:  # the driver's, once the operator confirmed
            with box.prevent(Checkbox.Changed):
                box.value = flight.auto_return
