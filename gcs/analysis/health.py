"""Pack health of one flight: capacity and internal resistance from the EKF's augmented states.

With a measured current, `battery.estimator.PackEstimator` runs `battery.ekf.CellEkf` with a
capacity state (kappa: capacity = Q / (1 + kappa)) and a resistance state (theta: every
resistance x (1 + theta)) per cell. What they hold after the whole flight, with their
variance, is what this flight says about the pack. Without a current sensor neither is
observable (the voltage-only filter estimates the current instead), so both stay unknown.

`gcs.analysis.estimate.run_estimator` reads them from its forward pass's estimator after the
last sample (`SocTrack.health`): the logbook stores them per flight.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from battery.ekf import CellEkf
from battery.estimator import CURRENT_MEASURED, PackEstimator
from battery.pack import PackSpec

NAN = float("nan")
# the flight must add a fifth of the prior's information (1/P_end >= 1.2/P_prior): less is
# an estimate made mostly of the prior, which taking the prior out would only amplify
MIN_INFORMATION_GAIN = 0.2


@dataclass(frozen=True)
class PackHealth:
    """One flight's estimate of the pack (NaN where the log cannot tell)."""

    capacity_ah: float = NAN  # the pack's: mean of its series groups' estimates
    capacity_sigma_ah: float = NAN  # 1-sigma
    resistance_factor: float = NAN  # estimated / the spec's cell table, mean over cells
    resistance_factor_sigma: float = NAN
    resistance_ohm: float = NAN  # the pack's ohmic resistance at 50 % SOC, as estimated
    nominal_capacity_ah: float = NAN  # the spec's, for the record

    def as_dict(self) -> dict[str, float]:
        return dict(vars(self))


def pack_health(estimator: PackEstimator, duration_s: float, spec: PackSpec) -> PackHealth:
    """What `estimator`, run over a whole flight of `duration_s`, holds in its capacity and
    resistance states (NaN unless it ran per cell on a measured current)."""
    nominal = spec.group_capacity_ah
    f = estimator.filter
    if not isinstance(f, CellEkf) or estimator.current_mode != CURRENT_MEASURED:
        return PackHealth(nominal_capacity_ah=nominal)
    out: dict[str, float] = {"nominal_capacity_ah": nominal}
    names, noise, duration = f.state_names, estimator.noise, duration_s
    n = f.model.n
    if "capacity" in names:
        kappa, var = _without_prior(f, names.index("capacity"), noise.initial_capacity_sigma,
                                    noise.capacity_rw_per_sqrt_s, duration)
        q = f.model.capacity_ah
        cap = q / (1.0 + kappa)
        sig = q / (1.0 + kappa) ** 2 * np.sqrt(var)  # d cap / d kappa = -Q / (1 + kappa)^2
        # each filter is one series group of Np cells (its capacity is the group's): the
        # pack's capacity in Ah is their mean; cells taken as independent for its sigma
        out["capacity_ah"] = float(np.mean(cap))
        out["capacity_sigma_ah"] = float(np.sqrt(np.sum(sig**2)) / n)
    if "resistance" in names:
        theta, var = _without_prior(f, names.index("resistance"), noise.initial_resistance_sigma,
                                    noise.resistance_rw_per_sqrt_s, duration)
        out["resistance_factor"] = float(np.mean(1.0 + theta))
        out["resistance_factor_sigma"] = float(np.sqrt(np.sum(var)) / n)
        r0_cell = spec.cell_model().ecm_at(np.full(spec.ns, 0.5)).r0  # each cell group's R0
        out["resistance_ohm"] = float(np.sum(r0_cell)) * out["resistance_factor"]
    return PackHealth(**{k: v if np.isfinite(v) else NAN for k, v in out.items()})


def _without_prior(f: CellEkf, k: int, prior_sigma: float, rw_per_sqrt_s: float,
                   duration_s: float) -> tuple[np.ndarray, np.ndarray]:
    """What the flight itself says about augmented state `k`, per cell: mean and variance.

    The filter starts every flight from the nominal pack (state 0, sigma `prior_sigma`) and
    its end state is that prior combined with the flight's evidence. Left in, the prior
    pulls every flight's estimate towards nominal by the ratio of the variances (in our
    synthetic fade test the trend came out 31 % too flat, 0.069 instead of 0.1 %/flight), and the logbook, which combines
    the flights itself, would count the prior once per flight. In information form (the
    scalar marginal, a linear-Gaussian approximation) the prior is taken out again:
    1/P_data = 1/P_end - 1/P_prior, x_data = P_data x_end / P_end. A flight that adds less
    than `MIN_INFORMATION_GAIN` over the prior says nothing usable: NaN.
    """
    x_end = f.x[:, k]
    p_end = np.maximum(f.p[:, k, k], 1e-30)
    p_prior = prior_sigma**2 + rw_per_sqrt_s**2 * duration_s
    if p_prior <= 0.0:  # a state without prior doubt cannot have learnt anything
        return np.full_like(x_end, np.nan), np.full_like(x_end, np.nan)
    info = 1.0 / p_end - 1.0 / p_prior
    enough = info * p_prior >= MIN_INFORMATION_GAIN
    p_data = np.where(enough, 1.0 / np.maximum(info, 1e-30), np.nan)
    return np.where(enough, p_data * x_end / p_end, np.nan), p_data
