"""The way home around obstacles on a real PX4: `FlightDriver.return_home` uploads the
re-planned route in flight and starts it (what --auto-return and the app's auto-return do at
the point of no return), commanded once the straight line home crosses the block. The
pre-arm verdict is overridden: it is test_pre_arm.py's, and this tests the way home."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from battery.pack import PackSpec
from gcs.decision.live import FlightDecision
from gcs.live.driver import FlightDriver
from planner.geo import LocalFrame
from planner.profile import load_profile
from tests.gcs.helpers import blocked_way_home, points_inside_block
from tests.px4_sitl import Px4Sitl

pytestmark = [pytest.mark.px4, pytest.mark.slow]

FLIGHT_TIMEOUT_S = 400.0  # about 1.5 min of flight at 2x, with the climb and the landing


async def _fly_and_send_home(px4: Px4Sitl, tmp_path: Path) -> tuple[FlightDriver, dict, LocalFrame]:
    profile = load_profile()
    area, mission = blocked_way_home(px4.home)
    frame = LocalFrame(mission.home_lat, mission.home_lon)
    driver = FlightDriver(profile=profile, record_dir=tmp_path, record_name="px4-home")
    driver.decision = FlightDecision(mission, profile, PackSpec.from_profile_section(profile.pack),
                                     obstacle_map=area)
    driver.override_no_go = True
    summary: dict = {}
    try:
        await driver.connect(px4.url, timeout_s=30)
        flight = asyncio.create_task(driver.run(mission))
        loop = asyncio.get_running_loop()
        deadline = loop.time() + FLIGHT_TIMEOUT_S
        while not flight.done() and loop.time() < deadline:  # until 40 m into the second leg
            s = driver.state
            if s.lat_deg is not None and s.lon_deg is not None and s.flew:
                x, y = frame.to_local(s.lat_deg, s.lon_deg)
                if float(x) > 40.0 and float(y) > 15.0:
                    break
            await asyncio.sleep(0.2)
        assert not flight.done(), flight.result() if not flight.exception() else flight.exception()
        await driver.return_home("in the test, around the block")
        summary = await asyncio.wait_for(flight, max(deadline - loop.time(), 30.0))
    finally:
        await driver.close(summary)
    return driver, summary, frame


async def test_return_home_flies_the_replanned_route_around_the_block_on_px4(
        px4: Px4Sitl, tmp_path: Path) -> None:
    driver, summary, frame = await _fly_and_send_home(px4, tmp_path)
    assert summary["outcome"] == "returned home in the test, around the block", driver.messages
    assert any(m.startswith("flying home around the obstacles") for m in driver.messages), driver.messages
    s = driver.state
    x, y = frame.to_local(s.lat_deg, s.lon_deg)
    assert (float(x) ** 2 + float(y) ** 2) ** 0.5 < 10.0, f"PX4 landed away from home at ({x:.1f}, {y:.1f})"
    inside = points_inside_block(driver.recording_path)
    assert not inside, f"PX4 flew through the block at {inside[:3]}"
