"""A yes/no question before an action that moves the vehicle (or overrides a NO-GO)."""

from __future__ import annotations

from textual import on
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.screen import ModalScreen
from textual.widgets import Button, Label


class ConfirmScreen(ModalScreen[bool]):
    BINDINGS = [
        Binding("y", "answer(True)", "Yes"),
        Binding("n,escape", "answer(False)", "No"),
    ]
    # "No" has the focus (Enter declines); by Textual when the screen is shown, so an answer
    # typed before it has finished mounting (s then y at once) finds nothing missing
    AUTO_FOCUS = "#no"

    def __init__(self, question: str, *, yes_label: str = "Yes", detail: str = "",
                 danger: bool = False) -> None:
        """`detail`: the facts behind the question (a NO-GO's reason), under it; `danger`:
        a yes that goes against the ground station's advice (an override), in red."""
        super().__init__()
        self._question = question
        self._yes_label = yes_label
        self._detail = detail
        self._danger = danger

    def compose(self) -> ComposeResult:
        with Vertical(id="dialog", classes="confirm wide" if self._detail else "confirm"):
            yield Label(self._question, classes="dialog-title")
            if self._detail:
                yield Label(self._detail, classes="dialog-detail")
            with Horizontal(classes="dialog-buttons"):
                yield Button(f"{self._yes_label} (y)", variant="error" if self._danger else "warning",
                             id="yes")
                yield Button("No (n)", id="no")

    @on(Button.Pressed)
    def _pressed(self, event: Button.Pressed) -> None:
        self.dismiss(event.button.id == "yes")

    def action_answer(self, value: bool) -> None:
        self.dismiss(value)
