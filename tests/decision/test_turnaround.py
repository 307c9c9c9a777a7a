"""The way home's turn-around (the vehicle stopped, the way home uploaded in flight and
started) priced from this flight's own link, measured on the ground by the flight driver
(the pre-flight upload with its read-back, the start's acknowledgement, vehicle seconds):
the TURNAROUND_S constant only before any measurement. A slow link is priced slower, a
longer way home (a detour: more items to upload) slower than a straight one."""

from __future__ import annotations

import numpy as np
import pytest

from battery.pack import PackSpec
from gcs.decision.live import FlightDecision
from gcs.decision.pnr import TURNAROUND_S, LinkTiming, braking_s

FAST = LinkTiming(upload_s=0.6, items=7, start_s=0.1)  # a wired link
SLOW = LinkTiming(upload_s=24.0, items=7, start_s=3.0)  # a lossy radio: seconds per item


def _decision(long_plan) -> FlightDecision:
    result, mission, profile, spec = long_plan
    return FlightDecision(mission, profile, PackSpec.from_profile_section(profile.pack), result.map)


def test_before_any_measurement_the_constant_is_priced(long_plan) -> None:
    pl = _decision(long_plan).planner
    assert pl.link is None and pl.turnaround_range() == (TURNAROUND_S, TURNAROUND_S)


def test_a_slow_link_is_priced_slower_and_the_point_of_no_return_comes_earlier(long_plan) -> None:
    fast, slow = _decision(long_plan), _decision(long_plan)
    fast.learn_link(FAST)
    slow.learn_link(SLOW)
    pf, ps = fast.planner, slow.planner
    # priced on this link: braking + the upload of that sample's way home + the start
    assert np.allclose(pf.turnaround_s, FAST.braking(pf.profile) + FAST.upload_for(pf.home_items) + FAST.start_s)
    assert np.all(ps.turnaround_s > pf.turnaround_s)
    assert np.all(ps.home_j > pf.home_j)
    # the same energy as a hover of that much longer, at every sample
    hover_w = (pf.home_j - ps.home_j) / (pf.turnaround_s - ps.turnaround_s)
    assert np.allclose(hover_w, hover_w[0], rtol=1e-9) and hover_w[0] > 100.0
    # near home, with the same usable energy and reserve: the slow link's point comes first
    lat, lon = (float(v) for v in pf.frame.to_gps(*pf.samples_xy[1]))
    budget = float(pf.home_j.max()) * 1.2  # the point of no return falls within the mission
    at_fast = pf.update((lat, lon, pf.cruise_alt_m), 0, budget, 0.0)
    at_slow = ps.update((lat, lon, pf.cruise_alt_m), 0, budget, 0.0)
    assert at_fast.time_to_pnr_s is not None and at_slow.time_to_pnr_s is not None
    assert at_slow.time_to_pnr_s < at_fast.time_to_pnr_s


def test_a_detour_home_has_more_to_upload_than_the_straight_way(long_plan) -> None:
    d = _decision(long_plan)
    d.learn_link(SLOW)
    pl = d.planner
    straight = pl.home_items == pl.home_items.min()
    assert straight.any() and (~straight).any()  # the long mission's obstacles: some ways home turn
    assert pl.turnaround_s[~straight].min() > pl.turnaround_s[straight].max()
    # the way home flown is the one counted: its items as uploaded
    k = int(np.flatnonzero(~straight)[0])
    lat, lon = (float(v) for v in pl.frame.to_gps(*pl.samples_xy[k]))
    assert len(d.return_mission((lat, lon, pl.cruise_alt_m)).items) == pl.home_items[k]


def test_learnt_before_the_tables_are_set_up_applies_to_them(long_plan) -> None:
    d = _decision(long_plan)
    d.learn_link(SLOW)  # the driver learns it at the start; the tables may come later
    assert d.planner.link == SLOW and d.planner.turnaround_range()[0] > TURNAROUND_S


@pytest.mark.parametrize("items", [1, 7, 40])
def test_the_upload_scales_with_the_items_sent(items: int) -> None:
    assert SLOW.upload_for(np.array([items]))[0] == pytest.approx(SLOW.upload_s * (items + 1) / (SLOW.items + 1))


def test_braking_is_the_hold_command_and_the_stop_to_the_drivers_threshold(long_plan) -> None:
    profile = _decision(long_plan).planner.profile
    f = profile.flight
    assert braking_s(profile) == pytest.approx(f.v_max_mps / f.a_max_mps2)
    link = LinkTiming(1.0, 5, 0.3, stopped_below_mps=0.5)
    assert link.braking(profile) == pytest.approx(0.3 + (f.v_max_mps - 0.5) / f.a_max_mps2)
    slow = LinkTiming(1.0, 5, 3.0, stopped_below_mps=0.5)  # a slow link's hold is slow too
    assert slow.braking(profile) > link.braking(profile)
