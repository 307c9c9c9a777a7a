"""Each pack's health over its flights: aggregate SQL, so 10 000 flights answer at once.

A pack's flights are numbered in the order they were flown (1, 2, ...; flights without a
time after those with one, by import order). Per pack:

- cycles: equivalent full cycles, the sum over flights of charge / capacity (the flight's
  capacity estimate, else the spec's), and the energy throughput (sum of energy used);
- the capacity trend: least squares of the EKF's capacity estimate against the flight
  number, the slope with its standard error from the scatter about the line (the EKF's own
  per-flight sigma is not used as weight: it varies little and is an approximation);
- warnings: the baseline is the mean of the first `BASELINE_FLIGHTS` estimates; a pack is
  flagged at the first later flight where the mean of the last `RUNNING_FLIGHTS` estimates
  is below `CAPACITY_FADE_LIMIT` of the baseline (capacity) or above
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


def _metric_sql(column: str, alias: str, flag: str) -> str:
    """CTEs for one per-flight estimate: numbered points, baseline, first flagged flight,
    regression sums. `flag` compares the running mean `run` with the baseline `base`."""
    return f"""
{alias}_pts AS (
    SELECT pack, id, k, {column} AS y,
           ROW_NUMBER() OVER (PARTITION BY pack ORDER BY k) - 1 AS j,
           AVG({column}) OVER (PARTITION BY pack ORDER BY k
                               ROWS BETWEEN {RUNNING_FLIGHTS - 1} PRECEDING AND CURRENT ROW) AS run
    FROM o WHERE {column} IS NOT NULL
),
{alias}_base AS (
    SELECT pack, AVG(y) AS base FROM {alias}_pts WHERE j < {BASELINE_FLIGHTS} GROUP BY pack
),
{alias}_flag AS (
    SELECT p.pack, MIN(p.k) AS flag_k
    FROM {alias}_pts p JOIN {alias}_base b ON b.pack = p.pack
    WHERE p.j >= {BASELINE_FLIGHTS} AND {flag}
    GROUP BY p.pack
),
{alias}_last AS (
    SELECT pack, run AS last_run FROM (
        SELECT pack, run, ROW_NUMBER() OVER (PARTITION BY pack ORDER BY k DESC) AS back
        FROM {alias}_pts) WHERE back = 1
),
{alias}_sums AS (
    SELECT pack, COUNT(*) AS n, SUM(k) AS sx, SUM(y) AS sy, SUM(k * y) AS sxy,
           SUM(k * k) AS sxx, SUM(y * y) AS syy
    FROM {alias}_pts GROUP BY pack
)"""


_SQL = f"""
WITH o AS (
    SELECT pack, id, started_utc, capacity_ah, resistance_factor, resistance_ohm,
           charge_ah, energy_wh, cycles,
           ROW_NUMBER() OVER (PARTITION BY pack ORDER BY {_ORDER}) - 1 AS k
    FROM flights WHERE pack IS NOT NULL
),
{_metric_sql("capacity_ah", "cap", f"p.run < {CAPACITY_FADE_LIMIT} * b.base")},
{_metric_sql("resistance_factor", "res", f"p.run > {RESISTANCE_RISE_LIMIT} * b.base")},
totals AS (
    SELECT pack, COUNT(*) AS flights, MIN(started_utc) AS first_utc, MAX(started_utc) AS last_utc,
           SUM(charge_ah) AS charge_ah, SUM(energy_wh) AS energy_wh, SUM(cycles) AS cycles,
           AVG(resistance_ohm) AS resistance_ohm
    FROM o GROUP BY pack
)
SELECT t.*, pk.spec, pk.nominal_capacity_ah, pk.serial,
       cs.n AS cap_n, cs.sx AS cap_sx, cs.sy AS cap_sy, cs.sxy AS cap_sxy, cs.sxx AS cap_sxx,
       cs.syy AS cap_syy, cb.base AS cap_base, cl.last_run AS cap_last, cf.flag_k AS cap_flag_k,
       rs.n AS res_n, rs.sx AS res_sx, rs.sy AS res_sy, rs.sxy AS res_sxy, rs.sxx AS res_sxx,
       rs.syy AS res_syy, rb.base AS res_base, rl.last_run AS res_last, rf.flag_k AS res_flag_k
FROM totals t
LEFT JOIN packs pk ON pk.name = t.pack
LEFT JOIN cap_sums cs ON cs.pack = t.pack LEFT JOIN cap_base cb ON cb.pack = t.pack
LEFT JOIN cap_last cl ON cl.pack = t.pack LEFT JOIN cap_flag cf ON cf.pack = t.pack
LEFT JOIN res_sums rs ON rs.pack = t.pack LEFT JOIN res_base rb ON rb.pack = t.pack
LEFT JOIN res_last rl ON rl.pack = t.pack LEFT JOIN res_flag rf ON rf.pack = t.pack
ORDER BY t.pack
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
