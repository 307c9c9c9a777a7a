"""A small flight simulation for the point-of-no-return tests: the battery plant
(battery.pack.Pack, our model of a pack: the same equivalent circuit the estimator and the
usable-energy integration use, with seeded cell spread) drawing the planner's power model
(planner.power.PowerModel: steady flight at the cruise groundspeed in the wind, vertical
legs hovering in it) along a mission's path, with the EKF (battery.estimator.PackEstimator)
reading the plant's cell voltages and current once a second, as in flight.

Not a flight dynamics simulation (no accelerations, no corners): the built-in vehicle
(sitl/) is that. What this checks is the decision logic against a plant it does not see.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from battery.estimator import PackEstimator
from battery.measurement import Measurement
from battery.pack import Pack, PackSpec
from gcs.decision.needed import Wind
from gcs.decision.pnr import PnrPlanner, PnrStatus
from gcs.decision.usable import CellStates, discharge_energy, usable_lower_j

DT_S = 1.0


@dataclass
class Leg:
    """Straight flight from a to b (local m) at altitude alt, or a vertical leg (a == b)."""

    a: np.ndarray
    b: np.ndarray
    duration_s: float
    power_w: float
    alt0: float
    alt1: float
    item: int | None  # mission item flown towards (None on the way home)


def path_legs(planner: PnrPlanner, xy: np.ndarray, wind: Wind, item_of_vertex: list[int] | None,
              climb_from: float | None, descend: bool) -> list[Leg]:
    """Legs of flying `xy` at the cruise altitude (climbing first from `climb_from`, landing at the end)."""
    model = planner.model
    p, f = model.power, model.flight
    v, alt = f.v_max_mps, planner.cruise_alt_m
    air = wind.velocity_en() if wind.speed_mps else np.zeros(2)
    legs: list[Leg] = []
    z = alt if climb_from is None else climb_from
    if climb_from is not None:
        for d, c in f.climb_legs(climb_from, alt):
            legs.append(Leg(xy[0], xy[0], d, float(p.flight_power_w(wind.speed_mps, climb_mps=c)), z, z + d * c,
                            None if item_of_vertex is None else 0))
            z += d * c
    for k in range(len(xy) - 1):
        d = xy[k + 1] - xy[k]
        length = float(np.hypot(*d))
        if length < 1e-6:
            continue
        airspeed = float(np.hypot(*(v * d / length - air)))
        legs.append(Leg(xy[k], xy[k + 1], length / v, float(p.flight_power_w(airspeed)), alt, alt,
                        None if item_of_vertex is None else item_of_vertex[k + 1]))
    if descend:
        for d, c in f.descent_legs(alt):
            legs.append(Leg(xy[-1], xy[-1], d, float(p.flight_power_w(wind.speed_mps, climb_mps=c)), z, z + d * c, None))
            z += d * c
    return legs


def fly(pack: Pack, legs: list[Leg], est: PackEstimator | None = None, t0: float = 0.0, on_second=None):
    """Step the plant through the legs (DT_S steps); feed the estimator; call
    on_second(t, xy, alt, item) -> bool each second (True: stop here). Returns (t, xy, alt, stopped)."""
    t = t0
    for leg in legs:
        if leg.duration_s <= 1e-6:
            continue
        n = max(1, int(math.ceil(leg.duration_s / DT_S)))
        dt = leg.duration_s / n
        for j in range(n):
            st = pack.step_power(leg.power_w, dt)
            t += dt
            u = (j + 1) / n
            xy = leg.a + u * (leg.b - leg.a)
            alt = leg.alt0 + u * (leg.alt1 - leg.alt0)
            if est is not None:
                est.update(Measurement(t, st.current_a, [float(c) for c in st.cell_voltages_v], st.pack_voltage_v))
            if on_second is not None and on_second(t, xy, alt, leg.item):
                return t, xy, alt, True
    return t, legs[-1].b, legs[-1].alt1, False


def truth_usable_j(pack: Pack, power_w: float) -> float:
    """What the plant itself can still give at `power_w` to its voltage floor (its true state)."""
    cells = CellStates(pack.state.z.copy(), np.zeros(pack.spec.ns), pack.state.v_c1.copy(),
                       pack.state.v_c2.copy(), pack.resistance_factor.copy(), pack.capacity_factor.copy(), "plant")
    return discharge_energy(pack.spec, cells, power_w).energy_j


@dataclass
class Outcome:
    warned_at_s: float | None  # arc length of the first PNR warning (None: never)
    first_status: PnrStatus
    landed_left_j: float  # the plant's usable energy after landing (acting on the warning)
    unacted_left_j: float  # ... flying the whole mission without acting on it
    truth_pnr_s: float  # the last sample from which a return lands with the reserve
    reserve_j: float


def long_mission():
    """A mission longer than the demo's (about 1.1 km between three obstacles), planned by
    the real planner: the point of no return needs room to fall along the route.
    Returns (plan result, mission, profile, pack spec)."""
    from planner.mission import Mission
    from planner.plan import plan_routes
    from planner.profile import load_profile
    from tests.planner.helpers import box, latlon, local_map

    m, frame = local_map([(-100, -300), (1200, -300), (1200, 300), (-100, 300)],
                         [box(200, -60, 80, 160), box(500, -150, 60, 170), box(750, -20, 90, 140)])
    profile = load_profile()
    result = plan_routes(m, latlon(frame, 0, 0), latlon(frame, 1050, 0), profile)
    mission = Mission.from_route(result.eepp, profile, name="long")
    return result, mission, profile, PackSpec.from_profile_section(profile.pack)


def start_flight(spec: PackSpec, soc0: float, seed: int,
                 weak_cell: tuple[int, float, float] | None) -> tuple[Pack, PackEstimator]:
    """The plant and the filter on the ground: the filter reads one rested sample, then (if
    asked) a cell is weakened, which the filter's prior does not know. Built afresh for each
    flight (a deep copy of a PackEstimator is not a working filter: its buffers are views)."""
    pack = Pack(spec, seed=seed, initial_soc=soc0)
    est = PackEstimator(spec)
    st = pack.step_power(0.0, 0.1)
    est.update(Measurement(0.0, 0.0, [float(c) for c in st.cell_voltages_v], st.pack_voltage_v))
    if weak_cell is not None:
        pack.weaken_cell(weak_cell[0], capacity_factor=weak_cell[1], resistance_factor=weak_cell[2])
    return pack, est


def run_case(spec: PackSpec, planner: PnrPlanner, wind: Wind, soc0: float, seed: int,
             weak_cell: tuple[int, float, float] | None = None, reserve_pct: float = 20.0) -> Outcome:
    """One seeded flight: the warning, the return it starts, and the truth it is checked with."""
    power = planner.power_w  # the decision's power: the mission's mean
    mission = path_legs(planner, planner.vertices, wind, planner.vertex_item, 0.0, True)
    pack, est = start_flight(spec, soc0, seed, weak_cell)
    usable0 = usable_lower_j(spec, CellStates.from_estimator(est), power)
    reserve = reserve_pct / 100.0 * usable0  # fixed at take-off, as the go/no-go's
    frame = planner.frame
    first: list[PnrStatus] = []
    warned: list[float] = []

    def on_second(t, xy, alt, item):
        u = usable_lower_j(spec, CellStates.from_estimator(est), power)
        lat, lon = frame.to_gps(*xy)
        status = planner.update((lat, lon, alt), item, u, reserve)
        if not first:
            first.append(status)
        if status.should_return or status.crossed:
            warned.append(planner.project(xy, item)[0] if item is not None else 0.0)
            return True
        return False

    # acting on the warning: fly until it comes, then home along the re-planned path
    _, xy, alt, stopped = fly(pack, mission, est, on_second=on_second)
    if stopped:
        home = path_legs(planner, planner.home_path(np.asarray(xy, float)), wind, None,
                         alt if alt < planner.cruise_alt_m else None, True)
        fly(pack, home)
    landed_left = truth_usable_j(pack, power)
    unacted, _ = start_flight(spec, soc0, seed, weak_cell)
    fly(unacted, mission)
    return Outcome(warned[0] if warned else None, first[0], landed_left, truth_usable_j(unacted, power),
                   truth_pnr(start_flight(spec, soc0, seed, weak_cell)[0], planner, mission, wind, power, reserve),
                   reserve)


def truth_pnr(base: Pack, planner: PnrPlanner, mission: list[Leg], wind: Wind, power: float, reserve: float) -> float:
    """The last sample along the mission from which a return home lands with the reserve
    (plant truth, flown: out to the sample, home along the re-planned path, land)."""
    best = -1.0
    for s, xy in zip(planner.samples_s, planner.samples_xy, strict=True):
        pack = copy.deepcopy(base)
        target = s

        def stop(t, p_xy, alt, item, target=target):
            return item is not None and alt >= planner.cruise_alt_m - 1e-6 and \
                planner.project(np.asarray(p_xy, float), item)[0] >= target - 1e-6

        fly(pack, mission, on_second=stop if s > 0 else None) if s > 0 else fly(pack, mission[:len(
            planner.model.flight.climb_legs(0.0, planner.cruise_alt_m))])
        home = path_legs(planner, planner.home_path(np.asarray(xy, float)), wind, None, None, True)
        fly(pack, home)
        if truth_usable_j(pack, power) >= reserve:
            best = float(s)
        else:
            break
    return best
