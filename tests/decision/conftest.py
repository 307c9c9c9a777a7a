"""A longer mission than the demo's (about 1.1 km between obstacles), planned by the real
planner once per test session: the point of no return needs room to fall along the route."""

from __future__ import annotations

import pytest

from battery.pack import PackSpec
from planner.mission import Mission
from planner.plan import plan_routes
from planner.profile import load_profile
from tests.planner.helpers import box, latlon, local_map


@pytest.fixture(scope="session")
def long_plan():
    m, frame = local_map([(-100, -300), (1200, -300), (1200, 300), (-100, 300)],
                         [box(200, -60, 80, 160), box(500, -150, 60, 170), box(750, -20, 90, 140)])
    profile = load_profile()
    result = plan_routes(m, latlon(frame, 0, 0), latlon(frame, 1050, 0), profile)
    mission = Mission.from_route(result.eepp, profile, name="long")
    return result, mission, profile, PackSpec.from_profile_section(profile.pack)
