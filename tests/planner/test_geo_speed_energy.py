"""Projection round trip, the speed profile, and the two energy models."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.energy import PaperModel, PhysicsModel, make_model
from planner.errors import PlanError
from planner.geo import LocalFrame
from planner.power import G
from planner.profile import load_profile
from planner.speed import corner_speed, speed_profile

PROFILE = load_profile()


def test_round_trip_within_a_millimetre_over_10_km():
    frame = LocalFrame(35.0536, 126.7203)
    rng = np.random.default_rng(3)
    xy = rng.uniform(-10_000, 10_000, size=(500, 2))
    back = frame.latlon_to_xy(frame.xy_to_latlon(xy))
    assert np.max(np.abs(back - xy)) < 1e-3
    ll = np.column_stack([rng.uniform(34.95, 35.15, 500), rng.uniform(126.6, 126.85, 500)])
    again = frame.xy_to_latlon(frame.latlon_to_xy(ll))
    # 1 mm is about 9e-9 degrees of latitude
    assert np.max(np.abs(again - ll)) < 9e-9
    # distances from the origin are true ellipsoidal distances (pyproj.Geod)
    from pyproj import Geod

    lat, lon = frame.to_gps(7000.0, 0.0)
    _, _, dist = Geod(ellps="WGS84").inv(126.7203, 35.0536, lon, lat)
    assert dist == pytest.approx(7000.0, abs=1e-3)


def test_speed_profile_reaches_cruise_only_after_25_m():
    f = PROFILE.flight
    # 25 m to reach 5 m/s from rest at 0.5 m/s^2: a 50 m leg just reaches v_max
    prof = speed_profile(np.array([[0.0, 0.0], [50.0, 0.0]]), f)
    assert prof.plateau_mps[0] == pytest.approx(5.0)
    assert prof.duration_s == pytest.approx(20.0)  # 10 s up, 10 s down
    # a 30 m leg is a triangle: peak sqrt(a L), time 2 sqrt(L / a)
    prof = speed_profile(np.array([[0.0, 0.0], [30.0, 0.0]]), f)
    assert prof.plateau_mps[0] == pytest.approx(math.sqrt(15.0))
    assert prof.duration_s == pytest.approx(2 * math.sqrt(30 / 0.5))
    s = prof.sample(0.05)
    assert s["v_mps"].max() <= math.sqrt(15.0) + 1e-9
    assert s["s_m"][-1] == pytest.approx(30.0)
    assert np.all(np.abs(s["a_mps2"]) <= f.a_max_mps2 + 1e-12)


def test_corner_speed_rules():
    f = PROFILE.flight
    assert corner_speed(0.0, f) == f.v_max_mps
    assert corner_speed(math.pi / 2, f) == pytest.approx(math.sqrt(f.a_max_mps2 * f.acceptance_radius_m))
    assert corner_speed(math.pi, f) == pytest.approx(0.0, abs=1e-6)
    assert corner_speed(0.3, PROFILE.with_flight(corner_speed_rule="stop").flight) == 0.0


def test_physics_energy_matches_its_power_trace():
    model = PhysicsModel(PROFILE)
    xy = np.array([[0, 0], [80, 0], [80, 30], [150, 60], [150, 61]], dtype=float)
    t, e = model.route_cost(xy)
    ts, ps = model.power_trace(xy, 0.01)
    assert ts[-1] == pytest.approx(t, rel=1e-9)
    assert np.trapezoid(ps, ts) == pytest.approx(e, rel=2e-3)
    assert t == pytest.approx(speed_profile(xy, PROFILE.flight).duration_s, rel=1e-9)


def test_stop_rule_hovers_while_it_yaws():
    stop = PROFILE.with_flight(corner_speed_rule="stop")
    xy = np.array([[0, 0], [60, 0], [60, 60]], dtype=float)
    t, e = PhysicsModel(stop).route_cost(xy)
    t_straight, _ = PhysicsModel(stop).route_cost(np.array([[0, 0], [60, 0]], dtype=float))
    assert t == pytest.approx(2 * t_straight + 90 / stop.flight.yaw_rate_dps)


def test_paper_model_equations_by_hand():
    m = PaperModel(PROFILE)
    a = PROFILE.airframe
    b_h = a.mass_kg**1.5 * math.sqrt(G**3 / (2 * 1.225 * math.pi * 0.127**2 * 4))
    assert m.b_h == pytest.approx(b_h)
    # 80 m edge, v_min = 0: t_a = t_d = 10 s, b1 = 25 m, t_n = 30 / 5 = 6 s
    t, p = m.edge(80.0, 0.7)
    b_n = 1.41 * 125 / (2 * 30)
    assert t == pytest.approx(26.0)
    assert p == pytest.approx(b_h + 1.41 * 0.5 * 5 + b_n)
    # a 30 m edge is shorter than 2 b1 = 50 m: triangle with v_p = sqrt(a L)
    t, p = m.edge(30.0, 0.0)
    vp = math.sqrt(0.5 * 30)
    assert t == pytest.approx(2 * vp / 0.5)
    assert p == pytest.approx(b_h + 1.41 * 0.5 * vp)
    with pytest.raises(PlanError, match="negative cruise time"):
        PaperModel(PROFILE, short_edges="literal").edge(30.0, 0.0)


def test_paper_turn_terms_with_nonzero_v_min():
    prof = PROFILE.with_flight(v_min_mps=1.0)
    m = PaperModel(prof)
    alpha = math.pi / 2  # a right-angle corner: tan(pi/2 - alpha/2) = 1
    t, p = m.edge(100.0, math.pi - alpha)
    t_a = 4 / 0.5
    b1 = t_a * 1 + 0.5 * t_a * 4
    b2 = 1 / 0.5
    t_c = 2 * 1 / 0.5
    t_n = (100 - 2 * (b1 + b2)) / 5
    assert t == pytest.approx(2 * t_a + t_n + t_c)
    assert p == pytest.approx(m.b_h + 1.41 * 0.5 * 4 + 1.41 * 125 / (2 * (100 - 2 * (b1 + b2))) + 1.41 * 0.5 / 4)


def test_unknown_model():
    with pytest.raises(PlanError, match="unknown energy model"):
        make_model("magic", PROFILE)


PX4 = PROFILE.with_flight(trajectory="px4", a_max_mps2=3.0, jerk_mps3=4.0, corner_accel_mps2=1.5)


def test_px4_braking_law_and_corner_speed_by_hand():
    from planner.speed import brake_speed

    f = PX4.flight
    # computeMaxSpeedFromDistance(j=4, a=3, d=10, 0): v^2 + 9 v = 60 -> v = (-9 + sqrt(321)) / 2
    assert brake_speed(10.0, 0.0, f) == pytest.approx((-9.0 + math.sqrt(321.0)) / 2.0)
    # ... and it slows to the final speed: v^2 + 9 v = 2 a d + v_f^2 at d = 0 is below v_f
    assert brake_speed(0.0, 2.0, f) < 2.0
    # without a jerk limit it is the constant-deceleration sqrt(2 a d)
    assert brake_speed(10.0, 0.0, PROFILE.flight) == pytest.approx(math.sqrt(2 * 0.5 * 10.0))
    # computeMaxSpeedInWaypoint at 90 degrees: sqrt(a_c r tan(45 deg)) with a_c = 0.5 * 3
    assert corner_speed(math.pi / 2, f) == pytest.approx(math.sqrt(1.5 * 2.0))


def test_px4_profile_is_one_consistent_flight():
    xy = np.array([[0.0, 0.0], [60.0, 0.0], [60.0, 40.0], [100.0, 70.0], [100.0, 95.0]])
    model = PhysicsModel(PX4)
    prof = speed_profile(xy, PX4.flight)
    t, e = model.route_cost(xy)
    assert prof.duration_s == pytest.approx(t)  # the search's per-vertex terms add up to the profile
    s = prof.sample(0.02)
    assert s["t_s"][-1] == pytest.approx(t, rel=1e-6)
    assert np.max(s["v_mps"]) <= PX4.flight.v_max_mps + 1e-9
    assert np.max(np.abs(s["a_mps2"])) <= PX4.flight.a_max_mps2 + 1e-9
    # the jerk limit: acceleration changes at most j * dt between samples (away from phase joints)
    assert np.percentile(np.abs(np.diff(s["a_mps2"])) / 0.02, 90) <= PX4.flight.jerk_mps3 + 1e-6
    # energy of the per-vertex terms == the integral of the sampled power trace
    tt, p = model.power_trace(xy, 0.02)
    assert np.trapezoid(p, tt) == pytest.approx(e, rel=0.01)
    # the track it covers is the polyline (to the last acceptance circle)
    assert s["s_m"][-1] == pytest.approx(prof.distance_m - PX4.flight.acceptance_radius_m, abs=0.5)
    # PX4's way is faster than the paper's 0.5 m/s^2 on the same route
    assert t < PhysicsModel(PROFILE).route_cost(xy)[0]
