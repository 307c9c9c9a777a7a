"""The way home the vehicle is sent on is the one the point of no return priced.

`FlightDriver.return_home` stops the vehicle, then uploads `FlightDecision.return_mission`
(straight, or around the obstacles) instead of commanding the vehicle's RTL, which climbs to RTL_RETURN_ALT first (60 m by
PX4's default, where the tables price the mission's 30 m: 5 of 15 flown returns missed the
reserve that way). These check, without flying, that the uploaded mission costs what the
tables say, and that the driver does not land the vehicle on its way home when the
vehicle's progress through the mission before reads as the way home's end. The flights
are tests/decision/test_fly_no_go.py's auto-return tests and tests/px4/test_return_home.py.
"""

from __future__ import annotations

import pytest

from battery.pack import PackSpec
from gcs.decision.live import FlightDecision
from gcs.decision.needed import CALM, MODEL_MARGIN, Wind, needed_remaining
from gcs.decision.pnr import TURNAROUND_S
from gcs.link import events as ev
from gcs.live.driver import FlightDriver
from planner.mission import DO_CHANGE_SPEED, NAV_LAND, NAV_WAYPOINT
from planner.profile import load_profile
from tests.gcs.helpers import short_mission

MISSION_SPEED_MPS = 8.0  # not the profile's 5 m/s: a vehicle starting a new mission flies its own


@pytest.mark.parametrize("wind", [CALM, Wind(6.0, 200.0), Wind(4.0, None)], ids=["calm", "known", "worst"])
def test_the_uploaded_way_home_costs_what_the_point_of_no_return_priced(wind: Wind) -> None:
    profile = load_profile()
    assert profile.flight.v_max_mps != MISSION_SPEED_MPS
    mission = short_mission([(0, 250), (250, 250)], alt_m=20.0, speed_mps=MISSION_SPEED_MPS)
    d = FlightDecision(mission, profile, PackSpec.from_profile_section(profile.pack), wind=wind)
    pl = d.planner
    for k in (2, len(pl.samples_s) // 2, len(pl.samples_s) - 2):
        lat, lon = (float(v) for v in pl.frame.to_gps(*pl.samples_xy[k]))
        here = (lat, lon, pl.cruise_alt_m)
        priced = pl.update(here, pl.item_at(float(pl.samples_s[k])), 1e9, 0.0).home_j
        back = d.return_mission(here)
        # priced as any mission is, from its own items (at 5 m/s it would cost 20-26 % more),
        # after the hover while the vehicle stops and takes it
        flown = needed_remaining(back, 0, here, profile, wind).upper_j
        # in the wind's airspeed, never below still air's (translational lift is not counted)
        hover_w = max(float(pl.model.power.flight_power_w(v, climb_mps=0.0)) for v in (0.0, wind.speed_mps))
        assert flown + TURNAROUND_S * hover_w * (1 + MODEL_MARGIN) == pytest.approx(priced, rel=1e-6), f"sample {k}"


def test_the_straight_way_home_is_a_mission_at_the_missions_speed_and_altitude() -> None:
    profile = load_profile()
    mission = short_mission([(0, 250), (250, 250)], alt_m=20.0, speed_mps=MISSION_SPEED_MPS)
    d = FlightDecision(mission, profile, PackSpec.from_profile_section(profile.pack))
    lat, lon = (float(v) for v in d.planner.frame.to_gps(200.0, 250.0))
    back = d.return_mission((lat, lon, 20.0))
    speed, home, land = back.items
    assert speed.command == DO_CHANGE_SPEED and speed.params[1] == MISSION_SPEED_MPS
    assert home.command == NAV_WAYPOINT and home.alt == 20.0
    assert land.command == NAV_LAND
    for it in (home, land):
        assert (it.lat, it.lon) == pytest.approx((mission.home_lat, mission.home_lon))


def _in_the_air_after(driver: FlightDriver, total: int, current: int, reached: int | None) -> None:
    driver.feed(ev.LandedState(wall_s=0.0, vehicle_s=1.0, state="in_air"))
    driver.feed(ev.MissionProgress(wall_s=0.0, vehicle_s=1.0, current=current, total=total, reached=reached))


def test_the_mission_before_does_not_end_the_way_home() -> None:
    """Item 2 of the mission reached, then the 2-item way home uploaded and started: the
    vehicle's next MISSION_CURRENT (item 0 of 2) comes with the last MISSION_ITEM_REACHED it
    sent, 2, which reads as the way home's last item. The driver lands a mission that ends
    hovering; it must not land this one where it is (PX4 SITL was told to, 88 m from home)."""
    driver = FlightDriver(profile=load_profile(), record=False)
    _in_the_air_after(driver, total=5, current=4, reached=4)
    assert not driver.state.on_ground and driver._mission_over_in_the_air()  # a mission ending hovering
    driver._returning_home = "in the test"
    _in_the_air_after(driver, total=2, current=0, reached=2)
    assert driver.state.mission_finished  # what the state reads, stale
    assert not driver._mission_over_in_the_air()
