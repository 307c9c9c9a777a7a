"""Point of no return: where along the rest of the mission returning home would leave less
than the reserve.

Set up once per mission (`PnrPlanner(...)`, before arming): the mission's path from home
through its positional items is sampled (every SAMPLE_M metres and at every vertex); for
every sample the way home is re-planned around the obstacles with the planner's shortest
collision-free path (`planner.visibility.visibility_path` in the map's free space, the path
`eepp plan` takes as SPP; the mission's own path flown back when that finds none) and priced
like a route (`gcs.decision.needed.needed_for_path`: model, wind, margin; the landing at home
included), after a hover of TURNAROUND_S (the vehicle stops and takes the way home): what
`FlightDriver.return_home` has it fly, uploaded as a mission at the mission's altitude and
speed, straight or not (not the vehicle's RTL, which climbs to RTL_RETURN_ALT first). The
energy and time along the mission are priced the same way, leg by leg.

Once a second (`update`): the position is projected onto the leg the vehicle flies
(MISSION_CURRENT), and with the usable energy's lower bound U (from the EKF) and the reserve
R (fixed when the flight starts: the go/no-go's reserve),
  margin(s) = U - R - (energy to fly from here to s) - (energy home from s),
the point of no return is the first s ahead where margin(s) < 0 (interpolated between
samples). Crossed: margin(here) < 0. Everything after set-up is table look-ups: the home
re-plan is cached per sample, i.e. per leg.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gcs.decision.needed import (
    CALM,
    MODEL_MARGIN,
    PathLegs,
    Wind,
    leg_wind_j,
    needed_for_path,
    still_air_path,
    vertical_wind_j,
)
from planner.energy import PhysicsModel, make_model
from planner.errors import PlanError
from planner.freespace import FreeSpace
from planner.mission import NAV_LAND, NAV_RETURN_TO_LAUNCH, Mission
from planner.predict import mission_profile
from planner.profile import VehicleProfile
from planner.route import vertical_cost
from planner.visibility import visibility_path

SAMPLE_M = 15.0  # sample spacing along the mission (m); a leg shorter than this: its ends
# Before the way home starts the vehicle hovers: FlightDriver.return_home holds until it has
# stopped (braking from cruise, a few seconds), then uploads the way home, reads it back and
# starts it. Priced as a hover of this long at every sample until the flight's own link has
# been measured (`LinkTiming`, from the pre-flight upload and start). Measured from the return
# command to the start (vehicle time): 9.4 s on the built-in vehicle at 10x, where the
# upload's wall time counts ten times; unpriced, it was the 0.4 Wh by which a flown return
# missed the reserve.
TURNAROUND_S = 10.0


@dataclass(frozen=True)
class LinkTiming:
    """This flight's link, measured on the ground (vehicle seconds): the pre-flight mission
    upload with its read-back, for `items` items, and the start command's acknowledgement."""

    upload_s: float
    items: int
    start_s: float
    stopped_below_mps: float = 0.0  # the driver plans the way home once this slow

    def braking(self, profile: VehicleProfile) -> float:
        """The stop before the way home: the hold command (a command like the start, so its
        round trip) and the braking until stopped (`braking_s`)."""
        return self.start_s + braking_s(profile, self.stopped_below_mps)

    def upload_for(self, items: np.ndarray) -> np.ndarray:
        """An upload of `items` items on this link: the mission protocol sends and reads back
        one item per request, plus the count and the ACK (about one item's worth), so its
        time scales with items + 1."""
        return self.upload_s * (np.asarray(items, float) + 1.0) / (self.items + 1.0)


def braking_s(profile: VehicleProfile, stopped_below_mps: float = 0.0) -> float:
    """Hold from cruise until slower than `stopped_below_mps`: at the profile's deceleration,
    with the jerk-limited ramp into and out of it (PX4's MPC_JERK_AUTO) when it has one
    (the F450 profile's 0.5 m/s^2 from 5 m/s to 0.5: 9 s; flown, the stop took 9.0-9.6 s)."""
    f = profile.flight
    ramp = f.a_max_mps2 / f.jerk_mps3 if f.jerk_mps3 > 0 else 0.0
    return max(f.v_max_mps - stopped_below_mps, 0.0) / max(f.a_max_mps2, 1e-6) + ramp
MAX_SAMPLES = 400  # a longer mission is sampled more coarsely (set-up time grows with samples)


@dataclass(frozen=True)
class PnrStatus:
    """One update's verdict."""

    crossed: bool  # returning home from here already leaves less than the reserve
    time_to_pnr_s: float | None  # None: no point of no return before the mission's end
    pnr_item: int | None  # the mission item (0-based) flown towards at the point of no return
    pnr_distance_m: float | None  # along the mission from here
    home_j: float  # energy (upper bound) to return home from here and land
    finish_j: float  # energy (upper bound) to finish the mission from here
    land_here_j: float  # energy (upper bound) to land where the vehicle is
    usable_lower_j: float
    reserve_j: float
    can_finish: bool  # the mission ends with at least the reserve left
    action: str  # the recommended action, one line
    should_return: bool  # --auto-return: command the return now
    wind: str = ""  # which wind it was priced with (gcs.decision.wind.WindInUse.short)
    along_m: float = 0.0  # where the vehicle is, along the mission's path from home (m)

    @property
    def home_margin_j(self) -> float:
        return self.usable_lower_j - self.reserve_j - self.home_j

    def line(self) -> str:
        """The live line: 'point of no return in 1:20, at item 7' and the action."""
        if self.crossed:
            head = "PAST the point of no return"
        elif self.time_to_pnr_s is None:
            head = "no point of no return before the end of the mission"
        else:
            m, s = divmod(int(round(self.time_to_pnr_s)), 60)
            head = f"point of no return in {m}:{s:02d}, at item {self.pnr_item}"
        wind = f"; {self.wind}" if self.wind else ""
        return f"{head}; home {self.home_j / 3600:.2f} Wh, usable {self.usable_lower_j / 3600:.2f} Wh " \
               f"(reserve {self.reserve_j / 3600:.2f} Wh): {self.action}{wind}"

    def as_dict(self) -> dict[str, Any]:
        return {"pnr_crossed": self.crossed, "time_to_pnr_s": self.time_to_pnr_s, "pnr_item": self.pnr_item,
                "pnr_distance_m": self.pnr_distance_m, "home_wh": self.home_j / 3600.0,
                "finish_wh": self.finish_j / 3600.0, "land_here_wh": self.land_here_j / 3600.0,
                "usable_lower_wh": self.usable_lower_j / 3600.0, "reserve_wh": self.reserve_j / 3600.0,
                "can_finish": self.can_finish, "action": self.action, "should_return": self.should_return,
                "wind": self.wind}


class PnrPlanner:
    """The point-of-no-return tables of one mission, and the per-second update."""

    def __init__(self, mission: Mission, profile: VehicleProfile, free: FreeSpace, wind: Wind = CALM,
                 margin: float = MODEL_MARGIN, sample_m: float = SAMPLE_M, lead_s: float = 2.0,
                 turnaround_s: float = TURNAROUND_S) -> None:
        self.profile = mission_profile(mission, profile)
        model = make_model("physics", self.profile)
        assert isinstance(model, PhysicsModel)
        self.model, self.free, self.frame, self.wind, self.margin = model, free, free.frame, wind, margin
        self.lead_s = lead_s  # --auto-return commands the return this long before the point
        self.turnaround_s: float | np.ndarray = turnaround_s  # the hover before each way home (s)
        self.link: LinkTiming | None = None  # set by learn_link: the turn-around from this link
        self.home_xy = np.array(self.frame.to_local(mission.home_lat, mission.home_lon), float)
        self._path_from_mission(mission)
        self._sample_path(sample_m)
        # the re-planned ways home do not depend on the wind: planned once, priced per wind
        self._still_air()
        self.set_wind(wind)

    # -- set-up ----------------------------------------------------------------------------
    def _path_from_mission(self, mission: Mission) -> None:
        """Vertices: home, then each positional item; `item_vertex[i]` = the vertex item i
        flies to (items without a position fly to the vertex of the next that has one)."""
        pts, owner, lands, alts = [self.home_xy], [-1], False, []
        for i, it in enumerate(mission.items):
            if it.command == NAV_RETURN_TO_LAUNCH:
                pts.append(self.home_xy)
                lands = True
            elif it.has_position:
                pts.append(np.array(self.frame.to_local(it.lat, it.lon), float))
                lands = lands or it.command == NAV_LAND
                if it.command != NAV_LAND:
                    alts.append(it.alt)
            else:
                continue
            owner.append(i)
        xy = np.array(pts, float)
        # merge repeated points (a take-off at home, a land at its waypoint): the later item owns it
        keep = [0]
        for k in range(1, len(xy)):
            if np.hypot(*(xy[k] - xy[keep[-1]])) > 0.01:
                keep.append(k)
            else:
                owner[keep[-1]] = owner[k]
        self.vertices = xy[keep]
        vertex_item = [owner[k] for k in keep]
        self.item_vertex = {}
        n_items = len(mission.items)
        for i in range(n_items):  # the first vertex whose item is >= i
            later = [v for v, item in enumerate(vertex_item) if item >= i]
            self.item_vertex[i] = later[0] if later else len(self.vertices) - 1
        self.vertex_item = vertex_item
        self.cruise_alt_m = max(alts, default=self.profile.flight.cruise_alt_m)
        self.lands = lands

    def _sample_path(self, sample_m: float) -> None:
        """Arc length at each vertex, and the samples along the path (every `sample_m`)."""
        v = self.vertices
        seg = np.hypot(*np.diff(v, axis=0).T) if len(v) >= 2 else np.zeros(0)
        self.vertex_s = np.concatenate([[0.0], np.cumsum(seg)])
        total = float(self.vertex_s[-1])
        step = max(sample_m, total / MAX_SAMPLES) if total > 0 else sample_m
        s = [0.0]
        for k in range(len(seg)):
            n = max(1, int(math.ceil(seg[k] / step)))
            s.extend(self.vertex_s[k] + seg[k] * np.arange(1, n + 1) / n)
        self.samples_s = np.array(s)
        self.samples_xy = self._at(self.samples_s, self.vertices)

    def _still_air(self) -> None:
        """What does not depend on the wind, priced once: each leg's time and model energy,
        the climb, the landing, the whole mission, and the re-planned way home from every
        sample (the expensive part: one collision-free path per sample)."""
        v, m, alt = self.vertices, self.model, self.cruise_alt_m
        if len(v) >= 2:  # per-leg costs scaled to the whole path's (the model prices corners on the whole path)
            t_total, e_total = m.route_cost(v)
            legs = [m.route_cost(v[k:k + 2]) for k in range(len(v) - 1)]
            self._t_leg = np.array([c[0] for c in legs]) * (t_total / max(sum(c[0] for c in legs), 1e-9))
            self._e_leg = np.array([c[1] for c in legs]) * (e_total / max(sum(c[1] for c in legs), 1e-9))
        else:
            self._t_leg = self._e_leg = np.zeros(0)
        self._climb = still_air_path(m, v[:1], 0.0, alt, False)  # flown before the first leg: at s = 0
        self._descent = still_air_path(m, v[-1:], alt, alt, self.lands)  # the mission's own landing
        self._whole = still_air_path(m, v, 0.0, alt, self.lands)
        self.home_paths = [self.home_path(xy, k) for k, xy in enumerate(self.samples_xy)]
        self._home = [still_air_path(m, path, alt, alt, True) for path in self.home_paths]
        self._home_model_j = np.array([h.model_j for h in self._home])
        self._home_legs = PathLegs(m, self.home_paths)
        self._hover_model_w = vertical_cost(m, [(1.0, 0.0)])[1]  # a hover's energy is linear in its time
        # the items of each way home as uploaded (FlightDecision.return_mission): the speed,
        # a waypoint per vertex after the start, the landing
        self.home_items = np.array([len(path) + 1 for path in self.home_paths])
        self.vertex_t = np.concatenate([[0.0], np.cumsum(self._t_leg)])
        self.samples_t = np.interp(self.samples_s, self.vertex_s, self.vertex_t)

    def set_wind(self, wind: Wind) -> None:
        """Price the tables in `wind` (a few ms: the paths are kept, only the wind's share is
        computed again): cumulative energy (upper bound) at each vertex and sample, the climb,
        the landing, the way home from every sample, the power to take the usable energy at."""
        self.wind = wind
        m, k = self.model, 1.0 + self.margin
        e_leg = (self._e_leg + leg_wind_j(m, self.vertices, wind)) * k if len(self._e_leg) else self._e_leg
        climb = self._climb.in_wind(m, wind, self.margin)
        self.climb_j, self.climb_s = climb.upper_j, climb.time_s
        self.vertex_e = np.concatenate([[0.0], np.cumsum(e_leg)])
        self.end_j = self._descent.in_wind(m, wind, self.margin).upper_j  # 0 if it does not land
        # the power to take the usable energy at: the whole mission's mean (model and wind)
        self.power_w = self._whole.in_wind(m, wind, self.margin).mean_power_w
        self.samples_e = np.interp(self.samples_s, self.vertex_s, self.vertex_e)
        by_legs: dict[tuple[tuple[float, float], ...], float] = {}  # every way home lands alike
        for h in self._home:
            key = tuple(h.vertical_legs)
            if key not in by_legs:
                by_legs[key] = vertical_wind_j(m, h.vertical_legs, wind)
        vertical = np.array([by_legs[tuple(h.vertical_legs)] for h in self._home])
        hover_w = (self._hover_model_w + vertical_wind_j(m, [(1.0, 0.0)], wind)) * k
        self.turnaround_j = hover_w * np.asarray(self.turnaround_s, float)  # per sample once learnt
        self.home_j = (self._home_model_j + self._home_legs.wind_j(m, wind) + vertical) * k + self.turnaround_j

    def turnaround_range(self) -> tuple[float, float]:
        """The shortest and longest turn-around priced over the samples (s)."""
        t = np.atleast_1d(np.asarray(self.turnaround_s, float))
        return float(t.min()), float(t.max())

    def learn_link(self, link: LinkTiming) -> None:
        """Price the turn-around from this flight's link instead of TURNAROUND_S: at every
        sample the braking (`LinkTiming.braking`), that sample's way home uploaded on this link
        (`LinkTiming.upload_for` its items) and the start, as a hover; the tables priced
        again (a few ms)."""
        self.link = link
        self.turnaround_s = link.braking(self.profile) + link.upload_for(self.home_items) + link.start_s
        self.set_wind(self.wind)

    def _at(self, s: np.ndarray, values: np.ndarray) -> np.ndarray:
        return np.column_stack([np.interp(s, self.vertex_s, values[:, j]) for j in range(values.shape[1])])

    def home_path(self, xy: np.ndarray, sample: int | None = None) -> np.ndarray:
        """The way home from `xy` (local): the shortest collision-free path, or (if the
        planner finds none from there) the mission's own path flown back."""
        try:
            return visibility_path(self.free, xy, self.home_xy)
        except PlanError:
            s = self.samples_s[sample] if sample is not None else self.project(xy)[0]
            back = self.vertices[self.vertex_s < s][::-1]
            return np.vstack([xy[None, :], back])

    # -- per second ------------------------------------------------------------------------
    def project(self, xy: np.ndarray, item: int | None = None) -> tuple[float, int]:
        """Arc length along the mission of the point nearest `xy` on the leg towards `item`
        (any leg when None), and that leg's end vertex."""
        v = self.vertices
        if len(v) < 2:
            return 0.0, 0
        legs: list[int] | range
        if item is not None:
            end = max(1, self.item_vertex.get(item, len(v) - 1))
            legs = [end - 1]
        else:
            legs = range(len(v) - 1)
        best = (math.inf, 0.0, 1)
        for k in legs:
            a, b = v[k], v[k + 1]
            d = b - a
            L2 = float(d @ d)
            u = 0.0 if L2 == 0 else float(np.clip((xy - a) @ d / L2, 0.0, 1.0))
            dist = float(np.hypot(*(a + u * d - xy)))
            if dist < best[0]:
                best = (dist, float(self.vertex_s[k] + u * math.sqrt(L2)), k + 1)
        return best[1], best[2]

    def latlon_at(self, s: float) -> tuple[float, float]:
        """The point at arc length `s` along the mission's path (lat, lon degrees)."""
        xy = self._at(np.array([float(s)]), self.vertices)
        lat, lon = self.frame.xy_to_latlon(xy)[0]
        return float(lat), float(lon)

    def item_at(self, s: float) -> int:
        """The mission item flown towards at arc length s."""
        k = int(np.searchsorted(self.vertex_s, s, side="left"))
        k = min(max(k, 1), len(self.vertex_s) - 1)
        return int(self.vertex_item[k])

    def update(self, position: tuple[float, float, float], item: int | None, usable_lower_j: float,
               reserve_j: float) -> PnrStatus:
        """The point of no return now: position (lat, lon, altitude above home), the item
        flown towards (MISSION_CURRENT), the usable energy's lower bound and the reserve (J)."""
        xy = np.array(self.frame.to_local(position[0], position[1]), float)
        alt = float(position[2])
        s_now, _ = self.project(xy, item)
        e_now = float(np.interp(s_now, self.vertex_s, self.vertex_e))
        t_now = float(np.interp(s_now, self.vertex_s, self.vertex_t))
        on_ground = alt < 0.5 and s_now <= 0.0
        climb_j = self.climb_j if on_ground else 0.0
        land_here = needed_for_path(self.model, xy[None, :], alt, alt, True, self.wind, self.margin).upper_j
        # the way home from here: between the samples either side (cached re-plans)
        home_now = float(np.interp(s_now, self.samples_s, self.home_j))
        if alt < self.cruise_alt_m - 1.0 and not on_ground:
            home_now += needed_for_path(self.model, xy[None, :], alt, self.cruise_alt_m, False,
                                        self.wind, self.margin).upper_j
        home_now += climb_j
        budget = usable_lower_j - reserve_j
        finish = climb_j + float(self.vertex_e[-1]) - e_now + self.end_j
        can_finish = finish <= budget
        crossed = home_now > budget
        ahead = self.samples_s > s_now
        margin = budget - climb_j - (self.samples_e[ahead] - e_now) - self.home_j[ahead]
        pnr_s = None
        if not crossed:
            bad = np.flatnonzero(margin < 0.0)
            if bad.size:
                k = int(bad[0])
                s_b, m_b = float(self.samples_s[ahead][k]), float(margin[k])
                s_a, m_a = (s_now, budget - home_now) if k == 0 else (float(self.samples_s[ahead][k - 1]), float(margin[k - 1]))
                pnr_s = s_a + (s_b - s_a) * m_a / (m_a - m_b) if m_a > m_b else s_a
        time_to = None if pnr_s is None else max(float(np.interp(pnr_s, self.vertex_s, self.vertex_t)) - t_now, 0.0) \
            + (self.climb_s if on_ground else 0.0)
        pnr_item = None if pnr_s is None else self.item_at(pnr_s)
        reachable = usable_lower_j - home_now > 0.0  # home at all, if below the reserve
        action = _action(crossed, can_finish, time_to, pnr_item, budget - finish, budget - home_now, reachable)
        should_return = not can_finish and reachable and (crossed or (time_to is not None and time_to <= self.lead_s))
        return PnrStatus(crossed, time_to, pnr_item, None if pnr_s is None else pnr_s - s_now, home_now, finish,
                         land_here, usable_lower_j, reserve_j, can_finish, action, should_return, along_m=s_now)


def _action(crossed: bool, can_finish: bool, time_to: float | None, item: int | None, finish_spare_j: float,
            home_spare_j: float, reachable: bool) -> str:
    wh = 1.0 / 3600.0
    if can_finish:
        return f"continue: the mission ends {finish_spare_j * wh:.2f} Wh above the reserve"
    if not crossed:
        if time_to is None:
            return "continue"
        m, s = divmod(int(round(time_to)), 60)
        return f"return home within {m}:{s:02d} (by item {item}): the mission cannot be finished with the reserve"
    if reachable:
        return f"return home NOW: it lands {-home_spare_j * wh:.2f} Wh into the reserve"
    return "LAND NOW: neither home nor the mission's end can be reached with the usable energy"
