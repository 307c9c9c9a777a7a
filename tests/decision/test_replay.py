"""The point of no return over a recorded flight: a mission flown on the built-in vehicle
(MAVLink over UDP, the flight driver, recorded to a .tlog with its sidecar) with a pack too
weak for it; read back with gcs.logs.read_flight, the PNR track says it was crossed, and
where."""

from __future__ import annotations

import asyncio

import pytest

from gcs.decision.replay import mission_from_sidecar, pnr_track
from gcs.errors import UserError
from gcs.live.driver import FlightDriver
from gcs.logs import read_flight
from planner.profile import load_profile
from tests.conftest import free_udp_port
from tests.gcs.helpers import short_mission, vehicle

pytestmark = pytest.mark.slow


async def _fly(tmp, initial_soc: float):
    profile = load_profile()
    mission = short_mission([(0, 250), (250, 250)], alt_m=20.0)
    port = free_udp_port()
    with vehicle(port, 10.0, initial_soc=initial_soc):
        driver = FlightDriver(profile=profile, record_dir=tmp, record_name="pnr")
        summary = {}
        try:
            await driver.connect(f"udpin://127.0.0.1:{port}", timeout_s=15)
            summary = await asyncio.wait_for(driver.run(mission), 150)
        finally:
            await driver.close(summary)
    return driver.recording_path, mission


def test_pnr_track_of_a_recorded_flight(tmp_path):
    path, mission = asyncio.run(_fly(tmp_path, 0.62))
    series = read_flight(path)
    assert mission_from_sidecar(series.sidecar).items[-1].command == mission.items[-1].command
    track = pnr_track(series)
    assert len(track.t_s) > 20
    assert track.crossed_at is not None, "a pack this weak crosses the point of no return"
    k = track.crossed.index(True)
    assert all(not c for c in track.crossed[:k])
    assert track.figures()["pnr_crossed"] is True
    with pytest.raises(UserError, match="no mission"):
        mission_from_sidecar({})
