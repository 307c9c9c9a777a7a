"""The decision for a flight: the go / no-go before arming and the point of no return once a
second, from what a flight driver has (the mission, the profile, the pack estimator fed with
the vehicle's battery telemetry, the position and MISSION_CURRENT).

Kept here so that the flight driver needs two calls: `pre_arm(estimator)` before it arms
(NO-GO: refuse unless overridden) and `tick(...)` with every position (it updates at most
once a second). `return_mission(position)` is the way home along the re-planned path, for
`--auto-return`.

Wind: the vehicle's own estimate (WIND_COV, `FlightState.wind`) replaces the user's wind
when it is recent; without one, the wind fitted to the power residual over the
`FlightState.power_window` (`gcs.decision.wind_residual`, at most once a second) when it is
observable (`gcs.decision.wind.wind_in_use`). `follow(lambda: driver.state)` hands the decision the
flight driver's `FlightState` (the driver makes a new one per connection), which it then
reads by itself at every call; `tick` also takes
the estimate directly (`wind_estimate=`). The tables are re-priced when the wind in use
changes enough to matter; the verdict and every status line say which wind was used.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np
from shapely.geometry import Polygon

from battery.estimator import PackEstimator
from battery.pack import PackSpec
from gcs.decision.go import DEFAULT_RESERVE_PCT, GoDecision, decide
from gcs.decision.needed import CALM, Wind, needed_remaining
from gcs.decision.pnr import LinkTiming, PnrPlanner, PnrStatus
from gcs.decision.usable import CellStates, usable_lower_j
from gcs.decision.wind import VEHICLE, WindInUse, differs, wind_in_use
from gcs.decision.wind_residual import PowerCurve, PowerSamples, ResidualWind, fit_residual_wind
from gcs.errors import UserError
from gcs.link.events import WindEstimate
from planner.freespace import FreeSpace
from planner.geo import LocalFrame
from planner.maps import ObstacleMap
from planner.mission import (
    DO_CHANGE_SPEED,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_MISSION,
    NAV_LAND,
    NAV_WAYPOINT,
    Mission,
    MissionItem,
)
from planner.power import PowerModel
from planner.profile import VehicleProfile

if TYPE_CHECKING:
    from gcs.live.state import FlightState

UPDATE_S = 1.0
OPEN_AREA_M = 5000.0  # without a map: free space this far around the mission (no obstacles)


def mission_free_space(mission: Mission, profile: VehicleProfile, obstacle_map: ObstacleMap | None) -> FreeSpace:
    """The free space to re-plan home in: the mission's map (buffers at the profile's safety
    radius), or without one an open area around the mission (the way home is then straight)."""
    frame = LocalFrame(mission.home_lat, mission.home_lon)
    if obstacle_map is not None:
        return FreeSpace.from_map(obstacle_map, frame, profile.flight.safety_radius_m)
    pts = [frame.to_local(it.lat, it.lon) for it in mission.items if it.has_position] + [(0.0, 0.0)]
    xy = np.array(pts, float)
    lo, hi = xy.min(axis=0) - OPEN_AREA_M, xy.max(axis=0) + OPEN_AREA_M
    box = [(lo[0], lo[1]), (hi[0], lo[1]), (hi[0], hi[1]), (lo[0], hi[1])]
    ll = frame.xy_to_latlon(np.array(box))
    open_map = ObstacleMap(Polygon(ll[:, ::-1]), [], "open area", "open area (no map)")
    return FreeSpace.from_map(open_map, frame, 0.0)


class FlightDecision:
    """Go / no-go and point of no return of one mission flown with one pack."""

    def __init__(self, mission: Mission, profile: VehicleProfile, spec: PackSpec,
                 obstacle_map: ObstacleMap | None = None, wind: Wind = CALM,
                 reserve_pct: float = DEFAULT_RESERVE_PCT) -> None:
        self.mission, self.profile, self.spec = mission, profile, spec
        self.user_wind = wind  # --wind (calm if none): used while the vehicle sends no estimate
        self.wind_used: WindInUse = wind_in_use(wind, None, None)
        self._flight_state: Callable[[], FlightState | None] | None = None  # see follow
        self.reprices = 0  # how often the tables were priced again for a new wind
        self.residual: ResidualWind | None = None  # the last power-residual fit
        self._curve: PowerCurve | None = None  # the profile's power curve, tabulated on first fit
        self._last_fit_t = -math.inf
        self.reserve_pct = reserve_pct
        self.map_known = obstacle_map is not None
        self.free = mission_free_space(mission, profile, obstacle_map)
        self._planner: PnrPlanner | None = None  # set up on first use (the home re-plans)
        self.link: LinkTiming | None = None  # this flight's link, measured (learn_link)
        self.reserve_j: float | None = None  # fixed by pre_arm (or the first tick)
        self.decision: GoDecision | None = None
        self.status: PnrStatus | None = None
        self._last_t = -math.inf

    @property
    def wind(self) -> Wind:
        """The wind the decision prices with now."""
        return self.wind_used.wind

    @property
    def planner(self) -> PnrPlanner:
        if self._planner is None:
            self._planner = PnrPlanner(self.mission, self.profile, self.free, self.wind)
            if self.link is not None:
                self._planner.learn_link(self.link)
        return self._planner

    def learn_link(self, link: LinkTiming) -> None:
        """Price the way home's turn-around from this flight's link (the pre-flight upload
        and start, `FlightDriver`), not the TURNAROUND_S constant."""
        self.link = link
        if self._planner is not None:
            self._planner.learn_link(link)

    def follow(self, flight_state: Callable[[], FlightState | None]) -> None:
        """Read the vehicle's wind estimate from the `gcs.live.state.FlightState` this returns
        (`lambda: driver.state`) at every call from now on."""
        self._flight_state = flight_state

    def fit_residual(self, samples: PowerSamples, now_s: float) -> ResidualWind:
        """The wind from the power residual over `samples` (the last WINDOW_S of them), kept
        as `.residual`; refitted at most once every UPDATE_S (vehicle time)."""
        if self.residual is None or now_s - self._last_fit_t >= UPDATE_S:
            if self._curve is None:
                self._curve = PowerCurve(PowerModel(self.profile.airframe))
            self.residual = fit_residual_wind(self._curve, samples, previous=self.residual)
            self._last_fit_t = now_s
        return self.residual

    def _update_wind(self, estimate: WindEstimate | None, now_s: float | None) -> None:
        state = self._flight_state() if estimate is None and self._flight_state is not None else None
        if state is not None:
            estimate = state.wind
            now_s = now_s if now_s is not None else state.vehicle_s
        residual = None
        if state is not None and now_s is not None and len(state.power_window):
            vehicle = wind_in_use(self.user_wind, estimate, now_s)
            if vehicle.source != VEHICLE:  # the vehicle's own estimate comes first: no fit needed
                residual = self.fit_residual(PowerSamples.from_rows(state.power_window.rows), now_s)
        used = wind_in_use(self.user_wind, estimate, now_s, residual=residual)
        if used.source != self.wind_used.source or differs(self.wind_used.wind, used.wind):
            self.wind_used = used
            if self._planner is not None:
                self._planner.set_wind(used.wind)
                self.reprices += 1
        elif used.source == self.wind_used.source:
            self.wind_used = WindInUse(self.wind_used.wind, used.source, used.estimate, used.age_s, used.residual)

    def pre_arm(self, estimator: PackEstimator, wind_estimate: WindEstimate | None = None,
                now_s: float | None = None) -> GoDecision:
        """The whole mission from home against the pack as the filter reads it now."""
        if estimator.filter is None:
            raise UserError("go / no-go: no battery telemetry from the vehicle yet, the pack cannot be judged")
        self._update_wind(wind_estimate, now_s)
        home = (self.mission.home_lat, self.mission.home_lon, 0.0)
        needed = needed_remaining(self.mission, 0, home, self.profile, self.wind)
        self.decision = decide(needed, CellStates.from_estimator(estimator), self.spec, self.reserve_pct,
                               self.wind_used.describe())
        self.reserve_j = self.decision.reserve_j
        _ = self.planner  # the home re-plans now, on the ground, not in the first second of flight
        return self.decision

    def tick(self, t_s: float, position: tuple[float, float, float], mission_current: int | None,
             estimator: PackEstimator, wind_estimate: WindEstimate | None = None) -> PnrStatus | None:
        """The point of no return, at most once every UPDATE_S (None in between or without
        battery telemetry). `t_s` is vehicle time, as the estimate's `vehicle_s`."""
        if t_s - self._last_t < UPDATE_S or estimator.filter is None:
            return None
        self._last_t = t_s
        pl = self.planner
        self._update_wind(wind_estimate, t_s)
        usable = usable_lower_j(self.spec, CellStates.from_estimator(estimator), pl.power_w)
        if self.reserve_j is None:
            self.reserve_j = self.reserve_pct / 100.0 * usable
        self.status = replace(pl.update(position, mission_current, usable, self.reserve_j),
                              wind=self.wind_used.short())
        return self.status

    def return_mission(self, position: tuple[float, float, float]) -> Mission:
        """Home from `position` along the re-planned collision-free path (straight where
        nothing is in the way), at the mission's cruise altitude and speed, and land there:
        the way home the point of no return priced, which `FlightDriver.return_home`
        uploads. The speed is set first: a vehicle starting a new mission flies its own
        cruise speed (PX4's MPC_XY_CRUISE, 5 m/s by default), not the old mission's."""
        pl = self.planner
        xy = np.array(pl.frame.to_local(position[0], position[1]), float)
        path = pl.home_path(xy)
        ll = pl.frame.xy_to_latlon(path)
        alt = pl.cruise_alt_m
        f = pl.profile.flight  # the mission's (its DO_CHANGE_SPEED, its acceptance radius)
        items = [MissionItem(DO_CHANGE_SPEED, FRAME_MISSION, (1.0, f.v_max_mps, -1.0, 0.0))]
        items += [MissionItem(NAV_WAYPOINT, FRAME_GLOBAL_RELATIVE_ALT, (0.0, f.acceptance_radius_m, 0.0, float("nan")),
                              float(lat), float(lon), alt) for lat, lon in ll[1:]]
        items.append(MissionItem(NAV_LAND, FRAME_GLOBAL_RELATIVE_ALT, (0.0, 0.0, 0.0, float("nan")),
                                 self.mission.home_lat, self.mission.home_lon, 0.0))
        return Mission(self.mission.home_lat, self.mission.home_lon, self.mission.home_alt_m, items,
                       f"{self.mission.name or 'mission'}-return")

    def summary(self) -> dict[str, Any]:
        out: dict[str, Any] = {"map_known": self.map_known, "wind_mps": self.wind.speed_mps,
                               "wind_from_deg": self.wind.from_deg, "wind": self.wind_used.as_dict(),
                               "wind_reprices": self.reprices}
        if self._planner is not None:  # the turn-around: learnt from this link, or the constant
            lo, hi = self._planner.turnaround_range()
            out["turnaround_s"] = [lo, hi]
            out["turnaround_from"] = "this link" if self.link is not None else "TURNAROUND_S"
        if self.decision is not None:
            out.update({f"preflight_{k}": v for k, v in self.decision.as_dict().items()
                        if k in ("go", "verdict", "reason", "needed_upper_wh", "usable_lower_wh",
                                 "reserve_pct", "reserve_wh", "margin_wh")})
        if self.status is not None:
            out["pnr"] = self.status.as_dict()
        return out
