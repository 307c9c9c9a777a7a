"""Point of no return: monotone as the vehicle advances, and before the point where a
simulated return (the battery plant drawing the planner's power model, tests/decision/sim.py)
would land below the reserve, in seeded cases: weak pack, headwind home, sagging cells
(one weak cell the filter's prior does not know: capacity and resistance learnt in flight)."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.decision.needed import Wind
from gcs.decision.pnr import PnrPlanner
from gcs.decision.usable import CellStates, usable_lower_j
from tests.decision.sim import fly, path_legs, run_case, start_flight


@pytest.fixture(scope="module")
def calm_planner(long_plan):
    result, mission, profile, _ = long_plan
    return PnrPlanner(mission, profile, result.free)


def test_tables_and_home_replanned_around_obstacles(calm_planner, long_plan):
    pl = calm_planner
    assert len(pl.samples_s) > 40 and np.all(np.diff(pl.samples_s) > 0)
    # from the middle of the route the way home is collision-free in the map's free space
    k = len(pl.samples_xy) // 2
    home = pl.home_path(pl.samples_xy[k], k)
    assert pl.free.polyline_ok(home)
    assert np.hypot(*(home[-1] - pl.home_xy)) < 1e-6
    assert pl.home_j[0] < pl.home_j[k] < 3 * pl.home_j[-1]


def test_time_to_pnr_decreases_as_the_vehicle_advances(calm_planner, long_plan):
    """Fly the plant along the mission with the EKF reading it; each second the PNR moves
    closer in time, by about the second flown, until it is crossed. The first 10 s are left
    out: the filter, started from one rested sample, is still narrowing its SOC sigma there
    (its usable energy's lower bound rises, and the PNR moves out by a few seconds)."""
    _, _, _, spec = long_plan
    pl = calm_planner
    pack, est = start_flight(spec, 0.75, 11, None)
    reserve = 0.2 * usable_lower_j(spec, CellStates.from_estimator(est), pl.power_w)
    seen: list[tuple[float, float | None, bool]] = []

    def each(t, xy, alt, item):
        u = usable_lower_j(spec, CellStates.from_estimator(est), pl.power_w)
        st = pl.update((*pl.frame.to_gps(*xy), alt), item, u, reserve)
        seen.append((t, st.time_to_pnr_s, st.crossed))
        return st.crossed

    fly(pack, path_legs(pl, pl.vertices, Wind(), pl.vertex_item, 0.0, True), est, on_second=each)
    times = [(t, ttp) for t, ttp, crossed in seen if ttp is not None and not crossed and t >= 10.0]
    assert len(times) > 30 and seen[-1][2], "the PNR must be ahead at first and crossed later"
    ttp = np.array([v for _, v in times])
    assert np.all(np.diff(ttp) <= 0.25), "time to PNR may only decrease"
    assert ttp[0] - ttp[-1] > 0.5 * (times[-1][0] - times[0][0])


CASES = {  # name: (wind, initial SOC, seed, weak cell (index, capacity factor, resistance factor))
    "weak pack": (Wind(0.0), 0.72, 2, None),
    "headwind home 8 m/s": (Wind(8.0, 270.0), 0.68, 3, None),
    "headwind home 10 m/s": (Wind(10.0, 270.0), 0.70, 4, None),
    "sagging cell + wind": (Wind(6.0, 250.0), 0.80, 6, (1, 0.8, 1.3)),
    # a cell at 70 % capacity and twice the resistance: beyond the filter's old 10 %
    # resistance prior, it warned 22 m after the point (issue 15)
    "badly sagging cell": (Wind(0.0), 0.90, 7, (2, 0.7, 2.0)),
    # three of bench/decision.py's weak cells drawn at random (UNSEEN), not tuned on
    "weak cell 0, 2x R, wind": (Wind(8.0, 185.0), 0.91, 22, (0, 0.88, 2.03)),
    "weak cell 3, 2x R, wind": (Wind(5.0, 161.0), 0.80, 24, (3, 0.73, 2.06)),
    "weak cell 3, 66 % Q": (Wind(0.0), 0.87, 25, (3, 0.66, 1.97)),
}


@pytest.mark.parametrize("name", list(CASES))
def test_warning_comes_before_the_point_and_the_return_keeps_the_reserve(name, long_plan):
    result, mission, profile, spec = long_plan
    wind, soc0, seed, weak = CASES[name]
    pl = PnrPlanner(mission, profile, result.free, wind)
    o = run_case(spec, pl, wind, soc0, seed, weak)
    assert o.warned_at_s is not None, "never warned"
    assert o.warned_at_s <= o.truth_pnr_s, f"warned at {o.warned_at_s:.0f} m, after the point {o.truth_pnr_s:.0f} m"
    assert o.landed_left_j >= o.reserve_j, "the return it started landed below the reserve"
    assert o.unacted_left_j < o.reserve_j, "the case is meant to end below the reserve without the warning"
