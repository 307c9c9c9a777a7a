"""The vehicle's parameters, served over the PARAM protocol with PX4 names and encoding.

Defaults are PX4's (v1.14-v1.15 parameter reference) except where the vehicle profile
decides (the flight parameters: `flight_params`, so the vehicle flies as the planner predicts
from the same profile; the pack) and COM_LOW_BAT_ACT, which PX4
ships as 0 (warn only): ours is 3 (return at the critical level, land at the emergency
level) so the battery failsafe can be exercised; set it to 0 for PX4's behaviour.
INT32 values travel bytewise in the float field, as PX4 sends them (MAVSDK decodes that
for a PX4 autopilot).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from planner.profile import FlightLimits
from planner.px4 import LAND_DETECTOR_S, takeoff_delay_s

INT32 = mavlink.MAV_PARAM_TYPE_INT32
REAL32 = mavlink.MAV_PARAM_TYPE_REAL32


@dataclass
class Param:
    name: str
    value: float
    kind: int


class ParamError(ValueError):
    pass


class Params:
    def __init__(self, defaults: dict[str, tuple[float, int]]) -> None:
        self._params = [Param(n, float(v), k) for n, (v, k) in defaults.items()]
        self._by_name = {p.name: p for p in self._params}

    def __getitem__(self, name: str) -> float:
        return self._by_name[name].value

    def __len__(self) -> int:
        return len(self._params)

    def index_of(self, name: str) -> int:
        return self._params.index(self._by_name[name])

    def at(self, index: int) -> Param | None:
        return self._params[index] if 0 <= index < len(self._params) else None

    def get(self, name: str) -> Param | None:
        return self._by_name.get(name)

    def set(self, name: str, value: float) -> Param:
        p = self._by_name.get(name)
        if p is None:
            raise ParamError(f"unknown parameter {name}")
        if not math.isfinite(value):
            raise ParamError(f"{name}: value must be finite")
        p.value = float(int(value)) if p.kind == INT32 else float(value)
        return p

    def set_from_wire(self, name: str, wire_value: float, wire_type: int) -> Param:
        p = self._by_name.get(name)
        if p is None:
            raise ParamError(f"unknown parameter {name}")
        if p.kind == INT32 and wire_type != REAL32:
            return self.set(name, decode_int(wire_value))
        return self.set(name, wire_value)


def encode(p: Param) -> float:
    """The float that goes into PARAM_VALUE.param_value."""
    if p.kind == INT32:
        return struct.unpack("<f", struct.pack("<i", int(p.value)))[0]
    return p.value


def decode_int(wire_value: float) -> int:
    return struct.unpack("<i", struct.pack("<f", wire_value))[0]


def flight_params(fl: FlightLimits) -> dict[str, float]:
    """PX4's flight parameters with the values that make PX4's flight tasks fly the way the
    profile's [flight] section says (planner.px4 reads them back the other way)."""
    alt1 = fl.descent_blend_alt_m or fl.climb_slow_alt_m or fl.slow_descent_alt_m
    ramp, spool = 0.0, fl.takeoff_delay_s
    if abs(fl.takeoff_delay_s - takeoff_delay_s(fl.climb_rate_mps, 3.0, 1.0)) < 0.05:
        ramp, spool = 3.0, 1.0  # PX4's defaults give this wait: fly their ramp
    return {
        "MPC_XY_CRUISE": fl.v_max_mps,
        "MPC_XY_VEL_MAX": fl.v_max_mps,
        "MPC_ACC_HOR": fl.a_max_mps2,
        # 0 = not jerk-limited (the paper's constant-acceleration ramps); PX4 itself needs >= 1
        "MPC_JERK_AUTO": fl.jerk_mps3,
        "MPC_XY_TRAJ_P": fl.corner_accel / fl.a_max_mps2,
        "NAV_ACC_RAD": fl.acceptance_radius_m,
        "NAV_MC_ALT_RAD": fl.alt_accept_m or 0.8,
        "MPC_TKO_SPEED": fl.climb_rate_mps,
        "MPC_TKO_RAMP_T": ramp,
        "COM_SPOOLUP_TIME": spool,
        "MPC_Z_V_AUTO_UP": fl.climb_fast_mps or fl.climb_rate_mps,
        "MPC_ACC_UP_MAX": fl.climb_accel_mps2 or 4.0,
        "MPC_Z_VEL_MAX_DN": fl.descent_fast_mps,
        "MPC_LAND_SPEED": fl.descent_rate_mps,
        "MPC_LAND_ALT1": max(alt1, fl.slow_descent_alt_m),
        "MPC_LAND_ALT2": fl.slow_descent_alt_m,
        "MPC_YAWRAUTO_MAX": fl.yaw_rate_dps,
        "COM_DISARM_LAND": max(fl.landed_delay_s - LAND_DETECTOR_S, 0.0) if fl.landed_delay_s > 0 else 2.0,
    }


def default_params(flight: FlightLimits, n_cells: int, capacity_mah: float) -> Params:
    f, i = REAL32, INT32
    fp = flight_params(flight)
    return Params({
        "MAV_SYS_ID": (1, i),
        "MAV_TYPE": (2, i),
        "SYS_AUTOSTART": (4001, i),
        "BAT_LOW_THR": (0.15, f),
        "BAT_CRIT_THR": (0.07, f),
        "BAT_EMERGEN_THR": (0.05, f),
        "COM_LOW_BAT_ACT": (3, i),
        "COM_DISARM_LAND": (fp["COM_DISARM_LAND"], f),
        "COM_SPOOLUP_TIME": (fp["COM_SPOOLUP_TIME"], f),
        "COM_DISARM_PRFLT": (10.0, f),
        "COM_ARM_WO_GPS": (0, i),
        "NAV_DLL_ACT": (0, i),
        "COM_DL_LOSS_T": (10, i),
        "GF_ACTION": (2, i),  # Hold: PX4's default, as PX4 SITL (SIH) answered PARAM_REQUEST_READ
        "NAV_ACC_RAD": (fp["NAV_ACC_RAD"], f),
        "NAV_MC_ALT_RAD": (fp["NAV_MC_ALT_RAD"], f),
        "MIS_TAKEOFF_ALT": (2.5, f),
        "RTL_RETURN_ALT": (60.0, f),
        "RTL_DESCEND_ALT": (30.0, f),
        "RTL_LAND_DELAY": (0.0, f),
        **{name: (fp[name], f) for name in (
            "MPC_XY_CRUISE", "MPC_XY_VEL_MAX", "MPC_ACC_HOR", "MPC_JERK_AUTO", "MPC_XY_TRAJ_P",
            "MPC_TKO_SPEED", "MPC_TKO_RAMP_T", "MPC_Z_V_AUTO_UP", "MPC_ACC_UP_MAX", "MPC_Z_VEL_MAX_DN",
            "MPC_LAND_SPEED", "MPC_LAND_ALT1", "MPC_LAND_ALT2", "MPC_YAWRAUTO_MAX")},
        "MPC_Z_VEL_MAX_UP": (max(3.0, fp["MPC_Z_V_AUTO_UP"]), f),
        "MPC_YAW_MODE": (0, i),
        "MPC_XY_ERR_MAX": (2.0, f),  # the trajectory's time stretch (sitl.navigator)
        # PX4's land detector has fixed stages (0.35 + 0.25 + 0.3 s, MulticopterLandDetector.h);
        # ours is one timer of their sum.
        "LNDMC_TRIG_TIME": (LAND_DETECTOR_S, f),
        "BAT1_N_CELLS": (n_cells, i),
        "BAT1_CAPACITY": (capacity_mah, f),
        "BAT1_V_CHARGED": (4.05, f),
        "BAT1_V_EMPTY": (3.6, f),
        # Drag fusion on: EKF2 estimates the wind and PX4 sends WIND_COV in flight. PX4's
        # default is 0 (no wind estimate, no WIND_COV without an airspeed sensor); set 0 for that.
        "EKF2_DRAG_CTRL": (1, i),
        "SIM_BAT_DRAIN": (60.0, f),
        "SIM_BAT_MIN_PCT": (50.0, f),
    })
