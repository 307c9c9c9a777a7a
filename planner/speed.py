"""The 1-D speed profile along a polyline (the paper's "1D optimal control", step 7).

At every interior vertex the vehicle passes at a corner speed set by the turn
(`corner_speed_rule`: "fillet" v_c^2 = a_max r_acc / tan(turn/2), "stop" v_c = v_min);
it starts and ends at rest. On each segment of length L it accelerates at a_max to the
plateau min(v_max, sqrt(a_max L)), cruises, and brakes at a_max to the next vertex speed.
sqrt(a_max L) is the peak of the stop-to-stop triangle: a segment shorter than
v_max^2 / a_max (50 m with the paper's 5 m/s and 0.5 m/s^2, i.e. twice its 25 m
acceleration distance) never reaches cruise and flies a triangle-topped profile instead of
the negative cruise time of the paper's literal equation 13.

Vertex speeds are capped by the plateaus of both neighbouring segments, so every segment
splits at its midpoint into two halves that each depend only on their own vertex's speed.
That locality is what lets the exact EEPP search price a route edge by edge.

`trajectory = "px4"` flies the way PX4 flies a mission (read in PX4-Autopilot at the commit of
../shared/px4-sitl/README.md, 02e73e3b): the velocity target along a leg is the speed from which
the vehicle can still slow to the next waypoint's speed, PX4's
math::trajectory::computeMaxSpeedFromDistance (src/lib/mathlib/math/TrajMath.hpp: v^2 + b v =
2 a d + v_f^2 with b = 4 a^2 / j, a = MPC_ACC_HOR, j = MPC_JERK_AUTO); speed-ups are
jerk-limited ramps (src/lib/motion_planning/VelocitySmoothing.cpp); the speed aimed at a
waypoint is computeMaxSpeedInWaypoint with MPC_XY_TRAJ_P * MPC_ACC_HOR and the acceptance
radius (TrajectoryConstraints.hpp, PositionSmoothing::_getMaxXYSpeed), capped by the speed
from which the vehicle could stop on the next leg; navigator switches to the next waypoint
when the vehicle is within the acceptance radius (src/modules/navigator/mission_block.cpp), so
the vertex is passed on an arc of tangent length r at the speed aimed at, and the next leg's
speed starts from that velocity's projection on it (PX4 smooths each axis on its own).
The last waypoint is left at the acceptance radius too: the landing descends from there.
Locality is kept: every piece still depends on one vertex and its two segments only.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from planner.profile import FlightLimits


def is_px4(flight: FlightLimits) -> bool:
    return flight.trajectory == "px4"


def _brake_b(flight: FlightLimits) -> float:
    """The jerk delay term b = 4 a^2 / j of PX4's braking law (0: constant deceleration)."""
    a, j = flight.a_max_mps2, flight.jerk_mps3
    return 4.0 * a * a / j if is_px4(flight) and j > 0 else 0.0


def brake_speed(distance_m: float, final_mps: float, flight: FlightLimits) -> float:
    """Highest speed from which the vehicle slows to `final_mps` within `distance_m`
    (PX4's computeMaxSpeedFromDistance; with no jerk limit, sqrt(v_f^2 + 2 a d))."""
    a, b = flight.a_max_mps2, _brake_b(flight)
    c = 2.0 * a * max(distance_m, 0.0) + final_mps * final_mps
    return 0.5 * (-b + math.sqrt(b * b + 4.0 * c))


def ramp_time_s(dv: float, flight: FlightLimits) -> float:
    """Duration of a speed change by `dv` (jerk-limited in px4 mode; symmetric, so the
    distance flown is the mean speed times this)."""
    a, j = flight.a_max_mps2, flight.jerk_mps3
    dv = abs(dv)
    if not is_px4(flight) or j <= 0:
        return dv / a
    if dv >= a * a / j:
        return dv / a + a / j
    return 2.0 * math.sqrt(dv / j)


def _reach_speed(distance_m: float, flight: FlightLimits) -> float:
    """Speed reached from rest within `distance_m` by a (jerk-limited) ramp."""
    a, j = flight.a_max_mps2, flight.jerk_mps3
    d = max(distance_m, 0.0)
    if not is_px4(flight) or j <= 0:
        return math.sqrt(2.0 * a * d)
    if d <= 2.0 * a**3 / j**2:  # never reaches a_max: d = v^1.5 / sqrt(j)
        return (d * d * j) ** (1.0 / 3.0)
    k = a / j
    return 0.5 * a * (-k + math.sqrt(k * k + 8.0 * d / a))


def plateau_speed(length_m: float, flight: FlightLimits) -> float:
    """Top speed on a segment of this length (stop-to-stop peak at the midpoint, at most v_max)."""
    if is_px4(flight):
        half = 0.5 * max(length_m, 0.0)
        return min(flight.v_max_mps, _reach_speed(half, flight), brake_speed(half, 0.0, flight))
    return min(flight.v_max_mps, math.sqrt(flight.a_max_mps2 * max(length_m, 0.0)))


def corner_speed(turn_rad: float, flight: FlightLimits) -> float:
    """Speed allowed through a vertex where the heading changes by `turn_rad` (0..pi):
    v^2 = a_c r / tan(turn / 2), the circle tangent to both legs at the acceptance radius
    (PX4's computeMaxSpeedInWaypoint with alpha = pi - turn; a_c = corner_accel)."""
    if flight.corner_speed_rule == "stop":
        return flight.v_min_mps
    half = math.tan(min(max(turn_rad, 0.0), math.pi) / 2.0)
    if half <= 1e-12:
        return flight.v_max_mps
    v = math.sqrt(flight.corner_accel * flight.acceptance_radius_m / half)
    return min(max(v, flight.v_min_mps), flight.v_max_mps)


def node_speed(len_in: float, turn_rad: float, len_out: float, flight: FlightLimits) -> float:
    """Vertex speed: the corner speed, capped by what both neighbouring segments allow.

    px4: the speed PX4 aims at the waypoint with (computeXYSpeedFromWaypoints: the corner
    speed, capped by the speed from which it could still stop on the next leg). PX4's
    jerk-limited trajectory lags its braking law, so it reaches the acceptance circle at about
    that speed rather than at the law's lower value there (flown on PX4 SITL: the slowest
    setpoint speed at the demo route's corners is within 0.3 m/s of it)."""
    if is_px4(flight):
        r = flight.acceptance_radius_m
        # PX4 aims at 0 when the next waypoint lies within the acceptance radius ("waypoint
        # overlap"), but accepts this one r before it: it passes at the law's speed there.
        cap = brake_speed(len_out, 0.0, flight) if len_out >= r else brake_speed(r, 0.0, flight)
        v = min(corner_speed(turn_rad, flight), cap)
        # a segment shorter than 2 r is flown inside the two vertices' arcs (both waypoints are
        # accepted as soon as the vehicle is within r), so only longer ones cap the speed
        for length in (len_in, len_out):
            if length >= 2.0 * r:
                v = min(v, plateau_speed(length, flight))
        return v
    return min(corner_speed(turn_rad, flight), plateau_speed(len_in, flight), plateau_speed(len_out, flight))


def end_speed(len_in: float, flight: FlightLimits) -> float:
    """Speed at the last waypoint: 0 (paper), or the braking law's speed at the acceptance
    radius of a waypoint aimed at with 0 (px4: the landing takes over there)."""
    if is_px4(flight):
        return min(brake_speed(flight.acceptance_radius_m, 0.0, flight), plateau_speed(len_in, flight))
    return 0.0


def corner_arc_m(turn_rad: float, flight: FlightLimits, tangent_m: float | None = None) -> float:
    """px4: length of the arc of tangent length r (or `tangent_m`, when a neighbouring
    segment is shorter than 2 r) that replaces twice that much track at a vertex."""
    r = flight.acceptance_radius_m if tangent_m is None else tangent_m
    t = min(max(turn_rad, 0.0), math.pi)
    if t < 1e-6:
        return 2.0 * r
    return r * t / math.tan(t / 2.0)


@dataclass(frozen=True)
class Phase:
    """A piece of a speed profile: kind 'ramp' (v0 -> v1, jerk-limited in px4 mode),
    'brake' (v0 -> v1 under PX4's braking law), 'cruise' (at v0) or 'hover' (at rest)."""

    kind: str
    v0: float
    v1: float
    duration_s: float
    distance_m: float
    track_m: float | None = None  # length of polyline it covers (an arc cuts its corner)

    @property
    def along_m(self) -> float:
        return self.distance_m if self.track_m is None else self.track_m


def _ramp(v0: float, v1: float, flight: FlightLimits) -> Phase:
    t = ramp_time_s(v1 - v0, flight)
    return Phase("ramp", v0, v1, t, 0.5 * (v0 + v1) * t)


def _brake(v0: float, v1: float, flight: FlightLimits) -> Phase:
    """From v0 down to v1 > 0 following the braking law (time = integral of dd / v)."""
    a, b = flight.a_max_mps2, _brake_b(flight)
    if v0 <= v1:
        return Phase("brake", v0, v0, 0.0, 0.0)
    if b <= 0:
        return Phase("brake", v0, v1, (v0 - v1) / a, (v0 * v0 - v1 * v1) / (2.0 * a))
    t = (v0 - v1) / a + b / (2.0 * a) * math.log(v0 / max(v1, 1e-6))
    return Phase("brake", v0, v1, t, (v0 * v0 - v1 * v1 + b * (v0 - v1)) / (2.0 * a))


def half_phases(length_m: float, v_vertex: float, cut_m: float, outbound: bool,
                flight: FlightLimits) -> list[Phase]:
    """px4: the half of a segment between a vertex region (`cut_m` of track owned by the
    vertex) and the segment's midpoint, as phases in flying order."""
    p = plateau_speed(length_m, flight)
    room = max(0.5 * length_m - cut_m, 0.0)
    if p <= 0 or room <= 0:
        return []
    v = min(v_vertex, p)
    change = _ramp(v, p, flight) if outbound or v <= 0 else _brake(p, v, flight)
    if change.distance_m > room:  # a short segment: scale the change into the room it has
        f = room / change.distance_m
        change = Phase(change.kind, change.v0, change.v1, change.duration_s * f, room)
    cruise = Phase("cruise", p, p, (room - change.distance_m) / p, room - change.distance_m)
    return [change, cruise] if outbound else [cruise, change]


def corner_cut_m(len_in: float, len_out: float, flight: FlightLimits) -> float:
    """px4: the track a vertex's arc takes from each neighbouring segment (at most half of it)."""
    return min(flight.acceptance_radius_m, 0.5 * len_in, 0.5 * len_out)


def corner_phases(turn_rad: float, v: float, flight: FlightLimits, cut_m: float | None = None) -> list[Phase]:
    """px4: the arc through an interior vertex at the acceptance-circle speed."""
    cut = flight.acceptance_radius_m if cut_m is None else cut_m
    arc = corner_arc_m(turn_rad, flight, cut)
    if arc <= 0 or v <= 0:
        return []
    return [Phase("cruise", v, v, arc / v, arc, 2.0 * cut)]


def vertex_phases(len_in: float | None, turn_rad: float, len_out: float | None,
                  flight: FlightLimits) -> list[Phase]:
    """px4: everything a vertex owns: the braking half before it, its arc, the accelerating
    half after it (None: no segment on that side, i.e. the route's start or end)."""
    r = flight.acceptance_radius_m
    if len_in is None:  # start: from rest after the take-off
        return half_phases(len_out or 0.0, 0.0, 0.0, True, flight)
    if len_out is None:  # end: braking to the acceptance circle of the last waypoint
        return half_phases(len_in, end_speed(len_in, flight), r, False, flight)
    v = node_speed(len_in, turn_rad, len_out, flight)
    r = corner_cut_m(len_in, len_out, flight)
    # PX4 smooths each axis on its own (VelocitySmoothing per axis, time-synchronised), so
    # after the turn the speed along the new leg starts from the old velocity's projection on
    # it: the sideways part has to be braked, not turned.
    v_out = v * max(math.cos(turn_rad), 0.0)
    return (half_phases(len_in, v, r, False, flight) + corner_phases(turn_rad, v, flight, r)
            + half_phases(len_out, v_out, r, True, flight))


GAUSS = np.polynomial.legendre.leggauss(8)
# A phase this short is not sampled: a float time near 1e5 s (a day's flight) still tells
# 1e-9 s apart, and no power trace needs a sample inside a nanosecond.
MIN_SAMPLED_PHASE_S = 1e-9


def phase_energy_j(phase: Phase, power_w: Callable[[np.ndarray, np.ndarray], np.ndarray],
                   flight: FlightLimits) -> float:
    """Energy of one phase; `power_w(speed, accel)` (numpy-vectorised) gives the power."""
    if phase.duration_s <= 0:
        return 0.0
    if phase.kind in ("cruise", "hover"):
        return float(power_w(np.array([phase.v0]), np.array([0.0]))[0]) * phase.duration_s
    x, w = GAUSS
    if phase.kind == "ramp":
        # The Gauss rule on each piece where the jerk is constant: a jerk-limited ramp's
        # acceleration has kinks where the jerk stops and starts, and over the whole ramp the
        # rule was off by up to 1.8e-3 (on each piece the power is smooth: exact to rounding).
        total = 0.0
        for lo, hi in ramp_pieces(phase, flight):
            t = lo + 0.5 * (x + 1.0) * (hi - lo)
            v, a = _ramp_state(phase, t, flight)
            total += float(np.sum(w * power_w(v, a)) * 0.5 * (hi - lo))
        return total
    # brake: speed falls along the law, deceleration a(v) = 2 a v / (2 v + b)
    t = 0.5 * (x + 1.0) * phase.duration_s
    v, a = _brake_state(phase, t, flight)
    return float(np.sum(w * power_w(v, a)) * 0.5 * phase.duration_s)


def ramp_pieces(phase: Phase, flight: FlightLimits) -> list[tuple[float, float]]:
    """The time spans of a ramp on which its jerk is constant: jerk up, at a_max (if it gets
    there), jerk down; one span when it is not jerk-limited."""
    T, j = phase.duration_s, flight.jerk_mps3
    if not is_px4(flight) or j <= 0:
        return [(0.0, T)]
    t1 = min(flight.a_max_mps2 / j, T / 2.0)  # as _ramp_state's
    middle = [(t1, T - t1)] if T - t1 > t1 else []
    return [(0.0, t1), *middle, (T - t1, T)]


def _ramp_state(phase: Phase, t: np.ndarray, flight: FlightLimits) -> tuple[np.ndarray, np.ndarray]:
    """Speed and acceleration during a (jerk-limited) ramp at times t from its start."""
    dv = phase.v1 - phase.v0
    sign = 1.0 if dv >= 0 else -1.0
    T = phase.duration_s
    a_max, j = flight.a_max_mps2, flight.jerk_mps3
    if not is_px4(flight) or j <= 0 or T <= 0:
        a = np.full_like(t, dv / T if T > 0 else 0.0)
        return phase.v0 + a * t, a
    t1 = min(a_max / j, T / 2.0)  # jerk phase length
    a_top = j * t1
    acc = np.where(t < t1, j * t, np.where(t > T - t1, j * np.maximum(T - t, 0.0), a_top))
    # speed: integral of acc
    v_lin = np.where(
        t < t1, 0.5 * j * t * t,
        np.where(t > T - t1, abs(dv) - 0.5 * j * np.maximum(T - t, 0.0) ** 2,
                 0.5 * j * t1 * t1 + a_top * (t - t1)))
    return phase.v0 + sign * v_lin, sign * acc


def _brake_state(phase: Phase, t: np.ndarray, flight: FlightLimits) -> tuple[np.ndarray, np.ndarray]:
    """Speed and deceleration under the braking law: solve t(v) = (v0 - v)/a + b/(2a) ln(v0/v)."""
    a, b = flight.a_max_mps2, _brake_b(flight)
    v0, v1 = phase.v0, phase.v1
    if b <= 0:
        v = v0 - a * t
        return v, np.full_like(t, -a)
    v = np.full_like(t, v0)
    for _ in range(30):  # Newton on f(v) = (v0 - v)/a + b/(2a) ln(v0/v) - t, f' = -(1/a + b/(2 a v))
        f = (v0 - v) / a + b / (2 * a) * np.log(v0 / v) - t
        v = np.clip(v + f / (1.0 / a + b / (2 * a * v)), max(v1, 1e-6), v0)
    return v, -2.0 * a * v / (2.0 * v + b)


def turn_angles(xy: np.ndarray) -> np.ndarray:
    """Heading change (0..pi) at each interior vertex of a polyline."""
    d = np.diff(xy, axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    dh = np.abs((np.diff(h) + np.pi) % (2 * np.pi) - np.pi)
    return dh


def heading_change(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Heading change between direction vectors a and b (0..pi)."""
    cross = a[0] * b[1] - a[1] * b[0]
    dot = a[0] * b[0] + a[1] * b[1]
    return abs(math.atan2(cross, dot))


@dataclass
class SpeedProfile:
    """Speeds along a polyline: vertex speeds, segment plateaus, and the time at each vertex."""

    xy: np.ndarray  # (N, 2) vertices
    lengths_m: np.ndarray  # (N-1,)
    vertex_speed_mps: np.ndarray  # (N,)
    plateau_mps: np.ndarray  # (N-1,)
    a_max_mps2: float
    stop_s: np.ndarray  # (N,) time spent turning on the spot at each vertex
    vertex_time_s: np.ndarray  # (N,) arrival time at each vertex
    phases: list[Phase] | None = None  # px4 trajectory: the whole profile as phases
    flight: FlightLimits | None = None

    @property
    def duration_s(self) -> float:
        if self.phases is not None:
            return float(sum(ph.duration_s for ph in self.phases))
        return float(self.vertex_time_s[-1] + self.stop_s[-1])

    @property
    def distance_m(self) -> float:
        return float(self.lengths_m.sum())

    def sample(self, dt_s: float = 0.1) -> dict[str, np.ndarray]:
        """Time series of the profile: t_s, s_m, v_mps, a_mps2, x_m, y_m."""
        if self.phases is not None:
            return self._sample_phases(dt_s)
        t_all, s_all, v_all, a_all = [], [], [], []
        t0, s0 = 0.0, 0.0
        a = self.a_max_mps2
        for j, L in enumerate(self.lengths_m):
            if self.stop_s[j] > 0:
                n = max(1, int(math.ceil(self.stop_s[j] / dt_s)))
                tt = np.linspace(0, self.stop_s[j], n, endpoint=False)
                t_all.append(t0 + tt)
                s_all.append(np.full(n, s0))
                v_all.append(np.zeros(n))
                a_all.append(np.zeros(n))
                t0 += self.stop_s[j]
            v0, v1, p = self.vertex_speed_mps[j], self.vertex_speed_mps[j + 1], self.plateau_mps[j]
            if L <= 0 or p <= 0:
                continue
            ta, tb = (p - v0) / a, (p - v1) / a
            da, db = (p * p - v0 * v0) / (2 * a), (p * p - v1 * v1) / (2 * a)
            tc = max(L - da - db, 0.0) / p
            T = ta + tc + tb
            n = max(2, int(math.ceil(T / dt_s)))
            tt = np.linspace(0.0, T, n, endpoint=False)
            acc = np.where(tt < ta, a, np.where(tt < ta + tc, 0.0, -a))
            v = np.where(tt < ta, v0 + a * tt, np.where(tt < ta + tc, p, p - a * (tt - ta - tc)))
            s = np.where(
                tt < ta,
                v0 * tt + 0.5 * a * tt**2,
                np.where(
                    tt < ta + tc,
                    da + p * (tt - ta),
                    da + p * tc + p * (tt - ta - tc) - 0.5 * a * (tt - ta - tc) ** 2,
                ),
            )
            t_all.append(t0 + tt)
            s_all.append(s0 + s)
            v_all.append(v)
            a_all.append(acc)
            t0 += T
            s0 += L
        t_all.append(np.array([t0]))
        s_all.append(np.array([s0]))
        v_all.append(np.array([self.vertex_speed_mps[-1]]))
        a_all.append(np.array([0.0]))
        t = np.concatenate(t_all)
        s = np.concatenate(s_all)
        cum = np.concatenate([[0.0], np.cumsum(self.lengths_m)])
        x = np.interp(s, cum, self.xy[:, 0])
        y = np.interp(s, cum, self.xy[:, 1])
        return {"t_s": t, "s_m": s, "v_mps": np.concatenate(v_all), "a_mps2": np.concatenate(a_all), "x_m": x, "y_m": y}


    def _sample_phases(self, dt_s: float) -> dict[str, np.ndarray]:
        assert self.phases is not None and self.flight is not None
        t_all, s_all, v_all, a_all = [], [], [], []
        t0, s0 = 0.0, 0.0
        for ph in self.phases:
            if ph.duration_s <= 0:
                continue
            if ph.duration_s < MIN_SAMPLED_PHASE_S:
                # its samples would round onto the last ones (t0 + 1e-15 == t0 from ~0.01 s
                # on); its time and distance still count, so the samples after it keep their place
                t0 += ph.duration_s
                s0 += ph.along_m
                continue
            n = max(2, int(math.ceil(ph.duration_s / dt_s)))
            tt = np.linspace(0.0, ph.duration_s, n, endpoint=False)
            if ph.kind == "ramp":
                v, a = _ramp_state(ph, tt, self.flight)
            elif ph.kind == "brake":
                v, a = _brake_state(ph, tt, self.flight)
            else:
                v, a = np.full(n, ph.v0), np.zeros(n)
            # distance: trapezoid of the speed, scaled onto the polyline length it covers
            d = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(tt))])
            scale = ph.along_m / ph.distance_m if ph.distance_m > 0 else 0.0
            t_all.append(t0 + tt)
            s_all.append(s0 + d * scale)
            v_all.append(v)
            a_all.append(a)
            t0 += ph.duration_s
            s0 += ph.along_m
        total = float(self.lengths_m.sum())
        t_all.append(np.array([t0]))
        s_all.append(np.array([min(s0, total)]))
        v_all.append(np.array([self.vertex_speed_mps[-1]]))
        a_all.append(np.array([0.0]))
        t = np.concatenate(t_all)
        s = np.minimum(np.concatenate(s_all), total)
        cum = np.concatenate([[0.0], np.cumsum(self.lengths_m)])
        x = np.interp(s, cum, self.xy[:, 0])
        y = np.interp(s, cum, self.xy[:, 1])
        return {"t_s": t, "s_m": s, "v_mps": np.concatenate(v_all), "a_mps2": np.concatenate(a_all), "x_m": x, "y_m": y}


def segment_time_s(length_m: float, v0: float, v1: float, plateau: float, a: float) -> float:
    if length_m <= 0 or plateau <= 0:
        return 0.0
    da, db = (plateau**2 - v0**2) / (2 * a), (plateau**2 - v1**2) / (2 * a)
    return (plateau - v0) / a + (plateau - v1) / a + max(length_m - da - db, 0.0) / plateau


def speed_profile(xy: np.ndarray, flight: FlightLimits) -> SpeedProfile:
    """The speed profile of a polyline (start and end at rest)."""
    xy = np.asarray(xy, dtype=float)
    lengths = np.hypot(*np.diff(xy, axis=0).T)
    turns = turn_angles(xy) if len(xy) > 2 else np.zeros(0)
    n = len(xy)
    v = np.zeros(n)
    stop = np.zeros(n)
    yaw_rate = math.radians(flight.yaw_rate_dps)
    for k in range(1, n - 1):
        v[k] = node_speed(lengths[k - 1], turns[k - 1], lengths[k], flight)
        stop[k] = stop_turn_s(v[k], turns[k - 1], yaw_rate)
    plateau = np.array([plateau_speed(L, flight) for L in lengths])
    if is_px4(flight) and n >= 2:
        return _px4_profile(xy, lengths, turns, plateau, flight)
    times = np.zeros(n)
    for j, L in enumerate(lengths):
        times[j + 1] = times[j] + stop[j] + segment_time_s(L, v[j], v[j + 1], plateau[j], flight.a_max_mps2)
    return SpeedProfile(xy, lengths, v, plateau, flight.a_max_mps2, stop, times)


def stop_turn_s(v_node: float, turn_rad: float, yaw_rate_radps: float) -> float:
    """Hover time to yaw to the new heading when the vehicle stops at a vertex."""
    return turn_rad / yaw_rate_radps if v_node <= 1e-9 else 0.0


def _px4_profile(xy: np.ndarray, lengths: np.ndarray, turns: np.ndarray, plateau: np.ndarray,
                 flight: FlightLimits) -> SpeedProfile:
    n = len(xy)
    v = np.zeros(n)
    times = np.zeros(n)
    phases: list[Phase] = []
    for k in range(n):
        len_in = float(lengths[k - 1]) if k > 0 else None
        len_out = float(lengths[k]) if k < n - 1 else None
        turn = float(turns[k - 1]) if 0 < k < n - 1 else 0.0
        if len_in is None:  # k == 0
            v[k] = 0.0
        elif len_out is None:  # k == n - 1
            v[k] = end_speed(float(lengths[-1]), flight)
        else:
            v[k] = node_speed(len_in, turn, len_out, flight)
        own = vertex_phases(len_in, turn, len_out, flight)
        before = sum(ph.duration_s for ph in phases)
        # the vertex is passed in the middle of its arc (after the braking half)
        cut = corner_cut_m(len_in, len_out, flight) if (len_in and len_out) else flight.acceptance_radius_m
        n_in = len(half_phases(len_in, v[k], cut, False, flight)) if len_in else 0
        arc = corner_phases(turn, v[k], flight, cut) if len_in and len_out else []
        times[k] = before + sum(ph.duration_s for ph in own[:n_in]) + 0.5 * sum(ph.duration_s for ph in arc)
        phases.extend(own)
    return SpeedProfile(xy, lengths, v, plateau, flight.a_max_mps2, np.zeros(n), times, phases, flight)
