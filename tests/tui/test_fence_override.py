"""A mission leg across the geofence, uploaded from the app to the built-in vehicle (a real
`python -m sitl` over UDP, through MAVSDK): the driver's ground check refuses it in one
error notification, and the app asks whether to override it, as it does for a NO-GO at
Start. Declined, nothing goes up; overridden, it is uploaded (read back from the vehicle
here as well) for that one upload only."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
from shapely.geometry import LineString, Point, box

from gcs.link.mission_items import compare_items, raw_items
from gcs.live.driver import FlightDriver
from gcs.tui import plan_job
from gcs.tui.app import EeppApp
from gcs.tui.screens.confirm import ConfirmScreen
from gcs.tui.session import Session
from planner.fence import fence_from_free_space, leg_crossings
from planner.geo import LocalFrame
from planner.maps import load_map
from planner.mission import Mission
from tests.tui.helpers import messages, wait_for
from tests.vehicle import running_vehicle

pytestmark = pytest.mark.slow

SPEED = 6
HALF_SIDE_M = 5.0  # the exclusion put across the route: a 10 m square


@pytest.fixture(scope="module")
def demo_plan() -> plan_job.PlanOutcome:
    demo = load_map("demo")
    return plan_job.run_plan(plan_job.PlanRequest("demo", demo.takeoff, demo.landing))


def fence_across_longest_leg(mission: Mission) -> tuple[list, int, int]:
    """Fence items with one exclusion across the middle of the mission's longest leg (an
    obstacle the route was not planned around), and the leg's first and last items
    (numbered from 1; a command item such as a speed change may lie between them)."""
    frame = LocalFrame(mission.home_lat, mission.home_lon)
    points = [(seq, tuple(float(v) for v in frame.to_local(it.lat, it.lon)))
              for seq, it in mission.positions() if (it.lat, it.lon) != (0.0, 0.0)]
    (a, pa), (b, pb) = max(zip(points, points[1:], strict=False),
                           key=lambda leg: LineString([leg[0][1], leg[1][1]]).length)
    mid = LineString([pa, pb]).interpolate(0.5, normalized=True)
    square = box(mid.x - HALF_SIDE_M, mid.y - HALF_SIDE_M, mid.x + HALF_SIDE_M, mid.y + HALF_SIDE_M)
    assert not any(square.contains(Point(p)) for _, p in points)  # a leg, no waypoint, inside
    fence = fence_from_free_space(box(-1000, -1000, 1000, 1000), [square], 0.0, frame)
    assert [c.start for c in leg_crossings(mission, fence)] == [a]
    return fence.items(), a + 1, b + 1


async def _vehicle_mission(flight: FlightDriver) -> list:
    """The mission the vehicle holds, downloaded on the app's own MAVSDK connection."""
    from mavsdk.asyncio.plugins.mission_raw import MissionRawError

    try:
        return list(await flight.link._mission.download_mission())
    except MissionRawError as exc:  # an empty vehicle may answer "no mission" instead of []
        assert "NO_MISSION" in exc.result.name, exc.result.name
        return []


async def _press_upload(pilot, app: EeppApp) -> str:
    """u, then the refusal's error notification and the question that follows it."""
    errors = len(messages(app, "error"))
    await pilot.press("u")
    await wait_for(pilot, lambda: isinstance(app.screen, ConfirmScreen), what="the override question")
    (refusal,) = messages(app, "error")[errors:]
    return refusal


async def test_a_leg_across_the_fence_is_refused_then_uploaded_only_when_overridden(
        demo_plan, tmp_path: Path) -> None:
    mission = demo_plan.missions["eepp"]
    fence, first_item, last_item = fence_across_longest_leg(mission)
    lat, lon = load_map("demo").takeoff
    with running_vehicle(speed=SPEED, home=f"{lat},{lon},0") as vehicle:
        flight = FlightDriver(record=False)
        # the plan's geofence replaced by one with an obstacle across the route, which the
        # route was not planned around
        plan = dataclasses.replace(demo_plan, fence=fence)
        session = Session(map_path="demo", plan=plan, connect_url=vehicle.url)
        app = EeppApp(session, flight=flight)
        async with app.run_test(size=(120, 40)) as pilot:
            await wait_for(pilot, lambda: flight.link is not None, what="the connection")
            await pilot.press("f2")
            await wait_for(pilot, lambda: (flight.state.gps_fix or 0) >= 3, what="a GPS fix")

            refusal = await _press_upload(pilot, app)
            assert refusal.startswith(f"Upload: refusing to upload: mission leg from item {first_item} to "
                                      f"item {last_item} crosses geofence exclusion 1 (the obstacle at ")
            assert "\n" not in refusal and "--override-fence" not in refusal, refusal
            question = app.screen
            assert question._yes_label == "Override and upload" and question._danger
            assert question._detail.startswith(f"mission leg from item {first_item} ")
            assert question._detail.endswith(" m"), question._detail

            await pilot.press("n")  # declined: nothing went up, not even the fence
            await wait_for(pilot, lambda: not isinstance(app.screen, ConfirmScreen), what="the answer")
            await pilot.pause(0.5)
            assert flight.upload_report is None and flight.mission is None
            assert not any("uploaded" in m for m in messages(app)), messages(app)
            assert await _vehicle_mission(flight) == []

            await _press_upload(pilot, app)  # asked again: the decline kept no override
            await pilot.press("y")
            await wait_for(pilot, lambda: any("read-back" in m for m in messages(app))
                           or len(messages(app, "error")) > 2, timeout_s=60, what="the upload")
            assert "Upload: geofence crossing overridden by the operator: uploading" in messages(app, "warning")
            assert any(m.startswith("Upload: EEPP uploaded: ") and m.endswith("read-back verified")
                       for m in messages(app)), "\n".join(messages(app))
            assert any(m.startswith("Flight: geofence uploaded and verified") for m in messages(app))
            assert flight.mission is mission and flight.upload_report.verified
            assert compare_items(raw_items(mission), await _vehicle_mission(flight)) == []

            await _press_upload(pilot, app)  # the override was for that one upload
            assert flight.override_fence is False
            await pilot.press("n")
        await flight.close()
