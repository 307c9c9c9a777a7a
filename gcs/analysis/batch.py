"""Many logs at once: read, analyse and draw each in a worker process.

Each file is independent, so a `ProcessPoolExecutor` with one worker per core gives a
near-linear speed-up (the work is pure Python + numpy, held by the GIL within a process).
A file that cannot be read becomes an error line for that file, never the end of the batch.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from battery.errors import BatteryInputError
from gcs.errors import UserError
from gcs.logs import LOG_SUFFIXES

if TYPE_CHECKING:  # the workers import the analysis; the parent needs only the type
    from gcs.analysis.flight import FlightAnalysis

USER_ERRORS = (UserError, BatteryInputError, OSError)


@dataclass
class BatchItem:
    path: Path
    analysis: FlightAnalysis | None = None
    pngs: dict[str, bytes] = field(default_factory=dict)
    error: str | None = None


def expand_paths(paths: Sequence[str | Path]) -> list[Path]:
    """Files as given; folders searched (recursively) for .tlog, .ulg and .csv logs."""
    return [p for p, _ in expand_paths_found(paths)]


def expand_paths_found(paths: Sequence[str | Path]) -> list[tuple[Path, bool]]:
    """Like `expand_paths`, each with True when it was found by searching a folder."""
    found: list[tuple[Path, bool]] = []
    for p in map(Path, paths):
        if p.is_dir():
            logs = sorted(f for f in p.rglob("*") if f.is_file() and f.suffix.lower() in LOG_SUFFIXES)
            if not logs:
                raise UserError(f"{p}: no .tlog, .ulg or .csv log in this folder")
            found += [(f, True) for f in logs]
        elif p.exists():
            found.append((p, False))
        else:
            raise UserError(f"{p}: no such file or folder")
    return found


def skip_reason(path: Path) -> str | None:
    """Why a log found by searching a folder is no flight to analyse, None if it may be one.

    An aborted session (Ctrl-C before the vehicle answered) can leave an empty .tlog: a
    folder of recordings with one such file must still be analysed, listing it.
    """
    try:
        return "empty file" if path.stat().st_size == 0 else None
    except OSError:
        return None  # analyse_one reports what is wrong with it


def analyze_one(
    path: Path,
    system_id: int | None = None,
    battery_id: int | None = None,
    pack: str | None = None,
    draw: bool = False,
) -> BatchItem:
    """Read + analyse (+ draw) one log; bad input becomes `BatchItem.error` (one line)."""
    from battery.pack import load_pack_spec
    from gcs.analysis import analyze_flight
    from gcs.logs import read_flight

    item = BatchItem(path)
    try:
        spec = load_pack_spec(pack) if pack else None
        item.analysis = analyze_flight(read_flight(path, system_id, battery_id), spec)
        if draw:
            from gcs.analysis.plots import flight_pngs

            item.pngs = flight_pngs(item.analysis)
    except USER_ERRORS as exc:
        item.error = _one_line(exc, path)
    except Exception as exc:  # noqa: BLE001 - one bad file must not end a batch of twenty
        item.error = f"{path}: internal error: {type(exc).__name__}: {_one_line(exc, None)}"
    return item


def _one_line(exc: BaseException, path: Path | None) -> str:
    text = " ".join((str(exc) or type(exc).__name__).split())
    if path is not None and str(path) not in text:
        text = f"{path}: {text}"
    return text


def analyze_many(
    paths: Sequence[Path],
    system_id: int | None = None,
    battery_id: int | None = None,
    pack: str | None = None,
    draw: bool = False,
    jobs: int | None = None,
    progress: Callable[[int, int, BatchItem], None] | None = None,
) -> list[BatchItem]:
    """Analyse every path, `jobs` processes at a time (default: one per core); results in
    the order of `paths`. `progress(done, total, item)` is called as each one finishes."""
    paths = list(paths)
    jobs = max(1, min(jobs or os.cpu_count() or 1, len(paths)))
    results: dict[int, BatchItem] = {}
    if jobs == 1:
        for i, path in enumerate(paths):
            results[i] = analyze_one(path, system_id, battery_id, pack, draw)
            if progress:
                progress(i + 1, len(paths), results[i])
        return [results[i] for i in range(len(paths))]
    # fork is cheapest, but unsafe when the caller runs threads (the app does): spawn then
    context = multiprocessing.get_context("spawn" if threading.active_count() > 1 else None)
    with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
        futures = {
            pool.submit(analyze_one, path, system_id, battery_id, pack, draw): i
            for i, path in enumerate(paths)
        }
        for done, future in enumerate(as_completed(futures), start=1):
            i = futures[future]
            results[i] = future.result()
            if progress:
                progress(done, len(paths), results[i])
    return [results[i] for i in range(len(paths))]
