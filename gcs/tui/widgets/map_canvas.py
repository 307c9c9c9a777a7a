"""The map at braille resolution: obstacles, buffers, roadmap, routes, vehicle, trail.

Clicking posts `MapCanvas.Picked` with the ENU point under the mouse (the plan screen uses
it to set takeoff or landing).
"""

from __future__ import annotations

from typing import Any

from rich.console import Group
from textual import events
from textual.message import Message
from textual.reactive import reactive
from textual.widget import Widget

from gcs.tui.braille import BrailleCanvas
from gcs.tui.map_view import MapScene, Viewport, draw_moving, draw_static


class MapCanvas(Widget):
    DEFAULT_CSS = """
    MapCanvas { width: 1fr; height: 1fr; min-height: 6; }
    """

    show_roadmap: reactive[bool] = reactive(True)

    class Picked(Message):
        def __init__(self, x_m: float, y_m: float) -> None:
            super().__init__()
            self.x_m = x_m
            self.y_m = y_m

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._scene = MapScene()
        self._viewport: Viewport | None = None
        self._pick: tuple[float, float] | None = None
        # the static layer is drawn once per size and scene, the trail on a copy of it
        self._static: tuple[tuple[object, ...], BrailleCanvas, Viewport] | None = None

    @property
    def scene(self) -> MapScene:
        return self._scene

    def set_scene(self, scene: MapScene) -> None:
        self._scene = scene
        self.refresh()

    def set_pick(self, point: tuple[float, float] | None) -> None:
        self._pick = point
        self.refresh()

    def watch_show_roadmap(self) -> None:
        self.refresh()

    def render(self) -> Group:
        width, height = self.content_size
        scene = self._scene
        key = (width, height, self.show_roadmap, *(tuple(map(id, layer)) for layer in (
               scene.obstacles, scene.buffers, scene.roadmap, scene.routes.values())),
               id(scene.boundary), id(scene.mission), scene.chosen, scene.takeoff, scene.landing, scene.extent())
        if self._static is None or self._static[0] != key:
            base = BrailleCanvas(width, height)
            self._static = (key, base, draw_static(base, scene, self.show_roadmap))
        _, base, self._viewport = self._static
        canvas = base.copy()
        draw_moving(canvas, scene, self._viewport, self._pick)
        return Group(*canvas.render())

    def on_click(self, event: events.Click) -> None:
        if self._viewport is None:
            return
        offset = event.get_content_offset(self)
        if offset is None:
            return
        x_m, y_m = self._viewport.cell_to_world(offset.x, offset.y)
        self.post_message(self.Picked(x_m, y_m))
