"""A .plan's geoFence: `eepp plan` writes the fence that is really uploaded (plan_fence),
`eepp fly` reads it back as the same fence items, and a geoFence that cannot be sent as
drawn is refused with one line."""

from __future__ import annotations

import json

import numpy as np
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


def test_eepp_plans_files_carry_the_fence_that_is_uploaded(planned, tmp_path):
    from gcs.planning import write_outputs

    result, _ = planned
    written = write_outputs(result, PROFILE, tmp_path, "demo")
    for name in ("spp", "eepp"):
        back = read_plan_fence(written[f"{name}_plan"])
        assert back is not None and back.items() == plan_fence(result).items()


def test_a_map_whose_fence_the_vehicle_cannot_store_keeps_its_obstacles_as_drawn(tmp_path):
    from shapely.geometry import Polygon

    from gcs.planning import write_outputs
    from planner.geo import LocalFrame
    from planner.maps import ObstacleMap

    frame = LocalFrame(35.0536, 126.7203)

    def poly(xy):
        return Polygon(frame.xy_to_latlon(np.asarray(xy, dtype=float))[:, ::-1])

    squares = [poly([(x, y), (x + 6, y), (x + 6, y + 6), (x, y + 6)])
               for x in range(40, 300, 60) for y in range(40, 300, 60)]  # 25 obstacles, > 64 vertices
    m = ObstacleMap(poly([(0, 0), (340, 0), (340, 340), (0, 340)]), squares, "grid", "grid")
    start, goal = (tuple(float(v) for v in frame.to_gps(10.0, 10.0)),
                   tuple(float(v) for v in frame.to_gps(330.0, 330.0)))
    result = plan_routes(m, start, goal, PROFILE)
    with pytest.raises(ValueError):
        plan_fence(result)
    written = write_outputs(result, PROFILE, tmp_path, "grid")
    back = read_plan_fence(written["eepp_plan"])
    assert back is not None and len(back.exclusions) == len(squares)
    assert [len(p) for p in back.exclusions] == [4] * len(squares)  # as drawn, not grown
