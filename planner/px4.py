"""How PX4 flies a mission, from the vehicle's own parameters.

A ground station reads these parameters over MAVLink before the flight (PARAM_REQUEST_READ)
and predicts with the flight limits `flight_limits_from_px4` builds from them, so the
prediction follows the vehicle's tuning instead of the profile's assumptions.

Where each number acts in PX4 (PX4-Autopilot at the commit of ../shared/px4-sitl/README.md,
02e73e3b6f4826a376d0805ee12e30b7538ada99; read, not copied):

- MPC_XY_CRUISE: the mission's speed unless a DO_CHANGE_SPEED sets another, capped by
  MPC_XY_VEL_MAX (FlightTaskAuto::_evaluateTriplets).
- MPC_ACC_HOR, MPC_JERK_AUTO: the horizontal trajectory's acceleration and jerk limits
  (FlightTaskAuto::_updateTrajConstraints -> PositionSmoothing / VelocitySmoothing), and the
  braking law v^2 + (4 a^2 / j) v = 2 a d + v_f^2 (math::trajectory::computeMaxSpeedFromDistance,
  src/lib/mathlib/math/TrajMath.hpp).
- MPC_XY_TRAJ_P: scales MPC_ACC_HOR into the lateral acceleration of the corner speed
  (TrajectoryConstraints.hpp computeStartXYSpeedFromWaypoints -> computeMaxSpeedInWaypoint).
- NAV_ACC_RAD: the waypoint acceptance radius when an item gives none (navigator
  mission_block.cpp), and the tangent length of the corner circle; NAV_MC_ALT_RAD: the
  altitude acceptance (a take-off is done this close to its altitude).
- MPC_TKO_SPEED below MPC_LAND_ALT1, then MPC_Z_V_AUTO_UP, with MPC_ACC_UP_MAX: the climb
  (FlightTaskAuto::_updateTrajConstraints); MPC_TKO_RAMP_T and COM_SPOOLUP_TIME: the take-off
  ramp after arming (the trajectory restarts at 0.7 m/s downwards, FlightTaskAuto::reActivate).
- MPC_Z_VEL_MAX_DN above MPC_LAND_ALT1, blending to MPC_LAND_SPEED at MPC_LAND_ALT2, then
  MPC_LAND_SPEED to the ground (FlightTaskAuto::_prepareLandSetpoints).
- COM_DISARM_LAND after the land detector's three stages (ground contact 0.35 s, maybe landed
  0.25 s, landed 0.3 s: MulticopterLandDetector.h): touchdown to disarmed.
- MPC_YAWRAUTO_MAX: the yaw rate; MPC_YAW_MODE 4 ("yaw first") would add a wait at every
  turn, which is not modelled (the default, 0, flies while it yaws).
"""

from __future__ import annotations

from dataclasses import fields, replace
from typing import Any

from planner.errors import PlanError
from planner.profile import FlightLimits, VehicleProfile

# Stages of PX4's multicopter land detector, seconds (MulticopterLandDetector.h).
LAND_DETECTOR_S = 0.35 + 0.25 + 0.3
# FlightTaskAuto::reActivate restarts the vertical trajectory at 0.7 m/s downwards.
TAKEOFF_START_DOWN_MPS = 0.7

PX4_FLIGHT_PARAMETERS: tuple[str, ...] = (
    "MPC_XY_CRUISE", "MPC_XY_VEL_MAX", "MPC_ACC_HOR", "MPC_JERK_AUTO", "MPC_XY_TRAJ_P",
    "NAV_ACC_RAD", "NAV_MC_ALT_RAD", "MPC_TKO_SPEED", "MPC_TKO_RAMP_T", "COM_SPOOLUP_TIME",
    "MPC_Z_V_AUTO_UP", "MPC_ACC_UP_MAX", "MPC_Z_VEL_MAX_DN", "MPC_LAND_SPEED", "MPC_LAND_ALT1",
    "MPC_LAND_ALT2", "MPC_YAWRAUTO_MAX", "COM_DISARM_LAND",
)

# PX4's defaults for a multicopter, as PX4 SITL (SIH quadrotor) reports them at boot.
PX4_DEFAULTS: dict[str, float] = {
    "MPC_XY_CRUISE": 5.0, "MPC_XY_VEL_MAX": 12.0, "MPC_ACC_HOR": 3.0, "MPC_JERK_AUTO": 4.0,
    "MPC_XY_TRAJ_P": 0.5, "NAV_ACC_RAD": 2.0, "NAV_MC_ALT_RAD": 0.8, "MPC_TKO_SPEED": 1.5,
    "MPC_TKO_RAMP_T": 3.0, "COM_SPOOLUP_TIME": 1.0, "MPC_Z_V_AUTO_UP": 3.0, "MPC_ACC_UP_MAX": 4.0,
    "MPC_Z_VEL_MAX_DN": 1.5, "MPC_LAND_SPEED": 0.7, "MPC_LAND_ALT1": 10.0, "MPC_LAND_ALT2": 5.0,
    "MPC_YAWRAUTO_MAX": 60.0, "COM_DISARM_LAND": 2.0,
}


def takeoff_delay_s(tko_speed: float, ramp_s: float, spoolup_s: float) -> float:
    """Arming to climbing at full take-off speed, as time lost against climbing at it at once:
    the spool-up, then the ramp from 0.7 m/s down to MPC_TKO_SPEED up at MPC_TKO_SPEED / ramp."""
    if tko_speed <= 0:
        return spoolup_s
    accel = tko_speed / ramp_s if ramp_s > 0 else float("inf")
    duration = (tko_speed + TAKEOFF_START_DOWN_MPS) / accel if ramp_s > 0 else 0.0
    climbed = 0.5 * (tko_speed - TAKEOFF_START_DOWN_MPS) * duration
    return spoolup_s + duration - climbed / tko_speed


def flight_limits_from_px4(params: dict[str, float], base: FlightLimits) -> tuple[FlightLimits, dict[str, float]]:
    """Flight limits for predicting a PX4 vehicle's mission from its parameter values.

    `params`: name -> value as read over MAVLink (any subset; others are ignored). A name of
    PX4_FLIGHT_PARAMETERS that is missing falls back to PX4's default (PX4_DEFAULTS); the
    safety radius, cruise altitude and v_min stay the base profile's (they are the planner's,
    not the vehicle's). Returns the limits and `used`: every parameter the limits came from,
    with its value (read or default)."""
    used: dict[str, float] = {}
    for name in PX4_FLIGHT_PARAMETERS:
        value = params.get(name, PX4_DEFAULTS[name])
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise PlanError(f"PX4 parameter {name}: {value!r} is not a number") from None
        if not value == value or value in (float("inf"), float("-inf")):
            raise PlanError(f"PX4 parameter {name}: {value} is not finite")
        used[name] = value
    p = used
    for name in ("MPC_XY_CRUISE", "MPC_ACC_HOR", "MPC_JERK_AUTO", "NAV_ACC_RAD", "MPC_TKO_SPEED",
                 "MPC_Z_V_AUTO_UP", "MPC_Z_VEL_MAX_DN", "MPC_LAND_SPEED", "MPC_YAWRAUTO_MAX"):
        if p[name] <= 0:
            raise PlanError(f"PX4 parameter {name} = {p[name]:g}: must be positive to predict a flight")
    changes: dict[str, Any] = {
        "trajectory": "px4",
        "corner_speed_rule": "fillet",
        "v_max_mps": min(p["MPC_XY_CRUISE"], p["MPC_XY_VEL_MAX"]) if p["MPC_XY_VEL_MAX"] > 0 else p["MPC_XY_CRUISE"],
        "a_max_mps2": p["MPC_ACC_HOR"],
        "jerk_mps3": p["MPC_JERK_AUTO"],
        "corner_accel_mps2": max(p["MPC_XY_TRAJ_P"], 0.0) * p["MPC_ACC_HOR"],
        "acceptance_radius_m": p["NAV_ACC_RAD"],
        "alt_accept_m": max(p["NAV_MC_ALT_RAD"], 0.0),
        "climb_rate_mps": p["MPC_TKO_SPEED"],
        "climb_fast_mps": p["MPC_Z_V_AUTO_UP"],
        "climb_slow_alt_m": max(p["MPC_LAND_ALT1"], 0.0),
        "climb_accel_mps2": max(p["MPC_ACC_UP_MAX"], 0.0),
        "descent_fast_mps": p["MPC_Z_VEL_MAX_DN"],
        "descent_blend_alt_m": max(p["MPC_LAND_ALT1"], p["MPC_LAND_ALT2"], 0.0),
        "slow_descent_alt_m": max(p["MPC_LAND_ALT2"], 0.0),
        "descent_rate_mps": p["MPC_LAND_SPEED"],
        "yaw_rate_dps": p["MPC_YAWRAUTO_MAX"],
        "takeoff_delay_s": takeoff_delay_s(p["MPC_TKO_SPEED"], max(p["MPC_TKO_RAMP_T"], 0.0),
                                           max(p["COM_SPOOLUP_TIME"], 0.0)),
        "landed_delay_s": LAND_DETECTOR_S + max(p["COM_DISARM_LAND"], 0.0),
    }
    if changes["v_max_mps"] <= base.v_min_mps:
        raise PlanError(f"PX4 cruise speed {changes['v_max_mps']:g} m/s is not above v_min {base.v_min_mps:g} m/s")
    known = {f.name for f in fields(FlightLimits)}
    assert set(changes) <= known
    return replace(base, **changes), used


def px4_default_limits(base: FlightLimits) -> FlightLimits:
    """The flight limits of a PX4 vehicle at PX4's default parameters."""
    return flight_limits_from_px4({}, base)[0]


def profile_from_px4(params: dict[str, float], profile: VehicleProfile) -> tuple[VehicleProfile, dict[str, float]]:
    """`profile` with its flight limits taken from PX4 parameter values (validated), and `used`."""
    limits, used = flight_limits_from_px4(params, profile.flight)
    return profile.with_flight(**{f.name: getattr(limits, f.name) for f in fields(FlightLimits)}), used
