"""EEPP candidates from the roadmap's other routes (planner.plan.alternative_routes): the
shortest route's way round the obstacles is not always the cheapest to fly."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.experiment.maps import random_map, to_obstacle_map
from planner import plan
from planner.optimal import route_violations
from planner.plan import alternative_routes, plan_routes
from planner.profile import load_profile
from planner.search import join, shortest_path


@pytest.fixture(scope="module")
def profile():
    return load_profile()


def test_alternatives_are_distinct_roadmap_routes_from_start_to_goal(profile):
    m = to_obstacle_map(random_map(201))
    r = plan_routes(m, m.takeoff, m.landing, profile)
    shortest = join(r.edges, shortest_path(r.edges)[0])
    alts = alternative_routes(r.edges, count=5)
    assert 1 <= len(alts) <= 5
    routes = [shortest, *alts]
    for xy in alts:
        assert np.allclose(xy[0], r.roadmap.start_xy) and np.allclose(xy[-1], r.roadmap.goal_xy)
        # roadmap edges run in the free space: every leg keeps the buffer
        assert r.free.segments_ok(xy[:-1], xy[1:]).all()
    for i in range(len(routes)):
        for j in range(i):
            same = len(routes[i]) == len(routes[j]) and np.allclose(routes[i], routes[j])
            assert not same, f"routes {j} and {i} are the same"


def test_no_alternatives_asked_gives_none(profile):
    m = to_obstacle_map(random_map(201))
    r = plan_routes(m, m.takeoff, m.landing, profile)
    assert alternative_routes(r.edges, count=0) == []


def test_another_way_round_wins_where_it_is_cheaper_and_stays_safe(profile):
    # a seed outside the bench's maps where the shortest route's way round forces sharp turns
    m = to_obstacle_map(random_map(237))
    r = plan_routes(m, m.takeoff, m.landing, profile)
    assert r.eepp_from.startswith("roadmap_alt"), r.eepp_from
    others = min(e for k, e in r.candidates_j.items() if not k.startswith("roadmap_alt"))
    assert r.eepp.energy_j < others
    assert r.eepp.energy_j <= min(r.candidates_j.values()) + 1e-9
    assert route_violations(r.eepp.xy, r.free, profile.flight) == []
    assert r.eepp.energy_j < r.paper["paper_eepp"].energy_j


@pytest.mark.parametrize("seed", [200, 223, 224, 250])
def test_other_ways_round_never_make_eepp_dearer(seed, profile, monkeypatch):
    # they are ranked and optimised apart from the other candidates, so they cannot push
    # out one that would have won
    m = to_obstacle_map(random_map(seed))
    with_others = plan_routes(m, m.takeoff, m.landing, profile)
    monkeypatch.setattr(plan, "alternative_routes", lambda edges: [])
    without = plan_routes(m, m.takeoff, m.landing, profile)
    assert not any(k.startswith("roadmap_alt") for k in without.candidates_j)
    assert with_others.eepp.energy_j <= without.eepp.energy_j + 1e-9
