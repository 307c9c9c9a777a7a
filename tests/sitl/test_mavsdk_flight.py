"""The built-in vehicle seen through MAVSDK 4.x, exactly as the app talks to PX4.

Every test that arms starts its own vehicle process on its own UDP port (tests/vehicle.py);
the tests that only look and transfer missions on the ground share one (each upload replaces
the vehicle's mission; none arms or changes its mode). All run it faster than real time;
every wait is bounded.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Iterator

import pytest
from mavsdk.asyncio.plugins.action import ActionAsync, ActionError
from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync, MissionRawError, MissionRawResult
from mavsdk.asyncio.plugins.telemetry import FlightMode, LandedState, TelemetryAsync

from tests.sitl.client import HOME, autopilot, first, raw_mission, same_items, zigzag
from tests.vehicle import VehicleProcess, free_udp_port, running_vehicle

pytestmark = pytest.mark.timeout(90)


@pytest.fixture(scope="class")
def on_the_ground() -> Iterator[VehicleProcess]:
    """One vehicle for TestOnTheGround, each test connecting its own MAVSDK to it in turn (a
    class, not the module: an idle vehicle at 10x left running beside the flights costs CPU)."""
    with running_vehicle(speed=10) as v:
        yield v


class TestOnTheGround:
    """Looked at and given missions on the ground, never armed: one vehicle for all."""

    async def test_discovered_as_a_px4_quadrotor_holding_with_health_ok(self, on_the_ground: VehicleProcess):
        async with autopilot(on_the_ground.url) as system:
            tel = TelemetryAsync(system)
            mode = await first(tel.subscribe_flight_mode(), lambda m: True, 5)
            assert mode == FlightMode.HOLD
            health = await first(tel.subscribe_health(), lambda h: h.is_global_position_ok and h.is_home_position_ok, 10)
            assert health.is_armable
            home = await first(tel.subscribe_home(), lambda h: True, 5)
            assert home.latitude_deg == pytest.approx(HOME[0], abs=1e-7)
            assert home.absolute_altitude_m == pytest.approx(HOME[2], abs=0.01)

    async def test_twenty_waypoints_round_trip_with_mission_raw(self, on_the_ground: VehicleProcess):
        items = raw_mission(zigzag(20), takeoff=False, land=False)
        assert len(items) == 20
        async with autopilot(on_the_ground.url) as system:
            raw = MissionRawAsync(system)
            await raw.upload_mission(items)
            assert same_items(await raw.download_mission(), items)

    async def test_twenty_waypoints_round_trip_with_the_mission_plugin(self, on_the_ground: VehicleProcess):
        points = zigzag(20)
        plan = MissionPlan([
            MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=15.0, speed_m_s=4.0,
                        is_fly_through=True, gimbal_pitch_deg=math.nan, gimbal_yaw_deg=math.nan,
                        camera_action=MissionItem.CameraAction.NONE, loiter_time_s=math.nan,
                        camera_photo_interval_s=math.nan, acceptance_radius_m=2.0, yaw_deg=math.nan,
                        camera_photo_distance_m=math.nan, vehicle_action=MissionItem.VehicleAction.NONE)
            for lat, lon in points])
        async with autopilot(on_the_ground.url) as system:
            mission = MissionAsync(system)
            await mission.upload_mission(plan)
            back = await mission.download_mission()
            got = back.mission_items
            assert len(got) == 20
            for want, have in zip(plan.mission_items, got, strict=True):
                assert have.latitude_deg == pytest.approx(want.latitude_deg, abs=1e-7)
                assert have.longitude_deg == pytest.approx(want.longitude_deg, abs=1e-7)
                assert have.relative_altitude_m == pytest.approx(15.0, abs=1e-3)
                assert have.speed_m_s == pytest.approx(4.0, abs=1e-3)
            # The plugin sent NAV_WAYPOINT + DO_CHANGE_SPEED pairs: 40 raw items on board.
            assert len(await MissionRawAsync(system).download_mission()) == 40


@pytest.mark.slow
async def test_flies_a_mission_to_completion_lands_and_disarms():
    items = raw_mission(zigzag(5, leg_m=15.0), alt_m=8.0)
    with running_vehicle(speed=20) as v:
        async with autopilot(v.url) as system:
            raw, action, tel = MissionRawAsync(system), ActionAsync(system), TelemetryAsync(system)
            await first(tel.subscribe_health(), lambda h: h.is_armable, 10)
            await raw.upload_mission(items)
            await action.arm()
            await raw.start_mission()
            await first(tel.subscribe_in_air(), bool, 10)
            progress = await first(raw.subscribe_mission_progress(),
                                   lambda p: p.current == p.total == len(items), 40)
            assert progress.total == len(items)
            await first(tel.subscribe_armed(), lambda armed: not armed, 20)
            assert await first(tel.subscribe_landed_state(), lambda s: True, 5) == LandedState.ON_GROUND
            assert await raw.is_mission_finished()
            pos = await first(tel.subscribe_position(), lambda p: True, 5)
            lat, lon = items[-1].x * 1e-7, items[-1].y * 1e-7
            assert pos.latitude_deg == pytest.approx(lat, abs=2.5 / 111_200)
            assert pos.longitude_deg == pytest.approx(lon, abs=2.5 / 75_000)


@pytest.mark.slow
async def test_hold_stops_mid_mission_and_rtl_brings_it_home():
    items = raw_mission(zigzag(12, leg_m=25.0), alt_m=10.0, land=False)
    with running_vehicle(speed=20) as v:
        async with autopilot(v.url) as system:
            raw, action, tel = MissionRawAsync(system), ActionAsync(system), TelemetryAsync(system)
            await first(tel.subscribe_health(), lambda h: h.is_armable, 10)
            await action.set_return_to_launch_altitude(15.0)  # PARAM_SET RTL_RETURN_ALT
            assert await action.get_return_to_launch_altitude() == pytest.approx(15.0)
            await raw.upload_mission(items)
            await action.arm()
            await raw.start_mission()
            await first(raw.subscribe_mission_progress(), lambda p: p.current >= 3, 40)
            await action.hold()
            assert await first(tel.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD, 5) == FlightMode.HOLD
            still = await first(tel.subscribe_velocity_ned(),
                                lambda vel: math.hypot(vel.north_m_s, vel.east_m_s) < 0.2, 20)
            assert math.hypot(still.north_m_s, still.east_m_s) < 0.2
            held = (await raw.mission_progress()).current
            assert 3 <= held < len(items)
            await raw.set_current_mission_item(held + 2)  # skip ahead while holding
            await asyncio.sleep(0.5)
            assert (await raw.mission_progress()).current == held + 2
            await action.return_to_launch()
            assert await first(tel.subscribe_flight_mode(),
                               lambda m: m == FlightMode.RETURN_TO_LAUNCH, 5) == FlightMode.RETURN_TO_LAUNCH
            await first(tel.subscribe_armed(), lambda armed: not armed, 60)
            pos = await first(tel.subscribe_position(), lambda p: True, 5)
            assert pos.latitude_deg == pytest.approx(HOME[0], abs=2.0 / 111_200)
            assert pos.longitude_deg == pytest.approx(HOME[1], abs=2.0 / 75_000)
            assert pos.relative_altitude_m == pytest.approx(0.0, abs=0.3)


async def test_upload_completes_under_twenty_percent_packet_loss():
    items = raw_mission(zigzag(20), takeoff=False, land=False)
    with running_vehicle(speed=5, loss=0.2, seed=3) as v:
        async with autopilot(v.url, timeout_s=15) as system:
            raw = MissionRawAsync(system)
            try:
                await raw.upload_mission(items)  # the vehicle re-requests what is lost: first try
            except MissionRawError as exc:
                pytest.fail(f"upload under 20 % loss: {exc.result.name}\n{v.stderr}")
            # A download is driven by the client alone (MAVSDK gives up after a few lost
            # exchanges in a row), so a ground station retries it on a lossy link.
            for attempt in range(6):
                try:
                    down = await raw.download_mission()
                    break
                except MissionRawError as exc:
                    assert exc.result == MissionRawResult.TIMEOUT and attempt < 5, f"download: {exc}"
            assert same_items(down, items)


async def test_arming_refused_with_a_reason_on_a_low_battery():
    with running_vehicle(speed=10, initial_soc=0.10) as v:
        async with autopilot(v.url) as system:
            action, tel = ActionAsync(system), TelemetryAsync(system)
            await first(tel.subscribe_health(), lambda h: h.is_global_position_ok, 10)
            denied = asyncio.create_task(first(tel.subscribe_status_text(), lambda s: "Arming denied" in s.text, 5))
            await asyncio.sleep(0.3)  # the subscription starts when the generator is first awaited
            with pytest.raises(ActionError):
                await action.arm()
            text = await denied
            assert "low battery" in text.text
            assert not await first(tel.subscribe_armed(), lambda a: True, 5)


async def test_two_mavsdk_ground_stations_at_once():
    """One station flies, another (on its own --connect port) watches the same flight."""
    watcher_port = free_udp_port()
    items = raw_mission(zigzag(2, leg_m=10.0), alt_m=5.0)
    with running_vehicle(speed=20, connect=[f"udpout://127.0.0.1:{watcher_port}"]) as v:
        async with autopilot(v.url) as pilot, autopilot(f"udpin://127.0.0.1:{watcher_port}") as watcher:
            raw, action = MissionRawAsync(pilot), ActionAsync(pilot)
            await first(TelemetryAsync(pilot).subscribe_health(), lambda h: h.is_armable, 10)
            await raw.upload_mission(items)
            assert same_items(await MissionRawAsync(watcher).download_mission(), items)
            seen_in_air = asyncio.create_task(first(TelemetryAsync(watcher).subscribe_in_air(), bool, 30))
            await asyncio.sleep(0.2)
            await action.arm()
            await raw.start_mission()
            assert await seen_in_air
            await first(TelemetryAsync(watcher).subscribe_armed(), lambda armed: not armed, 30)
