"""Importing logs: once per file content, bad files listed, a kill -9 loses nothing."""

from __future__ import annotations

import logging
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gcs.errors import UserError
from gcs.logbook import Logbook, import_logs, record_flight
from gcs.logbook.rows import file_sha256
from gcs.logbook.schema import MIGRATIONS, SCHEMA_VERSION, _statements

REPO = Path(__file__).resolve().parents[2]


def test_same_file_twice_is_one_flight(tmp_path, few_logs):
    copy = tmp_path / "renamed.tlog"
    shutil.copy(few_logs[0], copy)
    with Logbook.open(tmp_path / "lb.sqlite") as book:
        first = import_logs(book, few_logs[:3], jobs=1)
        assert len(first.added) == 3 and not first.failed
        again = import_logs(book, [*few_logs[:3], copy], jobs=1)
        assert again.added == [] and len(again.skipped) == 4
        why = {p.name: r for p, r in again.skipped}
        assert "in the logbook already" in why[few_logs[1].name]
        assert why["renamed.tlog"] == f"same content as {few_logs[0]}"
        assert book.count() == 3
        rows = book.flights()
    assert {r["file_sha256"] for r in rows} == {file_sha256(p) for p in few_logs[:3]}
    # every figure the issue asks for is there
    r = rows[0]
    for key in ("started_utc", "vehicle", "energy_wh", "flight_time_s", "soc_start_pct",
                "soc_end_pct", "peak_power_w", "sop_min_w", "charge_ah", "cycles", "path"):
        assert r[key] is not None, key
    assert r["pnr_s"] is None and r["predicted_energy_wh"] is None  # a foreign tlog has neither
    assert r["soc_start_pct"] > r["soc_end_pct"]


def test_bad_files_are_listed_and_the_rest_imported(tmp_path, few_logs):
    folder = tmp_path / "mixed"
    folder.mkdir()
    for p in few_logs[:2]:
        shutil.copy(p, folder / p.name)
    (folder / "empty.tlog").write_bytes(b"")
    (folder / "notes.csv").write_text("just,a,spreadsheet\n1,2,3\n")
    (folder / "garbage.ulg").write_bytes(os.urandom(4096))
    cut = folder / "cut.tlog"  # a truncated log is read up to the cut: PARTIAL, not refused
    cut.write_bytes(few_logs[2].read_bytes()[: few_logs[2].stat().st_size // 2 + 7])
    with Logbook.open(tmp_path / "lb.sqlite") as book:
        report = import_logs(book, [folder, tmp_path / "missing"], jobs=2)
        partial = [r for r in book.flights() if r["partial"]]
    failed = {p.name: why for p, why in report.failed}
    assert set(failed) == {"empty.tlog", "notes.csv", "garbage.ulg", "missing"}, failed
    for name, why in failed.items():
        assert name in why and "\n" not in why
    assert len(report.added) == 3 and len(partial) == 1
    assert partial[0]["path"].endswith("cut.tlog")


def test_pack_name_remembered_for_the_vehicle(tmp_path, few_logs):
    with Logbook.open(tmp_path / "lb.sqlite") as book:
        import_logs(book, few_logs[:1], pack="blue-1", vehicle="hexa", jobs=1)
        import_logs(book, few_logs[1:2], vehicle="hexa", jobs=1)  # no --pack: remembered
        import_logs(book, few_logs[2:3], vehicle="quad", jobs=1)  # another vehicle: none
        import_logs(book, few_logs[3:4], pack="red-2", vehicle="hexa", jobs=1)
        import_logs(book, few_logs[4:5], vehicle="hexa", jobs=1)
        rows = {Path(r["path"]).name: r for r in book.flights()}
    got = [(rows[p.name]["pack"], rows[p.name]["pack_source"]) for p in few_logs[:5]]
    assert got == [("blue-1", "given"), ("blue-1", "remembered"), (None, "none"),
                   ("red-2", "given"), ("red-2", "remembered")]


def _count(db: Path) -> int:
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5) as conn:
            return int(conn.execute("SELECT COUNT(*) FROM flights").fetchone()[0])
    except sqlite3.OperationalError:  # not created yet
        return 0


def test_kill_9_mid_import_then_again_every_file_once(tmp_path, hundred_logs):
    db = tmp_path / "lb.sqlite"
    cmd = [sys.executable, "-m", "gcs", "logbook", "import", str(hundred_logs),
           "--logbook", str(db), "--jobs", "1", "--json"]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 240.0  # a bound on the wait, not a speed target
        while _count(db) < 5 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert proc.poll() is None, "the import ended before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)
    proc.stderr.close()
    at_kill = _count(db)
    assert 5 <= at_kill < 100
    with sqlite3.connect(db) as conn:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    with Logbook.open(db) as book:
        report = import_logs(book, [hundred_logs], jobs=2)
        rows = book.flights()
    assert not report.failed
    assert len(report.skipped) == at_kill and len(report.added) == 100 - at_kill
    files = sorted(hundred_logs.glob("*.tlog"))
    assert len(rows) == 100
    assert sorted(r["file_sha256"] for r in rows) == sorted(file_sha256(f) for f in files)
    assert all(r["energy_wh"] is not None and r["soc_end_pct"] is not None for r in rows)


def test_record_flight_never_raises(tmp_path, few_logs, caplog):
    db = tmp_path / "lb.sqlite"
    with caplog.at_level(logging.WARNING, logger="gcs.logbook"):
        record_flight(tmp_path / "nothing.tlog", logbook=db)
        record_flight(few_logs[0], logbook=tmp_path)  # a folder is no logbook file
    assert len(caplog.records) == 2
    assert all("not recorded" in r.getMessage() for r in caplog.records)
    record_flight(few_logs[0], logbook=db, pack="green")
    with Logbook.open(db) as book:
        (row,) = book.flights()
    assert row["pack"] == "green"


def test_schema_is_versioned_and_a_newer_one_refused(tmp_path):
    db = tmp_path / "lb.sqlite"
    Logbook.open(db).close()
    with sqlite3.connect(db) as conn:
        assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
        conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    with pytest.raises(UserError, match="newer than this eepp knows"):
        Logbook.open(db)
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"this is no database" * 100)
    with pytest.raises(UserError, match="not a logbook"):
        Logbook.open(junk)


def test_an_older_logbook_is_migrated_keeping_its_flights(tmp_path, few_logs):
    db = tmp_path / "v1.sqlite"
    with sqlite3.connect(db) as conn:  # a logbook as version 1 wrote it, with a flight
        for statement in _statements(MIGRATIONS[0]):
            conn.execute(statement)
        conn.execute("PRAGMA user_version = 1")
        conn.execute("INSERT INTO flights (file_sha256, path, format, imported_utc, vehicle, "
                     "pack_source, pack_spec, partial, notes) VALUES "
                     "('ab', 'x.tlog', 'tlog', 'now', 'system 1', 'none', 'f450', 0, '[]')")
    with Logbook.open(db) as book:
        assert book.count() == 1
        indexes = {r[1] for r in book.conn.execute("PRAGMA index_list(flights)")}
        import_logs(book, few_logs[:1], jobs=1)
        assert book.count() == 2
    assert "flights_pack_health" in indexes
    with sqlite3.connect(db) as conn:
        assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION == 3
