"""The same per-file job over many logs: here, in local processes, or on a Dask cluster.

`run_each(fn, calls, jobs=..., dask=...)` yields `(index, fn(*calls[index]))` as each call
finishes, so the caller can store every result as soon as it exists (the logbook commits
each flight on arrival: a kill loses only the files still in flight). `fn` must be a
module-level function that never raises for a bad file (it returns the error instead), as
`gcs.analysis.batch.analyze_one` and `gcs.logbook.imports.analyse_for_logbook` do.

Dask (`dask.distributed`, the optional `fleet` extra) runs the calls on a cluster's
workers: a scheduler address like `tcp://10.0.0.5:8786` (`dask scheduler` + `dask worker`
on each machine), every worker with eepp-gcs installed and the log files at the same
paths (a shared folder). The results are the same as locally: the analysis is
deterministic, wherever it runs.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from gcs.errors import UserError

DASK_CONNECT_TIMEOUT_S = 10.0


def run_each(
    fn: Callable[..., Any],
    calls: Sequence[tuple],
    jobs: int | None = None,
    dask: str | None = None,
) -> Iterator[tuple[int, Any]]:
    """`fn(*call)` for every call, in completion order: on the Dask scheduler at `dask`,
    else in `jobs` local processes (default: one per core), in this process for one."""
    calls = list(calls)
    if not calls:
        return
    if dask is not None:
        yield from _on_dask(fn, calls, dask)
        return
    jobs = max(1, min(jobs or os.cpu_count() or 1, len(calls)))
    if jobs == 1:
        for i, call in enumerate(calls):
            yield i, fn(*call)
        return
    # fork is cheapest, but unsafe when the caller runs threads (the app does): spawn then
    context = multiprocessing.get_context("spawn" if threading.active_count() > 1 else None)
    with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
        futures = {pool.submit(fn, *call): i for i, call in enumerate(calls)}
        for future in as_completed(futures):
            yield futures[future], future.result()


def dask_client(address: str) -> Any:
    """A client of the scheduler at `address`, or one clear line why not."""
    try:
        from distributed import Client
    except ImportError:
        raise UserError(
            "--dask needs dask.distributed: pip install 'eepp-gcs[fleet]' (or 'dask[distributed]')"
        ) from None
    try:
        return Client(address, timeout=f"{DASK_CONNECT_TIMEOUT_S}s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        why = " ".join(str(exc).split()) or type(exc).__name__
        raise UserError(f"--dask {address}: cannot reach the Dask scheduler ({why})") from None


def _on_dask(fn: Callable[..., Any], calls: list[tuple], address: str) -> Iterator[tuple[int, Any]]:
    from distributed import as_completed as dask_completed

    client = dask_client(address)
    try:
        # pure=False: two calls with the same arguments are still two jobs (a re-run)
        futures = [client.submit(fn, *call, pure=False) for call in calls]
        index = {f.key: i for i, f in enumerate(futures)}
        for future in dask_completed(futures, loop=client.loop):
            try:
                result = future.result()
            except Exception as exc:  # noqa: BLE001 - a lost worker, not a bad file
                why = " ".join(str(exc).split()) or type(exc).__name__
                raise UserError(f"--dask {address}: the cluster failed a job ({why})") from None
            yield index[future.key], result
    finally:
        client.close()


def analyze_many_dask(
    paths: Sequence[Path],
    address: str,
    system_id: int | None = None,
    battery_id: int | None = None,
    pack: str | None = None,
    draw: bool = False,
    progress: Callable[[int, int, Any], None] | None = None,
) -> list[Any]:
    """`gcs.analysis.batch.analyze_many` on a Dask cluster: the same `BatchItem`s, in the
    order of `paths`."""
    from gcs.analysis.batch import analyze_one

    paths = list(paths)
    calls = [(p, system_id, battery_id, pack, draw) for p in paths]
    results: dict[int, Any] = {}
    for done, (i, item) in enumerate(run_each(analyze_one, calls, dask=address), start=1):
        results[i] = item
        if progress:
            progress(done, len(paths), item)
    return [results[i] for i in range(len(paths))]


class ProgressBar:
    """A rich progress bar on stderr for long batches (nothing when stderr is no terminal:
    the caller prints failures and a summary there)."""

    def __init__(self, total: int, label: str, min_total: int = 2) -> None:
        self._bar = None
        if total >= min_total and sys.stderr.isatty():
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

            self._bar = Progress("[progress.description]{task.description}", BarColumn(),
                                 MofNCompleteColumn(), TimeRemainingColumn(),
                                 console=Console(stderr=True), transient=False)  # fmt: skip
            self._task = self._bar.add_task(label, total=total)
            self._bar.start()

    def advance(self) -> None:
        if self._bar is not None:
            self._bar.advance(self._task)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None
