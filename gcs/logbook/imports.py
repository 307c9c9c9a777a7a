"""Logs into the logbook: hash, skip what is in already, analyse the rest, one commit each.

The order of work makes a killed import harmless: files are hashed first and those whose
hash is in the logbook are skipped (importing the same file twice is a no-op); each
analysed flight is committed on its own the moment its result arrives, so a kill loses
only the flights still being analysed, and the next import does exactly those. A file
that cannot be read is listed with its reason and the others go on.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gcs.analysis.batch import USER_ERRORS, analyze_one, expand_paths
from gcs.analysis.parallel import run_each
from gcs.errors import UserError
from gcs.logbook.rows import file_sha256, flight_row
from gcs.logbook.store import Logbook

log = logging.getLogger("gcs.logbook")


@dataclass
class ImportReport:
    added: list[tuple[Path, int]] = field(default_factory=list)  # (file, flight id)
    skipped: list[tuple[Path, str]] = field(default_factory=list)  # (file, why)
    failed: list[tuple[Path, str]] = field(default_factory=list)  # (file, one-line reason)

    def as_dict(self) -> dict[str, Any]:
        return {
            "added": [{"path": str(p), "flight_id": i} for p, i in self.added],
            "skipped": [{"path": str(p), "reason": r} for p, r in self.skipped],
            "failed": [{"path": str(p), "error": r} for p, r in self.failed],
        }


def analyse_for_logbook(path: Path, file_hash: str, pack_spec: str | None = None) -> dict[str, Any]:
    """Worker: read + analyse one log into a row; never raises (`{"error": line}`)."""
    item = analyze_one(Path(path), None, None, pack_spec, draw=False)
    if item.error is not None:
        return {"error": item.error}
    try:
        return {"row": flight_row(path, file_hash, item.analysis)}
    except USER_ERRORS as exc:
        return {"error": f"{path}: {' '.join(str(exc).split())}"}
    except Exception as exc:  # noqa: BLE001 - one bad file must not end the import
        return {"error": f"{path}: internal error: {type(exc).__name__}: {exc}"}


def _files(paths: Sequence[str | Path], report: ImportReport) -> list[Path]:
    files: list[Path] = []
    for p in paths:
        try:
            files += expand_paths([p])
        except UserError as exc:
            report.failed.append((Path(p), str(exc)))
    return files


def import_logs(
    book: Logbook,
    paths: Sequence[str | Path],
    pack: str | None = None,
    vehicle: str | None = None,
    pack_spec: str | None = None,
    jobs: int | None = None,
    dask: str | None = None,
    on_result: Callable[[int, int], None] | None = None,
) -> ImportReport:
    """Import every log in `paths` (files or folders). `pack` names the pack that flew
    them (and is remembered for their vehicle); `vehicle` overrides the vehicle's name;
    `pack_spec` is the pack spec to analyse with (default: the recording's, else F450's).
    `on_result(done, total)` is called as each analysed file is committed."""
    report = ImportReport()
    todo: list[tuple[Path, str]] = []
    seen: dict[str, Path] = {}
    for f in _files(paths, report):
        try:
            digest = file_sha256(f)
        except OSError as exc:
            report.failed.append((f, f"{f}: cannot read ({exc.strerror or exc})"))
            continue
        if digest in seen:
            report.skipped.append((f, f"same content as {seen[digest]}"))
            continue
        seen[digest] = f
        todo.append((f, digest))
    known = book.known_hashes(d for _, d in todo)
    for f, digest in todo:
        if digest in known:
            report.skipped.append((f, f"in the logbook already (flight {known[digest]})"))
    todo = [(f, d) for f, d in todo if d not in known]
    calls = [(f, d, pack_spec) for f, d in todo]
    for done, (i, result) in enumerate(run_each(analyse_for_logbook, calls, jobs, dask), start=1):
        path = todo[i][0]
        if "error" in result:
            report.failed.append((path, result["error"]))
        else:
            flight_id = store_row(book, result["row"], pack, vehicle)
            if flight_id is None:  # another import got there first
                report.skipped.append((path, "in the logbook already"))
            else:
                report.added.append((path, flight_id))
        if on_result:
            on_result(done, len(calls))
    return report


def store_row(book: Logbook, row: dict[str, Any], pack: str | None = None,
              vehicle: str | None = None) -> int | None:
    """Name the row's pack and commit it: the given name; else the pack with the battery
    serial the log carried (a new pack `serial <S>` the first time); else the vehicle's
    remembered pack; else none. The serial comes before the remembered pack: it names the
    battery that flew, the remembered name only the one the vehicle flew last time."""
    row = dict(row)
    if vehicle:
        row["vehicle"] = vehicle
    serial = row.get("battery_serial")
    if pack:
        row["pack"], row["pack_source"] = pack, "given"
    elif serial:
        row["pack"], row["pack_source"] = book.pack_of_serial(serial) or f"serial {serial}", "serial"
    elif (remembered := book.pack_of_vehicle(row["vehicle"])) is not None:
        row["pack"], row["pack_source"] = remembered, "remembered"
    else:
        row["pack"], row["pack_source"] = None, "none"
    return book.add_flight(row, remember_pack=bool(pack))


def record_flight(tlog_path: str | Path, *, logbook: str | Path | Logbook | None = None,
                  pack: str | None = None) -> None:
    """Put one just-recorded flight into the logbook; never raises (a one-line warning).

    For `eepp fly`, the app and `eepp experiment`, after the recorder is closed:
    `record_flight(recorder.tlog_path, pack=args.pack)`."""
    try:
        book = logbook if isinstance(logbook, Logbook) else Logbook.open(logbook)
        try:
            report = import_logs(book, [tlog_path], pack=pack, jobs=1)
        finally:
            if book is not logbook:
                book.close()
        for path, why in report.failed:
            log.warning("logbook: %s not recorded: %s", path, why)
    except Exception as exc:  # noqa: BLE001 - the flight is recorded; the logbook is extra
        log.warning("logbook: %s not recorded: %s", tlog_path, " ".join(str(exc).split()) or
                    type(exc).__name__)  # fmt: skip
