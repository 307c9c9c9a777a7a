"""The screens reach the app as `EeppApp` (its session and flight driver typed for mypy),
through one base class, not as Textual's `App[object]`."""

from __future__ import annotations

import typing

from gcs.tui.app import EeppApp
from gcs.tui.screens.base import EeppScreen


def test_every_mode_screen_has_the_typed_app_handle() -> None:
    # the annotation names the app only for type checkers (the app imports the screens)
    hints = typing.get_type_hints(EeppScreen.app.fget, localns={"EeppApp": EeppApp})
    assert hints["return"] is EeppApp
    for mode, screen in EeppApp.MODES.items():
        assert issubclass(screen, EeppScreen), mode
