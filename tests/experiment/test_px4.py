"""The whole app path against what PX4 SITL really sends (the built-in vehicle's
`--battery px4sitl`): no current, the pack voltage in cell slot 0, PX4 mode names.

A mission is flown through the MAVSDK link with the live estimator and the recorder, then
the recording is analysed as `eepp analyze` does; every place that shows battery figures
must say that the current was not measured and that only the pack voltage was known.
"""

from __future__ import annotations

import asyncio
import re

import numpy as np
import pytest

from battery.pack import PackSpec
from gcs.analysis import analyze_flight
from gcs.experiment.flight import fly_mission
from gcs.experiment.flown import analyse_recording, armed_interval
from gcs.experiment.planning import plan_experiment
from gcs.experiment.results import FlightResult
from gcs.experiment.vehicle import VehicleOptions
from gcs.logs import read_flight
from planner.profile import load_profile

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def px4_flight(tmp_path_factory):
    workdir = tmp_path_factory.mktemp("px4sitl")
    planned = plan_experiment("demo", None, "paper")
    profile = load_profile()
    spec = PackSpec.from_profile_section(profile.pack)
    options = VehicleOptions(home=planned.home, speed=100.0, seed=3, battery="px4sitl")
    with options.vehicle(workdir) as vehicle:
        log = asyncio.run(asyncio.wait_for(
            fly_mission(vehicle.url, planned.missions["eepp"], workdir, spec=spec, profile=profile),
            timeout=120.0,
        ))
    return log, spec, vehicle.truth_path


def test_flight_completes_with_px4_mode_names(px4_flight):
    log, _, _ = px4_flight
    assert log.completed
    assert log.autopilot == "px4"
    assert "AUTO.MISSION" in log.modes
    # PX4's names (the live link's), never pymavlink's "MISSION"/"LOITER" for the same modes
    px4_name = re.compile(r"AUTO\.[A-Z_]+|MANUAL|ALTCTL|POSCTL|OFFBOARD|STABILIZED|ACRO|RATTITUDE")
    assert all(px4_name.fullmatch(m) for m in log.modes), log.modes
    # on the ground in hold, then the mission: the start came from the operator, in order
    assert log.modes.index("AUTO.LOITER") < log.modes.index("AUTO.MISSION"), log.modes


def test_live_path_says_current_not_measured_and_pack_voltage_only(px4_flight):
    log, _, _ = px4_flight
    assert not log.current_seen  # -1 A never became "0 A" or a number
    assert any("pack" in note.lower() for note in log.battery_notes), log.battery_notes
    assert log.summary["estimator_mode"] == "pack_voltage_only"
    assert 0.3 < log.summary["soc_pct"] / 100.0 <= 1.0


def test_analysis_of_the_recording_flags_it(px4_flight):
    log, spec, truth = px4_flight
    series = read_flight(log.recording)
    assert not series.current_measured
    assert series.pack_voltage_only
    b = series.battery
    assert np.all(np.isnan(b.current_a))
    assert np.nanmin(b.pack_voltage_v) > 3.0 * spec.ns  # a pack voltage, not one cell's
    analysis = analyze_flight(series, spec)
    assert analysis.track is not None
    assert analysis.track.current_mode == "voltage_only"
    assert analysis.track.mode == "pack_voltage_only"
    assert analysis.energy.source != "measured V*I"
    assert any("current" in n for n in analysis.notes)
    # the experiment's own figures: no energy integral, flags carried to the report
    r = analyse_recording(log.recording, truth, FlightResult("eepp", 0, 3, 0.0, 0.0, "", ok=False), spec)
    assert r.ok and not r.current_measured and r.pack_voltage_only
    assert np.isnan(r.energy_wh) and np.isnan(r.peak_power_w)
    t0, t1 = armed_interval(series)
    assert 100.0 < t1 - t0 < 400.0  # the whole mission was flown (vehicle seconds)


def test_calibration_refuses_a_recording_without_current(px4_flight, tmp_path, capsys):
    from gcs.cli import main

    log, _, _ = px4_flight
    assert main(["calibrate", str(log.recording), "--out", str(tmp_path / "p.toml")]) == 2
    assert "did not measure current" in capsys.readouterr().err
    assert not (tmp_path / "p.toml").exists()
