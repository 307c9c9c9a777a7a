"""The built-in vehicle flies PX4's speeds (issue 13's flight model), in-process at full rate.

At PX4's defaults it overshot its 5 m/s cruise by 7 % (11 % on a leg from a corner) and sped
up faster than MPC_ACC_HOR allows: its cascade lacked PX4's velocity D term and the
trajectory's time stretch (docs/sitl.md, "Cruise speed at PX4's defaults"). The mission and
its figures are tests/px4/cruise_mission.py's; tests/px4/test_cruise_speed.py flies the
same mission on PX4 SITL beside it.
"""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink

from planner.px4 import PX4_DEFAULTS
from sitl.autopilot import MISSION
from sitl.mission import MissionItem
from sitl.navigator import Carry, Leg, Limits, follow_plan, plan_axis
from sitl.options import parse_options
from sitl.simulation import Simulation
from tests.px4.cruise_mission import PX4_CORNER_MPS, leg_figures, rows, setpoint_rise_s
from tests.px4.mavlink_flight import Sample
from tests.vehicle import free_udp_port

MAX_STEPS = 40_000  # 400 s of vehicle time; the mission takes about 90 s
PX4_PARAMS = [arg for k, v in PX4_DEFAULTS.items() for arg in ("--param", f"{k}={v:g}")]
# PX4 SITL overshot by 2.7-2.9 % on this mission (its SIH airframe given our drag,
# tests/px4/test_cruise_speed.py); the built-in vehicle did 7.2 % and 10.6 % before the fix
PEAK_OVER_CRUISE = 1.04


def fly(*options: str) -> list[Sample]:
    """The mission at --speed max, the vehicle's true state at every 10 ms step."""
    args = parse_options(["--connect", f"udpout://127.0.0.1:{free_udp_port()}", "--speed", "max", *options])
    sim = Simulation(args)
    try:
        sim.missions.stores[mavlink.MAV_MISSION_TYPE_MISSION] = [
            MissionItem(r.seq, r.frame, r.command, r.current, r.autocontinue, r.param1, r.param2, r.param3,
                        r.param4, r.x, r.y, r.z) for r in rows((sim.home.lat_deg, sim.home.lon_deg, sim.home.alt_m))]
        sim.autopilot.mission_changed()
        track: list[Sample] = []
        ap, b = sim.autopilot, sim.body
        for _ in range(MAX_STEPS):
            sim.step()
            if ap.gps_fix and not ap.armed and not track:
                assert ap.set_mode(*MISSION) == mavlink.MAV_RESULT_ACCEPTED
                assert ap.arm() == mavlink.MAV_RESULT_ACCEPTED
            if ap.armed:
                track.append(Sample(sim.t, b.x, b.y, b.z, b.vx, b.vy, b.vz))
            elif track:
                return track
        raise AssertionError(f"the mission did not end within {MAX_STEPS} steps")
    finally:
        sim.close()


@pytest.fixture(scope="module")
def at_px4_defaults() -> list[Sample]:
    track = fly(*PX4_PARAMS)
    for leg in (1, 2):  # the figures of docs/sitl.md (pytest -s shows them)
        print(f"PX4 defaults, leg {leg}: {leg_figures(track, leg, PX4_DEFAULTS['MPC_XY_CRUISE']).row()}")
    return track


@pytest.mark.parametrize("leg", [1, 2])
def test_cruise_speed_at_px4_defaults_is_not_overshot(at_px4_defaults, leg):
    f = leg_figures(at_px4_defaults, leg, PX4_DEFAULTS["MPC_XY_CRUISE"])
    cruise = PX4_DEFAULTS["MPC_XY_CRUISE"]
    assert cruise * 0.98 < f.peak_mps < cruise * PEAK_OVER_CRUISE, f.row()
    assert f.plateau_mps == pytest.approx(cruise, abs=0.1), f.row()


@pytest.mark.parametrize("leg", [1, 2])
def test_it_speeds_up_no_faster_than_px4s_setpoint(at_px4_defaults, leg):
    """Before the fix the vehicle went from 2 to 4.5 m/s in 0.70 s, faster than its
    setpoint (0.875 s at MPC_ACC_HOR 3, MPC_JERK_AUTO 4): the P terms added to the
    acceleration feed-forward. It may lag the setpoint (PX4 SITL: 1.13-1.20 s), not lead it."""
    p = PX4_DEFAULTS
    f = leg_figures(at_px4_defaults, leg, p["MPC_XY_CRUISE"])
    ideal = setpoint_rise_s(p["MPC_XY_CRUISE"], p["MPC_ACC_HOR"], p["MPC_JERK_AUTO"])
    assert ideal == pytest.approx(0.875, abs=1e-6)
    assert ideal - 0.06 < f.rise_s < ideal + 0.5, f.row()


def test_the_bundled_profile_still_reaches_cruise_and_no_more():
    """The profile's paper acceleration (0.5 m/s^2): peak 5.06 m/s before the fix, 5.02 after."""
    track = fly()
    for leg in (1, 2):
        f = leg_figures(track, leg, 5.0)
        print(f"bundled profile, leg {leg}: {f.row()}")
        assert 4.95 < f.peak_mps < 5.0 * 1.01, f.row()


def test_the_setpoint_waits_for_a_vehicle_that_lags_it():
    """PositionSmoothing's time stretch: 1 - e / MPC_XY_ERR_MAX while the vehicle is behind."""
    class Body:
        x = y = z = 0.0

    leg = Leg((0.0, 0.0, 10.0), (100.0, 0.0, 10.0), Limits(5.0, 3.0, 1.5, 3.0, jerk=4.0, xy_err_max=2.0))
    leg.s, leg.speed = 1.0, 5.0
    body = Body()
    assert leg._time_stretch(body) == pytest.approx(0.5)  # 1 m behind
    body.x = 3.0
    assert leg._time_stretch(body) == 1.0  # ahead: the setpoint does not wait
    body.x, body.y = 1.0, -3.0
    assert leg._time_stretch(body) == 0.0  # 3 m off to the side: it stops until the vehicle is back
    before = leg.s
    leg.setpoint(body, 0.01)
    assert leg.s == before
    body.x, body.y = 1.0, 0.0
    leg.setpoint(body, 0.01)
    assert leg.s == pytest.approx(before + 5.0 * 0.01, rel=0.01)
    assert math.isfinite(leg.speed)
    climb = Leg((0.0, 0.0, 0.0), (0.0, 0.0, 30.0), Limits(5.0, 3.0, 1.5, 3.0, jerk=4.0, xy_err_max=2.0))
    body.x, body.y = 3.0, 0.0  # blown off to the side while climbing
    assert climb._time_stretch(body) == 1.0


def test_the_corner_is_flown_at_px4s_speed(at_px4_defaults):
    """PX4 SITL's lowest speed at this corner: 0.83-1.47 m/s over ten runs; the built-in
    vehicle's was 0.39 m/s while a new leg braked the old one's velocity at once."""
    f = leg_figures(at_px4_defaults, 1, PX4_DEFAULTS["MPC_XY_CRUISE"])
    low, high = PX4_CORNER_MPS
    assert low <= f.corner_mps <= high, f.row()


class _At:
    """A vehicle exactly on its setpoint (no time stretch)."""

    def __init__(self) -> None:
        self.x = self.y = self.z = 0.0

    def follow(self, sp) -> None:
        self.x, self.y, self.z = sp.x, sp.y, sp.z


@pytest.mark.parametrize("jerk", [4.0, 0.0])
def test_a_leg_after_a_right_angle_takes_over_the_old_velocity(jerk):
    """Heading east at the corner speed (1.73 m/s), then north: the east velocity decays while
    the north one builds (PX4's per-axis smoothing), instead of stopping at once; without a
    jerk limit each axis is only acceleration-limited."""
    corner = (100.0, 0.0, 15.0)
    start = (98.0, 0.0, 15.0)  # the setpoint when the vehicle is accepted at the waypoint
    carry = Carry(corner, (1.73, 0.0, 0.0), (0.0, 0.0, 0.0), 1.73)
    limits = Limits(5.0, 3.0, 1.5, 3.0, jerk=jerk, corner_accel=1.5, xy_err_max=2.0)
    leg = Leg(start, (100.0, 100.0, 15.0), limits, accept_radius=2.0, carry=carry)
    body = _At()
    body.x, body.y, body.z = start
    sp = leg.setpoint(body, 0.01)
    assert (sp.vx, sp.vy) == pytest.approx((1.73, 0.0), abs=0.05)  # not braked at once
    speeds, east = [], []
    for _ in range(300):
        body.follow(sp)
        sp = leg.setpoint(body, 0.01)
        speeds.append(math.hypot(sp.vx, sp.vy))
        east.append(sp.x)
    assert min(speeds) > 1.2  # the setpoint's speed through the turn
    assert speeds[-1] > 4.0  # then on to cruise along the new leg
    # the L1 point brings it back onto the leg from the waypoint (x = 100), past it by less
    # than the old velocity would carry it
    assert 99.0 < max(east) < 101.0 and abs(sp.x - 100.0) < 1.0


def test_a_leg_straight_on_keeps_one_axis():
    """Collinear waypoints: the new leg takes over the speed and acceleration along it, and no
    cross-track axis (the straight-leg trajectory, bit for bit as before)."""
    carry = Carry((50.0, 0.0, 15.0), (4.0, 0.0, 0.0), (-1.0, 0.0, 0.0), 4.0)
    leg = Leg((49.0, 0.0, 15.0), (150.0, 0.0, 15.0), Limits(5.0, 3.0, 1.5, 3.0, jerk=4.0), carry=carry)
    assert not leg.crossing and leg.speed == 4.0 and leg.accel == -1.0
    assert leg.a == (49.0, 0.0, 15.0)


def test_axes_end_together():
    """timeSynchronization: the axis with less to change is planned over the other's time."""
    fast = plan_axis(-1.7, 0.0, 0.0, 3.0, 4.0)
    slow = plan_axis(0.0, 0.0, 4.0, 3.0, 4.0)
    assert fast.total < slow.total
    stretched = plan_axis(-1.7, 0.0, 0.0, 3.0, 4.0, slow.total)
    assert stretched.total == pytest.approx(slow.total)
    for plan, v, target in ((fast, -1.7, 0.0), (slow, 0.0, 4.0), (stretched, -1.7, 0.0)):
        _, v_end, a_end = follow_plan(plan, v, 0.0, plan.total + 0.5, 4.0)
        assert v_end == pytest.approx(target, abs=1e-6) and a_end == 0.0
