"""One mission flown on the built-in vehicle through the flight driver (MAVLink over UDP
through MAVSDK, as the app and `eepp fly` fly), for the tests that need a real flight."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Any

from gcs.live.driver import FlightDriver
from planner.mission import Mission
from planner.profile import VehicleProfile
from tests.conftest import free_udp_port
from tests.gcs.helpers import vehicle


async def fly_builtin(mission: Mission, profile: VehicleProfile, *, decision: Any = None,
                      record_dir: Any = None, record_name: str = "flight",
                      on_event: Callable[[Any], None] | None = None, timeout_s: float = 200.0,
                      vehicle_profile: Any = None, **vehicle_options: Any) -> FlightDriver:
    """Fly `mission` to its end at 10x; the decision (if any) follows the driver's state, as
    `eepp fly` should set it up. Returns the driver (state, messages, recording_path).
    `profile` is the planner's; `vehicle_profile` (a profile file) the one the vehicle flies."""
    port = free_udp_port()
    if vehicle_profile is not None:
        vehicle_options["profile"] = str(vehicle_profile)
    with vehicle(port, 10.0, **vehicle_options):
        record = {"record_dir": record_dir, "record_name": record_name} if record_dir else {"record": False}
        driver = FlightDriver(profile=profile, on_event=on_event, **record)
        if decision is not None:
            driver.decision = decision
            decision.follow(lambda: driver.state)
        summary: dict = {}
        try:
            await driver.connect(f"udpin://127.0.0.1:{port}", timeout_s=15)
            summary = await asyncio.wait_for(driver.run(mission), timeout_s)
        finally:
            await driver.close(summary)
    return driver
