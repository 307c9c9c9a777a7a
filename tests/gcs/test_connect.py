"""Both UDP directions: the vehicle sends to us (udpin, like PX4), or listens for us (udpout)."""

from __future__ import annotations

import asyncio

import pytest

from gcs.link import events as ev
from gcs.link.mavsdk_link import MavsdkLink
from tests.conftest import free_udp_port
from tests.gcs.helpers import vehicle

pytestmark = pytest.mark.slow


async def _first_events(url: str) -> tuple[object, set[type]]:
    link = MavsdkLink()
    seen: set[type] = set()
    try:
        info = await link.connect(url, timeout_s=20)
        stream = link.events()
        async for event in stream:
            seen.add(type(event))
            if {ev.Battery, ev.Position, ev.Attitude, ev.FlightMode} <= seen:
                break
        await stream.aclose()
        await link.clear()  # a command round trip
    finally:
        await link.close()
    return info, seen


def test_ground_station_sends_first_udpout(udp_port):
    listen_port = free_udp_port()
    with vehicle(udp_port, 5.0, connect=f"udpin://127.0.0.1:{listen_port}"):
        info, seen = asyncio.run(asyncio.wait_for(_first_events(f"udpout://127.0.0.1:{listen_port}"), 60))
    assert info.system_id == 1 and info.autopilot == "px4"
    assert ev.Battery in seen


@pytest.mark.parametrize("url", ["udpin://0.0.0.0:99999", "udpin://0.0.0.0:0", "udp:/x:1"])
def test_a_bad_connection_url_is_one_line_and_leaves_no_recording(tmp_path, url):
    import subprocess
    import sys

    from tests.gcs.helpers import REPO

    plan = tmp_path / "m.plan"
    plan.write_text((REPO / "tests" / "px4" / "data" / "qgc-mixed-frames.plan").read_text())
    rec = tmp_path / "rec"
    r = subprocess.run([sys.executable, "-m", "gcs", "fly", str(plan), "--connect", url,
                        "--record-dir", str(rec)], capture_output=True, text=True, timeout=60, cwd=REPO)
    assert r.returncode == 2, r.stderr
    assert r.stderr.startswith("eepp: error: ") and r.stderr.count("\n") == 1, r.stderr
    assert url in r.stderr
    assert not rec.exists() or list(rec.iterdir()) == []


def test_sessions_aborted_before_a_vehicle_leave_no_recording(tmp_path):
    """A bad --sitl-arg, and Ctrl-C while waiting for a vehicle: no empty .tlog left."""
    import signal
    import subprocess
    import sys
    import time

    from tests.gcs.helpers import REPO

    plan = REPO / "tests" / "px4" / "data" / "qgc-mixed-frames.plan"
    bad, waiting = tmp_path / "bad", tmp_path / "waiting"
    r = subprocess.run([sys.executable, "-m", "gcs", "fly", str(plan), "--sitl-arg=--bogus",
                        "--record-dir", str(bad)], capture_output=True, text=True, timeout=120, cwd=REPO)
    assert r.returncode == 2 and "--bogus" in r.stderr, r.stderr
    p = subprocess.Popen([sys.executable, "-m", "gcs", "fly", str(plan), "--connect",
                          f"udpin://127.0.0.1:{free_udp_port()}", "--timeout", "60",
                          "--record-dir", str(waiting)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO)
    deadline = time.monotonic() + 60
    while not waiting.exists() and time.monotonic() < deadline:  # the session has begun
        time.sleep(0.1)
    time.sleep(1.0)
    assert p.poll() is None  # still waiting for a vehicle
    p.send_signal(signal.SIGINT)
    # at once, not at the 60 s timeout: a test runner's worker (as a background job) passes
    # SIGINT on ignored, and the wait for a vehicle must take it all the same
    _out, err = p.communicate(timeout=20)
    assert p.returncode == 130 and "interrupted" in err and "Traceback" not in err, err
    for folder in (bad, waiting):
        assert not folder.exists() or list(folder.iterdir()) == [], list(folder.iterdir())
