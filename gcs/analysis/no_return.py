"""Where the point of no return was in a recorded flight, for `eepp analyze` and the Analyse
screen: the decision's own replay (`gcs.decision.replay.pnr_track`: the pack estimator over the
recorded battery samples and, once a second from arming, the same update as in flight) on
one of our recordings, whose sidecar keeps the mission (and the map it was planned on).

Logs without a mission (PX4's .ulg, another ground station's .tlog, CSV) have none: the
point of no return is a property of a mission, not of a track.
"""

from __future__ import annotations

from typing import Any

from gcs.errors import UserError
from planner.errors import PlanError

NO_MISSION = "no mission in the recording's sidecar"


def flight_pnr(series: Any) -> tuple[dict[str, Any] | None, str | None]:
    """(the PNR figures, None) of a recorded flight, or (None, why there are none)."""
    sidecar = series.sidecar
    if not isinstance(sidecar, dict) or not isinstance(sidecar.get("mission"), dict):
        return None, NO_MISSION
    from gcs.decision.replay import pnr_track

    try:
        track = pnr_track(series)
    except (UserError, PlanError) as exc:
        return None, str(exc)
    if not track.t_s:
        return None, "the vehicle was never armed in the recording"
    return track.figures(), None


def _mmss(seconds: float) -> str:
    m, s = divmod(int(round(max(seconds, 0.0))), 60)
    return f"{m}:{s:02d}"


def pnr_summary(pnr: dict[str, Any] | None) -> list[tuple[str, str]]:
    """Rows (label, text) saying where the point of no return was; [] without one."""
    if not pnr:
        return []
    armed = pnr.get("pnr_armed_t_s") or 0.0
    reserve = pnr.get("pnr_reserve_wh")
    rows = []
    crossed = pnr.get("pnr_crossed_at")
    if crossed:
        rows.append(("point of no return", f"CROSSED {_mmss(crossed['t_s'] - armed)} after arming, at item "
                     f"{int(crossed['item'])} ({crossed['lat_deg']:.6f}, {crossed['lon_deg']:.6f})"))
    else:
        closest = pnr.get("pnr_min_margin_wh")
        when = pnr.get("pnr_min_margin_t_s")
        text = "not crossed: home could always be reached with the reserve"
        if closest is not None and when is not None:
            text += f" (closest {closest:.2f} Wh above it, {_mmss(when - armed)} after arming)"
        rows.append(("point of no return", text))
    ahead = pnr.get("pnr_first_ahead")
    if ahead:
        rows.append(("  seen at arming", f"in {_mmss(ahead['time_to_pnr_s'])}, at item {int(ahead['item'])}, "
                     f"{ahead['distance_m']:.0f} m along ({ahead['lat_deg']:.6f}, {ahead['lon_deg']:.6f})"))
    elif pnr.get("pnr_can_finish_at_start"):
        rows.append(("  seen at arming", "none: the mission could be finished with the reserve"))
    data = pnr.get("pnr_battery_data")
    if data and data != "cells, current":  # PX4 SITL: pack voltage, no current
        rows.append(("  battery data", f"{data}: these figures are voltage-only (the filter's reading of "
                     "the pack from its voltage)"))
    wind = pnr.get("pnr_wind")
    if wind:
        rows.append(("  wind", _wind_text(wind, pnr.get("pnr_wind_reprices", 0))))
    if reserve is not None:
        pct = pnr.get("pnr_reserve_pct", 20.0)
        rows.append(("  reserve", f"{reserve:.2f} Wh ({pct:g} % of the usable energy at arming), "
                     + ("map known" if pnr.get("pnr_map_known") else "no map: straight way home")))
    return rows


def _wind_text(wind: dict[str, Any], reprices: int) -> str:
    if wind.get("source") == "vehicle":
        where = "the worst direction" if wind.get("from_deg") is None else f"{wind['from_deg']:.0f} deg"
        return (f"the vehicle's estimate (WIND_COV), priced again {reprices} time(s); at the end up to "
                f"{wind['speed_mps']:.1f} m/s from {where}")
    return "still air: the recording has no wind estimate from the vehicle (WIND_COV)"


def pnr_line(pnr: dict[str, Any] | None) -> str | None:
    """One line for the Analyse screen ('point of no return: CROSSED 0:57 after arming, at item 2 ...')."""
    rows = pnr_summary(pnr)
    if not rows:
        return None
    head = f"{rows[0][0]}: {rows[0][1]}"
    ahead = pnr.get("pnr_first_ahead") if pnr else None
    if ahead:  # short: the screen has one line for it
        return head + f"; at arming: in {_mmss(ahead['time_to_pnr_s'])}, at item {int(ahead['item'])}"
    seen = [text for label, text in rows[1:] if label.strip() == "seen at arming"]
    return head + (f"; at arming: {seen[0]}" if seen else "")
