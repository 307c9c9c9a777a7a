"""`eepp logbook`: the flight logbook (import, list, show, packs, export)."""

from __future__ import annotations

import argparse
import csv
import io
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcs.errors import UserError
from gcs.output import _jsonable, format_table, print_json

if TYPE_CHECKING:
    from gcs.logbook.store import Logbook
    from gcs.logbook.trend import PackSummary

# the columns `list` shows (all of them are in `show`, `--json` and `export`)
LIST_COLUMNS = (
    ("id", "id"), ("started_utc", "started (UTC)"), ("vehicle", "vehicle"), ("pack", "pack"),
    ("route", "route"), ("predicted_energy_wh", "pred Wh"), ("energy_wh", "flown Wh"),
    ("flight_time_s", "time s"), ("soc_start_pct", "SOC start %"), ("soc_end_pct", "SOC end %"),
    ("peak_power_w", "peak W"), ("sop_min_w", "min SOP W"), ("capacity_ah", "capacity Ah"),
    ("resistance_factor", "R x nominal"),
)  # fmt: skip


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--logbook", metavar="PATH",
                        help="the logbook file (default: logbook.sqlite in the per-user data folder)")  # fmt: skip
    common.add_argument("--json", action="store_true", help="print one JSON object")
    p = subparsers.add_parser(
        "logbook", help="the flight logbook: import logs, list flights, pack health",
        description="Every flight analysed once and kept in SQLite: energy and time predicted "
        "against flown, SOC, peak power, SOP, and each pack's capacity and resistance "
        "estimated by the EKF, its cycles and its trend.",
    )
    sub = p.add_subparsers(dest="logbook_command", metavar="ACTION", required=True)

    imp = sub.add_parser("import", parents=[common], help="add .tlog/.ulg/CSV logs (files or folders)")
    imp.add_argument("paths", nargs="+", metavar="FILE_OR_DIR")
    imp.add_argument("--pack", metavar="NAME",
                     help="the pack that flew them (remembered for their vehicle)")  # fmt: skip
    imp.add_argument("--vehicle", metavar="NAME", help="name the vehicle (default: from the log)")
    imp.add_argument("--pack-spec", metavar="NAME_OR_TOML",
                     help="pack spec to analyse with (default: the recording's, else f450_4s1p_3300)")  # fmt: skip
    imp.add_argument("--jobs", type=int, metavar="N", help="worker processes (default: one per core)")
    imp.add_argument("--dask", metavar="ADDRESS",
                     help="analyse on the Dask scheduler at ADDRESS (tcp://host:8786)")  # fmt: skip
    imp.set_defaults(func=run_import)

    ls = sub.add_parser("list", parents=[common], help="the flights, in the order flown")
    _filters(ls)
    ls.set_defaults(func=run_list)

    show = sub.add_parser("show", parents=[common], help="one flight, every column")
    show.add_argument("flight", metavar="ID_OR_HASH", help="flight id, or the start of its file hash")
    show.set_defaults(func=run_show)

    packs = sub.add_parser("packs", parents=[common], help="each pack: cycles, capacity and resistance trend")
    packs.add_argument("--plot", metavar="DIR", help="write each pack's trend plot (PNG) into DIR")
    packs.set_defaults(func=run_packs)

    exp = sub.add_parser("export", parents=[common], help="all columns as CSV or JSON")
    _filters(exp)
    exp.add_argument("--format", choices=("csv", "json"), default="csv")
    exp.add_argument("--out", metavar="FILE", help="write to FILE (default: standard output)")
    exp.set_defaults(func=run_export)


def _filters(p: argparse.ArgumentParser) -> None:
    p.add_argument("--pack", metavar="NAME", help="only this pack's flights")
    p.add_argument("--vehicle", metavar="NAME", help="only this vehicle's flights")
    p.add_argument("--since", metavar="DATE", help="flown at or after DATE (ISO, UTC: 2026-05-01)")
    p.add_argument("--until", metavar="DATE", help="flown before DATE")
    p.add_argument("--limit", type=int, metavar="N", help="at most N flights")


def _open(args: argparse.Namespace) -> Logbook:
    from gcs.logbook.store import Logbook

    return Logbook.open(args.logbook)


def run_import(args: argparse.Namespace) -> int:
    from gcs.analysis.parallel import ProgressBar
    from gcs.logbook import import_logs

    if args.jobs is not None and args.jobs < 1:
        raise UserError(f"--jobs {args.jobs}: must be 1 or more")
    if args.jobs is not None and args.dask:
        raise UserError("--jobs and --dask: choose one (the cluster decides its workers)")
    with _open(args) as book:
        bar: ProgressBar | None = None

        def progress(done: int, total: int) -> None:
            nonlocal bar
            if bar is None:
                bar = ProgressBar(total, "importing")
            bar.advance()

        try:
            report = import_logs(book, args.paths, pack=args.pack, vehicle=args.vehicle,
                                 pack_spec=args.pack_spec, jobs=args.jobs, dask=args.dask,
                                 on_result=progress)  # fmt: skip
        finally:
            if bar is not None:
                bar.close()
        path = book.path
    for _, why in report.failed:
        print(f"eepp: error: {why}", file=sys.stderr)
    if args.json:
        print_json({"logbook": str(path), "added_count": len(report.added),
                    "skipped_count": len(report.skipped), "failed_count": len(report.failed),
                    **report.as_dict()})  # fmt: skip
    else:
        for p, why in report.skipped:
            print(f"skipped {p}: {why}")
        print(f"{len(report.added)} flight(s) added, {len(report.skipped)} skipped, "
              f"{len(report.failed)} failed; logbook {path}")  # fmt: skip
    return 2 if report.failed else 0


def _selected(args: argparse.Namespace, book: Logbook) -> list[dict[str, Any]]:
    if args.limit is not None and args.limit < 1:
        raise UserError(f"--limit {args.limit}: must be 1 or more")
    return book.flights(pack=args.pack, vehicle=args.vehicle, since=args.since,
                        until=args.until, limit=args.limit)  # fmt: skip


def run_list(args: argparse.Namespace) -> int:
    with _open(args) as book:
        flights = _selected(args, book)
        path = book.path
    if args.json:
        print_json({"logbook": str(path), "count": len(flights), "flights": flights})
        return 0
    if not flights:
        print(f"no flights in {path} match")
        return 0
    rows = [[_cell(f[k]) for k, _ in LIST_COLUMNS] for f in flights]
    print(format_table([h for _, h in LIST_COLUMNS], rows))
    return 0


def _cell(value: Any) -> Any:
    return "-" if value is None else value


def run_show(args: argparse.Namespace) -> int:
    with _open(args) as book:
        flight = book.flight(args.flight)
    if args.json:
        print_json({"flight": flight})
        return 0
    notes = flight.pop("notes")
    print(format_table(["column", "value"], [[k, _cell(v)] for k, v in flight.items()]))
    for note in notes:
        print(f"note: {note}")
    return 0


def run_packs(args: argparse.Namespace) -> int:
    from gcs.logbook.trend import pack_summaries

    with _open(args) as book:
        packs = pack_summaries(book)
        unnamed = book.conn.execute("SELECT COUNT(*) FROM flights WHERE pack IS NULL").fetchone()[0]
        plots = _plots(book, packs, Path(args.plot)) if args.plot else {}
        path = book.path
    if args.json:
        print_json({"logbook": str(path), "packs": [s.as_dict() for s in packs],
                    "unnamed_pack_flights": unnamed, "plots": plots})  # fmt: skip
        return 0
    if not packs:
        print(f"no named packs in {path} (name them with `eepp logbook import ... --pack NAME`)")
    else:
        head = ["pack", "flights", "cycles", "energy Wh", "capacity Ah", "% of first",
                "trend %/flight", "R x nominal", "% of first", "trend %/flight"]  # fmt: skip
        rows = []
        for s in packs:
            d = s.as_dict()
            rows.append([s.name, s.flights, _cell(s.cycles), _cell(s.energy_wh),
                         _cell(s.capacity_now_ah), _cell(d["capacity_now_pct_of_baseline"]),
                         _pm(d["capacity_slope_pct_per_flight"], d["capacity_slope_se_pct_per_flight"]),
                         _cell(s.resistance_now), _cell(d["resistance_now_pct_of_baseline"]),
                         _pm(d["resistance_slope_pct_per_flight"], d["resistance_slope_se_pct_per_flight"])])  # fmt: skip
        print(format_table(head, rows))
        for s in packs:
            for w in s.warnings:
                print(f"warning: pack {s.name}: {w}")
    if unnamed:
        print(f"{unnamed} flight(s) have no pack name (not in the trends)")
    for name, png in plots.items():
        print(f"plot: {name}: {png}")
    return 0


def _pm(value: float | None, se: float | None) -> str:
    import math

    if value is None or not math.isfinite(value):
        return "-"
    if se is None or not math.isfinite(se):
        return f"{value:+.3f}"
    return f"{value:+.3f} ± {se:.3f}"


def _plots(book: Logbook, packs: list[PackSummary], out: Path) -> dict[str, str]:
    from gcs.logbook.plots import trend_png
    from gcs.logbook.trend import pack_points
    from planner.formats.atomic import atomic_write_bytes

    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--plot {out}: cannot create the folder ({exc.strerror or exc})") from None
    written = {}
    for s in packs:
        target = out / f"pack-{_safe(s.name)}.png"
        atomic_write_bytes(target, trend_png(s, pack_points(book, s.name)))
        written[s.name] = str(target)
    return written


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def run_export(args: argparse.Namespace) -> int:
    with _open(args) as book:
        flights = _selected(args, book)
        columns = [r[1] for r in book.conn.execute("PRAGMA table_info(flights)")]
        path = book.path
    if args.format == "json":
        text = json.dumps(_jsonable({"logbook": str(path), "flights": flights})) + "\n"
    else:
        f = io.StringIO(newline="")
        w = csv.writer(f)
        w.writerow(columns)
        for flight in flights:
            w.writerow(["" if flight[c] is None else
                        json.dumps(flight[c]) if isinstance(flight[c], list) else flight[c]
                        for c in columns])  # fmt: skip
        text = f.getvalue()
    if args.out:
        from planner.formats.atomic import atomic_write_bytes

        atomic_write_bytes(Path(args.out), text.encode("utf-8"))
        if args.json:
            print_json({"logbook": str(path), "out": args.out, "count": len(flights)})
        else:
            print(f"{len(flights)} flight(s) written to {args.out}")
    else:
        sys.stdout.write(text)
    return 0
