"""Wind estimated in flight feeds the decision: the built-in vehicle, flying in a simulated
wind, sends WIND_COV as PX4 does with drag fusion (EKF2_DRAG_CTRL=1); through MavsdkLink and
the flight driver it becomes FlightState.wind, and the point of no return is priced with it
instead of the user's --wind (and says so). With EKF2_DRAG_CTRL=0 (PX4's default) no WIND_COV
comes and the user's wind stays in use."""

from __future__ import annotations

import asyncio

import pytest

from battery.pack import PackSpec
from gcs.decision.live import FlightDecision
from gcs.decision.needed import Wind
from gcs.link import events as ev
from planner.profile import load_profile
from tests.decision.flying import fly_builtin
from tests.gcs.helpers import short_mission

pytestmark = pytest.mark.slow

USER_WIND = Wind(2.0, 90.0)  # what the operator typed: 2 m/s from the east
SIMULATED = "7,270"  # what the vehicle flies in: 7 m/s from the west, with gusts


async def _fly(drag_ctrl: int):
    profile = load_profile()
    spec = PackSpec.from_profile_section(profile.pack)
    mission = short_mission([(0, 200), (250, 200)], alt_m=20.0)
    decision = FlightDecision(mission, profile, spec, wind=USER_WIND)
    winds: list[ev.WindEstimate] = []

    def on_event(e: ev.TelemetryEvent) -> None:
        if isinstance(e, ev.WindEstimate):
            winds.append(e)

    driver = await fly_builtin(mission, profile, decision=decision, on_event=on_event, wind=SIMULATED,
                               param=[f"EKF2_DRAG_CTRL={drag_ctrl}"])
    return decision, driver, winds


def test_the_vehicle_wind_estimate_replaces_the_users_in_flight():
    decision, driver, winds = asyncio.run(_fly(1))
    assert winds, "the built-in vehicle sent no WIND_COV in flight"
    late = winds[-1]
    assert driver.state.wind == late
    # the estimate follows the simulated wind (7 m/s from 270 deg, 15 % gusts, a lag of seconds)
    assert 4.5 < late.speed_mps < 9.5 and abs((late.from_deg - 270.0 + 180.0) % 360.0 - 180.0) < 30.0
    assert late.sigma_mps is not None and late.sigma_mps < 0.5
    # before take-off there is no estimate: the go / no-go priced the user's wind and said so
    assert decision.decision is not None and "given with --wind" in decision.decision.reason
    # in flight the tables were priced again with the vehicle's estimate (an upper bound)
    assert decision.reprices >= 1 and decision.wind_used.source == "vehicle"
    assert decision.planner.wind == decision.wind_used.wind
    assert decision.planner.wind.speed_mps >= late.speed_mps > USER_WIND.speed_mps
    assert decision.status is not None and "(vehicle, WIND_COV)" in decision.status.wind
    assert driver.pnr is not None and "(vehicle, WIND_COV)" in driver.pnr.line()  # what the driver shows
    assert decision.summary()["wind"]["source"] == "vehicle"


def test_without_a_wind_estimate_the_users_wind_is_kept():
    decision, driver, winds = asyncio.run(_fly(0))
    assert winds == [] and driver.state.wind is None
    assert decision.reprices == 0 and decision.wind_used.source == "user"
    assert decision.planner.wind == USER_WIND
    assert decision.status is not None and "(--wind)" in decision.status.wind
