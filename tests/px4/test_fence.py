"""The geofence against a real PX4 SITL, as the app sends it (MavsdkLink): the demo plan's
fence (boundary inclusion, buffered obstacles exclusion) uploaded and read back with the
planned mission; PX4's own answer to a mission with a waypoint inside an exclusion (it is
stored, PX4 says "Geofence violation for waypoint N" and will not switch to Mission); and a
leg across an exclusion, which PX4 flies until it breaches the fence, then holds
(GF_ACTION 2). The built-in vehicle is held to these same answers in tests/gcs/test_fence.py.
"""

from __future__ import annotations

import asyncio

import pytest

from gcs.link import CommandRefused
from gcs.link import events as ev
from gcs.link.mavsdk_link import MavsdkLink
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


class Heard:
    """What the vehicle says while a test body runs: its texts, modes and folded state."""

    def __init__(self, link: MavsdkLink) -> None:
        self.said: list[str] = []
        self.modes: list[str] = []
        self.state = FlightState()
        self._stream = link.events()
        self._task: asyncio.Task[None] | None = None

    async def _listen(self) -> None:
        async for e in self._stream:
            self.state.fold(e)
            if isinstance(e, ev.StatusText):
                self.said.append(e.text)
            elif isinstance(e, ev.FlightMode):
                self.modes.append(e.mode)

    async def __aenter__(self) -> Heard:
        self._task = asyncio.create_task(self._listen())
        return self

    async def __aexit__(self, *exc: object) -> None:
        if self._task is not None:
            self._task.cancel()
            await asyncio.gather(self._task, return_exceptions=True)
        await self._stream.aclose()


async def _until_ready(state: FlightState) -> None:
    """A fresh PX4 is not ready at once (heading estimate): wait as the driver does, so a
    refusal is about the fence, not the estimator."""
    for _ in range(600):
        if state.gps_fix is not None and state.gps_fix >= 3 and state.home is not None and state.armable is True:
            return
        await asyncio.sleep(0.1)


async def _send_when_ready(link: MavsdkLink, heard: Heard, fence: Fence, mission: Mission) -> None:
    """The fence, then the mission, once PX4 can arm: sent while it boots, they were refused."""
    await _until_ready(heard.state)
    assert heard.state.armable is True, heard.said
    await link.upload_fence(fence.items())
    await link.upload(mission)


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


def test_px4_refuses_to_start_a_mission_with_a_waypoint_inside_an_exclusion(px4):
    fence = block_fence_at(DEMO_HOME)
    crossing_and_around(fence, DEMO_HOME)

    async def body(link: MavsdkLink):
        heard = Heard(link)
        said, modes = heard.said, heard.modes
        async with heard:
            await _send_when_ready(link, heard, fence, short_mission(WAYPOINT_INSIDE, home=DEMO_HOME))
            # PX4's navigator checks a new mission a moment after the upload's ACK (armed
            # and started at once, it took off first and then loitered): wait for its verdict
            for _ in range(100):
                if any(t.startswith("Geofence violation") for t in said):
                    break
                await asyncio.sleep(0.1)
            assert "Geofence violation for waypoint 4" in said, said
            await link.arm()
            try:
                await link.start()  # PX4 acknowledges ACCEPTED, then TEMPORARILY_REJECTED
                refused = None
            except CommandRefused as exc:
                refused = exc
            for _ in range(50):  # 5 s of wall time for its answer and the mode it stays in
                if "Switching to Mission is currently not available" in said:
                    break
                await asyncio.sleep(0.1)
            await asyncio.sleep(1.0)
            try:
                await link.disarm()
            except CommandRefused:
                pass  # already disarmed by PX4's pre-flight auto-disarm
            await link.upload_fence([])
            return said, modes, refused

    said, modes, refused = asyncio.run(_with_link(px4, body))
    assert "Geofence violation for waypoint 4" in said, said
    assert "Switching to Mission is currently not available" in said, said
    assert "AUTO.MISSION" not in modes and "Takeoff detected" not in said, (modes, said)
    if refused is not None:
        assert refused.status_text == "Switching to Mission is currently not available"


def test_px4_flies_a_leg_across_an_exclusion_until_the_breach_then_holds(fresh_px4):
    fence = block_fence_at(DEMO_HOME)
    crossing_and_around(fence, DEMO_HOME)

    async def body(link: MavsdkLink):
        heard = Heard(link)
        said, modes = heard.said, heard.modes
        async with heard:
            await _send_when_ready(link, heard, fence, short_mission(LEG_ACROSS, alt_m=15.0, home=DEMO_HOME))
            await asyncio.sleep(2.0)  # PX4 judges a new mission a moment after its ACK
            await link.arm()
            await link.start()
            for _ in range(900):  # 90 s of wall time at most for the breach
                if "Failsafe activated" in said:
                    break
                await asyncio.sleep(0.1)
            await asyncio.sleep(3.0)  # and the hold it takes
            return said, modes

    said, modes = asyncio.run(_with_link(fresh_px4, body))
    assert "Geofence: approaching or outside geofence" in said, said
    assert "Failsafe activated" in said
    assert "AUTO.MISSION" in modes and modes[-1] == "AUTO.LOITER", modes
