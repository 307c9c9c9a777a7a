"""A .plan's geoFence: `eepp plan` writes the fence that is really uploaded (plan_fence),
`eepp fly` reads it back as the same fence items, and a geoFence that cannot be sent as
drawn is refused with one line."""

from __future__ import annotations

import json

import pytest

from planner.errors import PlanError
from planner.fence import plan_fence
from planner.formats import read_plan_fence, write_plan
from planner.formats.plan import loads_plan_fence
from planner.maps import load_map
from planner.mission import Mission
from planner.plan import plan_routes
from planner.profile import load_profile

PROFILE = load_profile()


@pytest.fixture(scope="module")
def planned():
    m = load_map("demo")
    result = plan_routes(m, m.takeoff, m.landing, PROFILE)
    return result, Mission.from_route(result.eepp, PROFILE, name="eepp")


def test_the_plans_geofence_is_the_uploaded_fence_and_reads_back_as_its_items(planned, tmp_path):
    result, mission = planned
    fence = plan_fence(result)
    path = write_plan(mission, tmp_path / "m.plan", fence=fence)
    doc = json.loads(path.read_text())
    polygons = doc["geoFence"]["polygons"]
    assert [p["inclusion"] for p in polygons] == [True] + [False] * len(fence.exclusions)
    # the vertices are plan_fence's (the buffered obstacles), not the obstacles as drawn
    assert len(polygons[1]["polygon"]) != len(result.map.obstacles[0].exterior.coords) - 1
    back = read_plan_fence(path)
    assert back is not None and back.items() == fence.items()


def test_a_plan_without_a_geofence_has_no_fence(planned, tmp_path):
    _, mission = planned
    assert read_plan_fence(write_plan(mission, tmp_path / "m.plan")) is None


@pytest.mark.parametrize("fence, message", [
    ({"circles": [{"circle": {"center": [1, 2], "radius": 5}, "inclusion": True}], "polygons": []},
     "geoFence has 1 circle"),
    ({"polygons": [{"inclusion": True, "polygon": [[0, 0], [0, 1], [1, 1]]},
                   {"inclusion": True, "polygon": [[0, 0], [0, 2], [2, 2]]}]},
     "geoFence polygon 2: a second inclusion polygon"),
    ({"polygons": [{"inclusion": False, "polygon": [[0, 0], [0, 1]]}]}, "geoFence polygon 1: 2 vertices"),
    ({"polygons": [{"inclusion": False, "polygon": [[0, 0], [0, 1], [95, 1]]}]},
     "geoFence polygon 1: a vertex is not a latitude, longitude"),
    ({"polygons": [{"inclusion": False, "polygon": "here"}]}, "geoFence polygon 1: 'polygon' must be"),
])
def test_a_geofence_that_cannot_be_sent_as_drawn_is_one_clear_line(fence, message):
    text = json.dumps({"fileType": "Plan", "geoFence": fence})
    with pytest.raises(PlanError, match=message) as info:
        loads_plan_fence(text, "x.plan")
    assert str(info.value).startswith("x.plan: ") and "\n" not in str(info.value)
