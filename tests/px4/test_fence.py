"""The geofence against a real PX4 SITL, as the app sends it (MavsdkLink, FlightDriver): the
demo plan's fence (boundary inclusion, buffered obstacles exclusion) uploaded and read back
with the planned mission; PX4's verdict on a mission with a waypoint inside an exclusion (it
is stored, then PX4 says "Geofence violation for waypoint N" and reports no valid mission:
the driver's upload fails with that line); a start PX4 refuses (ACCEPTED, then
TEMPORARILY_REJECTED, never Mission mode: the driver says so and disarms); and a leg across
an exclusion, which PX4 flies until it breaches the fence, then holds (GF_ACTION 2). The
built-in vehicle is held to these same answers in tests/gcs/test_fence.py.
"""

from __future__ import annotations

import asyncio
import contextlib

import pytest

from gcs.link import events as ev
from gcs.link.mavsdk_link import MavsdkLink
from gcs.live.driver import FlightDriver, MissionRejected, StartRefused
from gcs.live.state import FlightState
from planner.fence import Fence, plan_fence
from planner.maps import load_map
from planner.mission import Mission
from planner.plan import plan_routes
from planner.profile import load_profile
from tests.gcs.helpers import short_mission
from tests.gcs.test_fence import LEG_ACROSS, WAYPOINT_INSIDE, block_fence_at, crossing_and_around
from tests.px4_sitl import DEMO_HOME, Px4Sitl

pytestmark = pytest.mark.px4


async def _until_ready(state: FlightState) -> None:
    """A fresh PX4 is not ready at once (heading estimate): wait as the driver does, so a
    refusal is about the fence, not the estimator."""
    for _ in range(600):
        if state.gps_fix is not None and state.gps_fix >= 3 and state.home is not None and state.armable is True:
            return
        await asyncio.sleep(0.1)


async def _with_link(px4: Px4Sitl, body, timeout_s: float = 150.0):
    async def run():
        link = MavsdkLink()
        try:
            await link.connect(px4.url, timeout_s=30)
            return await body(link)
        finally:
            await link.close()

    return await asyncio.wait_for(run(), timeout_s)


def test_the_demo_plans_fence_and_mission_go_up_and_come_back_verified(px4):
    demo = load_map("demo")
    profile = load_profile()
    result = plan_routes(demo, demo.takeoff, demo.landing, profile)
    fence = plan_fence(result).items()
    mission = Mission.from_route(result.eepp, profile)

    async def body(link: MavsdkLink):
        up = await link.upload_fence(fence)
        flown = await link.upload(mission)
        params = await link.read_parameters(["GF_ACTION"])
        cleared = await link.upload_fence([])  # leave PX4 as the next test expects it
        return up, flown, params, cleared

    up, flown, params, cleared = asyncio.run(_with_link(px4, body))
    assert up.verified and up.items == len(fence)
    assert flown.verified
    assert params == {"GF_ACTION": 2.0}  # Hold: the built-in vehicle's default (sitl/params.py)
    assert cleared.verified and cleared.items == 0


def _driver(messages: list[str], fence: Fence | None) -> FlightDriver:
    driver = FlightDriver(profile=load_profile(), record=False, on_message=messages.append)
    driver.fence = None if fence is None else fence.items()
    driver.override_fence = True  # past our ground check: PX4's own answers are tested here
    return driver


async def _with_driver(px4: Px4Sitl, driver: FlightDriver, body, timeout_s: float = 150.0):
    async def run():
        try:
            await driver.connect(px4.url, timeout_s=30)
            await _until_ready(driver.state)  # as an operator waits for ready, then uploads
            return await body()
        finally:
            with contextlib.suppress(Exception):
                await driver._require_link().upload_fence([])  # leave PX4 as the next test expects it
            await driver.close()

    return await asyncio.wait_for(run(), timeout_s)


def test_px4s_verdict_on_a_waypoint_inside_an_exclusion_fails_the_upload(px4):
    # PX4 stores the mission (its ACK is ACCEPTED), then its feasibility check says
    # "Geofence violation for waypoint 4" and reports no valid mission (MISSION_CURRENT
    # state NO_MISSION): the driver waits for that verdict and fails the upload with it
    fence = block_fence_at(DEMO_HOME)
    crossing_and_around(fence, DEMO_HOME)
    messages: list[str] = []
    driver = _driver(messages, fence)

    async def body():
        with pytest.raises(MissionRejected) as info:
            await driver.upload(short_mission(WAYPOINT_INSIDE, home=DEMO_HOME))
        for _ in range(50):  # its text comes with the ACK, its MISSION_CURRENT state after
            if driver.state.mission_state == 1:
                break
            await asyncio.sleep(0.1)
        return info.value, driver.state.mission_state

    error, mission_state = asyncio.run(_with_driver(px4, driver, body))
    assert str(error) == "the vehicle rejected the mission: Geofence violation for waypoint 4", messages
    assert mission_state == 1  # MISSION_STATE_NO_MISSION
    assert driver.upload_report is None and not driver.state.flew


def test_a_start_px4_refuses_is_one_line_with_its_reason_and_a_disarm(px4):
    # the infeasible mission sent past the driver's verdict (as it went before the driver
    # waited for one): PX4 acknowledges the start ACCEPTED, then TEMPORARILY_REJECTED, and
    # stays out of Mission mode; the driver sees the mode, says PX4's reason, disarms
    fence = block_fence_at(DEMO_HOME)
    messages: list[str] = []
    driver = _driver(messages, None)
    driver.max_flight_s = 60.0  # should PX4 take off after all, the test ends (it fails)

    seen: dict[str, list] = {"landed": [], "alt_m": []}

    async def watch():  # what the vehicle did, for the assertion (the driver is busy)
        while True:
            s = driver.state
            if not seen["landed"] or seen["landed"][-1] != s.landed:
                seen["landed"].append(s.landed)
            if s.alt_rel_m is not None:
                seen["alt_m"].append(s.alt_rel_m)
            await asyncio.sleep(0.1)

    async def body():
        watcher = asyncio.create_task(watch())
        try:
            return await refused()
        finally:
            watcher.cancel()

    async def refused():
        link = driver._require_link()
        mission = short_mission(WAYPOINT_INSIDE, home=DEMO_HOME)
        await link.upload_fence(fence.items())
        driver.upload_report, driver.mission = await link.upload(mission), mission
        for _ in range(100):  # PX4 has judged it (~1 s after the fence), the driver not looked
            if "vehicle: Geofence violation for waypoint 4" in messages:
                break
            await asyncio.sleep(0.1)
        with pytest.raises(StartRefused) as info:
            await driver.fly()
        for _ in range(100):  # the disarm's HEARTBEAT (10 s of wall time at most)
            if not driver.state.armed:
                break
            await asyncio.sleep(0.1)
        return info.value

    error = asyncio.run(_with_driver(px4, driver, body))
    assert str(error) == "refused to start the mission: Switching to Mission is currently not available", messages
    assert driver.outcome == str(error)
    # it never left the ground (its land detector may flicker out of on_ground at the arming
    # under load: PX4's word for it is not the test), and it ends disarmed
    assert max(seen["alt_m"], default=0.0) < 1.0, seen
    assert not driver.state.armed, seen


def test_px4_flies_a_leg_across_an_exclusion_until_the_breach_then_holds(fresh_px4):
    # the ground check refuses this mission; overridden, PX4 takes it (it checks only the
    # items) and flies it until the breach, then takes GF_ACTION (2: Hold)
    fence = block_fence_at(DEMO_HOME)
    crossing_and_around(fence, DEMO_HOME)
    messages: list[str] = []
    driver = _driver(messages, fence)
    modes: list[str] = []
    driver.on_event = lambda e: modes.append(e.mode) if isinstance(e, ev.FlightMode) else None

    async def body():
        await driver.upload(short_mission(LEG_ACROSS, alt_m=15.0, home=DEMO_HOME))
        flight = asyncio.create_task(driver.fly())
        try:
            for _ in range(900):  # 90 s of wall time at most for the breach and its hold
                if "vehicle: Failsafe activated" in messages and modes and modes[-1] == "AUTO.LOITER":
                    break
                if flight.done():
                    break
                await asyncio.sleep(0.1)
            held = list(modes)
        finally:
            driver.interrupt()
            driver.interrupt()  # leave it returning: the fixture stops this PX4
            await asyncio.gather(flight, return_exceptions=True)
        return held

    held = asyncio.run(_with_driver(fresh_px4, driver, body))
    assert any(m.startswith("mission leg from item 3 to item 4 crosses geofence exclusion 1") and
               m.endswith("overridden: uploading it anyway") for m in messages), messages
    assert "vehicle: Geofence: approaching or outside geofence" in messages, messages
    assert "vehicle: Failsafe activated" in messages
    assert "AUTO.MISSION" in held and held[-1] == "AUTO.LOITER", held
