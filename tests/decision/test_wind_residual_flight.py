"""Wind from the power residual on a real flight: the built-in vehicle (`python -m sitl`,
its own process, MAVLink over UDP through MAVSDK and the flight driver, 10x) flies a
six-leg out-and-back pattern (east and west at 5 and 2.5 m/s, north, south) in 7 m/s from 270 deg (with gusts) with
EKF2_DRAG_CTRL=0, so no WIND_COV comes; the decision fits the wind to the BATTERY_STATUS
power (V x I) and the telemetry's ground velocity and prices the point of no return with
it instead of the user's --wind.

A self-check, said plainly: the built-in vehicle draws its power from our own power model
(planner.power, sitl/powertrain.py), the one the fit inverts; what it adds over the unit
tests is real flight (corners, accelerations, PX4-like speed control, gusts, the pack's
sampling, the link). To make it less of one, the second flight flies a vehicle whose
airframe differs from the planner's profile (the study's "real" vehicle of
gcs.experiment.study, via the vehicle's --profile as the experiment's --vehicle-profile
does): motor efficiency 0.72 -> 0.66 (scale, which k should take), avionics 5 -> 8 W
(an offset) and body drag area 0.04 -> 0.06 m^2 (the shape of the power curve, which k
cannot take and which is read partly as wind). The errors measured are in docs/decision.md.
"""

from __future__ import annotations

import asyncio
import math
from dataclasses import replace
from pathlib import Path

import pytest

from battery.pack import PackSpec
from gcs.decision.live import FlightDecision
from gcs.decision.needed import Wind
from gcs.decision.wind import RESIDUAL, residual_wind_bound
from gcs.decision.wind_residual import ResidualWind
from gcs.experiment.calibration import profile_text, replace_airframe_values
from gcs.experiment.study import REAL_VEHICLE
from gcs.link import events as ev
from planner.mission import DO_CHANGE_SPEED, FRAME_MISSION, Mission, MissionItem
from planner.profile import load_profile
from tests.decision.flying import fly_builtin
from tests.gcs.helpers import short_mission

pytestmark = pytest.mark.slow

SIMULATED = "7,270"  # the vehicle's mean wind (gusts of 15 % about it): the truth compared with
USER_WIND = Wind(2.0, 90.0)  # what the operator typed
LEG_M = 60.0
# PX4's default horizontal acceleration: with the profile's 0.5 m/s^2 (the paper's) the
# vehicle would spend half of each leg speeding up and slowing down
PX4_SPEEDS = ["MPC_ACC_HOR=3"]
# heading (deg) and groundspeed (m/s) of each leg: a loop of eight headings, alternately at
# 5 m/s (the vehicle profile's cap, the paper's) and 3 m/s
LEGS = [(heading, 5.0 if i % 2 == 0 else 3.0) for i, heading in enumerate(range(0, 360, 45))]
TRUE_SPEED, TRUE_FROM = 7.0, 270.0
# Against the mean wind (the window's own mean wind is off it by ~0.4 m/s per axis: gusts
# with a 7 s time constant over 120 s), for the same model: the fit's wind or, when its
# direction is not known, one of its two minima within 1 m/s and 20 deg of the truth
# (seen in 5 flights: 7.5-7.8 m/s from 262-274 deg, 3 of them as the rival of the mirror).
SPEED_TOLERANCE_MPS = 1.0
DIRECTION_TOLERANCE_DEG = 20.0
# A vehicle with 50 % more drag than the model reads a stronger wind (seen 8.4-9.2 m/s):
# the extra power at high airspeed looks like headwind. Too much wind is the cautious side.
SPEED_TOLERANCE_OTHER_MPS = (1.0, 3.0)  # below, above the true speed


def loop_mission(alt_m: float = 20.0) -> Mission:
    """The legs of LEGS from home, each at its own groundspeed (DO_CHANGE_SPEED before it)."""
    points, east, north = [], 0.0, 0.0
    for heading, _ in LEGS:
        east += LEG_M * math.sin(math.radians(heading))
        north += LEG_M * math.cos(math.radians(heading))
        points.append((east, north))
    m = short_mission(points, alt_m=alt_m, speed_mps=LEGS[0][1])
    items = m.items[:1]  # take-off (its DO_CHANGE_SPEED is replaced by one per leg)
    for item, (_, speed) in zip(m.items[2:], LEGS, strict=False):
        items += [MissionItem(DO_CHANGE_SPEED, FRAME_MISSION, (1, speed, -1, 0)), item]
    return replace(m, items=items + m.items[2 + len(LEGS):], name="wind-loop")


class RecordingDecision(FlightDecision):
    """The flight's decision, keeping what each tick priced with (for the assertions)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.seen: list[tuple[str, ResidualWind | None]] = []

    def tick(self, *args, **kwargs):
        status = super().tick(*args, **kwargs)
        if status is not None:
            self.seen.append((self.wind_used.source, self.residual))
        return status


async def _fly(vehicle_profile: Path | None = None, record_dir: Path | None = None):
    profile = load_profile()
    spec = PackSpec.from_profile_section(profile.pack)
    decision = RecordingDecision(loop_mission(), profile, spec, wind=USER_WIND)
    winds: list[ev.WindEstimate] = []

    def on_event(e: ev.TelemetryEvent) -> None:
        if isinstance(e, ev.WindEstimate):
            winds.append(e)

    options = {"wind": SIMULATED, "param": ["EKF2_DRAG_CTRL=0", *PX4_SPEEDS]}
    driver = await fly_builtin(loop_mission(), profile, decision=decision, on_event=on_event,
                               vehicle_profile=vehicle_profile, record_dir=record_dir, **options)
    return decision, driver, winds


def _one_minimum_is_the_truth(r: ResidualWind, below: float, above: float) -> bool:
    """The fit's wind, or (direction not known) one of its two minima, near the true wind."""
    candidates = [r]
    if r.rival_east_mps is not None and r.rival_north_mps is not None:
        candidates.append(replace(r, east_mps=r.rival_east_mps, north_mps=r.rival_north_mps))
    return any(TRUE_SPEED - below <= c.speed_mps <= TRUE_SPEED + above
               and abs((c.from_deg - TRUE_FROM + 180.0) % 360.0 - 180.0) <= DIRECTION_TOLERANCE_DEG
               for c in candidates)


def _last_observable(decision: RecordingDecision) -> ResidualWind:
    fits = [r for source, r in decision.seen if source == RESIDUAL and r is not None]
    assert fits, f"the power residual never gave an observable wind: {decision.residual}"
    return fits[-1]


def test_the_power_residual_recovers_the_wind_the_vehicle_flies_in(tmp_path):
    decision, driver, winds = asyncio.run(_fly(record_dir=tmp_path))
    assert winds == [] and driver.state.wind is None  # no WIND_COV: the residual is all there is
    assert len(driver.state.power_window) > 100
    # before the window holds several legs it says so and the user's wind stays
    assert decision.seen[0][0] == "user"
    assert any(r is not None and not r.observable and "needs" in r.reason for _, r in decision.seen[:30])
    fit = _last_observable(decision)
    print(f"power residual, same model: {fit.describe()}; priced {residual_wind_bound(fit).describe()}")
    assert _one_minimum_is_the_truth(fit, SPEED_TOLERANCE_MPS, SPEED_TOLERANCE_MPS)
    assert residual_wind_bound(fit).speed_mps >= TRUE_SPEED  # what is priced
    assert fit.scale is not None and abs(fit.scale - 1.0) < 0.05
    # the point of no return was priced with it, and said so
    assert decision.reprices >= 1
    assert any(source == RESIDUAL for source, _ in decision.seen)
    assert driver.pnr is not None and ("(power residual, sigma" in driver.pnr.line() or "(--wind)" in driver.pnr.line())
    # the recording replayed (gcs.decision.replay, `eepp analyze`) prices the same wind the
    # same way: from its V x I and the ground velocity differenced from its positions
    from gcs.decision.replay import pnr_track
    from gcs.logs import read_flight

    track = pnr_track(read_flight(driver.recording_path), wind=USER_WIND)
    assert RESIDUAL in track.wind_source and track.wind_reprices >= 1, track.wind
    assert track.wind_source[0] == "user"  # before the window holds several legs, as in flight
    replayed = track.last_residual
    assert replayed is not None and replayed.observable
    print(f"replayed: {replayed.describe()}; priced {residual_wind_bound(replayed).describe()}")
    assert _one_minimum_is_the_truth(replayed, SPEED_TOLERANCE_MPS, SPEED_TOLERANCE_MPS)
    assert residual_wind_bound(replayed).speed_mps >= TRUE_SPEED  # what is priced
    assert replayed.scale is not None and abs(replayed.scale - fit.scale) < 0.05


def test_on_a_vehicle_unlike_the_model_the_scale_takes_the_efficiency(tmp_path):
    real = tmp_path / "f450-real.toml"
    real.write_text(replace_airframe_values(profile_text(None), REAL_VEHICLE,
                                            "unlike the planner's profile (nominal {old})"), encoding="utf-8")
    decision, driver, winds = asyncio.run(_fly(real))
    assert winds == []
    fit = _last_observable(decision)
    print(f"power residual, vehicle unlike the model: {fit.describe()}; priced {residual_wind_bound(fit).describe()}")
    assert _one_minimum_is_the_truth(fit, *SPEED_TOLERANCE_OTHER_MPS)
    assert residual_wind_bound(fit).speed_mps >= TRUE_SPEED
    assert fit.scale is not None and fit.scale > 1.05  # 0.72 / 0.66 = 1.09 more power: in k, not wind
