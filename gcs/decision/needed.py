"""Energy needed: a route's or the rest of a mission's, with an upper bound.

upper = (model energy + wind) x (1 + MODEL_MARGIN)

- model energy: the planner's physics model (`planner.energy.PhysicsModel.route_cost` and
  `planner.route.vertical_cost`, as `planner.predict.predict_remaining` and `eepp plan` use);
- wind: PX4 flies the mission's cruise speed over the ground, so in wind the airspeed is
  |ground velocity - wind velocity| (a headwind h along a leg: groundspeed + h) and each
  leg costs (leg time) x (P(airspeed) - P(groundspeed)) more
  (`planner.power.PowerModel.flight_power_w` takes the airspeed); climbing, hovering and
  landing happen at an airspeed equal to the wind speed. Without a direction the wind
  blows from the direction (of 36) that costs the path most. A wind that would lower the
  power (translational lift) is not counted: the bound stays an upper bound;
- MODEL_MARGIN: the physics model's measured error against flown energy, docs/results.md:
  worst single flight 7.4 % off the flown energy (wind 2 m/s, 12 flights of SPP and EEPP on
  the demo map) and a prediction scatter of 2.48 % (sd of flown / predicted over 60 flights on
  30 random maps), whose 3 sigma is 7.44 %. 7.5 % covers both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gcs.errors import UserError
from planner.energy import PhysicsModel
from planner.geo import LocalFrame
from planner.mission import Mission
from planner.predict import mission_profile, remaining_path
from planner.profile import VehicleProfile
from planner.route import Route, vertical_cost

MODEL_MARGIN = 0.075  # relative; see the module docstring (docs/results.md)


@dataclass(frozen=True)
class Wind:
    """Wind speed (m/s) and the direction it blows FROM (degrees from north, clockwise);
    `from_deg=None`: direction unknown, the worst one for the path is taken."""

    speed_mps: float = 0.0
    from_deg: float | None = None

    def velocity_en(self) -> np.ndarray | None:
        """The air's velocity (east, north) in m/s, None without a direction."""
        if self.from_deg is None:
            return None
        a = math.radians(self.from_deg)
        return -self.speed_mps * np.array([math.sin(a), math.cos(a)])

    def describe(self) -> str:
        if self.speed_mps == 0.0:
            return "no wind"
        where = "from the worst direction" if self.from_deg is None else f"from {self.from_deg:g} deg"
        return f"wind {self.speed_mps:g} m/s {where}"


CALM = Wind()


def parse_wind(text: str) -> Wind:
    """`SPEED[,FROM_DEG]` (m/s, degrees from north the wind blows from)."""
    parts = [p.strip() for p in str(text).split(",")]
    try:
        if len(parts) not in (1, 2):
            raise ValueError
        speed = float(parts[0])
        from_deg = float(parts[1]) if len(parts) == 2 else None
    except ValueError:
        raise UserError(f"--wind {text}: expected SPEED or SPEED,FROM_DEG (m/s, degrees), e.g. 5 or 5,270") from None
    if not (math.isfinite(speed) and 0.0 <= speed <= 40.0):
        raise UserError(f"--wind {text}: speed must be 0..40 m/s")
    if from_deg is not None and not (math.isfinite(from_deg) and -360.0 <= from_deg <= 360.0):
        raise UserError(f"--wind {text}: direction must be -360..360 degrees")
    return Wind(speed, None if from_deg is None else from_deg % 360.0)


@dataclass(frozen=True)
class NeededEnergy:
    model_j: float  # the planner's model, still air
    wind_j: float  # what the wind adds
    time_s: float
    margin: float  # relative margin applied on top

    @property
    def expected_j(self) -> float:
        return self.model_j + self.wind_j

    @property
    def upper_j(self) -> float:
        return self.expected_j * (1.0 + self.margin)

    @property
    def upper_wh(self) -> float:
        return self.upper_j / 3600.0

    @property
    def mean_power_w(self) -> float:
        return self.expected_j / self.time_s if self.time_s > 0 else 0.0

    def as_dict(self) -> dict[str, Any]:
        return {"model_wh": self.model_j / 3600.0, "wind_wh": self.wind_j / 3600.0,
                "needed_wh": self.expected_j / 3600.0, "needed_upper_wh": self.upper_wh,
                "time_s": self.time_s, "model_margin_pct": 100.0 * self.margin}


WORST_CASE_DIRECTIONS = 36  # a wind of unknown direction: the worst of every 10 degrees


def _leg_extra_w(model: PhysicsModel, unit: np.ndarray, air_en: np.ndarray) -> np.ndarray:
    """Extra power on legs of direction `unit` (K, 2) in the air's velocity `air_en` (2,), or
    in each of several (D, 2) at once (-> (D, K)); never below 0: a wind that would lower the
    power (translational lift) is not counted, so the bound stays an upper bound."""
    v = model.flight.v_max_mps
    ground = v * unit  # (K, 2)
    air = np.asarray(air_en, float)
    rel = ground[None, :, :] - air.reshape(-1, 1, 2)  # (D, K, 2)
    airspeed = np.hypot(rel[..., 0], rel[..., 1])
    p = model.power
    extra = np.maximum(np.asarray(p.flight_power_w(airspeed)) - p.flight_power_w(v), 0.0)
    return extra[0] if air.ndim == 1 else extra


def _leg_vectors(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit direction (K, 2) and length (K,) of each leg of `xy`."""
    d = np.diff(np.asarray(xy, float), axis=0)
    length = np.hypot(d[:, 0], d[:, 1])
    return d / np.maximum(length, 1e-9)[:, None], length


def _worst_direction_air(speed_mps: float) -> np.ndarray:
    """The air's velocity (D, 2) for a wind of `speed_mps` from each of the candidate directions."""
    a = 2.0 * math.pi * np.arange(WORST_CASE_DIRECTIONS) / WORST_CASE_DIRECTIONS
    return -speed_mps * np.column_stack([np.sin(a), np.cos(a)])


def leg_wind_j(model: PhysicsModel, xy: np.ndarray, wind: Wind) -> np.ndarray:
    """Extra energy the wind costs on each leg of `xy` flown at the cruise speed (J, (N-1,)).
    Without a direction: the direction that costs the whole path most."""
    xy = np.asarray(xy, float)
    if len(xy) < 2 or wind.speed_mps == 0.0:
        return np.zeros(max(len(xy) - 1, 0))
    unit, length = _leg_vectors(xy)
    time: np.ndarray = length / model.flight.v_max_mps
    air = wind.velocity_en()
    if air is not None:
        extra: np.ndarray = time * _leg_extra_w(model, unit, air)
        return extra
    e: np.ndarray = time * _leg_extra_w(model, unit, _worst_direction_air(wind.speed_mps))  # (D, legs)
    worst: np.ndarray = e[int(np.argmax(e.sum(axis=1)))]
    return worst


class PathLegs:
    """The legs of many paths (the ways home from every sample of a mission), kept so that a
    new wind estimate in flight prices them all at once: `wind_j` is `leg_wind_j` summed per
    path, without walking the paths again."""

    def __init__(self, model: PhysicsModel, paths: list[np.ndarray]) -> None:
        self.n = len(paths)
        pieces = [(_leg_vectors(p), k) for k, p in enumerate(paths) if len(p) >= 2]
        self.unit = np.vstack([u for (u, _), _ in pieces]) if pieces else np.zeros((0, 2))
        lengths = [length for (_, length), _ in pieces]
        self.time = np.concatenate(lengths) / model.flight.v_max_mps if pieces else np.zeros(0)
        self.owner = np.concatenate([np.full(len(length), k) for (_, length), k in pieces]) if pieces \
            else np.zeros(0, int)

    def wind_j(self, model: PhysicsModel, wind: Wind) -> np.ndarray:
        """Extra energy the wind costs on each path (J, (P,)); without a direction, each path's worst."""
        if not len(self.time) or wind.speed_mps == 0.0:
            return np.zeros(self.n)
        air = wind.velocity_en()
        if air is not None:
            return np.bincount(self.owner, self.time * _leg_extra_w(model, self.unit, air), minlength=self.n)
        e = self.time * _leg_extra_w(model, self.unit, _worst_direction_air(wind.speed_mps))  # (D, legs)
        worst: np.ndarray = np.max([np.bincount(self.owner, row, minlength=self.n) for row in e], axis=0)
        return worst


def vertical_wind_j(model: PhysicsModel, legs: list[tuple[float, float]], wind: Wind) -> float:
    """Extra energy of vertical legs (duration, climb rate) hovering in the wind (never < 0)."""
    if wind.speed_mps == 0.0 or not legs:
        return 0.0
    duration, climb = np.array(legs, float).T
    p = model.power
    extra = p.flight_power_w(np.full(len(climb), wind.speed_mps), climb_mps=climb) \
        - p.flight_power_w(np.zeros(len(climb)), climb_mps=climb)
    return float(np.sum(duration * np.maximum(extra, 0.0)))


@dataclass(frozen=True)
class StillAirPath:
    """A path's cost in still air and the vertical legs it flies: priced once, then in any
    wind without pricing the path again (the point of no return re-prices its tables when
    the vehicle's wind estimate changes)."""

    xy: np.ndarray
    model_j: float
    time_s: float
    vertical_legs: list[tuple[float, float]]  # (duration s, climb rate m/s)

    def wind_j(self, model: PhysicsModel, wind: Wind) -> float:
        return float(leg_wind_j(model, self.xy, wind).sum()) + vertical_wind_j(model, self.vertical_legs, wind)

    def in_wind(self, model: PhysicsModel, wind: Wind = CALM, margin: float = MODEL_MARGIN) -> NeededEnergy:
        return NeededEnergy(self.model_j, self.wind_j(model, wind), self.time_s, margin)


def still_air_path(model: PhysicsModel, xy: np.ndarray, from_alt_m: float, cruise_alt_m: float,
                   lands: bool) -> StillAirPath:
    """Fly `xy` (local metres) at the cruise altitude from `from_alt_m`, then land if `lands`."""
    xy = np.asarray(xy, float)
    t, e = model.route_cost(xy) if len(xy) >= 2 else (0.0, 0.0)
    f = model.flight
    legs = f.climb_legs(from_alt_m, cruise_alt_m) + (f.descent_legs(max(cruise_alt_m, from_alt_m)) if lands else [])
    vt, ve = vertical_cost(model, legs)
    return StillAirPath(xy, float(e + ve), float(t + vt), legs)


def needed_for_path(model: PhysicsModel, xy: np.ndarray, from_alt_m: float, cruise_alt_m: float,
                    lands: bool, wind: Wind = CALM, margin: float = MODEL_MARGIN) -> NeededEnergy:
    """Fly `xy` (local metres) at the cruise altitude from `from_alt_m`, then land if `lands`."""
    return still_air_path(model, xy, from_alt_m, cruise_alt_m, lands).in_wind(model, wind, margin)


def needed_for_route(route: Route, wind: Wind = CALM, margin: float = MODEL_MARGIN) -> NeededEnergy:
    """A planned route flown as its mission: climb from the ground, the route, land."""
    if not isinstance(route.model, PhysicsModel):
        raise UserError(f"route {route.name}: the go/no-go needs the physics energy model (--model physics)")
    return needed_for_path(route.model, route.xy, 0.0, route.alt_m, True, wind, margin)


def needed_remaining(mission: Mission, from_index: int, position: tuple[float, float, float],
                     profile: VehicleProfile, wind: Wind = CALM, margin: float = MODEL_MARGIN) -> NeededEnergy:
    """The rest of `mission` from `position` (lat, lon, altitude above home)."""
    model = PhysicsModel(mission_profile(mission, profile))
    frame = LocalFrame(mission.home_lat, mission.home_lon)
    xy, cruise, lands = remaining_path(mission, from_index, position, frame)
    return needed_for_path(model, xy, position[2], cruise, lands, wind, margin)
