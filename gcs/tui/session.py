"""What the screens share: the map and route being worked on, the connection, the logs.

Plain data owned by the app; each screen reads what it needs when it is shown.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from gcs.decision.go import DEFAULT_RESERVE_PCT
from gcs.decision.needed import CALM, Wind

if TYPE_CHECKING:  # plan_job loads the planner, which the session need not import
    from gcs.decision.go import GoDecision
    from gcs.tui.plan_job import PlanOutcome
    from planner.mission import Mission


@dataclass
class Session:
    map_path: Path | None = None
    takeoff: tuple[float, float] | None = None  # lat, lon degrees
    landing: tuple[float, float] | None = None
    profile_path: Path | None = None  # None: the default F450 profile
    plan: PlanOutcome | None = None  # the last successful plan
    chosen_route: str = "eepp"
    connect_url: str | None = None  # connect to this vehicle when the app starts
    last_recording: Path | None = None
    analyse_paths: list[Path] = field(default_factory=list)
    auto_plan: bool = False  # plan as soon as the plan screen opens (eepp demo)
    # go / no-go (gcs.decision): the reserve policy and the wind the Plan screen judges the
    # routes with, and the Fly screen's flight (the driver's decision) keeps
    reserve_pct: float = DEFAULT_RESERVE_PCT
    wind: Wind = CALM
    go_decisions: dict[str, GoDecision] = field(default_factory=dict)  # route -> of the plan
    logbook_path: Path | None = None  # the Logbook screen's database (None: the user's logbook)

    @property
    def mission(self) -> Mission | None:
        """The `planner.mission.Mission` of the chosen route, if planned."""
        if self.plan is None:
            return None
        return self.plan.missions.get(self.chosen_route)
