"""Wind from the power residual (gcs.decision.wind_residual), on synthetic windows drawn
from the planner's power model: a known wind over several headings is recovered, one
heading is "not observable", a model 10 % off is taken by the scale k and not read as
wind; and the precedence of the winds (vehicle's WIND_COV > power residual > --wind).

Synthetic samples come from the same model the fit uses, so these check the fit and its
observability logic, not the model: tests/decision/test_wind_residual_flight.py flies."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from gcs.decision.needed import CALM, Wind
from gcs.decision.wind import RESIDUAL, USER, VEHICLE, wind_in_use
from gcs.decision.wind_residual import MIN_LEGS, PowerCurve, PowerSamples, fit_residual_wind
from gcs.link import events as ev
from gcs.live.state import FlightState
from planner.power import PowerModel
from planner.profile import load_profile

MODEL = PowerModel(load_profile().airframe)
CURVE = PowerCurve(MODEL)


def air_velocity(speed_mps: float, from_deg: float) -> tuple[float, float]:
    a = math.radians(from_deg)
    return -speed_mps * math.sin(a), -speed_mps * math.cos(a)


def window(legs: list[tuple[float, float]], air: tuple[float, float], scale: float = 1.0, seed: int = 0,
           leg_s: float = 20.0, noise_w: float = 2.0, gust_mps: float = 0.5) -> PowerSamples:
    """5 Hz samples of legs (heading deg, groundspeed m/s) flown in `air` (east, north), the
    power `scale` x the model's at the airspeed, with sensor noise and gusts (per axis)."""
    rng = np.random.default_rng(seed)
    rows = []
    t = 0.0
    for heading, speed in legs:
        ve, vn = speed * math.sin(math.radians(heading)), speed * math.cos(math.radians(heading))
        for _ in range(int(leg_s * 5)):
            gust = rng.normal(0.0, gust_mps, 2)
            airspeed = math.hypot(ve - air[0] - gust[0], vn - air[1] - gust[1])
            rows.append((t, ve, vn, 0.0, scale * MODEL.flight_power_w(airspeed) + rng.normal(0.0, noise_w)))
            t += 0.2
    return PowerSamples.from_rows(rows)


SIX_LEGS = [(0, 8), (90, 8), (180, 8), (270, 8), (45, 5), (225, 5)]  # a survey-like pattern, two speeds


@pytest.mark.parametrize("speed, from_deg", [(7.0, 270.0), (4.0, 30.0), (10.0, 135.0)])
def test_a_known_wind_over_several_headings_is_recovered(speed, from_deg):
    air = air_velocity(speed, from_deg)
    r = fit_residual_wind(CURVE, window(SIX_LEGS, air, seed=int(speed)))
    assert r.observable, r.reason
    error = math.hypot(r.east_mps - air[0], r.north_mps - air[1])
    assert r.sigma_mps is not None and error <= max(3.0 * r.sigma_mps, 0.3), (error, r.sigma_mps)
    assert error < 0.6
    assert r.scale == pytest.approx(1.0, abs=0.03)
    assert r.condition is not None and r.condition < 200
    assert "m/s from" in r.describe()


def test_one_heading_is_not_observable():
    air = air_velocity(6.0, 270.0)
    one_leg = fit_residual_wind(CURVE, window([(0, 8)], air, leg_s=60.0))
    assert not one_leg.observable and f"needs {MIN_LEGS}" in one_leg.reason
    # one heading at five speeds: five legs, but the cross-track wind and the scale are still
    # not separable: the fit's own condition / covariance says so
    speeds = fit_residual_wind(CURVE, window([(0, s) for s in (4, 6, 8, 10, 12)], air))
    assert not speeds.observable
    assert "too alike" in speeds.reason or "sigma" in speeds.reason or "two winds" in speeds.reason
    assert "not observable yet" in speeds.describe()
    json.dumps(speeds.as_dict(), allow_nan=False)  # what `--json` prints: no Infinity for a singular fit


def test_too_few_samples_is_not_observable():
    r = fit_residual_wind(CURVE, window(SIX_LEGS, (0.0, 0.0), leg_s=2.0))
    assert not r.observable and "steady flight" in r.reason


def test_a_model_ten_percent_off_is_taken_by_the_scale_not_read_as_wind():
    calm = fit_residual_wind(CURVE, window(SIX_LEGS, (0.0, 0.0), scale=1.10, seed=3, gust_mps=0.0))
    assert calm.observable, calm.reason
    assert calm.speed_mps < 0.5 and calm.scale == pytest.approx(1.10, abs=0.02)
    air = air_velocity(6.0, 200.0)
    windy = fit_residual_wind(CURVE, window(SIX_LEGS, air, scale=1.10, seed=4))
    assert windy.observable, windy.reason
    assert math.hypot(windy.east_mps - air[0], windy.north_mps - air[1]) < 0.6
    assert windy.scale == pytest.approx(1.10, abs=0.03)


def _wind_cov(t: float, speed: float, from_deg: float) -> ev.WindEstimate:
    east, north = air_velocity(speed, from_deg)
    return ev.WindEstimate(wall_s=t, vehicle_s=t, air_east_mps=east, air_north_mps=north, air_up_mps=0.0,
                           variance_horiz_m2s2=0.1, alt_amsl_m=None)


def test_precedence_vehicle_then_residual_then_user():
    air = air_velocity(7.0, 270.0)
    fitted = fit_residual_wind(CURVE, window(SIX_LEGS, air, seed=7))
    assert fitted.observable and fitted.vehicle_s is not None and fitted.sigma_mps is not None
    now = fitted.vehicle_s + 1.0
    user = Wind(2.0, 90.0)
    vehicle = wind_in_use(user, _wind_cov(now, 5.0, 250.0), now, residual=fitted)
    assert vehicle.source == VEHICLE
    used = wind_in_use(user, None, now, residual=fitted)
    assert used.source == RESIDUAL
    # priced as the vehicle's estimate is: its speed + 3 sigma (worst direction), from its direction
    assert used.wind.speed_mps == pytest.approx(fitted.speed_mps + 3.0 * fitted.sigma_mps, abs=0.06)
    assert used.wind.from_deg == pytest.approx(round(fitted.from_deg) % 360.0)
    assert "(power residual, sigma" in used.short() and "estimated from the power residual" in used.describe()
    assert used.as_dict()["source"] == "power residual" and used.as_dict()["power_residual"]["observable"]
    stale = wind_in_use(user, None, now + 60.0, residual=fitted)
    assert stale.source == USER and "over 10 s old" in stale.describe()
    one_leg = fit_residual_wind(CURVE, window([(0, 8)], air, leg_s=60.0))
    kept = wind_in_use(user, None, now, residual=one_leg)
    assert kept.source == USER and kept.wind == user and "not observable yet" in kept.describe()
    assert wind_in_use(CALM, None, now, residual=one_leg).source == "none"


def test_a_direction_not_known_is_priced_from_the_worst_one():
    from gcs.decision.wind_residual import ResidualWind

    r = ResidualWind(True, "", 300, 120.0, 100.0, east_mps=-6.0, north_mps=0.5, sigma_mps=0.4, scale=1.02,
                     rival_east_mps=7.5, rival_north_mps=-1.0, rival_chi2=30.0)
    assert not r.direction_known and r.priced_speed_mps == pytest.approx(math.hypot(7.5, 1.0))
    used = wind_in_use(CALM, None, 101.0, residual=r)
    assert used.source == RESIDUAL and used.wind == Wind(round(math.hypot(7.5, 1.0) + 1.2, 1), None)
    assert "from the worst direction (power residual" in used.short() and "direction not known" in used.describe()


def _position(t: float, ve: float, vn: float, vu: float = 0.0) -> ev.Position:
    return ev.Position(wall_s=t, vehicle_s=t, lat_deg=47.4, lon_deg=8.5, alt_amsl_m=500.0, alt_rel_m=20.0,
                       vel_east_mps=ve, vel_north_mps=vn, vel_up_mps=vu, heading_deg=None)


def _battery(t: float, volts: float, amps: float) -> ev.Battery:
    return ev.Battery(wall_s=t, vehicle_s=t, battery_id=0, pack_voltage_v=volts, cell_voltages_v=None,
                      current_a=amps, consumed_ah=None, consumed_j=None, remaining_pct=None,
                      temperature_c=None, source="test")


def test_the_flight_state_keeps_steady_flight_in_the_air_only():
    s = FlightState()
    t = 0.0

    def fly(seconds: float, velocity, climb: float = 0.0) -> None:
        nonlocal t
        for _ in range(int(seconds * 5)):
            t += 0.2
            s.fold(_position(t - 0.05, *velocity(t), climb))
            s.fold(_battery(t, 15.0, 10.0))

    fly(5.0, lambda _t: (0.0, 0.0))  # on the ground
    assert len(s.power_window) == 0
    s.fold(ev.LandedState(wall_s=t, vehicle_s=t, state="in_air"))
    fly(10.0, lambda _t: (8.0, 0.0))  # steady cruise east
    steady = len(s.power_window)
    assert 40 <= steady <= 50
    fly(10.0, lambda _t: (0.0, 0.0), climb=2.0)  # climbing: not level
    fly(10.0, lambda t_: (8.0 * math.cos(t_), 8.0 * math.sin(t_)))  # a tight turn: 8 m/s^2
    start = t
    fly(10.0, lambda t_: (8.0 + (t_ - start), 0.0))  # accelerating at 1 m/s^2
    assert len(s.power_window) == steady
    rows = PowerSamples.from_rows(s.power_window.rows)
    assert np.allclose(rows.power_w, 150.0) and np.allclose(rows.vel_enu_mps[:, 0], 8.0)


def test_on_random_windows_the_stated_sigma_holds_and_few_legs_say_not_observable():
    """120 seeded random windows (3-7 headings at one speed of 4-12 m/s, wind 0-12 m/s from
    anywhere with gusts of 15 % of it, model scale 0.9-1.1). A wind with its direction is
    within 3 of its sigmas (seen: 60 of 60); one whose direction is not known (a second
    minimum fits nearly as well) has its priced speed + 3 sigma above the true speed
    (seen: 27 of 28); the rest say why not (too few legs, sigma)."""
    rng = np.random.default_rng(7)
    known = known_within = unknown = unknown_covered = 0
    reasons = set()
    for trial in range(120):
        n_legs = int(rng.integers(3, 8))
        headings = rng.uniform(0.0, 360.0, n_legs)
        speed = float(rng.uniform(4.0, 12.0))
        wind = float(rng.uniform(0.0, 12.0))
        air = air_velocity(wind, float(rng.uniform(0.0, 360.0)))
        r = fit_residual_wind(CURVE, window([(h, speed) for h in headings], air, scale=float(rng.uniform(0.9, 1.1)),
                                            seed=trial, leg_s=100.0 / n_legs, noise_w=3.0, gust_mps=0.15 * wind))
        if not r.observable:
            reasons.add(r.reason.split(" ")[1])
            continue
        assert r.sigma_mps is not None
        if r.direction_known:
            known += 1
            known_within += math.hypot(r.east_mps - air[0], r.north_mps - air[1]) <= 3.0 * r.sigma_mps
        else:
            unknown += 1
            unknown_covered += r.priced_speed_mps + 3.0 * r.sigma_mps >= wind
    assert known >= 40 and known_within >= 0.95 * known, (known, known_within)
    assert unknown_covered >= 0.9 * unknown, (unknown, unknown_covered)
    assert len(reasons) >= 2, reasons  # not one blanket refusal
