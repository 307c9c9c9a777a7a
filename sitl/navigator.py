"""Setpoint generation as PX4's flight tasks do it: straight legs, holding, landing.

Each task turns the vehicle state into a controller `Setpoint` every physics step and says
when it is done. A leg follows PX4's auto flight task (PX4-Autopilot 02e73e3b, the commit of
../shared/px4-sitl/README.md; read, not copied):
- the speed target along the leg is min(cruise, the speed from which it can still slow to
  the waypoint's speed): math::trajectory::computeMaxSpeedFromDistance (TrajMath.hpp),
  v^2 + (4 a^2 / j) v = 2 a d + v_end^2, as PositionSmoothing::_getMaxXYSpeed/_getMaxZSpeed;
- the setpoint's speed follows that target jerk-limited (MPC_JERK_AUTO) within the
  acceleration limit (MPC_ACC_HOR; MPC_ACC_UP_MAX climbing), bang-bang on the jerk as
  VelocitySmoothing does (src/lib/motion_planning/VelocitySmoothing.cpp);
- while the vehicle is behind its setpoint the setpoint's clock runs slower, by
  1 - e / MPC_XY_ERR_MAX with e the horizontal distance between them
  (PositionSmoothing::_generateTrajectory's time stretch, one factor for the whole leg, none
  for a vertical leg);
- the waypoint's speed is the corner speed PX4 aims at, computeMaxSpeedInWaypoint with
  MPC_XY_TRAJ_P * MPC_ACC_HOR and the acceptance radius (TrajectoryConstraints.hpp), capped
  by the speed from which it could stop on the next leg;
- the leg is done when the vehicle is within the acceptance radius (and NAV_MC_ALT_RAD) of
  the waypoint, as navigator's mission_block.cpp decides; the next leg starts from the
  setpoint there, so the corner is cut as PX4 cuts it;
- a take-off climbs at MPC_TKO_SPEED below MPC_LAND_ALT1, then MPC_Z_V_AUTO_UP
  (FlightTaskAuto::_updateTrajConstraints), starting from 0.7 m/s downwards with the
  MPC_TKO_SPEED / MPC_TKO_RAMP_T ramp (FlightTaskAuto::reActivate);
- landing descends at MPC_Z_VEL_MAX_DN, blending down to MPC_LAND_SPEED between MPC_LAND_ALT1
  and MPC_LAND_ALT2 (FlightTaskAuto::_prepareLandSetpoints).
The planner predicts the same flight (planner.speed, trajectory = "px4").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sitl.control import Setpoint
from sitl.dynamics import RigidBody

ALT_ACCEPT_M = 0.8  # PX4 NAV_MC_ALT_RAD default
UNTIL_SETPOINT_M = 1e8  # an acceptance radius this large: the leg ends with its setpoint


@dataclass(frozen=True)
class Limits:
    v_xy: float  # cruise speed (DO_CHANGE_SPEED / MPC_XY_CRUISE), m/s
    v_up: float  # MPC_Z_V_AUTO_UP
    v_down: float  # MPC_Z_VEL_MAX_DN
    a_max: float  # MPC_ACC_HOR
    jerk: float = 0.0  # MPC_JERK_AUTO (0: not jerk-limited)
    a_up: float = 0.0  # MPC_ACC_UP_MAX (0: a_max)
    corner_accel: float = 0.0  # MPC_XY_TRAJ_P * MPC_ACC_HOR (0: a_max)
    v_takeoff: float = 0.0  # MPC_TKO_SPEED below takeoff_slow_alt (0: v_up)
    takeoff_slow_alt: float = 0.0  # MPC_LAND_ALT1
    takeoff_ramp_s: float = 0.0  # MPC_TKO_RAMP_T
    alt_accept: float = ALT_ACCEPT_M  # NAV_MC_ALT_RAD
    xy_err_max: float = 0.0  # MPC_XY_ERR_MAX (0: the setpoint never waits for the vehicle)


def brake_speed(distance: float, v_end: float, a: float, jerk: float) -> float:
    """PX4's computeMaxSpeedFromDistance: the speed from which it slows to v_end in `distance`."""
    b = 4.0 * a * a / jerk if jerk > 0 else 0.0
    c = 2.0 * a * max(distance, 0.0) + v_end * v_end
    return 0.5 * (-b + math.sqrt(b * b + 4.0 * c))


def corner_speed(v_cruise: float, corner_accel: float, accept_radius: float, turn_rad: float) -> float:
    """Speed aimed at a waypoint that turns by `turn_rad`: the circle tangent to both legs at
    the acceptance radius at lateral acceleration `corner_accel` (v^2 = a r / tan(turn/2))."""
    if turn_rad < 1e-3:
        return v_cruise
    if turn_rad >= math.pi - 1e-3:
        return 0.0
    radius = accept_radius / math.tan(turn_rad / 2.0)
    return min(v_cruise, math.sqrt(corner_accel * radius))


class Task:
    done = False

    def setpoint(self, body: RigidBody, dt: float) -> Setpoint:
        raise NotImplementedError


class Leg(Task):
    """Fly from A to B; done once the vehicle is within the acceptance radius of B."""

    def __init__(self, a: tuple[float, float, float], b: tuple[float, float, float], limits: Limits,
                 v_start: float = 0.0, v_end: float = 0.0, accept_radius: float = 2.0,
                 yaw: float | None = None, takeoff: bool = False) -> None:
        self.a, self.b = a, b
        dx, dy, dz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
        self.length = math.sqrt(dx * dx + dy * dy + dz * dz)
        if self.length > 1e-6:
            self.u = (dx / self.length, dy / self.length, dz / self.length)
        else:
            self.u = (0.0, 0.0, 0.0)
        self.limits = limits
        self.takeoff = takeoff
        self.v_cruise = self._cruise(a[2])
        uz = self.u[2]
        climbing = uz > 0.5
        self.a_max = limits.a_up if (climbing and limits.a_up > 0) else limits.a_max
        self.jerk = limits.jerk
        self.v_end = min(v_end, self.v_cruise)
        # A take-off restarts PX4's vertical trajectory at 0.7 m/s downwards (reActivate).
        self.speed = -0.7 if takeoff else min(v_start, self.v_cruise)
        self.accel = 0.0
        self.s = 0.0
        self.accept_radius = accept_radius
        if yaw is None:
            yaw = math.atan2(dy, dx) if math.hypot(dx, dy) > 1.0 else None
        self.yaw = yaw
        self.setpoint_done = self.length < 1e-6

    def _cruise(self, z: float) -> float:
        lim = self.limits
        uh, uz = math.hypot(self.u[0], self.u[1]), self.u[2]
        v = math.inf
        if uh > 1e-6:
            v = lim.v_xy / uh
        if uz > 1e-6:
            up = lim.v_takeoff if (self.takeoff and lim.v_takeoff > 0 and z < lim.takeoff_slow_alt) else lim.v_up
            v = min(v, up / uz)
        elif uz < -1e-6:
            v = min(v, lim.v_down / -uz)
        return 0.0 if v == math.inf else v

    def _accel_limit(self, z: float) -> float:
        lim = self.limits
        if self.takeoff and lim.takeoff_ramp_s > 0 and z < lim.takeoff_slow_alt and lim.v_takeoff > 0:
            return min(self.a_max, lim.v_takeoff / lim.takeoff_ramp_s)  # PX4's take-off ramp
        return self.a_max

    def _time_stretch(self, body: RigidBody) -> float:
        """PositionSmoothing::_generateTrajectory's time stretch: while the vehicle is behind
        the setpoint, the setpoint advances 1 - e / MPC_XY_ERR_MAX as fast (e its horizontal
        distance from the vehicle), so it waits for a vehicle that lags instead of leaving it
        to catch up at more than the setpoint's speed."""
        err_max = self.limits.xy_err_max
        u = self.u
        if err_max <= 0.0 or math.hypot(u[0], u[1]) < 1e-6:
            return 1.0  # a climb or descent: horizontal drift does not hold it up (as in PX4's
            # newer per-axis stretch)
        ex = self.a[0] + u[0] * self.s - body.x
        ey = self.a[1] + u[1] * self.s - body.y
        if (ex * u[0] + ey * u[1]) * self.speed < 0.0:
            return 1.0  # the vehicle is ahead of its setpoint
        return 1.0 - min(math.hypot(ex, ey) / err_max, 1.0)

    def _track(self, target: float, dt: float, a_lim: float) -> None:
        """Move speed and acceleration towards `target`: jerk-limited (VelocitySmoothing's
        direction rule: accelerate towards the target unless cancelling the acceleration now
        would already overshoot it), else acceleration-limited."""
        if dt <= 0.0:
            return
        j = self.jerk
        if j <= 0:
            dv = max(-a_lim * dt, min(a_lim * dt, target - self.speed))
            self.accel = dv / dt
            self.speed += dv
            return
        a = self.accel
        v_zero_acc = self.speed + a * abs(a) / (2.0 * j)
        err = target - v_zero_acc
        if abs(err) <= 0.5 * j * dt * dt + abs(a) * dt * 0.5 and abs(a) <= j * dt:
            a_des = 0.0
            self.accel = 0.0
            self.speed = target if abs(target - self.speed) < j * dt * dt else self.speed
            return
        a_des = a_lim if err > 0 else -a_lim
        da = max(-j * dt, min(j * dt, a_des - a))
        a_new = a + da
        self.speed += 0.5 * (a + a_new) * dt
        self.accel = a_new

    def setpoint(self, body: RigidBody, dt: float) -> Setpoint:
        if not self.setpoint_done:
            z_now = self.a[2] + self.u[2] * self.s
            self.v_cruise = self._cruise(z_now)
            remaining = self.length - self.s
            v_brake = brake_speed(remaining, self.v_end, self.a_max, self.jerk)
            dt_traj = dt * self._time_stretch(body)
            self._track(min(self.v_cruise, v_brake), dt_traj, self._accel_limit(z_now))
            self.s = max(self.s + self.speed * dt_traj, -1.0)
            if self.s >= self.length:
                self.s = self.length
                self.setpoint_done = True
        u = self.u
        speed, accel = (self.v_end, 0.0) if self.setpoint_done else (self.speed, self.accel)
        a, b = self.a, body
        px, py, pz = a[0] + u[0] * self.s, a[1] + u[1] * self.s, a[2] + u[2] * self.s
        horiz = math.hypot(b.x - self.b[0], b.y - self.b[1])
        within = horiz <= self.accept_radius and abs(b.z - self.b[2]) <= self.limits.alt_accept
        if self.accept_radius >= UNTIL_SETPOINT_M:
            self.done = self.setpoint_done  # an internal leg (braking, RTL's climb): its setpoint's end
        elif within:
            self.done = True  # navigator's acceptance: the vehicle, not the setpoint
        yaw = self.yaw if self.yaw is not None else b.yaw
        return Setpoint(px, py, pz, u[0] * speed, u[1] * speed, u[2] * speed,
                        u[0] * accel, u[1] * accel, u[2] * accel, yaw)


class Hold(Task):
    """Stay at a point (for `duration_s`, or forever when None)."""

    def __init__(self, point: tuple[float, float, float], yaw: float, duration_s: float | None = None) -> None:
        self.point, self.yaw, self.remaining = point, yaw, duration_s

    def setpoint(self, body: RigidBody, dt: float) -> Setpoint:
        if self.remaining is not None:
            self.remaining -= dt
            if self.remaining <= 0.0:
                self.done = True
        x, y, z = self.point
        return Setpoint(x, y, z, yaw=self.yaw)


class Descend(Task):
    """Land straight down: fast to LAND_ALT, then at the landing speed until touchdown.

    Done when the autopilot's land detector says so (it calls `touchdown()`)."""

    def __init__(self, x: float, y: float, yaw: float, v_down: float, land_speed: float,
                 slow_below_m: float, blend_below_m: float = 0.0) -> None:
        self.x, self.y, self.yaw = x, y, yaw
        self.v_down, self.land_speed, self.slow_below = v_down, land_speed, slow_below_m
        self.blend_below = max(blend_below_m, slow_below_m)

    def setpoint(self, body: RigidBody, dt: float) -> Setpoint:
        # PX4's math::interpolate(dist_to_ground, ALT2, ALT1, LAND_SPEED, Z_VEL_MAX_DN).
        if body.z <= self.slow_below:
            vz = -self.land_speed
        elif body.z >= self.blend_below:
            vz = -self.v_down
        else:
            f = (body.z - self.slow_below) / (self.blend_below - self.slow_below)
            vz = -(self.land_speed + f * (self.v_down - self.land_speed))
        return Setpoint(self.x, self.y, body.z, vz=vz, yaw=self.yaw, z_velocity_only=True)


def brake_point(body: RigidBody, a_max: float) -> tuple[float, float, float]:
    """Where the vehicle comes to rest braking at a_max from its current velocity."""
    vh = math.hypot(body.vx, body.vy)
    if vh < 1e-3:
        return (body.x, body.y, body.z)
    d = vh / (2.0 * a_max)
    return (body.x + body.vx * d, body.y + body.vy * d, body.z)


def brake_leg(body: RigidBody, limits: Limits) -> Leg:
    """A leg from here that brakes along the current direction of travel to a stop."""
    end = brake_point(body, limits.a_max)
    vh = math.hypot(body.vx, body.vy)
    leg = Leg((body.x, body.y, body.z), end, Limits(max(vh, 0.1), limits.v_up, limits.v_down, limits.a_max),
              v_start=vh, v_end=0.0, accept_radius=1e9, yaw=body.yaw)
    return leg
