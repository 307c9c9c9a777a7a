"""The pre-arm go / no-go on a real PX4's battery telemetry, which has no current and only
the pack voltage (SIH's battery: 16.2 V at boot, drained on a timer once armed): the demo
mission is GO once the filter has settled, and says its figures are read from the voltage; a
mission far beyond the pack is refused by `eepp fly` before arming, in one line, and PX4
never arms (its own HEARTBEATs, in the recording read back with pymavlink). Neither test
arms, so they share one PX4."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from battery.pack import PackSpec
from gcs.decision.live import FlightDecision
from gcs.live.driver import FlightDriver
from planner.maps import load_map
from planner.mission import Mission
from planner.plan import plan_routes
from planner.profile import load_profile
from tests.gcs.helpers import eepp, mission_file, tlog_frames
from tests.px4_sitl import Px4Sitl

pytestmark = pytest.mark.px4

VOLTAGE_ONLY = "voltage only: the vehicle reports no current and the pack voltage only"
# Lines 400 m north and south, 100 m apart: 4 km at 8 m/s, over 8 minutes and 20 Wh of
# flight, against the usable 22 Wh of a pack the filter reads at about 79 % +-11 %
ZIGZAG = [(100 * (i + j), 400 * (1 - i % 2)) for i in range(8) for j in (0, 1)]


async def _pre_arm_on(px4: Px4Sitl, mission: Mission, tmp_path: Path):
    profile = load_profile()
    driver = FlightDriver(profile=profile, record_dir=tmp_path, record_name="px4-pre-arm")
    decision = FlightDecision(mission, profile, PackSpec.from_profile_section(profile.pack))
    try:
        await driver.connect(px4.url, timeout_s=30)
        pack = await driver.settled_pack()
        assert driver.estimator.settled, f"{driver.estimator.samples} battery samples from PX4"
        return decision.pre_arm(pack), pack.estimate
    finally:
        await driver.close()


def test_the_demo_mission_is_go_on_px4_and_says_it_is_voltage_only(px4: Px4Sitl, tmp_path: Path) -> None:
    demo = load_map("demo")
    profile = load_profile()
    mission = Mission.from_route(plan_routes(demo, demo.takeoff, demo.landing, profile).eepp, profile)
    d, estimate = asyncio.run(asyncio.wait_for(_pre_arm_on(px4, mission, tmp_path), 90))
    assert estimate.current_mode == "voltage_only" and estimate.mode == "pack_voltage_only"
    assert d.go, d.reason
    assert d.reason.startswith("GO: needs at most") and VOLTAGE_ONLY in d.reason, d.reason
    assert d.usable.source == "filter" and d.usable.lower_j < d.usable.energy_j


def test_eepp_fly_refuses_a_mission_beyond_the_pack_before_px4_arms(px4: Px4Sitl, tmp_path: Path) -> None:
    path = mission_file(tmp_path, ZIGZAG, alt_m=20.0, home=px4.home)
    r = eepp("fly", str(path), "--connect", px4.url, "--record-dir", str(tmp_path), timeout=180)
    assert r.returncode == 2, r.stderr
    errors = [line for line in r.stderr.splitlines() if line.startswith("eepp: error:")]
    assert len(errors) == 1, r.stderr
    assert errors[0].startswith("eepp: error: refusing to arm: NO-GO: needs up to"), errors[0]
    assert VOLTAGE_ONLY in errors[0] and "--override-no-go" in errors[0], errors[0]
    assert "Traceback" not in r.stderr
    # PX4 SITL instance I is system I + 1: its HEARTBEATs are the autopilot's, whatever its id
    heartbeats = [m for m in tlog_frames(next(tmp_path.glob("*.tlog")), sysid=None)
                  if m.get_type() == "HEARTBEAT" and m.autopilot == mavlink.MAV_AUTOPILOT_PX4]
    assert len(heartbeats) > 3, "PX4 was not heard"
    assert not any(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED for m in heartbeats), "PX4 armed"
