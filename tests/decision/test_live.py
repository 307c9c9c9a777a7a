"""FlightDecision: what the flight driver calls (pre-arm verdict, once-a-second PNR, the
way home as a mission)."""

from __future__ import annotations

import numpy as np
import pytest

from battery.estimator import PackEstimator
from gcs.decision.live import FlightDecision
from gcs.errors import UserError
from planner.geo import LocalFrame
from planner.mission import DO_CHANGE_SPEED, NAV_LAND, NAV_WAYPOINT
from tests.decision.sim import start_flight


def test_pre_arm_and_ticks(long_plan):
    result, mission, profile, spec = long_plan
    d = FlightDecision(mission, profile, spec, result.map)
    with pytest.raises(UserError, match="no battery telemetry"):
        d.pre_arm(PackEstimator(spec))
    _, low = start_flight(spec, 0.55, 0, None)
    verdict = d.pre_arm(low)
    assert not verdict.go and verdict.reason.startswith("NO-GO")
    _, full = start_flight(spec, 1.0, 0, None)
    assert d.pre_arm(full).go
    home = (mission.home_lat, mission.home_lon, 0.0)
    first = d.tick(0.0, home, 0, full)
    assert first is not None and not first.crossed and first.can_finish
    assert d.tick(0.5, home, 0, full) is None  # once a second
    assert d.tick(1.0, home, 0, full) is not None
    assert d.summary()["preflight_go"] is True and "pnr" in d.summary()


def test_return_mission_follows_the_replanned_path(long_plan):
    result, mission, profile, spec = long_plan
    d = FlightDecision(mission, profile, spec, result.map)
    pl = d.planner
    k = len(pl.samples_xy) // 2
    lat, lon = pl.frame.to_gps(*pl.samples_xy[k])
    back = d.return_mission((lat, lon, 30.0))
    assert back.items[-1].command == NAV_LAND
    assert (back.items[-1].lat, back.items[-1].lon) == pytest.approx((mission.home_lat, mission.home_lon))
    frame = LocalFrame(mission.home_lat, mission.home_lon)
    xy = np.array([pl.samples_xy[k]] + [frame.to_local(it.lat, it.lon) for it in back.items if it.has_position])
    assert result.free.polyline_ok(xy) or d.free.polyline_ok(xy)
    # without a map the way home is straight: the speed, one waypoint (home) and the landing
    open_d = FlightDecision(mission, profile, spec, None)
    assert [it.command for it in open_d.return_mission((lat, lon, 30.0)).items] == [DO_CHANGE_SPEED, NAV_WAYPOINT,
                                                                                     NAV_LAND]
