"""Logbook at fleet scale: importing 200 distinct logs serially, in 2 local processes and on
a 2-worker Dask LocalCluster (the three logbooks must agree row for row), then
`eepp logbook packs` over 10 000 flights (target: under 1 s).

Run: .venv/bin/python bench/logbook.py [--logs 200] [--flights 10000] [--seconds 120]
     .venv/bin/python bench/logbook.py --packs-only [--logs 4]   # the command times only, ~1 min
Prints a table, then as the last line one JSON object of the figures.

The logs are distinct flights (tests/logbook/fleet.py: own seed, length, load and pack
each), written once into a temporary folder and shared by the three runs; each run imports
into its own empty logbook (hash, analyse, pack health, one commit per flight). The Dask
figure excludes starting the cluster (reported beside it): a fleet's cluster is already
running. On the shared 2-core build machine the speed-up is bounded by what the other
work leaves free; the load average is printed with the figures.

The 10 000-flight logbook is made of the imported rows, repeated under new hashes and
spread over 50 packs of 200 flights each, then `eepp logbook packs --json` is run as a
fresh process (what a user waits for: Python start, imports, the query) and the query
alone (`gcs.logbook.trend.pack_summaries`) is timed in this process, best of --repeat;
wall and CPU time both (on a loaded machine the wall time is several times the CPU time).
`eepp --version` (Python, the gcs package and the parser: what every command pays to start)
and `eepp --help` (which imports every command module to list them) are timed beside it.
`--packs-only` skips the three import runs: a few logs imported serially make the rows.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime, timedelta
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from gcs.logbook import Logbook, import_logs  # noqa: E402
from gcs.logbook.trend import pack_summaries  # noqa: E402
from gcs.output import format_table, print_json  # noqa: E402
from tests.logbook.fleet import distinct_flights  # noqa: E402

VOLATILE = ("id", "imported_utc")
PACKS = 50
START = datetime(2024, 1, 1, tzinfo=UTC)


def _rows(db: Path) -> dict[str, dict]:
    with Logbook.open(db) as book:
        return {r["file_sha256"]: {k: v for k, v in r.items() if k not in VOLATILE}
                for r in book.flights()}  # fmt: skip


def _import(db: Path, folder: Path, **kwargs) -> tuple[float, int, int]:
    with Logbook.open(db) as book:
        t0 = time.perf_counter()
        report = import_logs(book, [folder], **kwargs)
        return time.perf_counter() - t0, len(report.added), len(report.failed)


def _differences(a: dict[str, dict], b: dict[str, dict]) -> dict[str, int]:
    """Column -> how many rows differ (the check's detail when it fails; in a tree others
    edit, workers started later may run newer code than the serial run did)."""
    out: dict[str, int] = {}
    if set(a) != set(b):
        out["(files)"] = len(set(a) ^ set(b))
    for key in set(a) & set(b):
        for col, value in a[key].items():
            if b[key].get(col) != value:
                out[col] = out.get(col, 0) + 1
    return out


def _child_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _big_logbook(db: Path, rows: list[dict], flights: int) -> None:
    """`flights` rows made of the imported ones (new hash, pack, date each)."""
    out = []
    for n in range(flights):
        r = dict(rows[n % len(rows)])
        pack, k = n % PACKS, n // PACKS
        r["file_sha256"] = f"{n:064x}"
        r["pack"], r["pack_source"] = f"pack-{pack:02d}", "given"
        r["started_utc"] = (START + timedelta(days=k, minutes=pack)).isoformat(timespec="seconds")
        out.append(r)
    with Logbook.open(db) as book:
        book.add_flights(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--logs", type=int, default=200)
    ap.add_argument("--flights", type=int, default=10_000)
    ap.add_argument("--seconds", type=float, default=120.0, help="mean flight length")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--packs-only", action="store_true",
                    help="only the `eepp logbook packs` and start-up times (rows from --logs logs)")  # fmt: skip
    args = ap.parse_args()

    with tempfile.TemporaryDirectory(prefix="eepp-bench-logbook-") as tmp:
        tmp = Path(tmp)
        logs = tmp / "logs"
        t0 = time.perf_counter()
        distinct_flights(logs, args.logs, duration_s=args.seconds, seed=0)
        t_write = time.perf_counter() - t0
        mb = sum(p.stat().st_size for p in logs.iterdir()) / 1e6
        runs = {}
        runs["serial"] = _import(tmp / "serial.sqlite", logs, jobs=1)
        serial = _rows(tmp / "serial.sqlite")
        t_cluster, agree, differ = None, {}, {}
        if not args.packs_only:
            from distributed import LocalCluster

            runs["2 processes"] = _import(tmp / "processes.sqlite", logs, jobs=2)
            t0 = time.perf_counter()
            with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                              dashboard_address=None) as cluster:  # fmt: skip
                t_cluster = time.perf_counter() - t0
                runs["dask 2 workers"] = _import(tmp / "dask.sqlite", logs, dask=cluster.scheduler_address)
            other = {"2 processes": _rows(tmp / "processes.sqlite"),
                     "dask 2 workers": _rows(tmp / "dask.sqlite")}  # fmt: skip
            agree = {name: rows == serial for name, rows in other.items()}
            differ = {name: _differences(serial, rows) for name, rows in other.items()}
        load = os.getloadavg()[0]

        big = tmp / "big.sqlite"
        _big_logbook(big, list(serial.values()), args.flights)
        eepp = [sys.executable, "-m", "gcs"]
        commands = {
            "packs": [*eepp, "logbook", "packs", "--logbook", str(big), "--json"],
            "version": [*eepp, "--version"],  # what any eepp command pays to start
            "help": [*eepp, "--help"],  # every command module imported
        }
        wall: dict[str, list[float]] = {name: [] for name in commands}
        cpu: dict[str, list[float]] = {name: [] for name in commands}
        for _ in range(args.repeat):
            for name, cmd in commands.items():
                t0, c0 = time.perf_counter(), _child_cpu()
                done = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, check=True)
                wall[name].append(time.perf_counter() - t0)
                cpu[name].append(_child_cpu() - c0)
                if name == "packs":
                    packs_out = done.stdout
        t_query, cpu_query = [], []
        with Logbook.open(big) as book:
            for _ in range(args.repeat):
                t0, c0 = time.perf_counter(), time.process_time()
                packs = pack_summaries(book)
                t_query.append(time.perf_counter() - t0)
                cpu_query.append(time.process_time() - c0)
            n_big = book.count()
        assert len(packs) == PACKS and '"packs"' in packs_out

    rows = [[name, args.logs, added, failed, round(t, 2), round(args.logs / t, 2),
             "-" if name == "serial" else ("yes" if agree[name] else "NO")]
            for name, (t, added, failed) in runs.items()]  # fmt: skip
    cluster = "" if t_cluster is None else f"Dask cluster start {t_cluster:.1f} s; "
    print(f"{args.logs} distinct logs, {mb:.1f} MB, written in {t_write:.1f} s; "
          f"{cluster}load average {load:.1f}")
    print(format_table(["run", "logs", "added", "failed", "time s", "files/s", "rows = serial"], rows))
    for name, cols in differ.items():
        if cols:
            print(f"{name}: rows differ from serial in {cols}")
    print()
    print(f"{n_big} flights, {PACKS} packs; best of {args.repeat}; "
          "a command is a fresh process: Python start, imports, the work")
    print(format_table(
        ["what", "wall s", "CPU s", "target s"],
        [["`eepp logbook packs --json` (whole command)", round(min(wall["packs"]), 3),
          round(min(cpu["packs"]), 3), 1.0],
         ["its query alone (pack_summaries)", round(min(t_query), 4), round(min(cpu_query), 4), "-"],
         ["`eepp --version` (start-up floor)", round(min(wall["version"]), 3),
          round(min(cpu["version"]), 3), "-"],
         ["`eepp --help` (every command module)", round(min(wall["help"]), 3),
          round(min(cpu["help"]), 3), 1.0]]))  # fmt: skip
    figures = {
        "logs": args.logs,
        "log_mb": mb,
        "serial_files_per_s": args.logs / runs["serial"][0],
        "failed": sum(f for _, _, f in runs.values()),
        "load_average_1min": load,
        "logbook_flights": n_big,
        "packs_command_s": min(wall["packs"]),
        "packs_command_cpu_s": min(cpu["packs"]),
        "packs_query_s": min(t_query),
        "packs_query_cpu_s": min(cpu_query),
        "eepp_version_command_s": min(wall["version"]),
        "eepp_help_command_s": min(wall["help"]),
        "eepp_help_command_cpu_s": min(cpu["help"]),
        "packs_target_s": 1.0,
        "packs_under_target": min(wall["packs"]) < 1.0,
        "help_under_target": min(wall["help"]) < 1.0,
    }
    if not args.packs_only:
        figures |= {
            "processes2_files_per_s": args.logs / runs["2 processes"][0],
            "dask2_files_per_s": args.logs / runs["dask 2 workers"][0],
            "dask_cluster_start_s": t_cluster,
            "rows_agree": all(agree.values()),
            "rows_differ_columns": {k: v for k, v in differ.items() if v},
        }
    print_json(figures)


if __name__ == "__main__":
    main()
