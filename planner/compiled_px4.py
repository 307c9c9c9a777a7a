"""PX4-way route pricing compiled (trajectory = "px4"): planner.speed's vertex phases and
their quadrature (vertex_phases, phase_energy_j) with planner.power's model, in numba.

The same arithmetic in the same order as the Python reference, so the terms agree with it
to a few units in the last place (tests/planner/test_px4_pricing.py holds them within 1e-12
relative; the reference stays there as the plain construction): the 8-point Gauss rule over
each ramp and brake, PowerModel.flight_power_w's 8 Newton steps for the induced velocity,
the braking law's Newton solve (stopped once it has reached its fixed point, where the
reference's remaining steps change nothing). Quadrature rather than PhysicsModel's tables:
PX4's ramps are jerk-limited and its braking law's deceleration depends on the speed, so a
table of integrals at a_max does not give them.

The terms take one float array (`px4_terms`): the flight limits, the braking law's b, the
corner rule and the airframe. planner.compiled passes it at the end of PhysicsModel's
`limits`, so the compiled optimiser prices PX4's way with the arrays it already takes.
"""

from __future__ import annotations

import math

import numpy as np

from planner.jit import compiled
from planner.power import G
from planner.profile import VehicleProfile
from planner.speed import GAUSS, _brake_b

# px4_terms' layout
A, VMAX, VMIN, CORNER_ACC, R_ACC, JERK, BRAKE_B, STOP = 0, 1, 2, 3, 4, 5, 6, 7
MASS, ROTORS, TWO_RHO_AREA, PROFILE_SHARE, WEIGHT, KAPPA, TIP, MU_K, RHO, DRAG_AREA, ETA, AVIONICS = range(8, 20)
TERMS = 20
# phase kinds
RAMP, BRAKE, CRUISE = 0, 1, 2
NODES, WEIGHTS = GAUSS[0].copy(), GAUSS[1].copy()
NEWTON_STEPS = 8  # planner.power's
BRAKE_STEPS = 30  # planner.speed._brake_state's
NONE = -1.0  # a missing segment (the route's start or end) as a length


def px4_terms(profile: VehicleProfile) -> np.ndarray:
    """What the compiled PX4-way terms price with (the layout above)."""
    f, af = profile.flight, profile.airframe
    out = np.zeros(TERMS)
    out[A], out[VMAX], out[VMIN] = f.a_max_mps2, f.v_max_mps, f.v_min_mps
    out[CORNER_ACC], out[R_ACC], out[JERK] = f.corner_accel, f.acceptance_radius_m, f.jerk_mps3
    out[BRAKE_B], out[STOP] = _brake_b(f), float(f.corner_speed_rule == "stop")
    out[MASS], out[ROTORS] = af.mass_kg, af.n_rotors
    out[TWO_RHO_AREA] = 2.0 * af.air_density_kgpm3 * af.disk_area_m2  # PowerModel's
    out[PROFILE_SHARE] = 1.0 / af.figure_of_merit - af.induced_power_factor
    out[WEIGHT], out[KAPPA] = af.mass_kg * G, af.induced_power_factor
    out[TIP], out[MU_K], out[RHO] = af.tip_speed_mps, af.profile_mu_factor, af.air_density_kgpm3
    out[DRAG_AREA], out[ETA], out[AVIONICS] = af.drag_area_m2, af.motor_esc_efficiency, af.avionics_power_w
    return out


@compiled
def flight_power_w(v: float, acc: float, p: np.ndarray) -> float:
    """PowerModel.flight_power_w(v, acc) of one state (level flight), in its order."""
    rho_f = 0.5 * p[RHO] * p[DRAG_AREA]
    horizontal = p[MASS] * acc + rho_f * (v * v)
    thrust = max(math.hypot(horizontal, p[MASS] * (G + 0.0)), 0.0)
    per_rotor = thrust / p[ROTORS]
    # induced velocity: Glauert's equation by Newton's method from the hover value
    vh2 = max(per_rotor, 0.0) / p[TWO_RHO_AREA]
    vi = math.sqrt(vh2)
    v2 = v * v
    for _ in range(NEWTON_STEPS):
        w = 0.0 + vi
        root = math.sqrt(v2 + w * w)
        f = vi * root - vh2
        df = root + vi * w / max(root, 1e-12)
        nxt = max(vi - f / max(df, 1e-12), 0.0)
        if nxt == vi:  # a fixed point: the reference's further steps keep it
            break
        vi = nxt
    induced = p[KAPPA] * thrust * vi + thrust * 0.0
    vh = math.sqrt(per_rotor / p[TWO_RHO_AREA])
    tip = p[TIP] * math.sqrt(max(thrust, 1e-9) / p[WEIGHT])
    mu = v / tip
    profile = p[PROFILE_SHARE] * thrust * vh * (1.0 + p[MU_K] * mu * mu)
    parasite = rho_f * math.pow(abs(v), 3.0)
    return max(induced + profile + parasite, 0.0) / p[ETA] + p[AVIONICS]


@compiled
def ramp_time_s(dv: float, p: np.ndarray) -> float:
    a, j = p[A], p[JERK]
    dv = abs(dv)
    if j <= 0:
        return dv / a
    if dv >= a * a / j:
        return dv / a + a / j
    return 2.0 * math.sqrt(dv / j)


@compiled
def brake_speed(distance_m: float, final_mps: float, p: np.ndarray) -> float:
    a, b = p[A], p[BRAKE_B]
    c = 2.0 * a * max(distance_m, 0.0) + final_mps * final_mps
    return 0.5 * (-b + math.sqrt(b * b + 4.0 * c))


@compiled
def plateau_speed(length_m: float, p: np.ndarray) -> float:
    a, j = p[A], p[JERK]
    half = 0.5 * max(length_m, 0.0)
    d = max(half, 0.0)
    if j <= 0:
        reach = math.sqrt(2.0 * a * d)
    elif d <= 2.0 * a**3 / j**2:  # never reaches a_max
        reach = (d * d * j) ** (1.0 / 3.0)
    else:
        k = a / j
        reach = 0.5 * a * (-k + math.sqrt(k * k + 8.0 * d / a))
    return min(p[VMAX], reach, brake_speed(half, 0.0, p))


@compiled
def node_speed(len_in: float, turn: float, len_out: float, p: np.ndarray) -> float:
    """planner.speed.node_speed (px4)."""
    r = p[R_ACC]
    cap = brake_speed(len_out, 0.0, p) if len_out >= r else brake_speed(r, 0.0, p)
    if p[STOP] > 0:
        corner = p[VMIN]
    else:
        half = math.tan(min(max(turn, 0.0), math.pi) / 2.0)
        if half <= 1e-12:
            corner = p[VMAX]
        else:
            corner = min(max(math.sqrt(p[CORNER_ACC] * r / half), p[VMIN]), p[VMAX])
    v = min(corner, cap)
    if len_in >= 2.0 * r:
        v = min(v, plateau_speed(len_in, p))
    if len_out >= 2.0 * r:
        v = min(v, plateau_speed(len_out, p))
    return v


@compiled
def _ramp_state(v0: float, v1: float, duration: float, t: float, p: np.ndarray) -> tuple[float, float]:
    """planner.speed._ramp_state at one time."""
    dv = v1 - v0
    sign = 1.0 if dv >= 0 else -1.0
    a_max, j = p[A], p[JERK]
    if j <= 0 or duration <= 0:
        acc = dv / duration if duration > 0 else 0.0
        return v0 + acc * t, acc
    t1 = min(a_max / j, duration / 2.0)
    a_top = j * t1
    if t < t1:
        return v0 + sign * (0.5 * j * t * t), sign * (j * t)
    if t > duration - t1:
        left = max(duration - t, 0.0)
        return v0 + sign * (abs(dv) - 0.5 * j * (left * left)), sign * (j * left)
    return v0 + sign * (0.5 * j * t1 * t1 + a_top * (t - t1)), sign * a_top


@compiled
def _brake_state(v0: float, v1: float, t: float, p: np.ndarray) -> tuple[float, float]:
    """planner.speed._brake_state at one time: the braking law t(v) solved for v."""
    a, b = p[A], p[BRAKE_B]
    if b <= 0:
        return v0 - a * t, -a
    lo = max(v1, 1e-6)
    v = before = v0
    for i in range(BRAKE_STEPS):
        f = (v0 - v) / a + b / (2 * a) * math.log(v0 / v) - t
        nxt = min(max(v + f / (1.0 / a + b / (2 * a * v)), lo), v0)
        if nxt == v:  # a fixed point: the reference's further steps keep it
            break
        if nxt == before and i > 0:
            # a two-cycle in the last place (one solve in six): the reference's remaining
            # steps alternate, so its last step lands on the one of the pair its parity says
            if (BRAKE_STEPS - 1 - i) % 2 == 0:
                v = nxt
            break
        v, before = nxt, v
    return v, -2.0 * a * v / (2.0 * v + b)


@compiled
def phase_energy_j(kind: int, v0: float, v1: float, duration: float, p: np.ndarray) -> float:
    """planner.speed.phase_energy_j: cruise at v0, else the Gauss rule over the phase (the
    weighted powers added as numpy's pairwise sum adds eight)."""
    if duration <= 0:
        return 0.0
    if kind == CRUISE:
        return flight_power_w(v0, 0.0, p) * duration
    terms = np.empty(8)
    for q in range(8):
        t = 0.5 * (NODES[q] + 1.0) * duration
        if kind == RAMP:
            v, acc = _ramp_state(v0, v1, duration, t, p)
        else:
            v, acc = _brake_state(v0, v1, t, p)
        terms[q] = WEIGHTS[q] * flight_power_w(v, acc, p)
    total = ((terms[0] + terms[1]) + (terms[2] + terms[3])) + ((terms[4] + terms[5]) + (terms[6] + terms[7]))
    return total * 0.5 * duration


@compiled
def _half(t: float, e: float, length: float, v_vertex: float, cut: float, outbound: bool,
          p: np.ndarray) -> tuple[float, float]:
    """planner.speed.half_phases, each phase's time and energy added to (t, e) in flying order."""
    top = plateau_speed(length, p)
    room = max(0.5 * length - cut, 0.0)
    if top <= 0 or room <= 0:
        return t, e
    v = min(v_vertex, top)
    if outbound or v <= 0:
        kind, c0, c1 = RAMP, v, top
        duration = ramp_time_s(top - v, p)
        distance = 0.5 * (v + top) * duration
    else:
        kind, c0, c1 = BRAKE, top, v
        a, b = p[A], p[BRAKE_B]
        if top <= v:
            c1, duration, distance = top, 0.0, 0.0
        elif b <= 0:
            duration, distance = (top - v) / a, (top * top - v * v) / (2.0 * a)
        else:
            duration = (top - v) / a + b / (2.0 * a) * math.log(top / max(v, 1e-6))
            distance = (top * top - v * v + b * (top - v)) / (2.0 * a)
    if distance > room:  # a short segment: the change scaled into the room it has
        duration *= room / distance
        distance = room
    cruise_s = (room - distance) / top
    if outbound:
        t, e = t + duration, e + phase_energy_j(kind, c0, c1, duration, p)
        return t + cruise_s, e + phase_energy_j(CRUISE, top, top, cruise_s, p)
    t, e = t + cruise_s, e + phase_energy_j(CRUISE, top, top, cruise_s, p)
    return t + duration, e + phase_energy_j(kind, c0, c1, duration, p)


@compiled
def px4_vertex_cost(len_in: float, turn: float, len_out: float, p: np.ndarray) -> tuple[float, float]:
    """(time, energy) a vertex owns, flown PX4's way (planner.speed.vertex_phases priced by
    phase_energy_j); len_in or len_out NONE (< 0): the route's start or end."""
    r = p[R_ACC]
    if len_in < 0:  # start: from rest after the take-off
        return _half(0.0, 0.0, max(len_out, 0.0), 0.0, 0.0, True, p)
    if len_out < 0:  # end: braking to the acceptance circle of the last waypoint
        end_v = min(brake_speed(r, 0.0, p), plateau_speed(len_in, p))
        return _half(0.0, 0.0, len_in, end_v, r, False, p)
    v = node_speed(len_in, turn, len_out, p)
    cut = min(r, 0.5 * len_in, 0.5 * len_out)
    t, e = _half(0.0, 0.0, len_in, v, cut, False, p)
    # the arc through the vertex (planner.speed.corner_phases)
    bend = min(max(turn, 0.0), math.pi)
    arc = 2.0 * cut if bend < 1e-6 else cut * bend / math.tan(bend / 2.0)
    if arc > 0 and v > 0:
        t, e = t + arc / v, e + phase_energy_j(CRUISE, v, v, arc / v, p)
    # the next leg starts from the old velocity's projection on it (PX4 smooths each axis)
    return _half(t, e, len_out, v * max(math.cos(turn), 0.0), cut, True, p)


@compiled
def px4_polyline_cost(xy: np.ndarray, p: np.ndarray) -> tuple[float, float]:
    """(time, energy) of one polyline (n >= 2 vertices) as EnergyModel.route_cost adds the
    PX4-way terms: start, corners, end."""
    n = xy.shape[0]
    dx0, dy0 = xy[1, 0] - xy[0, 0], xy[1, 1] - xy[0, 1]
    len_in = math.hypot(dx0, dy0)
    t, e = px4_vertex_cost(NONE, 0.0, len_in, p)
    for k in range(1, n - 1):
        dx1, dy1 = xy[k + 1, 0] - xy[k, 0], xy[k + 1, 1] - xy[k, 1]
        len_out = math.hypot(dx1, dy1)
        turn = abs(math.atan2(dx0 * dy1 - dy0 * dx1, dx0 * dx1 + dy0 * dy1))
        ct, ce = px4_vertex_cost(len_in, turn, len_out, p)
        t, e = t + ct, e + ce
        dx0, dy0, len_in = dx1, dy1, len_out
    ct, ce = px4_vertex_cost(len_in, 0.0, NONE, p)
    return t + ct, e + ce
