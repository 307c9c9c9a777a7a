"""`python -m sitl` / `eepp sitl` as a command: bad input, signals, determinism."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from tests.vehicle import REPO, free_udp_port, running_vehicle

pytestmark = pytest.mark.timeout(60)


def run_sitl(*args: str, timeout_s: float = 30.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sitl", *args], cwd=REPO, capture_output=True, text=True,
                          timeout=timeout_s, env=dict(os.environ, MAVLINK20="1"))


@pytest.mark.parametrize("args, message", [
    (["--speed", "0"], "--speed must be > 0"),
    (["--home", "95,8,400"], "--home: '95,8,400': latitude 95 is outside -90..90"),
    (["--home", "35,126,1e9"], "--home: '35,126,1e9': altitude 1e+09 m is outside -500..10000 m"),
    (["--home", "35,126"], "expected LAT,LON,ALT"),
    (["--connect", "tcp://127.0.0.1:5760"], "use udpout://HOST:PORT or udpin://HOST:PORT"),
    (["--loss", "1.5"], "--loss must be in [0, 1]"),
    (["--battery", "lead"], "invalid choice"),
    (["--weak-cell", "7"], "the pack has cells 0..3"),
    (["--param", "NOPE=1"], "unknown parameter NOPE"),
    (["--noise", "volts=1"], "--noise: 'volts=1' is not NAME=VALUE"),
    (["--profile", "/nonexistent/profile.toml"], "cannot read the vehicle profile"),
    (["--battery-rate", "80"], "--battery-rate must be in (0, 50]"),
    (["--forget-mission", "-1"], "--forget-mission must be >= 0, got -1"),
    (["--truth", "/nonexistent/dir/truth.csv"], "--truth /nonexistent/dir/truth.csv: cannot write it"),
    (["--fail-sensor", "lidar"], "NAME[@T] with NAME one of gps"),
    (["--profile", "BAD_DYNAMICS"], "[dynamics]: unknown key 'rotor_inertia'"),
])
def test_bad_options_give_one_line_and_exit_2(args, message, capsys, tmp_path):
    from sitl.__main__ import main  # in-process: these fail before the vehicle runs

    if "BAD_DYNAMICS" in args:
        text = (REPO / "planner" / "data" / "profiles" / "f450.toml").read_text()
        bad = tmp_path / "bad.toml"
        bad.write_text(text.replace("rotor_inertia_kgm2 =", "rotor_inertia ="))
        args = [str(bad) if a == "BAD_DYNAMICS" else a for a in args]
    assert main(["--connect", f"udpout://127.0.0.1:{free_udp_port()}", *args]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sitl: error:") and message in lines[0], err


def test_the_real_command_prints_one_line_for_a_bad_option():
    result = run_sitl("--speed", "0")
    assert result.returncode == 2
    assert result.stderr.strip() == "sitl: error: argument --speed: --speed must be > 0 (or 'max'), got 0"


def test_a_home_in_the_southern_and_western_hemispheres_can_be_typed():
    # "--home -33.45,-70.66,570" was read as an unknown option
    port = free_udp_port()
    result = run_sitl("--home", "-33.45,-70.66,570", "--connect", f"udpout://127.0.0.1:{port}",
                      "--speed", "max", "--duration", "0.5")
    assert result.returncode == 0, result.stderr
    assert "sitl: ready" in result.stdout


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_stops_cleanly_on_signals_and_leaves_a_complete_truth_file(sig):
    with running_vehicle(speed=20) as v:
        time.sleep(0.5)
        v.process.send_signal(sig)
        assert v.process.wait(10) == 0
        lines = v.truth_path.read_text().splitlines()
        assert lines[0].startswith("t_s,soc_cell0,")
        assert len(lines) > 5 and all(len(line.split(",")) == len(lines[0].split(",")) for line in lines)


def test_eepp_sitl_runs_the_vehicle_as_a_separate_process_and_forwards_sigterm():
    port = free_udp_port()
    proc = subprocess.Popen([sys.executable, "-m", "gcs", "sitl", "--speed", "5", "--connect",
                             f"udpout://127.0.0.1:{port}"], cwd=REPO, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().startswith(f"sitl: ready, ground station URL udpin://127.0.0.1:{port}")
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _truth(tmp_path, name: str, seed: int) -> str:
    path = tmp_path / f"{name}.csv"
    result = run_sitl("--connect", f"udpout://127.0.0.1:{free_udp_port()}", "--speed", "max", "--duration", "3",
                      "--seed", str(seed), "--wind", "4,90", "--truth", str(path))
    assert result.returncode == 0, result.stderr
    return path.read_text()


def test_the_same_seed_gives_the_same_run(tmp_path):
    a, b, c = _truth(tmp_path, "a", 7), _truth(tmp_path, "b", 7), _truth(tmp_path, "c", 8)
    assert a == b
    assert a != c  # the seed draws the pack's cell spread
