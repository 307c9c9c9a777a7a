"""Battery telemetry as a ground station receives it: per-cell, PX4-SITL style, failsafes."""

from __future__ import annotations

import asyncio
import json

import pytest
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync

from tests.sitl.client import autopilot, first, raw_mission, zigzag
from tests.vehicle import running_vehicle

pytestmark = pytest.mark.timeout(90)


def fields(message) -> dict:
    return json.loads(message.fields_json)


async def test_per_cell_battery_status_through_mavlink_direct_in_hover():
    with running_vehicle(speed=10) as v:
        async with autopilot(v.url) as system:
            direct, action, tel = MavlinkDirectAsync(system), ActionAsync(system), TelemetryAsync(system)
            idle = fields(await first(direct.subscribe_message("BATTERY_STATUS"), lambda m: True, 5))
            cells = idle["voltages"][:4]
            assert all(3900 < mv < 4250 for mv in cells), cells  # a full 4S pack, per cell in mV
            assert idle["voltages"][4:] == [65535] * 6
            assert 0 <= idle["current_battery"] < 100  # avionics only: well under 1 A (cA)
            assert 95 <= idle["battery_remaining"] <= 100
            await first(tel.subscribe_health(), lambda h: h.is_armable, 10)
            await action.arm()
            await action.takeoff()
            await first(tel.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD, 20)
            # PX4 ends a take-off within NAV_MC_ALT_RAD of its altitude, still braking the climb
            # (less thrust than hover): let it settle (0.5 s here is 5 s of vehicle time)
            await asyncio.sleep(0.5)
            hover = fields(await first(direct.subscribe_message("BATTERY_STATUS"), lambda m: True, 5))
            amps = hover["current_battery"] / 100.0
            assert 8.6 < amps < 14.5  # the profile's 145-215 W hover band on a 14.8-16.8 V pack
            assert sum(hover["voltages"][:4]) < sum(cells)  # sag under load
            assert hover["current_consumed"] > 0 and hover["energy_consumed"] >= 0
            await action.land()
            await first(tel.subscribe_armed(), lambda armed: not armed, 30)


async def test_px4sitl_battery_reports_what_px4_sitl_sends():
    with running_vehicle(speed=10, battery="px4sitl", battery_rate=5) as v:
        async with autopilot(v.url) as system:
            direct, action, tel = MavlinkDirectAsync(system), ActionAsync(system), TelemetryAsync(system)
            full = fields(await first(direct.subscribe_message("BATTERY_STATUS"), lambda m: True, 5))
            assert full["voltages"] == [16200] + [65535] * 9  # the whole pack in slot 0
            assert full["current_battery"] == -100 and full["energy_consumed"] == -1  # -1 A, as PX4 SITL
            assert full["current_consumed"] <= 0
            assert full["battery_remaining"] == 100 and full["temperature"] == 32767
            await first(tel.subscribe_health(), lambda h: h.is_armable, 10)
            await action.arm()
            await action.takeoff()
            drained = fields(await first(direct.subscribe_message("BATTERY_STATUS"),
                                         lambda m: fields(m)["battery_remaining"] <= 90, 15))
            v_expected = 4 * (3.6 + drained["battery_remaining"] / 100 * (4.05 - 3.6)) * 1000
            assert drained["voltages"][0] == pytest.approx(v_expected, abs=25)  # linear in remaining
            await action.land()
            await first(tel.subscribe_armed(), lambda armed: not armed, 30)
            back = fields(await first(direct.subscribe_message("BATTERY_STATUS"),
                                      lambda m: fields(m)["battery_remaining"] == 100, 5))
            assert back["voltages"][0] == 16200  # snaps back to full on disarm


@pytest.mark.slow
async def test_battery_failsafe_returns_then_lands_a_nearly_empty_pack():
    items = raw_mission(zigzag(30, leg_m=30.0), alt_m=10.0, land=False)
    with running_vehicle(speed=30, initial_soc=0.16, param=["RTL_RETURN_ALT=12"]) as v:
        async with autopilot(v.url) as system:
            raw, action, tel = MissionRawAsync(system), ActionAsync(system), TelemetryAsync(system)
            texts: list[str] = []

            async def collect():
                async for s in tel.subscribe_status_text():
                    texts.append(s.text)

            collector = asyncio.create_task(collect())
            await first(tel.subscribe_health(), lambda h: h.is_armable, 10)
            await raw.upload_mission(items)
            await action.arm()
            await raw.start_mission()
            await first(tel.subscribe_flight_mode(), lambda m: m == FlightMode.RETURN_TO_LAUNCH, 40)
            await first(tel.subscribe_armed(), lambda armed: not armed, 40)
            collector.cancel()
            low = [i for i, t in enumerate(texts) if t.startswith("Low battery")]
            critical = [i for i, t in enumerate(texts) if t.startswith("Critical battery level! Executing RTL")]
            assert low and critical and low[0] < critical[0], texts
            assert any("Disarmed by landing" in t for t in texts), texts
            pos = await first(tel.subscribe_position(), lambda p: True, 5)
            assert pos.relative_altitude_m == pytest.approx(0.0, abs=0.3)
