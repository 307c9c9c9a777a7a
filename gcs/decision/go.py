"""Go / no-go: the energy needed (upper bound) against the usable energy (lower bound),
keeping a reserve.

GO when  needed_upper <= usable_lower - reserve,  reserve = reserve_pct x usable_lower
(default 20 %). The usable energy is taken at the flight's mean power (the route's model
energy / its time), from the pack's state: the EKF's in flight, a charged pack as the
filter reads it at rest before one (`charged_pack`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from battery.estimator import PackEstimator
from battery.measurement import Measurement
from battery.pack import PackSpec
from gcs.decision.needed import NeededEnergy
from gcs.decision.usable import CellStates, UsableEnergy, usable_energy
from gcs.errors import UserError

DEFAULT_RESERVE_PCT = 20.0
GO, NO_GO = "GO", "NO-GO"


def check_reserve(pct: float) -> float:
    if not (math.isfinite(pct) and 0.0 <= pct < 100.0):
        raise UserError(f"--reserve {pct}: must be a percentage 0..<100 of the usable energy")
    return float(pct)


@dataclass(frozen=True)
class GoDecision:
    verdict: str
    needed: NeededEnergy
    usable: UsableEnergy
    reserve_pct: float
    wind_note: str = ""  # which wind the energy was priced with (gcs.decision.wind.WindInUse)

    @property
    def go(self) -> bool:
        return self.verdict == GO

    @property
    def reserve_j(self) -> float:
        return self.reserve_pct / 100.0 * max(self.usable.lower_j, 0.0)

    @property
    def margin_j(self) -> float:
        """Energy left over once the upper bound is flown and the reserve kept (< 0: NO-GO)."""
        return self.usable.lower_j - self.reserve_j - self.needed.upper_j

    @property
    def margin_pct(self) -> float:
        """The margin as a share of the usable energy's lower bound."""
        lower = self.usable.lower_j
        return 100.0 * self.margin_j / lower if lower > 0 else -math.inf

    @property
    def reason(self) -> str:
        notes = (self.usable.basis, self.wind_note)
        return self._verdict_line() + "".join(f"; {n}" for n in notes if n)

    def _verdict_line(self) -> str:
        n, u = self.needed.upper_j / 3600.0, self.usable.lower_j / 3600.0
        r = self.reserve_j / 3600.0
        if self.go:
            return (f"GO: needs at most {n:.2f} Wh, usable at least {u:.2f} Wh at {self.usable.power_w:.0f} W, "
                    f"{r:.2f} Wh reserve ({self.reserve_pct:g} %) kept, {self.margin_j / 3600.0:.2f} Wh to spare")
        if u <= 0.0:
            return (f"NO-GO: the pack has no usable energy at {self.usable.power_w:.0f} W "
                    f"(weakest cell at its voltage floor: {self.usable.lower_ended_by}); needs {n:.2f} Wh")
        return (f"NO-GO: needs up to {n:.2f} Wh but only {u - r:.2f} Wh is usable above the "
                f"{self.reserve_pct:g} % reserve ({u:.2f} Wh usable at {self.usable.power_w:.0f} W, lower bound): "
                f"{-self.margin_j / 3600.0:.2f} Wh short")

    def as_dict(self) -> dict[str, Any]:
        return {"go": self.go, "verdict": self.verdict, "reason": self.reason,
                "needed_upper_wh": self.needed.upper_wh, "usable_lower_wh": self.usable.lower_wh,
                "usable_wh": self.usable.energy_wh, "reserve_pct": self.reserve_pct,
                "reserve_wh": self.reserve_j / 3600.0, "margin_wh": self.margin_j / 3600.0,
                "margin_pct": self.margin_pct if math.isfinite(self.margin_pct) else None,
                "wind_note": self.wind_note,
                "needed": self.needed.as_dict(), "usable": self.usable.as_dict()}


def decide(needed: NeededEnergy, cells: CellStates, spec: PackSpec,
           reserve_pct: float = DEFAULT_RESERVE_PCT, wind_note: str = "") -> GoDecision:
    """The verdict for `needed` with the pack in state `cells`."""
    reserve_pct = check_reserve(reserve_pct)
    power = needed.mean_power_w
    if not power > 0.0:
        raise UserError("the flight needs no energy: nothing to decide")
    usable = usable_energy(spec, cells, power)
    ok = needed.upper_j <= usable.lower_j * (1.0 - reserve_pct / 100.0) and usable.lower_j > 0.0
    return GoDecision(GO if ok else NO_GO, needed, usable, reserve_pct, wind_note)


def charged_pack(spec: PackSpec, soc: float = 1.0) -> CellStates:
    """A pack at `soc` as the EKF reads it on the ground: its first, rested sample (every
    cell at OCV(soc), no current) and the SOC sigma the filter gives such a sample."""
    volts = spec.cell.ocv.voltage(np.full(spec.ns, float(soc)))
    est = PackEstimator(spec)
    est.update(Measurement(0.0, 0.0, [float(v) for v in volts], float(np.sum(volts))))
    return CellStates.from_estimator(est)
