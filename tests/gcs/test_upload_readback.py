"""A mission the vehicle ACCEPTS and then does not hold: PX4 SITL did it once under load (its
read-back held 0 items of 6, right after the fence's upload; the cause in PX4 is not known).
The built-in vehicle does it on demand (`--forget-mission N`): the link uploads once more
when the read-back differs, and says so; a second difference fails the upload."""

from __future__ import annotations

import asyncio

import pytest

from gcs.link import LinkError
from gcs.live.driver import FlightDriver
from planner.profile import load_profile
from tests.gcs.helpers import short_mission, vehicle

pytestmark = pytest.mark.slow


def test_a_forgotten_mission_is_uploaded_again_and_a_second_miss_fails(udp_port):
    mission = short_mission([(0, 40), (40, 40)])
    messages: list[str] = []
    driver = FlightDriver(profile=load_profile(), record=False, on_message=messages.append)

    async def scenario() -> tuple[str, object]:
        await driver.connect(f"udpin://127.0.0.1:{udp_port}", timeout_s=20)
        try:
            with pytest.raises(LinkError) as failed:  # forgotten twice: not verified
                await driver.upload(mission)
            report = await driver.upload(mission)  # forgotten once, then held
            return str(failed.value), report
        finally:
            await driver.close()

    with vehicle(udp_port, 5.0, forget_mission=3):
        error, report = asyncio.run(asyncio.wait_for(scenario(), 120))
    n = len(mission.items)
    assert error == f"mission read-back differs from the upload: vehicle holds 0 items, {n} were uploaded"
    assert report.verified and report.items == n
    assert report.mismatches == [f"vehicle holds 0 items, {n} were uploaded"]
    said = [m for m in messages if "read-back" in m]
    assert said == [f"the vehicle's first read-back differed (vehicle holds 0 items, {n} were uploaded): "
                    "uploaded again"], messages
    assert driver.upload_report is report
