"""Long straight legs with one right-angle corner, and the speed figures of a flight of them.

Issue 13's flight model: at PX4's defaults (MPC_XY_CRUISE 5 m/s, MPC_ACC_HOR 3 m/s^2,
MPC_JERK_AUTO 4 m/s^3) the built-in vehicle overshot its cruise speed by 7 % (11 % on a leg
that starts at a corner). The same mission is flown on the built-in vehicle
(tests/sitl/test_cruise_speed.py, in-process at full rate) and on PX4 SITL beside it
(tests/px4/test_cruise_speed.py); both read their speed figures here, from the vehicle's
track (ENU, horizontal speed):
- peak: the highest speed on the leg;
- rise: seconds from 40 % to 90 % of cruise, i.e. how fast it speeds up (2 to 4.5 m/s at
  5 m/s cruise: 0.875 s along PX4's jerk-limited setpoint, `setpoint_rise_s`);
- brake: metres before the leg's end where the speed falls below 90 % of its plateau (the
  median over the leg's middle third), i.e. where it starts braking for the corner;
- corner: the lowest speed within 3 m of the leg's end.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from gcs.link.mission_items import RawItem
from sitl.geo import Home
from tests.px4.mavlink_flight import Sample

ALT_M = 15.0  # above home: above MPC_LAND_ALT1 (10 m), so the climb's end is PX4's fast climb
LEG_M = 100.0  # 20 s at 5 m/s: long enough for a plateau between the speed-up and the braking
CORNERS = ((0.0, 0.0), (LEG_M, 0.0), (LEG_M, LEG_M))  # ENU from home: east, then north
ACCEPT_M = 2.0  # each waypoint's acceptance radius (param 2), PX4's NAV_ACC_RAD default
# PX4 SITL's lowest speed at the corner over ten runs of this mission (docs/sitl.md; nine
# with SIH_KDV 0.087, one with SIH's own drag): 0.83-1.47 m/s, 1.2 on average
PX4_CORNER_MPS = (0.83, 1.47)
RISE_FROM, RISE_TO = 0.4, 0.9  # fractions of cruise that time the speed-up
BRAKE_BELOW = 0.9  # fraction of the plateau that marks the braking
CORNER_WITHIN_M = 3.0


def rows(home: tuple[float, float, float]) -> list[RawItem]:
    """Take off at home, fly the corners' legs, land at the last one."""
    h = Home(*home)
    items = [RawItem(0, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 1, 0, 0, 0,
                     math.nan, round(h.lat_deg * 1e7), round(h.lon_deg * 1e7), ALT_M)]
    for x, y in CORNERS[1:]:
        lat, lon, _ = h.to_geodetic(x, y, 0.0)
        items.append(RawItem(len(items), mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_NAV_WAYPOINT, 0,
                             1, 0, ACCEPT_M, 0, math.nan, round(lat * 1e7), round(lon * 1e7), ALT_M))
    lat, lon, _ = h.to_geodetic(*CORNERS[-1], 0.0)
    items.append(RawItem(len(items), mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_NAV_LAND, 0, 1, 0,
                         0, 0, math.nan, round(lat * 1e7), round(lon * 1e7), 0.0))
    return items


@dataclass(frozen=True)
class LegFigures:
    peak_mps: float
    plateau_mps: float
    rise_s: float
    brake_m: float
    corner_mps: float

    def row(self) -> str:
        return (f"peak {self.peak_mps:.2f} m/s, plateau {self.plateau_mps:.2f} m/s, rise {self.rise_s:.2f} s, "
                f"brake {self.brake_m:.1f} m before, corner {self.corner_mps:.2f} m/s")


def leg_figures(track: Sequence[Sample], leg: int, cruise_mps: float) -> LegFigures:
    """The figures of leg `leg` (1: the first, from the take-off point; 2: from the corner)."""
    (ax, ay), (bx, by) = CORNERS[leg - 1], CORNERS[leg]
    ux, uy = (bx - ax) / LEG_M, (by - ay) / LEG_M
    on_leg = []  # (t, along-track m, speed, speed along the leg)
    for s in track:
        along = (s.x_m - ax) * ux + (s.y_m - ay) * uy
        cross = (s.y_m - ay) * ux - (s.x_m - ax) * uy
        if s.z_m > ALT_M - 3.0 and -3.0 <= along <= LEG_M + 1.0 and abs(cross) < 3.0:
            on_leg.append((s.t_s, along, math.hypot(s.vx_mps, s.vy_mps), s.vx_mps * ux + s.vy_mps * uy))
    if not on_leg:
        raise AssertionError(f"no sample on leg {leg}")
    t_from = next(t for t, _, _, va in on_leg if va >= RISE_FROM * cruise_mps)
    t_to = next(t for t, _, _, va in on_leg if va >= RISE_TO * cruise_mps and t >= t_from)
    plateau = statistics.median(v for _, al, v, _ in on_leg if LEG_M / 3 <= al <= 2 * LEG_M / 3)
    end = [(al, v) for _, al, v, _ in on_leg if al > 2 * LEG_M / 3]
    brake_at = next(al for al, v in end if v < BRAKE_BELOW * plateau)
    corner = min(v for _, al, v, _ in on_leg if al > LEG_M - CORNER_WITHIN_M)
    return LegFigures(max(v for _, _, v, _ in on_leg), plateau, t_to - t_from, LEG_M - brake_at, corner)


def setpoint_rise_s(cruise_mps: float, accel_mps2: float, jerk_mps3: float) -> float:
    """The rise time of PX4's setpoint itself: its speed from rest to cruise, jerk-limited
    (VelocitySmoothing: jerk up to the acceleration limit, hold it, jerk down)."""
    t_jerk = accel_mps2 / jerk_mps3
    t_hold = max(cruise_mps - accel_mps2 * t_jerk, 0.0) / accel_mps2

    def speed(t: float) -> float:
        if t <= t_jerk:
            return 0.5 * jerk_mps3 * t * t
        v1 = 0.5 * accel_mps2 * t_jerk
        if t <= t_jerk + t_hold:
            return v1 + accel_mps2 * (t - t_jerk)
        d = min(t - t_jerk - t_hold, t_jerk)
        return v1 + accel_mps2 * t_hold + accel_mps2 * d - 0.5 * jerk_mps3 * d * d

    def reach(v: float) -> float:
        lo, hi = 0.0, 2.0 * t_jerk + t_hold
        for _ in range(60):  # bisection: speed() rises monotonically
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if speed(mid) < v else (lo, mid)
        return hi

    return reach(RISE_TO * cruise_mps) - reach(RISE_FROM * cruise_mps)
