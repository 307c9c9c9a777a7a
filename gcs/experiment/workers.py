"""The experiment's worker processes: each is spawned once and flies one job after another.

A spawn costs a few seconds of imports (MAVSDK, the battery filter's compiled code, the
planner), as much as a fifth of a short flight, so a worker is kept for the next job. A
job past its hard deadline (its own timeout plus a margin: a hung link) has its worker and
its vehicle killed; the next job gets a new worker. This module stays light to import: a
worker imports what `fly` needs when it unpickles it.
"""

from __future__ import annotations

import contextlib
import math
import multiprocessing
import os
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection
from multiprocessing.context import SpawnProcess
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcs.experiment.results import FlightResult

if TYPE_CHECKING:
    from gcs.experiment.runner import FlightJob


def _serve(fly: Callable[[FlightJob], FlightResult], conn: Connection[FlightResult, FlightJob | None]) -> None:
    """A worker process: fly each job it is sent, one after the other, until told to stop
    (None) or its parent is gone."""
    try:
        while (job := conn.recv()) is not None:
            conn.send(fly(job))
    except (EOFError, OSError):  # the parent is gone
        pass
    finally:
        conn.close()


def _kill_vehicle(workdir: Path) -> None:
    """Stop a vehicle whose worker was killed before it could (its pid is in the workdir)."""
    pid_file = workdir / "vehicle.pid"
    try:
        pid = int(pid_file.read_text())
    except (OSError, ValueError):
        return
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.kill(pid, signal.SIGKILL)


NOT_FLOWN = "not flown: the time limit had passed"
HARD_DEADLINE_MARGIN_S = 30.0  # past a job's own timeout, its worker is killed (a hung link)


@dataclass
class _Worker:
    process: SpawnProcess
    conn: Connection[FlightJob | None, FlightResult]
    job: int | None = None  # the index of the job it is flying
    deadline: float = math.inf


def _spawn(ctx: Any, fly: Callable[[FlightJob], FlightResult]) -> _Worker:
    parent, child = ctx.Pipe(duplex=True)
    proc = ctx.Process(target=_serve, args=(fly, child), daemon=True)
    proc.start()
    child.close()
    return _Worker(proc, parent)


def _stop(worker: _Worker, kill: bool = False) -> None:
    if not kill:
        with contextlib.suppress(OSError):
            worker.conn.send(None)
        worker.process.join(timeout=10.0)
    if worker.process.is_alive():
        worker.process.kill()
        worker.process.join(timeout=5.0)
    worker.conn.close()


def _failed(job: FlightJob, error: str) -> FlightResult:
    return FlightResult(job.route, job.repeat, job.seed, job.wind_mps, job.wind_dir_deg, "", ok=False,
                        error=error)


def fly_in_workers(fly: Callable[[FlightJob], FlightResult], jobs: list[FlightJob], n_workers: int,
                   progress: Callable[[FlightResult], None] | None = None,
                   time_limit_s: float | None = None) -> list[FlightResult]:
    """Fly `jobs` with `n_workers` spawned worker processes (MAVSDK's threads and a forked
    asyncio loop do not mix), each flying one job after another; a job past its hard
    deadline has its worker (and vehicle) killed, and the next job gets a new worker.
    Results in job order. No job starts after `time_limit_s` (wall, from now): those are
    failed flights `NOT_FLOWN`."""
    ctx = multiprocessing.get_context("spawn")
    results: list[FlightResult | None] = [None] * len(jobs)
    pending = list(enumerate(jobs))
    workers: list[_Worker | None] = [None] * max(1, min(n_workers, len(jobs)))
    stop_at = time.monotonic() + time_limit_s if time_limit_s is not None else math.inf
    try:
        while pending or any(w is not None and w.job is not None for w in workers):
            if pending and time.monotonic() > stop_at:
                for k, job in pending:
                    results[k] = _failed(job, NOT_FLOWN)
                pending = []
            for slot, worker in enumerate(workers):
                if not pending or (worker is not None and worker.job is not None):
                    continue
                if worker is None:
                    worker = workers[slot] = _spawn(ctx, fly)
                k, job = pending.pop(0)
                try:
                    worker.conn.send(job)
                except OSError:  # it died after its last flight: a new one
                    _stop(worker, kill=True)
                    worker = workers[slot] = _spawn(ctx, fly)
                    worker.conn.send(job)
                worker.job, worker.deadline = k, time.monotonic() + job.timeout_s + HARD_DEADLINE_MARGIN_S
            time.sleep(0.1)
            for slot, worker in enumerate(workers):
                if worker is None or worker.job is None:
                    continue
                k, job = worker.job, jobs[worker.job]
                result = None
                if worker.conn.poll():
                    with contextlib.suppress(EOFError, OSError):
                        result = worker.conn.recv()
                elif worker.process.is_alive() and time.monotonic() < worker.deadline:
                    continue
                if result is None:  # dead or past its deadline: this worker is done for
                    _stop(worker, kill=True)
                    workers[slot] = None
                    _kill_vehicle(job.workdir)  # the worker could not stop it
                    code = worker.process.exitcode
                    why = "timed out" if code is None or code < 0 else f"worker exited {code}"
                    result = _failed(job, f"flight {why}")
                else:
                    worker.job = None
                results[k] = result
                if progress:
                    progress(result)
    finally:
        for worker in workers:
            if worker is not None:
                _stop(worker, kill=worker.job is not None)
    return [r for r in results if r is not None]
