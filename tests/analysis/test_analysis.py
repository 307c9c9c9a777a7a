"""Analysis of a flight against the truth the log was made from; comparison; CSV round trip."""

from __future__ import annotations

import shutil
from dataclasses import replace

import numpy as np
import pytest

from gcs.analysis import analyze_flight, compare_flights
from gcs.analysis.compare import relative_pct
from gcs.errors import UserError
from gcs.logs import read_flight, write_csv
from tests.analysis.conftest import SHORT
from tests.analysis.logfactory import Flight, write_tlog


@pytest.fixture(scope="module")
def qgc(qgc_tlog):
    return analyze_flight(read_flight(qgc_tlog))


def test_energy_charge_and_peaks_match_the_plant(qgc):
    e = qgc.energy
    t0, t1 = qgc.series.battery.t_s[[0, -1]]
    charge_mah = (SHORT.charge_c(t1) - SHORT.charge_c(t0)) / 3.6
    assert e.source == "measured V*I"
    assert e.charge_mah == pytest.approx(charge_mah, rel=0.02)
    assert e.peak_current_a == pytest.approx(18.0, abs=0.01)
    mean_v = np.mean(qgc.series.battery.pack_voltage_v)
    assert e.energy_wh == pytest.approx(charge_mah / 1000 * mean_v, rel=0.02)
    assert e.min_cell_v == pytest.approx(np.min(qgc.series.battery.cell_voltages_v))
    assert e.min_cell_source == "cell voltages"


def test_soc_follows_the_plant_with_honest_bounds(qgc):
    t = qgc.track
    truth = np.array([SHORT.pack_soc(x) for x in t.t_s])
    rmse = np.sqrt(np.mean((t.soc - truth) ** 2))
    assert rmse < 0.02
    inside = np.abs(t.soc - truth) <= 3 * t.soc_sigma
    assert inside.mean() > 0.95
    assert t.mode == "per_cell" and t.current_mode == "current_measured"
    f = qgc.figures()
    assert f["soc_end_pct"] == pytest.approx(100 * truth[-1], abs=3 * f["soc_end_3sigma_pct"] / 3 + 0.5)
    # the autopilot's remaining % of the factory is the true SOC, rounded down
    assert f["autopilot_rms_diff_pct"] < 100 * rmse + 1.5


def test_phases_found_from_altitude_and_speed(qgc):
    names = [p.name for p in qgc.phases if p.duration_s > 3]
    assert names == ["takeoff", "cruise", "hover", "cruise", "landing"]
    hover = next(p for p in qgc.phases if p.name == "hover")
    assert hover.t_start_s == pytest.approx(0.55 * SHORT.duration_s, abs=2.0)
    assert hover.t_end_s == pytest.approx(0.75 * SHORT.duration_s, abs=2.0)
    phases = qgc.figures()["phases"]
    assert sum(p["energy_wh"] for p in phases) == pytest.approx(qgc.energy.energy_wh, rel=1e-6)
    assert next(p for p in phases if p["phase"] == "hover")["mean_power_w"] == pytest.approx(
        SHORT.hover_current_a * np.mean(qgc.series.battery.pack_voltage_v), rel=0.05)
    assert qgc.distance_m == pytest.approx(SHORT.speed_mps * 0.6 * SHORT.duration_s + 2 * SHORT.cruise_alt_m, rel=0.03)


def test_figures_are_json_ready_with_units(qgc):
    import json

    f = qgc.figures()
    text = json.dumps(f)  # no numpy types left
    assert '"energy_wh"' in text and '"soc_start_3sigma_pct"' in text
    assert f["partial"] is False and f["damage"] == []


def test_without_current_the_energy_comes_from_the_soc_and_says_so(px4_sitl_tlog):
    a = analyze_flight(read_flight(px4_sitl_tlog))
    assert a.track.mode == "pack_voltage_only" and a.track.current_mode == "voltage_only"
    assert "SOC drop" in a.energy.source and np.isnan(a.energy.peak_power_w)
    assert a.energy.min_cell_source == "pack voltage / 4 cells"
    assert any("SOC drop" in n for n in a.notes)


def test_prediction_from_the_sidecar_is_compared_with_the_flight(qgc_tlog, tmp_path):
    import json

    path = tmp_path / "with-sidecar.tlog"
    shutil.copy(qgc_tlog, path)
    sidecar = {"app_version": "0.1.0", "gaps": [],
               "prediction": {"source": "planned eepp route, whole mission", "route": "eepp",
                              "mission_energy_wh": 8.0, "mission_time_s": 110.0},
               "profile": {"source": "f450.toml", "pack": {"spec": "f450_4s1p_3300"}}}  # fmt: skip
    path.with_suffix(".json").write_text(json.dumps(sidecar))
    a = analyze_flight(read_flight(path))
    assert a.route == "eepp" and a.predicted_energy_wh == 8.0
    assert a.energy_error_pct == pytest.approx((a.energy.energy_wh - 8.0) / 8.0 * 100)
    assert a.spec_source.startswith("recording's vehicle profile")


def test_a_route_only_prediction_is_not_compared_with_the_whole_flight(qgc_tlog, tmp_path):
    """Older recordings of `eepp fly --map` and the app kept the route's energy without
    takeoff and landing: compared with a whole flight it reads as +40 % error."""
    import json

    path = tmp_path / "route-only.tlog"
    shutil.copy(qgc_tlog, path)
    sidecar = {"prediction": {"source": "planned eepp route", "energy_wh": 4.96, "time_s": 90.0}}
    path.with_suffix(".json").write_text(json.dumps(sidecar))
    a = analyze_flight(read_flight(path))
    assert np.isnan(a.predicted_energy_wh) and np.isnan(a.energy_error_pct)


def test_a_broken_sidecar_is_one_clear_error(logs_dir):
    path = write_tlog(logs_dir / "bad-sidecar.tlog", Flight(duration_s=20.0), speed=10.0)
    path.with_suffix(".json").write_text("{not json")
    with pytest.raises(UserError, match=r"bad-sidecar.json: the recording's sidecar is not valid JSON"):
        read_flight(path)


def test_comparison_follows_the_paper_table_5(logs_dir, qgc):
    longer = Flight(duration_s=150.0)
    path = write_tlog(logs_dir / "longer.tlog", longer, speed=10.0)
    other = replace(analyze_flight(read_flight(path)), route="eepp")
    spp = replace(qgc, route="spp")
    c = compare_flights([other, spp])
    assert c.reference_name == "spp"
    rel = {r["metric"]: r for r in c.relative}
    e = rel["energy_wh"]
    assert e["reference"] == "spp" and e["other"] == "eepp"
    assert e["diff_pct"] == pytest.approx((qgc.energy.energy_wh - other.energy.energy_wh) / qgc.energy.energy_wh * 100)
    assert e["diff_pct"] < 0  # the longer flight used more
    assert [r["name"] for r in c.rows] == ["eepp", "spp"]
    with pytest.raises(UserError, match="two or more flights"):
        compare_flights([qgc])
    assert np.isnan(relative_pct(0.0, 1.0)) and np.isnan(relative_pct(float("nan"), 1.0))


def test_csv_export_round_trips(qgc, tmp_path):
    path = write_csv(qgc.series, tmp_path / "flight.csv")
    back = read_flight(path)
    s = qgc.series
    assert back.format == "csv" and back.system_id == s.system_id and back.cell_count == 4
    np.testing.assert_array_equal(back.battery.cell_voltages_v, s.battery.cell_voltages_v)
    np.testing.assert_array_equal(back.battery.t_s, s.battery.t_s)
    np.testing.assert_array_equal(back.position.z_m, s.position.z_m)
    assert list(back.modes.mode) == list(s.modes.mode)
    again = analyze_flight(back)
    assert again.figures()["energy_wh"] == pytest.approx(qgc.figures()["energy_wh"])
    assert not list(tmp_path.glob(".*tmp"))  # no temporary file left behind


def test_log_with_other_cell_count_resizes_the_pack_spec(tmp_path):
    from tests.analysis.logfactory import UlogTopic, write_ulog

    fields = [("uint64_t", "timestamp"), ("float", "voltage_v"), ("float", "current_a"),
              ("float", "remaining"), ("uint8_t", "cell_count")]  # fmt: skip
    topic = UlogTopic("battery_status", fields, [(int(1e6 * (k + 1)), 6 * (4.1 - 0.001 * k), 10.0, 0.9, 6)
                                                 for k in range(60)])  # fmt: skip
    a = analyze_flight(read_flight(write_ulog(tmp_path / "six.ulg", [topic])))
    assert a.spec.ns == 6 and "resized to the log's 6 cells" in a.spec_source
    assert a.track.cell_soc.shape == (60, 6)


def test_link_gaps_from_the_sidecar_land_on_the_vehicle_clock(qgc_tlog, tmp_path):
    import json

    start = 1_760_000_000.0  # the factory's first wall time; the vehicle runs at 10x
    path = tmp_path / "gappy.tlog"
    shutil.copy(qgc_tlog, path)
    gaps = [{"start_unix_s": start + 5.0, "end_unix_s": start + 6.5, "duration_s": 1.5}]
    path.with_suffix(".json").write_text(json.dumps({"gaps": gaps}))
    s = read_flight(path)
    ((t0, t1),) = s.link_gaps_s
    assert (t0, t1) == pytest.approx((50.0, 65.0), abs=0.5)  # 10x vehicle time
    assert any("1 link gap(s)" in n for n in s.notes)


def test_missing_battery_telemetry_is_noted(qgc_tlog):
    s = read_flight(qgc_tlog)
    b = s.battery
    keep = (b.t_s < 40) | (b.t_s > 70)
    for name in ("t_s", "pack_voltage_v", "current_a", "remaining_pct", "consumed_mah", "consumed_wh"):
        setattr(b, name, getattr(b, name)[keep])
    b.cell_voltages_v = b.cell_voltages_v[keep]
    a = analyze_flight(s)
    assert any("battery telemetry missing 1 time(s), longest 3" in n for n in a.notes)


def test_smoother_pins_the_start_and_is_dropped_when_the_spec_does_not_fit(qgc_tlog, qgc):
    from battery.pack import load_pack_spec

    t = qgc.track
    truth0 = SHORT.pack_soc(t.t_s[0])
    assert t.smoothed and qgc.figures()["smoothed"]
    assert abs(t.soc_smooth[0] - truth0) <= abs(t.soc[0] - truth0) + 1e-4
    assert abs(qgc.soc_start - truth0) <= 3 * qgc.soc_start_sigma
    assert qgc.soc_start_sigma < t.soc_sigma[0]  # the whole flight narrows the start
    small = load_pack_spec().with_overrides({"capacity_ah": 1.0})  # the pack is 3.3 Ah
    wrong = analyze_flight(read_flight(qgc_tlog), small)
    assert not wrong.track.smoothed
    assert any("smoother dropped" in n for n in wrong.notes)
