"""The app shell: screens by key, by the command palette and by mouse; quitting."""

from __future__ import annotations

from gcs.tui.app import EeppApp
from gcs.tui.screens.analyse import AnalyseScreen
from gcs.tui.screens.confirm import ConfirmScreen
from gcs.tui.screens.fly import FlyScreen
from gcs.tui.screens.plan import PlanScreen
from gcs.tui.session import Session
from tests.tui.helpers import click_shown, wait_for


async def test_function_keys_switch_screens_and_the_footer_lists_keys() -> None:
    app = EeppApp(Session(), live=False)
    async with app.run_test(size=(120, 40)) as pilot:
        assert isinstance(app.screen, PlanScreen)
        await pilot.press("f2")
        assert isinstance(app.screen, FlyScreen)
        await pilot.press("f3")
        assert isinstance(app.screen, AnalyseScreen)
        await pilot.press("f1")
        assert isinstance(app.screen, PlanScreen)
        await pilot.pause()
        shown = {key.key for key in app.screen.query("FooterKey")}
        assert {"o", "p", "x", "u", "f1", "f2", "f3"} <= shown


async def test_command_palette_opens_a_screen() -> None:
    app = EeppApp(Session(), live=False)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.press("ctrl+p")
        await pilot.pause(0.3)
        await pilot.press(*"Analyse screen")
        await pilot.pause(0.5)
        await pilot.press("enter")
        await wait_for(pilot, lambda: isinstance(app.screen, AnalyseScreen), what="analyse")


async def test_mouse_clicks_buttons_and_escape_leaves_a_field() -> None:
    app = EeppApp(Session(), live=False)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.press("f2")
        await click_shown(pilot, "#act-arm")
        await wait_for(pilot, lambda: isinstance(app.screen, ConfirmScreen), what="the question")
        await click_shown(pilot, "#no")
        await wait_for(pilot, lambda: isinstance(app.screen, FlyScreen), what="back")
        await click_shown(pilot, "#url")
        assert app.focused is not None and app.focused.id == "url"
        await pilot.press("escape")
        assert app.focused is None
        await pilot.press("a")  # a screen key again, not a letter in the field
        await wait_for(pilot, lambda: isinstance(app.screen, ConfirmScreen), what="the question")
        await pilot.press("escape")


async def test_quit_key_ends_the_app() -> None:
    app = EeppApp(Session(), live=False)
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.press("ctrl+q")
        await pilot.pause()
    assert app.return_value == 0
