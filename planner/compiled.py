"""The planner's compiled hot loops (numba) and how they are compiled.

`compiled` is numba.njit as battery.compiled uses it (planner may not import battery): IEEE
arithmetic as in Python and numpy (no fastmath: no reassociation, no fused multiply-add),
a division by zero gives inf/NaN as numpy does (error_model="numpy"), the machine code
cached on disk beside the source when that can be written (numba refuses to cache where it
cannot: see _choose_cache).

`physics_route_costs` prices polylines with `PhysicsModel`'s terms: the scalar code's
operations in its order, so every route's time and energy are the same floats as
`EnergyModel.route_cost`'s loop gives (tests/planner/test_optimal_fast.py holds them to the
bit); flown PX4's way the terms are this module's `px4_vertex_cost`, which the scalar terms
call too (see "PX4's way" below). The optimiser prices thousands of short windows: one
call each is what it costs.
"""

from __future__ import annotations

import functools
import logging
import math
import os
import tempfile
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba
import numpy as np
import shapely
from numba import njit
from shapely.geometry import Polygon

from planner.power import G, PowerModel
from planner.profile import Airframe, VehicleProfile
from planner.speed import GAUSS, _brake_b

_F = TypeVar("_F", bound=Callable[..., Any])
# A computed distance this close to where an answer changes is left to GEOS: far above its
# rounding (1e-12 m at 10 km), far below anything that matters.
MARGIN_M = 1e-6
# The visibility search keeps the shadows of up to this many polygons that blocked one of an
# expansion's sight lines, for its other lines.
BLOCKER_SHADOWS = 32
# where PhysicsModel's limits say "PX4's way" (the PX4-way terms follow)
PX4_FLAG = 8


def _probe() -> None:  # a function of this folder, for numba to find its cache location
    pass


def _cache_found() -> bool:
    try:
        njit(cache=True)(_probe)
    except RuntimeError:  # numba: "cannot cache function ...: no locator available"
        return False
    return True


def _choose_cache() -> bool:
    """Beside the source, else the user's cache directory (numba's own choice), else a folder
    of this user's in the temporary directory: on a read-only installation without it every
    process compiled the planner afresh (tens of seconds of CPU before the first plan). The
    same choice as battery/compiled.py's, written twice because neither package may import
    the other (docs/interfaces.md); both pick the same folder."""
    if _cache_found():
        return True
    numba.config.CACHE_DIR = os.path.join(tempfile.gettempdir(), f"eepp-numba-cache-{os.getuid()}")  # type: ignore[attr-defined]
    if _cache_found():
        return True
    logging.getLogger(__name__).warning(
        "planner: no writable cache directory for compiled code (set NUMBA_CACHE_DIR): it is "
        "compiled again in every process")
    return False


CACHE = _choose_cache()


def compiled(function: _F) -> _F:
    """numba.njit with the options above (compiled on first call), without the GIL: a plan
    made in a thread in flight (the way home re-planned, the Plan screen) held it, and the
    app's event loop and MAVSDK's callbacks stalled with it (3.75 s at worst on a loaded
    machine, 1.66 s without the GIL held)."""
    return cast(_F, njit(cache=CACHE, error_model="numpy", nogil=True)(function))


# PX4's way: route pricing compiled (trajectory = "px4"): planner.speed's vertex phases and
# their quadrature (vertex_phases, phase_energy_j) with planner.power's model, in numba.
#
# The Python reference's arithmetic in its order (the reference stays in
# tests/planner/test_px4_pricing.py as the plain construction): times agree to the last
# place or two. Energies are read from tables of their integrals, computed once per
# airframe and limits, which are closer to the exact integrals than the reference's Gauss
# rules (the tests hold both to fine quadratures) and spare the power evaluations:
# - a brake by speed (`_brake_table`: PX4's braking law's deceleration is a function of the
#   speed; within 1e-11 against the reference's 4e-7);
# - a jerk-limited ramp piece by piece where its jerk is constant (planner.speed.ramp_pieces):
#   each jerk phase from a table by (speed at its outer end, duration), the middle at a_max
#   by speed (`_ramp_tables`; the reference's rule over the whole ramp, across the kinks,
#   was off by up to 1.8e-3, now within 1e-9 of a fine quadrature);
# - cruise power by speed (within 1e-12 of PowerModel).
# Terms agree with the reference within 1e-6 (its brakes' Gauss rule).
#
# The terms take one float array (`px4_terms`): the flight limits, the braking law's b, the
# corner rule and the airframe. planner.compiled passes it at the end of PhysicsModel's
# `limits`, so the compiled optimiser prices PX4's way with the arrays it already takes.
#
# In this file with the kernels that call them: numba's disk cache of a function is renewed
# when its own file changes, not when a function it calls from another file does (a
# separate module left the optimiser pricing with the old terms).

# px4_terms' layout
A, VMAX, VMIN, CORNER_ACC, R_ACC, JERK, BRAKE_B, STOP = 0, 1, 2, 3, 4, 5, 6, 7
MASS, ROTORS, TWO_RHO_AREA, PROFILE_SHARE, WEIGHT, KAPPA, TIP, MU_K, RHO, DRAG_AREA, ETA, AVIONICS = range(8, 20)
HOVER, TABLE_DU, TABLE_N = 20, 21, 22  # hover power; the tables by speed: step and size
JERK_N, JERK_DV, JERK_NT, JERK_DT = 23, 24, 25, 26  # the jerk tables: speeds (0: none), times
BRAKE_AT, CRUISE_AT, ACCEL_AT, UP_AT, DOWN_AT = 27, 28, 29, 30, 31  # where each table starts
TERMS = 32  # then the tables
TABLE_POINTS = 1001
# the jerk tables' speeds (0 .. v_max) and durations (0 .. a / j): set by their error against
# a fine quadrature (docs/planner.md, "Ramps from tables")
JERK_SPEEDS, JERK_TIMES = 201, 33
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
    out[HOVER], out[TABLE_DU], out[TABLE_N] = PowerModel(af).hover_power_w(), f.v_max_mps / (TABLE_POINTS - 1), TABLE_POINTS
    tables = [np.concatenate(_brake_table(af, f.a_max_mps2, out[BRAKE_B], f.v_max_mps, TABLE_POINTS)),
              *_ramp_tables(af, f.a_max_mps2, f.jerk_mps3, f.v_max_mps)]
    if f.jerk_mps3 > 0:
        out[JERK_N], out[JERK_DV] = JERK_SPEEDS, f.v_max_mps / (JERK_SPEEDS - 1)
        out[JERK_NT], out[JERK_DT] = JERK_TIMES, f.a_max_mps2 / f.jerk_mps3 / (JERK_TIMES - 1)
    at = TERMS
    for where, table in zip((BRAKE_AT, CRUISE_AT, ACCEL_AT, UP_AT, DOWN_AT), tables, strict=True):
        out[where] = at
        at += table.size
    return np.concatenate([out, *tables])


def _running_integral(f: Callable[[np.ndarray], np.ndarray], step: float, points: int) -> np.ndarray:
    """The integral of a smooth f from 0 to k step, k = 0 .. points - 1: the 8-point Gauss rule
    on each step (exact to rounding), added up. f takes the points of every step at once, an
    array of shape (points - 1, 8), and gives its values in the last two axes (any before)."""
    x, w = GAUSS
    at = (np.arange(points - 1)[:, None] + 0.5 * (x + 1.0)) * step
    cells = (f(at) * w).sum(axis=-1) * 0.5 * step
    return np.concatenate([np.zeros(cells.shape[:-1] + (1,)), np.cumsum(cells, axis=-1)], axis=-1)


@functools.lru_cache(maxsize=32)
def _brake_table(airframe: Airframe, a: float, b: float, v_max: float, points: int) -> tuple[np.ndarray, np.ndarray]:
    """The energy of PX4's braking law by speed rather than by time. Braking at
    a(s) = 2 a s / (2 s + b), dt = ds / a(s), so from u down to w it takes
    integral_w^u P(s, -a(s)) (1/a + b / (2 a s)) ds = H(u) - H(w) + b / (2 a) P_hover ln(u / w)
    with H(u) = integral_0^u g, g(s) = P(s, -a(s)) / a + b / (2 a) (P(s, -a(s)) - P_hover) / s
    smooth (the log carries the singularity at rest). H and g at `points` speeds from 0 to
    v_max: H by the 8-point Gauss rule on each step (exact to rounding: g is smooth), read
    back by cubic Hermite interpolation with g as slope."""
    power = PowerModel(airframe)
    hover = power.hover_power_w()

    def slope(s: np.ndarray) -> np.ndarray:
        decel = 2 * a * s / (2 * s + b) if b > 0 else np.full_like(s, a)
        p_s = power.flight_power_w(s, -decel)
        return p_s / a + (b / (2 * a)) * (p_s - hover) / s

    du = v_max / (points - 1)
    speeds = np.arange(points) * du
    speeds[0] = 1e-3 * du  # the slope's limit at rest, where it is 0/0 as written
    return _running_integral(slope, du, points), slope(speeds)


@functools.lru_cache(maxsize=32)
def _ramp_tables(airframe: Airframe, a: float, j: float, v_max: float) -> list[np.ndarray]:
    """The tables of cruise and of a jerk-limited speed-up (planner.speed.ramp_pieces) by
    speed: [cruise, accel, up, down], each one flat array (the last three empty without a
    jerk limit j > 0: a ramp at constant acceleration keeps the Gauss rule, exact there).
    - cruise: P(u, 0) at TABLE_POINTS speeds u from 0 to v_max (read back by a cubic through
      the four nearest speeds);
    - accel, the piece at a_max: from u to w it costs (G(w) - G(u)) / a, G(u) = integral_0^u
      P(s, a) ds: G at the same speeds, then its slope P(u, a) (read back by cubic Hermite,
      as the braking table);
    - up, jerking up for tau from speed v: U(v, tau) = integral_0^tau P(v + j t^2 / 2, j t) dt;
      down, jerking down for tau to speed v: D(v, tau) = integral_0^tau P(v - j t^2 / 2, j t) dt:
      each at JERK_SPEEDS speeds 0 .. v_max by JERK_TIMES durations 0 .. a / j (a row a
      speed), then its slope in tau, the power at tau (read back by cubic Hermite in tau,
      cubic through the four nearest speeds).
    Read-only: every model of this airframe and limits shares them."""
    power = PowerModel(airframe)
    du = v_max / (TABLE_POINTS - 1)
    speeds = np.arange(TABLE_POINTS) * du
    out = [power.flight_power_w(speeds)]
    if j > 0:
        out.append(np.concatenate([_running_integral(lambda s: power.flight_power_w(s, a), du, TABLE_POINTS),
                                   power.flight_power_w(speeds, a)]))
        v = np.linspace(0.0, v_max, JERK_SPEEDS)[:, None]
        dt = a / j / (JERK_TIMES - 1)
        tau = np.arange(JERK_TIMES) * dt

        def jerk_power(t: np.ndarray, sign: float, v: np.ndarray) -> np.ndarray:
            return power.flight_power_w(v + sign * 0.5 * j * t * t, j * t)

        for sign in (1.0, -1.0):  # up from v, down to v
            along = _running_integral(functools.partial(jerk_power, sign=sign, v=v[..., None]), dt, JERK_TIMES)
            out.append(np.concatenate([along.ravel(), jerk_power(tau, sign, v).ravel()]))
    else:
        out += [np.zeros(0)] * 3
    for table in out:
        table.flags.writeable = False
    return out


@compiled
def _brake_energy_j(top: float, end: float, p: np.ndarray) -> float:
    """Energy of braking by PX4's law from `top` down to `end` (> 0), from the table."""
    at = int(p[BRAKE_AT])
    e = _table_h(top, p, at) - _table_h(end, p, at)
    return e + p[BRAKE_B] / (2.0 * p[A]) * p[HOVER] * math.log(top / end) if p[BRAKE_B] > 0 else e


@compiled
def _table_h(u: float, p: np.ndarray, at: int) -> float:
    """H(u) by cubic Hermite interpolation of a table by speed at p[at:] (H at each speed,
    then its slope g)."""
    n, du = int(p[TABLE_N]), p[TABLE_DU]
    x = u / du
    i = min(int(x), n - 2)
    w = x - i
    h0, h1 = p[at + i], p[at + i + 1]
    g0, g1 = p[at + n + i] * du, p[at + n + i + 1] * du
    w2, w3 = w * w, w * w * w
    return (h0 * (2 * w3 - 3 * w2 + 1) + g0 * (w3 - 2 * w2 + w) + h1 * (-2 * w3 + 3 * w2) + g1 * (w3 - w2))


@compiled
def _cubic_at(x: float, n: int) -> tuple[int, float, float, float, float]:
    """x (in steps of a table of n >= 4 points) between table points: the first of the four
    nearest points and their Lagrange weights (one-sided at the table's ends)."""
    i = min(max(int(x) - 1, 0), n - 4)
    s = x - i
    a, b, c, d = s, s - 1.0, s - 2.0, s - 3.0
    return i, -b * c * d / 6.0, a * c * d / 2.0, -a * b * d / 2.0, a * b * c / 6.0


@compiled
def _cruise_power_w(v: float, p: np.ndarray) -> float:
    """PowerModel.flight_power_w(v) from the cruise table (a cubic through the four nearest
    speeds: within 1e-12 of it)."""
    i, l0, l1, l2, l3 = _cubic_at(v / p[TABLE_DU], int(p[TABLE_N]))
    at = int(p[CRUISE_AT]) + i
    return ((l0 * p[at] + l1 * p[at + 1]) + (l2 * p[at + 2] + l3 * p[at + 3]))


@compiled
def _jerk_energy_j(v: float, tau: float, p: np.ndarray, at: int) -> float:
    """A jerk phase's energy from its table at p[at:] (`_ramp_tables`' up or down): jerking
    up for tau from speed v, or down for tau to speed v."""
    nv, nt, dt = int(p[JERK_N]), int(p[JERK_NT]), p[JERK_DT]
    i, l0, l1, l2, l3 = _cubic_at(v / p[JERK_DV], nv)
    y = tau / dt
    k = min(int(y), nt - 2)
    w = y - k
    w2, w3 = w * w, w * w * w
    b0, b1, b2, b3 = 2 * w3 - 3 * w2 + 1, (w3 - 2 * w2 + w) * dt, -2 * w3 + 3 * w2, (w3 - w2) * dt
    row = at + i * nt + k
    slope = nv * nt  # the slopes' table follows the values'
    e = 0.0
    for l_m in (l0, l1, l2, l3):
        e += l_m * ((b0 * p[row] + b1 * p[row + slope]) + (b2 * p[row + 1] + b3 * p[row + 1 + slope]))
        row += nt
    return e


@compiled
def _ramp_energy_j(v0: float, v1: float, duration: float, p: np.ndarray) -> float:
    """A ramp's energy piece by piece where its jerk is constant (planner.speed.ramp_pieces):
    its jerk phases and the middle at a_max from the tables. A ramp at constant acceleration
    (no jerk limit) and a slowing one (which no route has: slowing is a brake) by the
    reference's Gauss rule on each piece."""
    a, j = p[A], p[JERK]
    t1 = min(a / j, duration / 2.0) if j > 0 else duration
    if p[JERK_N] <= 0 or v1 < v0:
        e = _ramp_gauss_j(v0, v1, duration, 0.0, t1, p)
        if t1 < duration:
            if duration - t1 > t1:
                e += _ramp_gauss_j(v0, v1, duration, t1, duration - t1, p)
            e += _ramp_gauss_j(v0, v1, duration, duration - t1, duration, p)
        return e
    e = _jerk_energy_j(v0, t1, p, int(p[UP_AT])) + _jerk_energy_j(v1, t1, p, int(p[DOWN_AT]))
    if duration - t1 > t1:  # the middle at a_max (planner.speed._ramp_state's)
        lo = v0 + 0.5 * j * t1 * t1
        hi = lo + (j * t1) * (duration - 2.0 * t1)
        at = int(p[ACCEL_AT])
        e += (_table_h(hi, p, at) - _table_h(lo, p, at)) / a
    return e


@compiled
def px4_power_w(v: float, acc: float, p: np.ndarray) -> float:
    """PowerModel.flight_power_w(v, acc) of one state (level flight). Its arithmetic but for
    what cannot matter in flight, which halves the time (a few units in the last place):
    sqrt for hypot, |v|^3 multiplied out, no guards against a thrust of 0 (it is >= m g),
    Newton's steps stopped at their fixed point."""
    rho_f = 0.5 * p[RHO] * p[DRAG_AREA]
    horizontal = p[MASS] * acc + rho_f * (v * v)
    vertical = p[MASS] * G
    thrust = math.sqrt(horizontal * horizontal + vertical * vertical)
    per_rotor = thrust / p[ROTORS]
    # induced velocity: Glauert's equation by Newton's method from the hover value
    vh2 = per_rotor / p[TWO_RHO_AREA]
    vh = math.sqrt(vh2)
    vi = vh
    v2 = v * v
    for _ in range(NEWTON_STEPS):
        root = math.sqrt(v2 + vi * vi)
        nxt = vi - (vi * root - vh2) / (root + vi * vi / root)
        if nxt == vi:
            break
        vi = nxt
    induced = p[KAPPA] * thrust * vi
    tip = p[TIP] * math.sqrt(thrust / p[WEIGHT])
    mu = v / tip
    profile = p[PROFILE_SHARE] * thrust * vh * (1.0 + p[MU_K] * mu * mu)
    parasite = rho_f * (v * v * abs(v))
    return max(induced + profile + parasite, 0.0) / p[ETA] + p[AVIONICS]


@compiled
def _px4_ramp_time_s(dv: float, p: np.ndarray) -> float:
    a, j = p[A], p[JERK]
    dv = abs(dv)
    if j <= 0:
        return dv / a
    if dv >= a * a / j:
        return dv / a + a / j
    return 2.0 * math.sqrt(dv / j)


@compiled
def _px4_brake_speed(distance_m: float, final_mps: float, p: np.ndarray) -> float:
    a, b = p[A], p[BRAKE_B]
    c = 2.0 * a * max(distance_m, 0.0) + final_mps * final_mps
    return 0.5 * (-b + math.sqrt(b * b + 4.0 * c))


@compiled
def _px4_plateau_speed(length_m: float, p: np.ndarray) -> float:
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
    return min(p[VMAX], reach, _px4_brake_speed(half, 0.0, p))


@compiled
def _px4_node_speed(len_in: float, top_in: float, half: float, len_out: float, top_out: float,
                    p: np.ndarray) -> float:
    """planner.speed.node_speed (px4), given both legs' plateaus and half = tan(turn / 2)."""
    r = p[R_ACC]
    cap = _px4_brake_speed(len_out, 0.0, p) if len_out >= r else _px4_brake_speed(r, 0.0, p)
    if p[STOP] > 0:
        corner = p[VMIN]
    elif half <= 1e-12:
        corner = p[VMAX]
    else:
        corner = min(max(math.sqrt(p[CORNER_ACC] * r / half), p[VMIN]), p[VMAX])
    v = min(corner, cap)
    if len_in >= 2.0 * r:
        v = min(v, top_in)
    if len_out >= 2.0 * r:
        v = min(v, top_out)
    return v


@compiled
def _px4_ramp_state(v0: float, v1: float, duration: float, t: float, p: np.ndarray) -> tuple[float, float]:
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
def _px4_brake_state(v0: float, v1: float, t: float, p: np.ndarray) -> tuple[float, float]:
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
def _ramp_weighted_power(v0: float, v1: float, duration: float, lo: float, hi: float, q: int,
                         p: np.ndarray) -> float:
    """Gauss point q on [lo, hi] of a ramp: its weight times the power there."""
    t = lo + 0.5 * (NODES[q] + 1.0) * (hi - lo)
    v, acc = _px4_ramp_state(v0, v1, duration, t, p)
    return WEIGHTS[q] * px4_power_w(v, acc, p)


@compiled
def _ramp_gauss_j(v0: float, v1: float, duration: float, lo: float, hi: float, p: np.ndarray) -> float:
    """planner.speed.phase_energy_j's Gauss rule on the piece [lo, hi] of a ramp (the weighted
    powers added as numpy's pairwise sum adds eight)."""
    w0, w1 = _ramp_weighted_power(v0, v1, duration, lo, hi, 0, p), _ramp_weighted_power(v0, v1, duration, lo, hi, 1, p)
    w2, w3 = _ramp_weighted_power(v0, v1, duration, lo, hi, 2, p), _ramp_weighted_power(v0, v1, duration, lo, hi, 3, p)
    w4, w5 = _ramp_weighted_power(v0, v1, duration, lo, hi, 4, p), _ramp_weighted_power(v0, v1, duration, lo, hi, 5, p)
    w6, w7 = _ramp_weighted_power(v0, v1, duration, lo, hi, 6, p), _ramp_weighted_power(v0, v1, duration, lo, hi, 7, p)
    total = ((w0 + w1) + (w2 + w3)) + ((w4 + w5) + (w6 + w7))
    return total * 0.5 * (hi - lo)


@compiled
def px4_phase_energy_j(kind: int, v0: float, v1: float, duration: float, p: np.ndarray) -> float:
    """planner.speed.phase_energy_j from the tables: cruise at v0, a ramp piece by piece, a
    brake down to where the phase ends (a short leg cuts it short)."""
    if duration <= 0:
        return 0.0
    if kind == CRUISE:
        return _cruise_power_w(v0, p) * duration
    if kind == BRAKE:
        return _brake_energy_j(v0, _px4_brake_state(v0, v1, duration, p)[0], p)
    return _ramp_energy_j(v0, v1, duration, p)


@compiled
def _px4_half(t: float, e: float, length: float, top: float, v_vertex: float, cut: float, outbound: bool,
              p: np.ndarray) -> tuple[float, float]:
    """planner.speed.half_phases, each phase's time and energy added to (t, e) in flying order
    (`top`: the leg's plateau)."""
    room = max(0.5 * length - cut, 0.0)
    if top <= 0 or room <= 0:
        return t, e
    v = min(v_vertex, top)
    if outbound or v <= 0:
        kind, c0, c1 = RAMP, v, top
        duration = _px4_ramp_time_s(top - v, p)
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
    cut = distance > room
    if cut:  # a short segment: the change scaled into the room it has
        duration *= room / distance
        distance = room
    cruise_s = (room - distance) / top
    if kind == RAMP:
        change = _ramp_energy_j(c0, c1, duration, p) if duration > 0 else 0.0
    elif duration > 0:  # a brake: where it ends is solved for only when a short leg cuts it
        change = _brake_energy_j(c0, _px4_brake_state(c0, c1, duration, p)[0] if cut else max(c1, 1e-6), p)
    else:
        change = 0.0
    cruise = _cruise_power_w(top, p) * cruise_s if cruise_s > 0 else 0.0
    if outbound:
        return t + duration + cruise_s, e + change + cruise
    return t + cruise_s + duration, e + cruise + change


@compiled
def px4_vertex_cost(len_in: float, turn: float, len_out: float, p: np.ndarray) -> tuple[float, float]:
    """(time, energy) a vertex owns, flown PX4's way (planner.speed.vertex_phases priced by
    phase_energy_j); len_in or len_out NONE (< 0): the route's start or end."""
    top_in = _px4_plateau_speed(len_in, p) if len_in >= 0 else 0.0
    top_out = _px4_plateau_speed(max(len_out, 0.0), p)
    return _px4_vertex(len_in, top_in, turn, len_out, top_out, p)


@compiled
def _px4_vertex(len_in: float, top_in: float, turn: float, len_out: float, top_out: float,
                p: np.ndarray) -> tuple[float, float]:
    """px4_vertex_cost given both legs' plateaus (a polyline's legs are each two vertices'
    and are priced in many windows: px4_vertices_cost works each out once)."""
    r = p[R_ACC]
    if len_in < 0:  # start: from rest after the take-off
        return _px4_half(0.0, 0.0, max(len_out, 0.0), top_out, 0.0, 0.0, True, p)
    if len_out < 0:  # end: braking to the acceptance circle of the last waypoint
        end_v = min(_px4_brake_speed(r, 0.0, p), top_in)
        return _px4_half(0.0, 0.0, len_in, top_in, end_v, r, False, p)
    bend = min(max(turn, 0.0), math.pi)
    half = math.tan(bend / 2.0)
    v = _px4_node_speed(len_in, top_in, half, len_out, top_out, p)
    cut = min(r, 0.5 * len_in, 0.5 * len_out)
    t, e = _px4_half(0.0, 0.0, len_in, top_in, v, cut, False, p)
    # the arc through the vertex (planner.speed.corner_phases)
    arc = 2.0 * cut if bend < 1e-6 else cut * bend / half
    if arc > 0 and v > 0:
        t, e = t + arc / v, e + _cruise_power_w(v, p) * (arc / v)
    # the next leg starts from the old velocity's projection on it (PX4 smooths each axis)
    return _px4_half(t, e, len_out, top_out, v * max(math.cos(turn), 0.0), cut, True, p)


@compiled
def _px4_leg(xy: np.ndarray, k: int) -> tuple[float, float, float]:
    """Leg k of a polyline: its direction and length."""
    dx, dy = xy[k + 1, 0] - xy[k, 0], xy[k + 1, 1] - xy[k, 1]
    return dx, dy, math.hypot(dx, dy)


@compiled
def px4_vertices_cost(xy: np.ndarray, first: int, last: int, p: np.ndarray) -> tuple[float, float]:
    """(time, energy) of the terms of vertices first..last of a polyline (n >= 2 vertices)
    added in order: vertex 0 is its start, vertex n - 1 its end (a window of a route that
    moves one vertex k needs only k - 1..k + 1: the others' terms do not change)."""
    n = xy.shape[0]
    t, e = 0.0, 0.0
    dx0 = dy0 = len_in = top_in = 0.0
    if first > 0:
        dx0, dy0, len_in = _px4_leg(xy, first - 1)
        top_in = _px4_plateau_speed(len_in, p)
    for k in range(first, last + 1):
        if k == n - 1:
            ct, ce = _px4_vertex(len_in, top_in, 0.0, NONE, 0.0, p)
        else:
            dx1, dy1, len_out = _px4_leg(xy, k)
            top_out = _px4_plateau_speed(len_out, p)
            if k == 0:
                ct, ce = _px4_vertex(NONE, 0.0, 0.0, len_out, top_out, p)
            else:
                turn = abs(math.atan2(dx0 * dy1 - dy0 * dx1, dx0 * dx1 + dy0 * dy1))
                ct, ce = _px4_vertex(len_in, top_in, turn, len_out, top_out, p)
            dx0, dy0, len_in, top_in = dx1, dy1, len_out, top_out
        t, e = t + ct, e + ce
    return t, e


@compiled
def px4_polyline_cost(xy: np.ndarray, p: np.ndarray) -> tuple[float, float]:
    """(time, energy) of one polyline (n >= 2 vertices) as EnergyModel.route_cost adds the
    PX4-way terms: start, corners, end."""
    return px4_vertices_cost(xy, 0, xy.shape[0] - 1, p)


@compiled
def _lookup(table: np.ndarray, i: int, w: float) -> float:
    return table[i] * (1.0 - w) + table[i + 1] * w


@compiled
def _half(length: float, v: float, table: np.ndarray, cruise: np.ndarray, a: float, vmax: float,
          du: float, last: int) -> tuple[float, float]:
    """PhysicsModel._half: half a segment between a vertex passed at v and its midpoint."""
    p = min(vmax, math.sqrt(a * max(length, 0.0)))
    if p <= 0.0:
        return 0.0, 0.0
    x = p / du
    i = min(int(x), last)
    w = x - i
    at_p = _lookup(table, i, w)
    cruise_w = _lookup(cruise, i, w)
    x = v / du
    i = min(int(x), last)
    w = x - i
    at_v = _lookup(table, i, w)
    t_ramp = (p - v) / a
    rest = max(0.5 * length - (p * p - v * v) / (2 * a), 0.0)
    t_cruise = rest / p
    return t_ramp + t_cruise, (at_p - at_v) + cruise_w * t_cruise


@compiled
def _polyline_cost(xy: np.ndarray, f_acc: np.ndarray, f_dec: np.ndarray, cruise: np.ndarray,
                   limits: np.ndarray, stop_rule: bool) -> tuple[float, float]:
    """(time, energy) of one polyline (n >= 2 vertices), as `route_cost` adds its terms
    (flown PX4's way when limits[PX4_FLAG] is set: px4_polyline_cost with the terms after it)."""
    if limits[PX4_FLAG] > 0:
        return px4_polyline_cost(xy, limits[PX4_FLAG + 1:])
    a, vmax, vmin, corner_acc, r_acc, yaw_rate, hover_w, du = (
        limits[0], limits[1], limits[2], limits[3], limits[4], limits[5], limits[6], limits[7])
    last = len(cruise) - 2
    n = xy.shape[0]
    dx0, dy0 = xy[1, 0] - xy[0, 0], xy[1, 1] - xy[0, 1]
    len_in = math.hypot(dx0, dy0)
    t, e = _half(len_in, 0.0, f_acc, cruise, a, vmax, du, last)
    for k in range(1, n - 1):
        dx1, dy1 = xy[k + 1, 0] - xy[k, 0], xy[k + 1, 1] - xy[k, 1]
        len_out = math.hypot(dx1, dy1)
        turn = abs(math.atan2(dx0 * dy1 - dy0 * dx1, dx0 * dx1 + dy0 * dy1))
        # planner.speed.node_speed: the corner speed capped by both plateaus
        if stop_rule:
            v = vmin
        else:
            half_turn = math.tan(min(max(turn, 0.0), math.pi) / 2.0)
            if half_turn <= 1e-12:
                v = vmax
            else:
                v = min(max(math.sqrt(corner_acc * r_acc / half_turn), vmin), vmax)
        v = min(v, min(vmax, math.sqrt(a * max(len_in, 0.0))), min(vmax, math.sqrt(a * max(len_out, 0.0))))
        t1, e1 = _half(len_in, v, f_dec, cruise, a, vmax, du, last)
        t2, e2 = _half(len_out, v, f_acc, cruise, a, vmax, du, last)
        t_stop = turn / yaw_rate if v <= 1e-9 else 0.0
        t, e = t + (t1 + t2 + t_stop), e + (e1 + e2 + t_stop * hover_w)
        dx0, dy0, len_in = dx1, dy1, len_out
    ct, ce = _half(len_in, 0.0, f_dec, cruise, a, vmax, du, last)
    return t + ct, e + ce


@compiled
def _window_cost(win: np.ndarray, first: int, last: int, f_acc: np.ndarray, f_dec: np.ndarray, cruise: np.ndarray,
                 limits: np.ndarray, stop_rule: bool) -> tuple[float, float]:
    """What the optimiser compares when it changes a window: the window's cost, or flown
    PX4's way only the terms of the vertices first..last (clipped to the window) the change
    alters (a PX4-way term costs some 50 times a table term; the others are the same in
    every trial)."""
    if limits[PX4_FLAG] > 0:
        return px4_vertices_cost(win, max(first, 0), min(last, win.shape[0] - 1), limits[PX4_FLAG + 1:])
    return _polyline_cost(win, f_acc, f_dec, cruise, limits, stop_rule)


@compiled
def physics_route_costs(xys: np.ndarray, f_acc: np.ndarray, f_dec: np.ndarray, cruise: np.ndarray,
                        limits: np.ndarray, stop_rule: bool) -> tuple[np.ndarray, np.ndarray]:
    """(times, energies) of m polylines of n >= 2 vertices, shape (m, n, 2). `limits`:
    a_max, v_max, v_min, corner_accel, acceptance radius, yaw rate (rad/s), hover power,
    table step du, then 1 to fly PX4's way (else 0) and px4_terms
    (planner.energy.PhysicsModel builds it)."""
    m = xys.shape[0]
    times, energies = np.empty(m), np.empty(m)
    for r in range(m):
        times[r], energies[r] = _polyline_cost(xys[r], f_acc, f_dec, cruise, limits, stop_rule)
    return times, energies


@compiled
def _point_segment_d2(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    dx, dy = bx - ax, by - ay
    den = dx * dx + dy * dy
    t = 0.0 if den <= 0.0 else min(max(((px - ax) * dx + (py - ay) * dy) / den, 0.0), 1.0)
    ex, ey = ax + t * dx - px, ay + t * dy - py
    return ex * ex + ey * ey


@compiled
def _segments_d2(ax: float, ay: float, bx: float, by: float, cx: float, cy: float, dx: float,
                 dy: float) -> float:
    """Squared distance between segments ab and cd (0 where they cross)."""
    o1 = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    o2 = (bx - ax) * (dy - ay) - (by - ay) * (dx - ax)
    o3 = (dx - cx) * (ay - cy) - (dy - cy) * (ax - cx)
    o4 = (dx - cx) * (by - cy) - (dy - cy) * (bx - cx)
    if ((o1 > 0.0 and o2 < 0.0) or (o1 < 0.0 and o2 > 0.0)) and ((o3 > 0.0 and o4 < 0.0) or (o3 < 0.0 and o4 > 0.0)):
        return 0.0
    return min(_point_segment_d2(ax, ay, cx, cy, dx, dy), _point_segment_d2(bx, by, cx, cy, dx, dy),
               _point_segment_d2(cx, cy, ax, ay, bx, by), _point_segment_d2(dx, dy, ax, ay, bx, by))


@compiled
def _crosses_surely(ax: float, ay: float, bx: float, by: float, cx: float, cy: float, dx: float, dy: float,
                    margin: float) -> bool:
    """Do segments ab and cd cross with each one's ends more than `margin` either side of
    the other's line (so that rounding cannot have decided it)?"""
    ux, uy, vx, vy = bx - ax, by - ay, dx - cx, dy - cy
    o1 = ux * (cy - ay) - uy * (cx - ax)
    o2 = ux * (dy - ay) - uy * (dx - ax)
    o3 = vx * (ay - cy) - vy * (ax - cx)
    o4 = vx * (by - cy) - vy * (bx - cx)
    ab, cd = margin * math.hypot(ux, uy), margin * math.hypot(vx, vy)
    return ((o1 > ab and o2 < -ab) or (o1 < -ab and o2 > ab)) and ((o3 > cd and o4 < -cd) or (o3 < -cd and o4 > cd))


@compiled
def _rings_distance(ax: float, ay: float, bx: float, by: float, edges: np.ndarray, lo: int, hi: int,
                    margin: float, far: float) -> tuple[float, bool, bool]:
    """(distance from segment ab to the edges lo:hi of a polygon's rings, is a inside the
    polygon by the even-odd rule, does ab surely cross one of the edges); at the first sure
    crossing (0, False, True) without looking further. An edge with both ends more than
    `far` (> 0) to one side of ab's line is farther than that from ab and cannot cross it:
    its distance is not worked out (counted as inf; the callers only compare the distance
    with thresholds below `far`)."""
    d2 = math.inf
    inside = False
    ux, uy = bx - ax, by - ay
    reach = far * math.hypot(ux, uy) if far > 0.0 else math.inf  # a cross product's scale
    for j in range(lo, hi):
        x0, y0, x1, y1 = edges[j, 0], edges[j, 1], edges[j, 2], edges[j, 3]
        if (y0 > ay) != (y1 > ay) and ax < x0 + (ay - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
        c0 = ux * (y0 - ay) - uy * (x0 - ax)
        c1 = ux * (y1 - ay) - uy * (x1 - ax)
        if (c0 > reach and c1 > reach) or (c0 < -reach and c1 < -reach):
            continue
        e2 = _segments_d2(ax, ay, bx, by, x0, y0, x1, y1)
        if e2 == 0.0 and _crosses_surely(ax, ay, bx, by, x0, y0, x1, y1, margin):
            return 0.0, False, True  # blocked, whatever the rest (a blocked line usually is)
        d2 = min(d2, e2)
    return math.sqrt(d2), inside, False


@compiled
def _box_aside(ax: float, ay: float, bx: float, by: float, x0: float, y0: float, x1: float, y1: float,
               reach: float) -> bool:
    """Are the box's four corners all to one side of the line through a and b, each with a
    cross product (b - a) x (corner - a) beyond `reach`?"""
    ux, uy = bx - ax, by - ay
    c00 = ux * (y0 - ay) - uy * (x0 - ax)
    c01 = ux * (y1 - ay) - uy * (x0 - ax)
    c10 = ux * (y0 - ay) - uy * (x1 - ax)
    c11 = ux * (y1 - ay) - uy * (x1 - ax)
    if c00 > reach and c01 > reach and c10 > reach and c11 > reach:
        return True
    return c00 < -reach and c01 < -reach and c10 < -reach and c11 < -reach


@compiled
def _segment_blocker(ax: float, ay: float, bx: float, by: float, edges: np.ndarray, first_edge: np.ndarray,
                    boxes: np.ndarray, grid: np.ndarray, cell_first: np.ndarray, cell_items: np.ndarray,
                    boundary_edges: np.ndarray, clear: float, tolerance: float, margin: float,
                    stamp: np.ndarray, tag: int) -> tuple[int, int]:
    """(`clearance_status` of one segment, the polygon that surely blocks it or -1); `stamp`
    marks the polygons already looked at for this `tag` (a polygon is listed in every cell
    its box meets)."""
    status = 1
    # distances beyond this are as good as infinite: every threshold is at most clear + margin
    far = 2.0 * (clear + 2.0 * margin)
    reach = far * math.hypot(bx - ax, by - ay)  # as a cross product with ab
    d, inside, _ = _rings_distance(ax, ay, bx, by, boundary_edges, 0, boundary_edges.shape[0], margin, far)
    if d <= margin or not inside:
        # it meets the boundary: surely out only where an end lies beyond the tolerance
        status = -1
        for px, py in ((ax, ay), (bx, by)):
            d, inside, _ = _rings_distance(px, py, px, py, boundary_edges, 0, boundary_edges.shape[0], margin, 0.0)
            if not inside and d > tolerance + margin:
                return 0, -1
    gx, gy, cell = grid[0], grid[1], grid[2]
    nx, ny = int(grid[3]), int(grid[4])
    lx, hx, ly, hy = min(ax, bx), max(ax, bx), min(ay, by), max(ay, by)
    i0 = max(int(math.floor((lx - gx) / cell)), 0)
    i1 = min(int(math.floor((hx - gx) / cell)), nx - 1)
    j0 = max(int(math.floor((ly - gy) / cell)), 0)
    j1 = min(int(math.floor((hy - gy) / cell)), ny - 1)
    reach_cell = (0.7072 * cell + 1e-6) ** 2  # half the cell's diagonal
    # from a's corner of the box: a blocked line is usually blocked near its start (the
    # answer does not depend on the order)
    step_i, step_j = (1 if bx >= ax else -1), (1 if by >= ay else -1)
    for nj in range(j1 - j0 + 1):
        cj = j0 + nj if step_j > 0 else j1 - nj
        for ni in range(i1 - i0 + 1):
            ci = i0 + ni if step_i > 0 else i1 - ni
            cx, cy = gx + (ci + 0.5) * cell, gy + (cj + 0.5) * cell
            if _point_segment_d2(cx, cy, ax, ay, bx, by) > reach_cell:
                continue  # the cell's boxes are all grown boxes: only cells the segment crosses
            c = cj * nx + ci
            for k in range(cell_first[c], cell_first[c + 1]):
                p = cell_items[k]
                if stamp[p] == tag:
                    continue
                stamp[p] = tag
                if boxes[p, 0] > hx or boxes[p, 2] < lx or boxes[p, 1] > hy or boxes[p, 3] < ly:
                    continue
                if _box_aside(ax, ay, bx, by, boxes[p, 0], boxes[p, 1], boxes[p, 2], boxes[p, 3], reach):
                    continue  # the polygon lies to one side of the line, farther than any threshold
                d, inside, crossed = _rings_distance(ax, ay, bx, by, edges, first_edge[p], first_edge[p + 1], margin,
                                                     far)
                # inside is trusted only away from the rings (with no clearance, touching is allowed)
                if crossed or (inside and d > margin) or d < clear - margin:
                    return 0, p
                if d <= clear + margin:
                    status = -1
    return status, -1


@compiled
def _segment_status(ax: float, ay: float, bx: float, by: float, edges: np.ndarray, first_edge: np.ndarray,
                    boxes: np.ndarray, grid: np.ndarray, cell_first: np.ndarray, cell_items: np.ndarray,
                    boundary_edges: np.ndarray, clear: float, tolerance: float, margin: float,
                    stamp: np.ndarray, tag: int) -> int:
    """`clearance_status` of one segment (`_segment_blocker`'s status)."""
    return _segment_blocker(ax, ay, bx, by, edges, first_edge, boxes, grid, cell_first, cell_items, boundary_edges,
                            clear, tolerance, margin, stamp, tag)[0]


@compiled
def clearance_status(ends: np.ndarray, edges: np.ndarray, first_edge: np.ndarray, boxes: np.ndarray,
                     grid: np.ndarray, cell_first: np.ndarray, cell_items: np.ndarray,
                     boundary_edges: np.ndarray, clear: float, tolerance: float, margin: float) -> np.ndarray:
    """For each segment ends[i, 0] -> ends[i, 1]: 1 when it surely stays inside the boundary
    grown by `tolerance` and more than `clear` from every polygon (clear = 0: does not
    touch any), 0 when it surely does not,
    -1 when a computed distance lies within `margin` of where the answer changes (rounding
    could decide it: the caller asks GEOS). Polygon p's ring edges (x0, y0, x1, y1) are
    edges[first_edge[p]:first_edge[p + 1]], its box boxes[p] (x0, y0, x1, y1) grown by
    clear + margin; `grid` (x0, y0, cell, nx, ny) holds, in cell_items[cell_first[c]:
    cell_first[c + 1]], the polygons whose grown box meets cell c (row-major, x fastest)."""
    n = ends.shape[0]
    out = np.empty(n, dtype=np.int8)
    stamp = np.full(boxes.shape[0], -1, dtype=np.int64)
    for i in range(n):
        out[i] = _segment_status(ends[i, 0, 0], ends[i, 0, 1], ends[i, 1, 0], ends[i, 1, 1], edges, first_edge,
                                 boxes, grid, cell_first, cell_items, boundary_edges, clear, tolerance, margin,
                                 stamp, i)
    return out


@compiled
def _chord_end(vx: float, vy: float, px: float, py: float, r_acc: float, sign: float) -> tuple[float, float]:
    """planner.optimal._Checker.chord_ends for one side: the point r_acc (at most half the
    leg) from vertex v towards p (sign -1: the leg arriving from p, +1: leaving to p)."""
    dx, dy = (vx - px, vy - py) if sign < 0 else (px - vx, py - vy)
    length = math.hypot(dx, dy)
    scale = min(r_acc, 0.5 * length)
    den = max(length, 1e-12)
    if sign < 0:
        return vx - dx / den * scale, vy - dy / den * scale
    return vx + dx / den * scale, vy + dy / den * scale


@compiled
def _polyline_status(w: np.ndarray, r_acc: float, edges: np.ndarray, first_edge: np.ndarray, boxes: np.ndarray,
                     grid: np.ndarray, cell_first: np.ndarray, cell_items: np.ndarray, boundary_edges: np.ndarray,
                     clear: float, tolerance: float, margin: float, stamp: np.ndarray, tag: int) -> tuple[int, int]:
    """planner.optimal._Checker.route_ok of a polyline (its legs, then the corner chords):
    (1 safe, 0 not, -1 GEOS must say; the last stamp tag used)."""
    status = 1
    for j in range(len(w) - 1):
        tag += 1
        s = _segment_status(w[j, 0], w[j, 1], w[j + 1, 0], w[j + 1, 1], edges, first_edge, boxes, grid,
                            cell_first, cell_items, boundary_edges, clear, tolerance, margin, stamp, tag)
        if s == 0:
            return 0, tag
        if s < 0:
            status = -1
    if r_acc > 0:
        for j in range(1, len(w) - 1):
            a0, a1 = _chord_end(w[j, 0], w[j, 1], w[j - 1, 0], w[j - 1, 1], r_acc, -1.0)
            b0, b1 = _chord_end(w[j, 0], w[j, 1], w[j + 1, 0], w[j + 1, 1], r_acc, 1.0)
            tag += 1
            s = _segment_status(a0, a1, b0, b1, edges, first_edge, boxes, grid, cell_first, cell_items,
                                boundary_edges, clear, tolerance, margin, stamp, tag)
            if s == 0:
                return 0, tag
            if s < 0:
                status = -1
    return status, tag


@compiled
def optimise_route(xy0: np.ndarray, first_step: float, last_step: float, max_sweeps: int,
                   directions: np.ndarray, r_acc: float, f_acc: np.ndarray, f_dec: np.ndarray,
                   cruise: np.ndarray, limits: np.ndarray, stop_rule: bool, edges: np.ndarray,
                   first_edge: np.ndarray, boxes: np.ndarray, grid: np.ndarray, cell_first: np.ndarray,
                   cell_items: np.ndarray, boundary_edges: np.ndarray, clear: float, tolerance: float,
                   margin: float) -> tuple[np.ndarray, bool]:
    """planner.optimal's pattern search (`_optimise_steps`, `_try_remove`, `_try_move`) in one
    compiled loop, priced by `_polyline_cost` and checked by `_segment_status`: the same
    steps, so the same route. Returns (route, sure); sure is False when a safety answer fell
    within the margin (GEOS must decide it: the caller runs the search with GEOS instead)."""
    xy = xy0.copy()
    n = xy.shape[0]
    stamp = np.full(boxes.shape[0], -1, dtype=np.int64)
    tag = 0
    seg = np.empty((8, 4))  # the segments one change asks about (legs, chords)
    win = np.empty((5, 2))
    costs = np.empty(len(directions))
    h = first_step
    while h >= last_step:
        for _ in range(max_sweeps):
            moved = False
            k = 1
            while k < n - 1:
                # remove k: priced first, then the window's legs and chords
                trial = np.empty((n - 1, 2))
                trial[:k] = xy[:k]
                trial[k:] = xy[k + 1:]
                lo, hi = max(0, k - 2), min(n - 1, k + 2)
                # (the terms it changes: k - 1 and k + 1's, which become neighbours, and k's)
                at = k - max(0, lo - 1)
                _, new = _window_cost(trial[max(0, lo - 1):hi + 1], at - 1, at, f_acc, f_dec, cruise, limits, stop_rule)
                _, old = _window_cost(xy[max(0, lo - 1):min(n, hi + 2)], at - 1, at + 1, f_acc, f_dec, cruise, limits,
                                      stop_rule)
                if new < old - 1e-9:
                    status, tag = _polyline_status(trial[lo:hi], r_acc, edges, first_edge, boxes, grid, cell_first,
                                                   cell_items, boundary_edges, clear, tolerance, margin, stamp, tag)
                    if status < 0:
                        return xy, False
                    if status == 1:
                        xy = trial
                        n -= 1
                        moved = True
                        continue
                # move k by h in each direction: priced, then the cheapest safe one that helps
                lo, hi = max(0, k - 2), min(n, k + 3)
                size = hi - lo
                win[:size] = xy[lo:hi]
                _, base = _window_cost(win[:size], k - lo - 1, k - lo + 1, f_acc, f_dec, cruise, limits, stop_rule)
                for i in range(len(directions)):
                    win[k - lo, 0] = xy[k, 0] + h * directions[i, 0]
                    win[k - lo, 1] = xy[k, 1] + h * directions[i, 1]
                    _, costs[i] = _window_cost(win[:size], k - lo - 1, k - lo + 1, f_acc, f_dec, cruise, limits, stop_rule)
                best, best_cost = -1, math.inf
                for i in range(len(directions)):
                    if not costs[i] < base - 1e-9 or not costs[i] < best_cost:
                        continue
                    cx, cy = xy[k, 0] + h * directions[i, 0], xy[k, 1] + h * directions[i, 1]
                    seg[0] = (xy[k - 1, 0], xy[k - 1, 1], cx, cy)
                    seg[1] = (cx, cy, xy[k + 1, 0], xy[k + 1, 1])
                    m = 2
                    if r_acc > 0:
                        px, py = xy[k, 0], xy[k, 1]
                        xy[k, 0], xy[k, 1] = cx, cy
                        for j in range(max(k - 1, 1), min(k + 1, n - 2) + 1):
                            a0, a1 = _chord_end(xy[j, 0], xy[j, 1], xy[j - 1, 0], xy[j - 1, 1], r_acc, -1.0)
                            b0, b1 = _chord_end(xy[j, 0], xy[j, 1], xy[j + 1, 0], xy[j + 1, 1], r_acc, 1.0)
                            seg[m] = (a0, a1, b0, b1)
                            m += 1
                        xy[k, 0], xy[k, 1] = px, py
                    status = 1
                    for j in range(m):
                        tag += 1
                        s = _segment_status(seg[j, 0], seg[j, 1], seg[j, 2], seg[j, 3], edges, first_edge, boxes, grid,
                                            cell_first, cell_items, boundary_edges, clear, tolerance, margin, stamp, tag)
                        if s == 0:
                            status = 0
                            break
                        if s < 0:
                            status = -1
                    if status < 0:
                        return xy, False
                    if status == 1:
                        best, best_cost = i, costs[i]
                if best >= 0:
                    xy[k, 0] = xy[k, 0] + h * directions[best, 0]
                    xy[k, 1] = xy[k, 1] + h * directions[best, 1]
                    moved = True
                k += 1
            if not moved:
                break
        h /= 2.0
    return xy, True


class ClearanceIndex:
    """The polygons' ring edges and a grid of their boxes (grown by the clearance) for
    clearance_status, which answers a segment in microseconds where a GEOS
    query costs tens: exactly, or "unsure" within MARGIN_M of the answer's edge."""

    def __init__(self, polygons: list[Polygon], boundary: Polygon, clear_m: float) -> None:
        self.clear_m = clear_m
        self.edges, self.first_edge = _ring_edges(polygons)
        self.boundary_edges, _ = _ring_edges([boundary])
        reach = clear_m + MARGIN_M
        boxes = shapely.bounds(np.array(polygons, dtype=object)).reshape(-1, 4) + np.array([-reach, -reach, reach, reach])
        self.boxes = np.ascontiguousarray(boxes)
        self.grid, self.cell_first, self.cell_items = _box_grid(self.boxes)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                              float]:
        """What planner.compiled's clearance functions take, up to the clearance."""
        return (self.edges, self.first_edge, self.boxes, self.grid, self.cell_first, self.cell_items,
                self.boundary_edges, self.clear_m)

    def status(self, ends: np.ndarray, tolerance_m: float) -> np.ndarray:
        """clearance_status of the segments ends[i, 0] -> ends[i, 1]."""
        return clearance_status(np.ascontiguousarray(ends, dtype=float), *self.arrays(), tolerance_m, MARGIN_M)


def _ring_edges(polygons: list[Polygon]) -> tuple[np.ndarray, np.ndarray]:
    """(edges (E, 4) as x0, y0, x1, y1 of every ring of every polygon, first edge of each
    polygon (P + 1,)). Each polygon's parts in turn, each part's exterior then its holes, in
    one set of shapely calls (a city has thousands of rings)."""
    if not polygons:
        return np.zeros((0, 4)), np.zeros(1, dtype=np.int64)
    parts, owner = shapely.get_parts(np.array(polygons, dtype=object), return_index=True)
    rings, part = shapely.get_rings(parts, return_index=True)
    coords, ring = shapely.get_coordinates(rings, return_index=True)
    # an edge from every vertex but each ring's closing one
    starts = np.flatnonzero(ring[:-1] == ring[1:])
    out = np.empty((len(starts), 4))
    out[:, :2], out[:, 2:] = coords[starts], coords[starts + 1]
    per_polygon = np.bincount(owner[part[ring[starts]]], minlength=len(polygons))
    first = np.concatenate([[0], np.cumsum(per_polygon)]).astype(np.int64)
    return out, first


def _box_grid(boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A grid over the boxes, of cells about twice a typical box (at most about four cells
    per box): (x0, y0, cell, nx, ny), and for each cell the boxes that meet it (CSR)."""
    if len(boxes) == 0:
        return np.array([0.0, 0.0, 1.0, 1.0, 1.0]), np.zeros(2, dtype=np.int64), np.zeros(0, dtype=np.int64)
    lo, hi = boxes[:, :2].min(axis=0), boxes[:, 2:].max(axis=0)
    size = float(np.median(np.maximum(boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1])))
    extent = np.maximum(hi - lo, 1e-9)
    cell = max(2.0 * size, math.sqrt(extent[0] * extent[1] / (4.0 * len(boxes))), 1e-6)
    nx, ny = (int(v) for v in np.floor(extent / cell) + 1)
    i0 = np.floor((boxes[:, 0] - lo[0]) / cell).astype(np.int64)
    i1 = np.minimum(np.floor((boxes[:, 2] - lo[0]) / cell).astype(np.int64), nx - 1)
    j0 = np.floor((boxes[:, 1] - lo[1]) / cell).astype(np.int64)
    j1 = np.minimum(np.floor((boxes[:, 3] - lo[1]) / cell).astype(np.int64), ny - 1)
    # every (box, cell) pair: box p spans w[p] x h[p] cells from (i0[p], j0[p])
    w, h = i1 - i0 + 1, j1 - j0 + 1
    item = np.repeat(np.arange(len(boxes)), w * h)
    at = np.arange(len(item)) - np.repeat(np.cumsum(w * h) - w * h, w * h)
    cell_of = (j0[item] + at // w[item]) * nx + i0[item] + at % w[item]
    order = np.argsort(cell_of, kind="stable")
    first = np.searchsorted(cell_of[order], np.arange(nx * ny + 1)).astype(np.int64)
    return np.array([lo[0], lo[1], cell, nx, ny], dtype=float), first, item[order]


@compiled
def _meet(p0x: float, p0y: float, p1x: float, p1y: float, q0x: float, q0y: float, q1x: float,
          q1y: float) -> tuple[bool, float, float]:
    """planner.optimal._meet: where the ray p0 -> p1 (beyond p1) meets the ray q1 -> q0
    (beyond q0), if it does."""
    d1x, d1y, d2x, d2y = p1x - p0x, p1y - p0y, q0x - q1x, q0y - q1y
    den = d1x * d2y - d1y * d2x
    if abs(den) < 1e-12 * (math.hypot(d1x, d1y) * math.hypot(d2x, d2y) + 1e-12):
        return False, 0.0, 0.0
    wx, wy = q1x - p0x, q1y - p0y
    t = (wx * d2y - wy * d2x) / den
    s = (wx * d1y - wy * d1x) / den
    if t < 1.0 or s < 1.0:
        return False, 0.0, 0.0
    return True, p0x + t * d1x, p0y + t * d1y


@compiled
def simplify_route(xy: np.ndarray, max_run: int, r_acc: float, f_acc: np.ndarray, f_dec: np.ndarray,
                   cruise: np.ndarray, limits: np.ndarray, stop_rule: bool, edges: np.ndarray,
                   first_edge: np.ndarray, boxes: np.ndarray, grid: np.ndarray, cell_first: np.ndarray,
                   cell_items: np.ndarray, boundary_edges: np.ndarray, clear: float, tolerance: float,
                   margin: float) -> tuple[np.ndarray, bool]:
    """planner.optimal's `_simplify_steps` compiled: the same runs tried in the same order,
    so the same route. Returns (route, sure) as `optimise_route` does."""
    n = xy.shape[0]
    out = np.empty((n, 2))
    out[0] = xy[0]
    m = 1
    stamp = np.full(boxes.shape[0], -1, dtype=np.int64)
    tag = 0
    i = 1
    while i < n - 1:
        p0x, p0y, p1x, p1y = out[m - 1, 0], out[m - 1, 1], xy[i, 0], xy[i, 1]
        best_j, bx, by = -1, 0.0, 0.0
        # the longest run whose meeting point both legs reach safely
        for j in range(min(n - 2, i + max_run - 1), i, -1):
            found, x, y = _meet(p0x, p0y, p1x, p1y, xy[j, 0], xy[j, 1], xy[j + 1, 0], xy[j + 1, 1])
            if not found:
                continue
            tag += 1
            s1 = _segment_status(p0x, p0y, x, y, edges, first_edge, boxes, grid, cell_first, cell_items,
                                 boundary_edges, clear, tolerance, margin, stamp, tag)
            if s1 == 0:
                continue
            tag += 1
            s2 = _segment_status(x, y, xy[j + 1, 0], xy[j + 1, 1], edges, first_edge, boxes, grid, cell_first,
                                 cell_items, boundary_edges, clear, tolerance, margin, stamp, tag)
            if s2 == 0:
                continue
            if s1 < 0 or s2 < 0:
                return xy, False
            best_j, bx, by = j, x, y
            break
        if best_j >= 0:
            rest = n - (best_j + 1)
            cand = np.empty((m + 1 + rest, 2))
            cand[:m] = out[:m]
            cand[m, 0], cand[m, 1] = bx, by
            cand[m + 1:] = xy[best_j + 1:]
            status, tag = _polyline_status(cand[max(0, m - 2):m + 3], r_acc, edges, first_edge, boxes, grid,
                                           cell_first, cell_items, boundary_edges, clear, tolerance, margin,
                                           stamp, tag)
            if status < 0:
                return xy, False
            if status == 1:
                old = np.empty((m + n - i, 2))
                old[:m] = out[:m]
                old[m:] = xy[i:]
                _, e_new = _polyline_cost(cand, f_acc, f_dec, cruise, limits, stop_rule)
                _, e_old = _polyline_cost(old, f_acc, f_dec, cruise, limits, stop_rule)
                if e_new < e_old:
                    out[m, 0], out[m, 1] = bx, by
                    m += 1
                    i = best_j + 1
                    continue
        out[m] = xy[i]
        m += 1
        i += 1
    out[m] = xy[n - 1]
    return out[:m + 1].copy(), True


@compiled
def _tangent_at(dx: float, dy: float, ax: float, ay: float, bx: float, by: float) -> bool:
    """planner.visibility._tangent of one line."""
    ca = dx * ay - dy * ax
    cb = dx * by - dy * bx
    return ca * cb >= -1e-9 * (abs(ca) + abs(cb) + 1e-12)


@compiled
def _heap_less(hf: np.ndarray, hg: np.ndarray, hk: np.ndarray, i: int, j: int) -> bool:
    """Entry i before entry j: (f, g, node) compared as heapq compares its tuples."""
    if hf[i] != hf[j]:
        return hf[i] < hf[j]
    if hg[i] != hg[j]:
        return hg[i] < hg[j]
    return hk[i] < hk[j]


@compiled
def _heap_push(hf: np.ndarray, hg: np.ndarray, hk: np.ndarray, size: int, f: float, g: float, k: int) -> int:
    i = size
    hf[i], hg[i], hk[i] = f, g, k
    while i > 0:
        parent = (i - 1) // 2
        if not _heap_less(hf, hg, hk, i, parent):
            break
        hf[i], hf[parent] = hf[parent], hf[i]
        hg[i], hg[parent] = hg[parent], hg[i]
        hk[i], hk[parent] = hk[parent], hk[i]
        i = parent
    return size + 1


@compiled
def _heap_pop(hf: np.ndarray, hg: np.ndarray, hk: np.ndarray, size: int) -> tuple[float, int, int]:
    """(g, node) of the first entry, removed; and the new size."""
    g, k = hg[0], hk[0]
    size -= 1
    hf[0], hg[0], hk[0] = hf[size], hg[size], hk[size]
    i = 0
    while True:
        first, left, right = i, 2 * i + 1, 2 * i + 2
        if left < size and _heap_less(hf, hg, hk, left, first):
            first = left
        if right < size and _heap_less(hf, hg, hk, right, first):
            first = right
        if first == i:
            break
        hf[i], hf[first] = hf[first], hf[i]
        hg[i], hg[first] = hg[first], hg[i]
        hk[i], hk[first] = hk[first], hk[i]
        i = first
    return g, k, size


@compiled
def _near_shadows(hx: float, hy: float, xs: np.ndarray, verts: np.ndarray, centres: np.ndarray, boxes: np.ndarray,
                  half: float, reach: float, out: np.ndarray) -> int:
    """planner.freespace.FreeSpace._shadowed's first half for the point (hx, hy): for each
    convex shadow piece whose box comes within `reach`, its extreme vertices seen from the
    point and its farthest vertex's distance, as rows (lo x, lo y, hi x, hi y, far, |lo|,
    |hi|) of `out` (relative to the point); the number of rows."""
    first = np.searchsorted(xs, hx - reach - half, side="left")
    last = np.searchsorted(xs, hx + reach + half, side="right")
    m = 0
    for p in range(first, last):
        if boxes[p, 0] > hx + reach or boxes[p, 2] < hx - reach or boxes[p, 1] > hy + reach or boxes[p, 3] < hy - reach:
            continue
        # The piece is convex and the point outside it, so its vertices span less than half a
        # turn as seen from the point: one vertex is clockwise of another exactly when their
        # cross product is negative, and the extreme ones are found without angles (libm's
        # atan2 and hypot, once a vertex, were a fifth of a city plan's CPU). Rounding may
        # pick a vertex a hair inside the true extreme: the shadow only gets narrower.
        lo, hi = 0, 0
        lo_x, lo_y = verts[p, 0, 0] - hx, verts[p, 0, 1] - hy
        hi_x, hi_y = lo_x, lo_y
        far2 = 0.0
        for v in range(verts.shape[1]):
            vx, vy = verts[p, v, 0] - hx, verts[p, v, 1] - hy
            if lo_x * vy - lo_y * vx < 0.0:
                lo, lo_x, lo_y = v, vx, vy
            if hi_x * vy - hi_y * vx > 0.0:
                hi, hi_x, hi_y = v, vx, vy
            far2 = max(far2, vx * vx + vy * vy)
        out[m, 0], out[m, 1] = verts[p, lo, 0] - hx, verts[p, lo, 1] - hy
        out[m, 2], out[m, 3] = verts[p, hi, 0] - hx, verts[p, hi, 1] - hy
        # the square root of the largest square is within a rounding of the largest distance
        out[m, 4] = math.sqrt(far2) * (1.0 + 1e-9) + 1e-9
        out[m, 5], out[m, 6] = math.hypot(out[m, 0], out[m, 1]), math.hypot(out[m, 2], out[m, 3])
        m += 1
    return m


@compiled
def _shadow_blocks(dx: float, dy: float, length: float, shadows: np.ndarray, q: int, shadow_margin: float) -> bool:
    """Does the segment of this length from the point along (dx, dy) pass right through
    shadow q of a `_near_shadows` list (FreeSpace._shadowed's second half: surely blocked)?"""
    far = shadows[q, 4]
    if length <= far:
        return False
    tol = shadow_margin * length * far
    return dy * shadows[q, 0] - dx * shadows[q, 1] > tol and dx * shadows[q, 3] - dy * shadows[q, 2] > tol


@compiled
def _shadow_hit(dx: float, dy: float, length: float, shadows: np.ndarray, m: int, shadow_margin: float,
                first: int) -> int:
    """Which of the m shadows blocks the segment (`_shadow_blocks`; -1: none), shadow `first`
    looked at first (the last one that blocked: neighbouring lines are mostly blocked by the
    same)."""
    if 0 <= first < m and _shadow_blocks(dx, dy, length, shadows, first, shadow_margin):
        return first
    for q in range(m):
        if q != first and _shadow_blocks(dx, dy, length, shadows, q, shadow_margin):
            return q
    return -1


@compiled
def _wedge_shadows(shadows: np.ndarray, m: int, ax: float, ay: float, bx: float, by: float) -> int:
    """Keeps (moved to the front) the m shadows that reach into the wedge of points p with
    cross(p, a) >= 0 and cross(p, b) >= 0, where an expansion's candidates lie: a shadow with
    both extreme vertices on the outer side of one of its lines lies wholly outside it (its
    span is under half a turn). Dropping one only leaves its lines to the clearance test."""
    kept = 0
    for q in range(m):
        lo_x, lo_y, hi_x, hi_y = shadows[q, 0], shadows[q, 1], shadows[q, 2], shadows[q, 3]
        if lo_x * ay - lo_y * ax < 0.0 and hi_x * ay - hi_y * ax < 0.0:
            continue
        if lo_x * by - lo_y * bx < 0.0 and hi_x * by - hi_y * bx < 0.0:
            continue
        if kept != q:
            shadows[kept] = shadows[q]
        kept += 1
    return kept


@compiled
def _cell_shadow(cx: float, cy: float, radius: float, shadows: np.ndarray, m: int, shadow_margin: float,
                 first: int) -> int:
    """Which of the m shadows (a `_near_shadows` list) holds the whole disc of this radius
    round (cx, cy) (relative to the point), so that `_shadow_blocks` blocks the segment to
    every point in it (-1: none; shadow `first` looked at first). A point p of the disc is
    at most `radius` from its centre c: cross(lo, p) >= cross(lo, c) - |lo| radius, and its
    tolerance is at most that of the disc's farthest point. Twice the tolerance, a grown
    radius and a micrometre more than the farthest vertex leave room for rounding."""
    length = math.sqrt(cx * cx + cy * cy)  # within a rounding of hypot's: far inside the margins
    radius = radius * (1.0 + 1e-9) + 1e-6
    for n in range(-1, m):
        q = first if n < 0 else n
        if q < 0 or q >= m or (n >= 0 and q == first):
            continue
        far = shadows[q, 4]
        if length - radius <= far + 1e-6:
            continue
        tol = 2.0 * shadow_margin * (length + radius) * far
        lo_x, lo_y, hi_x, hi_y = shadows[q, 0], shadows[q, 1], shadows[q, 2], shadows[q, 3]
        if (cy * lo_x - cx * lo_y > tol + radius * shadows[q, 5]
                and cx * hi_y - cy * hi_x > tol + radius * shadows[q, 6]):
            return q
    return -1


@compiled
def _take_cell(c: int, hx: float, hy: float, wedge: bool, wrap: float, ax: float, ay: float, bx: float, by: float,
               slack_a: float, slack_b: float, budget: float, radius: float, cell_centre: np.ndarray,
               cell_to_goal: np.ndarray, cell_start: np.ndarray, cell_stop: np.ndarray, cand: np.ndarray,
               m: int) -> int:
    """planner.visibility._Grid.candidates' tests of cell c: its nodes appended to cand[m:]
    when it may hold a point within the budget's ellipse (and, `wedge`, on the side a taut
    path leaves the node by, `slack_a` and `slack_b` its sides' slacks: `_wedge_slack`); the
    new count. The side tests come first: they need no square root, and the order does not
    change which cells pass."""
    rx, ry = cell_centre[c, 0] - hx, cell_centre[c, 1] - hy
    if wedge:
        if not rx * (wrap * ay) - ry * (wrap * ax) >= -slack_a:
            return m
        if not rx * (wrap * by) - ry * (wrap * bx) >= -slack_b:
            return m
    if not max(math.hypot(rx, ry) - radius, 0.0) + cell_to_goal[c] <= budget:
        return m
    for k in range(cell_start[c], cell_stop[c]):
        cand[m] = k
        m += 1
    return m


@compiled
def _wedge_slack(radius: float, vx: float, vy: float) -> float:
    """How far (as a cross product with (vx, vy)) a cell's centre may lie outside a side of
    the wedge while the cell, of this radius, still reaches into it: -slack is the Python
    test's -radius |v| (1 + 1e-9) - 1e-9, negated exactly."""
    return radius * math.hypot(vx, vy) * (1 + 1e-9) + 1e-9


@compiled
def _wedge_rows(rx: float, hy: float, vx: float, vy: float, slack: float, y0: float, y1: float) -> tuple[float, float]:
    """The y range [y0, y1] of points (hx + rx, y) narrowed to those with
    cross((rx, y - hy), (vx, vy)) >= -slack (empty: y0 > y1)."""
    bound = slack + rx * vy  # (y - hy) vx <= bound
    if vx > 0.0:
        y1 = min(y1, hy + bound / vx)
    elif vx < 0.0:
        y0 = max(y0, hy + bound / vx)
    elif bound < 0.0:
        y0 = math.inf
    return y0, y1


@compiled
def _polygon_shadow(hx: float, hy: float, edges: np.ndarray, lo: int, hi: int, out: np.ndarray, row: int) -> bool:
    """The shadow, seen from (hx, hy), of the polygon whose exterior ring's edges are
    edges[lo:hi] (the polygon a sight line was found to cross), as a row of `out` in
    `_near_shadows`' form: its extreme vertices and its farthest vertex's distance. A
    polygon's interior is connected, so seen from a point outside it covers every angle
    strictly between its extreme vertices (holes or dents do not matter), and a segment
    longer than its farthest vertex at such an angle crosses its interior. False (no
    shadow) when it spans half a turn or more, or winds round the point."""
    turned, least, most = 0.0, 0.0, 0.0
    lo_v, hi_v = lo, lo  # edge whose start vertex is the extreme one
    far = 0.0
    for e in range(lo, hi):
        px, py = edges[e, 0] - hx, edges[e, 1] - hy
        qx, qy = edges[e, 2] - hx, edges[e, 3] - hy
        far = max(far, px * px + py * py)  # squared: the root once, below
        turned += math.atan2(px * qy - py * qx, px * qx + py * qy)
        if e + 1 < hi:
            if turned < least:
                least, lo_v = turned, e + 1
            if turned > most:
                most, hi_v = turned, e + 1
    if abs(turned) > 1.0 or most - least >= math.pi - 1e-6:
        return False
    out[row, 0], out[row, 1] = edges[lo_v, 0] - hx, edges[lo_v, 1] - hy
    out[row, 2], out[row, 3] = edges[hi_v, 0] - hx, edges[hi_v, 1] - hy
    out[row, 4] = math.sqrt(far) * (1.0 + 1e-9) + 1e-9
    return True


@compiled
def visibility_search(nodes: np.ndarray, to_goal: np.ndarray, rel_before: np.ndarray, rel_after: np.ndarray,
                      bound: float, weight: float, cells: np.ndarray, cell_start: np.ndarray,
                      cell_stop: np.ndarray, column_first: np.ndarray, cell_row: np.ndarray,
                      cell_centre: np.ndarray, cell_to_goal: np.ndarray, cell_geometry: np.ndarray,
                      edges: np.ndarray, first_edge: np.ndarray, boxes: np.ndarray, grid: np.ndarray,
                      cell_first: np.ndarray, cell_items: np.ndarray, boundary_edges: np.ndarray, clear: float,
                      tolerance: float, margin: float, shadow_xs: np.ndarray, shadow_verts: np.ndarray, shadow_centres: np.ndarray,
                      shadow_boxes: np.ndarray, shadow_geometry: np.ndarray, exterior_end: np.ndarray,
                      best: np.ndarray, prev: np.ndarray,
                      closed: np.ndarray, heap_f: np.ndarray, heap_g: np.ndarray, heap_k: np.ndarray,
                      pending: np.ndarray, pending_g: np.ndarray, answers: np.ndarray,
                      state: np.ndarray) -> tuple[np.ndarray, int]:
    """planner.visibility._search's A* compiled: the same candidates, tests and heap order,
    so the same path. `cells` empty: every node is a candidate (no grid); else the grid's
    occupied cells (start, stop, the first of each column (one more), row, centre, to_goal;
    cell_geometry = radius, size, lo x, goal x, goal y, lo y). A sight line that passes right through a shadow
    (FreeSpace._shadow_pieces; shadow_geometry = largest half width, reach, margin, on) of
    a convex buffer near its start, or through the shadow of a polygon that blocked an
    earlier line of the same expansion (`_polygon_shadow`; exterior_end[p]: the end of
    polygon p's exterior ring edges), is blocked without the clearance test.

    The search's state lives in the caller's arrays (best, prev, closed, the heap of
    (f, g, node) entries, `state` = heap size, pending count, pending expansion), so that it
    can stop and be called again: returns (path as node indices, 1 found / 0 no path /
    2 the sight lines to pending[:state[1]] from node state[2] are within the margin of
    their answer: the caller asks GEOS, puts 1 (clear) or 0 in answers[:state[1]] and calls
    again / 3 the heap arrays are full: the caller makes them longer and calls again)."""
    n = nodes.shape[0]
    # answers to the last call's pending sight lines, as that expansion would have used them
    if state[1] > 0:
        j = state[2]
        for q in range(state[1]):
            if answers[q] == 1:
                k = pending[q]
                best[k] = pending_g[q]
                prev[k] = j
                state[0] = _heap_push(heap_f, heap_g, heap_k, state[0], pending_g[q] + weight * to_goal[k],
                                      pending_g[q], k)
        state[1] = 0
    stamp = np.full(boxes.shape[0], -1, dtype=np.int64)
    tag = 0
    cand = np.empty(n, dtype=np.int64)
    near = np.empty((max(shadow_xs.shape[0], 1), 7))
    cast = np.empty((BLOCKER_SHADOWS, 5))
    caster = np.empty(BLOCKER_SHADOWS, dtype=np.int64)
    use_grid = cells.shape[0] > 0
    radius, size, lo_x, goal_x, goal_y, lo_y = (cell_geometry[0], cell_geometry[1], cell_geometry[2],
                                                cell_geometry[3], cell_geometry[4], cell_geometry[5])
    half_width, reach, shadow_margin = shadow_geometry[0], shadow_geometry[1], shadow_geometry[2]
    use_shadows = shadow_geometry[3] > 0 and shadow_xs.shape[0] > 0
    while state[0] > 0:
        if state[0] + n > heap_f.shape[0]:
            return np.zeros(0, dtype=np.int64), 3
        gj, j, state[0] = _heap_pop(heap_f, heap_g, heap_k, state[0])
        if closed[j] or gj > best[j]:
            continue
        closed[j] = True
        if j == 1:
            break
        hx, hy = nodes[j, 0], nodes[j, 1]
        ax = ay = bx = by = 0.0
        inx = iny = 0.0
        wrap = 0.0
        if j >= 2:
            inx, iny = hx - nodes[prev[j], 0], hy - nodes[prev[j], 1]
            ax, ay, bx, by = rel_before[j, 0], rel_before[j, 1], rel_after[j, 0], rel_after[j, 1]
            wrap = 1.0 if inx * (ay + by) - iny * (ax + bx) >= 0 else -1.0
        shadows = -1  # the shadows near this node, listed when a first cell or line needs them
        casts = casters = 0  # the shadows of the polygons that blocked this expansion's lines
        last_near = last_cast = -1
        # the candidates, in the order planner.visibility._Grid.candidates lists them (but for
        # cells wholly in a shadow near the node)
        m = 0
        if not use_grid:
            for k in range(1, n):
                cand[m] = k
                m += 1
        else:
            cand[0] = 1
            m = 1
            budget = bound - gj
            slack_a = _wedge_slack(radius, wrap * ax, wrap * ay)
            slack_b = _wedge_slack(radius, wrap * bx, wrap * by)
            if not math.isfinite(budget):
                for c in range(len(cell_start)):
                    m = _take_cell(c, hx, hy, j >= 2, wrap, ax, ay, bx, by, slack_a, slack_b, budget, radius,
                                   cell_centre, cell_to_goal, cell_start, cell_stop, cand, m)
            else:
                # only the cells of the columns and rows a cell passing _take_cell's tests can be
                # in: its centre lies within the bounding box of the ellipse of foci here and goal
                # whose axis is budget + 2 radius, and (j >= 2) in the wedge the path leaves here
                # by, each side moved out by the test's slack; a cell more of slack for rounding
                half_a = 0.5 * budget + radius
                mid_x, mid_y = 0.5 * (hx + goal_x), 0.5 * (hy + goal_y)
                half_x = math.sqrt(max(half_a * half_a - 0.25 * (hy - goal_y) ** 2, 0.0)) + size
                half_y = math.sqrt(max(half_a * half_a - 0.25 * (hx - goal_x) ** 2, 0.0)) + size
                first = max(math.floor((mid_x - half_x - lo_x) / size), 0)
                last = min(math.floor((mid_x + half_x - lo_x) / size), len(column_first) - 2)
                for i in range(first, last + 1):
                    c0, c1 = column_first[i], column_first[i + 1]
                    if c0 == c1:
                        continue
                    y0, y1 = mid_y - half_y, mid_y + half_y
                    if j >= 2:
                        rx = cell_centre[c0, 0] - hx  # every cell of the column has this centre x
                        y0, y1 = _wedge_rows(rx, hy, wrap * ax, wrap * ay, slack_a, y0, y1)
                        y0, y1 = _wedge_rows(rx, hy, wrap * bx, wrap * by, slack_b, y0, y1)
                    if y0 > y1:
                        continue
                    row0 = math.floor((y0 - size - lo_y) / size)
                    row1 = math.floor((y1 + size - lo_y) / size)
                    s = c0 + np.searchsorted(cell_row[c0:c1], row0, side="left")
                    e = c0 + np.searchsorted(cell_row[c0:c1], row1, side="right")
                    for c in range(s, e):
                        if use_shadows:
                            if shadows < 0:
                                shadows = _near_shadows(hx, hy, shadow_xs, shadow_verts, shadow_centres,
                                                        shadow_boxes, half_width, reach, near)
                                if j >= 2:
                                    shadows = _wedge_shadows(near, shadows, wrap * ax, wrap * ay, wrap * bx, wrap * by)
                            hit = _cell_shadow(cell_centre[c, 0] - hx, cell_centre[c, 1] - hy, radius, near, shadows,
                                               shadow_margin, last_near)
                            if hit >= 0:  # each of its nodes would be found in that shadow
                                last_near = hit
                                continue
                        m = _take_cell(c, hx, hy, j >= 2, wrap, ax, ay, bx, by, slack_a, slack_b, budget, radius,
                                       cell_centre, cell_to_goal, cell_start, cell_stop, cand, m)
        scale_in = 0.0
        if j >= 2:
            scale_in = math.hypot(inx, iny)
            side_in = (inx * ay - iny * ax) + (inx * by - iny * bx)
            ab2 = (math.hypot(ax, ay) + math.hypot(bx, by)) ** 2
        unsure = 0
        for q in range(m):
            k = cand[q]
            if closed[k]:
                continue
            dx, dy = nodes[k, 0] - hx, nodes[k, 1] - hy
            # the tests without a square root first (each only drops candidates: any order
            # keeps the same ones)
            if not _tangent_at(dx, dy, rel_before[k, 0], rel_before[k, 1], rel_after[k, 0], rel_after[k, 1]):
                continue
            if j >= 2 and not _tangent_at(dx, dy, ax, ay, bx, by):
                continue
            length = math.hypot(dx, dy)
            if j >= 2:
                side_out = (dx * ay - dy * ax) + (dx * by - dy * bx)
                if not side_in * side_out >= -1e-9 * (scale_in * length * ab2):
                    continue
            gk = gj + length
            if not (gk + to_goal[k] <= bound and gk < best[k]):
                continue
            if use_shadows:
                if shadows < 0:
                    shadows = _near_shadows(hx, hy, shadow_xs, shadow_verts, shadow_centres, shadow_boxes,
                                            half_width, reach, near)
                    if j >= 2:
                        shadows = _wedge_shadows(near, shadows, wrap * ax, wrap * ay, wrap * bx, wrap * by)
                hit = _shadow_hit(dx, dy, length, near, shadows, shadow_margin, last_near)
                if hit >= 0:
                    last_near = hit
                    continue
                hit = _shadow_hit(dx, dy, length, cast, casts, shadow_margin, last_cast)
                if hit >= 0:
                    last_cast = hit
                    continue
            tag += 1
            s, p = _segment_blocker(hx, hy, nodes[k, 0], nodes[k, 1], edges, first_edge, boxes, grid, cell_first,
                                    cell_items, boundary_edges, clear, tolerance, margin, stamp, tag)
            if use_shadows and p >= 0 and casts < cast.shape[0]:
                known = False
                for q2 in range(casters):
                    known = known or caster[q2] == p
                if not known and casters < caster.shape[0]:
                    caster[casters] = p
                    casters += 1
                    if _polygon_shadow(hx, hy, edges, first_edge[p], exterior_end[p], cast, casts):
                        casts += 1
            if s < 0:  # GEOS must say: after this expansion's other lines
                pending[unsure], pending_g[unsure] = k, gk
                unsure += 1
                continue
            if s == 0:
                continue
            best[k] = gk
            prev[k] = j
            state[0] = _heap_push(heap_f, heap_g, heap_k, state[0], gk + weight * to_goal[k], gk, k)
        if unsure > 0:
            state[1], state[2] = unsure, j
            return np.zeros(0, dtype=np.int64), 2
    if not closed[1]:
        return np.zeros(0, dtype=np.int64), 0
    count = 1
    k = 1
    while k != 0:
        k = prev[k]
        count += 1
    path = np.empty(count, dtype=np.int64)
    k = 1
    for i in range(count - 1, -1, -1):
        path[i] = k
        k = prev[k] if k != 0 else 0
    return path, 1


def warm_up() -> None:
    """Compile every kernel (or load it from the cache) by planning the demo map once, and
    once more flown PX4's way (its scalar terms, px4_vertex_cost, are called from Python).
    On a fresh cache compiling takes tens of seconds of CPU: a setup step (`python -m
    planner.compiled`) keeps that out of a user's first plan."""
    from dataclasses import replace

    from planner.maps import load_map
    from planner.plan import plan_routes
    from planner.profile import load_profile
    from planner.px4 import px4_default_limits

    demo = load_map("demo")
    assert demo.takeoff is not None and demo.landing is not None  # the demo map names both
    profile = load_profile()
    for flight in (profile.flight, px4_default_limits(profile.flight)):
        plan_routes(demo, demo.takeoff, demo.landing, replace(profile, flight=flight))


if __name__ == "__main__":
    warm_up()
