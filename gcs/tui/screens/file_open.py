"""A small file-open dialog: a path field and a directory tree filtered by file type."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

from textual import on
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.screen import ModalScreen
from textual.widgets import Button, DirectoryTree, Input, Label


class _FilteredTree(DirectoryTree):
    def __init__(self, path: Path, suffixes: tuple[str, ...], **kwargs: Any) -> None:
        super().__init__(path, **kwargs)
        self._suffixes = suffixes

    def filter_paths(self, paths: Iterable[Path]) -> Iterable[Path]:
        return [
            p for p in paths
            if not p.name.startswith(".")
            and (p.is_dir() or not self._suffixes or p.suffix.lower() in self._suffixes)
        ]


class FileOpenScreen(ModalScreen[Path | None]):
    """Dismisses with the chosen path (not checked for readability: the caller reports)."""

    BINDINGS = [Binding("escape", "cancel", "Cancel")]

    def __init__(self, title: str, start: Path, suffixes: Iterable[str] = ()) -> None:
        super().__init__()
        self._title = title
        self._start = start if start.is_dir() else start.parent
        self._suffixes = tuple(s.lower() for s in suffixes)

    def compose(self) -> ComposeResult:
        with Vertical(id="dialog", classes="file-open"):
            kinds = ", ".join(self._suffixes) or "any file"
            yield Label(f"{self._title} ({kinds})", classes="dialog-title")
            yield Input(placeholder="path to a file", id="path")
            yield _FilteredTree(self._start, self._suffixes, id="tree")
            with Horizontal(classes="dialog-buttons"):
                yield Button("Open", variant="primary", id="open")
                yield Button("Cancel", id="cancel")

    def on_mount(self) -> None:
        self.query_one("#path", Input).focus()

    @on(DirectoryTree.FileSelected)
    def _picked(self, event: DirectoryTree.FileSelected) -> None:
        self.query_one("#path", Input).value = str(event.path)

    @on(Input.Submitted, "#path")
    @on(Button.Pressed, "#open")
    def _open(self) -> None:
        text = self.query_one("#path", Input).value.strip()
        if text:
            self.dismiss(Path(text).expanduser())

    @on(Button.Pressed, "#cancel")
    def action_cancel(self) -> None:
        self.dismiss(None)
