"""The Plan screen's go / no-go (gcs.decision, as `eepp plan` judges the routes): the reserve
policy and the wind as fields, each route's verdict, and the comparison table's rows
(energy needed with its upper bound, usable energy's lower bound, GO / NO-GO)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from rich.text import Text
from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical
from textual.widgets import Input, Label, Static

from gcs.decision.go import DEFAULT_RESERVE_PCT, check_reserve
from gcs.decision.needed import CALM, Wind, parse_wind
from gcs.errors import UserError
from gcs.tui.plan_job import parse_number

if TYPE_CHECKING:
    from gcs.decision.go import GoDecision

ROUTES = ("spp", "eepp")


@dataclass(frozen=True)
class TextRow:
    """A comparison-table row of text (a verdict), without a difference in %."""

    label: str
    a: str
    b: str

    def cells(self) -> tuple[str, str, str, str]:
        return (self.label, self.a, self.b, "")


def go_rows(decisions: Mapping[str, GoDecision]) -> list[TextRow]:
    """The table's go / no-go rows, as `eepp plan` adds them to its table."""
    if not all(name in decisions for name in ROUTES):
        return []
    spp, eepp = decisions["spp"], decisions["eepp"]
    return [
        TextRow("needed ≤ (Wh)", f"{spp.needed.upper_wh:.2f}", f"{eepp.needed.upper_wh:.2f}"),
        TextRow("usable ≥ (Wh)", f"{spp.usable.lower_wh:.2f}", f"{eepp.usable.lower_wh:.2f}"),
        TextRow(f"go ({spp.reserve_pct:g} % kept)", spp.verdict, eepp.verdict),
    ]


def parse_policy(reserve_text: str, wind_text: str) -> tuple[float, Wind]:
    """The fields as (reserve %, wind); UserError naming the field (empty: 20 %, calm)."""
    reserve = parse_number(reserve_text, "reserve %")
    try:
        pct = DEFAULT_RESERVE_PCT if reserve is None else check_reserve(reserve)
        wind = parse_wind(wind_text) if wind_text.strip() else CALM
    except UserError as exc:  # the decision's own check, said with the field's name
        raise UserError(str(exc).replace("--reserve", "reserve %", 1).replace("--wind", "wind", 1)) from None
    return pct, wind


def wind_text(wind: Wind) -> str:
    """A wind as the field takes it (empty: calm)."""
    if wind.speed_mps == 0.0:
        return ""
    return f"{wind.speed_mps:g}" if wind.from_deg is None else f"{wind.speed_mps:g},{wind.from_deg:g}"


def render_verdicts(decisions: Mapping[str, GoDecision]) -> Text:
    """One line per route: GO / NO-GO and the margin (Wh to spare, or short)."""
    if not decisions:
        return Text("plan (p) to judge the routes", style="dim")
    text = Text(no_wrap=True, overflow="ellipsis")
    for i, name in enumerate(n for n in ROUTES if n in decisions):
        d = decisions[name]
        margin = d.margin_j / 3600.0
        if i:
            text.append("\n")
        text.append(f"{name.upper():<5}", style="bold")
        text.append(f"{d.verdict:<6}", style="bold green" if d.go else "bold red")
        text.append(f"{margin:.2f} Wh to spare" if d.go else f"{-margin:.2f} Wh short")
    return text


class GoPolicyPanel(Vertical):
    """Reserve and wind fields, and each route's verdict (the full reasons as its tooltip)."""

    def compose(self) -> ComposeResult:
        yield Horizontal(Label("reserve %", classes="key"),
                         Input(str(f"{DEFAULT_RESERVE_PCT:g}"), id="reserve", classes="compact"),
                         classes="row")
        yield Horizontal(Label("wind m/s", classes="key"),
                         Input(placeholder="calm, 5 or 5,270 (from °)", id="wind", classes="compact"),
                         classes="row")
        yield Static(render_verdicts({}), id="go-verdicts")

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.add_class("panel")
        self.border_title = "Go / no-go"

    def policy(self) -> tuple[float, Wind]:
        """The reserve % and the wind typed in; UserError naming the bad field."""
        return parse_policy(self.query_one("#reserve", Input).value,
                            self.query_one("#wind", Input).value)

    def fill(self, reserve_pct: float, wind: Wind) -> None:
        self.query_one("#reserve", Input).value = f"{reserve_pct:g}"
        self.query_one("#wind", Input).value = wind_text(wind)

    def show(self, decisions: Mapping[str, GoDecision]) -> None:
        verdicts = self.query_one("#go-verdicts", Static)
        verdicts.update(render_verdicts(decisions))
        verdicts.tooltip = "\n".join(f"{n.upper()} {decisions[n].reason}" for n in ROUTES
                                     if n in decisions) or None
