"""`eepp logbook ...` end to end, and the same rows from local processes and a Dask cluster."""

from __future__ import annotations

import csv
import io
import json

import pytest

from gcs.cli import main
from gcs.logbook import Logbook, import_logs

distributed = pytest.importorskip("distributed")

VOLATILE = ("id", "imported_utc")  # when it was imported, and the order rows arrived in


def _rows(book: Logbook) -> dict[str, dict]:
    return {r["file_sha256"]: {k: v for k, v in r.items() if k not in VOLATILE}
            for r in book.flights()}  # fmt: skip


def _json(capsys) -> dict:
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1, out
    return json.loads(out[0])


def test_serial_processes_and_dask_agree_row_for_row(tmp_path, few_logs):
    bad = tmp_path / "bad.tlog"
    bad.write_bytes(b"\x00" * 100)
    results = {}
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:  # fmt: skip
        for mode, kwargs in (("serial", {"jobs": 1}), ("processes", {"jobs": 2}),
                             ("dask", {"dask": cluster.scheduler_address})):  # fmt: skip
            with Logbook.open(tmp_path / f"{mode}.sqlite") as book:
                report = import_logs(book, [*few_logs, bad], pack="p1", **kwargs)
                assert [p.name for p, _ in report.failed] == ["bad.tlog"]
                results[mode] = _rows(book)
    assert len(results["serial"]) == len(few_logs)
    assert results["processes"] == results["serial"]
    assert results["dask"] == results["serial"]


def test_analyze_dask_same_figures(tmp_path, few_logs, capsys):
    assert main(["analyze", *map(str, few_logs[:3]), "--json", "--jobs", "1"]) == 0
    local = _json(capsys)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:  # fmt: skip
        assert main(["analyze", *map(str, few_logs[:3]), "--json", "--dask",
                     cluster.scheduler_address]) == 0  # fmt: skip
        remote = _json(capsys)
    assert remote["flights"] == local["flights"]


def test_dask_unreachable_is_one_line(tmp_path, few_logs, capsys, monkeypatch):
    # port 9 (discard) on 127.0.0.1: nothing listens there. Dask retries a refused connection
    # until its timeout (10 s waited for nothing here): 1 s says the same
    monkeypatch.setattr("gcs.analysis.parallel.DASK_CONNECT_TIMEOUT_S", 1.0)
    assert main(["logbook", "import", str(few_logs[0]), "--logbook", str(tmp_path / "l.sqlite"),
                 "--dask", "tcp://127.0.0.1:9"]) == 2  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot reach the Dask scheduler" in err[0]


def test_logbook_commands_json_csv_and_plot(tmp_path, few_logs, capsys):
    db = str(tmp_path / "lb.sqlite")
    assert main(["logbook", "import", *map(str, few_logs), "--pack", "blue", "--logbook", db,
                 "--json", "--jobs", "2"]) == 0  # fmt: skip
    imported = _json(capsys)
    assert imported["added_count"] == len(few_logs) and imported["failed"] == []
    assert main(["logbook", "list", "--logbook", db, "--json", "--limit", "2"]) == 0
    listed = _json(capsys)
    assert listed["count"] == 2 and listed["flights"][0]["pack"] == "blue"
    assert main(["logbook", "show", str(listed["flights"][1]["id"]), "--logbook", db, "--json"]) == 0
    shown = _json(capsys)["flight"]
    assert shown["file_sha256"] == listed["flights"][1]["file_sha256"]
    assert main(["logbook", "show", shown["file_sha256"][:12], "--logbook", db, "--json"]) == 0
    assert _json(capsys)["flight"]["id"] == shown["id"]
    assert main(["logbook", "packs", "--logbook", db, "--json", "--plot", str(tmp_path / "p")]) == 0
    packs = _json(capsys)
    (pack,) = packs["packs"]
    assert pack["pack"] == "blue" and pack["flights"] == len(few_logs)
    assert (tmp_path / "p" / "pack-blue.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["logbook", "export", "--logbook", db, "--format", "csv"]) == 0
    rows = list(csv.DictReader(io.StringIO(capsys.readouterr().out)))
    assert len(rows) == len(few_logs) and rows[0]["pack"] == "blue"
    out = tmp_path / "all.json"
    assert main(["logbook", "export", "--logbook", db, "--format", "json", "--out", str(out)]) == 0
    capsys.readouterr()
    assert len(json.loads(out.read_text())["flights"]) == len(few_logs)
    # bad input: one line, exit 2
    assert main(["logbook", "show", "999", "--logbook", db]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("eepp: error: flight 999")
