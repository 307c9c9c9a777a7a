"""A two-column comparison (SPP vs EEPP, or flight A vs flight B) with the difference in %.

Below 100 columns the table narrows (shorter labels and headers) so all four columns fit.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

from rich.text import Text
from textual import events
from textual.widgets import DataTable


class Row(Protocol):
    """A row: label, A, B and the difference, as text (`gcs.tui.figures.Figure`, or a
    verdict row of `gcs.tui.widgets.decision_plan`)."""

    def cells(self) -> tuple[str, str, str, str]: ...


WIDE = (22, 12, 12)  # label, A, B column widths (cell padding is part of the width)
NARROW = (16, 9, 9)
NARROW_BELOW = 100


class ComparisonTable(DataTable[str | Text]):
    # header and the rows of the Plan screen's comparison (five figures and three of the go /
    # no-go); the Analyse screen sizes its own
    DEFAULT_CSS = """
    ComparisonTable { height: 10; }
    """

    def __init__(self, a_name: str = "SPP", b_name: str = "EEPP", *, name: str | None = None,
                 id: str | None = None, classes: str | None = None, disabled: bool = False) -> None:
        super().__init__(cursor_type="none", zebra_stripes=True, cell_padding=0, name=name, id=id,
                         classes=classes, disabled=disabled)
        self._names = (a_name, b_name)
        self._figures: tuple[Row, ...] = ()
        self._narrow = False

    def on_mount(self) -> None:
        self._rebuild()

    def on_resize(self, event: events.Resize) -> None:
        narrow = self.app.size.width < NARROW_BELOW
        if narrow != self._narrow:
            self._narrow = narrow
            self._rebuild()

    def show(self, figures: Sequence[Row], a_name: str | None = None,
             b_name: str | None = None) -> None:
        self._names = (self._names[0] if a_name is None else a_name,
                       self._names[1] if b_name is None else b_name)
        self._figures = tuple(figures)
        self._rebuild()

    def _rebuild(self) -> None:
        label_w, a_w, b_w = NARROW if self._narrow else WIDE
        a_name, b_name = self._names
        short = max(len(a_name), len(b_name)) <= 5
        if b_name in ("", "-"):
            pct = ""  # one flight: nothing to compare with
        elif self._narrow:
            pct = f"Δ/{a_name} %" if short else "Δ/A %"
        else:
            pct = f"({a_name}-{b_name})/{a_name} %" if short else "(A-B)/A %"
        self.clear(columns=True)
        self.add_column(" ", width=label_w, key="label")
        self.add_column(Text(a_name[: a_w - 1].rjust(a_w - 1) + " "), width=a_w, key="a")
        self.add_column(Text(b_name[: b_w - 1].rjust(b_w - 1) + " "), width=b_w, key="b")
        pct_width = max(len(pct), 9) + 1
        self.add_column(Text(pct.rjust(pct_width - 1) + " "), width=pct_width, key="pct")
        for figure in self._figures:
            label, a, b, diff = figure.cells()
            if self._narrow:
                label = label.replace(" (", ", ").rstrip(")")
            self.add_row(" " + label[: label_w - 1], Text(a + " ", justify="right"),
                         Text(b + " ", justify="right"),
                         Text("" if not pct else diff + " ", justify="right"))
