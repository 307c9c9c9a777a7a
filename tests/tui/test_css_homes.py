"""One home for each widget's CSS: a widget's own look is its DEFAULT_CSS, app.tcss holds
the shared classes (`.panel`, `.compact`...) and the screens' layout (ids, screen states).
Checked on the stylesheets' text, so a rule added in the wrong place fails here rather than
as a layout that depends on which of two rules wins."""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re

from textual.widget import Widget

import gcs.tui.widgets
from tests.conftest import REPO

RULE = re.compile(r"([^{}]+)\{([^{}]*)\}")
COMMENT = re.compile(r"/\*.*?\*/", re.DOTALL)


def rules(css: str) -> list[tuple[list[str], dict[str, str]]]:
    """(selectors, {property: value}) of every rule."""
    out = []
    for selectors, body in RULE.findall(COMMENT.sub("", css)):
        props = {}
        for decl in body.split(";"):
            if ":" in decl:
                name, value = decl.split(":", 1)
                props[name.strip()] = " ".join(value.split())
        out.append(([s.strip() for s in selectors.split(",")], props))
    return out


def widget_classes() -> list[type[Widget]]:
    found = []
    for info in pkgutil.iter_modules(gcs.tui.widgets.__path__):
        module = importlib.import_module(f"gcs.tui.widgets.{info.name}")
        for _, cls in inspect.getmembers(module, inspect.isclass):
            if (issubclass(cls, Widget) and cls.__module__ == module.__name__
                    and "DEFAULT_CSS" in cls.__dict__):
                found.append(cls)
    return found


APP = rules((REPO / "gcs" / "tui" / "app.tcss").read_text(encoding="utf-8"))
PANEL = next(props for selectors, props in APP if selectors == [".panel"])


def test_the_checker_finds_the_widgets_and_the_panel_look() -> None:
    names = {cls.__name__ for cls in widget_classes()}
    assert {"BatteryPanel", "ComparisonTable", "TimePlot", "MapCanvas"} <= names
    assert {"border", "padding"} <= set(PANEL)


def test_no_property_of_a_widget_is_set_in_both_homes() -> None:
    clashes = []
    for cls in widget_classes():
        own = {p for selectors, props in rules(cls.DEFAULT_CSS) if cls.__name__ in selectors
               for p in props}
        for selectors, props in APP:
            if cls.__name__ in selectors:  # a bare type rule in app.tcss: the widget's look
                clashes += [f"{cls.__name__}.{p}" for p in set(props) & own]
    assert not clashes, f"set in DEFAULT_CSS and in app.tcss: {clashes}"


def test_no_widget_repeats_the_panel_look() -> None:
    """A panel takes the `.panel` class (as ConnectionPanel, VehiclePanel do)."""
    look = {k: PANEL[k] for k in ("border", "border-title-color", "padding")}
    copies = [cls.__name__ for cls in widget_classes() for _, props in rules(cls.DEFAULT_CSS)
              if {k: props.get(k) for k in look} == look]
    assert not copies, f"repeat app.tcss's .panel instead of taking the class: {copies}"
