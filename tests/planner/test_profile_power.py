"""The vehicle profile and the shared physics power model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.errors import PlanError
from planner.power import G, PowerModel
from planner.profile import load_profile


def test_default_profile_sections():
    p = load_profile()
    assert p.airframe.mass_kg == 1.41
    assert p.airframe.n_rotors == 4
    assert p.airframe.rotor_radius_m == pytest.approx(0.127)
    assert (p.flight.v_min_mps, p.flight.v_max_mps, p.flight.a_max_mps2) == (0.0, 5.0, 0.5)
    assert p.flight.cruise_alt_m == 30.0
    assert p.pack["spec"] == "f450_4s1p_3300"
    assert p.dynamics["arm_length_m"] == pytest.approx(0.225)
    assert p.dynamics["izz_kgm2"] > p.dynamics["ixx_kgm2"] > 0


def test_hover_power_in_the_f450_range():
    pm = PowerModel(load_profile().airframe)
    hover = pm.hover_power_w()
    assert 150.0 <= hover <= 220.0
    # momentum theory by hand: ideal power / FM / efficiency + avionics
    a = load_profile().airframe
    T = a.mass_kg * G
    ideal = T * math.sqrt(T / a.n_rotors / (2 * a.air_density_kgpm3 * a.disk_area_m2))
    assert hover == pytest.approx(ideal / a.figure_of_merit / a.motor_esc_efficiency + a.avionics_power_w, rel=1e-9)


def test_power_behaves_physically():
    pm = PowerModel(load_profile().airframe)
    hover = pm.hover_power_w()
    assert pm.flight_power_w(5.0) < hover  # translational lift at low speed
    assert pm.flight_power_w(20.0) > hover  # parasite power dominates fast
    assert pm.flight_power_w(0.0, climb_mps=1.5) > hover > pm.flight_power_w(0.0, climb_mps=-0.7)
    assert pm.flight_power_w(3.0, 0.5) > pm.flight_power_w(3.0)
    # the thrust the simulated vehicle passes in gives the same power
    T = pm.thrust_n(3.0, 0.5)
    assert pm.electrical_power_w(T, 3.0, 0.0) == pytest.approx(pm.flight_power_w(3.0, 0.5))
    assert isinstance(pm.electrical_power_w(T, 3.0, 0.0), float)


def test_power_scalar_and_array_agree():
    pm = PowerModel(load_profile().airframe)
    v = np.linspace(0.0, 12.0, 13)
    arr = pm.flight_power_w(v, 0.3, 0.5)
    assert arr == pytest.approx([pm.flight_power_w(float(x), 0.3, 0.5) for x in v])


def test_induced_velocity_solves_glauert():
    pm = PowerModel(load_profile().airframe)
    for V, vc in ((0.0, 0.0), (5.0, 0.0), (2.0, 1.5), (8.0, -0.5)):
        vi = pm.induced_velocity_mps(3.5, V, vc)
        vh2 = 3.5 / pm._two_rho_area
        assert vi * math.sqrt(V**2 + (vc + vi) ** 2) == pytest.approx(vh2, rel=1e-9)


def _write(tmp_path, text):
    base = (load_profile.__globals__["resources"].files("planner.data.profiles") / "f450.toml").read_text()
    path = tmp_path / "p.toml"
    path.write_text(text(base))
    return path


def test_unknown_key_is_named(tmp_path):
    path = _write(tmp_path, lambda b: b.replace("[flight]\n", "[flight]\nv_maxx_mps = 3\n"))
    with pytest.raises(PlanError, match=r"\[flight\]: unknown key 'v_maxx_mps'"):
        load_profile(path)


def test_missing_key_and_bad_values(tmp_path):
    with pytest.raises(PlanError, match="missing key 'mass_kg'"):
        load_profile(_write(tmp_path, lambda b: b.replace("mass_kg = 1.41\n", "")))
    with pytest.raises(PlanError, match="'mass_kg' must be a number"):
        load_profile(_write(tmp_path, lambda b: b.replace("mass_kg = 1.41", 'mass_kg = "heavy"')))
    with pytest.raises(PlanError, match="corner_speed_rule"):
        load_profile(_write(tmp_path, lambda b: b.replace('corner_speed_rule = "fillet"', 'corner_speed_rule = "drift"')))
    with pytest.raises(PlanError, match="not valid TOML"):
        load_profile(_write(tmp_path, lambda b: b + "\n[[[\n"))
    with pytest.raises(PlanError, match="cannot read"):
        load_profile(tmp_path / "absent.toml")


def test_with_flight_checks_values():
    p = load_profile()
    assert p.with_flight(safety_radius_m=8.0).flight.safety_radius_m == 8.0
    with pytest.raises(PlanError, match="v_max_mps"):
        p.with_flight(v_max_mps=-1.0)


def test_optional_flight_keys_default_to_the_paper_way(tmp_path):
    text = lambda b: "\n".join(  # noqa: E731
        line for line in b.splitlines()
        if line.split("=")[0].strip() not in ("trajectory", "climb_fast_mps", "climb_slow_alt_m",
                                               "climb_accel_mps2", "alt_accept_m", "descent_blend_alt_m",
                                               "takeoff_delay_s", "landed_delay_s"))
    f = load_profile(_write(tmp_path, text)).flight
    assert f.trajectory == "paper" and f.jerk_mps3 == 0.0 and f.takeoff_delay_s == 0.0
    assert f.climb_legs(0.0, 30.0) == [(30.0 / f.climb_rate_mps, f.climb_rate_mps)]
    assert f.descent_legs(30.0) == [(25.0 / 1.5, -1.5), (5.0 / 0.7, -0.7)]
    with pytest.raises(PlanError, match="'trajectory' must be one of"):
        load_profile(_write(tmp_path, lambda b: b.replace('trajectory = "paper"', 'trajectory = "ardupilot"')))
    with pytest.raises(PlanError, match="'landed_delay_s' must be >= 0"):
        load_profile(_write(tmp_path, lambda b: b.replace("landed_delay_s = 2.9", "landed_delay_s = -1")))


def test_px4_climb_slows_along_its_braking_law():
    f = load_profile().with_flight(trajectory="px4", jerk_mps3=4.0).flight
    legs = f.climb_legs(0.0, 30.0)
    assert legs[0] == pytest.approx((10.0 / 1.5, 1.5))  # MPC_TKO_SPEED below MPC_LAND_ALT1
    assert legs[1][1] == pytest.approx(3.0)  # then MPC_Z_V_AUTO_UP
    # then the approach: 3 m/s down to the acceptance at 0.8 m below, slower than at 3 m/s
    assert legs[2][1] < 3.0
    climbed = sum(d * v for d, v in legs)
    assert climbed == pytest.approx(30.0 - f.alt_accept_m)
