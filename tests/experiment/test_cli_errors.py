"""Bad input to `eepp experiment` / `eepp calibrate`: one line on stderr, exit code 2."""

from __future__ import annotations

import pytest

from gcs.cli import main


@pytest.mark.parametrize(
    "argv, says",
    [
        (["experiment", "--repeat", "0"], "--repeat must be at least 1"),
        (["experiment", "--wind", "-1"], "--wind must be >= 0"),
        (["experiment", "--jobs", "0"], "--jobs must be at least 1"),
        (["experiment", "--method", "voronoi"], "invalid choice: 'voronoi'"),
        (["experiment", "--random-maps", "0"], "--random-maps must be at least 1"),
        (["experiment", "--time-limit", "0"], "--time-limit must be a positive number of minutes"),
        (["experiment", "--map", "/nonexistent/site.geojson"], "cannot read the map"),
        (["calibrate", "/nonexistent/flight.tlog"], "no such file"),
        (["calibrate", "--fit", "mass_kg", "x.tlog"], "--fit: 'mass_kg' is not a fittable"),
        (["fly", "--map", "demo", "--from", "-91,0", "--to", "1,1"], "--from: '-91,0': latitude -91 is outside -90..90"),
        (["fly", "--map", "demo", "--from", "1,1", "--to", "1,x"], "--to: '1,x': expected LAT,LON"),
        (["plan", "demo", "--nope"], "unrecognized arguments: --nope"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(argv, says, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("eepp: error: ") and says in err[-1]
    assert not any("Traceback" in line for line in err)


def test_fly_accepts_negative_coordinates():
    # "--from -33.86,151.2" was "argument --from: expected one argument"
    from gcs.cli import build_parser

    args = build_parser().parse_args(["fly", "--map", "demo", "--from", "-33.86,151.2", "--to", "-33.85,-0.5"])
    assert args.start == (-33.86, 151.2) and args.goal == (-33.85, -0.5)


def test_calibrate_refuses_a_log_that_is_not_a_flight(tmp_path, capsys):
    junk = tmp_path / "notes.tlog"
    junk.write_text("not a log\n")
    assert main(["calibrate", str(junk), "--out", str(tmp_path / "p.toml")]) == 2
    assert "not a flight log" in capsys.readouterr().err
    assert not (tmp_path / "p.toml").exists()  # nothing half-written
