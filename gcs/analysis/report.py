"""Reports: one self-contained HTML file (figures embedded as base64 PNG) or Markdown with
PNG files beside it. Every file is written to a temporary name and renamed, so a failure
never leaves a half-written report."""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from gcs.analysis.compare import Comparison
from gcs.analysis.flight import FlightAnalysis
from gcs.analysis.no_return import pnr_summary
from gcs.errors import UserError
from planner.formats.atomic import atomic_write_bytes as atomic_write

FORMATS = ("html", "md")
# (figure key, label) of the per-flight summary table.
SUMMARY = (
    ("duration_s", "log length (s)"),
    ("flight_time_s", "flight time (s)"),
    ("distance_m", "distance (m)"),
    ("soc_start_pct", "SOC start (%)"),
    ("soc_start_3sigma_pct", "  ±3σ (%)"),
    ("soc_end_pct", "SOC end (%)"),
    ("soc_end_3sigma_pct", "  ±3σ (%)"),
    ("autopilot_start_pct", "autopilot start (%)"),
    ("autopilot_end_pct", "autopilot end (%)"),
    ("autopilot_rms_diff_pct", "ours - autopilot, RMS (%)"),
    ("energy_wh", "energy (Wh)"),
    ("charge_mah", "charge (mAh)"),
    ("predicted_energy_wh", "predicted energy (Wh)"),
    ("energy_error_pct", "flown vs predicted (%)"),
    ("peak_current_a", "peak current (A)"),
    ("peak_power_w", "peak power (W)"),
    ("min_cell_v", "min cell voltage (V)"),
    ("sop_start_w", "SOP at start (W)"),
    ("sop_min_w", "SOP minimum (W)"),
)


def fmt_value(v: Any) -> str:
    if isinstance(v, float):
        return "-" if not math.isfinite(v) else f"{v:.2f}"
    return "-" if v is None else str(v)


def unique_stems(analyses: Sequence[FlightAnalysis]) -> list[str]:
    stems: list[str] = []
    seen: dict[str, int] = {}
    for a in analyses:
        stem = Path(a.series.source).stem
        seen[stem] = seen.get(stem, 0) + 1
        stems.append(stem if seen[stem] == 1 else f"{stem}-{seen[stem]}")
    return stems


def flight_rows(a: FlightAnalysis) -> list[tuple[str, str]]:
    f = a.figures()
    rows = [(label, fmt_value(f[key])) for key, label in SUMMARY]
    rows.insert(0, ("pack", f"{f['pack']} ({f['cells']} cells): {f['pack_source']}"))
    rows.insert(1, ("estimator", f"{f['estimator_mode']}, {f['current_mode']}"
                                 + (", smoothed start" if f["smoothed"] else "")))  # fmt: skip
    rows.insert(2, ("energy source", f["energy_source"]))
    rows.insert(3, ("min cell from", f["min_cell_source"]))
    return rows + pnr_summary(f["pnr"])


PHASE_HEAD = ["phase", "start (s)", "end (s)", "duration (s)", "energy (Wh)", "mean power (W)"]


def phase_rows(a: FlightAnalysis) -> list[tuple[str, ...]]:
    return [(p["phase"], *(fmt_value(p[k]) for k in ("t_start_s", "t_end_s", "duration_s",
                                                      "energy_wh", "mean_power_w")))
            for p in a.figures()["phases"]]  # fmt: skip


def comparison_tables(c: Comparison) -> tuple[list[str], list[list[str]], list[str], list[list[str]]]:
    head = ["flight", "distance (m)", "time (s)", "predicted (Wh)", "flown (Wh)",
            "flown vs predicted (%)", "SOC left (%)", "peak power (W)", "SOP peak (W)"]  # fmt: skip
    rows = [
        [r["name"] + (" (partial)" if r["partial"] else ""), *(fmt_value(r[k]) for k in (
            "distance_m", "flight_time_s", "predicted_energy_wh", "energy_wh",
            "energy_error_pct", "soc_end_pct", "peak_power_w", "sop_peak_w"))]
        for r in c.rows
    ]  # fmt: skip
    rel_head = ["figure", "reference", "other", "reference value", "other value",
                "(ref - other) / ref (%)"]  # fmt: skip
    rel = [[r["label"], r["reference"], r["other"], fmt_value(r["reference_value"]),
            fmt_value(r["other_value"]), fmt_value(r["diff_pct"])] for r in c.relative]  # fmt: skip
    return head, rows, rel_head, rel


def write_report(
    analyses: Sequence[FlightAnalysis],
    out_dir: str | Path,
    fmt: str = "html",
    comparison: Comparison | None = None,
    pngs: dict[str, dict[str, bytes]] | None = None,
) -> Path:
    """Write the report (and, for Markdown or always, the PNG files) into `out_dir`.

    `pngs` maps each flight's stem to its figures (from `plots.flight_pngs`), drawn here when
    not given (the batch command draws them in its worker processes).
    Returns the report's path.
    """
    from gcs.analysis import plots

    if fmt not in FORMATS:
        raise UserError(f"--format {fmt!r}: choose one of {', '.join(FORMATS)}")
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"{out}: cannot create the report folder: {exc.strerror}") from None
    stems = unique_stems(analyses)
    pngs = dict(pngs or {})
    for a, stem in zip(analyses, stems, strict=True):
        if stem not in pngs:
            pngs[stem] = plots.flight_pngs(a)
    if comparison is not None:
        pngs["comparison"] = plots.comparison_pngs(comparison)
    files: dict[str, dict[str, str]] = {}
    for stem, figs in pngs.items():
        files[stem] = {}
        for name, data in figs.items():
            filename = f"{stem}-{name}.png"
            atomic_write(out / filename, data)
            files[stem][name] = filename
    name = "report" if len(analyses) != 1 or comparison else stems[0]
    if fmt == "html":
        path = out / f"{name}.html"
        atomic_write(path, _html(analyses, stems, comparison, pngs).encode("utf-8"))
    else:
        path = out / f"{name}.md"
        atomic_write(path, _markdown(analyses, stems, comparison, files).encode("utf-8"))
    return path


def _markdown(analyses: Sequence[FlightAnalysis], stems: Sequence[str],
              comparison: Comparison | None, files: dict[str, dict[str, str]]) -> str:
    lines = ["# Flight analysis", ""]

    def table(head: Sequence[str], rows: Sequence[Sequence[str]]) -> None:
        lines.append("| " + " | ".join(head) + " |")
        lines.append("|" + "---|" * len(head))
        lines.extend("| " + " | ".join(r) + " |" for r in rows)
        lines.append("")

    if comparison is not None:
        head, rows, rel_head, rel = comparison_tables(comparison)
        lines += ["## Comparison", ""]
        table(head, rows)
        table(rel_head, rel)
        lines += [f"![{n}]({f})" for n, f in files.get("comparison", {}).items()] + [""]
    for a, stem in zip(analyses, stems, strict=True):
        lines += [f"## {a.name} ({a.series.source})", ""]
        if a.partial:
            lines += [f"**PARTIAL**: {a.series.describe_damage()}", ""]
        table(["figure", "value"], flight_rows(a))
        if a.phases:
            table(PHASE_HEAD, phase_rows(a))
        if a.notes:
            lines += ["Notes:", ""] + [f"- {n}" for n in a.notes] + [""]
        lines += [f"![{n}]({f})" for n, f in files.get(stem, {}).items()] + [""]
    return "\n".join(lines)


def _html(analyses: Sequence[FlightAnalysis], stems: Sequence[str],
          comparison: Comparison | None, pngs: dict[str, dict[str, bytes]]) -> str:
    esc = html.escape
    parts = ["<!doctype html><html><head><meta charset='utf-8'><title>Flight analysis</title>",
             "<style>body{font-family:sans-serif;max-width:960px;margin:auto}"
             "table{border-collapse:collapse;margin:8px 0}td,th{border:1px solid #ccc;"
             "padding:2px 8px;text-align:right}td:first-child,th:first-child{text-align:left}"
             ".partial{background:#fee;padding:6px;border:1px solid #c00}img{max-width:100%}"
             "</style></head><body><h1>Flight analysis</h1>"]  # fmt: skip

    def table(head: Sequence[str] | None, rows: Sequence[Sequence[str]]) -> None:
        parts.append("<table>")
        if head:
            parts.append("<tr>" + "".join(f"<th>{esc(h)}</th>" for h in head) + "</tr>")
        parts.extend("<tr>" + "".join(f"<td>{esc(c)}</td>" for c in r) + "</tr>" for r in rows)
        parts.append("</table>")

    def images(figs: dict[str, bytes]) -> None:
        for name, data in figs.items():
            b64 = base64.b64encode(data).decode("ascii")
            parts.append(f"<p><img alt='{esc(name)}' src='data:image/png;base64,{b64}'></p>")

    if comparison is not None:
        head, rows, rel_head, rel = comparison_tables(comparison)
        parts.append("<h2>Comparison</h2>")
        table(head, rows)
        table(rel_head, rel)
        images(pngs.get("comparison", {}))
    for a, stem in zip(analyses, stems, strict=True):
        parts.append(f"<h2>{esc(a.name)} <small>({esc(a.series.source)})</small></h2>")
        if a.partial:
            parts.append(f"<p class='partial'><b>PARTIAL</b>: {esc(a.series.describe_damage())}</p>")
        table(["figure", "value"], flight_rows(a))
        if a.phases:
            table(PHASE_HEAD, phase_rows(a))
        if a.notes:
            parts.append("<ul>" + "".join(f"<li>{esc(n)}</li>" for n in a.notes) + "</ul>")
        images(pngs.get(stem, {}))
    parts.append("</body></html>")
    return "\n".join(parts)
