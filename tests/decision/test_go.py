"""Go / no-go: verdicts, reasons, and `eepp plan` saying NO-GO where the route cannot be flown."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gcs.cli import main
from gcs.decision.go import NO_GO, charged_pack, decide
from gcs.decision.needed import (
    CALM,
    MODEL_MARGIN,
    Wind,
    needed_for_route,
    needed_remaining,
    parse_wind,
)
from gcs.errors import UserError
from planner.predict import predict_remaining
from tests.planner.helpers import box, latlon, local_map


def test_needed_is_the_planner_prediction_plus_margin_and_wind(long_plan):
    result, mission, profile, spec = long_plan
    home = (mission.home_lat, mission.home_lon, 0.0)
    calm = needed_remaining(mission, 0, home, profile)
    assert calm.model_j == pytest.approx(predict_remaining(mission, 0, home, profile).energy_j, rel=1e-9)
    assert calm.upper_j == pytest.approx(calm.model_j * (1 + MODEL_MARGIN))
    head = needed_remaining(mission, 0, home, profile, Wind(8.0, 90.0))  # the route runs east
    worst = needed_remaining(mission, 0, home, profile, Wind(8.0))
    assert head.wind_j > 0.1 * 3600 and worst.wind_j >= head.wind_j - 1e-6


def test_long_mission_low_soc_headwind_is_no_go(long_plan):
    result, mission, profile, spec = long_plan
    full = decide(needed_for_route(result.eepp), charged_pack(spec, 1.0), spec)
    assert full.go, full.reason
    d = decide(needed_for_route(result.eepp, Wind(8.0, 90.0)), charged_pack(spec, 0.6), spec, 20.0)
    assert d.verdict == NO_GO and not d.go
    assert d.margin_j < 0 and "NO-GO: needs up to" in d.reason and "short" in d.reason
    doc = d.as_dict()
    assert doc["needed_upper_wh"] > doc["usable_lower_wh"] * 0.8
    assert doc["reserve_pct"] == 20.0


def test_reserve_changes_the_verdict(long_plan):
    result, _, _, spec = long_plan
    needed = needed_for_route(result.eepp, CALM)
    cells = charged_pack(spec, 1.0)
    assert decide(needed, cells, spec, 0.0).go
    assert not decide(needed, cells, spec, 95.0).go


def test_bad_wind_and_reserve():
    assert parse_wind("5,270") == Wind(5.0, 270.0)
    assert parse_wind("3") == Wind(3.0, None)
    for bad in ("x", "5,", "-1", "5,1000", "1,2,3"):
        with pytest.raises(UserError, match="--wind"):
            parse_wind(bad)
    assert main(["plan", "demo", "--no-files", "--reserve", "150"]) == 2


def test_plan_cli_says_no_go_where_the_route_cannot_be_flown(tmp_path, capsys):
    """A 3 km trip around one obstacle: more than a 3.3 Ah 4S pack can fly to its floor."""
    m, frame = local_map([(-100, -400), (3200, -400), (3200, 400), (-100, 400)], [box(1400, -150, 200, 300)])
    features = [{"type": "Feature", "properties": {"role": "boundary"},
                 "geometry": {"type": "Polygon", "coordinates": [list(m.boundary.exterior.coords)]}}]
    features += [{"type": "Feature", "properties": {"role": "obstacle"},
                  "geometry": {"type": "Polygon", "coordinates": [list(o.exterior.coords)]}} for o in m.obstacles]
    path = tmp_path / "far.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "features": features}))
    a, b = latlon(frame, 0, 0), latlon(frame, 3000, 0)
    args = ["plan", str(path), "--from", f"{a[0]},{a[1]}", "--to", f"{b[0]},{b[1]}", "--no-files"]
    assert main(args + ["--json", "--wind", "4"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["go"] is False and doc["needed_upper_wh"] > doc["usable_lower_wh"]
    assert doc["reserve_pct"] == 20.0 and doc["go_reason"].startswith("NO-GO")
    assert doc["go_routes"]["spp"]["go"] is False
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "NO-GO" in text and "EEPP NO-GO: needs up to" in text


@pytest.mark.parametrize("cells, current, said", [
    (True, True, None),
    (True, False, "voltage only: the vehicle reports no current, so the SOC"),
    (False, True, "pack voltage only: the vehicle reports the pack voltage only"),
    (False, False, "voltage only: the vehicle reports no current and the pack voltage only"),
])
def test_the_verdict_says_what_the_telemetry_lacked(long_plan, cells, current, said):
    """PX4 SITL sends no current and only the pack voltage: its verdict must say it was read
    from the voltage (a wider SOC), and a full-telemetry verdict must not."""
    from battery.estimator import PackEstimator
    from battery.measurement import Measurement
    from gcs.decision.usable import CellStates

    result, _, _, spec = long_plan
    volts = [float(v) for v in spec.cell.ocv.voltage(np.full(spec.ns, 0.9))]
    est = PackEstimator(spec)
    est.update(Measurement(0.0, 0.0 if current else None, volts if cells else None, float(sum(volts))))
    d = decide(needed_for_route(result.eepp, CALM), CellStates.from_estimator(est), spec)
    if said is None:
        assert "voltage" not in d.reason and d.as_dict()["usable"]["basis"] == ""
    else:
        assert said in d.reason, d.reason
        assert d.as_dict()["usable"]["basis"] in d.reason
