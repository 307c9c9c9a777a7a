"""Warnings in colour: low SOC or reserve, small SOP headroom, imbalance, link, failsafe."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rich.text import Text
from textual.widgets import Static

from gcs.tui.alerts import Alert


def render_alerts(alerts: Sequence[Alert]) -> Text:
    if not alerts:
        return Text("no warnings", style="green")
    text = Text()
    for i, alert in enumerate(alerts):
        if i:
            text.append("\n")
        style = "bold red" if alert.level == "error" else "yellow"
        text.append(("✖ " if alert.level == "error" else "▲ ") + alert.text, style=style)
    return text


class WarningsPanel(Static):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("no warnings", **kwargs)
        self.add_class("panel")
        self.border_title = "Warnings"
        self._shown: tuple[Alert, ...] = ()

    def show(self, alerts: Sequence[Alert]) -> None:
        if tuple(alerts) != self._shown:  # its height follows the number of warnings
            self._shown = tuple(alerts)
            self.update(render_alerts(alerts))
