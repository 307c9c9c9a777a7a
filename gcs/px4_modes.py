"""PX4 flight mode names: the one table the live decoder and the log readers share.

Names are PX4's own (as QGroundControl shows them): "POSCTL", "AUTO.MISSION",
"AUTO.LOITER", "AUTO.RTL", "AUTO.LAND", ... HEARTBEAT's `custom_mode` carries the main mode
in bits 16-23 and, for AUTO, the sub mode in bits 24-31 (PX4 src/modules/commander/
px4_custom_mode.h); a PX4 .ulg's `vehicle_status.nav_state` numbers the same modes
differently (PX4 msg/VehicleStatus.msg), so it maps onto the same names here.
"""

from __future__ import annotations

MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1

PX4_MAIN_MODES = {
    1: "MANUAL",
    2: "ALTCTL",
    3: "POSCTL",
    4: "AUTO",
    5: "ACRO",
    6: "OFFBOARD",
    7: "STABILIZED",
    8: "RATTITUDE",
    9: "TERMINATION",
}
PX4_AUTO_SUB_MODES = {
    1: "READY",
    2: "TAKEOFF",
    3: "LOITER",
    4: "MISSION",
    5: "RTL",
    6: "LAND",
    8: "FOLLOW_TARGET",
    9: "PRECLAND",
    10: "VTOL_TAKEOFF",
}
AUTO = 4

# vehicle_status.nav_state (ULog) -> the same names as the HEARTBEAT modes above.
NAV_STATE_NAMES = {
    0: "MANUAL",
    1: "ALTCTL",
    2: "POSCTL",
    3: "AUTO.MISSION",
    4: "AUTO.LOITER",
    5: "AUTO.RTL",
    10: "ACRO",
    12: "DESCEND",
    13: "TERMINATION",
    14: "OFFBOARD",
    15: "STABILIZED",
    17: "AUTO.TAKEOFF",
    18: "AUTO.LAND",
    19: "AUTO.FOLLOW_TARGET",
    20: "AUTO.PRECLAND",
    21: "ORBIT",
    22: "AUTO.VTOL_TAKEOFF",
}


def px4_mode_name(base_mode: int, custom_mode: int) -> str:
    """The mode a PX4 HEARTBEAT reports, e.g. "AUTO.MISSION"; "UNKNOWN" without a custom mode."""
    if not base_mode & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return "UNKNOWN"
    main = (custom_mode >> 16) & 0xFF
    sub = (custom_mode >> 24) & 0xFF
    if main == AUTO:
        return f"AUTO.{PX4_AUTO_SUB_MODES.get(sub, f'SUB{sub}')}"
    return PX4_MAIN_MODES.get(main, f"MAIN{main}")


def nav_state_name(nav_state: int) -> str:
    """A PX4 ULog `vehicle_status.nav_state` under the same name as its HEARTBEAT mode."""
    return NAV_STATE_NAMES.get(nav_state, f"NAV_STATE{nav_state}")
