"""Setpoint generation as PX4's flight tasks do it: straight legs, holding, landing.

Each task turns the vehicle state into a controller `Setpoint` every physics step and says
when it is done. A leg follows PX4's auto flight task (PX4-Autopilot 02e73e3b, the commit of
../shared/px4-sitl/README.md; read, not copied):
- the speed target along the leg is min(cruise, the speed from which it can still slow to
  the waypoint's speed): math::trajectory::computeMaxSpeedFromDistance (TrajMath.hpp),
  v^2 + (4 a^2 / j) v = 2 a d + v_end^2 and never below v_end, as
  PositionSmoothing::_getMaxXYSpeed/_getMaxZSpeed;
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
  the waypoint, as navigator's mission_block.cpp decides; the next leg takes over the
  trajectory there (`Carry`), so the corner is cut as PX4 cuts it: each axis goes on from its
  own state, synchronised (VelocitySmoothing::timeSynchronization), and while it still turns
  the trajectory aims at the L1 point on the new leg at the speed it had
  (PositionSmoothing::_isTurning, _getL1Point);
- a take-off climbs at MPC_TKO_SPEED below MPC_LAND_ALT1, then MPC_Z_V_AUTO_UP
  (FlightTaskAuto::_updateTrajConstraints), starting from 0.7 m/s downwards with the
  MPC_TKO_SPEED / MPC_TKO_RAMP_T ramp (FlightTaskAuto::reActivate);
- landing descends at MPC_Z_VEL_MAX_DN, blending down to MPC_LAND_SPEED between MPC_LAND_ALT1
  and MPC_LAND_ALT2 (FlightTaskAuto::_prepareLandSetpoints).
The planner predicts the same flight (planner.speed, trajectory = "px4"), but for the turn
at a corner (docs/sitl.md, "The corner").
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
    """PX4's computeMaxSpeedFromDistance: the speed from which it slows to v_end in `distance`,
    and never below v_end (its jerk allowance would ask for less close to the waypoint)."""
    b = 4.0 * a * a / jerk if jerk > 0 else 0.0
    c = 2.0 * a * max(distance, 0.0) + v_end * v_end
    return max(0.5 * (-b + math.sqrt(b * b + 4.0 * c)), v_end)


def corner_speed(v_cruise: float, corner_accel: float, accept_radius: float, turn_rad: float) -> float:
    """Speed aimed at a waypoint that turns by `turn_rad`: the circle tangent to both legs at
    the acceptance radius at lateral acceleration `corner_accel` (v^2 = a r / tan(turn/2))."""
    if turn_rad < 1e-3:
        return v_cruise
    if turn_rad >= math.pi - 1e-3:
        return 0.0
    radius = accept_radius / math.tan(turn_rad / 2.0)
    return min(v_cruise, math.sqrt(corner_accel * radius))


def smooth_axis(v: float, a: float, target: float, dt: float, a_lim: float, jerk: float) -> tuple[float, float]:
    """One axis of PX4's trajectory one step on: its (velocity, acceleration) moved towards the
    velocity `target`, jerk-limited (VelocitySmoothing's direction rule: accelerate towards the
    target unless cancelling the acceleration now would already overshoot it), else
    acceleration-limited."""
    if dt <= 0.0:
        return v, a
    j = jerk
    if j <= 0:
        dv = max(-a_lim * dt, min(a_lim * dt, target - v))
        return v + dv, dv / dt
    v_zero_acc = v + a * abs(a) / (2.0 * j)
    err = target - v_zero_acc
    if abs(err) <= 0.5 * j * dt * dt + abs(a) * dt * 0.5 and abs(a) <= j * dt:
        return (target if abs(target - v) < j * dt * dt else v), 0.0
    a_des = a_lim if err > 0 else -a_lim
    da = max(-j * dt, min(j * dt, a_des - a))
    a_new = a + da
    return v + 0.5 * (a + a_new) * dt, a_new


@dataclass(frozen=True)
class Plan:
    """VelocitySmoothing's plan for one axis from its state to a velocity target: jerk
    `direction` x j for t1, no jerk for t2, the opposite jerk for t3, then constant velocity."""

    direction: int
    t1: float
    t2: float
    t3: float

    @property
    def total(self) -> float:
        return self.t1 + self.t2 + self.t3


def _t1_fastest(a0: float, dv: float, j: float, a_max: float) -> float:
    """VelocitySmoothing::computeT1: the jerk phase of the fastest way to change by dv."""
    delta = 2.0 * a0 * a0 + 4.0 * j * dv
    if delta < 0.0:
        return 0.0
    root = math.sqrt(delta)
    t1 = 0.0
    for cand in ((-a0 + 0.5 * root) / j, (-a0 - 0.5 * root) / j):
        if cand >= 0.0 and a0 / j + cand >= 0.0:
            t1 = cand
            break
    return max(_saturate_t1(a0, j, t1, a_max), 0.0)


def _t1_in(total: float, a0: float, dv: float, j: float, a_max: float) -> float:
    """VelocitySmoothing::computeT1 given the total time: the jerk phase that changes by dv in
    `total` (timeSynchronization's slower profile for an axis that would finish early)."""
    b = j * total - a0
    delta = total * total * j * j + 2.0 * total * a0 * j - a0 * a0 - 4.0 * j * dv
    if delta < 0.0:
        return 0.0
    root = math.sqrt(delta)
    t1 = 0.0
    for cand in (max((-b + root) / (-2.0 * j), 0.0), max((-b - root) / (-2.0 * j), 0.0)):
        t3 = a0 / j + cand
        if t3 >= 0.0 and cand + t3 <= total:
            t1 = cand
            break
    return max(_saturate_t1(a0, j, t1, a_max), 0.0)


def _saturate_t1(a0: float, j: float, t1: float, a_max: float) -> float:
    a1 = a0 + j * t1
    if a1 > a_max:
        return (a_max - a0) / j
    if a1 < -a_max:
        return (-a_max - a0) / j
    return t1


def plan_axis(v: float, a: float, target: float, a_max: float, jerk: float, total: float | None = None) -> Plan:
    """VelocitySmoothing::updateDurations (the fastest plan) or, given `total`,
    updateDurationsGivenTotalTime."""
    v_zero_acc = v + a * abs(a) / (2.0 * jerk)
    direction = int(math.copysign(1, target - v_zero_acc)) if target != v_zero_acc else (
        0 if a == 0.0 else int(math.copysign(1, a)))
    if direction == 0:
        return Plan(0, 0.0, 0.0, 0.0)
    j, dv = direction * jerk, target - v
    if total is None:
        t1 = _t1_fastest(a, dv, j, a_max)
        t3 = max(a / j + t1, 0.0)
        den = a + j * t1
        t2 = 0.0
        if abs(den) > 1e-7:
            t2 = (-0.5 * t1 * t1 * j - t1 * t3 * j - t1 * a + 0.5 * t3 * t3 * j - t3 * a + dv) / den
        return Plan(direction, t1, max(t2, 0.0), t3)
    t1 = _t1_in(total, a, dv, j, a_max)
    t3 = max(a / j + t1, 0.0)
    return Plan(direction, t1, max(total - t1 - t3, 0.0), t3)


def follow_plan(plan: Plan, v: float, a: float, dt: float, jerk: float) -> tuple[float, float, float]:
    """VelocitySmoothing::updateTraj: (distance, velocity, acceleration) `dt` into the plan."""
    x, left = 0.0, dt
    for j, span in ((plan.direction * jerk, plan.t1), (0.0, plan.t2), (-plan.direction * jerk, plan.t3)):
        t = min(left, span)
        if t > 0.0:
            x += v * t + 0.5 * a * t * t + j * t * t * t / 6.0
            v += a * t + 0.5 * j * t * t
            a += j * t
            left -= t
    if left > 0.0:
        a = 0.0
        x += v * left
    return x, v, a


@dataclass(frozen=True)
class Carry:
    """A leg's trajectory state where the next leg takes it over (PX4 keeps its trajectory
    across a waypoint switch): the setpoint's velocity and acceleration (ENU), and the speed
    it was last allowed (PositionSmoothing's _max_speed_previous, held through a turn). The
    setpoint's position is where the next leg starts."""

    waypoint: tuple[float, float, float]  # the leg's end (the waypoint switched at)
    velocity: tuple[float, float, float]
    accel: tuple[float, float, float]
    speed_limit: float


class Task:
    done = False

    def setpoint(self, body: RigidBody, dt: float) -> Setpoint:
        raise NotImplementedError


class Leg(Task):
    """Fly from A to B; done once the vehicle is within the acceptance radius of B."""

    def __init__(self, a: tuple[float, float, float], b: tuple[float, float, float], limits: Limits,
                 v_start: float = 0.0, v_end: float = 0.0, accept_radius: float = 2.0,
                 yaw: float | None = None, takeoff: bool = False, carry: Carry | None = None) -> None:
        self.b = b
        self._line_from(a)
        dx, dy = b[0] - a[0], b[1] - a[1]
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
        # The cross-track axis: only a leg that takes over a turning trajectory uses it
        # (`carry`); on a straight leg it stays at rest.
        self.c = self.vc = self.ac = 0.0
        self.crossing = False
        self.speed_limit = math.inf
        if carry is not None and not takeoff:
            self._take_over(carry)
        self.accept_radius = accept_radius
        if yaw is None:
            yaw = math.atan2(dy, dx) if math.hypot(dx, dy) > 1.0 else None
        self.yaw = yaw
        self.setpoint_done = self.length < 1e-6

    def _line_from(self, a: tuple[float, float, float]) -> None:
        """The leg's line from `a` to its end: length, direction u, and n, horizontal and to
        the left of it (the cross-track axis)."""
        b = self.b
        self.a = a
        dx, dy, dz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
        self.length = math.sqrt(dx * dx + dy * dy + dz * dz)
        if self.length > 1e-6:
            self.u = (dx / self.length, dy / self.length, dz / self.length)
        else:
            self.u = (0.0, 0.0, 0.0)
        uh = math.hypot(self.u[0], self.u[1])
        self.n = (-self.u[1] / uh, self.u[0] / uh) if uh > 1e-6 else (0.0, 0.0)

    def _take_over(self, carry: Carry) -> None:
        """Start from the previous leg's trajectory, each axis from its own state, as PX4's
        trajectory goes on through a waypoint switch: along the new leg from the old
        velocity's projection on it (and its acceleration's), across it from the rest, which
        then decays jerk-limited while the new direction builds up. A turning trajectory
        follows the line from the waypoint it turns at (PX4's previous waypoint, from which
        _getL1Point aims it back onto the leg), at the altitude where it is."""
        (vx, vy, vz), (ax, ay, az) = carry.velocity, carry.accel
        n = self.n
        # straight on (or from rest) it is one axis, as on any leg
        if abs(vx * n[0] + vy * n[1]) > 1e-6 or abs(ax * n[0] + ay * n[1]) > 1e-6:
            start = self.a
            self._line_from((carry.waypoint[0], carry.waypoint[1], start[2]))
            self.v_cruise = self._cruise(start[2])
            u, n = self.u, self.n
            ox, oy = start[0] - self.a[0], start[1] - self.a[1]
            self.s, self.c = ox * u[0] + oy * u[1], ox * n[0] + oy * n[1]
            self.vc, self.ac = vx * n[0] + vy * n[1], ax * n[0] + ay * n[1]
            self.crossing = True
            self.speed_limit = carry.speed_limit
        u = self.u
        self.speed = min(vx * u[0] + vy * u[1] + vz * u[2], self.v_cruise)
        self.accel = ax * u[0] + ay * u[1] + az * u[2]

    def carry(self) -> Carry:
        """The trajectory's state for the leg that takes over from this one."""
        u, n = self.u, self.n
        if self.setpoint_done:
            return Carry(self.b, (u[0] * self.v_end, u[1] * self.v_end, u[2] * self.v_end), (0.0, 0.0, 0.0),
                         self.speed_limit)
        v, a, vc, ac = self.speed, self.accel, self.vc, self.ac
        return Carry(self.b, (u[0] * v + n[0] * vc, u[1] * v + n[1] * vc, u[2] * v),
                     (u[0] * a + n[0] * ac, u[1] * a + n[1] * ac, u[2] * a), self.speed_limit)

    def _turn(self, speed: float) -> tuple[float, float]:
        """The velocity targets (along, across) of a leg whose trajectory has taken over a
        turn, as PositionSmoothing::_generateVelocitySetpoint aims them: at the waypoint, or,
        while the trajectory still turns (its velocity more than 11 degrees off the
        direction to the waypoint, _isTurning), at the L1 point 5 m ahead on the leg
        (_getL1Point) at no more than the speed it had before the turn."""
        to_go, c = self.length - self.s, self.c
        dist, vel = math.hypot(to_go, c), math.hypot(self.speed, self.vc)
        turning = (vel > 0.2 and dist > self.accept_radius
                   and self.speed * to_go - self.vc * c < 0.98 * vel * dist)
        if turning:
            speed = min(self.speed_limit, speed)
            l1 = max(self.accept_radius, 5.0)
            ahead = math.sqrt(l1 * l1 - c * c) if (l1 > abs(c) and to_go > 0.0) else to_go
        else:
            self.speed_limit = speed
            ahead = to_go
        norm = math.hypot(ahead, c)
        if norm < 1e-9:
            return 0.0, 0.0
        return speed * ahead / norm, -speed * c / norm

    def _smooth_both(self, along: float, across: float, dt: float, a_lim: float) -> None:
        """Both axes one step on, each planned from its own state and the faster one slowed to
        end with the other (PositionSmoothing::_generateTrajectory, timeSynchronization)."""
        j = self.jerk
        if j <= 0.0:
            self.vc, self.ac = smooth_axis(self.vc, self.ac, across, dt, a_lim, j)
            self.speed, self.accel = smooth_axis(self.speed, self.accel, along, dt, a_lim, j)
            self.c += self.vc * dt
            self.s += self.speed * dt
            return
        p_along = plan_axis(self.speed, self.accel, along, a_lim, j)
        p_across = plan_axis(self.vc, self.ac, across, a_lim, j)
        total = max(p_along.total, p_across.total)
        if p_along.direction and p_along.total < total:
            p_along = plan_axis(self.speed, self.accel, along, a_lim, j, total)
        if p_across.direction and p_across.total < total:
            p_across = plan_axis(self.vc, self.ac, across, a_lim, j, total)
        ds, self.speed, self.accel = follow_plan(p_along, self.speed, self.accel, dt, j)
        dc, self.vc, self.ac = follow_plan(p_across, self.vc, self.ac, dt, j)
        self.s += ds
        self.c += dc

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
        n = self.n
        ex = self.a[0] + u[0] * self.s + n[0] * self.c - body.x
        ey = self.a[1] + u[1] * self.s + n[1] * self.c - body.y
        if (ex * u[0] + ey * u[1]) * self.speed + (ex * n[0] + ey * n[1]) * self.vc < 0.0:
            return 1.0  # the vehicle is ahead of its setpoint
        return 1.0 - min(math.hypot(ex, ey) / err_max, 1.0)

    def setpoint(self, body: RigidBody, dt: float) -> Setpoint:
        if not self.setpoint_done:
            z_now = self.a[2] + self.u[2] * self.s
            self.v_cruise = self._cruise(z_now)
            remaining = self.length - self.s if self.c == 0.0 else math.hypot(self.length - self.s, self.c)
            v_brake = brake_speed(remaining, self.v_end, self.a_max, self.jerk)
            dt_traj = dt * self._time_stretch(body)
            a_lim = self._accel_limit(z_now)
            target = min(self.v_cruise, v_brake)
            if self.crossing:
                self._smooth_both(*self._turn(target), dt_traj, a_lim)
            else:
                self.speed_limit = target
                self.speed, self.accel = smooth_axis(self.speed, self.accel, target, dt_traj, a_lim, self.jerk)
                self.s = max(self.s + self.speed * dt_traj, -1.0)
            # a turning trajectory that passes the waypoint's abeam point wide of it goes on
            # towards it (_turn) until it is within the acceptance radius
            if self.s >= self.length and (not self.crossing or abs(self.c) < self.accept_radius):
                self.s = self.length
                self.setpoint_done = True
        u, n = self.u, self.n
        speed, accel = (self.v_end, 0.0) if self.setpoint_done else (self.speed, self.accel)
        vc, ac = (0.0, 0.0) if self.setpoint_done else (self.vc, self.ac)
        a, b = self.a, body
        px = a[0] + u[0] * self.s + n[0] * self.c
        py = a[1] + u[1] * self.s + n[1] * self.c
        pz = a[2] + u[2] * min(self.s, self.length)
        horiz = math.hypot(b.x - self.b[0], b.y - self.b[1])
        within = horiz <= self.accept_radius and abs(b.z - self.b[2]) <= self.limits.alt_accept
        if self.accept_radius >= UNTIL_SETPOINT_M:
            self.done = self.setpoint_done  # an internal leg (braking, RTL's climb): its setpoint's end
        elif within:
            self.done = True  # navigator's acceptance: the vehicle, not the setpoint
        yaw = self.yaw if self.yaw is not None else b.yaw
        return Setpoint(px, py, pz, u[0] * speed + n[0] * vc, u[1] * speed + n[1] * vc, u[2] * speed,
                        u[0] * accel + n[0] * ac, u[1] * accel + n[1] * ac, u[2] * accel, yaw)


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
