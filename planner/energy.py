"""Energy models behind one interface: `physics` (the default) and `paper`.

A route is a polyline P0..Pn flown from rest to rest. Its energy and time are a sum of
terms that each look at one vertex and its two segments:
    start(|P0P1|) + sum_k corner(|P(k-1)Pk|, turn at Pk, |PkP(k+1)|) + end(|P(n-1)Pn|)
Both models are written in that form, so the exact EEPP search (planner.search) adds up
exactly the same terms as the evaluation of the finished route: "exact search ==
enumeration" and "EEPP <= SPP" hold by construction.

`physics` (METHOD.md section 3): planner.power.PowerModel integrated over the speed
profile of planner.speed (each segment split at its midpoint; a vertex owns the braking
half before it and the accelerating half after it, plus a hover while it yaws on the spot
when it stops). The integrals over accelerating/braking phases are tabulated once
(F(v) = integral of P(u, +-a_max) / a_max du), so a term costs a few arithmetic operations.

`paper` (METHOD.md section 2, equations 4-15 of Jung 2019 read per edge): each edge's
energy is t_t (B_h + B_a + B_d + B_n + B_c), t_t = t_a + t_n + t_d + t_c, with the turn at
the edge's start vertex (interior angle alpha = pi - turn). With v_min = 0 the turn terms
are 0/0: their limit is taken as "stop and turn on the spot, no arc" (t_c = B_c = b2 = 0).
When an edge is shorter than 2 (b1 + b2) (50 m with the paper's numbers) equation 13
gives a negative cruise time: `short_edges="triangular"` (default) flies the triangle
profile instead (peak v_p = sqrt(v_min^2 + a_max (L - 2 b2)), no cruise, B_a + B_d =
m a_max (v_p - v_min)); `short_edges="literal"` refuses such an edge with a PlanError.
"""

from __future__ import annotations

import functools
import math
from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from planner.compiled import NONE, physics_route_costs, px4_terms, px4_vertex_cost
from planner.errors import PlanError
from planner.power import G, PowerModel
from planner.profile import Airframe, VehicleProfile
from planner.speed import heading_change, is_px4, node_speed, speed_profile, stop_turn_s

Cost = tuple[float, float]  # (time_s, energy_j)
MODELS = ("physics", "paper")


class EnergyModel(ABC):
    """Prices a polyline route through per-vertex terms (see the module docstring)."""

    name: str

    def __init__(self, profile: VehicleProfile) -> None:
        self.profile = profile
        self.flight = profile.flight

    @abstractmethod
    def start(self, len_out: float) -> Cost: ...

    @abstractmethod
    def corner(self, len_in: float, turn_rad: float, len_out: float) -> Cost: ...

    @abstractmethod
    def end(self, len_in: float) -> Cost: ...

    @abstractmethod
    def power_trace(self, xy: np.ndarray, dt_s: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
        """(t_s, power_w) of flying the polyline at cruise altitude."""

    def route_cost(self, xy: np.ndarray) -> Cost:
        """Time and energy of a polyline: the same sum the exact search adds up."""
        xy = np.asarray(xy, dtype=float)
        if len(xy) < 2:
            return 0.0, 0.0
        d = np.diff(xy, axis=0)
        # Python floats from here: the same IEEE arithmetic as numpy's scalars, many times faster
        lengths = np.hypot(d[:, 0], d[:, 1]).tolist()
        dirs = d.tolist()
        t, e = self.start(lengths[0])
        for k in range(1, len(xy) - 1):
            ct, ce = self.corner(lengths[k - 1], heading_change(dirs[k - 1], dirs[k]), lengths[k])
            t, e = t + ct, e + ce
        ct, ce = self.end(lengths[-1])
        return t + ct, e + ce

    def route_costs(self, xys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`route_cost` of m polylines of n >= 2 vertices each (shape (m, n, 2)) at once:
        (times, energies), each of shape (m,), equal bit for bit to `route_cost` of each."""
        costs = [self.route_cost(xy) for xy in np.asarray(xys, dtype=float)]
        return np.array([c[0] for c in costs]), np.array([c[1] for c in costs])

    def vectorised(self) -> bool:
        """Does the model price whole routes with compiled code (rather than calling the
        scalar terms)?"""
        return False


def make_model(name: str, profile: VehicleProfile, **options: str) -> EnergyModel:
    if name == "physics":
        return PhysicsModel(profile)
    if name == "paper":
        return PaperModel(profile, **options)
    raise PlanError(f"unknown energy model '{name}' (use {' or '.join(MODELS)})")


class PhysicsModel(EnergyModel):
    name = "physics"
    TABLE_POINTS = 2001

    def __init__(self, profile: VehicleProfile) -> None:
        super().__init__(profile)
        self.power = PowerModel(profile.airframe)
        f = self.flight
        self._a = f.a_max_mps2
        self._du = f.v_max_mps / (self.TABLE_POINTS - 1)
        tables = _power_tables(profile.airframe, f.v_max_mps, self._a, self.TABLE_POINTS)
        # power at the table's speeds (0 .. v_max): accelerating, braking, cruising
        self.table_power_w = tables[:3]
        self._p_cruise = tables[2]
        self._f_acc, self._f_dec = tables[3], tables[4]
        # the scalar terms look up Python floats (indexing a numpy array gives slow scalars)
        self._acc_list, self._dec_list, self._cruise_list, self._hover_w = tables[5:]
        self._yaw_rate = math.radians(f.yaw_rate_dps)
        # planner.compiled's layout: the table terms, then PX4's way's flag and terms
        self._px4_terms = px4_terms(profile)
        self._limits = np.concatenate([[self._a, f.v_max_mps, f.v_min_mps, f.corner_accel, f.acceptance_radius_m,
                                        self._yaw_rate, self._hover_w, self._du, float(is_px4(f))], self._px4_terms])

    def _half(self, length: float, v: float, table: list[float]) -> Cost:
        """Half a segment between a vertex passed at `v` and the segment's midpoint (not px4).
        plateau_speed and the table look-ups are written out: this runs for every term of
        every route the optimiser tries (the tests hold it to planner.speed's functions)."""
        a = self._a
        p = min(self.flight.v_max_mps, math.sqrt(a * max(length, 0.0)))
        if p <= 0.0:
            return 0.0, 0.0
        du, last, cruise = self._du, self.TABLE_POINTS - 2, self._cruise_list
        x = p / du
        i = min(int(x), last)
        w = x - i
        at_p = table[i] * (1.0 - w) + table[i + 1] * w
        cruise_w = cruise[i] * (1.0 - w) + cruise[i + 1] * w
        x = v / du
        i = min(int(x), last)
        w = x - i
        at_v = table[i] * (1.0 - w) + table[i + 1] * w
        t_ramp = (p - v) / a
        rest = max(0.5 * length - (p * p - v * v) / (2 * a), 0.0)
        t_cruise = rest / p
        return t_ramp + t_cruise, (at_p - at_v) + cruise_w * t_cruise

    def _px4(self, len_in: float | None, turn_rad: float, len_out: float | None) -> Cost:
        """PX4's way of flying (planner.speed, trajectory = "px4"): the vertex's phases
        (planner.speed.vertex_phases), priced by planner.compiled.px4_vertex_cost from tables
        of each jerk phase's energy by speed and duration and of the cruise powers (within
        1e-9 of a fine quadrature); the compiled routes add up these very floats."""
        return px4_vertex_cost(NONE if len_in is None else len_in, turn_rad, NONE if len_out is None else len_out,
                               self._px4_terms)

    def start(self, len_out: float) -> Cost:
        if is_px4(self.flight):
            return self._px4(None, 0.0, len_out)
        return self._half(len_out, 0.0, self._acc_list)

    def end(self, len_in: float) -> Cost:
        if is_px4(self.flight):
            return self._px4(len_in, 0.0, None)
        return self._half(len_in, 0.0, self._dec_list)

    def corner(self, len_in: float, turn_rad: float, len_out: float) -> Cost:
        if is_px4(self.flight):
            return self._px4(len_in, turn_rad, len_out)
        v = node_speed(len_in, turn_rad, len_out, self.flight)
        t1, e1 = self._half(len_in, v, self._dec_list)
        t2, e2 = self._half(len_out, v, self._acc_list)
        t_stop = stop_turn_s(v, turn_rad, self._yaw_rate)
        return t1 + t2 + t_stop, e1 + e2 + t_stop * self._hover_w

    def vectorised(self) -> bool:
        return True

    def route_cost(self, xy: np.ndarray) -> Cost:
        xy = np.asarray(xy, dtype=float)
        if len(xy) < 2:
            return 0.0, 0.0
        t, e = self.route_costs(xy[None])
        return float(t[0]), float(e[0])

    def route_costs(self, xys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The scalar terms' arithmetic compiled (planner.compiled.physics_route_costs), so
        the same floats as `start` + `corner`s + `end` added up in order."""
        return physics_route_costs(np.ascontiguousarray(xys, dtype=float), *self.pricing_tables())

    def pricing_tables(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
        """What planner.compiled prices routes with: the accelerating and braking integrals,
        cruise power, the limits (with PX4's way's terms) and whether the vehicle stops at
        every corner."""
        return self._f_acc, self._f_dec, self._p_cruise, self._limits, self.flight.corner_speed_rule == "stop"

    def power_trace(self, xy: np.ndarray, dt_s: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
        s = speed_profile(xy, self.flight).sample(dt_s)
        return s["t_s"], self.power.flight_power_w(s["v_mps"], s["a_mps2"])


class PaperModel(EnergyModel):
    name = "paper"

    def __init__(self, profile: VehicleProfile, short_edges: str = "triangular") -> None:
        super().__init__(profile)
        if short_edges not in ("triangular", "literal"):
            raise PlanError(f"paper model: short_edges must be 'triangular' or 'literal', not '{short_edges}'")
        self.short_edges = short_edges
        af, f = profile.airframe, profile.flight
        self.m = af.mass_kg
        # Equation 4, zeta = one rotor's disk area (METHOD.md section 2).
        self.b_h = self.m**1.5 * math.sqrt(G**3 / (2 * af.air_density_kgpm3 * af.disk_area_m2 * af.n_rotors))
        self.vmin, self.vmax, self.a = f.v_min_mps, f.v_max_mps, f.a_max_mps2

    def edge(self, length: float, turn_rad: float) -> tuple[float, float]:
        """(t_t in s, total power B in W) of one edge whose start vertex turns by `turn_rad`."""
        m, vmin, vmax, a = self.m, self.vmin, self.vmax, self.a
        t_a = (vmax - vmin) / a  # eq. 9
        b1 = t_a * vmin + 0.5 * t_a * (vmax - vmin)  # eq. 12
        if vmin <= 0.0 or turn_rad <= 1e-12:
            t_c = b_c = b2 = 0.0  # the v_min -> 0 (or no turn) limit: no arc
        else:
            tau = math.tan(min(turn_rad, math.pi - 1e-6) / 2.0)  # tan(pi/2 - alpha/2)
            t_c = 2.0 * vmin / a * tau  # eq. 11
            b_c = m * vmin * a / (4.0 * tau)  # eq. 14's turn term
            b2 = vmin**2 / a * tau  # eq. 12 (without the stray exponent)
        rest = length - 2.0 * (b1 + b2)
        if rest >= 0.0:
            t_n = rest / vmax  # eq. 13
            b_n = m * vmax**3 / (2.0 * rest) if rest > 0.0 else 0.0
            b_ad = m * a * (vmax - vmin)
            t_ad = 2.0 * t_a
        elif self.short_edges == "literal":
            raise PlanError(
                f"paper model (literal): an edge of {length:.1f} m is shorter than 2(b1 + b2) = "
                f"{2 * (b1 + b2):.1f} m, so equation 13 gives a negative cruise time"
            )
        else:
            v_p = math.sqrt(vmin**2 + a * max(length - 2.0 * b2, 0.0))
            t_n, b_n = 0.0, 0.0
            b_ad = m * a * (v_p - vmin)
            t_ad = 2.0 * (v_p - vmin) / a
        t_t = t_ad + t_n + t_c
        return t_t, self.b_h + b_ad + b_n + b_c

    def _cost(self, length: float, turn_rad: float) -> Cost:
        t, p = self.edge(length, turn_rad)
        return t, t * p

    def start(self, len_out: float) -> Cost:
        return self._cost(len_out, 0.0)

    def corner(self, len_in: float, turn_rad: float, len_out: float) -> Cost:
        return self._cost(len_out, turn_rad)

    def end(self, len_in: float) -> Cost:
        return 0.0, 0.0

    def power_trace(self, xy: np.ndarray, dt_s: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
        """Each edge draws its constant B for its t_t (the paper's reading of power)."""
        xy = np.asarray(xy, dtype=float)
        d = np.diff(xy, axis=0)
        lengths = np.hypot(d[:, 0], d[:, 1])
        ts, ps, t0 = [], [], 0.0
        for j, L in enumerate(lengths):
            turn = heading_change(d[j - 1], d[j]) if j > 0 else 0.0
            t, p = self.edge(L, turn)
            n = max(1, int(math.ceil(t / dt_s)))
            ts.append(t0 + np.linspace(0.0, t, n, endpoint=False))
            ps.append(np.full(n, p))
            t0 += t
        ts.append(np.array([t0]))
        ps.append(ps[-1][-1:] if ps else np.array([self.b_h]))
        return np.concatenate(ts), np.concatenate(ps)


@functools.lru_cache(maxsize=32)
def _power_tables(airframe: Airframe, v_max: float, a_max: float, points: int) -> tuple[Any, ...]:
    """PhysicsModel's tables, computed once per airframe and limits (every plan makes a
    model): power accelerating, braking and cruising at `points` speeds from 0 to v_max, the
    integrals of the first two, those integrals and the cruise power as lists, hover power.
    The arrays are read-only: every model of this airframe shares them."""
    power = PowerModel(airframe)
    u = np.linspace(0.0, v_max, points)
    du = v_max / (points - 1)
    p_acc, p_dec, p_cruise = power.flight_power_w(u, a_max), power.flight_power_w(u, -a_max), power.flight_power_w(u)
    f_acc, f_dec = _cumtrapz(p_acc, du) / a_max, _cumtrapz(p_dec, du) / a_max
    for table in (p_acc, p_dec, p_cruise, f_acc, f_dec):
        table.flags.writeable = False
    return (p_acc, p_dec, p_cruise, f_acc, f_dec, f_acc.tolist(), f_dec.tolist(), p_cruise.tolist(),
            power.hover_power_w())


def _cumtrapz(y: np.ndarray, dx: float) -> np.ndarray:
    out = np.zeros_like(y)
    out[1:] = np.cumsum(0.5 * (y[1:] + y[:-1]) * dx)
    return out
