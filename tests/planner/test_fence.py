"""planner.fence: the plan's free space as MAVLink fence items (inclusion boundary,
exclusion buffers), and back."""

from __future__ import annotations

import pytest
from shapely.geometry import LineString, Point, Polygon

from planner.fence import (
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    Fence,
    FenceItem,
    fence_from_free_space,
    plan_fence,
    polygons_from_items,
)
from planner.maps import load_map
from planner.plan import plan_routes
from planner.profile import load_profile
from tests.planner.helpers import box, latlon, local_map

PROFILE = load_profile()


def _lonlat(poly: list[tuple[float, float]]) -> Polygon:
    return Polygon([(lon, lat) for lat, lon in poly])


@pytest.fixture(scope="module")
def demo():
    m = load_map("demo")
    result = plan_routes(m, m.takeoff, m.landing, PROFILE)
    return m, result, plan_fence(result)


def test_items_one_per_vertex_with_the_polygon_size(demo) -> None:
    _, result, fence = demo
    items = fence.items()
    assert fence.inclusion is not None and len(fence.exclusions) > 0
    assert len(items) == len(fence.inclusion) + sum(len(p) for p in fence.exclusions)
    assert [it.seq for it in items] == list(range(len(items)))
    head = items[:len(fence.inclusion)]
    assert {it.command for it in head} == {MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION}
    assert {it.vertex_count for it in head} == {len(fence.inclusion)}
    assert {it.command for it in items[len(head):]} == {MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION}
    back = polygons_from_items(items)
    assert back.inclusion is not None
    for a, b in zip(back.inclusion, fence.inclusion, strict=True):
        assert a == pytest.approx(b, abs=1e-7)
    assert len(back.exclusions) == len(fence.exclusions)
    for a, b in zip(back.exclusions, fence.exclusions, strict=True):
        assert all(p == pytest.approx(q, abs=1e-7) for p, q in zip(a, b, strict=True))


def test_exclusions_are_the_obstacles_as_drawn(demo) -> None:
    m, result, fence = demo
    zones = [_lonlat(p) for p in fence.exclusions]
    for obstacle in m.obstacles:
        assert any(z.contains(obstacle.buffer(-1e-9)) for z in zones)
    # in local metres: every fence vertex is a vertex of an obstacle as drawn, so the
    # planned route keeps its whole safety radius from the fence (PX4's breach prediction)
    frame = result.free.frame
    for poly in fence.exclusions:
        for lat, lon in poly:
            x, y = frame.latlon_to_xy([[lat, lon]])[0]
            gap = min(o.distance(Point(x, y)) for o in result.free.raw)
            assert gap <= 0.01
    for route in (result.spp, result.eepp):
        line = LineString(route.xy)
        assert min(line.distance(o) for o in result.free.raw) >= result.free.safety_radius_m - 0.01


@pytest.mark.parametrize("method", ["optimal", "paper"])
def test_planned_routes_stay_inside_the_fence(method) -> None:
    m = load_map("demo")
    result = plan_routes(m, m.takeoff, m.landing, PROFILE, method=method)
    fence = plan_fence(result)
    assert fence.inclusion is not None
    inclusion = _lonlat(fence.inclusion)
    zones = [_lonlat(p) for p in fence.exclusions]
    for route in (result.spp, result.eepp):
        ll = result.free.frame.xy_to_latlon(route.xy)
        # rounded as they go up (1e-7 degree), as the vehicle sees them
        line = LineString([(round(lon, 7), round(lat, 7)) for lat, lon in ll])
        assert inclusion.contains(line)
        assert not any(z.intersects(line) for z in zones), route.name


def test_a_ring_of_obstacles_is_fenced_as_its_outline() -> None:
    ring = [box(30, 30, 40, 5), box(30, 65, 40, 5), box(30, 30, 5, 40), box(65, 30, 5, 40)]
    m, frame = local_map(box(0, 0, 100, 100), ring)
    result = plan_routes(m, latlon(frame, 5, 5), latlon(frame, 95, 95), PROFILE, safety_radius_m=2.0)
    fence = plan_fence(result)
    assert len(fence.exclusions) == 1
    assert _lonlat(fence.exclusions[0]).contains(Point(*latlon(frame, 50, 50)[::-1]))


@pytest.mark.parametrize("items, why", [
    ([FenceItem(0, 5002, 4, 1, 1), FenceItem(1, 5002, 4, 2, 2), FenceItem(2, 5002, 4, 3, 1)], "not followed"),
    ([FenceItem(i, 5001, 3, i, i * i) for i in range(6)], "second inclusion"),
    ([FenceItem(0, 5002, 2, 1, 1), FenceItem(1, 5002, 2, 2, 2)], "not followed"),
])
def test_malformed_fence_items_are_refused(items, why) -> None:
    with pytest.raises(ValueError, match=why):
        polygons_from_items(items)


def test_a_polygon_of_two_vertices_cannot_be_made() -> None:
    with pytest.raises(ValueError, match="at least 3"):
        Fence(None, [[(1.0, 1.0), (2.0, 2.0)]]).items()


def _grown(result, max_items: int):
    """The demo's obstacles grown by the safety radius less the acceptance radius."""
    free = result.free
    radius = free.safety_radius_m - result.profile.flight.acceptance_radius_m
    return fence_from_free_space(free.boundary, free.raw, radius, free.frame, max_items=max_items)


def test_a_grown_fence_is_fitted_to_the_vehicles_store_keeping_the_obstacles_out(demo) -> None:
    m, result, _ = demo
    full = _grown(result, 10_000)
    fitted = _grown(result, 64)  # PX4's store
    assert len(full.items()) > 64 >= len(fitted.items())
    zones = [_lonlat(p) for p in fitted.exclusions]
    big = [_lonlat(p) for p in full.exclusions]
    for obstacle in m.obstacles:
        assert any(z.contains(obstacle) for z in zones)
    for z in zones:  # fewer chords of the same circles: inside the finer fence
        assert any(b.buffer(1e-9).contains(z) for b in big)
    bare = _grown(result, len(fitted.inclusion or []) + sum(len(o.exterior.coords) - 1 for o in m.obstacles))
    assert all(any(_lonlat(p).buffer(1e-9).contains(o) for p in bare.exclusions) for o in m.obstacles)


def test_a_map_too_detailed_for_the_vehicle_says_so(demo) -> None:
    _, result, _ = demo
    with pytest.raises(ValueError, match=r"needs \d+ vertices .* at most 20 \(fly with --no-fence"):
        plan_fence(result, max_items=20)


@pytest.mark.parametrize("method", ["optimal", "paper"])
def test_the_ground_check_passes_every_planned_mission(method) -> None:
    from planner.fence import leg_crossings
    from planner.mission import Mission

    m = load_map("demo")
    result = plan_routes(m, m.takeoff, m.landing, PROFILE, method=method)
    fence = polygons_from_items(plan_fence(result).items())  # as sent: rounded to 1e-7 degree
    for route in (result.spp, result.eepp):
        assert leg_crossings(Mission.from_route(route, PROFILE), fence) == [], route.name


def test_the_ground_check_names_the_leg_and_the_obstacle_it_crosses() -> None:
    from planner.fence import leg_crossings
    from planner.mission import NAV_LAND, NAV_TAKEOFF, NAV_WAYPOINT, Mission, MissionItem

    boundary, obstacles = box(0, 0, 200, 100), [box(80, 0, 20, 60), box(140, 40, 20, 60)]
    _, frame = local_map(boundary, obstacles)

    def ring(xy: list[tuple[float, float]]) -> list[tuple[float, float]]:
        return [latlon(frame, x, y) for x, y in xy]

    fence = Fence(ring(boundary), [ring(o) for o in obstacles])

    def at(x: float, y: float, cmd: int = NAV_WAYPOINT) -> MissionItem:
        lat, lon = latlon(frame, x, y)
        return MissionItem(cmd, 3, (0, 0, 0, float("nan")), lat, lon, 10.0)

    home = latlon(frame, 10, 80)
    # takeoff at 0, 0 (= home), over the first obstacle's top (y 70: clear), down through
    # the second (x 150, y 120 -> 20), out of the boundary (y 120), land
    items = [MissionItem(NAV_TAKEOFF, 3, (0, 0, 0, float("nan")), 0.0, 0.0, 10.0),
             at(90, 70), at(150, 120), at(150, 20), at(150, 20, NAV_LAND)]
    found = leg_crossings(Mission(home[0], home[1], 0.0, items), fence)
    assert [(c.start, c.end, c.exclusion) for c in found] == [(1, 2, None), (2, 3, None), (2, 3, 1)]
    assert found[2].inside_m == pytest.approx(60.0, abs=0.1)
    line = found[2].line()
    assert line.startswith("mission leg from item 3 to item 4 crosses geofence exclusion 2 (the obstacle at ")
    assert found[0].line().startswith("mission leg from item 2 to item 3 leaves the geofence inclusion")


def test_the_way_from_a_vehicle_landed_elsewhere_to_the_first_item_is_checked(demo) -> None:
    from planner.fence import FROM_VEHICLE, leg_crossings
    from planner.mission import Mission

    m, result, fence = demo
    mission = Mission.from_route(result.eepp, PROFILE, name="eepp")
    assert leg_crossings(mission, fence) == []
    at_start = (mission.home_lat, mission.home_lon)
    assert leg_crossings(mission, fence, at_start) == []
    # landed at the end of the last flight (the demo's landing, across the obstacles)
    found = leg_crossings(mission, fence, (m.landing[0], m.landing[1]))
    assert found and found[0].start == FROM_VEHICLE
    assert found[0].line().startswith("the way from where the vehicle is to item ")
