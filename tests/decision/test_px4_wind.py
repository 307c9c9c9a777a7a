"""PX4 SITL's own wind estimate reaches the decision: PX4 (SIH quadrotor) with drag fusion
(EKF2_DRAG_CTRL=1, the only wind estimator a multirotor without an airspeed sensor has)
publishes EKF2's wind and sends WIND_COV in flight; flown through MavsdkLink and the flight
driver as the app flies, the point of no return is priced with it and says so. PX4's
default (EKF2_DRAG_CTRL=0) sends no WIND_COV at all (tests/px4/fixtures/px4_mission_flight.json
lists none): then the user's --wind stays in use (tests/decision/test_vehicle_wind.py).

SIH simulates no wind, so the value PX4 estimates is its drag model's mismatch with SIH's
(0.9 to 3.6 m/s in trials); what this checks is the message, its meaning and its path."""

from __future__ import annotations

import asyncio

import pytest

from battery.pack import PackSpec
from gcs.analysis.no_return import flight_pnr, pnr_summary
from gcs.decision.live import FlightDecision
from gcs.decision.needed import Wind
from gcs.link import events as ev
from gcs.live.driver import FlightDriver
from gcs.logs import read_flight
from planner.profile import load_profile
from tests.gcs.helpers import HOME, short_mission
from tests.px4_sitl import HOW_TO_ENABLE, Px4Sitl, find_launcher, px4_required

pytestmark = [pytest.mark.px4, pytest.mark.slow, pytest.mark.timeout(400)]


@pytest.fixture
def px4_with_drag_fusion():
    launcher = find_launcher()
    if launcher is None:
        if px4_required():
            pytest.fail(f"EEPP_REQUIRE_PX4 is set but no PX4 SITL was found: {HOW_TO_ENABLE}")
        pytest.skip(f"PX4 SITL not found: {HOW_TO_ENABLE}")
    with Px4Sitl(launcher=launcher, home=HOME, speed=2.0, params={"EKF2_DRAG_CTRL": 1}) as px4:
        yield px4


async def _fly(url: str, record_dir):
    profile = load_profile()
    mission = short_mission([(0, 60), (60, 60)], alt_m=15.0)
    decision = FlightDecision(mission, profile, PackSpec.from_profile_section(profile.pack), wind=Wind(9.0, 0.0))
    winds: list[ev.WindEstimate] = []
    driver = FlightDriver(profile=profile, record_dir=record_dir, record_name="px4-wind",
                          on_event=lambda e: winds.append(e) if isinstance(e, ev.WindEstimate) else None)
    driver.decision, driver.override_no_go = decision, True  # PX4 SITL's timer battery reads as a weak pack
    decision.follow(lambda: driver.state)
    summary: dict = {}
    try:
        await driver.connect(url, timeout_s=60)
        summary = await asyncio.wait_for(driver.run(mission), 300)
    finally:
        await driver.close(summary)
    return decision, driver, winds


def test_px4_sends_its_wind_estimate_in_flight_and_the_decision_uses_it(px4_with_drag_fusion, tmp_path):
    decision, driver, winds = asyncio.run(_fly(px4_with_drag_fusion.url, tmp_path))
    assert winds, "PX4 with EKF2_DRAG_CTRL=1 sent no WIND_COV in flight"
    first, last = winds[0], winds[-1]
    assert first.air_up_mps == 0.0  # PX4 sends no vertical wind
    assert first.variance_horiz_m2s2 is not None and last.variance_horiz_m2s2 is not None
    assert last.variance_horiz_m2s2 < first.variance_horiz_m2s2  # EKF2's doubt shrinks as drag is fused
    assert last.alt_amsl_m is not None and abs(last.alt_amsl_m - HOME[2]) < 40.0  # AMSL, not above home
    # SIH has no wind: what PX4 estimates is its drag model's mismatch with SIH's (EKF2_BCOEF_X/Y
    # at their defaults); 3.6 m/s with a doubt of 0.3 m/s in one trial (docs/decision.md)
    assert last.speed_mps < 6.0
    # the user's 9 m/s was replaced by PX4's estimate, and the line says so
    assert decision.wind_used.source == "vehicle" and decision.reprices >= 1
    assert decision.planner.wind.speed_mps < 9.0
    assert decision.status is not None and "(vehicle, WIND_COV)" in decision.status.wind
    # the recording's analysis replays it: priced with PX4's recorded estimate, and says that
    # PX4 SITL's battery is voltage only
    assert driver.recording_path is not None
    pnr, why = flight_pnr(read_flight(driver.recording_path))
    assert pnr is not None, why
    assert pnr["pnr_updates"] > 10 and pnr["pnr_wind"]["source"] == "vehicle"
    assert pnr["pnr_battery_data"] == "pack voltage only, no current"
    assert any("voltage-only" in text for _, text in pnr_summary(pnr))
