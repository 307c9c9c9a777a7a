"""Whether the flight is being recorded, and into which file."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rich.text import Text
from textual.widgets import Static


class RecordingIndicator(Static):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("", **kwargs)
        self._shown: object = ...
        self.show(None)

    def show(self, path: Path | None) -> None:
        if path == self._shown:
            return
        self._shown = path
        if path is None:
            self.update(Text("○ not recording", style="dim"))
        else:
            self.update(Text.assemble(("● REC ", "bold red"), path.name))
