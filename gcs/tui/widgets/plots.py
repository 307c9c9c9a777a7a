"""Time plots (textual-plotext): the fly screen's live voltage/current/SOC/SOP and the
analyse screen's recorded ones. Data in, one redraw; no clocks of their own."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from textual.app import ComposeResult
from textual.containers import Grid
from textual_plotext import PlotextPlot

from gcs.tui.series import MAX_POINTS, Series, decimate  # the plain data, also for screens

__all__ = ["MAX_POINTS", "PlotGrid", "Series", "TimePlot", "decimate"]


class TimePlot(PlotextPlot):
    DEFAULT_CSS = """
    TimePlot {
        height: 1fr; width: 1fr; min-height: 5;
        border: round $primary 30%; border-title-color: $text-accent;
    }
    """

    def __init__(self, title: str, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.border_title = title
        self._series: tuple[Series, ...] = ()

    def on_mount(self) -> None:
        super().on_mount()
        self._draw()

    def set_series(self, series: Sequence[Series]) -> None:
        self._series = tuple(series)
        self._draw()

    def _draw(self) -> None:
        plt = self.plt
        plt.clear_data()
        plt.clear_figure()
        drawn = False
        for s in self._series:
            if len(s.t_s) == 0:
                continue
            t_s, values = decimate(s.t_s, s.values)
            plt.plot(t_s, values, color=s.color, marker="braille")
            drawn = True
        if not drawn:
            plt.xlim(0, 1)
            plt.ylim(0, 1)
        self.refresh()


class PlotGrid(Grid):
    """Named time plots in a 2-column grid; the titles say which colour is which."""

    DEFAULT_CSS = """
    PlotGrid { grid-size: 2; grid-gutter: 0 0; height: 1fr; }
    """

    def __init__(self, titles: Mapping[str, str], **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._titles = dict(titles)

    def compose(self) -> ComposeResult:
        for key, title in self._titles.items():
            yield TimePlot(title, id=f"plot-{key}")

    def show(self, data: Mapping[str, Sequence[Series]]) -> None:
        for key, series in data.items():
            self.query_one(f"#plot-{key}", TimePlot).set_series(series)
