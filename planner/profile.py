"""The vehicle profile: one TOML file that every package reads its own section of.

`[airframe]` and `[flight]` are parsed here (strictly: an unknown or missing key is a
PlanError naming it); `[pack]` and `[dynamics]` are handed over as plain dicts to the
battery package and the simulated vehicle, which parse them.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import MISSING, dataclass, fields
from importlib import resources
from pathlib import Path
from typing import Any

from planner.errors import PlanError

DEFAULT_PROFILE = "f450.toml"
CORNER_RULES = ("fillet", "stop")
TRAJECTORIES = ("paper", "px4")


@dataclass(frozen=True)
class Airframe:
    """What the power model needs to know about the vehicle (SI units)."""

    mass_kg: float
    n_rotors: int
    rotor_radius_m: float
    arm_length_m: float
    air_density_kgpm3: float
    figure_of_merit: float
    induced_power_factor: float
    profile_mu_factor: float
    tip_speed_mps: float
    drag_area_m2: float
    motor_esc_efficiency: float
    avionics_power_w: float

    @property
    def disk_area_m2(self) -> float:
        """One rotor's disk area (the paper's zeta)."""
        return math.pi * self.rotor_radius_m**2


@dataclass(frozen=True)
class FlightLimits:
    """How the vehicle is flown along a route."""

    v_min_mps: float
    v_max_mps: float
    a_max_mps2: float
    cruise_alt_m: float
    safety_radius_m: float
    acceptance_radius_m: float
    corner_speed_rule: str
    yaw_rate_dps: float
    climb_rate_mps: float
    descent_fast_mps: float
    slow_descent_alt_m: float
    descent_rate_mps: float
    # Optional keys (a profile without them flies the paper's way). "paper": constant a_max
    # ramps, the vertex passed at its corner speed. "px4": PX4's mission flight (planner.px4
    # and planner.speed: jerk-limited ramps, PX4's braking law, the waypoint switched at the
    # acceptance radius, corner speed from corner_accel_mps2).
    trajectory: str = "paper"
    jerk_mps3: float = 0.0  # MPC_JERK_AUTO (0: not jerk-limited)
    corner_accel_mps2: float = 0.0  # MPC_XY_TRAJ_P * MPC_ACC_HOR (0: a_max_mps2)
    climb_fast_mps: float = 0.0  # MPC_Z_V_AUTO_UP above climb_slow_alt_m (0: climb_rate_mps all the way)
    climb_slow_alt_m: float = 0.0  # MPC_LAND_ALT1: below it PX4 climbs at MPC_TKO_SPEED
    descent_blend_alt_m: float = 0.0  # MPC_LAND_ALT1: speed blends from fast to slow down to slow_descent_alt_m
    climb_accel_mps2: float = 0.0  # MPC_ACC_UP_MAX (px4: the climb's approach to its altitude)
    alt_accept_m: float = 0.0  # NAV_MC_ALT_RAD: the take-off is done this close to its altitude
    takeoff_delay_s: float = 0.0  # arming to climbing at full speed (spool-up and take-off ramp)
    landed_delay_s: float = 0.0  # touchdown to disarmed (land detector and COM_DISARM_LAND)

    @property
    def corner_accel(self) -> float:
        return self.corner_accel_mps2 if self.corner_accel_mps2 > 0 else self.a_max_mps2

    def climb_legs(self, from_alt_m: float, to_alt_m: float) -> list[tuple[float, float]]:
        """(duration_s, vertical speed m/s) of climbing between two heights above home."""
        lo, hi = max(from_alt_m, 0.0), max(to_alt_m, 0.0)
        if hi <= lo:
            return []
        if self.climb_fast_mps <= 0:
            return [((hi - lo) / self.climb_rate_mps, self.climb_rate_mps)]
        # PX4 (FlightTaskAuto::_updateTrajConstraints): MPC_TKO_SPEED below MPC_LAND_ALT1, then
        # MPC_Z_V_AUTO_UP.
        split = min(max(self.climb_slow_alt_m, lo), hi)
        legs = [((split - lo) / self.climb_rate_mps, self.climb_rate_mps)]
        fast, rise = self.climb_fast_mps, hi - split
        a, j = self.climb_accel_mps2, self.jerk_mps3
        if self.trajectory == "px4" and a > 0 and j > 0 and rise > 0:
            # PX4 (PositionSmoothing::_getMaxZSpeed): the climb slows along the braking law
            # v^2 + b v = 2 a d (b = 4 a^2 / j, computeMaxSpeedFromDistance) until it is within
            # NAV_MC_ALT_RAD; time = integral of dd / v from there to where v = the climb speed.
            b = 4.0 * a * a / j
            d_top = min((fast * fast + b * fast) / (2.0 * a), rise)
            v_top = 0.5 * (-b + math.sqrt(b * b + 8.0 * a * d_top))
            d_end = min(self.alt_accept_m, d_top)
            v_end = max(0.5 * (-b + math.sqrt(b * b + 8.0 * a * d_end)), 1e-3)
            t_app = (v_top - v_end) / a + b / (2.0 * a) * math.log(v_top / v_end)
            legs.append(((rise - d_top) / fast, fast))
            if t_app > 0:
                legs.append((t_app, (d_top - d_end) / t_app))
        else:
            legs.append((rise / fast, fast))
        return [(t, v) for t, v in legs if t > 0]

    def descent_legs(self, alt_m: float) -> list[tuple[float, float]]:
        """(duration_s, vertical speed m/s, negative) of landing from `alt_m`, as PX4 does:
        descent_fast_mps down to slow_descent_alt_m, then descent_rate_mps."""
        alt = max(alt_m, 0.0)
        slow = min(alt, self.slow_descent_alt_m)
        blend = min(alt, max(self.descent_blend_alt_m, slow))
        vf, vs = self.descent_fast_mps, self.descent_rate_mps
        legs = [((alt - blend) / vf, -vf)]
        if blend > slow:
            # PX4 (FlightTaskAuto::_prepareLandSetpoints): the speed blends linearly with height
            # from MPC_LAND_SPEED at MPC_LAND_ALT2 to the fast speed at MPC_LAND_ALT1; flown as
            # one leg of the exact duration at its mean speed.
            top = vs + (vf - vs) * (blend - slow) / (self.descent_blend_alt_m - slow)
            height = blend - slow
            duration = height / (top - vs) * math.log(top / vs) if top > vs else height / vs
            legs.append((duration, -height / duration))
        legs.append((slow / vs, -vs))
        return [(t, v) for t, v in legs if t > 0]


@dataclass(frozen=True)
class VehicleProfile:
    airframe: Airframe
    flight: FlightLimits
    pack: dict[str, Any]
    dynamics: dict[str, Any]
    source: str

    def with_flight(self, **changes: Any) -> VehicleProfile:
        """A copy with some flight limits changed (e.g. another safety radius)."""
        values = {f.name: getattr(self.flight, f.name) for f in fields(FlightLimits)}
        values.update(changes)
        flight = _build(FlightLimits, values, f"{self.source} [flight]")
        return VehicleProfile(self.airframe, flight, self.pack, self.dynamics, self.source)


def load_profile(path: str | Path | None = None) -> VehicleProfile:
    """Read a vehicle profile; None gives the bundled F450 + 4S 3300 mAh profile."""
    if path is None:
        ref = resources.files("planner.data.profiles").joinpath(DEFAULT_PROFILE)
        text, source = ref.read_text(encoding="utf-8"), f"profile {DEFAULT_PROFILE}"
    else:
        source = str(path)
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as exc:
            raise PlanError(f"{source}: cannot read the vehicle profile ({exc.strerror})") from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise PlanError(f"{source}: not valid TOML ({exc})") from exc
    for section in ("airframe", "flight", "pack", "dynamics"):
        if not isinstance(data.get(section), dict):
            raise PlanError(f"{source}: missing section [{section}]")
    extra = sorted(set(data) - {"airframe", "flight", "pack", "dynamics"})
    if extra:
        raise PlanError(f"{source}: unknown section [{extra[0]}]")
    airframe = _build(Airframe, data["airframe"], f"{source} [airframe]")
    flight = _build(FlightLimits, data["flight"], f"{source} [flight]")
    return VehicleProfile(airframe, flight, dict(data["pack"]), dict(data["dynamics"]), source)


def _build(cls: type, values: dict[str, Any], where: str) -> Any:
    names = {f.name: f.type for f in fields(cls)}
    for key in values:
        if key not in names:
            raise PlanError(f"{where}: unknown key '{key}'")
    optional = {f.name for f in fields(cls) if f.default is not MISSING}
    missing = [n for n in names if n not in values and n not in optional]
    if missing:
        raise PlanError(f"{where}: missing key '{missing[0]}'")
    parsed: dict[str, Any] = {}
    for name, kind in names.items():
        if name not in values:
            continue
        value = values[name]
        if kind == "str":
            if not isinstance(value, str):
                raise PlanError(f"{where}: '{name}' must be a string")
            parsed[name] = value
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise PlanError(f"{where}: '{name}' must be a number, not {value!r}")
        if not math.isfinite(value):
            raise PlanError(f"{where}: '{name}' must be finite")
        if kind == "int":
            if value != int(value):
                raise PlanError(f"{where}: '{name}' must be a whole number")
            value = int(value)
        parsed[name] = value if kind == "int" else float(value)
    obj = cls(**parsed)
    _check(obj, where)
    return obj


def _check(obj: Any, where: str) -> None:
    def need(ok: bool, what: str) -> None:
        if not ok:
            raise PlanError(f"{where}: {what}")

    if isinstance(obj, Airframe):
        need(obj.mass_kg > 0, "'mass_kg' must be positive")
        need(obj.n_rotors >= 1, "'n_rotors' must be at least 1")
        need(obj.rotor_radius_m > 0, "'rotor_radius_m' must be positive")
        need(0 < obj.figure_of_merit <= 1, "'figure_of_merit' must be in (0, 1]")
        need(0 < obj.motor_esc_efficiency <= 1, "'motor_esc_efficiency' must be in (0, 1]")
        need(obj.induced_power_factor >= 1, "'induced_power_factor' must be >= 1")
        need(
            1 / obj.figure_of_merit >= obj.induced_power_factor,
            "1/'figure_of_merit' must be >= 'induced_power_factor' (profile power >= 0)",
        )
        need(obj.air_density_kgpm3 > 0, "'air_density_kgpm3' must be positive")
        need(obj.tip_speed_mps > 0, "'tip_speed_mps' must be positive")
        need(obj.drag_area_m2 >= 0, "'drag_area_m2' must be >= 0")
        need(obj.avionics_power_w >= 0, "'avionics_power_w' must be >= 0")
    else:
        need(obj.v_min_mps >= 0, "'v_min_mps' must be >= 0")
        need(obj.v_max_mps > obj.v_min_mps, "'v_max_mps' must be above 'v_min_mps'")
        need(obj.a_max_mps2 > 0, "'a_max_mps2' must be positive")
        need(obj.cruise_alt_m > 0, "'cruise_alt_m' must be positive")
        need(obj.safety_radius_m >= 0, "'safety_radius_m' must be >= 0")
        need(obj.acceptance_radius_m > 0, "'acceptance_radius_m' must be positive")
        need(
            obj.corner_speed_rule in CORNER_RULES,
            f"'corner_speed_rule' must be one of {', '.join(CORNER_RULES)}",
        )
        need(obj.yaw_rate_dps > 0, "'yaw_rate_dps' must be positive")
        need(obj.climb_rate_mps > 0, "'climb_rate_mps' must be positive")
        need(obj.descent_rate_mps > 0, "'descent_rate_mps' must be positive")
        need(obj.descent_fast_mps > 0, "'descent_fast_mps' must be positive")
        need(obj.slow_descent_alt_m >= 0, "'slow_descent_alt_m' must be >= 0")
        need(obj.trajectory in TRAJECTORIES, f"'trajectory' must be one of {', '.join(TRAJECTORIES)}")
        for name in ("jerk_mps3", "corner_accel_mps2", "climb_fast_mps", "climb_slow_alt_m",
                     "descent_blend_alt_m", "climb_accel_mps2", "alt_accept_m", "takeoff_delay_s",
                     "landed_delay_s"):
            need(getattr(obj, name) >= 0, f"'{name}' must be >= 0")
