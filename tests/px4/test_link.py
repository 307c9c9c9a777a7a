"""The MAVSDK link against a real PX4 SITL: connect, modes, battery, parameters, every message
type PX4 sends through the decoder, mission upload + read-back of the files a user has, and a
refusal with PX4's own reason. One PX4 for the module; each test its own connection.
"""

from __future__ import annotations

import asyncio
import time
from collections import Counter
from pathlib import Path

import pytest

from gcs.link import CommandRefused
from gcs.link import events as ev
from gcs.link.mavsdk_link import MavsdkLink
from gcs.px4_modes import NAV_STATE_NAMES, PX4_AUTO_SUB_MODES, PX4_MAIN_MODES
from planner.formats import read_mission
from tests.px4.conftest import SPEED
from tests.px4_sitl import BOOTED, Px4Sitl, udp_receive_errors

pytestmark = pytest.mark.px4

DATA = Path(__file__).parent / "data"
KNOWN_MODES = set(NAV_STATE_NAMES.values()) | set(PX4_MAIN_MODES.values()) | {
    f"AUTO.{n}" for n in PX4_AUTO_SUB_MODES.values()}
# What the planner's PX4 time model needs before a flight (issue 11 item 4).
FLIGHT_PARAMETERS = ["MPC_XY_CRUISE", "MPC_ACC_HOR", "MPC_JERK_AUTO", "NAV_ACC_RAD",
                     "MPC_TKO_SPEED", "MPC_LAND_SPEED", "MIS_TAKEOFF_ALT"]


async def _listen(px4: Px4Sitl, seconds: float) -> tuple[MavsdkLink, list[ev.TelemetryEvent], Counter]:
    """Connect, keep every event and count the recorded frames by type for `seconds`."""
    link = MavsdkLink()
    frames: Counter = Counter()
    from pymavlink.dialects.v20 import common as mavlink

    parse = mavlink.MAVLink(None)
    parse.robust_parsing = True

    def count(_wall_us: int, frame: bytes) -> None:
        for m in parse.parse_buffer(frame) or []:
            frames[m.get_type()] += 1

    link.add_frame_listener(count)
    await link.connect(px4.url, timeout_s=30)
    events: list[ev.TelemetryEvent] = []

    async def collect() -> None:
        async for e in link.events():
            events.append(e)

    task = asyncio.create_task(collect())
    await asyncio.sleep(seconds)
    task.cancel()
    await asyncio.gather(task, return_exceptions=True)
    return link, events, frames


def test_connect_modes_battery_parameters_and_no_loss(px4: Px4Sitl) -> None:
    async def scenario():
        errors_before = udp_receive_errors()
        link, events, frames = await _listen(px4, 6.0)
        try:
            params = await link.read_parameters(FLIGHT_PARAMETERS + ["NO_SUCH_PARAM"])
            health = link.decoder.health(time.time(), True)
        finally:
            await link.close()
        return link, events, frames, params, health, udp_receive_errors() - errors_before

    link, events, frames, params, health, kernel_drops = asyncio.run(asyncio.wait_for(scenario(), 120))
    assert link.info is not None and link.info.autopilot == "px4" and link.info.vehicle_type == "quadrotor"
    modes = [e.mode for e in events if isinstance(e, ev.FlightMode)]
    assert modes and set(modes) <= KNOWN_MODES, modes  # PX4's names from gcs.px4_modes
    batteries = [e for e in events if isinstance(e, ev.Battery)]
    assert batteries
    b = batteries[-1]
    assert 14.0 < b.pack_voltage_v < 17.0  # SIH's 4S pack
    assert b.current_a is None  # PX4 SITL has no current sensor: "not measured", not 0 A
    assert [e.armed for e in events if isinstance(e, ev.Armed)] == [False]
    # the parameters the planner's PX4 model needs, with PX4's own values; unknown left out
    assert set(params) == set(FLIGHT_PARAMETERS)
    assert params["MPC_XY_CRUISE"] > 0 and params["NAV_ACC_RAD"] > 0 and params["MPC_LAND_SPEED"] > 0
    # loopback: nothing lost except what the kernel itself dropped on this busy machine
    assert health.received_packets > 1000
    assert health.lost_packets <= kernel_drops, (health, kernel_drops)


def test_every_message_type_px4_sends_is_decoded_or_passed_on_and_recorded(px4: Px4Sitl) -> None:
    async def scenario():
        link, _events, frames = await _listen(px4, 5.0)
        await link.close()
        return link, frames

    link, frames = asyncio.run(asyncio.wait_for(scenario(), 120))
    assert link.decode_errors == {} and link.frame_errors == 0 and link.bad_frames == 0
    # PX4 sends types the decoder has no use for and some pymavlink does not even know:
    # all of them reach the recorder
    assert {"HIGHRES_IMU", "ODOMETRY", "ESTIMATOR_STATUS", "ALTITUDE"} <= set(frames)
    assert any(t.startswith("UNKNOWN_") for t in frames), sorted(frames)
    assert link.decoder.frames_from_vehicle >= sum(n for t, n in frames.items()) * 0.9


MISSIONS = ["demo-spp.plan", "demo-eepp.plan", "demo-spp.waypoints", "demo-eepp.waypoints",
            "qgc-mixed-frames.plan", "mixed-frames.waypoints"]


@pytest.mark.parametrize("name", MISSIONS)
def test_upload_and_read_back_by_meaning(px4: Px4Sitl, demo_missions: Path, name: str) -> None:
    """PX4 hands items back in the *_INT frames, yaw wrapped to [0, 360), the loiter
    cross-track flag as 0/1: the read-back still verifies. Files: both demo routes as the
    planner writes them, a QGroundControl plan (frames 0 and 3, yaw -90, LOITER_TIME), a WPL
    with frames 0/3/5/6 and a DO_CHANGE_SPEED in frame 3 (as Mission Planner writes it)."""
    path = demo_missions / name if name.startswith("demo") else DATA / name
    mission = read_mission(path)
    item_frames: list[int] = []
    from pymavlink.dialects.v20 import common as mavlink

    parse = mavlink.MAVLink(None)

    def downloaded(_wall_us: int, frame: bytes) -> None:
        for m in parse.parse_buffer(frame) or []:
            if m.get_type() == "MISSION_ITEM_INT" and m.get_srcSystem() != 245:
                item_frames.append(m.frame)

    async def scenario():
        link = MavsdkLink()
        link.add_frame_listener(downloaded)
        try:
            await link.connect(px4.url, timeout_s=30)
            return await link.upload(mission)
        finally:
            await link.close()

    report = asyncio.run(asyncio.wait_for(scenario(), 120))
    assert report.verified and report.items > 3
    assert len(item_frames) == report.items
    assert 6 in item_frames and 3 not in item_frames  # compared by meaning, not by number


def test_terrain_frames_are_refused_by_px4_with_its_result(px4: Px4Sitl) -> None:
    """PX4 flies no terrain-relative items (frames 10/11): the user sees PX4's refusal."""
    mission = read_mission(DATA / "terrain-frames.waypoints")

    async def scenario():
        link = MavsdkLink()
        try:
            await link.connect(px4.url, timeout_s=30)
            with pytest.raises(CommandRefused) as refused:
                await link.upload(mission)
            return refused.value
        finally:
            await link.close()

    refused = asyncio.run(asyncio.wait_for(scenario(), 120))
    assert refused.command == "mission upload" and refused.result == "UNSUPPORTED"
    assert "\n" not in str(refused)


def test_a_refused_arm_shows_px4s_result_and_statustext(px4_launcher) -> None:
    """COM_ARMABLE=0 makes PX4 refuse to arm: COMMAND_ACK DENIED plus its STATUSTEXT (which
    PX4 sends in two chunks) reach the user as one line."""
    with Px4Sitl(launcher=px4_launcher, speed=SPEED, params={"COM_ARMABLE": 0}, ready_line=BOOTED) as sitl:
        async def scenario():
            link = MavsdkLink()
            try:
                await link.connect(sitl.url, timeout_s=30)
                # PX4 still settling after boot refuses for that first ("Preflight Fail:
                # heading estimate not stable", seen on a loaded machine): asked again, as an
                # operator would, until the refusal is COM_ARMABLE's (20 tries, 1 s apart)
                for _ in range(20):
                    with pytest.raises(CommandRefused) as refused:
                        await link.arm()
                    if not (refused.value.status_text or "").startswith("Preflight Fail"):
                        break
                    await asyncio.sleep(1.0)
                return refused.value
            finally:
                await link.close()

        refused = asyncio.run(asyncio.wait_for(scenario(), 120))
    assert refused.result == "COMMAND_DENIED"
    assert refused.status_text is not None and refused.status_text.startswith("Arming denied")
    assert refused.status_text.endswith("first"), refused.status_text  # both chunks joined
