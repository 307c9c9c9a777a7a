"""`eepp plan`: the table, the JSON object, the files, and one clear line on bad input."""

from __future__ import annotations

import json

import pytest
from PIL import Image

from gcs.cli import main
from planner.formats import read_plan, read_wpl
from planner.maps import load_map


def test_plan_demo_json_and_files(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["plan", "demo", "--out", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    spp, eepp = doc["routes"]["spp"], doc["routes"]["eepp"]
    assert eepp["energy_wh"] <= spp["energy_wh"]
    assert doc["saving_pct"] == pytest.approx(100 * (spp["energy_wh"] - eepp["energy_wh"]) / spp["energy_wh"])
    assert doc["visibility_lower_bound_m"] <= spp["distance_m"]
    for r in (spp, eepp):
        assert 0 < r["soc_left_pct"] < 100
        assert 150 < r["peak_power_w"] < 400
    assert set(doc["files"]) == {"spp_wpl", "spp_plan", "eepp_wpl", "eepp_plan", "geojson", "kml"}
    m = load_map("demo")
    mission = read_wpl(doc["files"]["eepp_wpl"])
    assert (mission.home_lat, mission.home_lon) == pytest.approx(m.takeoff)
    assert (mission.items[-1].lat, mission.items[-1].lon) == pytest.approx(m.landing, abs=1e-8)
    assert len(read_plan(doc["files"]["spp_plan"]).items) == len(read_wpl(doc["files"]["spp_wpl"]).items)
    geo = json.loads((out / "demo-routes.geojson").read_text())
    assert {f["properties"].get("name") for f in geo["features"] if f["properties"]["role"] == "route"} >= {"spp", "eepp", "visibility"}
    assert "<LineString>" in (out / "demo-routes.kml").read_text()


def test_plan_table_paper_model(tmp_path, capsys):
    assert main(["plan", "demo", "--model", "paper", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "Predicted energy, route (Wh, paper)" in text
    assert "Visibility-graph lower bound" in text
    assert "(SPP-EEPP)/SPP %" in text


def _bowtie_map(tmp_path):
    m = json.loads(json.dumps({
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "properties": {"role": "boundary"}, "geometry": {"type": "Polygon", "coordinates": [[
                [126.7200, 35.0530], [126.7230, 35.0530], [126.7230, 35.0555], [126.7200, 35.0555], [126.7200, 35.0530]]]}},
            {"type": "Feature", "properties": {"name": "bow"}, "geometry": {"type": "Polygon", "coordinates": [[
                [126.721, 35.054], [126.7215, 35.0545], [126.7215, 35.054], [126.721, 35.0545], [126.721, 35.054]]]}},
        ]}))
    path = tmp_path / "bow.geojson"
    path.write_text(json.dumps(m))
    return path


def _wall_map(tmp_path):
    path = tmp_path / "wall.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"role": "boundary"}, "geometry": {"type": "Polygon", "coordinates": [[
            [126.7200, 35.0530], [126.7230, 35.0530], [126.7230, 35.0555], [126.7200, 35.0555], [126.7200, 35.0530]]]}},
        {"type": "Feature", "properties": {"name": "wall"}, "geometry": {"type": "Polygon", "coordinates": [[
            [126.7195, 35.0541], [126.7235, 35.0541], [126.7235, 35.0543], [126.7195, 35.0543], [126.7195, 35.0541]]]}},
    ]}))
    return path


def _image_map(tmp_path):
    path = tmp_path / "map.png"
    Image.new("RGB", (50, 40), (255, 255, 0)).save(path)
    return path


@pytest.mark.parametrize(
    "make_args, message",
    [
        (lambda t: [str(_bowtie_map(t)), "--from", "35.0531,126.7201", "--to", "35.0554,126.7229"], "Self-intersection"),
        (lambda t: ["demo", "--from", "35.05368,126.72064"], "start .* inside obstacle 'warehouse'"),
        (lambda t: ["demo", "--to", "35.06,126.72"], "goal .* outside the map boundary"),
        (lambda t: [str(_wall_map(t)), "--from", "35.0531,126.7201", "--to", "35.0554,126.7229"], "no route"),
        (lambda t: [str(_image_map(t)), "--from", "35.0531,126.7201", "--to", "35.0554,126.7229"], "image without georeference"),
        (lambda t: ["demo", "--from", "north"], "--from: 'north': expected LAT,LON"),
        (lambda t: ["demo", "--from", "91,126.72"], "--from: '91,126.72': latitude 91 is outside -90..90"),
        (lambda t: ["demo", "--to", "35.05,-181"], "--to: '35.05,-181': longitude -181 is outside -180..180"),
        (lambda t: ["demo", "--from", "nan,126.72"], "--from: 'nan,126.72': expected LAT,LON"),
        (lambda t: [str(_image_map(t)), "--bounds", "-1,2,3", "--from", "-1,2"], "--bounds: '-1,2,3': expected S,W,N,E"),
        (lambda t: ["demo", "--from", "-33.86,151.2"], "start -33.8600000, 151.2000000 is outside the map boundary"),
        (lambda t: [str(t / "missing.geojson"), "--from", "1,2", "--to", "1,3"], "cannot read the map"),
    ],
)
def test_bad_input_one_line_exit_2_no_files(tmp_path, capsys, make_args, message):
    import re

    out = tmp_path / "out"
    code = main(["plan", *make_args(tmp_path), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("eepp: error: ")
    assert re.search(message, err), err
    assert not out.exists()


def _sydney_map(tmp_path):
    """A field in the southern hemisphere (Sydney): negative latitudes."""
    path = tmp_path / "sydney.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"role": "boundary"}, "geometry": {"type": "Polygon", "coordinates": [[
            [151.2000, -33.8700], [151.2030, -33.8700], [151.2030, -33.8675], [151.2000, -33.8675], [151.2000, -33.8700]]]}},
        {"type": "Feature", "properties": {"name": "hall"}, "geometry": {"type": "Polygon", "coordinates": [[
            [151.2010, -33.8692], [151.2020, -33.8692], [151.2020, -33.8683], [151.2010, -33.8683], [151.2010, -33.8692]]]}},
    ]}))
    return path


@pytest.mark.parametrize("style", ["space", "equals"])
def test_negative_coordinates_can_be_typed(tmp_path, capsys, style):
    # argparse took "-33.8699,..." for an option: "argument --from: expected one argument"
    path = _sydney_map(tmp_path)
    start, goal = "-33.8699,151.2001", "-33.8676,151.2029"
    opts = (["--from", start, "--to", goal] if style == "space"
            else [f"--from={start}", f"--to={goal}"])
    assert main(["plan", str(path), *opts, "--no-files", "--json"]) == 0, capsys.readouterr().err
    doc = json.loads(capsys.readouterr().out)
    assert doc["from"] == [-33.8699, 151.2001] and doc["to"] == [-33.8676, 151.2029]
    assert doc["routes"]["eepp"]["distance_m"] > 300


def test_negative_image_bounds_can_be_typed(tmp_path, capsys):
    path = tmp_path / "west.png"
    img = Image.new("RGB", (60, 50), (80, 120, 80))
    img.paste((250, 250, 10), (25, 20, 35, 30))
    img.save(path)
    code = main(["plan", str(path), "--bounds", "-12.0005,-77.0006,-12.0,-77.0", "--from", "-12.0004,-77.0005",
                 "--to", "-12.0001,-77.0001", "--no-files", "--json"])
    assert code == 0, capsys.readouterr().err
    assert json.loads(capsys.readouterr().out)["visibility_lower_bound_m"] > 40


def test_exported_geojson_and_kml_load_back_as_the_same_map(tmp_path, capsys):
    assert main(["plan", "demo", "--out", str(tmp_path), "--json"]) == 0
    files = json.loads(capsys.readouterr().out)["files"]
    demo = load_map("demo")
    for key in ("geojson", "kml"):
        again = load_map(files[key])
        assert len(again.obstacles) == len(demo.obstacles)
        for a, b in zip(again.obstacles, demo.obstacles, strict=True):
            assert a.hausdorff_distance(b) < 1e-7
        assert again.boundary.hausdorff_distance(demo.boundary) < 1e-7
        assert again.takeoff == pytest.approx(demo.takeoff)
        assert again.landing == pytest.approx(demo.landing)


def test_plan_an_image_map(tmp_path, capsys):
    img = Image.new("RGB", (120, 100), (80, 120, 80))
    for x in range(40, 80):
        for y in range(30, 70):
            img.putpixel((x, y), (250, 250, 10))
    path = tmp_path / "field.png"
    img.save(path)
    # 1 px = about 1 m
    code = main(["plan", str(path), "--bounds", "35.0530,126.7200,35.0539,126.72132",
                 "--from", "35.0531,126.7201", "--to", "35.0538,126.7212", "--no-files", "--json"])
    assert code == 0, capsys.readouterr().err
    doc = json.loads(capsys.readouterr().out)
    assert doc["routes"]["spp"]["distance_m"] >= doc["visibility_lower_bound_m"] > 130
    assert doc["files"] == {}


def test_a_set_that_fails_mid_way_writes_no_file(tmp_path, capsys):
    # the KML (the last file) cannot be written: the five before it used to stay
    out = tmp_path / "out"
    (out / "demo-routes.kml").mkdir(parents=True)
    assert main(["plan", "demo", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("eepp: error: ") and "demo-routes.kml: is a folder" in err and err.count("\n") == 1
    assert [p.name for p in out.iterdir()] == ["demo-routes.kml"]


def test_ctrl_c_while_writing_the_set_writes_no_file(tmp_path, capsys, monkeypatch):
    # Ctrl-C cannot be timed for real between two writes: raise it where the KML is made
    import planner.formats.kml as kml

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(kml, "kml_document", interrupted)
    out = tmp_path / "out"
    assert main(["plan", "demo", "--out", str(out)]) == 130
    assert list(out.iterdir()) == []


@pytest.mark.parametrize("make_out, message", [
    (lambda t: (t / "a-file").write_text("") or t / "a-file", r"--out .*a-file: is a file, not a folder"),
    (lambda t: (t / "a-file").write_text("") or t / "a-file" / "sub", r"--out .*sub: .*a-file is a file, not a folder"),
    (lambda t: "/sys", r"/sys: permission denied, cannot write demo-spp.waypoints there"),  # read-only even for root
    (lambda t: "/sys/eepp-out", r"--out /sys/eepp-out: cannot create the folder \(Operation not permitted\)"),
])
def test_a_bad_out_folder_is_one_clear_line(tmp_path, capsys, make_out, message):
    import re

    assert main(["plan", "demo", "--out", str(make_out(tmp_path))]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and re.search(message, err), err
    assert ".tmp" not in err and "Errno" not in err
