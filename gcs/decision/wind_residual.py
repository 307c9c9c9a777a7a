"""Wind from the power residual, for vehicles that send no WIND_COV (PX4 without
EKF2_DRAG_CTRL=1, most of them): fit the wind vector to the measured electrical power
(V x I) over a sliding window of steady flight, with the planner's power model.

PX4 holds the commanded speed over the ground, so each sample's airspeed is
|ground velocity - wind| and the model says what that costs. Over the window the fit solves,
by nonlinear least squares (scipy.optimize.least_squares, Levenberg-Marquardt),

    measured_power_i = k x P_model(|v_ground_i - w|, climb_i) + e_i

for the wind w = (east, north) and a scale k of the model, so that a model that is simply
some percent off (motor efficiency, weight) is absorbed by k instead of being read as wind.
One reading, or one heading, cannot tell a wind from a model error (the power curve is a
bowl: two airspeeds give one power, and no direction); the window has to hold headings or
speeds different enough. That is judged from the fit itself: the columns of its Jacobian
(one per unknown) are too alike when the window's legs are (condition number), and the
covariance s^2 (J^T J)^-1 (s^2 the residuals' variance, inflated by their correlation time,
because gusts and the pack's sampling make neighbouring residuals alike, or the legs'
lack of fit, or a floor) gives the wind's sigma. Too few legs, too alike or too uncertain:
the result says "not observable yet" and why, and has no number to price with. A second
minimum that fits nearly as well (the mirror of the wind, near the bowl's bottom) leaves
the direction unknown: the speed is then priced from the worst direction.

What is not absorbed: a model wrong in shape rather than scale (body drag, a profile power
that grows differently with speed) is read partly as wind, and so is a current sensor's
offset; `docs/decision.md` gives the error measured on a vehicle unlike the model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gcs.link.events import WindEstimate
from planner.power import PowerModel

WINDOW_S = 120.0  # the wind of the last two minutes: long enough to hold several legs
BIN_S = 1.0  # samples are averaged per second before the fit (the cost grows with rows)
MIN_BINS = 20  # seconds of steady flight in the window
# Legs: distinct ground velocities (heading or speed). Three unknowns need three; two more
# leave the fit something to be wrong about, so that a window of few legs, which any
# wind fits exactly, is not taken for a well-determined one.
MIN_LEGS = 5
LEG_APART_MPS = 1.0
# What a model wrong in shape (not in scale, which k takes) leaves on a leg's mean power,
# assumed, not measured: a judgement, below the physics model's 2.5 % flight-to-flight
# scatter (docs/results.md), most of which is scale. The gusts alone leave about this
# (the power curve is convex: the mean power in gusts is above the power at the mean
# airspeed). Near the bottom of the power curve a light wind changes the power less than
# this, and the wind is then rightly "not observable".
MODEL_SHAPE_PCT = 1.0
MAX_SIGMA_MPS = 1.0  # worst-direction 1 sigma above which the wind is "not observable yet"
MAX_CONDITION = 200.0  # of the column-normalised Jacobian; one heading gives 1e12 and more
MAX_WIND_MPS = 25.0  # a fit beyond it is no answer: a multirotor cannot hold its track there
SCALE_BOUNDS = (0.5, 2.0)  # k outside: not a model error the fit should absorb
# Starts: the best wind of a coarse grid, the best one at least GRID_RIVAL_APART_MPS away
# from it, and the last answer. Seen on synthetic windows and in flight: a second minimum
# of the bowl can fit nearly as well (often near the mirror of the first); one that fits
# within AMBIGUOUS_CHI2 of the best, elsewhere, makes the direction "not known" (the speed
# is still priced, from the worst direction) rather than a coin toss.
GRID_STEP_MPS = 1.5
GRID_MAX_MPS = 18.0
GRID_DIRECTION_DEG = 15.0
GRID_RIVAL_APART_MPS = 3.0
SAME_START_MPS = 1.0  # a start (or a minimum found) this close to another is not tried again
# Likelihood-ratio distance (chi^2 in the fit's s^2) within which another minimum leaves
# the direction unknown. Not 9: on the built-in vehicle (our own power model, gusts of
# 15 %) the wrong one of a wind and its mirror fitted better by up to chi^2 48 (4 flights
# of one route, the mirror won 2), the gusts' share of the power being larger than s^2
# holds; on synthetic windows from the model the mirror was 750 and more worse.
AMBIGUOUS_CHI2 = 100.0
AMBIGUOUS_APART_MPS = 0.5  # and at least this far from the best (or 3 sigma)


@dataclass(frozen=True)
class PowerSamples:
    """Steady-flight samples: vehicle time, ground velocity (east, north, up) and the
    electrical power measured at that time (V x I, W)."""

    t_s: np.ndarray
    vel_enu_mps: np.ndarray  # (n, 3)
    power_w: np.ndarray

    @classmethod
    def from_rows(cls, rows: Any) -> PowerSamples:
        """From (t, east, north, up, power) rows (what `gcs.live.state.PowerWindow` keeps)."""
        a = np.asarray(list(rows), dtype=float).reshape(-1, 5)
        return cls(a[:, 0], a[:, 1:4], a[:, 4])

    def __len__(self) -> int:
        return len(self.t_s)

    def last(self, window_s: float) -> PowerSamples:
        if not len(self):
            return self
        keep = self.t_s > self.t_s[-1] - window_s
        return PowerSamples(self.t_s[keep], self.vel_enu_mps[keep], self.power_w[keep])


@dataclass(frozen=True)
class ResidualWind:
    """The wind fitted to the power residual, or why there is none yet."""

    observable: bool
    reason: str  # why not observable ("" when it is)
    samples: int
    span_s: float
    vehicle_s: float | None  # the last sample's time
    east_mps: float = 0.0  # the air's velocity (where it blows TO), as WIND_COV's
    north_mps: float = 0.0
    sigma_mps: float | None = None  # 1 sigma in the worst direction (the larger axis of the covariance)
    scale: float | None = None  # k: measured power / model power
    scale_sigma: float | None = None
    condition: float | None = None
    rms_w: float | None = None  # residual power after the fit
    # a second minimum elsewhere (the mirror, or one that fits within AMBIGUOUS_CHI2): the
    # direction is then not known, and the stronger of the two speeds is what is priced
    rival_east_mps: float | None = None
    rival_north_mps: float | None = None
    rival_chi2: float | None = None  # how much worse the best other minimum fits (None: there is none)

    @property
    def direction_known(self) -> bool:
        return self.rival_east_mps is None

    @property
    def priced_speed_mps(self) -> float:
        """The speed an upper bound starts from: the fit's, or the rival's when stronger."""
        if self.rival_east_mps is None or self.rival_north_mps is None:
            return self.speed_mps
        return max(self.speed_mps, math.hypot(self.rival_east_mps, self.rival_north_mps))

    @property
    def speed_mps(self) -> float:
        return self.as_wind_estimate().speed_mps

    @property
    def from_deg(self) -> float:
        """Where it blows from, degrees clockwise from north."""
        return self.as_wind_estimate().from_deg

    def as_wind_estimate(self, wall_s: float = 0.0) -> WindEstimate:
        """As a WIND_COV-like event, so that it is priced as the vehicle's estimate is
        (`gcs.decision.wind.vehicle_wind_bound`): PX4's `var_horiz` is the sum of the two
        axes' variances, here twice the worst direction's, so that its per-axis sigma is that."""
        var = None if self.sigma_mps is None else 2.0 * self.sigma_mps ** 2
        return WindEstimate(wall_s=wall_s, vehicle_s=self.vehicle_s, air_east_mps=self.east_mps,
                            air_north_mps=self.north_mps, air_up_mps=0.0, variance_horiz_m2s2=var,
                            alt_amsl_m=None)

    def describe(self) -> str:
        if not self.observable:
            return f"power residual not observable yet ({self.reason})"
        where = f"from {self.from_deg:.0f} deg"
        if self.rival_east_mps is not None and self.rival_north_mps is not None:
            rival = np.array([self.rival_east_mps, self.rival_north_mps])
            where = f"{where} or {_wind_text(rival)} (direction not known)"
        return (f"{self.speed_mps:.1f} +- {3.0 * (self.sigma_mps or 0.0):.1f} m/s {where}, "
                f"model x{self.scale or 1.0:.3f}, {self.samples} samples over {self.span_s:.0f} s")

    def as_dict(self) -> dict[str, Any]:
        finite = self.condition is not None and math.isfinite(self.condition)
        out: dict[str, Any] = {"observable": self.observable, "reason": self.reason, "samples": self.samples,
                               "span_s": self.span_s, "condition": self.condition if finite else None}
        if self.observable:
            out.update({"speed_mps": self.speed_mps, "from_deg": self.from_deg, "sigma_mps": self.sigma_mps,
                        "scale": self.scale, "scale_sigma": self.scale_sigma, "rms_w": self.rms_w,
                        "direction_known": self.direction_known, "priced_speed_mps": self.priced_speed_mps})
        return out


def _correlation_time(residuals: np.ndarray) -> float:
    """Integrated autocorrelation time in samples (1 for independent residuals), summed
    until the autocorrelation first falls to zero: n samples hold n / this independent ones."""
    r = residuals - residuals.mean()
    var = float(r @ r)
    if var <= 0.0:
        return 1.0
    tau = 1.0
    for lag in range(1, len(r) // 2):
        rho = float(r[:-lag] @ r[lag:]) / var
        if rho <= 0.0:
            break
        tau += 2.0 * rho
    return tau


class PowerCurve:
    """The model's electrical power against airspeed in level flight, tabulated once, with
    its first-order change with climb rate: the fit evaluates it some 60 times a second
    (the model's Newton iteration per call costs 10x the table's interpolation)."""

    STEP_MPS = 0.01
    CLIMB_STEP_MPS = 0.1

    def __init__(self, model: PowerModel, max_airspeed_mps: float = 2.0 * MAX_WIND_MPS) -> None:
        self.model = model
        self.v = np.arange(0.0, max_airspeed_mps + self.STEP_MPS, self.STEP_MPS)
        self.level = np.asarray(model.flight_power_w(self.v), float)
        self.slope = np.gradient(self.level, self.STEP_MPS)
        up = np.asarray(model.flight_power_w(self.v, climb_mps=self.CLIMB_STEP_MPS), float)
        down = np.asarray(model.flight_power_w(self.v, climb_mps=-self.CLIMB_STEP_MPS), float)
        self.per_climb = (up - down) / (2.0 * self.CLIMB_STEP_MPS)  # W per m/s of climb

    def power_and_slope(self, airspeed_mps: np.ndarray, climb_mps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Power and d power / d airspeed (the climb term's own slope is left out: second order)."""
        return self.power(airspeed_mps, climb_mps), np.interp(airspeed_mps, self.v, self.slope)

    def power(self, airspeed_mps: np.ndarray, climb_mps: np.ndarray) -> np.ndarray:
        level = np.interp(airspeed_mps, self.v, self.level)
        return np.asarray(level + climb_mps * np.interp(airspeed_mps, self.v, self.per_climb), float)


def _binned(s: PowerSamples) -> PowerSamples:
    """Means per BIN_S of time: fewer rows for the same information (the power model is
    smooth and the samples are steady flight)."""
    bins = np.floor((s.t_s - s.t_s[0]) / BIN_S).astype(int)
    _, first, counts = np.unique(bins, return_index=True, return_counts=True)
    sums = np.add.reduceat(np.column_stack([s.t_s, s.vel_enu_mps, s.power_w]), first, axis=0) / counts[:, None]
    return PowerSamples(sums[:, 0], sums[:, 1:4], sums[:, 4])


def fit_residual_wind(curve: PowerCurve, samples: PowerSamples, window_s: float = WINDOW_S,
                      previous: ResidualWind | None = None) -> ResidualWind:
    """The wind (and the model's scale) that best explain the window's measured power.
    `previous` (the last fit) is one more start."""
    s = samples.last(window_s)
    n_samples = len(s)
    span = float(s.t_s[-1] - s.t_s[0]) if n_samples else 0.0
    last_t = float(s.t_s[-1]) if n_samples else None
    b = _binned(s) if n_samples else s
    n = len(b)
    if n < MIN_BINS:
        return ResidualWind(False, f"{n} s of steady flight with a power reading, needs {MIN_BINS}",
                            n_samples, span, last_t)
    from scipy.optimize import least_squares  # scipy only once there is something to fit

    ground = b.vel_enu_mps[:, :2]
    legs = _legs(ground)
    n_legs = int(legs.max()) + 1
    if n_legs < MIN_LEGS:
        return ResidualWind(False, f"{n_legs} distinct legs (ground velocities {LEG_APART_MPS:g} m/s apart) "
                            f"in {span:.0f} s, needs {MIN_LEGS}", n_samples, span, last_t)
    climb = b.vel_enu_mps[:, 2]
    measured = b.power_w
    memo: dict[bytes, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}

    def model_at(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Model power at x's airspeeds, its slope with airspeed and the air-relative
        velocity (shared by the residuals and their Jacobian at one x)."""
        key = x.tobytes()
        if key not in memo:
            rel = ground - x[:2]
            air = np.hypot(rel[:, 0], rel[:, 1])
            power, slope = curve.power_and_slope(air, climb)
            memo.clear()
            memo[key] = (power, slope, rel, np.maximum(air, 1e-6))
        return memo[key]

    def residuals(x: np.ndarray) -> np.ndarray:
        return np.asarray(x[2] * model_at(x)[0] - measured, float)

    def jacobian(x: np.ndarray) -> np.ndarray:
        power, slope, rel, air = model_at(x)
        d_air = -(x[2] * slope / air)[:, None] * rel  # d airspeed / d wind = -(v - w) / |v - w|
        return np.column_stack([d_air, power])

    starts = _grid_starts(curve, ground, measured, legs)
    if previous is not None and previous.scale is not None:
        starts.append((previous.east_mps, previous.north_mps, previous.scale))
    minima = []
    for i, start in enumerate(starts):
        if any(math.hypot(start[0] - o[0], start[1] - o[1]) < SAME_START_MPS for o in starts[:i]):
            continue  # the same basin as an earlier start (the last answer is often the grid's)
        # Levenberg-Marquardt (MINPACK): unbounded, checked against the limits after
        r = least_squares(residuals, np.array(start), jac=jacobian, method="lm", x_scale=[1.0, 1.0, 0.05])
        if math.hypot(r.x[0], r.x[1]) <= MAX_WIND_MPS and SCALE_BOUNDS[0] <= r.x[2] <= SCALE_BOUNDS[1]:
            minima.append(r)
    if not minima:
        return ResidualWind(False, f"no fit within {MAX_WIND_MPS:.0f} m/s and a model scale "
                            f"{SCALE_BOUNDS[0]}-{SCALE_BOUNDS[1]}", n_samples, span, last_t)
    best = min(minima, key=lambda r: r.cost)
    x, res = best.x, np.asarray(best.fun, float)
    jac = jacobian(x)
    # a zero column (one heading, no cross-track wind) is as unobservable as it gets
    singular = np.linalg.svd(jac / np.maximum(np.linalg.norm(jac, axis=0), 1e-12), compute_uv=False)
    condition = float(singular[0] / singular[-1]) if singular[-1] > 0.0 else math.inf
    # covariance s^2 tau (J^T J)^-1, from the SVD of J (stable where J^T J is near singular)
    _, sv, vt = np.linalg.svd(jac, full_matrices=False)
    inv = (vt.T / np.maximum(sv, 1e-12) ** 2) @ vt
    # The residuals' variance, the larger of two estimates: within the window's legs
    # (gusts, sensor noise; inflated by their correlation time) and between the legs' means
    # (what a model wrong in shape leaves, and all that a window of few legs can tell).
    counts = np.bincount(legs)
    leg_mean = np.bincount(legs, weights=res) / counts
    between = float(counts @ leg_mean ** 2) / max(n_legs - 3, 1)
    # And at least MODEL_SHAPE_PCT of the power per leg, which the data cannot show: a
    # per-leg error of sigma e weighs as e^2 x (bins per leg) on one bin's residual.
    floor = (MODEL_SHAPE_PCT / 100.0 * float(np.mean(measured))) ** 2 * n / n_legs
    s2 = max(2.0 * best.cost / max(n - 3, 1) * _correlation_time(res), between, floor, 1e-12)
    cov = s2 * inv
    sigma = float(math.sqrt(max(np.linalg.eigvalsh(cov[:2, :2])[-1], 0.0)))
    fitted = dict(east_mps=float(x[0]), north_mps=float(x[1]), sigma_mps=sigma, scale=float(x[2]),
                  scale_sigma=float(math.sqrt(max(cov[2, 2], 0.0))), condition=condition,
                  rms_w=float(np.sqrt(np.mean(res ** 2))))

    def not_yet(reason: str) -> ResidualWind:
        return ResidualWind(False, reason, n_samples, span, last_t, **fitted)

    if condition > MAX_CONDITION:
        return not_yet(f"headings and speeds too alike: condition {condition:.3g} > {MAX_CONDITION:.0f}, "
                       f"headings within {_heading_spread_deg(ground):.0f} deg")
    if sigma > MAX_SIGMA_MPS:
        return not_yet(f"sigma {sigma:.1f} m/s > {MAX_SIGMA_MPS:.1f}")
    # The mirror of the best wind, tried always: near the bottom of the power curve a
    # headwind and the opposite tailwind cost alike, and a model error of a few W (gusts:
    # the power is convex in the airspeed) decides which fits better. Seen on the built-in
    # vehicle: the mirror won in 2 of 4 flights of one route, by as much as the truth won
    # in the others; so where it is a minimum of its own, at any cost, the direction is
    # not known.
    if not any(math.hypot(r.x[0] + x[0], r.x[1] + x[1]) < SAME_START_MPS for r in minima):
        minima.append(least_squares(residuals, np.array([-x[0], -x[1], x[2]]), jac=jacobian, method="lm",
                                    x_scale=[1.0, 1.0, 0.05]))
    apart = max(AMBIGUOUS_APART_MPS, 3.0 * sigma)
    rivals = [(2.0 * (r.cost - best.cost) / s2, r.x) for r in minima]
    rivals = [(chi2, r) for chi2, r in rivals if math.hypot(r[0] - x[0], r[1] - x[1]) > apart
              and math.hypot(r[0], r[1]) <= MAX_WIND_MPS and SCALE_BOUNDS[0] <= r[2] <= SCALE_BOUNDS[1]]
    if rivals:
        chi2, rival = min(rivals, key=lambda cr: cr[0])
        fitted["rival_chi2"] = float(chi2)
        if chi2 < AMBIGUOUS_CHI2:
            fitted.update(rival_east_mps=float(rival[0]), rival_north_mps=float(rival[1]))
    return ResidualWind(True, "", n_samples, span, last_t, **fitted)


def _grid_starts(curve: PowerCurve, ground: np.ndarray, measured: np.ndarray,
                 legs: np.ndarray) -> list[tuple[float, float, float]]:
    """Where to start the fit: the best wind of a coarse grid (k solved for in closed form at
    each, one numpy call for the whole grid, on the legs' means), and the best one well away
    from it, where a second minimum of the bowl would be."""
    counts = np.bincount(legs).astype(float)
    ground = np.column_stack([np.bincount(legs, weights=ground[:, i]) for i in (0, 1)]) / counts[:, None]
    measured = np.bincount(legs, weights=measured) / counts
    speeds = np.arange(GRID_STEP_MPS, GRID_MAX_MPS + 1e-9, GRID_STEP_MPS)
    to = np.radians(np.arange(0.0, 360.0, GRID_DIRECTION_DEG))
    winds = np.vstack([[0.0, 0.0], (speeds[:, None, None] * np.stack([np.sin(to), np.cos(to)], -1)[None]).reshape(-1, 2)])
    rel = ground[None, :, :] - winds[:, None, :]
    power = np.interp(np.hypot(rel[..., 0], rel[..., 1]), curve.v, curve.level)  # level flight: only a start
    k = np.clip((power @ (counts * measured)) / ((power * power) @ counts), *SCALE_BOUNDS)
    cost = ((k[:, None] * power - measured) ** 2) @ counts
    best = int(np.argmin(cost))
    away = np.hypot(*(winds - winds[best]).T) > GRID_RIVAL_APART_MPS
    starts = [(float(winds[best, 0]), float(winds[best, 1]), float(k[best]))]
    if np.any(away):
        rival = int(np.flatnonzero(away)[np.argmin(cost[away])])
        starts.append((float(winds[rival, 0]), float(winds[rival, 1]), float(k[rival])))
    return starts


def _wind_text(x: np.ndarray) -> str:
    """'4.9 m/s from 148 deg' for a fitted (east, north[, k]) of the air's velocity."""
    w = ResidualWind(True, "", 0, 0.0, None, float(x[0]), float(x[1]))
    return f"{w.speed_mps:.1f} m/s from {w.from_deg:.0f} deg"


def _legs(ground_en: np.ndarray) -> np.ndarray:
    """Each bin's leg: the first bin not yet on a leg starts one, which takes every other
    such bin within LEG_APART_MPS of its ground velocity (one pass per leg)."""
    out = np.full(len(ground_en), -1)
    leg = 0
    while (free := np.flatnonzero(out < 0)).size:
        near = np.hypot(*(ground_en[free] - ground_en[free[0]]).T) < LEG_APART_MPS
        out[free[near]] = leg
        leg += 1
    return out


def _heading_spread_deg(ground_en: np.ndarray) -> float:
    """The smallest arc holding every moving sample's track direction."""
    moving = np.hypot(ground_en[:, 0], ground_en[:, 1]) > 0.5
    if not np.any(moving):
        return 0.0
    h = np.sort(np.degrees(np.arctan2(ground_en[moving, 0], ground_en[moving, 1])) % 360.0)
    gaps = np.diff(np.concatenate([h, h[:1] + 360.0]))
    return float(360.0 - gaps.max())
