"""The fast waypoint optimiser (batched pricing of a vertex's 8 moves, safety checked only
for the moves that help, memory of moves that failed, batched leg checks in `simplify`,
every candidate's search run together with one safety query and one pricing call per
round) finds exactly the routes of the plain one it replaced, which priced and checked every
candidate on its own; `route_costs` is `route_cost`, bit for bit; and the scalar terms are
those of planner.speed's functions on numpy scalars, as they were."""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pytest

from gcs.experiment.maps import random_map, to_obstacle_map
from planner import optimal
from planner.energy import EnergyModel, make_model
from planner.maps import ObstacleMap, load_map
from planner.plan import plan_routes
from planner.profile import load_profile
from planner.speed import heading_change, node_speed, plateau_speed, stop_turn_s

PROFILE = load_profile()


def _variant(**flight: object):
    return dataclasses.replace(PROFILE, flight=dataclasses.replace(PROFILE.flight, **flight))


# The optimiser as it was before the batched pricing: one route_cost per candidate.
def _reference_optimise(xy, check, model, first_step_m=None):
    xy = np.array(xy, dtype=float)
    length = float(np.hypot(*np.diff(xy, axis=0).T).sum())
    h = first_step_m if first_step_m is not None else max(optimal.FIRST_STEP_FRACTION * length,
                                                          4 * optimal.LAST_STEP_M)
    while h >= optimal.LAST_STEP_M:
        for _ in range(optimal.MAX_SWEEPS_PER_STEP):
            moved = False
            k = 1
            while k < len(xy) - 1:
                if _reference_remove(xy, k, check, model):
                    xy = np.delete(xy, k, axis=0)
                    moved = True
                    continue
                if _reference_move(xy, k, h, check, model) >= 0:
                    moved = True
                k += 1
            if not moved:
                break
        h /= 2.0
    return xy


def _reference_remove(xy, k, check, model):
    if not check.legs_ok(xy[k - 1], xy[k + 1])[0]:
        return False
    trial = np.delete(xy, k, axis=0)
    lo, hi = max(0, k - 2), min(len(trial), k + 2)
    if len(trial) > 2 and not check.route_ok(trial[max(0, k - 2):min(len(trial), k + 2)]):
        return False
    new = model.route_cost(trial[max(0, lo - 1):hi + 1])[1]
    old = model.route_cost(xy[max(0, lo - 1):min(len(xy), hi + 2)])[1]
    return new < old - 1e-9


def _reference_window_cost(model, xy, k):
    return model.route_cost(xy[max(0, k - 2):min(len(xy), k + 3)])[1]


def _reference_move(xy, k, h, check, model):
    cand = xy[k] + h * optimal.DIRECTIONS
    ok = check.legs_ok(np.repeat(xy[k - 1][None], len(cand), 0), cand)
    ok &= check.legs_ok(cand, np.repeat(xy[k + 1][None], len(cand), 0))
    if not ok.any():
        return -1
    base = _reference_window_cost(model, xy, k)
    trial = xy.copy()
    costs = np.full(len(cand), math.inf)
    for i in np.flatnonzero(ok):
        trial[k] = cand[i]
        costs[i] = _reference_window_cost(model, trial, k)
    for i in np.argsort(costs):
        if not costs[i] < base - 1e-9:
            return -1
        trial[k] = cand[i]
        if optimal._chords_near_ok(trial, k, check):
            xy[k] = cand[i]
            return int(i)
    return -1


def _reference_simplify(xy, check, model, max_run=12):
    """simplify as it was: one leg check per run."""
    xy = np.asarray(xy, dtype=float)
    out = [xy[0]]
    i = 1
    while i < len(xy) - 1:
        p0, p1 = out[-1], xy[i]
        best_j, best_x = None, None
        for j in range(min(len(xy) - 2, i + max_run - 1), i, -1):
            x = optimal._meet(p0, p1, xy[j], xy[j + 1])
            if x is None:
                continue
            trial = np.array([p0, x, xy[j + 1]])
            if check.legs_ok(trial[:-1], trial[1:]).all():
                best_j, best_x = j, x
                break
        if best_j is not None:
            cand = np.array([*out, best_x, *xy[best_j + 1:]])
            old = np.array([*out, *xy[i:]])
            if check.route_ok(cand[max(0, len(out) - 2):len(out) + 3]) and \
                    model.route_cost(cand)[1] < model.route_cost(old)[1]:
                out.append(best_x)
                i = best_j + 1
                continue
        out.append(xy[i])
        i += 1
    out.append(xy[-1])
    return np.array(out)


@functools.cache
def _maps() -> list[tuple[str, ObstacleMap]]:
    """Made once for the three tests that take them (at collection, in every worker)."""
    return [("demo", load_map("demo"))] + [(f"seed {seed}", to_obstacle_map(random_map(seed)))
                                           for seed in (0, 4, 7, 13, 21, 29)]


@pytest.mark.parametrize("label,om", _maps(), ids=lambda v: v if isinstance(v, str) else "")
def test_fast_optimiser_finds_the_same_routes_as_the_plain_one(label, om, monkeypatch):
    fast = plan_routes(om, om.takeoff, om.landing, PROFILE)
    # the plain loops, one route at a time (the fast ones run every candidate together)
    monkeypatch.setattr(optimal, "optimise_all",
                        lambda routes, check, model: [_reference_optimise(xy, check, model) for xy in routes])
    monkeypatch.setattr(optimal, "simplify_all",
                        lambda routes, check, model: [_reference_simplify(xy, check, model, run) for xy, run in routes])
    plain = plan_routes(om, om.takeoff, om.landing, PROFILE)
    assert fast.eepp_from == plain.eepp_from, label
    np.testing.assert_array_equal(fast.eepp.xy, plain.eepp.xy)
    assert fast.eepp.energy_j == plain.eepp.energy_j
    assert fast.candidates_j == plain.candidates_j  # every route priced, to the bit
    assert any(k.endswith("+optimised") for k in fast.candidates_j)


def _random_routes(rng, m, n):
    xy = np.cumsum(rng.normal(0.0, 15.0, (m, n, 2)), axis=1)
    xy[0, 1] = xy[0, 0]  # a leg of no length
    if n > 2:
        xy[1, 2] = 2 * xy[1, 1] - xy[1, 0]  # straight on: no turn
        xy[2, 2] = xy[2, 0]  # straight back: a U-turn
    xy[3] *= 0.05  # legs too short to reach full speed
    return xy


@pytest.mark.parametrize("model", [
    make_model("physics", PROFILE),
    make_model("physics", _variant(corner_speed_rule="stop")),
    make_model("physics", _variant(trajectory="px4", jerk_mps3=4.0)),
    make_model("paper", PROFILE),
], ids=["physics", "stop-at-corners", "px4", "paper"])
@pytest.mark.parametrize("n", [2, 3, 5, 9, 40])
def test_route_costs_is_route_cost_bit_for_bit(model: EnergyModel, n):
    rng = np.random.default_rng(n)
    xys = _random_routes(rng, 12, n)
    times, energies = model.route_costs(xys)
    for xy, t, e in zip(xys, times, energies, strict=True):
        assert (t, e) == model.route_cost(xy)
    assert np.all(energies[1:] > 0)  # route 0 of 2 vertices has no length


def _reference_half(model, length, v, table):
    """PhysicsModel._half as it was: planner.speed's plateau_speed, numpy tables."""
    def lookup(tab, x):
        x = x / model._du
        i = min(int(x), len(tab) - 2)
        w = x - i
        return float(tab[i] * (1.0 - w) + tab[i + 1] * w)

    p = plateau_speed(length, model.flight)
    if p <= 0.0:
        return 0.0, 0.0
    a = model._a
    t_cruise = max(0.5 * length - (p * p - v * v) / (2 * a), 0.0) / p
    return (p - v) / a + t_cruise, lookup(table, p) - lookup(table, v) + lookup(model._p_cruise, p) * t_cruise


def _reference_route_cost(model, xy):
    """route_cost as it was, on numpy scalars, with the terms of planner.speed."""
    d = np.diff(xy, axis=0)
    lengths = np.hypot(d[:, 0], d[:, 1])
    t, e = _reference_half(model, lengths[0], 0.0, model._f_acc)
    for k in range(1, len(xy) - 1):
        turn = heading_change(d[k - 1], d[k])
        v = node_speed(lengths[k - 1], turn, lengths[k], model.flight)
        t1, e1 = _reference_half(model, lengths[k - 1], v, model._f_dec)
        t2, e2 = _reference_half(model, lengths[k], v, model._f_acc)
        t_stop = stop_turn_s(v, turn, model._yaw_rate)
        t, e = t + (t1 + t2 + t_stop), e + (e1 + e2 + t_stop * model._hover_w)
    ct, ce = _reference_half(model, lengths[-1], 0.0, model._f_dec)
    return t + ct, e + ce


@pytest.mark.parametrize("rule", ["stop", None])
@pytest.mark.parametrize("n", [2, 3, 6, 40])  # 40: route_cost prices with numpy
def test_scalar_terms_are_those_of_planner_speed(rule, n):
    model = make_model("physics", _variant(corner_speed_rule=rule) if rule else PROFILE)
    rng = np.random.default_rng(10 + n)
    for xy in _random_routes(rng, 12, n):
        assert model.route_cost(xy) == _reference_route_cost(model, xy)


def test_searches_run_together_take_the_steps_each_takes_alone():
    om = to_obstacle_map(random_map(4))
    result = plan_routes(om, om.takeoff, om.landing, PROFILE)
    check = optimal._Checker(result.free, PROFILE.flight.acceptance_radius_m)
    routes = [result.spp.xy, result.paper["paper_eepp"].xy, result.paper["paper_spp"].xy]
    together = optimal.optimise_all(routes, check, result.model)
    # the compiled search, and the generator one it falls back to where GEOS must answer
    with_geos = optimal._run_together([optimal._optimise_steps(xy, check, None) for xy in routes], check,
                                      result.model)
    for xy, line, line_geos in zip(routes, together, with_geos, strict=True):
        np.testing.assert_array_equal(line, optimal.optimise(xy, check, result.model))
        np.testing.assert_array_equal(line, _reference_optimise(xy, check, result.model))
        np.testing.assert_array_equal(line, line_geos)


def _first_call_unsure(monkeypatch, name: str) -> list[int]:
    """optimal.`name` (a compiled search) made to report its first route's answer unsure, as
    when a safety check lands within MARGIN_M of its edge; the calls' route lengths."""
    compiled = getattr(optimal, name)
    calls: list[int] = []

    def unsure_first(xy, *args):
        calls.append(len(xy))
        line, sure = compiled(xy, *args)
        return line, sure and len(calls) > 1

    monkeypatch.setattr(optimal, name, unsure_first)
    return calls


def test_compiled_search_hands_a_route_over_when_geos_must_answer(monkeypatch):
    """A route whose compiled search meets an unsure safety answer is optimised again by
    the generator search (with GEOS), the others are kept."""
    om = to_obstacle_map(random_map(7))
    result = plan_routes(om, om.takeoff, om.landing, PROFILE)
    check = optimal._Checker(result.free, PROFILE.flight.acceptance_radius_m)
    routes = [result.spp.xy, result.paper["paper_eepp"].xy]
    expected = [_reference_optimise(xy, check, result.model) for xy in routes]
    calls = _first_call_unsure(monkeypatch, "optimise_route")
    for line, want in zip(optimal.optimise_all(routes, check, result.model), expected, strict=True):
        np.testing.assert_array_equal(line, want)
    assert len(calls) == 2
    runs = [(xy, run) for xy in routes for run in (12, 2)]
    for (xy, run), line in zip(runs, optimal.simplify_all(runs, check, result.model), strict=True):
        np.testing.assert_array_equal(line, _reference_simplify(xy, check, result.model, run))


def _near_misses(check, rng, n):
    """Segments along the obstacles at about the clearance: each obstacle edge moved out by
    the clearance times (1 +- a few 1e-9 .. 1e-3), where rounding and the margin matter."""
    edges = check._compiled.edges
    pick = edges[rng.integers(0, len(edges), n)]
    d = pick[:, 2:] - pick[:, :2]
    normal = np.stack([d[:, 1], -d[:, 0]], axis=1) / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-12)[:, None]
    normal *= rng.choice([-1.0, 1.0], n)[:, None]
    scale = 1.0 + rng.choice([-1.0, 1.0], n) * 10.0 ** rng.uniform(-9, -3, n)
    shift = normal * (check._clear * scale)[:, None]
    return np.stack([pick[:, :2] + shift, pick[:, 2:] + shift], axis=1)


@pytest.mark.parametrize("label,om", _maps(), ids=lambda v: v if isinstance(v, str) else "")
def test_compiled_clearance_answers_as_geos(label, om):
    """The optimiser's safety check answers from compiled distances where they are sure and
    asks GEOS the rest: every answer is GEOS's, and GEOS is asked about few segments."""
    result = plan_routes(om, om.takeoff, om.landing, PROFILE)
    check = optimal._Checker(result.free, PROFILE.flight.acceptance_radius_m)
    assert check._compiled is not None
    rng = np.random.default_rng(len(label))
    x0, y0, x1, y1 = result.free.boundary.bounds
    a = rng.uniform((x0 - 20, y0 - 20), (x1 + 20, y1 + 20), (3000, 2))
    random_ends = np.stack([a, a + rng.normal(0.0, 25.0, (3000, 2))], axis=1)
    near = _near_misses(check, rng, 3000)
    route = np.stack([result.eepp.xy[:-1], result.eepp.xy[1:]], axis=1)
    for ends in (random_ends, near, route):
        ok = check.segments_ok(ends[:, 0], ends[:, 1])
        np.testing.assert_array_equal(ok, check.geos_ok(ends))
    status = check._compiled.status(random_ends, optimal.TOLERANCE_M)
    assert np.mean(status < 0) < 0.02, label
    assert 0.05 < np.mean(status == 1) < 0.95, label  # both answers given without GEOS
    # near misses within the margin are GEOS's to answer, the others are the compiled code's
    unsure = check._compiled.status(near, optimal.TOLERANCE_M) < 0
    assert 0.0 < np.mean(unsure) < 0.5, label


def test_compiled_clearance_with_holes_and_multipolygons():
    """Obstacles with holes (a courtyard) and of several parts, a boundary with a hole."""
    from types import SimpleNamespace

    from shapely.geometry import MultiPolygon, Polygon

    courtyard = Polygon([(20, 20), (80, 20), (80, 80), (20, 80)], [[(35, 35), (65, 35), (65, 65), (35, 65)]])
    pair = MultiPolygon([Polygon([(120, 10), (140, 10), (130, 40)]), Polygon([(150, 60), (170, 60), (160, 90)])])
    boundary = Polygon([(0, 0), (200, 0), (200, 120), (0, 120)], [[(100, 95), (110, 95), (110, 105), (100, 105)]])
    space = SimpleNamespace(boundary=boundary, raw=[courtyard, pair], safety_radius_m=3.0)
    check = optimal._Checker(space, 2.0)
    rng = np.random.default_rng(3)
    a = rng.uniform((-10, -10), (210, 130), (5000, 2))
    ends = np.stack([a, a + rng.normal(0.0, 8.0, (5000, 2))], axis=1)
    ends = np.concatenate([ends, _near_misses(check, rng, 2000)])
    ok = check.segments_ok(ends[:, 0], ends[:, 1])
    np.testing.assert_array_equal(ok, check.geos_ok(ends))
    assert ok[:5000].any() and not ok[:5000].all()
    inside_yard = np.array([[[45.0, 45.0], [55.0, 55.0]]])  # in the courtyard, clear of its walls
    assert check.segments_ok(inside_yard[:, 0], inside_yard[:, 1])[0]


@pytest.mark.parametrize("label,om", _maps()[:4], ids=lambda v: v if isinstance(v, str) else "")
def test_free_space_segments_answer_as_geos(label, om):
    """FreeSpace.segments_ok (every roadmap edge, sight line and shortcut) from compiled
    distances gives GEOS's answers, on the buffers and on the corner space grown from them,
    for random segments and for the planned routes' own legs, which run along the buffers."""
    result = plan_routes(om, om.takeoff, om.landing, PROFILE)
    rng = np.random.default_rng(len(label) + 1)
    for fs in (result.free, result.corner_free):
        x0, y0, x1, y1 = fs.boundary.bounds
        a = rng.uniform((x0 - 20, y0 - 20), (x1 + 20, y1 + 20), (4000, 2))
        b = a + rng.normal(0.0, 30.0, (4000, 2))
        np.testing.assert_array_equal(fs.segments_ok(a, b), fs._geos_segments_ok(a, b))
        for route in (result.spp, result.visibility, result.eepp):
            xy = route.xy
            np.testing.assert_array_equal(fs.segments_ok(xy[:-1], xy[1:]), fs._geos_segments_ok(xy[:-1], xy[1:]))
            assert [fs.segment_ok(p, q) for p, q in zip(xy[:-1], xy[1:], strict=True)] == \
                fs._geos_segments_ok(xy[:-1], xy[1:]).tolist()


def test_compiled_simplify_hands_a_route_over_when_geos_must_answer(monkeypatch):
    om = to_obstacle_map(random_map(13))
    result = plan_routes(om, om.takeoff, om.landing, PROFILE)
    check = optimal._Checker(result.free, PROFILE.flight.acceptance_radius_m)
    runs = [(result.paper["paper_eepp"].xy, 12), (result.paper["paper_spp"].xy, 2)]
    expected = [_reference_simplify(xy, check, result.model, run) for xy, run in runs]
    calls = _first_call_unsure(monkeypatch, "simplify_route")
    for line, want in zip(optimal.simplify_all(runs, check, result.model), expected, strict=True):
        np.testing.assert_array_equal(line, want)
    assert len(calls) == 2
