"""The experiment's worker processes: one spawned process flies many jobs; a worker that
dies, or hangs past a job's hard deadline (then killed), is replaced for the next job.

The jobs here run stand-ins for `run_flight` in real spawned processes: a hung MAVSDK link
cannot be produced on demand, a worker that sleeps past its deadline can, and one that
exits. The flights through the same workers are the ranking and experiment tests'.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from gcs.experiment import workers
from gcs.experiment.results import FlightResult
from gcs.experiment.runner import FlightJob
from gcs.experiment.vehicle import VehicleOptions
from gcs.experiment.workers import fly_in_workers
from tests.gcs.helpers import HOME, short_mission


def _pid_of_the_worker(job: FlightJob) -> FlightResult:
    """A stand-in flight: its result's `recording` is the worker's pid."""
    if job.route == "hang":
        time.sleep(600.0)
    if job.route == "die":
        os._exit(3)
    return FlightResult(job.route, job.repeat, job.seed, 0.0, 0.0, str(os.getpid()), ok=True)


def _jobs(tmp_path: Path, routes: list[str]) -> list[FlightJob]:
    mission = short_mission([(0, 50)])
    # the hang's deadline starts when it is sent to a worker that is up; the others' leave
    # room for a spawn's imports on a loaded machine
    return [FlightJob(route, k, k, 0.0, 0.0, mission, VehicleOptions(home=HOME), tmp_path / f"job{k}",
                      None, 1.0 if route == "hang" else 120.0) for k, route in enumerate(routes)]


def test_a_worker_flies_job_after_job_until_one_dies_or_hangs(tmp_path, monkeypatch):
    monkeypatch.setattr(workers, "HARD_DEADLINE_MARGIN_S", 0.0)
    done: list[str] = []
    results = fly_in_workers(_pid_of_the_worker, _jobs(tmp_path, ["spp", "eepp", "die", "hang", "paper"]), 1,
                             progress=lambda r: done.append(r.route))
    assert [r.route for r in results] == done == ["spp", "eepp", "die", "hang", "paper"]
    spp, eepp, die, hang, paper = results
    assert spp.ok and eepp.ok and paper.ok
    assert spp.recording == eepp.recording != str(os.getpid())  # one process, not ours
    assert not die.ok and die.error == "flight worker exited 3"
    assert not hang.ok and hang.error == "flight timed out"
    assert paper.recording not in (spp.recording, "")  # each lost worker was replaced
