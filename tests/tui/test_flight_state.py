"""Telemetry folded into the fly screen's state, and the warnings drawn from it."""

from __future__ import annotations

from dataclasses import replace

from gcs.link import events as ev
from gcs.live.state import HISTORY_POINTS, FlightState
from gcs.tui.alerts import Limits, assess
from gcs.tui.widgets.battery_panel import render_battery
from tests.tui.fixtures import fixed_flight

PATH = [(35.0536, 126.7203), (35.0541, 126.7210), (35.0547, 126.7219)]


def test_events_update_state_and_bounded_histories() -> None:
    flight = fixed_flight(PATH, duration_s=200.0, rate_hz=5.0)
    state = flight.state
    assert state.mode == "AUTO.MISSION" and state.armed and state.landed == "in_air"
    assert state.satellites == 14 and state.link_state == "connected"
    assert state.lat_deg is not None and abs(state.lat_deg - PATH[-1][0]) < 1e-6
    assert len(state.voltage) == HISTORY_POINTS  # 1000 samples, bounded
    assert len(state.soc) == HISTORY_POINTS
    assert state.voltage.values[0] > state.voltage.values[-1]  # the pack discharges
    assert state.soc.values[0] > state.soc.values[-1]
    assert state.estimate is not None and 0.0 < state.estimate.soc < 0.9
    assert len(state.trail) > 100


def test_battery_panel_shows_every_cell_and_the_pack() -> None:
    flight = fixed_flight(PATH, duration_s=30.0)
    from rich.console import Console

    console = Console(width=40, record=True, color_system=None)
    console.print(render_battery(flight.state, flight.estimator.spec))
    text = console.export_text()
    for cell in ("1", "2", "3", "4"):
        assert f"\n{cell}" in text
    assert "SOC" in text and "SOP" in text and "autopilot" in text and "±" in text


def test_no_warnings_on_a_healthy_flight() -> None:
    flight = fixed_flight(PATH, duration_s=30.0)
    assert assess(flight.state) == []


def test_low_soc_imbalance_and_link_loss_are_warned() -> None:
    flight = fixed_flight(PATH, duration_s=30.0, initial_soc=0.2, weak_cell=2)
    state = flight.state
    keys = {a.key: a for a in assess(state, Limits(cell_spread_v=0.01))}
    assert keys["soc"].level in ("warning", "error")
    assert "imbalance" in keys
    state.fold(ev.LinkHealth(wall_s=0, vehicle_s=None, connected=False, heartbeat_age_s=4.0,
                             last_frame_age_s=4.0, received_packets=1, lost_packets=0))
    assert "link" in {a.key for a in assess(state)}


def test_failsafe_status_text_and_small_sop_headroom() -> None:
    flight = fixed_flight(PATH, duration_s=10.0)
    state = flight.state
    state.fold(ev.StatusText(wall_s=0, vehicle_s=None, severity=2,
                             text="Failsafe enabled: low battery"))
    live = state.estimate
    tight = replace(live, estimate=replace(live.estimate, sop_power_w=state.power_w.values[-1]))
    state.estimate = tight
    keys = {a.key for a in assess(state)}
    assert {"failsafe", "sop"} <= keys


def test_a_pre_arm_failure_on_the_ground_is_a_reason_to_wait_not_a_failsafe() -> None:
    """PX4 SITL says "Preflight Fail: heading estimate not stable" (critical) while its EKF
    settles after boot, then sets the pre-arm bit: a warning until then, never a failsafe."""
    state = FlightState()
    state.fold(ev.Prearm(wall_s=0, vehicle_s=None, ready=False))
    state.fold(ev.StatusText(wall_s=0, vehicle_s=None, severity=2,
                             text="Preflight Fail: heading estimate not stable"))
    (alert,) = assess(state)
    assert alert.key == "preflight" and alert.level == "warning"
    assert "heading estimate" in alert.text and state.failsafe is None
    state.fold(ev.Prearm(wall_s=1, vehicle_s=None, ready=True))
    assert assess(state) == [] and state.armable is True
    state.fold(ev.Armed(wall_s=2, vehicle_s=None, armed=True))
    state.fold(ev.StatusText(wall_s=3, vehicle_s=None, severity=2, text="Failsafe: RC lost"))
    assert {a.key for a in assess(state)} == {"failsafe"}


def test_empty_state_renders() -> None:
    assert "no battery telemetry" in str(render_battery(FlightState()))


def _kw(t: float) -> dict:
    return {"wall_s": 1_750_000_000.0 + t, "vehicle_s": t}


def test_link_warning_is_the_links_verdict_not_a_late_heartbeat() -> None:
    """Measured under load (2 busy cores, the app flying at 6x): HEARTBEAT age reached 9 s
    while no frame was older than 0.3 s. The link was never lost: no warning."""
    state = fixed_flight(PATH, duration_s=10.0).state
    state.fold(ev.LinkHealth(**_kw(11.0), connected=True, heartbeat_age_s=9.2,
                             last_frame_age_s=0.29, received_packets=5000, lost_packets=0))
    assert "link" not in {a.key for a in assess(state)}
    state.fold(ev.LinkHealth(**_kw(12.0), connected=False, heartbeat_age_s=10.0,
                             last_frame_age_s=2.4, received_packets=5000, lost_packets=0))
    (link,) = [a for a in assess(state) if a.key == "link"]
    assert link.text == "link lost (no frame for 2 s)"


def test_mission_finished_as_px4_reports_it() -> None:
    """PX4 keeps MISSION_CURRENT on the last item and reports it reached; the built-in
    vehicle may say current == count. Both are "finished"; completed needs landed, disarmed."""
    state = FlightState()
    state.fold(ev.MissionProgress(**_kw(1.0), current=4, total=5, reached=3))
    assert not state.mission_finished
    state.fold(ev.MissionProgress(**_kw(2.0), current=4, total=5, reached=4))
    assert state.mission_finished and not state.completed
    state.fold(ev.Armed(**_kw(0.5), armed=True))
    state.fold(ev.LandedState(**_kw(3.0), state="on_ground"))
    assert not state.completed  # still armed
    state.fold(ev.Armed(**_kw(4.0), armed=False))
    assert state.completed
    other = FlightState()
    other.fold(ev.MissionProgress(**_kw(1.0), current=5, total=5, reached=None))
    assert other.mission_finished


def test_energy_without_a_current_sensor_is_not_measured() -> None:
    """PX4 SITL sends current -1 (decoded as None): the summary says null and why, not 0."""
    from gcs.live.driver import FlightDriver

    driver = FlightDriver(record=False)
    for k in range(20):
        driver.feed(ev.Battery(**_kw(float(k)), battery_id=0, pack_voltage_v=16.2,
                               cell_voltages_v=None, current_a=None, consumed_ah=None,
                               consumed_j=None, remaining_pct=100.0, temperature_c=None,
                               source="BATTERY_STATUS", note="pack voltage only"))
    summary = driver.summary()
    assert summary["energy_used_wh"] is None
    assert summary["energy_note"] == "not measured: the vehicle reports no battery current"
    measured = fixed_flight(PATH, duration_s=30.0).summary()
    assert measured["energy_used_wh"] > 0 and "energy_note" not in measured


def test_the_fly_map_draws_the_uploaded_mission() -> None:
    """The mission the vehicle holds, even without a plan in this session (a mission file),
    in a frame centred on its home; the same array while it is unchanged."""
    from gcs.tui.map_view import FlyMap
    from tests.gcs.helpers import short_mission

    mission = short_mission([(0, 150), (150, 150)])
    fly_map = FlyMap()
    scene = fly_map.scene(None, "eepp", mission, [])
    points = [it for _, it in mission.positions()]
    assert scene.mission is not None and scene.mission.shape == (len(points), 2)
    x, y = scene.mission.max(axis=0)
    assert abs(x - 150) < 1.0 and abs(y - 150) < 1.0  # east 150 m, north 150 m of home
    again = fly_map.scene(None, "eepp", mission, [(mission.home_lat, mission.home_lon)])
    assert again.mission is scene.mission and again.vehicle is not None
