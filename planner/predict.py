"""Energy and time of a mission: what is still needed from where the vehicle is now, and the
whole flight from arming to disarming.

The live "will it make it" figure: the rest of the mission's positional items, flown from
the current position (assumed at rest, which is slightly conservative) at the cruise
altitude, priced by the same energy model as planning, plus climbing to cruise altitude if
the vehicle is below it and the descent of a final NAV_LAND.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from planner.energy import EnergyModel, PhysicsModel, make_model
from planner.errors import PlanError
from planner.geo import LocalFrame
from planner.mission import NAV_LAND, NAV_RETURN_TO_LAUNCH, NAV_WAYPOINT, Mission
from planner.profile import VehicleProfile
from planner.route import vertical_cost


@dataclass(frozen=True)
class Remaining:
    energy_j: float
    time_s: float
    distance_m: float
    items_left: int

    @property
    def energy_wh(self) -> float:
        return self.energy_j / 3600.0


def predict_remaining(
    mission: Mission,
    from_index: int,
    position: tuple[float, float, float],
    profile: VehicleProfile,
    model: str | EnergyModel = "physics",
) -> Remaining:
    """Energy/time from `position` (lat, lon, altitude above home in m) through items
    `from_index`.. of `mission` (0-based item index, as MAVLink's mission current)."""
    energy = model if isinstance(model, EnergyModel) else make_model(model, profile)
    lat, lon, alt = position
    xy, cruise, lands = remaining_path(mission, from_index, position, LocalFrame(lat, lon))
    t, e = energy.route_cost(xy) if len(xy) >= 2 else (0.0, 0.0)
    distance = float(np.hypot(*np.diff(xy, axis=0).T).sum()) if len(xy) >= 2 else 0.0
    if isinstance(energy, PhysicsModel):
        f = energy.flight
        legs = f.climb_legs(alt, cruise) + (f.descent_legs(max(cruise, alt)) if lands else [])
        vt, ve = vertical_cost(energy, legs)
        t, e = t + vt, e + ve
    items = mission.items[from_index:]
    return Remaining(float(e), float(t), distance, len(items))


def remaining_path(mission: Mission, from_index: int, position: tuple[float, float, float],
                   frame: LocalFrame) -> tuple[np.ndarray, float, bool]:
    """The rest of a mission as local points in `frame`: (xy from `position` on, its cruise
    altitude above home, whether it ends on the ground). The one reading of the items that
    the live prediction and the go / no-go decision share."""
    if from_index < 0:
        raise PlanError(f"mission item index {from_index} is negative")
    items = mission.items[from_index:]
    pts = [tuple(frame.to_local(position[0], position[1]))]
    lands = False
    for it in items:
        if it.command == NAV_RETURN_TO_LAUNCH:
            pts.append(tuple(frame.to_local(mission.home_lat, mission.home_lon)))
            lands = True
        elif it.has_position:
            pts.append(tuple(frame.to_local(it.lat, it.lon)))
            lands = lands or it.command == NAV_LAND
    cruise = max((it.alt for it in items if it.has_position and it.command != NAV_LAND),
                 default=position[2])
    return _dedupe(np.array(pts, dtype=float)), float(cruise), lands


def _dedupe(xy: np.ndarray) -> np.ndarray:
    """Drop repeated points (a land item at its own waypoint adds no distance)."""
    keep = [0]
    for i in range(1, len(xy)):
        if np.hypot(*(xy[i] - xy[keep[-1]])) > 0.01:
            keep.append(i)
    return xy[keep]


@dataclass(frozen=True)
class FlightPrediction:
    """A whole mission flown from the ground at home: arming to disarmed."""

    time_s: float  # arming to disarmed (what `eepp fly` reports as flight_time_s)
    energy_j: float
    distance_m: float
    phases_s: dict[str, float] = field(default_factory=dict)  # takeoff_wait, climb, route, descent, landed_wait

    @property
    def energy_wh(self) -> float:
        return self.energy_j / 3600.0

    def as_dict(self) -> dict[str, float]:
        return {"time_s": self.time_s, "energy_wh": self.energy_wh, "distance_m": self.distance_m,
                **{f"{k}_s": v for k, v in self.phases_s.items()}}


def mission_profile(mission: Mission, profile: VehicleProfile) -> VehicleProfile:
    """The profile as this mission flies it: its DO_CHANGE_SPEED cruise speed and the
    acceptance radius its waypoints give (param 2), where they set them."""
    f = profile.flight
    radii = [it.params[1] for it in mission.items if it.command == NAV_WAYPOINT and it.params[1] > 0]
    changes = {}
    speed = mission.cruise_speed_mps(f.v_max_mps)
    if speed != f.v_max_mps and speed > f.v_min_mps:
        changes["v_max_mps"] = speed
    if radii and min(radii) != f.acceptance_radius_m:
        changes["acceptance_radius_m"] = min(radii)
    return profile.with_flight(**changes) if changes else profile


def predict_flight(mission: Mission, profile: VehicleProfile, model: str = "physics") -> FlightPrediction:
    """Time and energy of flying `mission` from the ground at home to disarmed: the wait for
    the take-off ramp, the climb, the route, the landing and the land detector's wait
    (`[flight]` takeoff_delay_s / landed_delay_s; planner.px4 sets them from PX4's values).
    The take-off wait is priced at hover power (the ramp lifts the vehicle), the landed wait
    at avionics power (motors at idle)."""
    prof = mission_profile(mission, profile)
    energy = make_model(model, prof)
    home = (mission.home_lat, mission.home_lon, 0.0)
    rest = predict_remaining(mission, 0, home, prof, energy)
    f = prof.flight
    cruise = max((it.alt for it in mission.items if it.has_position and it.command != NAV_LAND), default=0.0)
    lands = any(it.command in (NAV_LAND, NAV_RETURN_TO_LAUNCH) for it in mission.items)
    climb = sum(d for d, _ in f.climb_legs(0.0, cruise))
    descent = sum(d for d, _ in f.descent_legs(cruise)) if lands else 0.0
    waits_e = 0.0
    if isinstance(energy, PhysicsModel):
        waits_e = (f.takeoff_delay_s * energy.power.hover_power_w()
                   + f.landed_delay_s * prof.airframe.avionics_power_w)
    landed_wait = f.landed_delay_s if lands else 0.0
    phases = {"takeoff_wait": f.takeoff_delay_s, "climb": climb,
              "route": rest.time_s - climb - descent, "descent": descent, "landed_wait": landed_wait}
    return FlightPrediction(rest.time_s + f.takeoff_delay_s + landed_wait, rest.energy_j + waits_e,
                            rest.distance_m, phases)
