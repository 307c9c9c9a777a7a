"""Mission files: WPL and .plan round trips, MAVSDK's and pymavlink's readers, atomic writes."""

from __future__ import annotations

import asyncio
import json
import math
import os
import stat
import threading
import time

import numpy as np
import pytest

from planner.errors import PlanError
from planner.formats import read_mission, read_plan, read_wpl, write_plan, write_wpl
from planner.formats.atomic import atomic_write_text
from planner.maps import load_map
from planner.mission import DO_CHANGE_SPEED, NAV_LAND, NAV_TAKEOFF, NAV_WAYPOINT, Mission
from planner.plan import plan_routes
from planner.profile import load_profile

PROFILE = load_profile()


@pytest.fixture(scope="module")
def mission() -> Mission:
    m = load_map("demo")
    result = plan_routes(m, m.takeoff, m.landing, PROFILE)
    return Mission.from_route(result.eepp, PROFILE, home_alt_m=12.5, name="eepp")


def _same(a: Mission, b: Mission, coord_tol: float = 1e-9) -> None:
    assert (a.home_lat, a.home_lon) == pytest.approx((b.home_lat, b.home_lon), abs=coord_tol)
    assert a.home_alt_m == pytest.approx(b.home_alt_m)
    assert len(a.items) == len(b.items)
    for x, y in zip(a.items, b.items, strict=True):
        assert (x.command, x.frame, x.autocontinue) == (y.command, y.frame, y.autocontinue)
        assert np.allclose(x.params, y.params, equal_nan=True)
        assert (x.lat, x.lon) == pytest.approx((y.lat, y.lon), abs=coord_tol)
        assert x.alt == pytest.approx(y.alt)


def test_mission_shape(mission):
    cmds = [it.command for it in mission.items]
    assert cmds[0] == NAV_TAKEOFF and cmds[1] == DO_CHANGE_SPEED and cmds[-1] == NAV_LAND
    assert set(cmds[2:-1]) == {NAV_WAYPOINT}
    assert mission.items[0].alt == PROFILE.flight.cruise_alt_m
    assert mission.items[1].params[1] == PROFILE.flight.v_max_mps
    assert mission.cruise_speed_mps(1.0) == PROFILE.flight.v_max_mps


def test_wpl_round_trip_and_layout(mission, tmp_path):
    path = write_wpl(mission, tmp_path / "m.waypoints")
    raw = path.read_bytes().decode()
    lines = raw.split("\n")
    assert lines[0] == "QGC WPL 110"
    for line in lines[1:-1]:
        fields = line.split("\t")
        assert len(fields) == 12
        assert len(fields[8].split(".")[1]) >= 7 and len(fields[9].split(".")[1]) >= 7
    assert lines[1].split("\t")[:4] == ["0", "1", "0", "16"]  # home row
    back = read_wpl(path)
    _same(mission, back, coord_tol=1e-8)
    _same(read_mission(path), back)


def test_plan_round_trip_with_geofence(mission, tmp_path):
    fence = [[(35.0540, 126.7205), (35.0541, 126.7206), (35.0540, 126.7207)]]
    path = write_plan(mission, tmp_path / "m.plan", exclusion_polygons=fence, cruise_speed_mps=5.0)
    doc = json.loads(path.read_text())
    assert (doc["fileType"], doc["version"], doc["mission"]["version"], doc["geoFence"]["version"],
            doc["rallyPoints"]["version"]) == ("Plan", 1, 2, 2, 2)
    assert doc["geoFence"]["polygons"][0]["inclusion"] is False
    assert doc["geoFence"]["polygons"][0]["polygon"][0] == [35.0540, 126.7205]
    _same(mission, read_plan(path))
    _same(mission, read_mission(path))


def test_pymavlink_mavwp_reads_our_wpl(mission, tmp_path):
    from pymavlink import mavwp

    path = write_wpl(mission, tmp_path / "m.waypoints")
    loader = mavwp.MAVWPLoader()
    n = loader.load(str(path))
    assert n == len(mission.items) + 1
    home = loader.wp(0)
    assert (home.x, home.y) == pytest.approx((mission.home_lat, mission.home_lon), abs=1e-8)
    for i, it in enumerate(mission.items, start=1):
        wp = loader.wp(i)
        assert wp.command == it.command
        assert (wp.x, wp.y, wp.z) == pytest.approx((it.lat, it.lon, it.alt), abs=1e-7)


def _heartbeats(port: int, stop: threading.Event) -> None:
    """A minimal MAVLink peer: only heartbeats, so MAVSDK creates a System for it."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
    deadline = time.monotonic() + 20.0
    while not stop.is_set() and time.monotonic() < deadline:
        conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_QUADROTOR, mavutil.mavlink.MAV_AUTOPILOT_PX4, 0, 0, 0)
        stop.wait(0.2)
    conn.close()


async def test_mavsdk_importers_read_our_files(mission, tmp_path, udp_port):
    """MAVSDK's importers need a System, so a pymavlink peer sends heartbeats on 127.0.0.1."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync

    wpl = str(write_wpl(mission, tmp_path / "m.waypoints"))
    plan = str(write_plan(mission, tmp_path / "m.plan",
                          exclusion_polygons=[[(35.054, 126.7205), (35.0541, 126.7206), (35.054, 126.7207)]]))
    stop = threading.Event()
    peer = threading.Thread(target=_heartbeats, args=(udp_port, stop), daemon=True)
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    try:
        async with Mavsdk(cfg) as mavsdk:
            await mavsdk.add_any_connection(f"udpin://127.0.0.1:{udp_port}")
            peer.start()
            system = await mavsdk.first_autopilot(timeout_s=10.0)
            assert system is not None, "no heartbeat seen on 127.0.0.1"
            raw = MissionRawAsync(system)
            from_wpl = (await asyncio.wait_for(raw.import_mission_planner_mission(wpl), 10)).mission_items
            from_plan = (await asyncio.wait_for(raw.import_qgroundcontrol_mission(plan), 10)).mission_items
    finally:
        stop.set()
        if peer.is_alive():
            peer.join(5)
    # The WPL import keeps row 0 (home) as item 0; the .plan import has only the items.
    assert len(from_wpl) == len(mission.items) + 1
    assert len(from_plan) == len(mission.items)
    for items in (from_wpl[1:], from_plan):
        for got, want in zip(items, mission.items, strict=True):
            assert got.command == want.command
            if want.command in (NAV_WAYPOINT, NAV_TAKEOFF, NAV_LAND):
                # MAVLink's integer 1e-7 degrees (about 1 cm); the importer may round either way
                assert abs(got.x - want.lat * 1e7) <= 1 and abs(got.y - want.lon * 1e7) <= 1
                assert got.z == pytest.approx(want.alt)
    assert abs(from_wpl[0].x - mission.home_lat * 1e7) <= 1


def test_atomic_write_leaves_no_partial_file(tmp_path):
    target = tmp_path / "x.txt"

    class Boom:
        def __str__(self):
            raise RuntimeError("boom")

    with pytest.raises(TypeError):
        atomic_write_text(target, Boom())  # type: ignore[arg-type]
    assert list(tmp_path.iterdir()) == []
    atomic_write_text(target, "old")
    with pytest.raises(TypeError):
        atomic_write_text(target, 42)  # type: ignore[arg-type]
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["x.txt"]


@pytest.mark.parametrize(
    "text, message",
    [
        ("hello\n", "not a QGC WPL file"),
        ("QGC WPL 120\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n", "version 120"),
        ("QGC WPL 110\n0 1 0 16 0 0 0 0 1 2 3 1\n", "line 2: 1 tab-separated fields"),
        ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n1\t0\t3\t16\t0\t0\t0\t0\t95\t2\t3\t1\n", "line 3: latitude 95"),
        ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\tx\t2\t3\t1\n", "line 2: not a number"),
    ],
)
def test_bad_wpl(tmp_path, text, message):
    path = tmp_path / "bad.waypoints"
    path.write_text(text)
    with pytest.raises(PlanError, match=message):
        read_wpl(path)


def test_bad_plan(tmp_path):
    path = tmp_path / "bad.plan"
    path.write_text("{not json")
    with pytest.raises(PlanError, match="not valid JSON"):
        read_plan(path)
    path.write_text(json.dumps({"fileType": "Plan", "mission": {"items": [{"type": "ComplexItem"}],
                                                                 "plannedHomePosition": [1, 2, 3]}}))
    with pytest.raises(PlanError, match="item 1: ComplexItem"):
        read_plan(path)


def test_nan_params_written_as_null(mission, tmp_path):
    doc = json.loads(write_plan(mission, tmp_path / "m.plan").read_text())
    assert doc["mission"]["items"][0]["params"][3] is None
    assert math.isnan(read_plan(tmp_path / "m.plan").items[0].params[3])


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_atomic_files_get_the_umask_mode_not_0600(tmp_path, umask):
    from planner.formats.atomic import atomic_write_bytes, atomic_write_with

    old = os.umask(umask)
    try:
        a = atomic_write_text(tmp_path / "a.txt", "x")
        b = atomic_write_bytes(tmp_path / "b.bin", b"x")
        c = atomic_write_with(tmp_path / "c.bin", lambda p: p.write_bytes(b"y"))
    finally:
        os.umask(old)
    for path in (a, b, c):
        assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask, path
    assert c.read_bytes() == b"y"


def test_atomic_set_is_all_or_nothing(tmp_path):
    from planner.formats.atomic import atomic_set

    (tmp_path / "f.txt").mkdir()  # the last file of the set cannot be written
    with pytest.raises(PlanError, match="f.txt: is a folder"):
        with atomic_set():
            for name in "abcde":
                atomic_write_text(tmp_path / f"{name}.txt", name)
            atomic_write_text(tmp_path / "f.txt", "f")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.txt"]  # no file, no temporary
    with pytest.raises(KeyboardInterrupt):
        with atomic_set():
            atomic_write_text(tmp_path / "a.txt", "a")
            raise KeyboardInterrupt
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.txt"]
    with atomic_set():
        atomic_write_text(tmp_path / "a.txt", "a")
        atomic_write_text(tmp_path / "b.txt", "b")
        assert not (tmp_path / "a.txt").exists()  # staged until the set is complete
    assert (tmp_path / "a.txt").read_text() + (tmp_path / "b.txt").read_text() == "ab"


def test_atomic_write_says_which_folder_is_wrong(tmp_path):
    (tmp_path / "file").write_text("")
    with pytest.raises(PlanError, match=r"file: is a file, not a folder \(writing x.txt\)"):
        atomic_write_text(tmp_path / "file" / "x.txt", "x")
    with pytest.raises(PlanError, match="no such folder"):
        atomic_write_text(tmp_path / "nope" / "x.txt", "x")
