"""What the screens share: the map and route being worked on, the connection, the logs.

Plain data owned by the app; each screen reads what it needs when it is shown.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gcs.decision.go import DEFAULT_RESERVE_PCT
from gcs.decision.needed import CALM, Wind


@dataclass
class Session:
    map_path: Path | None = None
    takeoff: tuple[float, float] | None = None  # lat, lon degrees
    landing: tuple[float, float] | None = None
    profile_path: Path | None = None  # None: the default F450 profile
    plan: Any = None  # gcs.tui.plan_job.PlanOutcome of the last successful plan
    chosen_route: str = "eepp"
    connect_url: str | None = None  # connect to this vehicle when the app starts
    last_recording: Path | None = None
    analyse_paths: list[Path] = field(default_factory=list)
    auto_plan: bool = False  # plan as soon as the plan screen opens (eepp demo)
    # go / no-go (gcs.decision): the reserve policy and the wind the Plan screen judges the
    # routes with, and the Fly screen's flight (the driver's decision) keeps
    reserve_pct: float = DEFAULT_RESERVE_PCT
    wind: Wind = CALM
    go_decisions: dict[str, Any] = field(default_factory=dict)  # route -> GoDecision of the plan

    @property
    def mission(self) -> Any:
        """The `planner.mission.Mission` of the chosen route, if planned."""
        if self.plan is None:
            return None
        return self.plan.missions.get(self.chosen_route)
