"""The geofence through MAVSDK to the built-in vehicle, as the app sends it: upload and
read-back, a mission with a waypoint outside the fence refused before takeoff with the
vehicle's reason (what PX4 SITL answers, tests/px4/test_fence.py), legs that cross an
exclusion flown until the breach and then GF_ACTION (Hold), and a fence the vehicle refuses
stopping the flight before the mission goes up."""

from __future__ import annotations

import argparse
import asyncio
import math
from pathlib import Path

import pytest
from shapely.geometry import Point, box

from gcs.errors import UserError
from gcs.link import CommandRefused
from gcs.link import events as ev
from gcs.link.mavsdk_link import MavsdkLink
from gcs.link.replay import ReplayLink
from gcs.live.driver import FlightDriver, MissionRejected, StartRefused
from planner.fence import Fence, FenceItem, fence_from_free_space
from planner.geo import LocalFrame
from planner.profile import load_profile
from tests.gcs.helpers import HOME, short_mission, vehicle

pytestmark = pytest.mark.slow

SPEED = 10.0
FRAME = LocalFrame(HOME[0], HOME[1])
BLOCK = box(30, -20, 60, 60)  # east, north of home (metres)
SAFETY_M = 5.0
# takeoff at home, (0, 20) -> (45, 20): the second waypoint inside the block
WAYPOINT_INSIDE = [(0, 20), (45, 20), (100, 40)]
# (0, 20) -> (100, 20): both ends outside, the leg through the block
LEG_ACROSS = [(0, 20), (100, 20), (100, 40)]
# around the block
AROUND = [(0, 20), (0, 80), (100, 80)]


def block_fence_at(home: tuple[float, float, float] = HOME) -> Fence:
    """The fence of BLOCK (east, north of `home`) with SAFETY_M, in a 800 m square."""
    return fence_from_free_space(box(-400, -400, 400, 400), [BLOCK], SAFETY_M, LocalFrame(home[0], home[1]))


def block_fence() -> Fence:
    return block_fence_at(HOME)


def crossing_and_around(fence: Fence, home: tuple[float, float, float] = HOME) -> None:
    """The geometry the tests rely on (checked, not assumed)."""
    from shapely.geometry import LineString, Polygon

    frame = LocalFrame(home[0], home[1])
    zone = Polygon([frame.latlon_to_xy([[lat, lon]])[0] for lat, lon in fence.exclusions[0]])
    assert zone.contains(Point(45, 20)) and not zone.contains(Point(0, 20)) and not zone.contains(Point(100, 20))
    assert LineString([(0, 20), (100, 20)]).crosses(zone)
    assert not LineString([(0, 0), *AROUND]).intersects(zone)


async def _connected(url: str) -> MavsdkLink:
    link = MavsdkLink()
    await link.connect(url, timeout_s=20)
    return link


def test_fence_uploads_reads_back_and_clears(udp_port):
    fence = block_fence()
    crossing_and_around(fence)

    async def go(url: str) -> tuple:
        link = await _connected(url)
        try:
            up = await link.upload_fence(fence.items())
            mission = await link.upload(short_mission(AROUND))
            cleared = await link.upload_fence([])
            return up, mission, cleared
        finally:
            await link.close()

    with vehicle(udp_port, SPEED) as v:
        up, mission, cleared = asyncio.run(asyncio.wait_for(go(v.url), 90))
    assert up.verified and up.items == len(fence.inclusion or []) + sum(map(len, fence.exclusions))
    assert mission.verified and cleared.verified and cleared.items == 0


def _driver(messages: list[str], fence: list[FenceItem]) -> FlightDriver:
    driver = FlightDriver(profile=load_profile(), record_dir=None, on_message=messages.append)
    driver.fence = fence
    return driver


async def _run(url: str, driver: FlightDriver, mission) -> tuple[Exception | None, dict]:
    try:
        await driver.connect(url, timeout_s=20)
        try:
            return None, await asyncio.wait_for(driver.run(mission), 90)
        except UserError as exc:
            return exc, driver.summary()
    finally:
        await driver.close()


def test_a_waypoint_inside_an_exclusion_is_refused_by_the_vehicle_at_upload(udp_port, tmp_path):
    # past the ground check (overridden), the vehicle's own verdict: "Geofence violation for
    # waypoint 4" (seq 3 counted from 1, as PX4 does) fails the upload, before any arming
    messages: list[str] = []
    driver = _driver(messages, block_fence().items())
    driver.record_dir, driver.override_fence = tmp_path, True
    with vehicle(udp_port, SPEED) as v:
        error, summary = asyncio.run(asyncio.wait_for(_run(v.url, driver, short_mission(WAYPOINT_INSIDE)), 120))
    assert isinstance(error, MissionRejected), (error, messages)
    assert str(error) == "the vehicle rejected the mission: Geofence violation for waypoint 4"
    assert "vehicle: Geofence violation for waypoint 4" in messages
    assert any(m.startswith("geofence uploaded and verified") for m in messages)
    assert driver.upload_report is None and summary["outcome"] == "the vehicle rejected the mission"
    assert driver.state.mission_state == 1  # NO_MISSION, as PX4 reports a refused mission
    assert not driver.state.armed and not driver.state.flew


def test_the_ground_check_refuses_a_leg_across_an_exclusion_before_upload(udp_port):
    messages: list[str] = []
    driver = _driver(messages, block_fence().items())
    with vehicle(udp_port, SPEED) as v:
        error, summary = asyncio.run(asyncio.wait_for(_run(v.url, driver, short_mission(LEG_ACROSS)), 120))
    assert isinstance(error, MissionRejected), (error, messages)
    text = str(error)
    assert text.startswith("refusing to upload: mission leg from item 3 to item 4 crosses geofence exclusion 1 "
                           "(the obstacle at "), text
    assert "--override-fence" in text and "\n" not in text
    assert not any(m.startswith("geofence uploaded") for m in messages)  # nothing went up
    assert summary["outcome"] == "refused to upload: a mission leg crosses the geofence"


def test_a_start_the_vehicle_refuses_ends_in_one_line_and_a_disarm(udp_port):
    # the infeasible mission sent past the driver's verdict (as it went before the driver
    # waited for one): the start is refused; the driver sees no Mission mode, says the
    # vehicle's last word in one line and disarms (PX4 SITL: tests/px4/test_fence.py)
    messages: list[str] = []
    driver = _driver(messages, [])

    async def go(url: str) -> tuple[Exception | None, dict]:
        await driver.connect(url, timeout_s=20)
        try:
            link, mission = driver._require_link(), short_mission(WAYPOINT_INSIDE)
            await link.upload_fence(block_fence().items())
            driver.upload_report, driver.mission = await link.upload(mission), mission
            try:
                return None, await asyncio.wait_for(driver.fly(), 90)
            except UserError as exc:
                return exc, driver.summary()
        finally:
            await driver.close()

    with vehicle(udp_port, SPEED) as v:
        error, summary = asyncio.run(asyncio.wait_for(go(v.url), 120))
    assert isinstance(error, StartRefused), (error, messages)
    assert str(error) == "refused to start the mission: Switching to Mission is currently not available"
    assert summary["outcome"] == str(error)
    assert not driver.state.armed and not driver.state.flew, (messages, driver.state.landed, driver.state.mode)


def test_a_leg_across_an_exclusion_is_flown_until_the_breach_then_holds(udp_port):
    fence = block_fence()
    crossing_and_around(fence)

    async def go(url: str) -> tuple[list[str], list[ev.FlightMode], list[tuple[float, float]]]:
        link = await _connected(url)
        said: list[str] = []
        modes: list[ev.FlightMode] = []
        track: list[tuple[float, float]] = []
        stream = link.events()
        try:
            await link.upload_fence(fence.items())
            await link.upload(short_mission(LEG_ACROSS, alt_m=15.0))
            await link.arm()
            await link.start()
            loop = asyncio.get_running_loop()
            deadline, held_since = loop.time() + 60.0, None
            async for e in stream:
                if isinstance(e, ev.StatusText):
                    said.append(e.text)
                elif isinstance(e, ev.FlightMode):
                    modes.append(e)
                elif isinstance(e, ev.Position):
                    track.append(tuple(FRAME.latlon_to_xy([[e.lat_deg, e.lon_deg]])[0]))
                breached = "Failsafe activated" in said
                if breached and held_since is None:
                    held_since = loop.time()
                # a few seconds of hold (at SPEED: tens of vehicle seconds), or give up
                if (held_since is not None and loop.time() - held_since > 3.0) or loop.time() > deadline:
                    break
        finally:
            await stream.aclose()
            await link.close()
        return said, modes, track

    with vehicle(udp_port, SPEED) as v:
        said, modes, track = asyncio.run(asyncio.wait_for(go(v.url), 120))
    assert "Geofence: approaching or outside geofence" in said, said
    i = said.index("Geofence: approaching or outside geofence")
    assert said[i + 1] == "Failsafe activated"
    assert modes[-1].mode == "AUTO.LOITER", [m.mode for m in modes]
    # it braked from 8 m/s past the fence edge (x 25 m on this leg), before the block's far
    # side (65 m) and far short of the leg's end (100 m)
    east = max(x for x, _ in track)
    assert 25.0 < east < 65.0, east
    last = track[-20:]
    assert max(x for x, _ in last) - min(x for x, _ in last) < 1.0  # holding


def test_a_fence_the_vehicle_refuses_stops_the_flight_before_the_mission(udp_port):
    # 65 vertices: one more fence item than the vehicle stores, as PX4 (MAV_MISSION_NO_SPACE)
    ring = [(300 * math.cos(2 * math.pi * k / 65), 300 * math.sin(2 * math.pi * k / 65)) for k in range(65)]
    too_big = Fence([tuple(FRAME.xy_to_latlon([xy])[0]) for xy in ring], [])
    messages: list[str] = []
    driver = _driver(messages, too_big.items())
    with vehicle(udp_port, SPEED) as v:
        error, _ = asyncio.run(asyncio.wait_for(_run(v.url, driver, short_mission(AROUND)), 120))
    assert isinstance(error, UserError) and not isinstance(error, CommandRefused)
    text = str(error)
    assert "refused the geofence (TOO_MANY_MISSION_ITEMS: Mission rejected: 65 items, at most 64" in text and "--no-fence" in text and "\n" not in text, text
    assert driver.upload_report is None  # the mission never went up


def test_a_recording_refuses_a_fence(tmp_path: Path):
    link = ReplayLink(tmp_path / "none.tlog")
    with pytest.raises(CommandRefused, match="upload a geofence.*recording"):
        asyncio.run(link.upload_fence(block_fence().items()))


def test_fly_with_a_map_sends_its_fence_and_no_fence_leaves_it_out():
    from gcs.commands.fly import load_flight
    from planner.maps import load_map

    demo = load_map("demo")
    args = argparse.Namespace(mission=None, map="demo", start=demo.takeoff, goal=demo.landing,
                              route="eepp", no_fence=False)
    mission, _, _, fence = load_flight(args, load_profile())
    assert fence and {it.command for it in fence} == {5001, 5002}
    args.no_fence = True
    assert load_flight(args, load_profile())[3] is None


def test_a_new_fence_rechecks_the_stored_mission_a_moment_later(udp_port):
    # as PX4 SITL: a mission stored without a fence is good (MISSION_STATE NOT_STARTED);
    # a fence that puts a waypoint outside it is judged on that mission ~2 vehicle s after
    # the fence's ACK: "Geofence violation for waypoint 4" and NO_MISSION
    messages: list[str] = []
    driver = _driver(messages, [])

    async def go(url: str) -> tuple[int | None, list[str], int | None]:
        await driver.connect(url, timeout_s=20)
        try:
            await driver.upload(short_mission(WAYPOINT_INSIDE))
            good = driver.state.mission_state
            await driver._require_link().upload_fence(block_fence().items())
            said_at_once = [m for m in messages if "Geofence violation" in m]
            for _ in range(100):  # 10 s of wall time at most (the verdict: 1 s at 2x)
                if any("Geofence violation" in m for m in messages) and driver.state.mission_state == 1:
                    break
                await asyncio.sleep(0.1)
            return good, said_at_once, driver.state.mission_state
        finally:
            await driver.close()

    # at 2x, as the PX4 tests run: the fence's read-back (tens of ms) is well inside the 1 s
    with vehicle(udp_port, 2.0) as v:
        good, said_at_once, judged = asyncio.run(asyncio.wait_for(go(v.url), 60))
    assert good == 2 and said_at_once == []  # not with the fence's ACK
    assert "vehicle: Geofence violation for waypoint 4" in messages and judged == 1, messages
