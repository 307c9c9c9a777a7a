"""Which wind the decision prices: the vehicle's own estimate (WIND_COV) when it sends a
recent one, else the wind fitted to the power residual (`gcs.decision.wind_residual`) when
it is observable, else the user's (`--wind`), else calm; and the line that says which.

An estimate enters as an upper bound: its speed plus 3 sigma of its doubt (PX4's
`var_horiz`; the residual fit's covariance, its worst direction), from the estimated
direction; when the doubt is as large as the wind (speed <= 3 sigma, e.g. just after
take-off, when EKF2's wind states start at zero with a 1 m/s doubt), the direction means
nothing and the worst one for the path is taken.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from gcs.decision.needed import CALM, Wind
from gcs.decision.wind_residual import ResidualWind
from gcs.link.events import WindEstimate

VEHICLE_WIND_MAX_AGE_S = 10.0  # vehicle seconds; an older estimate is not "now" (PX4 sends 0.5-10 Hz)
RESIDUAL_WIND_MAX_AGE_S = 10.0  # since its last steady sample: the fit's window is two minutes
SIGMAS = 3.0
# Re-price the point-of-no-return tables only for a change the energy notices (gusts move
# the estimate every second; each re-pricing costs a few ms).
REPRICE_SPEED_MPS = 0.5
REPRICE_DIRECTION_DEG = 15.0

USER, VEHICLE, RESIDUAL, NONE = "user", "vehicle", "power residual", "none"


@dataclass(frozen=True)
class WindInUse:
    wind: Wind  # what the energy is priced with (for an estimate: the upper bound)
    source: str  # "vehicle" (WIND_COV) | "power residual" | "user" (--wind) | "none" (calm)
    estimate: WindEstimate | None = None
    age_s: float | None = None
    residual: ResidualWind | None = None  # the last power-residual fit, used or not (why not)

    def describe(self) -> str:
        if self.source == VEHICLE and self.estimate is not None:
            e = self.estimate
            doubt = "" if e.sigma_mps is None else f" +- {SIGMAS * e.sigma_mps:.1f}"
            return (f"{self.wind.describe()} (the vehicle's estimate, WIND_COV: {e.speed_mps:.1f}{doubt} m/s "
                    f"from {e.from_deg:.0f} deg, {self.age_s or 0.0:.0f} s old)")
        if self.source == RESIDUAL and self.residual is not None:
            return (f"{self.wind.describe()} (estimated from the power residual: {self.residual.describe()}, "
                    f"{self.age_s or 0.0:.0f} s old)")
        why_not = ""
        if self.residual is not None:
            why_not = (f"; the power-residual estimate is over {RESIDUAL_WIND_MAX_AGE_S:.0f} s old"
                       if self.residual.observable else f"; {self.residual.describe()}")
        if self.source == USER:
            return f"{self.wind.describe()} (given with --wind{why_not})"
        return f"no wind (none given, none estimated by the vehicle{why_not})"

    def short(self) -> str:
        """For the live line: 'wind <= 4.1 m/s from 268 deg (vehicle, WIND_COV)'."""
        if self.source == VEHICLE:
            return f"wind <= {self.wind.describe()[5:]} (vehicle, WIND_COV)"
        if self.source == RESIDUAL and self.residual is not None:
            return f"wind <= {self.wind.describe()[5:]} (power residual, sigma {self.residual.sigma_mps or 0.0:.1f} m/s)"
        if self.source == USER:
            return f"{self.wind.describe()} (--wind)"
        return "no wind (none given or estimated)"

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"source": self.source, "speed_mps": self.wind.speed_mps, "from_deg": self.wind.from_deg}
        if self.estimate is not None:
            out.update({"estimate_speed_mps": self.estimate.speed_mps, "estimate_from_deg": self.estimate.from_deg,
                        "estimate_sigma_mps": self.estimate.sigma_mps, "estimate_age_s": self.age_s})
        if self.residual is not None:
            out["power_residual"] = self.residual.as_dict()
        return out


def vehicle_wind_bound(e: WindEstimate) -> Wind:
    """The vehicle's estimate as a wind to price with: speed + 3 sigma, its direction (or the
    worst direction when the doubt is as large as the wind)."""
    sigma = e.sigma_mps or 0.0
    speed = e.speed_mps
    bound = round(speed + SIGMAS * sigma, 1)  # rounded: it is said to the operator
    if speed <= SIGMAS * sigma:
        return Wind(bound, None)
    return Wind(bound, float(round(e.from_deg)) % 360.0)


def residual_wind_bound(r: ResidualWind) -> Wind:
    """The power-residual fit as a wind to price with: as the vehicle's estimate when its
    direction is known, else the stronger of its two minima + 3 sigma from the worst direction."""
    if r.direction_known:
        return vehicle_wind_bound(r.as_wind_estimate())
    return Wind(round(r.priced_speed_mps + SIGMAS * (r.sigma_mps or 0.0), 1), None)


def _age(estimate: WindEstimate | None, now_s: float | None, max_age_s: float) -> float | None:
    """How old the estimate is (vehicle s), None when it has no time or is not recent."""
    if estimate is None or estimate.vehicle_s is None or now_s is None:
        return None
    age = now_s - estimate.vehicle_s
    return max(age, 0.0) if -1.0 <= age <= max_age_s else None


def wind_in_use(user: Wind, estimate: WindEstimate | None, now_s: float | None,
                max_age_s: float = VEHICLE_WIND_MAX_AGE_S, residual: ResidualWind | None = None) -> WindInUse:
    """The vehicle's estimate if there is one no older than `max_age_s` (vehicle time), else
    the power-residual fit when it is observable and recent, else the user's wind (calm when
    none was given); a residual fit not used is kept for the line that says why."""
    age = _age(estimate, now_s, max_age_s)
    if estimate is not None and age is not None:
        return WindInUse(vehicle_wind_bound(estimate), VEHICLE, estimate, age)
    if residual is not None and residual.observable:
        fitted = residual.as_wind_estimate()
        age = _age(fitted, now_s, RESIDUAL_WIND_MAX_AGE_S)
        if age is not None:
            return WindInUse(residual_wind_bound(residual), RESIDUAL, fitted, age, residual)
    if user.speed_mps > 0.0:
        return WindInUse(user, USER, residual=residual)
    return WindInUse(CALM, NONE, residual=residual)


def differs(a: Wind, b: Wind) -> bool:
    """Whether pricing in `b` instead of `a` is worth re-pricing the tables."""
    if abs(a.speed_mps - b.speed_mps) >= REPRICE_SPEED_MPS or (a.from_deg is None) != (b.from_deg is None):
        return True
    if a.from_deg is None or b.from_deg is None or min(a.speed_mps, b.speed_mps) == 0.0:
        return False
    turn = abs((a.from_deg - b.from_deg + 180.0) % 360.0 - 180.0)
    return turn >= REPRICE_DIRECTION_DEG
