"""A planned route: geometry, speed profile and its predicted time, energy and power."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from planner.energy import EnergyModel, PhysicsModel
from planner.geo import LocalFrame
from planner.speed import SpeedProfile, speed_profile


def vertical_power_w(model: PhysicsModel, climb_mps: float) -> float:
    """Electrical power climbing (or descending, negative) straight up at `climb_mps`."""
    return float(model.power.flight_power_w(0.0, climb_mps=climb_mps))


def vertical_cost(model: PhysicsModel, legs: list[tuple[float, float]]) -> tuple[float, float]:
    """(time_s, energy_j) of vertical legs (duration, speed)."""
    return (sum(d for d, _ in legs), sum(d * vertical_power_w(model, v) for d, v in legs))


@dataclass
class Route:
    name: str
    xy: np.ndarray  # (N, 2) local ENU metres
    alt_m: float  # cruise altitude above takeoff
    frame: LocalFrame
    model: EnergyModel
    time_s: float = 0.0
    energy_j: float = 0.0

    def __post_init__(self) -> None:
        self.xy = np.asarray(self.xy, dtype=float)
        self.time_s, self.energy_j = self.model.route_cost(self.xy)

    # The profile and the peak are worked out when first asked for: a plan makes routes it
    # only compares by energy (the paper's, for the default method), and sampling the power
    # along each would be a good part of the planning time.
    @cached_property
    def speed_profile(self) -> SpeedProfile:
        return speed_profile(self.xy, self.model.flight)

    @cached_property
    def peak_power_w(self) -> float:
        """Peak along the route itself (climb and descent are the same for every route)."""
        _, p = self.power_trace(with_takeoff_landing=False)
        return float(np.max(p)) if len(p) else 0.0

    @property
    def distance_m(self) -> float:
        return float(np.hypot(*np.diff(self.xy, axis=0).T).sum())

    @property
    def energy_wh(self) -> float:
        return self.energy_j / 3600.0

    @property
    def xyz(self) -> np.ndarray:
        return np.column_stack([self.xy, np.full(len(self.xy), self.alt_m)])

    @property
    def gps(self) -> np.ndarray:
        """(N, 3): latitude, longitude (degrees), altitude above takeoff (m)."""
        ll = self.frame.xy_to_latlon(self.xy)
        return np.column_stack([ll, np.full(len(self.xy), self.alt_m)])

    @property
    def n_waypoints(self) -> int:
        return len(self.xy)

    def power_trace(self, dt_s: float = 0.1, with_takeoff_landing: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(t_s, power_w) over the flight: climb to cruise altitude, the route, landing.

        The vertical legs use the physics power model (the `paper` model has none: its
        equation 2 assumes take-off and landing cost nothing, so they are left out there).
        """
        t, p = self.model.power_trace(self.xy, dt_s)
        if not with_takeoff_landing or not isinstance(self.model, PhysicsModel):
            return t, p
        f = self.model.flight
        times, powers, t0 = [], [], 0.0
        for legs, piece in ((f.climb_legs(0.0, self.alt_m), None), (None, (t, p)), (f.descent_legs(self.alt_m), None)):
            if piece is not None:
                times.append(t0 + piece[0][:-1])
                powers.append(piece[1][:-1])
                t0 += float(piece[0][-1])
                continue
            assert legs is not None  # a vertical piece: its legs, no trace
            for duration, climb in legs:
                n = max(2, int(np.ceil(duration / dt_s)))
                times.append(t0 + np.linspace(0.0, duration, n, endpoint=False))
                powers.append(np.full(n, vertical_power_w(self.model, climb)))
                t0 += duration
        times.append(np.array([t0]))
        powers.append(powers[-1][-1:])
        return np.concatenate(times), np.concatenate(powers)

    def vertical_energy_j(self) -> float:
        """Energy of the climb to and the landing from cruise altitude (physics model only)."""
        if not isinstance(self.model, PhysicsModel):
            return 0.0
        f = self.model.flight
        return vertical_cost(self.model, f.climb_legs(0.0, self.alt_m) + f.descent_legs(self.alt_m))[1]

    def summary(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "model": self.model.name,
            "distance_m": self.distance_m,
            "time_s": self.time_s,
            "energy_wh": self.energy_wh,
            "peak_power_w": self.peak_power_w,
            "waypoints": self.n_waypoints,
        }
