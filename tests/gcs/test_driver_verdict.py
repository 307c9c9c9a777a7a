"""The vehicle's verdict on a mission judged before the vehicle was ready, on the built-in
vehicle through MAVSDK: the refusal is not final while the vehicle has no GPS fix (PX4's
FeasibilityChecker, read in its source, refuses a relative-altitude mission while it has no
home: "Mission rejected: No home pos, WP N uses rel alt"); the
mission is sent again before arming, and a second refusal fails the flight with the
vehicle's line, nothing armed."""

from __future__ import annotations

import asyncio

import pytest

from gcs.errors import UserError
from gcs.live import driver as driver_module
from gcs.live.driver import FlightDriver, MissionRejected
from planner.profile import load_profile
from tests.gcs.helpers import short_mission, vehicle
from tests.gcs.test_fence import WAYPOINT_INSIDE, block_fence

pytestmark = pytest.mark.slow


def test_a_refusal_before_the_vehicle_is_ready_is_checked_again_before_arming(udp_port, monkeypatch):
    monkeypatch.setattr(driver_module, "READY_TIMEOUT_S", 3.0)  # this vehicle never gets a fix
    messages: list[str] = []
    driver = FlightDriver(profile=load_profile(), record=False, on_message=messages.append)
    driver.fence, driver.override_fence = block_fence().items(), True

    async def go(url: str) -> tuple[Exception | None, int]:
        await driver.connect(url, timeout_s=20)
        try:
            report = await driver.upload(short_mission(WAYPOINT_INSIDE))  # not final: not ready
            assert report is not None and driver.upload_report is report
            try:
                await asyncio.wait_for(driver.fly(), 60)
            except UserError as exc:
                return exc, report.items
            return None, report.items
        finally:
            await driver.close()

    with vehicle(udp_port, 10.0, fail_sensor="gps") as v:
        error, _ = asyncio.run(asyncio.wait_for(go(v.url), 120))
    assert any(m.startswith("the vehicle judged the mission before it was ready (Geofence violation "
                            "for waypoint 4): it is sent again once the vehicle is ready") for m in messages), messages
    assert "sending the mission again, for the vehicle to judge it now" in messages
    assert isinstance(error, MissionRejected), (error, messages)
    assert str(error) == "the vehicle rejected the mission: Geofence violation for waypoint 4"
    assert not driver.state.armed and driver.outcome == "the vehicle rejected the mission"
