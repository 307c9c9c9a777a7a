"""One mission flown in-process against the built-in vehicle over UDP, exactly as `eepp fly`,
the app and the experiment do (`FlightDriver`: MavsdkLink + LiveEstimator + Recorder), through
a relay that cuts the link for 5 s mid-flight. Checked: the link loss is seen while the link
is down and survived, the gap is in the recording, the live EKF follows the vehicle's ground
truth, and a replay of the recording feeds the estimator exactly what the live link fed it.
"""

from __future__ import annotations

import asyncio
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from battery.pack import PackSpec
from gcs.link import events as ev
from gcs.link.hub import LINK_LOSS_S
from gcs.link.replay import ReplayLink
from gcs.live import LiveEstimator
from gcs.live.driver import FlightDriver
from planner.profile import load_profile
from tests.conftest import free_udp_port
from tests.gcs.helpers import (
    assert_every_frame_between,
    read_truth,
    short_mission,
    tlog_frames,
    vehicle,
)
from tests.gcs.relay import UdpRelay

pytestmark = pytest.mark.slow

SPEED = 6.0
DROP_S = 5.0
INITIAL_SOC = 0.85


@dataclass
class LiveRun:
    summary: dict
    fed: list
    soc: list[tuple[float, float]]
    health: list[ev.LinkHealth]
    drop_started: float | None
    drop_ended: float | None
    recorder: Any  # gcs.recorder.Recorder (closed)
    truth: Path
    relay_frames: list
    messages: list[str] = field(default_factory=list)
    command_after_drop: str = "not sent"


async def _fly(tmp: Path) -> LiveRun:
    gcs_port = free_udp_port()
    truth = tmp / "truth.csv"
    with UdpRelay(gcs_port) as relay, vehicle(relay.vehicle_port, SPEED, truth, initial_soc=INITIAL_SOC):
        run = await _fly_through(relay, gcs_port, truth, tmp)
        run.relay_frames = list(relay.vehicle_frames)
    return run


async def _fly_through(relay: UdpRelay, gcs_port: int, truth: Path, tmp: Path) -> LiveRun:
    profile = load_profile()
    mission = short_mission([(0, 150), (150, 150), (150, 0)])
    loop = asyncio.get_running_loop()
    tasks: list[asyncio.Future] = []
    run = LiveRun({}, [], [], [], None, None, None, truth, [])

    async def command_after_the_drop() -> None:
        await asyncio.sleep(1.5)  # MAVSDK has seen the vehicle again by now
        try:
            await driver.link.resume()  # already flying the mission: must simply be accepted
            run.command_after_drop = "accepted"
        except Exception as exc:  # noqa: BLE001 - the test reports what happened
            run.command_after_drop = str(exc)

    def restore() -> None:
        relay.drop_all = False
        run.drop_ended = time.time()
        tasks.append(asyncio.ensure_future(command_after_the_drop()))

    def on_event(e: ev.TelemetryEvent) -> None:
        live = driver.estimator
        if isinstance(e, ev.LinkHealth):
            run.health.append(e)
        elif isinstance(e, ev.Battery) and live.latest is not None and live.latest.battery is e:
            run.soc.append((live.latest.measurement.t_s, live.latest.soc))
        elif isinstance(e, ev.MissionProgress) and e.current >= 3 and run.drop_started is None:
            relay.drop_all = True  # cut the link both ways, mid-flight
            run.drop_started = time.time()
            loop.call_later(DROP_S, restore)

    driver = FlightDriver(profile=profile, record_dir=tmp, record_name="live",
                          on_event=on_event, on_message=run.messages.append)
    try:
        await driver.connect(f"udpin://127.0.0.1:{gcs_port}", timeout_s=15)
        driver.estimator.keep_fed = True
        run.fed = driver.estimator.fed
        run.recorder = driver.recorder
        run.summary = await asyncio.wait_for(driver.run(mission), 120)
        await asyncio.gather(*tasks)
    finally:
        await driver.close(run.summary)
    return run


@pytest.fixture(scope="module")
def flown(tmp_path_factory) -> LiveRun:
    return asyncio.run(_fly(tmp_path_factory.mktemp("live")))


def test_mission_completes_despite_the_link_drop(flown):
    assert flown.summary["outcome"] == "completed", flown.messages
    assert flown.drop_started is not None and flown.drop_ended is not None


def test_link_loss_seen_while_down_and_recovered(flown):
    lost = [h for h in flown.health if not h.connected and h.wall_s >= flown.drop_started]
    assert lost, "the link drop was never reported"
    # reported while the link was still down, by the link's own rule (no frame for
    # LINK_LOSS_S), not earlier: ordering and the link's own figures, no test stopwatch
    assert lost[0].wall_s < flown.drop_ended
    assert lost[0].last_frame_age_s is not None and lost[0].last_frame_age_s > LINK_LOSS_S
    back = [h for h in flown.health if h.connected and h.wall_s > lost[0].wall_s]
    assert back and back[0].wall_s >= flown.drop_ended
    assert any("link lost" in m for m in flown.messages)
    assert any("link back" in m for m in flown.messages)
    assert flown.command_after_drop == "accepted"  # commands work again, nothing to redo


def test_gap_marked_in_the_recording(flown):
    meta = json.loads(flown.recorder.sidecar_path.read_text())
    (gap,) = meta["gaps"]
    assert DROP_S - 0.5 <= gap["duration_s"] <= DROP_S + 1.5
    assert meta["frames"] == flown.recorder.frames_written


def test_recording_holds_every_frame_the_vehicle_got_through(flown):
    recorded = [(f.get_seq(), f.get_msgId()) for f in tlog_frames(flown.recorder.tlog_path)]
    assert_every_frame_between(recorded, flown.relay_frames)  # the relay passes none in the drop


def test_live_soc_tracks_the_vehicle_truth(flown):
    truth = read_truth(flown.truth)
    t = np.array([s[0] for s in flown.soc])
    soc = np.array([s[1] for s in flown.soc])
    assert len(t) > 100
    converged = t > t[0] + 10.0
    true_soc = np.interp(t[converged], truth["t_s"], truth["soc_pack"])
    error = np.abs(soc[converged] - true_soc)
    assert error.max() < 0.02, f"max SOC error {100 * error.max():.2f} %"
    assert true_soc[0] - true_soc[-1] > 0.02  # the pack really was drained on the way


class _VirtualTime:
    """asyncio as the replay sees it, with a clock that moves only when the replay sleeps:
    its pacing is checked exactly, without a stopwatch (no wall-clock assertion)."""

    def __init__(self) -> None:
        self.now = 0.0

    def __getattr__(self, name: str) -> Any:
        return getattr(asyncio, name)

    def get_running_loop(self) -> _VirtualTime:
        return self

    def time(self) -> float:
        return self.now

    async def sleep(self, delay: float) -> None:
        self.now += max(0.0, delay)
        await asyncio.sleep(0)


async def _replay(path: Path, speed: float) -> tuple[list, float]:
    """(measurements fed, recorded seconds) for a replay at `speed`."""
    link = ReplayLink(path, speed=speed)
    await link.connect()
    live = LiveEstimator(PackSpec.from_profile_section(load_profile().pack))
    live.keep_fed = True
    first = last = None
    async for event in link.events():
        live.feed(event)
        first = event.wall_s if first is None else first
        last = event.wall_s
    await link.close()
    return live.fed, last - first


def test_replay_feeds_the_estimator_exactly_what_the_live_link_fed(flown):
    replayed, _ = asyncio.run(_replay(flown.recorder.tlog_path, float("inf")))
    live = flown.fed
    assert len(live) > 100
    start = replayed.index(live[0])  # the live stream subscribed a moment after connecting
    assert replayed[start : start + len(live)] == live


def test_replay_at_a_given_speed_is_paced_and_feeds_the_same(flown, monkeypatch):
    import gcs.link.replay as replay

    fast, _ = asyncio.run(_replay(flown.recorder.tlog_path, float("inf")))
    clock = _VirtualTime()
    monkeypatch.setattr(replay, "asyncio", clock)
    paced, _ = asyncio.run(_replay(flown.recorder.tlog_path, 25.0))
    assert paced == fast
    stamps = _frame_stamps(flown.recorder.tlog_path)
    # it waited for the recorded time to pass, scaled by the speed: no more, no less
    assert clock.now == pytest.approx((stamps[-1] - stamps[0]) / 25.0, rel=1e-4)


def _frame_stamps(path: Path) -> list[float]:
    """The recorder's arrival stamp of every frame, in seconds."""
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(path))
    stamps = []
    try:
        while (m := log.recv_msg()) is not None:
            if m.get_type() != "BAD_DATA":
                stamps.append(round(m._timestamp * 1e6) / 1e6)
    finally:
        log.close()
    return stamps
