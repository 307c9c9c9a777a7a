"""Where the point of no return was in a recorded flight.

From one of our recordings (`gcs.logs.read_flight`: the .tlog and its sidecar, which keeps
the mission, the profile's pack and the map), the pack estimator is run over the battery
samples and, once a second of vehicle time, the same update as in flight
(`gcs.decision.live.FlightDecision.tick`) with the recorded position and MISSION_CURRENT.
The wind is priced as in flight: the vehicle's recorded WIND_COV where it sent one, else the
wind fitted to the power residual (`gcs.decision.wind_residual`) over the recorded V x I and
the ground velocity (differenced from the recorded positions: the series keeps no velocity),
kept as the flight state keeps them (`FlightState.power_window`), else the given wind.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np
from pymavlink.dialects.v20 import common as mavlink
from shapely.geometry import Polygon

from battery.estimator import PackEstimator
from battery.measurement import Measurement
from battery.pack import PackSpec
from gcs.decision.live import FlightDecision
from gcs.decision.needed import CALM, Wind
from gcs.decision.wind import RESIDUAL
from gcs.decision.wind_residual import ResidualWind
from gcs.errors import UserError
from gcs.link.decode import wind_estimate
from gcs.link.events import WindEstimate
from gcs.live.state import FlightState
from gcs.logs.frames import FrameWalk
from gcs.logs.series import FlightSeries
from gcs.logs.sidecar import map_rings, pack_section
from planner.maps import ObstacleMap
from planner.mission import Mission, MissionItem
from planner.profile import VehicleProfile, load_profile


@dataclass
class PnrTrack:
    t_s: list[float] = field(default_factory=list)
    time_to_pnr_s: list[float | None] = field(default_factory=list)
    crossed: list[bool] = field(default_factory=list)
    home_wh: list[float] = field(default_factory=list)
    usable_lower_wh: list[float] = field(default_factory=list)
    margin_wh: list[float] = field(default_factory=list)  # usable - reserve - way home, from here
    crossed_at: dict[str, float] | None = None  # first crossing: t_s, lat_deg, lon_deg, item
    # at the first update after take-off, where the point of no return lay ahead (None: not before the end)
    first_ahead: dict[str, float] | None = None  # t_s, time_to_pnr_s, item, distance_m, lat_deg, lon_deg
    armed_t_s: float | None = None
    reserve_wh: float | None = None
    reserve_pct: float = 20.0
    can_finish_at_start: bool | None = None
    map_known: bool = False
    wind: dict[str, Any] | None = None  # the wind in use at the last update (gcs.decision.wind.WindInUse)
    wind_reprices: int = 0
    wind_source: list[str] = field(default_factory=list)  # per update: vehicle, power residual, user, none
    last_residual: ResidualWind | None = None  # the last power-residual fit priced with
    battery_data: str = "cells and current"  # what the pack was judged from

    @property
    def closest(self) -> tuple[float, float] | None:
        """(t_s, margin Wh) where returning home would have kept the least above the reserve."""
        if not self.margin_wh:
            return None
        k = int(np.argmin(self.margin_wh))
        return self.t_s[k], self.margin_wh[k]

    def figures(self) -> dict[str, Any]:
        closest = self.closest
        return {"pnr_updates": len(self.t_s), "pnr_crossed": self.crossed_at is not None,
                "pnr_crossed_at": self.crossed_at, "pnr_first_ahead": self.first_ahead,
                "pnr_armed_t_s": self.armed_t_s, "pnr_reserve_wh": self.reserve_wh,
                "pnr_reserve_pct": self.reserve_pct,
                "pnr_can_finish_at_start": self.can_finish_at_start,
                "pnr_min_margin_wh": None if closest is None else closest[1],
                "pnr_min_margin_t_s": None if closest is None else closest[0],
                "pnr_map_known": self.map_known, "pnr_wind": self.wind, "pnr_wind_reprices": self.wind_reprices,
                "pnr_battery_data": self.battery_data}


def mission_from_sidecar(sidecar: dict[str, Any] | None) -> Mission:
    """The mission our recorder kept (`gcs.logs.sidecar.mission_note`)."""
    note = (sidecar or {}).get("mission")
    if not isinstance(note, dict) or not isinstance(note.get("items"), list):
        raise UserError("the recording's sidecar has no mission: the point of no return needs it")
    try:
        lat, lon, alt = (float(v) for v in note["home"])
        # four params: `gcs.logs.sidecar.mission_note` writes a MissionItem's params
        items = [MissionItem(int(it["command"]), int(it["frame"]),
                             cast(tuple[float, float, float, float], tuple(_num(p) for p in it["params"])),
                             _num(it["lat"]), _num(it["lon"]), _num(it["alt"]), bool(it.get("autocontinue", True)))
                 for it in note["items"]]
    except (KeyError, TypeError, ValueError) as exc:
        raise UserError(f"the recording's sidecar mission is malformed ({exc})") from None
    return Mission(lat, lon, alt, items, str(note.get("name", "")))


def _num(value: Any) -> float:
    """A number of the sidecar's JSON; NaN is written as null there."""
    return math.nan if value is None else float(value)


def map_from_sidecar(sidecar: dict[str, Any] | None) -> ObstacleMap | None:
    obstacles, boundary = map_rings(sidecar)
    if boundary is None:
        return None
    poly = [Polygon([(lon, lat) for lat, lon in ring]) for ring in obstacles]
    return ObstacleMap(Polygon([(lon, lat) for lat, lon in boundary]), poly, "recording", "recorded map",
                       obstacle_names=[f"obstacle {i}" for i in range(len(poly))])


def recorded_winds(series: FlightSeries) -> list[WindEstimate]:
    """The vehicle's own wind estimates (WIND_COV) in a .tlog on the vehicle's clock, oldest
    first ([] for other logs, or a .tlog timed by arrival: their clocks would not match)."""
    if series.format != "tlog" or series.time_source != "vehicle":
        return []
    try:
        data = Path(series.source).read_bytes()
    except OSError:
        return []
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    out = []
    for f in FrameWalk(data, wanted=frozenset({mavlink.MAVLINK_MSG_ID_WIND_COV})):
        if series.system_id is not None and f.sysid != series.system_id:
            continue
        for msg in parser.parse_buffer(data[f.start:f.end]) or []:
            if msg.get_type() == "WIND_COV":  # time_usec: the estimate's boot-clock stamp (PX4's)
                w = wind_estimate(msg, f.time_us / 1e6, msg.time_usec / 1e6)
                if w is not None:
                    out.append(w)
    return out


def pnr_track(series: FlightSeries, profile: VehicleProfile | None = None, wind: Wind = CALM,
              reserve_pct: float = 20.0) -> PnrTrack:
    """The point of no return over a recorded flight (`gcs.logs.FlightSeries` with our sidecar),
    priced as in flight: with the vehicle's recorded wind estimate where it sent one, else
    the power residual's wind where it is observable, else `wind`."""
    profile = profile or load_profile()
    section = pack_section(series.sidecar) or profile.pack
    spec = PackSpec.from_profile_section(section)
    mission = mission_from_sidecar(series.sidecar)
    decision = FlightDecision(mission, profile, spec, map_from_sidecar(series.sidecar), wind, reserve_pct)
    b, pos, ms = series.battery, series.position, series.mission
    if len(b) == 0 or len(pos) == 0:
        raise UserError("the recording has no battery or no position samples: no point of no return")
    est = PackEstimator(spec)
    armed_from = _first_armed(series)
    track = PnrTrack(map_known=decision.map_known, armed_t_s=armed_from, reserve_pct=reserve_pct,
                     battery_data=_battery_data(series))
    cells = b.cell_voltages_v
    winds = recorded_winds(series)
    wind_t = np.array([w.vehicle_s for w in winds], float)
    state = FlightState()  # what the decision reads in flight: the wind and the power window
    decision.follow(lambda: state)
    velocities = _ground_velocities(pos)
    fed = 0
    for k in range(len(b)):
        t = float(b.t_s[k])
        current = float(b.current_a[k])
        m = Measurement(t, None if math.isnan(current) else current,
                        None if cells is None else [None if math.isnan(v) else float(v) for v in cells[k]],
                        float(b.pack_voltage_v[k]))
        est.update(m)
        while fed < len(velocities) and velocities[fed][0] <= t:
            state.power_window.velocity(*velocities[fed])
            fed += 1
        if not math.isnan(current) and armed_from is not None and t >= armed_from:
            i = min(int(np.searchsorted(pos.t_s, t)), len(pos) - 1)
            # in the air: the recording has no landed state per sample; above 1 m from take-off
            state.power_window.power(t, float(b.pack_voltage_v[k]) * current, float(pos.z_m[i]) > 1.0)
        if armed_from is None or t < armed_from:
            continue
        if decision.reserve_j is None:
            decision.pre_arm(est)  # the reserve as the flight would have fixed it
            track.reserve_wh = None if decision.reserve_j is None else decision.reserve_j / 3600.0
        i = min(int(np.searchsorted(pos.t_s, t)), len(pos) - 1)
        item = None
        if len(ms):
            j = int(np.searchsorted(ms.t_s, t, side="right")) - 1
            item = int(ms.seq[j]) if j >= 0 else None
        where = (float(pos.lat_deg[i]), float(pos.lon_deg[i]), float(pos.z_m[i]))
        w = int(np.searchsorted(wind_t, t, side="right")) - 1
        state.wind, state.vehicle_s = (winds[w] if w >= 0 else None), t
        st = decision.tick(t, where, item, est)
        if st is None:
            continue
        track.t_s.append(t)
        track.wind_source.append(decision.wind_used.source)
        if decision.wind_used.residual is not None and decision.wind_used.source == RESIDUAL:
            track.last_residual = decision.wind_used.residual
        track.time_to_pnr_s.append(st.time_to_pnr_s)
        track.crossed.append(st.crossed)
        track.home_wh.append(st.home_j / 3600.0)
        track.usable_lower_wh.append(st.usable_lower_j / 3600.0)
        track.margin_wh.append(st.home_margin_j / 3600.0)
        if track.can_finish_at_start is None:
            track.can_finish_at_start = st.can_finish
            if st.time_to_pnr_s is not None and st.pnr_distance_m is not None:
                lat, lon = decision.planner.latlon_at(st.along_m + st.pnr_distance_m)
                track.first_ahead = {"t_s": t, "time_to_pnr_s": st.time_to_pnr_s,
                                     "item": -1 if st.pnr_item is None else st.pnr_item,
                                     "distance_m": st.pnr_distance_m, "lat_deg": lat, "lon_deg": lon}
        if st.crossed and track.crossed_at is None:
            track.crossed_at = {"t_s": t, "lat_deg": where[0], "lon_deg": where[1],
                                "item": -1 if item is None else item}
    track.wind = decision.wind_used.as_dict()
    track.wind_reprices = decision.reprices
    return track


VELOCITY_BASELINE_S = 0.2  # positions at least this far apart give a ground velocity


def _ground_velocities(pos: Any) -> list[tuple[float, float, float, float]]:
    """(t, east, north, up) m/s from the recorded local positions, each differenced from the
    last position at least VELOCITY_BASELINE_S before it (stamped at the later one, as a
    telemetry velocity arrives)."""
    out: list[tuple[float, float, float, float]] = []
    j = 0
    for i in range(1, len(pos)):
        t = float(pos.t_s[i])
        while j + 1 < i and t - float(pos.t_s[j + 1]) >= VELOCITY_BASELINE_S:
            j += 1
        dt = t - float(pos.t_s[j])
        if dt < VELOCITY_BASELINE_S:
            continue
        out.append((t, (float(pos.x_m[i]) - float(pos.x_m[j])) / dt, (float(pos.y_m[i]) - float(pos.y_m[j])) / dt,
                    (float(pos.z_m[i]) - float(pos.z_m[j])) / dt))
    return out


def _battery_data(series: FlightSeries) -> str:
    """What the recorded battery samples give the filter (PX4 SITL: pack voltage only)."""
    cells = "pack voltage only" if series.pack_voltage_only or series.battery.cell_voltages_v is None else "cells"
    current = "current" if series.current_measured else "no current"
    return f"{cells}, {current}"


def _first_armed(series: FlightSeries) -> float | None:
    modes = series.modes
    armed = np.asarray(modes.armed, bool)
    if armed.size == 0:
        return float(series.battery.t_s[0])
    idx = np.flatnonzero(armed)
    return float(modes.t_s[idx[0]]) if idx.size else None
