"""What the rest of the uploaded mission needs, against what the pack still holds.

The prediction is the planner's (`planner.predict.predict_remaining`, the same energy model
that chose the route), so "will it make it" is the plan's own arithmetic applied from where
the vehicle is now.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from gcs.link import events as ev
from planner.mission import Mission
from planner.predict import predict_remaining
from planner.profile import VehicleProfile


@dataclass(frozen=True)
class RemainingMission:
    from_index: int
    energy_needed_j: float
    time_needed_s: float
    energy_available_j: float | None = None

    @property
    def reserve_j(self) -> float | None:
        if self.energy_available_j is None:
            return None
        return self.energy_available_j - self.energy_needed_j

    @property
    def reserve_pct(self) -> float | None:
        """Reserve at the end of the mission as a share of the energy available now."""
        available = self.energy_available_j
        if available is None or available <= 0:
            return None
        return 100.0 * (available - self.energy_needed_j) / available  # reserve_j

    @property
    def will_make_it(self) -> bool | None:
        reserve = self.reserve_j
        return None if reserve is None else reserve >= 0.0

    def with_available(self, energy_j: float) -> RemainingMission:
        return replace(self, energy_available_j=energy_j)

    def as_dict(self) -> dict[str, Any]:
        return {
            "from_index": self.from_index,
            "energy_needed_wh": self.energy_needed_j / 3600.0,
            "time_needed_s": self.time_needed_s,
            "energy_available_wh": None
            if self.energy_available_j is None
            else self.energy_available_j / 3600.0,
            "reserve_pct": self.reserve_pct,
            "will_make_it": self.will_make_it,
        }


def remaining_mission(
    mission: Mission, from_index: int, position: ev.Position | None, profile: VehicleProfile
) -> RemainingMission:
    """Energy and time for items `from_index..` of `mission`, from `position` (or from home,
    on the ground, before the vehicle has reported one)."""
    if position is None:
        here = (mission.home_lat, mission.home_lon, 0.0)
    else:
        here = (position.lat_deg, position.lon_deg, position.alt_rel_m)
    result = predict_remaining(mission, from_index, here, profile, "physics")
    return RemainingMission(from_index, float(result.energy_j), float(result.time_s))
