"""The built-in vehicle's speed trace at PX4's defaults against PX4 SITL's (issue 13).

Both fly tests/px4/cruise_mission.py's legs over MAVLink (tests/px4/mavlink_flight.py) with
the same flight parameters (PX4's defaults; the built-in vehicle gets them by `--param`), and
their LOCAL_POSITION_NED tracks are compared leg by leg: peak speed, the speed-up, the
braking before the corner. PX4 SITL flies its SIH quadrotor, whose drag is linear (SIH_KDV
newtons per m/s): at its default 1.0 on 1 kg it needs 5 m/s^2 to hold 5 m/s and, on these
legs, never settles at cruise (4.68 m/s over the leg's middle, 10 s from 2 to 4.5 m/s while
its velocity integrator catches up). So PX4 flies here with the F450's drag at cruise instead:
SIH_KDV = SIH_MASS x (rho CdA v / 2) / m from the profile's airframe (0.087), which makes the
comparison one of PX4's trajectory and controllers against ours, not of the two airframes.
"""

from __future__ import annotations

import math

import pytest

from planner.profile import load_profile
from planner.px4 import PX4_DEFAULTS
from tests.px4.conftest import SPEED
from tests.px4.cruise_mission import (
    ACCEPT_M,
    ALT_M,
    CORNERS,
    PX4_CORNER_MPS,
    LegFigures,
    leg_figures,
    rows,
    setpoint_rise_s,
)
from tests.px4.mavlink_flight import fly
from tests.px4_sitl import DEMO_HOME, Px4Sitl
from tests.vehicle import running_vehicle

pytestmark = [pytest.mark.px4, pytest.mark.timeout(420)]

SIH_MASS_KG = 1.0  # PX4's default SIH_MASS, as PX4 SITL reports it
CRUISE = PX4_DEFAULTS["MPC_XY_CRUISE"]
READ = ("MPC_XY_CRUISE", "MPC_ACC_HOR", "MPC_JERK_AUTO", "MPC_XY_ERR_MAX", "MPC_XY_VEL_D_ACC", "SIH_KDV",
        "SIH_MASS")
# Measured (docs/sitl.md, "Cruise speed at PX4's defaults"): on PX4 SITL peak 5.01-5.24 /
# 5.15-5.35 m/s (legs 1 / 2, nine runs: at 2x it is not lockstepped, its loops' timing
# varies), plateau 4.84-5.04 m/s, braking 6.5-7.9 m before the leg's end; on the built-in
# vehicle 5.17 / 5.14 m/s (5.36 / 5.54 before the cruise fix, which the 5 % bound alone
# refuses), 5.01 m/s, 7.5-7.9 m
OURS_PEAK_OVER = 1.05
PX4_PEAK_OVER = 1.08
PEAK_TOL_MPS = 0.25
PLATEAU_TOL_MPS = 0.25
BRAKE_TOL_M = 1.5
# one PX4 SITL run's corner speed differs from another's by up to 0.64 m/s (at 2x it is not
# lockstepped), so a run is compared with ours within about half that spread
CORNER_TOL_MPS = 0.35
SAMPLE_S = 0.1  # the built-in vehicle sends LOCAL_POSITION_NED at 10 Hz (PX4: 30 Hz)


def legs_s(track) -> float:
    """Seconds from leaving the take-off point to within the acceptance radius of the last
    corner (both legs and the corner between them)."""
    (x0, y0), (x2, y2) = CORNERS[0], CORNERS[-1]
    start = next(s.t_s for s in track if s.z_m > ALT_M - 1.0 and math.hypot(s.x_m - x0, s.y_m - y0) > ACCEPT_M)
    return next(s.t_s for s in track if s.t_s > start and math.hypot(s.x_m - x2, s.y_m - y2) < ACCEPT_M) - start


def sih_drag() -> float:
    """SIH_KDV that gives SIH's quadrotor the profile airframe's drag deceleration at cruise."""
    a = load_profile().airframe
    return SIH_MASS_KG * 0.5 * a.air_density_kgpm3 * a.drag_area_m2 * CRUISE / a.mass_kg


@pytest.fixture(scope="module")
def figures(px4_launcher) -> dict[str, dict[int, LegFigures]]:
    kdv = sih_drag()
    with Px4Sitl(launcher=px4_launcher, speed=SPEED, params={"SIH_KDV": round(kdv, 4)}) as px4:
        theirs = fly(px4.api_port, rows=rows(DEMO_HOME), params=READ, wall_timeout_s=300)
    assert theirs.params["SIH_KDV"] == pytest.approx(kdv, abs=1e-3)
    assert theirs.params["SIH_MASS"] == pytest.approx(SIH_MASS_KG)
    for name in ("MPC_XY_CRUISE", "MPC_ACC_HOR", "MPC_JERK_AUTO"):
        assert theirs.params[name] == pytest.approx(PX4_DEFAULTS[name])
    params = [f"{k}={v:g}" for k, v in PX4_DEFAULTS.items()]
    with running_vehicle(speed=10, param=params, home=",".join(map(str, DEMO_HOME))) as v:
        ours = fly(v.port, rows=rows(DEMO_HOME), params=READ[:5], wall_timeout_s=200)
    # the time stretch and the D term are PX4's, at PX4's values
    assert ours.params["MPC_XY_ERR_MAX"] == pytest.approx(theirs.params["MPC_XY_ERR_MAX"])
    out = {name: {leg: leg_figures(rec.track, leg, CRUISE) for leg in (1, 2)}
           for name, rec in (("px4", theirs), ("builtin", ours))}
    for leg in (1, 2):
        print(f"leg {leg}: PX4 SITL {out['px4'][leg].row()}; built-in {out['builtin'][leg].row()}")
    print(f"legs 1 + 2: PX4 SITL {legs_s(theirs.track):.2f} s; built-in {legs_s(ours.track):.2f} s")
    return out


def _both(figures, leg: int) -> tuple[LegFigures, LegFigures, str]:
    px4, ours = figures["px4"][leg], figures["builtin"][leg]
    return px4, ours, f"leg {leg}: PX4 SITL {px4.row()}; built-in {ours.row()}"


@pytest.mark.parametrize("leg", [1, 2])
def test_peak_speed_as_px4s(figures, leg):
    px4, ours, why = _both(figures, leg)
    assert ours.peak_mps < OURS_PEAK_OVER * CRUISE and px4.peak_mps < PX4_PEAK_OVER * CRUISE, why
    assert ours.peak_mps == pytest.approx(px4.peak_mps, abs=PEAK_TOL_MPS), why
    assert ours.plateau_mps == pytest.approx(px4.plateau_mps, abs=PLATEAU_TOL_MPS), why


@pytest.mark.parametrize("leg", [1, 2])
def test_speed_up_follows_the_setpoint_as_px4_does(figures, leg):
    """Neither vehicle speeds up faster than PX4's jerk-limited setpoint (0.875 s from 2 to
    4.5 m/s); PX4 SITL lags it more than ours (1.13-1.20 s against 0.9 s: its loops run on
    EKF2's estimate, its motors lag 0.05 s against the F450's 0.03 s)."""
    px4, ours, why = _both(figures, leg)
    ideal = setpoint_rise_s(CRUISE, PX4_DEFAULTS["MPC_ACC_HOR"], PX4_DEFAULTS["MPC_JERK_AUTO"])
    # one sample's time either way at each end of the rise (tests/sitl/test_cruise_speed.py
    # checks it at the full 100 Hz)
    assert px4.rise_s > ideal - 2 * SAMPLE_S and ours.rise_s > ideal - 2 * SAMPLE_S, why
    assert ours.rise_s < px4.rise_s + 2 * SAMPLE_S, why


def test_braking_before_the_corner_as_px4s(figures):
    px4, ours, why = _both(figures, 1)
    assert ours.brake_m == pytest.approx(px4.brake_m, abs=BRAKE_TOL_M), why


def test_corner_speed_as_px4s(figures):
    """Through the right-angle corner PX4's trajectory goes on from its state, each axis on
    its own; the built-in vehicle braked the old leg's velocity at once and fell to 0.39 m/s
    before it modelled that (docs/sitl.md, "The corner")."""
    px4, ours, why = _both(figures, 1)
    low, high = PX4_CORNER_MPS
    assert low <= ours.corner_mps <= high, why
    assert ours.corner_mps == pytest.approx(px4.corner_mps, abs=CORNER_TOL_MPS), why
