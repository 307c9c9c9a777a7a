"""`eepp fly` and the flight driver refuse to arm a mission the pack cannot fly with the
reserve (the built-in vehicle at --initial-soc 0.3, MAVLink over UDP), unless overridden;
overridden with auto-return, the driver flies home at the point of no return, and the
recording of that flight, read back, says where the point was crossed."""

from __future__ import annotations

import asyncio

import pytest

from battery.pack import PackSpec
from gcs.decision.live import FlightDecision
from gcs.errors import UserError
from gcs.link import events as ev
from gcs.live.driver import FlightDriver
from planner.mission import Mission
from planner.profile import load_profile
from tests.conftest import free_udp_port
from tests.gcs.helpers import (
    blocked_way_home,
    eepp,
    mission_file,
    points_inside_block,
    short_mission,
    vehicle,
)

LEGS = [(0, 300), (300, 300), (300, 0)]


async def _refused(tmp_path) -> tuple[str, list[bool], list[str]]:
    profile = load_profile()
    mission = short_mission(LEGS, alt_m=20.0)
    armed: list[bool] = []
    port = free_udp_port()
    with vehicle(port, 5.0, initial_soc=0.3):
        driver = FlightDriver(profile=profile, record_dir=tmp_path, record_name="nogo",
                              on_event=lambda e: armed.append(e.armed) if isinstance(e, ev.Armed) else None)
        driver.decision = FlightDecision(mission, profile, PackSpec.from_profile_section(profile.pack))
        try:
            await driver.connect(f"udpin://127.0.0.1:{port}", timeout_s=15)
            with pytest.raises(UserError) as err:
                await asyncio.wait_for(driver.run(mission), 60)
            await asyncio.sleep(1.0)  # an arm, had it been sent, would show by now
        finally:
            await driver.close()
    return str(err.value), armed, driver.messages


def test_driver_refuses_to_arm_on_no_go(tmp_path):
    text, armed, messages = asyncio.run(_refused(tmp_path))
    assert text.startswith("refusing to arm: NO-GO") and "--override-no-go" in text
    assert not any(armed), "the vehicle was armed"
    assert any(m.startswith("pre-arm NO-GO") for m in messages)


def test_eepp_fly_refuses_with_one_line(tmp_path):
    path = mission_file(tmp_path, LEGS, alt_m=20.0)
    r = eepp("fly", str(path), "--speed", "5", "--record-dir", str(tmp_path), "--sitl-arg=--initial-soc=0.3",
             timeout=120)
    assert r.returncode == 2, r.stderr
    errors = [line for line in r.stderr.splitlines() if line.startswith("eepp: error:")]
    assert len(errors) == 1 and "refusing to arm: NO-GO" in errors[0], r.stderr
    assert "Traceback" not in r.stderr


async def _auto_return(tmp_path, mission, obstacle_map=None, initial_soc=0.62):
    """Fly `mission` with --auto-return on a pack too weak for it (the NO-GO overridden)."""
    profile = load_profile()
    port = free_udp_port()
    with vehicle(port, 10.0, initial_soc=initial_soc):
        driver = FlightDriver(profile=profile, record_dir=tmp_path, record_name="auto")
        driver.decision = FlightDecision(mission, profile, PackSpec.from_profile_section(profile.pack),
                                         obstacle_map=obstacle_map)
        driver.auto_return = True
        driver.override_no_go = True  # the pack is too weak for the mission: that is the case
        summary = {}
        try:
            await driver.connect(f"udpin://127.0.0.1:{port}", timeout_s=15)
            summary = await asyncio.wait_for(driver.run(mission), 240)
        finally:
            await driver.close(summary)
    return driver, summary


@pytest.fixture(scope="module")
def flown_home(tmp_path_factory) -> tuple[FlightDriver, dict, Mission]:
    """A 500 m mission at 62 %: auto-return turns for home at the point of no return (read
    by the test of the return and by the test of its recording read back)."""
    mission = short_mission([(0, 250), (250, 250)], alt_m=20.0)
    driver, summary = asyncio.run(_auto_return(tmp_path_factory.mktemp("auto"), mission))
    return driver, summary, mission


@pytest.mark.slow
def test_auto_return_flies_home_at_the_point_of_no_return(flown_home):
    from planner.geo import LocalFrame

    driver, summary, mission = flown_home
    assert summary["outcome"].startswith("returned home at the point of no return"), driver.messages
    assert any("point of no return" in m for m in driver.messages)
    # nothing in the way: the straight way home the PNR priced is uploaded, not the vehicle's RTL
    assert any(m.startswith("flying home along the planned way") for m in driver.messages), driver.messages
    # the turn-around priced from this link (its pre-flight upload and start), not the constant
    link = driver.decision.link
    assert link is not None and link.upload_s > 0 and link.items == len(mission.items), driver.messages
    assert any(m.startswith("the way home's turn-around priced from this link") for m in driver.messages)
    s = driver.state
    x, y = LocalFrame(mission.home_lat, mission.home_lon).to_local(s.lat_deg, s.lon_deg)
    assert (x * x + y * y) ** 0.5 < 10.0, "landed away from home"


@pytest.mark.slow
def test_pnr_track_of_a_recorded_flight(flown_home):
    """The point of no return over the recording (gcs.logs.read_flight, its sidecar): the
    track says it was crossed, and where (a pack too weak for the mission)."""
    from gcs.decision.replay import mission_from_sidecar, pnr_track
    from gcs.logs import read_flight

    driver, _, mission = flown_home
    series = read_flight(driver.recording_path)
    assert mission_from_sidecar(series.sidecar).items[-1].command == mission.items[-1].command
    track = pnr_track(series)
    assert len(track.t_s) > 20
    assert track.crossed_at is not None, "a pack this weak crosses the point of no return"
    k = track.crossed.index(True)
    assert all(not c for c in track.crossed[:k])
    assert track.figures()["pnr_crossed"] is True
    with pytest.raises(UserError, match="no mission"):
        mission_from_sidecar({})


def test_eepp_fly_bad_reserve_and_wind_are_one_line(tmp_path):
    path = mission_file(tmp_path, LEGS, alt_m=20.0)
    for opt, value in (("--reserve", "150"), ("--wind", "fast")):
        r = eepp("fly", str(path), opt, value, "--record-dir", str(tmp_path), timeout=60)
        assert r.returncode == 2, r.stderr
        assert r.stderr.strip().splitlines()[-1].startswith(f"eepp: error: {opt} "), r.stderr


@pytest.mark.slow
def test_auto_return_flies_the_replanned_way_home_around_an_obstacle(tmp_path):
    """A block east of home stands between all but the first 25 m of the mission and home: the
    straight line RTL would fly crosses it, so the driver uploads the re-planned way home in
    flight and starts it; the vehicle lands at home and its track never enters the block.
    (At 62 % the point of no return falls 27-44 m into the second leg; from 13 m on the
    straight line home is blocked.)"""
    from planner.geo import LocalFrame

    area, mission = blocked_way_home()
    driver, summary = asyncio.run(_auto_return(tmp_path, mission, obstacle_map=area))
    assert summary["outcome"].startswith("returned home at the point of no return"), driver.messages
    assert any(m.startswith("flying home around the obstacles") for m in driver.messages), driver.messages
    s = driver.state
    x, y = LocalFrame(mission.home_lat, mission.home_lon).to_local(s.lat_deg, s.lon_deg)
    assert (x * x + y * y) ** 0.5 < 10.0, "landed away from home"
    inside = points_inside_block(driver.recording_path)
    assert not inside, f"flew through the block at {inside[:3]}"
