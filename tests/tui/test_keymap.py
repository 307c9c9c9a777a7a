"""The Fly screen's vehicle commands on the operator's own keys (keymap.toml in the per-user
config folder; tests/tui/conftest.py points XDG_CONFIG_HOME at tmp), and a bad file said
with its name and line while the default keys stay."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.live.driver import FlightDriver
from gcs.tui.app import EeppApp
from gcs.tui.keymap import FLY_COMMANDS, keymap_path, load_keymap
from gcs.tui.screens.confirm import ConfirmScreen
from gcs.tui.screens.fly import FlyScreen
from gcs.tui.session import Session
from tests.tui.helpers import messages, wait_for


def _write_keymap(text: str) -> Path:
    path = keymap_path()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path


def _app() -> EeppApp:
    return EeppApp(Session(), live=False, flight=FlightDriver(record=False))


async def _asks(pilot, app: EeppApp, key: str) -> bool:
    """Whether `key` on the Fly screen brings up arm's question (then answered no)."""
    await pilot.press(key)
    await pilot.pause(0.1)
    if not isinstance(app.screen, ConfirmScreen):
        return False
    await pilot.press("n")
    await wait_for(pilot, lambda: isinstance(app.screen, FlyScreen), what="the Fly screen back")
    return True


def test_the_keymap_lives_in_the_per_user_config_folder(tmp_path: Path) -> None:
    assert keymap_path() == tmp_path / "xdg-config" / "eepp-gcs" / "keymap.toml"
    assert load_keymap().keys == {} and load_keymap().problems == []  # no file: defaults
    assert {"fly.arm", "fly.start", "fly.hold", "fly.return", "fly.land"} <= set(FLY_COMMANDS)


async def test_a_remapped_key_commands_the_vehicle_and_shows_in_the_footer() -> None:
    _write_keymap('[keymap]\n"fly.arm" = "x"  # away from the start key\nfly.land = "f8"\n')
    app = _app()
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.press("f2")
        assert not messages(app, "error")
        assert await _asks(pilot, app, "x")  # arm asks first, as on its default key
        assert not await _asks(pilot, app, "a")
        keys = {b.binding.id: key for key, b in app.screen.active_bindings.items()}
        assert keys["fly.arm"] == "x" and keys["fly.land"] == "f8" and keys["fly.hold"] == "h"
        # the help panel's line for it: the id and the default key
        arm = next(b.binding for b in app.screen.active_bindings.values()
                   if b.binding.id == "fly.arm")
        assert arm.tooltip == "fly.arm, default a"


@pytest.mark.parametrize(("text", "where", "why"), [
    ('[keymap]\n"fly.arm" = "x"\n"fly.jump" = "j"\n', ":3:", "unknown command id 'fly.jump'"),
    ('[keymap]\n"fly.arm" = x\n', "", "not TOML: Invalid value (at line 2"),
    ('[keymap]\n\n"fly.hold" = "ctrl+"\n', ":3:", "is not a key"),
    ('[keys]\n"fly.arm" = "x"\n', ":1:", "unknown table or key 'keys'"),
    # Textual would take "s" from start without a word
    ('[keymap]\n"fly.arm" = "s"\n', ":2:", "fly.arm = 's' is also fly.start's key"),
    ('[keymap]\n"fly.hold" = "x"\n"fly.arm" = "f1"\n', ":3:", "'f1' is the app's own key"),
])
async def test_a_bad_keymap_is_said_with_its_line_and_the_defaults_stay(
        text: str, where: str, why: str) -> None:
    path = _write_keymap(text)
    app = _app()
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.press("f2")
        (error,) = messages(app, "error")
        assert error.startswith(f"Keymap: {path}{where}") and why in error, error
        assert "the default keys are used" in error
        assert await _asks(pilot, app, "a")  # arm kept its default key
        assert not await _asks(pilot, app, "x")

