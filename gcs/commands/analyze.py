"""`eepp analyze`: post-flight SOC/SOP analysis of recorded flights, reports and comparisons."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcs.errors import UserError
from gcs.output import format_table, print_json

if TYPE_CHECKING:  # imported when the command runs (`eepp --help` stays fast)
    from gcs.analysis.batch import BatchItem
    from gcs.analysis.compare import Comparison
    from gcs.analysis.flight import FlightAnalysis


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "analyze",
        help="analyse recorded flights (.tlog, .ulg, CSV): SOC/SOP, energy, reports",
        description="Per-cell SOC (with 3 sigma) and SOP over recorded flights, energy used, "
        "peaks, flight phases, our SOC against the autopilot's, predicted against flown "
        "energy; PNG plots and an HTML or Markdown report; several flights compared like "
        "the paper's tables. Folders are searched for logs and analysed in parallel.",
    )
    p.add_argument("paths", nargs="+", metavar="FILE_OR_DIR", help="logs or folders of logs")
    p.add_argument("--compare", action="store_true",
                   help="compare the flights (reference: the route named spp, else the first)")  # fmt: skip
    p.add_argument("--out", metavar="DIR", help="write PNG plots and the report into DIR")
    p.add_argument("--format", choices=("html", "md"), default="html",
                   help="report format with --out (default html, images embedded)")  # fmt: skip
    p.add_argument("--csv", action="store_true",
                   help="with --out: also export each flight's time series as CSV")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    p.add_argument("--system-id", type=int, metavar="N", help="vehicle to analyse in a multi-vehicle log")
    p.add_argument("--battery-id", type=int, metavar="N",
                   help="battery to analyse (BATTERY_STATUS.id) in a multi-battery log")  # fmt: skip
    p.add_argument("--pack", metavar="NAME_OR_TOML",
                   help="pack spec (default: the recording's profile, else f450_4s1p_3300)")  # fmt: skip
    p.add_argument("--jobs", type=int, metavar="N", help="worker processes (default: one per core)")
    p.add_argument("--dask", metavar="ADDRESS",
                   help="run the analyses on the Dask scheduler at ADDRESS (tcp://host:8786)")  # fmt: skip
    p.set_defaults(func=run)


class _Progress:
    """A progress bar on stderr (redrawn in place on a terminal, a line per file otherwise)."""

    def __init__(self, total: int) -> None:
        self.tty = sys.stderr.isatty()
        self.total = total

    def __call__(self, done: int, total: int, item: BatchItem) -> None:
        if total < 2:
            return
        width = 30
        filled = int(width * done / total)
        status = "failed" if item.error else "ok"
        line = f"[{'#' * filled}{'.' * (width - filled)}] {done}/{total} {item.path.name} {status}"
        if self.tty:
            sys.stderr.write("\r" + line[:120].ljust(120) + ("\n" if done == total else ""))
        else:
            sys.stderr.write(line + "\n")
        sys.stderr.flush()


def run(args: argparse.Namespace) -> int:
    from gcs.analysis import compare_flights
    from gcs.analysis.batch import analyze_many, expand_paths_found, skip_reason

    if args.jobs is not None and args.jobs < 1:
        raise UserError(f"--jobs {args.jobs}: must be 1 or more")
    if args.csv and not args.out:
        raise UserError("--csv needs --out DIR (where to write the CSV files)")
    found = expand_paths_found(args.paths)
    skipped = [(p, why) for p, in_folder in found if in_folder and (why := skip_reason(p))]
    for path, why in skipped:
        print(f"eepp: skipped {path}: {why}", file=sys.stderr)
    left_out = {p for p, _ in skipped}
    paths = [p for p, _ in found if p not in left_out]
    if not paths:
        raise UserError(f"none of the {len(found)} logs could be analysed ({len(skipped)} skipped)")
    if args.dask:  # the same per-file analysis on a cluster (gcs.analysis.parallel)
        from gcs.analysis.parallel import analyze_many_dask

        if args.jobs is not None:
            raise UserError("--jobs and --dask: choose one (the cluster decides its workers)")

        items = analyze_many_dask(paths, args.dask, args.system_id, args.battery_id, args.pack,
                                  draw=bool(args.out), progress=_Progress(len(paths)))  # fmt: skip
    else:
        items = analyze_many(
            paths, args.system_id, args.battery_id, args.pack, draw=bool(args.out),
            jobs=args.jobs, progress=_Progress(len(paths)),
        )  # fmt: skip
    good = [i for i in items if i.analysis is not None]
    failed = [i for i in items if i.error is not None]
    if len(items) == 1 and failed:
        raise UserError(failed[0].error)
    for item in failed:
        print(f"eepp: error: {item.error}", file=sys.stderr)
    if not good:
        raise UserError(f"none of the {len(items)} logs could be analysed")
    analyses = [i.analysis for i in good if i.analysis is not None]  # all of them
    comparison = None
    if args.compare:
        if len(analyses) < 2:
            raise UserError(f"--compare needs two or more readable flights, got {len(analyses)}")
        comparison = compare_flights(analyses)
    report = _write_outputs(args, good, analyses, comparison) if args.out else None
    if args.json:
        obj: dict[str, Any] = {"flights": [a.figures() for a in analyses]}
        obj["comparison"] = comparison.figures() if comparison else None
        obj["failed"] = [{"path": str(i.path), "error": i.error} for i in failed]
        obj["skipped"] = [{"path": str(p), "reason": why} for p, why in skipped]
        obj["partial"] = any(a.partial for a in analyses)
        obj["report"] = str(report) if report else None
        print_json(obj)
    else:
        _print_text(analyses, comparison, report)
    return 2 if failed else 0


def _write_outputs(args: argparse.Namespace, good: Sequence[BatchItem],
                   analyses: Sequence[FlightAnalysis], comparison: Comparison | None) -> Path:
    from gcs.analysis.report import unique_stems, write_report
    from gcs.logs import write_csv

    stems = unique_stems(analyses)
    pngs = {stem: item.pngs for stem, item in zip(stems, good, strict=True)}
    report = write_report(analyses, args.out, args.format, comparison, pngs)
    if args.csv:
        for stem, a in zip(stems, analyses, strict=True):
            write_csv(a.series, Path(args.out) / f"{stem}.csv")
    return report


def _print_text(analyses: Sequence[FlightAnalysis], comparison: Comparison | None,
                report: Path | None) -> None:
    from gcs.analysis.report import comparison_tables, flight_rows, fmt_value

    for a in analyses:
        title = f"{a.name} ({a.series.source})" + ("  PARTIAL" if a.partial else "")
        print(title)
        print(format_table(["figure", "value"], flight_rows(a)))
        if a.phases:
            print("phases: " + ", ".join(f"{p.name} {fmt_value(p.duration_s)} s" for p in a.phases))
        for note in a.notes:
            print(f"note: {note}")
        print()
    if comparison is not None:
        head, rows, rel_head, rel = comparison_tables(comparison)
        print(format_table(head, rows))
        print()
        print(format_table(rel_head, rel))
    if report is not None:
        print(f"report: {report}")
