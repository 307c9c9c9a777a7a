"""Connection: the URL to connect to, the link's state, heartbeat age and link quality."""

from __future__ import annotations

from rich.text import Text
from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical
from textual.widgets import Button, Input, Static

from gcs.live.state import FlightState

DEFAULT_URL = "udpin://0.0.0.0:14540"
_STATE_STYLE = {"connected": "green", "lost": "bold red", "connecting": "yellow"}


def describe_link(state: FlightState) -> Text:
    """Two lines, always (the panel keeps its height)."""
    text = Text()
    text.append(state.link_state, style=_STATE_STYLE.get(state.link_state, "dim"))
    if state.link_state in ("connected", "lost"):
        age = state.heartbeat_age_s
        text.append(f"  heartbeat {age:.1f} s ago" if age is not None else "  no heartbeat")
        quality = max(0.0, 100.0 - state.loss_pct)
        style = "green" if quality > 95 else "yellow" if quality > 80 else "red"
        text.append("\nlink ")
        text.append(f"{quality:.0f} %", style=style)
        text.append(f" ({state.loss_pct:.1f} % lost)")
    else:
        text.append("\n")
    return text


class ConnectionPanel(Vertical):
    DEFAULT_CSS = """
    ConnectionPanel { height: auto; }
    ConnectionPanel #link-state { text-wrap: nowrap; text-overflow: ellipsis; }
    ConnectionPanel Horizontal { height: 1; }
    ConnectionPanel #connect { margin: 0 0 0 1; }
    """

    def compose(self) -> ComposeResult:
        with Horizontal():  # one row: a Fly screen at 80x24 has none to spare
            yield Input(value=DEFAULT_URL, id="url", classes="compact")
            yield Button("Connect", id="connect", classes="small")
        yield Static("not connected\n", id="link-state")

    def on_mount(self) -> None:
        self.add_class("panel")
        self.border_title = "Connection"

    @property
    def url(self) -> str:
        return self.query_one("#url", Input).value.strip()

    def set_url(self, url: str) -> None:
        self.query_one("#url", Input).value = url

    def show(self, state: FlightState) -> None:
        self.query_one("#link-state", Static).update(describe_link(state), layout=False)
