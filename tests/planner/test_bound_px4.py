"""The lower bound flown PX4's way (planner.optimal.px4_bound_j): below every polyline's
route_cost under several PX4 parameter sets, however short its legs, below every route
planned PX4's way, and each of its steps holds where the proof says it does."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gcs.experiment.maps import random_map, to_obstacle_map
from planner.energy import PhysicsModel
from planner.optimal import (
    _px4_time_to_go_s,
    least_power_w,
    lower_bound_route_j,
    px4_least_time_s,
    route_violations,
)
from planner.plan import plan_routes
from planner.profile import VehicleProfile, load_profile
from planner.px4 import profile_from_px4
from planner.speed import brake_speed, heading_change, ramp_time_s, vertex_phases

PROFILE = load_profile()
# PX4's defaults, and parameter sets that move each term of the bound: a stiff jerk (little
# crawl on a short first leg), a soft vehicle, a fast one with a wide acceptance radius, a
# tight acceptance radius with a sharp corner law
PARAMETER_SETS = {
    "defaults": {},
    "stiff jerk": {"MPC_JERK_AUTO": 20.0},
    "soft": {"MPC_ACC_HOR": 1.0, "MPC_JERK_AUTO": 1.0},
    "fast, wide radius": {"MPC_XY_CRUISE": 10.0, "NAV_ACC_RAD": 5.0},
    "tight radius": {"NAV_ACC_RAD": 0.5, "MPC_XY_TRAJ_P": 1.0},
}


def _profile(params: dict[str, float]) -> VehicleProfile:
    return profile_from_px4(params, PROFILE)[0]


def _model(params: dict[str, float]) -> PhysicsModel:
    return PhysicsModel(_profile(params))


@pytest.mark.parametrize("name", list(PARAMETER_SETS))
def test_bound_is_below_every_random_polyline(name):
    model = _model(PARAMETER_SETS[name])
    rng = np.random.default_rng(23)
    for _ in range(200):
        n = int(rng.integers(2, 9))
        # down to legs far shorter than the acceptance radius, where the pricing switches past them
        scale = float(rng.choice([0.05, 0.4, 1.5, 4.0, 15.0, 60.0]))
        xy = np.cumsum(rng.uniform(-scale, scale, (n, 2)), axis=0)
        length = float(np.hypot(*np.diff(xy, axis=0).T).sum())
        assert lower_bound_route_j(model, length) <= model.route_cost(xy)[1]


@pytest.mark.parametrize("name", list(PARAMETER_SETS))
def test_routes_that_skip_the_ramp_or_the_braking_still_cost_more(name):
    """The pricing's short cuts: a first leg too short to ramp on (its vertex may pass at
    full speed), legs inside the arcs, a last leg shorter than 2 r_acc."""
    model = _model(PARAMETER_SETS[name])
    r = model.flight.acceptance_radius_m
    for first in (1e-6, 1e-3, 0.1, 0.5 * r, r, 2 * r):
        for last in (1e-3, 0.5 * r, 2 * r, 30.0):
            xy = np.array([[0.0, 0.0], [first, 0.0], [200.0 - last, 0.0], [200.0, 0.0]])
            assert lower_bound_route_j(model, 200.0) <= model.route_cost(xy)[1], (first, last)


@pytest.mark.parametrize("name", list(PARAMETER_SETS))
def test_every_phase_stays_within_the_speeds_and_accelerations_the_proof_takes(name):
    """Step 2 of px4_bound_j: speeds within [0, v_max], d <= v_max T, each phase costs at
    least the least power times its time."""
    model = _model(PARAMETER_SETS[name])
    f = model.flight
    least = least_power_w(model)
    rng = np.random.default_rng(5)
    for _ in range(300):
        len_in, len_out = rng.choice([None, *rng.uniform(0.01, 80.0, 3)], 2)
        for ph in vertex_phases(len_in, float(rng.uniform(0.0, np.pi)), len_out, f):
            assert 0.0 <= min(ph.v0, ph.v1) and max(ph.v0, ph.v1) <= f.v_max_mps + 1e-9
            assert ph.distance_m <= f.v_max_mps * ph.duration_s + 1e-9
    for len_in, turn, len_out in ((None, 0.0, 50.0), (3.0, 1.0, 0.5), (40.0, 0.3, 40.0), (0.2, 2.5, None)):
        t, e = model._px4(len_in, turn, len_out)
        assert e >= least * t - 1e-9


def _phases(xy: np.ndarray, f) -> list:
    d = np.diff(xy, axis=0)
    lengths = np.hypot(d[:, 0], d[:, 1]).tolist()
    phases = vertex_phases(None, 0.0, lengths[0], f)
    for k in range(1, len(xy) - 1):
        phases += vertex_phases(lengths[k - 1], heading_change(d[k - 1], d[k]), lengths[k], f)
    return phases + vertex_phases(lengths[-1], 0.0, None, f)


@pytest.mark.parametrize("name", list(PARAMETER_SETS))
def test_every_phase_keeps_within_the_braking_envelope_of_the_distance_to_go(name):
    """Step 3 of px4_bound_j: with x the priced distance still to fly, each phase's speeds
    keep within W(x) = min(V, brake(x + 2 r_acc)) (a brake at both its ends), so its time
    is at least F's increase over the distance it flies."""
    f = _profile(PARAMETER_SETS[name]).flight
    rng = np.random.default_rng(41)
    for _ in range(150):
        n = int(rng.integers(2, 9))
        scale = float(rng.choice([0.3, 1.5, 4.0, 15.0, 60.0]))
        xy = np.cumsum(rng.uniform(-scale, scale, (n, 2)), axis=0)
        phases = _phases(xy, f)
        to_go = np.cumsum([ph.distance_m for ph in phases][::-1])[::-1]  # at each phase's start
        for ph, x0 in zip(phases, to_go, strict=True):
            x1 = x0 - ph.distance_m
            w0, w1 = (min(f.v_max_mps, brake_speed(x + 2 * f.acceptance_radius_m, 0.0, f)) for x in (x0, x1))
            top_at_end = ph.v1 if ph.kind == "brake" else max(ph.v0, ph.v1)
            assert top_at_end <= w1 + 1e-9 and ph.v0 <= w0 + 1e-9, (ph, x0)
            span = _px4_time_to_go_s(f, np.array([x1, x0]))
            assert ph.duration_s >= span[1] - span[0] - 1e-9, (ph, x0)


def test_the_envelope_needs_its_2_r_acc_shift():
    """A last leg just under 2 r_acc is flown inside the last vertex's arc, at the braking
    law's speed for the whole leg, with nothing left to fly after it: above brake(r_acc)
    at x = 0, within brake(2 r_acc)."""
    f = _profile({}).flight
    r = f.acceptance_radius_m
    arc = _phases(np.array([[0.0, 0.0], [100.0, 0.0], [100.0 + 1.9 * r, 0.05]]), f)[-1]
    assert arc.kind == "cruise" and arc.track_m is not None  # the arc, the last thing priced
    assert brake_speed(r, 0.0, f) + 0.5 < arc.v0 <= brake_speed(2 * r, 0.0, f)


@pytest.mark.parametrize("name", list(PARAMETER_SETS))
def test_the_first_leg_s_ramp_fits_in_the_half_the_braking_law_needs(name):
    """Step 4: the ramp from rest to p covers no more than (p^2 + b p) / 2a, so a first
    leg's ramp is never squeezed."""
    f = _profile(PARAMETER_SETS[name]).flight
    p = np.linspace(1e-6, f.v_max_mps, 2000)
    ramp_m = np.array([0.5 * x * ramp_time_s(x, f) for x in p])
    b = 4.0 * f.a_max_mps2**2 / f.jerk_mps3
    assert np.all(ramp_m <= (p * p + b * p) / (2.0 * f.a_max_mps2) + 1e-12)


def test_no_first_leg_flies_in_less_than_the_least_time():
    """Step 4: a straight route of any first leg, or straight legs of any lengths, takes no
    less than px4_least_time_s of its priced distance (the same route's length less r_acc
    at most), and a long straight flight takes little more (the 2 r_acc shift of the
    braking envelope, and nothing else of the time)."""
    for params in PARAMETER_SETS.values():
        profile = _profile(params)
        f = profile.flight
        model = PhysicsModel(profile)
        for length in np.geomspace(1e-4, 500.0, 60):
            for first in (length, 0.5 * length, 1e-3 * length):
                xy = np.array([[0.0, 0.0], [first, 0.0], [length, 0.0]]) if first < length else \
                    np.array([[0.0, 0.0], [length, 0.0]])
                t = model.route_cost(xy)[0]
                assert t >= px4_least_time_s(f, max(length - f.acceptance_radius_m, 0.0)) - 1e-9, (params, xy)
        t_long = model.route_cost(np.array([[0.0, 0.0], [400.0, 0.0]]))[0]
        least = px4_least_time_s(f, 400.0 - f.acceptance_radius_m)
        shift = 2.0 * f.acceptance_radius_m / (1.0 * f.v_max_mps) + 2.0 * f.acceptance_radius_m / \
            brake_speed(2.0 * f.acceptance_radius_m, 0.0, f)
        assert least <= t_long <= least + shift, params


@pytest.mark.parametrize("length", [30.0, 100.0, 400.0])
def test_a_straight_flight_s_slack_is_the_ramp_s_power_and_the_braking_envelope_s_shift(length):
    """What the bound gives away on a flight with no obstacles, at PX4's defaults: about
    200 J whatever the length (the ramp's and the brake's power above the least, and the
    braking envelope's 2 r_acc shift), so a share that falls with the length."""
    model = _model({})
    e = model.route_cost(np.array([[0.0, 0.0], [length, 0.0]]))[1]
    bound = lower_bound_route_j(model, length)
    assert bound <= e <= bound + 250.0


def test_a_repeated_first_waypoint_is_refused():
    """Step 4 needs a first leg: a repeated first waypoint would be priced with no ramp."""
    profile = _profile({})
    m = to_obstacle_map(random_map(1))
    r = plan_routes(m, m.takeoff, m.landing, profile)
    xy = np.vstack([r.eepp.xy[:1], r.eepp.xy])
    assert "repeats its first waypoint" in route_violations(xy, r.free, profile.flight)
    assert route_violations(r.eepp.xy, r.free, profile.flight) == []


@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 400), st.sampled_from(list(PARAMETER_SETS)))
def test_no_route_planned_px4_s_way_is_cheaper_than_the_bound(seed, name):
    om = to_obstacle_map(random_map(seed))
    r = plan_routes(om, om.takeoff, om.landing, _profile(PARAMETER_SETS[name]))
    assert r.lower_bound_route_j is not None
    for route_name, route in r.routes().items():
        assert route.distance_m >= r.lower_bound_length_m - 1e-6, route_name
        assert r.lower_bound_mission_j <= r.mission_energy_j(route), route_name


def test_the_cli_shows_the_bound_of_a_profile_flown_px4_s_way(tmp_path, capsys):
    from importlib.resources import files

    from gcs.cli import main

    toml = files("planner.data.profiles").joinpath("f450.toml").read_text()
    assert '\ntrajectory = "paper"\n' in toml
    path = tmp_path / "px4.toml"
    px4 = toml.replace('\ntrajectory = "paper"\n', '\ntrajectory = "px4"\njerk_mps3 = 4.0\n')
    path.write_text(px4.replace("\na_max_mps2 = 0.5\n", "\na_max_mps2 = 3.0\n"))
    assert main(["plan", "demo", "--profile", str(path), "--json", "--no-files"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["lower_bound_energy_wh"] is not None and 0 <= doc["gap_pct"] < 20
    assert doc["lower_bound_energy_wh"] <= doc["eepp_mission_energy_wh"]
