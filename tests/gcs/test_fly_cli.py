"""`eepp fly` as the operator runs it, against the built-in vehicle over UDP on 127.0.0.1."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from gcs.link.decode import px4_mode_name
from tests.conftest import free_udp_port
from tests.gcs.helpers import (
    assert_every_frame_between,
    eepp,
    mission_file,
    read_truth,
    tlog_frames,
    vehicle,
)
from tests.gcs.relay import UdpRelay

SPEED = 8.0


@pytest.fixture(autouse=True)
def _own_data_folder(tmp_path, monkeypatch):
    """Every `eepp fly` here keeps its per-user data (the logbook) in tmp, never the user's."""
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))


@pytest.mark.slow
def test_full_mission_flown_and_every_frame_recorded(tmp_path):
    """Vehicle -> relay (counts the frames the vehicle sent) -> eepp fly -> .tlog."""
    mission = mission_file(tmp_path, [(0, 80), (80, 80)])
    gcs_port = free_udp_port()
    truth = tmp_path / "truth.csv"
    with UdpRelay(gcs_port) as relay, vehicle(relay.vehicle_port, SPEED, truth) as veh:
        r = eepp("fly", str(mission), "--connect", f"udpin://127.0.0.1:{gcs_port}", "--json",
                 "--record-dir", str(tmp_path / "rec"), "--timeout", "15",
                 "--pack", "blue-1", "--logbook", str(tmp_path / "book.sqlite"))  # fmt: skip
        sent = list(relay.vehicle_frames)
        veh.stop()
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["outcome"] == "completed"
    assert summary["upload_verified"] and summary["mission_items"] == 5
    assert "mission uploaded and verified" in r.stderr
    assert "eepp: pre-flight: " in r.stderr  # the vehicle's flight parameters were read

    frames = tlog_frames(summary["recording"], sysid=None)  # the file read once
    recorded = [(f.get_seq(), f.get_msgId()) for f in frames if f.get_srcSystem() == 1]
    assert_every_frame_between(recorded, sent)
    # the count is the whole file's, the vehicle's frames and any other system's
    assert summary["frames_recorded"] == len(frames)
    assert summary["lost_packets"] == 0

    meta = json.loads(open(summary["sidecar"]).read())
    assert meta["mission"]["items"][0]["command"] == 22
    assert meta["prediction"]["mission_energy_wh"] > 0  # the whole mission, as flown
    assert meta["app_version"] and meta["profile"]["pack"]["spec"]
    assert meta["gaps"] == []

    # the final live estimate against the vehicle's truth when the flight ended
    t = read_truth(truth)
    end_soc = float(np.interp(t["t_s"][-1], t["t_s"], t["soc_pack"]))
    assert abs(summary["soc_pct"] / 100.0 - end_soc) < 0.02
    assert summary["energy_used_wh"] > 0.5

    # the flight went into the logbook, once, with its pack
    from gcs.logbook import Logbook

    with Logbook.open(tmp_path / "book.sqlite") as book:
        rows = book.flights()
    assert [(Path(r["path"]).name, r["pack"]) for r in rows] == [
        (Path(summary["recording"]).name, "blue-1")]
    assert not (tmp_path / "data").exists() or not list((tmp_path / "data").rglob("logbook.sqlite"))


@pytest.mark.slow
def test_ctrl_c_asks_to_hold_then_to_return(tmp_path):
    """Without --connect, eepp starts the built-in vehicle itself; Ctrl-C mid-flight, sent
    to eepp's process group like a terminal does (the vehicle must not die of it)."""
    mission = mission_file(tmp_path, [(0, 200), (200, 200)])
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs", "fly", str(mission), "--speed", str(SPEED), "--json",
         "--record-dir", str(tmp_path / "rec")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )  # fmt: skip
    lines: list[str] = []

    def read_stderr() -> None:
        for line in proc.stderr:
            lines.append(line)

    reader = threading.Thread(target=read_stderr, daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + 60
        while not any("mission started" in x for x in lines) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert any("mission started" in x for x in lines), "".join(lines)
        time.sleep(2.0)  # in the air, on the way
        os.killpg(proc.pid, signal.SIGINT)  # as a terminal does: the whole foreground group
        out = proc.stdout.read()  # stderr stays with the reader thread
        proc.wait(90)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    reader.join(5)
    text = "".join(lines)
    assert proc.returncode == 130, text
    # home by the way the point of no return priced, uploaded in flight, not the vehicle's RTL
    assert "asking the vehicle to hold" in text and "flying home" in text, text
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["outcome"] == "interrupted: returning home", summary
    modes = [
        px4_mode_name(f.base_mode, f.custom_mode)
        for f in tlog_frames(summary["recording"])
        if f.get_type() == "HEARTBEAT"
    ]
    assert "AUTO.MISSION" in modes
    after = modes[modes.index("AUTO.MISSION") :]
    assert "AUTO.LOITER" in after, text
    assert "AUTO.MISSION" in after[after.index("AUTO.LOITER") :] and "AUTO.RTL" not in after, text


@pytest.mark.slow
def test_refused_arm_shows_the_vehicle_reason(tmp_path):
    """A vehicle booted on a nearly empty pack refuses to arm, and says why (STATUSTEXT)."""
    mission = mission_file(tmp_path, [(0, 20)])
    r = eepp("fly", str(mission), "--speed", str(SPEED), "--sitl-arg=--initial-soc=0.1",
             "--override-no-go", "--record-dir", str(tmp_path / "rec"), timeout=60)  # fmt: skip
    assert r.returncode == 2
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("eepp: error: vehicle refused arm (COMMAND_DENIED): "), r.stderr
    assert "battery" in last.lower()
    assert "Traceback" not in r.stderr


# -- bad input: one line, exit 2 ------------------------------------------------------------


def _one_error_line(r: subprocess.CompletedProcess) -> str:
    assert r.returncode == 2, r.stderr
    errors = [x for x in r.stderr.splitlines() if x.startswith("eepp: error:")]
    assert len(errors) == 1 and "Traceback" not in r.stderr, r.stderr
    return errors[0]


def test_unparsable_mission_file(tmp_path):
    bad = tmp_path / "bad.txt"
    bad.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.3\t8.5\t488\t1\nnot a row\n")
    line = _one_error_line(eepp("fly", str(bad), "--connect", "udpin://127.0.0.1:9"))
    assert "bad.txt" in line and "line 3" in line


def test_unreachable_url(tmp_path):
    port = free_udp_port()  # nothing listens there: the TCP connection is refused
    line = _one_error_line(
        eepp("fly", str(mission_file(tmp_path, [(0, 20)])), "--connect", f"tcpout://127.0.0.1:{port}",
             "--timeout", "2", "--record-dir", str(tmp_path / "rec"))  # fmt: skip
    )
    assert f"tcpout://127.0.0.1:{port}" in line and "unreachable" in line
    assert not list((tmp_path / "rec").glob("*")), "a failed connection must leave no recording"


def test_a_folder_as_logbook_is_refused_before_flying(tmp_path):
    line = _one_error_line(eepp("fly", str(mission_file(tmp_path, [(0, 20)])), "--logbook",
                                str(tmp_path)))  # fmt: skip
    assert f"--logbook {tmp_path}: is a folder" in line


def test_invalid_url(tmp_path):
    line = _one_error_line(eepp("fly", str(mission_file(tmp_path, [(0, 20)])), "--connect", "udp:/oops"))
    assert "not valid" in line


def test_wrong_port(tmp_path):
    vehicle_port, other_port = free_udp_port(), free_udp_port()
    with vehicle(vehicle_port, 1.0):
        line = _one_error_line(
            eepp("fly", str(mission_file(tmp_path, [(0, 20)])), "--connect",
                 f"udpin://127.0.0.1:{other_port}", "--timeout", "2",
                 "--record-dir", str(tmp_path / "rec"))  # fmt: skip
        )
    assert "no vehicle heard" in line and str(other_port) in line


def test_garbage_on_the_port(tmp_path):
    port = free_udp_port()
    stop = threading.Event()

    def spray() -> None:
        rng = np.random.default_rng(3)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            while not stop.is_set():
                s.sendto(rng.bytes(64), ("127.0.0.1", port))
                time.sleep(0.01)

    sender = threading.Thread(target=spray, daemon=True)
    sender.start()
    try:
        line = _one_error_line(
            eepp("fly", str(mission_file(tmp_path, [(0, 20)])), "--connect",
                 f"udpin://127.0.0.1:{port}", "--timeout", "2",
                 "--record-dir", str(tmp_path / "rec"))  # fmt: skip
        )
    finally:
        stop.set()
        sender.join(2)
    assert "not MAVLink" in line


def test_the_recorded_prediction_is_the_whole_mission_as_the_experiment_predicts_it():
    """`eepp fly --map` records what the experiment records (climb, route, descent): the
    route-only energy (demo SPP 4.96 Wh against 7.09 Wh) made an accurate flight read +40 %."""
    import argparse

    from gcs.commands.fly import load_mission
    from gcs.experiment.planning import plan_map
    from planner.maps import load_map
    from planner.profile import load_profile

    demo = load_map("demo")
    profile = load_profile()
    planned = plan_map(demo, profile, "demo", method="optimal")  # the routes `eepp fly --map` flies
    for route in ("spp", "eepp"):
        args = argparse.Namespace(mission=None, map="demo", route=route,
                                  start=tuple(demo.takeoff), goal=tuple(demo.landing))
        _, prediction, planned_on = load_mission(args, profile)
        assert len(planned_on["obstacles"]) == len(demo.obstacles)
        expected = planned.predictions[route]
        assert prediction["mission_energy_wh"] == pytest.approx(expected.mission_energy_wh, rel=0.01)
        assert prediction["mission_time_s"] == pytest.approx(expected.mission_time_s, rel=0.01)
        assert prediction["mission_energy_wh"] > prediction["route_energy_wh"]
        assert "energy_wh" not in prediction  # no key that could be read as the whole flight


def test_preflight_repredicts_with_the_vehicles_parameters(tmp_path):
    """The values read from the vehicle drive the prediction, and the record says which
    were read and which are PX4's defaults."""
    from gcs.planning import preflight_prediction
    from planner.formats import read_mission
    from planner.profile import load_profile

    mission = read_mission(mission_file(tmp_path, [(0, 200), (200, 200)]))
    profile = load_profile()
    _, cruise5 = preflight_prediction(mission, profile, {"MPC_XY_CRUISE": 5.0})
    slow_profile, cruise3 = preflight_prediction(mission, profile, {"MPC_XY_CRUISE": 3.0})
    assert cruise3["mission_time_s"] > cruise5["mission_time_s"] + 20  # 400 m at 3 vs 5 m/s
    assert cruise3["parameters_used"]["MPC_XY_CRUISE"] == 3.0
    assert cruise3["parameters_read"] == ["MPC_XY_CRUISE"]
    assert "MPC_ACC_HOR" in cruise3["defaults_used"] and "MPC_XY_CRUISE" not in cruise3["defaults_used"]
    assert slow_profile.flight.v_max_mps == 3.0


@pytest.mark.slow
def test_a_battery_failsafe_landing_ends_the_flight(tmp_path):
    """A mission too long for the pack: the vehicle's battery failsafe brings it down, and
    `eepp fly` says the flight ended before the mission did (it used to wait for a mission
    end that never came)."""
    mission = mission_file(tmp_path, [(0, 1000), (1000, 1000), (1000, 0)])
    # 18 %: 3 points above BAT_LOW_THR (15 %, below it arming is refused), a margin for the
    # ground wait on a loaded machine; the flight down to BAT_CRIT_THR (7 %) and the landing
    # is 150 vehicle s from 17 %, 200 from 22 % (the failsafe is what is tested, not how long)
    r = eepp("fly", str(mission), "--speed", "20", "--sitl-arg=--initial-soc=0.18", "--json",
             "--override-no-go", "--record-dir", str(tmp_path / "rec"), timeout=150)  # fmt: skip
    assert r.returncode == 1, r.stderr
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["outcome"].startswith("landed before the end of the mission"), r.stderr
    assert "Critical battery level" in r.stderr and "Traceback" not in r.stderr
    assert summary["flight_time_s"] > 0 and summary["energy_used_wh"] > 0


@pytest.mark.slow
def test_a_vehicle_without_a_current_sensor_reports_energy_not_measured(tmp_path):
    """The built-in vehicle imitating PX4 SITL's battery (pack voltage only, current -1):
    the summary's energy is null with the reason, never a small number."""
    mission = mission_file(tmp_path, [(0, 40)])
    r = eepp("fly", str(mission), "--speed", str(SPEED), "--sitl-arg=--battery=px4sitl", "--json",
             "--record-dir", str(tmp_path / "rec"), timeout=90)  # fmt: skip
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["outcome"] == "completed"
    assert summary["energy_used_wh"] is None
    assert summary["energy_note"] == "not measured: the vehicle reports no battery current"
