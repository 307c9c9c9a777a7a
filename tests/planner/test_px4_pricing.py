"""PX4's way priced compiled (planner.compiled's px4 terms) against the plain construction
it replaces: planner.speed.vertex_phases, each phase priced by phase_energy_j with
PowerModel.flight_power_w, added up in order (the Python path the planner took before).
Times agree to rounding; energies within 1e-6 (brakes, ramps and cruise are read from tables
of their integrals, which fine quadratures show to be closer than the reference's Gauss rules
or within 1e-9 of them)."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from planner import compiled, optimal
from planner.compiled import optimise_route
from planner.energy import EnergyModel, PhysicsModel
from planner.maps import load_map
from planner.plan import plan_routes
from planner.power import PowerModel
from planner.profile import VehicleProfile, load_profile
from planner.px4 import PX4_DEFAULTS, profile_from_px4
from planner.speed import (
    GAUSS,
    Phase,
    _brake,
    _brake_state,
    _ramp,
    _ramp_state,
    phase_energy_j,
    vertex_phases,
)

FIXTURE = Path(__file__).parents[1] / "px4" / "fixtures" / "px4_mission_flight.json"
# PX4's defaults; the parameters PX4 SITL reported at boot (float32 on the wire); a slower,
# gentler vehicle; a stiff one with a wide acceptance radius
PARAMETER_SETS = {
    "defaults": dict(PX4_DEFAULTS),
    "booted": json.loads(FIXTURE.read_text())["params"],
    "gentle": {"MPC_ACC_HOR": 2.0, "MPC_XY_CRUISE": 15.0, "MPC_XY_VEL_MAX": 8.0, "MPC_JERK_AUTO": 1.5},
    "stiff": {"MPC_ACC_HOR": 5.0, "MPC_JERK_AUTO": 20.0, "NAV_ACC_RAD": 5.0, "MPC_XY_TRAJ_P": 1.0,
              "MPC_XY_CRUISE": 10.0},
}


def _profiles() -> dict[str, VehicleProfile]:
    base = load_profile()
    out = {name: profile_from_px4(params, base)[0] for name, params in PARAMETER_SETS.items()}
    stop = out["defaults"]
    out["stop"] = replace(stop, flight=replace(stop.flight, corner_speed_rule="stop"))
    return out


PROFILES = _profiles()


def reference_term(profile: VehicleProfile, len_in: float | None, turn: float,
                   len_out: float | None) -> tuple[float, float]:
    """A vertex's time and energy the way PhysicsModel priced PX4's way in Python."""
    power = PowerModel(profile.airframe)
    phases = vertex_phases(len_in, turn, len_out, profile.flight)
    return (sum(ph.duration_s for ph in phases),
            sum(phase_energy_j(ph, power.flight_power_w, profile.flight) for ph in phases))


def reference_route(profile: VehicleProfile, xy: np.ndarray) -> tuple[float, float]:
    d = np.diff(xy, axis=0)
    lengths = np.hypot(d[:, 0], d[:, 1])
    terms = [reference_term(profile, None, 0.0, float(lengths[0]))]
    for k in range(1, len(xy) - 1):
        cross = d[k - 1, 0] * d[k, 1] - d[k - 1, 1] * d[k, 0]
        turn = abs(math.atan2(cross, float(np.dot(d[k - 1], d[k]))))
        terms.append(reference_term(profile, float(lengths[k - 1]), turn, float(lengths[k])))
    terms.append(reference_term(profile, float(lengths[-1]), 0.0, None))
    return sum(t for t, _ in terms), sum(e for _, e in terms)


def _lengths(profile: VehicleProfile, rng: np.random.Generator, n: int) -> np.ndarray:
    """Legs of every kind: shorter than r_acc and than 2 r_acc, near the distance PX4 brakes
    from full speed in, long."""
    f = profile.flight
    r = f.acceptance_radius_m
    b = 4 * f.a_max_mps2**2 / f.jerk_mps3
    brake = (f.v_max_mps**2 + b * f.v_max_mps) / (2 * f.a_max_mps2)
    kinds = [(0.0, r), (r, 2 * r), (0.8 * brake, 1.2 * brake), (2 * brake, 2.5 * brake), (0.0, 300.0)]
    lo, hi = np.array(kinds).T
    pick = rng.integers(0, len(kinds), n)
    return rng.uniform(lo[pick], hi[pick])


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_the_compiled_vertex_terms_are_the_python_quadrature(name):
    """Starts, ends and corners of every leg kind and turns 0..180 degrees (and exactly 0,
    90 and 180) give the reference's time and energy."""
    profile = PROFILES[name]
    model = PhysicsModel(profile)
    rng = np.random.default_rng(13)
    ins, outs = _lengths(profile, rng, 150), _lengths(profile, rng, 150)
    turns = np.concatenate([rng.uniform(0.0, math.pi, 147), [0.0, math.pi / 2, math.pi]])
    for len_in, turn, len_out in zip(ins.tolist(), turns.tolist(), outs.tolist(), strict=True):
        for args in ((len_in, turn, len_out), (None, 0.0, len_out), (len_in, 0.0, None)):
            (t, e), (want_t, want_e) = model._px4(*args), reference_term(profile, *args)
            assert t == pytest.approx(want_t, rel=1e-12, abs=1e-12), (name, args)
            assert e == pytest.approx(want_e, rel=1e-6, abs=1e-9), (name, args)


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_compiled_routes_agree_with_the_python_terms(name):
    """Random polylines of 2-12 vertices: route_costs (one compiled call) equals the
    reference sum (time within 1e-12 relative, energy 1e-6), and the model's own scalar terms
    added up by EnergyModel.route_cost bit for bit (what the exact search adds up)."""
    profile = PROFILES[name]
    model = PhysicsModel(profile)
    assert model.vectorised()
    rng = np.random.default_rng(7)
    for n in range(2, 13):
        steps = _lengths(profile, rng, 4 * (n - 1)).reshape(4, n - 1)
        headings = np.cumsum(rng.uniform(-math.pi, math.pi, (4, n - 1)), axis=1)
        xys = np.zeros((4, n, 2))
        xys[:, 1:, 0] = np.cumsum(steps * np.cos(headings), axis=1)
        xys[:, 1:, 1] = np.cumsum(steps * np.sin(headings), axis=1)
        times, energies = model.route_costs(xys)
        for xy, t, e in zip(xys, times, energies, strict=True):
            assert (t, e) == EnergyModel.route_cost(model, xy)
            assert (t, e) == model.route_cost(xy)
            want_t, want_e = reference_route(profile, xy)
            assert t == pytest.approx(want_t, rel=1e-12) and e == pytest.approx(want_e, rel=1e-6)


def test_the_default_method_plans_px4s_way_compiled(monkeypatch):
    """With PX4's limits the optimiser runs compiled (`_compilable`: planner.compiled's
    optimise_route, not the Python steps), and the planned route's energy is its PX4-way
    price by the reference."""
    calls = []

    def counted(*args, **kwargs):
        calls.append(1)
        return optimise_route(*args, **kwargs)

    monkeypatch.setattr(optimal, "optimise_route", counted)
    demo = load_map("demo")
    profile = PROFILES["defaults"]
    result = plan_routes(demo, demo.takeoff, demo.landing, profile)
    assert calls
    assert result.eepp.energy_j == pytest.approx(reference_route(profile, result.eepp.xy)[1], rel=1e-6)


def _fine_brake_j(phase: Phase, profile: VehicleProfile, pieces: int = 400) -> float:
    """A brake's energy by the 8-point Gauss rule on each of `pieces` slices of its time."""
    power, x, w = PowerModel(profile.airframe), *GAUSS
    edges = np.linspace(0.0, phase.duration_s, pieces + 1)
    width = np.diff(edges)[:, None]
    # every slice's points in one call: the braking law's Newton solve is vectorised over t
    v, a = _brake_state(phase, (edges[:-1, None] + 0.5 * (x + 1.0) * width).ravel(), profile.flight)
    return float(np.sum(w * power.flight_power_w(v, a).reshape(pieces, -1) * 0.5 * width))


def drawn_phases(profile: VehicleProfile, kind: str, count: int, seed: int) -> list[Phase]:
    """Up to `count` brakes from any speed to any lower one (down to 1/50 of it: long, slow
    tails), or ramps from any speed (or rest) to any higher one; three in ten squeezed into a
    short leg's room (the whole change in part of its time, as planner.speed.half_phases
    does)."""
    f = profile.flight
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        if kind == "brake":
            v0 = rng.uniform(0.05, f.v_max_mps)
            phase = _brake(v0, v0 * rng.choice([rng.uniform(0.0, 1.0), rng.uniform(0.0, 0.02)]), f)
        else:
            v0 = rng.uniform(0.0, f.v_max_mps) * rng.choice([1.0, 0.0])
            phase = _ramp(v0, rng.uniform(v0, f.v_max_mps), f)
        if rng.uniform() < 0.3:
            phase = Phase(kind, phase.v0, phase.v1, phase.duration_s * rng.uniform(0.05, 1.0), 0.0)
        if phase.duration_s > 0:
            out.append(phase)
    return out


@pytest.mark.parametrize("name", ["defaults", "gentle"])
def test_the_braking_table_is_closer_to_the_integral_than_the_reference(name):
    """Brakes from any speed to any lower one (down to 1/50 of it: long, slow tails) and cut
    short (a short leg's room): the table's energy is within 1e-10 of a fine quadrature, and
    never farther from it than the reference's 8-point rule over the whole brake."""
    profile = PROFILES[name]
    f, terms = profile.flight, compiled.px4_terms(profile)
    power = PowerModel(profile.airframe)
    for phase in drawn_phases(profile, "brake", 60, seed=5):
        exact = _fine_brake_j(phase, profile)
        table = compiled.px4_phase_energy_j(compiled.BRAKE, phase.v0, phase.v1, phase.duration_s, terms)
        reference = phase_energy_j(phase, power.flight_power_w, f)
        assert abs(table - exact) <= max(1e-10 * exact, abs(reference - exact)), (phase, table, reference, exact)


def _fine_ramp_j(phase: Phase, profile: VehicleProfile, pieces: int = 200) -> float:
    """A ramp's energy by the 8-point Gauss rule on each of `pieces` slices of each span of
    constant jerk (the kinks of its acceleration are slice edges, found here afresh)."""
    power, x, w = PowerModel(profile.airframe), *GAUSS
    f, T = profile.flight, phase.duration_s
    t1 = min(f.a_max_mps2 / f.jerk_mps3, T / 2.0)
    kinks = [0.0, t1, T - t1, T] if T - t1 > t1 else [0.0, t1, T]
    total = 0.0
    for lo, hi in zip(kinks[:-1], kinks[1:], strict=True):
        edges = np.linspace(lo, hi, pieces + 1)
        width = np.diff(edges)[:, None]
        v, a = _ramp_state(phase, (edges[:-1, None] + 0.5 * (x + 1.0) * width).ravel(), f)
        total += float(np.sum(w * power.flight_power_w(v, a).reshape(pieces, -1) * 0.5 * width))
    return total


def _whole_ramp_j(phase: Phase, profile: VehicleProfile) -> float:
    """The rule the reference had: 8 Gauss points over the whole ramp, across its kinks."""
    power, x, w = PowerModel(profile.airframe), *GAUSS
    v, a = _ramp_state(phase, 0.5 * (x + 1.0) * phase.duration_s, profile.flight)
    return float(np.sum(w * power.flight_power_w(v, a)) * 0.5 * phase.duration_s)


@pytest.mark.parametrize("name", ["defaults", "gentle", "stiff"])
def test_the_ramp_tables_are_the_integral_across_the_kinks(name):
    """Speed-ups from any speed to any higher one, full (jerk-limited to a_max or not) and
    squeezed into a short leg (the reference's quirk: its whole speed change in less time):
    the tables' energy (and the reference's Gauss rule on each span of constant jerk) is
    within 1e-9 of a fine quadrature; the old rule over the whole ramp was farther off."""
    profile = PROFILES[name]
    f, terms = profile.flight, compiled.px4_terms(profile)
    power = PowerModel(profile.airframe)
    worse = 0
    for phase in drawn_phases(profile, "ramp", 60, seed=11):
        exact = _fine_ramp_j(phase, profile)
        table = compiled.px4_phase_energy_j(compiled.RAMP, phase.v0, phase.v1, phase.duration_s, terms)
        reference = phase_energy_j(phase, power.flight_power_w, f)
        assert table == pytest.approx(exact, rel=1e-9), phase
        assert reference == pytest.approx(exact, rel=1e-9), phase
        worse += abs(_whole_ramp_j(phase, profile) - exact) > 1e-9 * exact
    assert worse >= 30


@pytest.mark.parametrize("name", ["defaults", "stiff"])
def test_cruise_power_from_its_table_is_the_power_model(name):
    profile = PROFILES[name]
    terms, power = compiled.px4_terms(profile), PowerModel(profile.airframe)
    for v in [0.0, *np.random.default_rng(2).uniform(0.0, profile.flight.v_max_mps, 50), profile.flight.v_max_mps]:
        got = compiled.px4_phase_energy_j(compiled.CRUISE, v, v, 2.0, terms)
        assert got == pytest.approx(2.0 * power.flight_power_w(v), rel=1e-12)
