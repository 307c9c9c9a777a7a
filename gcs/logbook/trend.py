"""Each pack's health over its flights: aggregate SQL, so 10 000 flights answer at once.

A pack's flights are numbered in the order they were flown (1, 2, ...; flights without a
time after those with one, by import order). Per pack:

- cycles: equivalent full cycles, the sum over flights of charge / capacity (the flight's
  capacity estimate, else the spec's), and the energy throughput (sum of energy used);
- the capacity trend: least squares of the EKF's capacity estimate against the flight
  number, the slope with its standard error from the scatter about the line (the EKF's own
  per-flight sigma is not used as weight: it varies little and is an approximation);
- warnings: the baseline is the mean of the first `BASELINE_FLIGHTS` estimates; a pack is
  flagged at the first later flight where the mean of the estimates among its last
  `RUNNING_FLIGHTS` flights is below `CAPACITY_FADE_LIMIT` of the baseline (capacity) or above
  `RESISTANCE_RISE_LIMIT` times it (resistance). The running mean keeps one noisy flight
  from raising the flag; it lags a steady trend by one flight.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from gcs.logbook.store import Logbook

BASELINE_FLIGHTS = 5
RUNNING_FLIGHTS = 3
CAPACITY_FADE_LIMIT = 0.80  # "faded below 80 % of its first flights"
RESISTANCE_RISE_LIMIT = 1.50  # "resistance has risen by half"

_ORDER = "started_utc IS NULL, started_utc, id"


_RUN = f"ROWS BETWEEN {RUNNING_FLIGHTS - 1} PRECEDING AND CURRENT ROW"

# One window pass over the pack's flights (numbered, running counts and means of both
# estimates), materialised once; then one GROUP BY for the sums, one for the flags and the
# value at the last flight (SQLite's bare column beside MAX()).
_SQL = f"""
WITH o AS MATERIALIZED (
    SELECT pack, id, started_utc, charge_ah, energy_wh, cycles, resistance_ohm,
           capacity_ah AS c, resistance_factor AS r,
           ROW_NUMBER() OVER w - 1 AS k,
           COUNT(capacity_ah) OVER w AS cj,
           AVG(capacity_ah) OVER (w {_RUN}) AS crun,
           COUNT(resistance_factor) OVER w AS rj,
           AVG(resistance_factor) OVER (w {_RUN}) AS rrun
    FROM flights WHERE pack IS NOT NULL
    WINDOW w AS (PARTITION BY pack ORDER BY {_ORDER})
),
agg AS MATERIALIZED (
    SELECT pack, COUNT(*) AS flights, MIN(started_utc) AS first_utc, MAX(started_utc) AS last_utc,
           SUM(charge_ah) AS charge_ah, SUM(energy_wh) AS energy_wh, SUM(cycles) AS cycles,
           AVG(resistance_ohm) AS resistance_ohm,
           COUNT(c) AS cap_n, SUM(CASE WHEN c IS NOT NULL THEN k END) AS cap_sx, SUM(c) AS cap_sy,
           SUM(k * c) AS cap_sxy, SUM(CASE WHEN c IS NOT NULL THEN k * k END) AS cap_sxx,
           SUM(c * c) AS cap_syy, AVG(CASE WHEN cj <= {BASELINE_FLIGHTS} THEN c END) AS cap_base,
           COUNT(r) AS res_n, SUM(CASE WHEN r IS NOT NULL THEN k END) AS res_sx, SUM(r) AS res_sy,
           SUM(k * r) AS res_sxy, SUM(CASE WHEN r IS NOT NULL THEN k * k END) AS res_sxx,
           SUM(r * r) AS res_syy, AVG(CASE WHEN rj <= {BASELINE_FLIGHTS} THEN r END) AS res_base
    FROM o GROUP BY pack
),
flags AS (
    SELECT o.pack,
           MIN(CASE WHEN o.c IS NOT NULL AND o.cj > {BASELINE_FLIGHTS}
                     AND o.crun < {CAPACITY_FADE_LIMIT} * a.cap_base THEN o.k END) AS cap_flag_k,
           MIN(CASE WHEN o.r IS NOT NULL AND o.rj > {BASELINE_FLIGHTS}
                     AND o.rrun > {RESISTANCE_RISE_LIMIT} * a.res_base THEN o.k END) AS res_flag_k
    FROM o JOIN agg a ON a.pack = o.pack GROUP BY o.pack
),
cap_last AS (SELECT pack, MAX(k), crun AS cap_last FROM o WHERE c IS NOT NULL GROUP BY pack),
res_last AS (SELECT pack, MAX(k), rrun AS res_last FROM o WHERE r IS NOT NULL GROUP BY pack)
SELECT a.*, pk.spec, pk.nominal_capacity_ah, pk.serial, f.cap_flag_k, f.res_flag_k,
       cl.cap_last, rl.res_last
FROM agg a
LEFT JOIN packs pk ON pk.name = a.pack
LEFT JOIN flags f ON f.pack = a.pack
LEFT JOIN cap_last cl ON cl.pack = a.pack
LEFT JOIN res_last rl ON rl.pack = a.pack
ORDER BY a.pack
"""


@dataclass(frozen=True)
class Trend:
    """A least-squares line y = intercept + slope x over the flight number x (0-based)."""

    n: int
    slope: float  # per flight
    slope_se: float  # its standard error (NaN with fewer than 3 points)
    intercept: float

    @classmethod
    def from_sums(cls, n: int | None, sx: float, sy: float, sxy: float, sxx: float,
                  syy: float) -> Trend | None:
        if not n or n < 2:
            return None
        cxx = sxx - sx * sx / n
        if cxx <= 0:
            return None
        cxy, cyy = sxy - sx * sy / n, syy - sy * sy / n
        slope = cxy / cxx
        ssr = max(cyy - slope * cxy, 0.0)
        se = math.sqrt(ssr / (n - 2) / cxx) if n > 2 else math.nan
        return cls(n, slope, se, (sy - slope * sx) / n)

    def relative_pct(self) -> tuple[float, float]:
        """Slope and its error in % of the line's value at the first flight."""
        if not self.intercept:
            return math.nan, math.nan
        return 100 * self.slope / self.intercept, 100 * self.slope_se / abs(self.intercept)


@dataclass
class PackSummary:
    name: str
    flights: int
    first_utc: str | None
    last_utc: str | None
    cycles: float | None
    charge_ah: float | None
    energy_wh: float | None
    spec: str | None
    nominal_capacity_ah: float | None
    capacity_baseline_ah: float | None
    capacity_now_ah: float | None  # the running mean at the last flight
    capacity_trend: Trend | None
    resistance_baseline: float | None
    resistance_now: float | None
    resistance_trend: Trend | None
    resistance_ohm: float | None
    capacity_flag_flight: int | None  # 1-based flight number of the pack, None = not flagged
    resistance_flag_flight: int | None
    warnings: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        cap, res = self.capacity_trend, self.resistance_trend
        fade, fade_se = cap.relative_pct() if cap else (math.nan, math.nan)
        rise, rise_se = res.relative_pct() if res else (math.nan, math.nan)
        return {
            "pack": self.name,
            "flights": self.flights,
            "first_utc": self.first_utc,
            "last_utc": self.last_utc,
            "cycles": self.cycles,
            "charge_throughput_ah": self.charge_ah,
            "energy_throughput_wh": self.energy_wh,
            "spec": self.spec,
            "nominal_capacity_ah": self.nominal_capacity_ah,
            "capacity_estimates": cap.n if cap else 0,
            "capacity_baseline_ah": self.capacity_baseline_ah,
            "capacity_now_ah": self.capacity_now_ah,
            "capacity_now_pct_of_baseline": _pct(self.capacity_now_ah, self.capacity_baseline_ah),
            "capacity_slope_ah_per_flight": cap.slope if cap else None,
            "capacity_slope_se_ah_per_flight": cap.slope_se if cap else None,
            "capacity_slope_pct_per_flight": fade,
            "capacity_slope_se_pct_per_flight": fade_se,
            "resistance_baseline_factor": self.resistance_baseline,
            "resistance_now_factor": self.resistance_now,
            "resistance_now_pct_of_baseline": _pct(self.resistance_now, self.resistance_baseline),
            "resistance_slope_pct_per_flight": rise,
            "resistance_slope_se_pct_per_flight": rise_se,
            "resistance_ohm": self.resistance_ohm,
            "capacity_flag_flight": self.capacity_flag_flight,
            "resistance_flag_flight": self.resistance_flag_flight,
            "warnings": self.warnings,
        }


def _pct(now: float | None, base: float | None) -> float | None:
    return 100.0 * now / base if now is not None and base else None


def pack_summaries(book: Logbook) -> list[PackSummary]:
    """Every named pack's totals, trends and warnings (one SQL query)."""
    out = []
    for r in book.conn.execute(_SQL):
        cap = Trend.from_sums(r["cap_n"], r["cap_sx"], r["cap_sy"], r["cap_sxy"], r["cap_sxx"], r["cap_syy"])
        res = Trend.from_sums(r["res_n"], r["res_sx"], r["res_sy"], r["res_sxy"], r["res_sxx"], r["res_syy"])
        s = PackSummary(
            name=r["pack"], flights=r["flights"], first_utc=r["first_utc"], last_utc=r["last_utc"],
            cycles=r["cycles"], charge_ah=r["charge_ah"], energy_wh=r["energy_wh"], spec=r["spec"],
            nominal_capacity_ah=r["nominal_capacity_ah"], capacity_baseline_ah=r["cap_base"],
            capacity_now_ah=r["cap_last"], capacity_trend=cap, resistance_baseline=r["res_base"],
            resistance_now=r["res_last"], resistance_trend=res, resistance_ohm=r["resistance_ohm"],
            capacity_flag_flight=None if r["cap_flag_k"] is None else r["cap_flag_k"] + 1,
            resistance_flag_flight=None if r["res_flag_k"] is None else r["res_flag_k"] + 1,
        )  # fmt: skip
        if s.capacity_flag_flight is not None:
            s.warnings.append(
                f"capacity below {100 * CAPACITY_FADE_LIMIT:.0f} % of its first flights since "
                f"flight {s.capacity_flag_flight} (now {_pct(s.capacity_now_ah, s.capacity_baseline_ah):.0f} %)"
            )
        if s.resistance_flag_flight is not None:
            s.warnings.append(
                f"resistance up by more than {100 * (RESISTANCE_RISE_LIMIT - 1):.0f} % since "
                f"flight {s.resistance_flag_flight} (now {_pct(s.resistance_now, s.resistance_baseline):.0f} % of its first flights)"
            )
        out.append(s)
    return out


def pack_points(book: Logbook, pack: str) -> list[dict[str, Any]]:
    """One pack's flights in order with their estimates (for the trend plot)."""
    sql = (f"SELECT id, started_utc, capacity_ah, capacity_sigma_ah, resistance_factor, "
           f"resistance_factor_sigma, cycles FROM flights WHERE pack = ? ORDER BY {_ORDER}")  # fmt: skip
    rows = [dict(r) for r in book.conn.execute(sql, (pack,))]
    for k, r in enumerate(rows, start=1):
        r["flight"] = k
    return rows
