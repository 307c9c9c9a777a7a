"""Vehicle state: mode, armed, landed state, GPS, mission progress, altitude and speed."""

from __future__ import annotations

from typing import Any

from rich.text import Text
from textual.widgets import Static

from gcs.live.state import FlightState
from gcs.tui.text_rows import Rows

GPS_FIX = {0: "no GPS", 1: "no fix", 2: "2D", 3: "3D", 4: "DGPS", 5: "RTK float", 6: "RTK fixed"}


def render_vehicle(state: FlightState) -> Text:
    rows = Rows(key_width=8)
    armed = ("ARMED", "bold red") if state.armed else ("disarmed", "green")
    rows.add("mode", (state.mode, "bold"))
    rows.add("armed", armed, f"  {state.landed.replace('_', ' ')}")
    if state.gps_fix is None:
        gps = "-"
    else:
        gps = GPS_FIX.get(state.gps_fix, f"fix {state.gps_fix}")
        if state.satellites is not None:
            gps += f", {state.satellites} sats"
        if state.hdop is not None:
            gps += f", hdop {state.hdop:.1f}"
    rows.add("GPS", gps)
    if state.mission_total:
        current = min(state.mission_current or 0, state.mission_total)
        done = " (done)" if state.mission_finished else ""
        rows.add("mission", f"item {current}/{state.mission_total}{done}")
    else:
        rows.add("mission", "-")
    alt = "-" if state.alt_rel_m is None else f"{state.alt_rel_m:.1f} m"
    speed = "-" if state.groundspeed_mps is None else f"{state.groundspeed_mps:.1f} m/s"
    rows.add("alt, v", f"{alt}  {speed}")
    if state.status_texts:
        severity, text = state.status_texts[-1]
        style = "bold red" if severity <= 3 else "yellow" if severity == 4 else "dim"
        rows.add("vehicle", (text, style))
    else:
        rows.add("vehicle", ("-", "dim"))
    return rows.text


class VehiclePanel(Static):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("", **kwargs)
        self.add_class("panel")
        self.border_title = "Vehicle"

    def show(self, state: FlightState) -> None:
        self.update(render_vehicle(state), layout=False)  # always the same number of lines
