"""Battery panel: each cell's voltage against its limits and its SOC with the 3σ band,
the pack's voltage, current, power, SOC, SOP against the present draw, time and energy
left against the rest of the mission, and the autopilot's own remaining % beside ours."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from rich.text import Text
from textual.widgets import Static

from gcs.live.state import FlightState
from gcs.tui.bars import band_bar, bar, within
from gcs.tui.text_rows import Rows

if TYPE_CHECKING:
    from battery.estimator import PackEstimate
    from battery.pack import PackSpec
    from gcs.link.events import Battery
    from gcs.live.estimator import LiveEstimate

BAR = 7
MODE_NAMES = {"per_cell": "per cell", "pack_voltage_only": "pack V only",
              "current_measured": "I measured", "voltage_only": "I estimated"}


def _duration(seconds: float | None) -> str:
    if seconds is None or not math.isfinite(seconds) or seconds < 0:
        return "-"
    minutes, secs = divmod(int(round(seconds)), 60)
    if minutes >= 60:
        return f"{minutes // 60}h{minutes % 60:02d}m"
    return f"{minutes}:{secs:02d}"


def _num(value: float | None, fmt: str, unit: str = "") -> str:
    if value is None or not math.isfinite(value):
        return "-"
    return f"{value:{fmt}}{unit}"


def _sigma(sigma3: float | None) -> str:
    """A 3-sigma in % in at most 4 characters (the cell rows are full)."""
    if sigma3 is None or not math.isfinite(sigma3):
        return "-"
    pct = 100 * sigma3
    return f"{pct:.1f}" if pct < 10 else f"{pct:.0f}"


def _voltage_style(fraction: float | None) -> str:
    if fraction is None:
        return "dim"
    return "red" if fraction < 0.1 or fraction > 1.0 else "yellow" if fraction < 0.3 else "green"


def render_battery(state: FlightState, spec: PackSpec | None = None) -> Text:
    """The panel's content for `state`; `spec` (a PackSpec) gives the cell limits."""
    battery, live = state.battery, state.estimate
    if battery is None:
        return Text("no battery telemetry yet", style="dim")
    est = live.estimate if live is not None else None
    cells = battery.cell_voltages_v
    cell_soc = list(est.cell_soc) if est is not None else []
    cell_sigma = list(est.cell_sigma) if est is not None else []
    count = len(cells) if cells else len(cell_soc)
    rows = Rows(key_width=2)
    rows.add("#", ("cell V range   SOC ±3σ %", "bold"))
    for i in range(count):
        volts = cells[i] if cells and i < len(cells) else None
        low = spec.v_min_v[i] if spec is not None and i < len(spec.v_min_v) else 3.0
        high = spec.v_max_v[i] if spec is not None and i < len(spec.v_max_v) else 4.2
        fraction = within(volts, low, high)
        soc = cell_soc[i] if i < len(cell_soc) else None
        sigma3 = 3 * cell_sigma[i] if i < len(cell_sigma) else None
        weakest = est is not None and est.weakest_cell == i
        style = _voltage_style(fraction)
        rows.add(f"{i + 1}{'*' if weakest else ' '}",
                 (f"{_num(volts, '.3f'):>5} ", style), (bar(fraction, BAR) + " ", style),
                 (band_bar(soc, sigma3, BAR), "cyan"),
                 f" {_num(None if soc is None else 100 * soc, '.1f')}"
                 f"±{_sigma(sigma3)}")
    pack = _pack_rows(state, battery, live, est)
    text = Text("\n").join([rows.text, pack.text])
    text.no_wrap, text.overflow = True, "ellipsis"
    return text


def _pack_rows(state: FlightState, battery: Battery, live: LiveEstimate | None,
               est: PackEstimate | None) -> Rows:
    rows = Rows(key_width=9)
    voltage = battery.pack_voltage_v
    if voltage is None and battery.cell_voltages_v:
        voltage = sum(battery.cell_voltages_v)
    power = state.power_w.values[-1] if len(state.power_w) else None
    current = "not measured" if battery.current_a is None else f"{battery.current_a:.1f} A"
    rows.add("pack", f"{_num(voltage, '.2f', ' V')}  {current}  {_num(power, '.0f', ' W')}")
    if est is None:
        rows.add("SOC", ("waiting for the estimator", "dim"))
    else:
        soc, sigma3 = 100 * float(est.soc), 300 * float(est.soc_sigma)
        style = "red" if soc < 15 else "yellow" if soc < 25 else "green"
        rows.add("SOC", (f"{soc:.1f} % ±{sigma3:.1f} (3σ)", style))
        sop = est.sop_power_w
        headroom = within(power, 0.0, sop) if sop and power is not None else None
        sop_style = "red" if headroom is not None and headroom > 0.8 else "green"
        rows.add("SOP, draw", (f"{_num(sop, '.0f', ' W')} {bar(headroom, 6)} "
                               f"{_num(power, '.0f', ' W')}", sop_style))
        modes = [MODE_NAMES.get(str(m), str(m)) for m in
                 (est.mode, est.current_mode) if m]
        if modes:
            rows.add("filter", (", ".join(modes), "dim"))
    remaining = live.remaining if live is not None else None
    time_left = live.flight_time_left_s if live is not None else None
    if remaining is not None:
        rows.add("time left", f"{_duration(time_left)}, mission "
                              f"{_duration(remaining.time_needed_s)}")
        available = remaining.energy_available_j
        reserve = remaining.reserve_pct
        style = "red" if remaining.will_make_it is False else (
            "yellow" if reserve is not None and reserve < 10 else "green")
        # SOC x capacity at rest, not what the pack can deliver under load before its weakest
        # cell's voltage floor: that is the decision panel's "usable", so it is named apart
        rows.add("stored", (f"{_num(None if available is None else available / 3600, '.1f')}"
                            f" Wh, mission {remaining.energy_needed_j / 3600:.1f} Wh", style))
        rows.add("at end", (_num(reserve, ".0f", " % of stored"), style))
    else:
        rows.add("time left", f"{_duration(time_left)} (no mission)")
    ours = None if est is None else 100 * float(est.soc)
    rows.add("autopilot", f"{_num(battery.remaining_pct, '.0f', ' %')} (ours "
                          f"{_num(ours, '.1f', ' %')})")
    if battery.note:
        rows.add("note", (battery.note, "dim"))
    return rows


class BatteryPanel(Static):
    # the border and padding are the app's `.panel` (app.tcss), as every panel's
    DEFAULT_CSS = """
    BatteryPanel { text-wrap: nowrap; text-overflow: ellipsis; }
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("no battery telemetry yet", **kwargs)
        self.add_class("panel")
        self.border_title = "Battery"
        self.spec: PackSpec | None = None
        self.updates = 0  # redraws with new data (the fly tests watch it move)
        self.shown_soc: float | None = None

    def show(self, state: FlightState) -> None:
        self.update(render_battery(state, self.spec), layout=False)  # fixed-size panel
        self.updates += 1
        if state.estimate is not None:
            self.shown_soc = float(state.estimate.soc)
