"""The whole job through the app, as an operator does it with keys: plan the demo map,
upload to the built-in vehicle (a real `python -m sitl` over UDP, through MAVSDK), start
(arm and go) with its confirmation, fly to completion while the battery panel updates, then open the
recording in the analyse screen."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gcs.live.driver import FlightDriver
from gcs.tui.app import EeppApp
from gcs.tui.screens.analyse import AnalyseScreen
from gcs.tui.screens.confirm import ConfirmScreen
from gcs.tui.session import Session
from gcs.tui.widgets.battery_panel import BatteryPanel
from gcs.tui.widgets.comparison_table import ComparisonTable
from gcs.tui.widgets.map_canvas import MapCanvas
from planner.maps import load_map
from tests.tui.helpers import messages, wait_for
from tests.vehicle import running_vehicle

pytestmark = pytest.mark.slow

SPEED = 6  # vehicle s per wall s: the ~160 s mission takes ~30 s; faster starves a loaded CI box


async def _confirm(pilot, app: EeppApp, key: str) -> None:
    await pilot.press(key)
    await wait_for(pilot, lambda: isinstance(app.screen, ConfirmScreen), what=f"{key}'s question")
    await pilot.press("y")


async def test_plan_upload_fly_to_completion_and_analyse(tmp_path: Path) -> None:
    lat, lon = load_map("demo").takeoff
    # COM_DISARM_PRFLT: PX4 disarms a vehicle armed on the ground after 10 s (under 2 s of
    # wall time at this speed): a loaded test machine must not turn that into a failure
    with running_vehicle(speed=SPEED, home=f"{lat},{lon},0",
                         param="COM_DISARM_PRFLT=60") as vehicle:
        flight = FlightDriver(record_dir=tmp_path)
        session = Session(map_path="demo", auto_plan=True, connect_url=vehicle.url)
        app = EeppApp(session, flight=flight)
        async with app.run_test(size=(120, 40)) as pilot:
            await wait_for(pilot, lambda: session.plan is not None and flight.link is not None,
                           what="the plan and the connection")
            await pilot.press("f2")
            panel = app.screen.query_one(BatteryPanel)
            # as an operator does: wait until the vehicle reports a GPS fix and its battery
            await wait_for(pilot, lambda: (flight.state.gps_fix or 0) >= 3
                           and flight.state.estimate is not None, what="a ready vehicle")
            for attempt in range(2):  # a starved vehicle can time out once: press u again
                await pilot.press("u")
                # "read-back": the mission's notification (the geofence's comes before it)
                await wait_for(pilot, lambda: any("read-back" in m for m in messages(app))
                               or any(m.startswith("Upload") for m in messages(app, "error")),
                               what="the upload's outcome")
                if any("read-back" in m for m in messages(app)):
                    break
                assert attempt == 0 and "TIMEOUT" in messages(app, "error")[-1], messages(app)
                app.message_log.clear()
            assert any("read-back verified" in m for m in messages(app))
            # the map's geofence went up first, every vertex of it (as `eepp fly` sends it)
            vertices = len(session.plan.fence)
            assert f"Flight: geofence uploaded and verified: {vertices} vertices" in messages(app), messages(app)
            await _confirm(pilot, app, "s")  # arms and starts, as QGroundControl's slider
            socs: list[float] = []
            updates = panel.updates

            def done() -> bool:
                if panel.shown_soc is not None and (not socs or socs[-1] != panel.shown_soc):
                    socs.append(panel.shown_soc)
                state = flight.state
                return state.mission_finished and state.landed == "on_ground" and not state.armed

            def describe() -> str:
                s = flight.state
                return (f"{s.mode} armed={s.armed} {s.landed} item {s.mission_current}/"
                        f"{s.mission_total} vehicle says {list(s.status_texts)}")

            await wait_for(pilot, done, timeout_s=90, what="the mission to finish and land",
                           state=describe)
            assert not messages(app, "error"), messages(app, "error")
            assert panel.updates - updates > 10  # the panel kept redrawing during the flight
            assert len(socs) > 5 and socs[-1] < socs[0]  # and what it showed went down
            assert len(flight.state.trail) > 50
            recording = flight.recording_path
            assert recording is not None and recording.parent == tmp_path
            await wait_for(pilot, lambda: flight.outcome == "completed", what="the driver done")
            # the recording keeps the pack and the mission as data, and the whole mission's
            # prediction, as `eepp fly` and the experiment record them
            meta = json.loads(recording.with_suffix(".json").read_text())
            assert meta["profile"]["pack"] == dict(session.plan.profile.pack)
            assert [it["command"] for it in meta["mission"]["items"]] == [
                it.command for it in session.mission.items]
            assert meta["prediction"]["mission_energy_wh"] > meta["prediction"]["route_energy_wh"]
            await pilot.press("f3")
            assert isinstance(app.screen, AnalyseScreen)
            await pilot.press("l")
            await wait_for(pilot, lambda: "a" in app.screen._flights, timeout_s=60,
                           what="the recording analysed")
            analysed = app.screen._flights["a"]
            assert analysed.path == recording
            assert analysed.analysis.distance_m > 100
            assert app.screen.query_one(ComparisonTable).row_count == 7
            # the track among the obstacles it was planned around (from the recording)
            track = app.screen.query_one("#analyse-track", MapCanvas).scene
            assert len(track.obstacles) == len(session.plan.map.obstacles) > 0
        await flight.close()
