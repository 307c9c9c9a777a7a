"""Battery figures out of MAVLink's BATTERY_STATUS and SYS_STATUS, for the live link and logs.

MAVLink marks what it does not know with sentinels (65535 for "no cell", -1 for "not
measured"), and PX4 SITL bends the rules: it sends the whole pack voltage in cell slot 0
and its "no current" -1 A as -100 cA. Decoding lives here once, so the live estimator and
post-flight analysis read a frame the same way.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pymavlink is imported by the callers (it reads MAVLINK20 at import)
    from pymavlink.dialects.v20.common import MAVLink_message

NO_CELL_MV = 65535
# MAVLink 2 splits a pack above 65.534 V over the slots, with 65534 in slot 0.
SPLIT_PACK_MV = 65534
# A single voltage slot above this is a whole-pack voltage (PX4 SITL style), not a cell.
MAX_CELL_V = 4.5
# Current values that mean "not measured": MAVLink's -1 cA and PX4's -1 A sent as -100 cA.
CURRENT_NOT_MEASURED_CA = (-1, -100)
UNKNOWN_TEMPERATURE_CDEG = 32767


@dataclass(frozen=True)
class BatteryFields:
    """One battery sample in SI units; None where the vehicle does not report the figure."""

    pack_voltage_v: float | None
    cell_voltages_v: tuple[float, ...] | None
    current_a: float | None
    remaining_pct: float | None
    consumed_mah: float | None
    consumed_j: float | None
    temperature_c: float | None
    note: str = ""


def current_from_centiamps(centiamps: int) -> float | None:
    return None if centiamps in CURRENT_NOT_MEASURED_CA else centiamps / 100.0


def _unless_negative(value: float, scale: float = 1.0) -> float | None:
    return None if value < 0 else value * scale


def battery_status_fields(msg: MAVLink_message) -> BatteryFields:
    """Decode a BATTERY_STATUS message (pymavlink object)."""
    voltages = list(msg.voltages)
    slots = [v for v in voltages if v != NO_CELL_MV]
    if len(slots) == len(voltages):  # cells 11-14 live in voltages_ext
        slots += [v for v in getattr(msg, "voltages_ext", ()) or () if v not in (0, NO_CELL_MV)]
    note = ""
    cells: tuple[float, ...] | None
    if voltages and voltages[0] == SPLIT_PACK_MV:
        cells = None
        pack: float | None = sum(v for v in slots if v != SPLIT_PACK_MV) / 1000.0 + 65.534
        note = "pack above 65.5 V split over the voltage slots (no per-cell voltages)"
    elif len(slots) == 1 and slots[0] / 1000.0 > MAX_CELL_V:
        cells, pack = None, slots[0] / 1000.0
        note = "slot 0 holds the whole pack voltage (no per-cell voltages)"
    elif slots:
        cells = tuple(v / 1000.0 for v in slots)
        pack = sum(cells)
    else:
        cells, pack = None, None
    temperature = getattr(msg, "temperature", UNKNOWN_TEMPERATURE_CDEG)
    return BatteryFields(
        pack_voltage_v=pack,
        cell_voltages_v=cells,
        current_a=current_from_centiamps(msg.current_battery),
        remaining_pct=_unless_negative(float(msg.battery_remaining)),
        consumed_mah=_unless_negative(float(msg.current_consumed)),
        consumed_j=_unless_negative(float(msg.energy_consumed), 100.0),  # hJ on the wire
        temperature_c=None if temperature == UNKNOWN_TEMPERATURE_CDEG else temperature / 100.0,
        note=note,
    )


def sys_status_fields(msg: MAVLink_message) -> BatteryFields:
    """Decode the battery part of a SYS_STATUS message: pack voltage only."""
    voltage_mv = msg.voltage_battery
    return BatteryFields(
        pack_voltage_v=None if voltage_mv in (0, NO_CELL_MV) else voltage_mv / 1000.0,
        cell_voltages_v=None,
        current_a=current_from_centiamps(msg.current_battery),
        remaining_pct=_unless_negative(float(msg.battery_remaining)),
        consumed_mah=None,
        consumed_j=None,
        temperature_c=None,
        note="SYS_STATUS only: pack voltage, no per-cell voltages",
    )
