"""The app's screens reach the app as `EeppApp`: its session, its flight driver and its
workers are typed (Textual's own `self.app` is an `App[object]`)."""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

from textual.screen import Screen

if TYPE_CHECKING:  # the app imports the screens: no import of it at run time
    from gcs.tui.app import EeppApp


class EeppScreen(Screen[None]):
    """A screen of `EeppApp` (Plan, Fly, Analyse, Logbook)."""

    # Textual's typed handle, `app = textual.getters.app(EeppApp)`, needs the class when the
    # screen's class is made, before the app module (which imports the screens) has made it;
    # a property narrowing Textual's attribute is the same thing, checked by mypy.
    @property
    def app(self) -> EeppApp:  # type: ignore[override]
        return cast("EeppApp", super().app)


__all__ = ["EeppScreen"]
