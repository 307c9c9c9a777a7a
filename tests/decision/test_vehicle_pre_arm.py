"""The go / no-go on the built-in vehicle's own battery telemetry (MAVLink over UDP through
MavsdkLink, via the flight driver's event hook): a short mission is NO-GO for a pack at
30 % SOC and GO for a charged one; the vehicle is never armed here.

The driver's own refusal to arm (`eepp fly` without `--override-no-go`) is not wired yet:
this checks the decision on real telemetry, before that call would be made.
"""

from __future__ import annotations

import asyncio

import pytest

from battery.estimator import PackEstimator
from battery.pack import PackSpec
from gcs.decision.live import FlightDecision
from gcs.link import events as ev
from gcs.live import measurement_from_battery
from gcs.live.driver import FlightDriver
from planner.profile import load_profile
from tests.conftest import free_udp_port
from tests.gcs.helpers import short_mission, vehicle

BATTERY_SAMPLES = 5


async def _judge(initial_soc: float, tmp_path) -> tuple[str, bool, bool]:
    profile = load_profile()
    spec = PackSpec.from_profile_section(profile.pack)
    mission = short_mission([(0, 300), (300, 300), (300, 0)], alt_m=20.0)
    est = PackEstimator(spec)
    seen = asyncio.Event()
    count = [0]

    def on_event(e: ev.TelemetryEvent) -> None:
        if isinstance(e, ev.Battery):
            m = measurement_from_battery(e, spec)
            if m is not None:
                est.update(m)
                count[0] += 1
                if count[0] >= BATTERY_SAMPLES:
                    seen.set()

    port = free_udp_port()
    with vehicle(port, 5.0, initial_soc=initial_soc):
        driver = FlightDriver(profile=profile, record=False, on_event=on_event)
        try:
            await driver.connect(f"udpin://127.0.0.1:{port}", timeout_s=15)
            await driver.upload(mission)
            await asyncio.wait_for(seen.wait(), timeout=30)
            decision = FlightDecision(mission, profile, spec).pre_arm(est)
            armed = bool(driver.state.armed)
        finally:
            await driver.close()
    return decision.reason, decision.go, armed


@pytest.mark.parametrize("soc, go", [(0.3, False), (1.0, True)])
def test_pre_arm_verdict_on_the_vehicle_telemetry(soc, go, tmp_path):
    reason, verdict, armed = asyncio.run(_judge(soc, tmp_path))
    assert verdict is go, reason
    assert reason.startswith("GO" if go else "NO-GO")
    assert armed is False
