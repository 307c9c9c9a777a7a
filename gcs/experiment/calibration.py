"""Fit the physics power model's airframe coefficients to recorded flights.

For every battery sample of a recording, the flight state (ground speed, climb rate,
acceleration) comes from the recorded positions and the measured power is pack voltage x
current. The model's power for that state (`planner.power.PowerModel`, the same code that
predicts routes) is compared with it over a short moving window (the motors and the
telemetry lag the commanded state by a fraction of a second), and the chosen coefficients
are fitted by regularised least squares: the data term pulls them to the measurements, a
weak prior keeps the ones the data cannot tell apart (efficiency against avionics load in
steady hover) near the profile's values.

Ground speed stands in for airspeed: the ground station does not know the wind, so a fit
on windy flights folds the average wind effect into the coefficients.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from datetime import UTC, datetime
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from gcs.errors import UserError
from gcs.logs.series import FlightSeries
from planner.errors import PlanError
from planner.formats.atomic import atomic_write_with
from planner.power import G, PowerModel
from planner.profile import Airframe, VehicleProfile, load_profile

# Coefficient -> (lower bound, upper bound, prior relative sd). The prior is weak: a
# coefficient the flights determine moves freely, one they cannot see stays put.
FITTABLE = {
    "motor_esc_efficiency": (0.3, 1.0, 0.3),
    "figure_of_merit": (0.3, 0.87, 0.3),
    "drag_area_m2": (0.0, 0.5, 1.0),
    "avionics_power_w": (0.0, 60.0, 1.0),
    "induced_power_factor": (1.0, 1.6, 0.2),
    "profile_mu_factor": (0.0, 15.0, 1.0),
}
DEFAULT_FIT = ("motor_esc_efficiency", "figure_of_merit", "drag_area_m2", "avionics_power_w")
WINDOW_S = 2.0  # moving-average window over measured and modelled power
MIN_ALT_M = 1.0  # only airborne samples: on the ground the motors idle or are off


@dataclass
class FlightSamples:
    """One recording reduced to what the fit needs, at its battery sample times."""

    source: str
    t_s: np.ndarray
    power_w: np.ndarray  # measured, smoothed
    speed_mps: np.ndarray
    climb_mps: np.ndarray
    accel_h: np.ndarray  # (N, 2) horizontal acceleration, m/s^2
    accel_z: np.ndarray
    vel_h: np.ndarray  # (N, 2) horizontal velocity

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0]) if len(self.t_s) > 1 else 0.0

    def measured_energy_j(self) -> float:
        return float(np.trapezoid(self.power_w, self.t_s))


def _smooth(values: np.ndarray, t_s: np.ndarray, window_s: float) -> np.ndarray:
    """Moving average over about `window_s` (samples are close to evenly spaced)."""
    # scipy is imported when fitting only: `eepp --help` imports every command
    from scipy.ndimage import uniform_filter1d

    if len(t_s) < 3:
        return values
    dt = float(np.median(np.diff(t_s)))
    n = max(1, int(round(window_s / dt))) if dt > 0 else 1
    return uniform_filter1d(values, size=n, axis=0, mode="nearest")


def samples_from_series(series: FlightSeries, window_s: float = WINDOW_S) -> FlightSamples:
    """The fit's view of a `gcs.logs.FlightSeries`; UserError if it cannot be used."""
    b, p = series.battery, series.position
    where = series.source
    if len(b) < 10 or len(p) < 10:
        raise UserError(f"{where}: too few battery or position samples to calibrate on")
    if not b.current_measured:
        raise UserError(
            f"{where}: the vehicle did not measure current (PX4 SITL sends none): "
            "power cannot be calibrated from this recording"
        )
    power = b.pack_voltage_v * b.current_a
    ok = np.isfinite(power) & (b.t_s >= p.t_s[0]) & (b.t_s <= p.t_s[-1])
    t = b.t_s[ok]
    power = power[ok]
    if len(t) < 10:
        raise UserError(f"{where}: battery and position samples do not overlap in time")
    # Velocity and acceleration from positions, on a regular 10 Hz grid: telemetry stamps
    # are irregular (and may nearly coincide), and differentiating over a near-zero step
    # turns a centimetre of position noise into an enormous acceleration.
    order = np.argsort(p.t_s, kind="stable")
    pt = p.t_s[order]
    xyz_raw = np.column_stack([p.x_m, p.y_m, p.z_m])[order]
    grid = np.arange(pt[0], pt[-1], 0.1)
    if len(grid) < 10:
        raise UserError(f"{where}: the recorded flight is too short to calibrate on")
    xyz = np.column_stack([np.interp(grid, pt, xyz_raw[:, k]) for k in range(3)])
    xyz = _smooth(xyz, grid, 0.5)
    vel = _smooth(np.gradient(xyz, grid, axis=0), grid, 0.5)
    acc = _smooth(np.gradient(vel, grid, axis=0), grid, 1.0)
    pt = grid

    def at(a: np.ndarray) -> np.ndarray:
        return np.column_stack([np.interp(t, pt, a[:, k]) for k in range(a.shape[1])])

    v, a, z = at(vel), at(acc), np.interp(t, pt, xyz[:, 2])
    airborne = z > MIN_ALT_M
    if airborne.sum() < 10:
        raise UserError(f"{where}: the vehicle was never airborne above {MIN_ALT_M:g} m")
    power = _smooth(power, t, window_s)
    s = airborne
    return FlightSamples(
        source=where,
        t_s=t[s],
        power_w=power[s],
        speed_mps=np.hypot(v[s, 0], v[s, 1]),
        climb_mps=v[s, 2],
        accel_h=a[s, :2],
        accel_z=a[s, 2],
        vel_h=v[s, :2],
    )


def model_power_w(airframe: Airframe, s: FlightSamples, window_s: float = WINDOW_S) -> np.ndarray:
    """The physics model's electrical power along a recorded flight, smoothed like the data."""
    model = PowerModel(airframe)
    m = airframe.mass_kg
    out = np.empty(len(s.t_s))
    for k in range(len(s.t_s)):
        speed = float(s.speed_mps[k])
        drag = model.drag_n(speed)
        # Thrust vector = m (a + g) + drag along the velocity (the body's drag is overcome
        # by tilting the thrust); its magnitude is what the rotors carry.
        if speed > 1e-6:
            dx, dy = s.vel_h[k] / speed * drag
        else:
            dx = dy = 0.0
        hx = m * s.accel_h[k, 0] + dx
        hy = m * s.accel_h[k, 1] + dy
        thrust = math.sqrt(hx * hx + hy * hy + (m * (G + s.accel_z[k])) ** 2)
        out[k] = model.electrical_power_w(thrust, speed, float(s.climb_mps[k]))
    return _smooth(out, s.t_s, window_s)


@dataclass(frozen=True)
class FlightFit:
    """How well an airframe predicts one recorded flight."""

    source: str
    duration_s: float
    measured_energy_wh: float
    model_energy_wh: float
    power_rmse_w: float

    @property
    def energy_error_pct(self) -> float:
        return 100.0 * (self.model_energy_wh - self.measured_energy_wh) / self.measured_energy_wh

    def as_dict(self) -> dict:
        return {
            "recording": self.source,
            "duration_s": self.duration_s,
            "measured_energy_wh": self.measured_energy_wh,
            "model_energy_wh": self.model_energy_wh,
            "energy_error_pct": self.energy_error_pct,
            "power_rmse_w": self.power_rmse_w,
        }


def evaluate(airframe: Airframe, flights: Sequence[FlightSamples]) -> list[FlightFit]:
    out = []
    for s in flights:
        model = model_power_w(airframe, s)
        out.append(
            FlightFit(
                source=s.source,
                duration_s=s.duration_s,
                measured_energy_wh=s.measured_energy_j() / 3600.0,
                model_energy_wh=float(np.trapezoid(model, s.t_s)) / 3600.0,
                power_rmse_w=float(np.sqrt(np.mean((model - s.power_w) ** 2))),
            )
        )
    return out


@dataclass(frozen=True)
class Calibration:
    before: Airframe
    after: Airframe
    fitted: tuple[str, ...]
    fit_on: list[FlightFit]  # after the fit, on the flights it was fitted on
    fit_on_before: list[FlightFit]
    holdout_before: list[FlightFit]
    holdout_after: list[FlightFit]
    cost_w: float  # RMS of the fit's data residual

    def coefficients(self) -> dict[str, dict[str, float]]:
        return {
            name: {"before": getattr(self.before, name), "after": getattr(self.after, name)}
            for name in self.fitted
        }


def _airframe_with(base: Airframe, names: Sequence[str], values: np.ndarray) -> Airframe:
    # Any: the names are only known at run time (checked against FITTABLE by the caller)
    changes: dict[str, Any] = {n: float(v) for n, v in zip(names, values, strict=True)}
    return replace(base, **changes)


def fit(
    base: Airframe,
    flights: Sequence[FlightSamples],
    holdout: Sequence[FlightSamples] = (),
    names: Sequence[str] = DEFAULT_FIT,
) -> Calibration:
    """Fit `names` of `base` to `flights`; report before/after on them and on `holdout`."""
    from scipy.optimize import least_squares

    unknown = [n for n in names if n not in FITTABLE]
    if unknown:
        raise UserError(f"cannot fit '{unknown[0]}': choose from {', '.join(FITTABLE)}")
    if not flights:
        raise UserError("no recordings to fit on")
    names = tuple(names)
    x0 = np.array([getattr(base, n) for n in names], dtype=float)
    lo = np.array([FITTABLE[n][0] for n in names])
    hi = np.array([FITTABLE[n][1] for n in names])
    x0 = np.clip(x0, lo + 1e-9, hi - 1e-9)
    # Prior scale: relative for coefficients with a natural size, absolute floor for ones
    # that may be near zero (drag area, avionics).
    floor = {"drag_area_m2": 0.02, "avionics_power_w": 5.0, "profile_mu_factor": 2.0}
    prior_sd = np.array([max(FITTABLE[n][2] * abs(x), floor.get(n, 0.0)) for n, x in zip(names, x0, strict=True)])
    measured = np.concatenate([s.power_w for s in flights])
    noise_w = 5.0  # expected per-sample misfit after smoothing (telemetry and control noise)

    def residuals(x: np.ndarray) -> np.ndarray:
        try:
            airframe = _airframe_with(base, names, x)
            model = np.concatenate([model_power_w(airframe, s) for s in flights])
        except (ValueError, ZeroDivisionError):
            return np.full(len(measured) + len(x), 1e6)
        data = (model - measured) / noise_w / math.sqrt(len(measured))
        prior = (x - x0) / prior_sd / math.sqrt(len(x))
        # profile power must stay >= 0 (1/FM >= kappa): planner.profile rejects it otherwise
        return np.concatenate([data, prior])

    solution = least_squares(residuals, x0, bounds=(lo, hi), x_scale=prior_sd, max_nfev=200)
    after = _airframe_with(base, names, solution.x)
    if 1.0 / after.figure_of_merit < after.induced_power_factor:
        after = replace(after, figure_of_merit=1.0 / after.induced_power_factor)
    data_rms = float(np.sqrt(np.mean((np.concatenate([model_power_w(after, s) for s in flights]) - measured) ** 2)))
    return Calibration(
        before=base,
        after=after,
        fitted=names,
        fit_on=evaluate(after, flights),
        fit_on_before=evaluate(base, flights),
        holdout_before=evaluate(base, holdout),
        holdout_after=evaluate(after, holdout),
        cost_w=data_rms,
    )


def profile_text(profile_path: Path | None) -> str:
    """The TOML text of the profile being calibrated (the bundled one when None)."""
    if profile_path is None:
        return resources.files("planner.data.profiles").joinpath("f450.toml").read_text(encoding="utf-8")
    try:
        return Path(profile_path).read_text(encoding="utf-8")
    except OSError as exc:
        raise UserError(f"{profile_path}: cannot read the vehicle profile ({exc.strerror})") from exc


def replace_airframe_values(text: str, values: dict[str, float], comment: str) -> str:
    """`text` (a profile TOML) with these [airframe] values replaced, each preceded by
    `comment` (which may use {old}); comments, citations and other sections are kept."""
    section = None
    done: set[str] = set()
    out: list[str] = []
    for line in text.splitlines():
        header = re.match(r"^\s*\[([^\]]+)\]\s*$", line)
        if header:
            section = header.group(1).strip()
        key = re.match(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*=\s*([^#]*)", line)
        if section == "airframe" and key and key.group(1) in values:
            name = key.group(1)
            out.append(f"# {comment.format(old=key.group(2).strip())}")
            out.append(f"{name} = {values[name]:.6g}")
            done.add(name)
            continue
        out.append(line)
    missing = set(values) - done
    if missing:
        raise UserError(f"profile has no [airframe] key '{sorted(missing)[0]}' to replace")
    return "\n".join(out) + "\n"


def calibrated_profile_text(text: str, calibration: Calibration, recordings: Sequence[str]) -> str:
    """`text` with the fitted [airframe] values replaced, each with a comment saying so."""
    stamp = datetime.now(UTC).strftime("%Y-%m-%d")
    return replace_airframe_values(
        text,
        {n: getattr(calibration.after, n) for n in calibration.fitted},
        f"calibrated by `eepp calibrate` on {stamp} from {len(recordings)} recorded flight(s); "
        "profile value was {old}",
    )


def write_profile(path: Path, text: str) -> VehicleProfile:
    """Write a calibrated profile atomically, after checking the planner accepts it (the
    check reads the temporary file, so a profile the planner rejects never appears)."""
    loaded: list[VehicleProfile] = []

    def write_checked(tmp: Path) -> None:
        tmp.write_text(text, encoding="utf-8")
        try:
            loaded.append(load_profile(tmp))
        except PlanError as exc:  # named as the file it would have been, not the temporary one
            raise UserError(f"calibrated profile is not valid: {str(exc).replace(str(tmp), str(path))}") from exc

    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_with(path, write_checked)
    return loaded[0]


def fit_names(text: str | None) -> tuple[str, ...]:
    if not text:
        return DEFAULT_FIT
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    valid = {f.name for f in fields(Airframe)}
    for n in names:
        if n not in valid or n not in FITTABLE:
            raise UserError(f"--fit: '{n}' is not a fittable airframe coefficient ({', '.join(FITTABLE)})")
    return names
