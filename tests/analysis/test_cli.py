"""`eepp analyze` end to end: JSON figures, reports, folders in parallel, bad input."""

from __future__ import annotations

import base64
import json
import shutil
import subprocess
import sys

from gcs.cli import main


def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(["analyze", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_json_is_one_object_of_figures(capsys, qgc_tlog):
    code, out, err = run_cli(capsys, str(qgc_tlog), "--json")
    assert code == 0
    assert len(out.strip().splitlines()) == 1
    obj = json.loads(out)
    (flight,) = obj["flights"]
    assert flight["energy_source"] == "measured V*I" and flight["energy_wh"] > 1
    assert obj["comparison"] is None and obj["failed"] == [] and obj["partial"] is False


def test_text_output_names_the_figures(capsys, qgc_tlog):
    code, out, _ = run_cli(capsys, str(qgc_tlog))
    assert code == 0
    assert "SOC start (%)" in out and "energy (Wh)" in out and "phases: " in out


def test_html_report_is_self_contained(capsys, qgc_tlog, tmp_path):
    code, out, _ = run_cli(capsys, str(qgc_tlog), "--out", str(tmp_path), "--csv")
    assert code == 0
    html = (tmp_path / "qgc.html").read_text()
    start = html.index("data:image/png;base64,") + len("data:image/png;base64,")
    png = base64.b64decode(html[start : html.index("'", start)])
    assert png.startswith(b"\x89PNG")
    assert "<img" in html and "src='qgc-" not in html  # embedded, not linked
    assert {p.name for p in tmp_path.glob("*.png")} == {"qgc-soc.png", "qgc-power.png", "qgc-track.png"}
    assert (tmp_path / "qgc.csv").is_file()
    assert f"report: {tmp_path / 'qgc.html'}" in out


def test_folder_in_parallel_with_comparison_and_a_bad_file(
    capsys, qgc_tlog, px4_sitl_tlog, cell_ulog, tmp_path
):
    folder = tmp_path / "flights"
    folder.mkdir()
    for path in (qgc_tlog, px4_sitl_tlog, cell_ulog):
        shutil.copy(path, folder / path.name)
    (folder / "broken.tlog").write_bytes(b"garbage" * 50)
    out_dir = tmp_path / "report"
    code, out, err = run_cli(capsys, str(folder), "--compare", "--json", "--jobs", "2",
                             "--out", str(out_dir), "--format", "md")  # fmt: skip
    assert code == 2  # one file was bad: reported, and the rest analysed
    obj = json.loads(out)
    assert [f["name"] for f in obj["flights"]] == ["cells", "px4sitl", "qgc"]
    assert len(obj["failed"]) == 1 and "broken.tlog: not a flight log" in obj["failed"][0]["error"]
    assert obj["comparison"]["reference"] == "cells"
    assert "eepp: error:" in err and "broken.tlog" in err and "Traceback" not in err
    assert "4/4" in err  # the progress bar went to stderr, not into the JSON
    md = (out_dir / "report.md").read_text()
    assert "## Comparison" in md and "![energy](comparison-energy.png)" in md
    assert (out_dir / "comparison-energy.png").is_file()


def test_a_file_that_is_no_log_is_one_line_and_exit_2(tmp_path):
    path = tmp_path / "bad.tlog"
    path.write_bytes(b"plain text " * 30)
    done = subprocess.run([sys.executable, "-m", "gcs", "analyze", str(path), "--json"],
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    assert done.returncode == 2
    assert done.stdout == ""
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("eepp: error: ") and "not a flight log" in lines[0]


def test_an_empty_file_and_a_missing_one(capsys, tmp_path):
    (tmp_path / "empty.ulg").write_bytes(b"")
    code, out, err = run_cli(capsys, str(tmp_path / "empty.ulg"))
    assert code == 2 and out == "" and err.strip().endswith("empty.ulg: empty file")
    code, out, err = run_cli(capsys, str(tmp_path / "nowhere"))
    assert code == 2 and "nowhere: no such file or folder" in err


def test_compare_needs_two_flights(capsys, qgc_tlog):
    code, out, err = run_cli(capsys, str(qgc_tlog), "--compare")
    assert code == 2 and out == ""
    assert err.strip() == "eepp: error: --compare needs two or more readable flights, got 1"


def test_a_truncated_log_is_analysed_and_marked_partial(capsys, qgc_tlog, tmp_path):
    data = qgc_tlog.read_bytes()
    path = tmp_path / "cut.tlog"
    path.write_bytes(data[: len(data) // 2])
    code, out, _ = run_cli(capsys, str(path), "--json")
    assert code == 0
    (flight,) = json.loads(out)["flights"]
    assert flight["partial"] is True and flight["damage"][0]["kind"] == "truncated"
    assert flight["notes"][0].startswith("PARTIAL: truncated at byte ")
    code, out, _ = run_cli(capsys, str(path))
    assert "PARTIAL" in out.splitlines()[0]


def test_a_log_cut_at_a_frame_boundary_is_analysed_and_flagged(capsys, qgc_tlog, tmp_path):
    from tests.analysis.test_tlog import _cut_at_a_frame_boundary

    path, total, kept = _cut_at_a_frame_boundary(qgc_tlog, tmp_path, with_bytes=False)
    code, out, _ = run_cli(capsys, str(path), "--json")
    assert code == 0  # analysed: what is there is real data, but said loudly
    (flight,) = json.loads(out)["flights"]
    assert flight["partial"] is True and flight["damage"][0]["kind"] == "truncated"
    assert flight["notes"][0].startswith("PARTIAL: truncated at byte ")
    assert f"{total - kept:,} of {total:,} frames" in flight["notes"][0]
    code, out, _ = run_cli(capsys, str(path))
    assert "PARTIAL" in out.splitlines()[0] and "the end of the flight is missing" in out


def test_an_empty_recording_in_a_folder_is_listed_and_the_rest_analysed(capsys, qgc_tlog, tmp_path):
    # an aborted session (Ctrl-C before connecting) left an empty .tlog: analyze exited 2
    folder = tmp_path / "recordings"
    folder.mkdir()
    shutil.copy(qgc_tlog, folder / "flight.tlog")
    (folder / "aborted.tlog").write_bytes(b"")
    code, out, err = run_cli(capsys, str(folder), "--json", "--jobs", "1")
    assert code == 0, err
    obj = json.loads(out)
    assert [f["name"] for f in obj["flights"]] == ["flight"]
    assert obj["skipped"] == [{"path": str(folder / "aborted.tlog"), "reason": "empty file"}]
    assert obj["failed"] == []
    assert f"eepp: skipped {folder / 'aborted.tlog'}: empty file" in err
    code, out, err = run_cli(capsys, str(folder / "aborted.tlog"))  # named: still an error
    assert code == 2 and "aborted.tlog: empty file" in err
