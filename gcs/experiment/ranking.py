"""The ranking study: over many random maps, does flying confirm the planner's ranking?

On each seeded random map both routes are planned and flown under the same conditions
(vehicle seed, wind). EEPP's predicted saving over SPP is "confirmed" when the flown EEPP
mission also used less energy than the flown SPP mission. Maps where both routes are the
same path predict no saving and are counted apart (nothing to confirm). A failure is
explained by comparing the predicted saving with the prediction's scatter: the spread of
(flown / predicted) energy across all flights of the study, which is flight-to-flight noise
(wind, gusts, control) plus how the model's error varies from route to route.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gcs.errors import UserError
from gcs.experiment.maps import random_map, to_obstacle_map
from gcs.experiment.planning import PlannedExperiment, plan_map
from gcs.experiment.results import ROUTES, FlightResult
from gcs.experiment.runner import ExperimentConfig, make_jobs, run_jobs
from gcs.experiment.stats import percent_difference
from gcs.experiment.workers import NOT_FLOWN
from planner.errors import PlanError
from planner.profile import load_profile

SAME_ROUTE_M = 0.5  # routes whose vertices differ by less than this are the same path
PAPER_EEPP = "paper_eepp"  # the method comparison's third route (optimal method only)


class _Saving:
    """(base - other) / base x 100 of two energies of a map, read like a property."""

    def __init__(self, base: str, other: str) -> None:
        self.base, self.other = base, other

    def __get__(self, outcome: Any, owner: type | None = None) -> float:
        return percent_difference(getattr(outcome, self.base), getattr(outcome, self.other))


@dataclass
class MapOutcome:
    seed: int
    obstacles: int
    spp_distance_m: float = math.nan
    eepp_distance_m: float = math.nan
    predicted_spp_wh: float = math.nan
    predicted_eepp_wh: float = math.nan
    flown_spp_wh: float = math.nan  # mean over the repeats both routes flew
    flown_eepp_wh: float = math.nan
    same_route: bool = False
    status: str = ""  # confirmed | not confirmed | same route | plan failed | flight failed | not flown
    reason: str = ""
    # (SPP - EEPP)/SPP flown, % per paired repeat, and the noise of their mean (1 sd)
    saving_runs_pct: list[float] = field(default_factory=list)
    saving_noise_pct: float = math.nan
    # the method comparison (optimal method): the paper's EEPP against the default EEPP
    paper_eepp_distance_m: float = math.nan
    predicted_paper_eepp_wh: float = math.nan
    flown_paper_eepp_wh: float = math.nan  # mean over the repeats both EEPPs flew
    flown_method_eepp_wh: float = math.nan  # the default EEPP over those same repeats
    method_runs_pct: list[float] = field(default_factory=list)  # (paper - default)/paper per repeat
    method_noise_pct: float = math.nan
    method_status: str = ""  # default lower | default not lower | same route | flight failed | not flown
    method_reason: str = ""

    predicted_saving_pct = _Saving("predicted_spp_wh", "predicted_eepp_wh")
    flown_saving_pct = _Saving("flown_spp_wh", "flown_eepp_wh")
    predicted_method_saving_pct = _Saving("predicted_paper_eepp_wh", "predicted_eepp_wh")
    flown_method_saving_pct = _Saving("flown_paper_eepp_wh", "flown_method_eepp_wh")

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        for name in ("predicted_saving_pct", "flown_saving_pct", "predicted_method_saving_pct",
                     "flown_method_saving_pct"):
            d[name] = getattr(self, name)
        return d


@dataclass
class RankingResult:
    maps: list[MapOutcome]
    noise_pct: float  # scatter: sd of flown/predicted energy over all flights, in %
    wind_mps: float
    speed: float
    command: str = ""
    wall_s: float = 0.0
    flights: list[FlightResult] = field(default_factory=list)
    method: str = "paper"
    repeat: int = 1
    # sd of one repeat's flown difference, pooled over the maps' repeats (nan: one repeat)
    saving_run_sd_pct: float = math.nan
    method_run_sd_pct: float = math.nan

    @property
    def decided(self) -> list[MapOutcome]:
        return [m for m in self.maps if m.status in ("confirmed", "not confirmed")]

    @property
    def confirmed_pct(self) -> float:
        d = self.decided
        return 100.0 * sum(m.status == "confirmed" for m in d) / len(d) if d else math.nan

    @property
    def clear_margin(self) -> list[MapOutcome]:
        """Decided maps whose predicted saving is above the noise of their flown difference."""
        return [m for m in self.decided if m.predicted_saving_pct > m.saving_noise_pct]

    @property
    def confirmed_clear_pct(self) -> float:
        d = self.clear_margin
        return 100.0 * sum(m.status == "confirmed" for m in d) / len(d) if d else math.nan

    @property
    def method_decided(self) -> list[MapOutcome]:
        return [m for m in self.maps if m.method_status in ("default lower", "default not lower")]

    @property
    def method_clear_margin(self) -> list[MapOutcome]:
        """Maps where the two EEPPs are predicted to differ by more than the flight noise."""
        return [m for m in self.method_decided if abs(m.predicted_method_saving_pct) > m.method_noise_pct]

    @property
    def method_flown_apart(self) -> list[MapOutcome]:
        """Maps where the two EEPPs' flown energies differ by more than the flight noise."""
        return [m for m in self.method_decided if abs(m.flown_method_saving_pct) > m.method_noise_pct]

    def method_lower_pct(self, maps: list[MapOutcome]) -> float:
        return 100.0 * sum(m.method_status == "default lower" for m in maps) / len(maps) if maps else math.nan

    def summary(self) -> dict[str, Any]:
        return {
            "method": self.method,
            "repeat": self.repeat,
            "maps": len(self.maps),
            "decided_maps": len(self.decided),
            "confirmed_pct": self.confirmed_pct,
            "clear_margin_maps": len(self.clear_margin),
            "confirmed_clear_margin_pct": self.confirmed_clear_pct,
            "status_counts": _counts(m.status for m in self.maps),
            "prediction_scatter_pct": self.noise_pct,
            "saving_run_sd_pct": self.saving_run_sd_pct,
            "method_comparison": {
                "decided_maps": len(self.method_decided),
                "default_lower_pct": self.method_lower_pct(self.method_decided),
                "clear_margin_maps": len(self.method_clear_margin),
                "default_lower_clear_margin_pct": self.method_lower_pct(self.method_clear_margin),
                "flown_apart_maps": len(self.method_flown_apart),
                "default_lower_flown_apart_pct": self.method_lower_pct(self.method_flown_apart),
                "run_sd_pct": self.method_run_sd_pct,
                "status_counts": _counts(m.method_status for m in self.maps if m.method_status),
            } if self.method == "optimal" else None,
            "wind_mps": self.wind_mps,
            "speed": self.speed,
            "wall_time_s": self.wall_s,
            "command": self.command,
            "map_list": [m.as_dict() for m in self.maps],
        }


def _counts(statuses: Iterable[str]) -> dict[str, int]:
    counts: dict[str, int] = {}
    for status in statuses:
        counts[status] = counts.get(status, 0) + 1
    return counts


def _same_path(planned: PlannedExperiment, a: str, b: str) -> bool:
    xa = np.asarray(planned.predictions[a].xy_m)
    xb = np.asarray(planned.predictions[b].xy_m)
    return xa.shape == xb.shape and float(np.abs(xa - xb).max()) < SAME_ROUTE_M


def pooled_run_sd(runs_by_map: Iterable[list[float]]) -> float:
    """Sample sd of one repeat's value about its map's mean, pooled over the maps (the
    flight-to-flight noise of a paired difference; nan when no map has two repeats)."""
    squares, dof = 0.0, 0
    for runs in runs_by_map:
        a = np.asarray([v for v in runs if math.isfinite(v)], float)
        if a.size > 1:
            squares += float(np.sum((a - a.mean()) ** 2))
            dof += a.size - 1
    return math.sqrt(squares / dof) if dof else math.nan


def mean_noise_pct(run_sd_pct: float, n_runs: int, scatter_pct: float) -> float:
    """Noise (1 sd) of the mean of `n_runs` paired flown differences.

    With repeats it is measured: the pooled sd of one repeat's difference over sqrt(n).
    With one repeat per map there is nothing to measure it from; then two flights each off
    by the prediction scatter (1 sd) differ by sqrt(2) times it.
    """
    if math.isfinite(run_sd_pct) and n_runs > 0:
        return run_sd_pct / math.sqrt(n_runs)
    return math.sqrt(2.0) * scatter_pct


def _paired(flights: list[FlightResult], base: str, other: str) -> list[tuple[FlightResult, FlightResult]]:
    """(base, other) flights of the same repeat (same seed and wind), both successful."""
    by = {(f.route, f.repeat): f for f in flights if f.ok and math.isfinite(f.energy_wh)}
    repeats = sorted({f.repeat for f in flights})
    return [(by[(base, r)], by[(other, r)]) for r in repeats if (base, r) in by and (other, r) in by]


def _unflown(flights: list[FlightResult]) -> tuple[str, str]:
    """Status and reason of a comparison with no pair of successful flights."""
    errors = [f.error for f in flights if not f.ok]
    if errors and all(e == NOT_FLOWN for e in errors):
        return "not flown", NOT_FLOWN
    return "flight failed", "; ".join(e for e in errors if e != NOT_FLOWN)[:200]


def run_ranking(
    config: ExperimentConfig,
    n_maps: int,
    first_seed: int = 1,
    progress: Callable[[str], None] | None = None,
) -> RankingResult:
    """Fly `n_maps` random maps on which EEPP and SPP differ, `config.repeat` times each.

    Seeds are drawn from `first_seed` on; maps where both routes are the same path (nothing
    to confirm) or that cannot be planned are listed but do not count, up to 10 x n_maps seeds.
    With the optimal method the paper's EEPP is flown too, in the same repeats (seeds, wind),
    unless it is the default EEPP's path.
    """
    config.check()
    if n_maps < 1:
        raise UserError(f"--random-maps must be at least 1 (got {n_maps})")
    started = time.monotonic()
    profile = load_profile(config.profile)
    compare_methods = config.method == "optimal"
    outcomes: list[MapOutcome] = []
    planned_maps: dict[int, PlannedExperiment] = {}
    jobs, job_maps = [], []
    for seed in range(first_seed, first_seed + 10 * n_maps):
        if len(planned_maps) >= n_maps:
            break
        rmap = random_map(seed)
        outcome = MapOutcome(seed=seed, obstacles=len(rmap.obstacles))
        outcomes.append(outcome)
        try:
            planned = plan_map(to_obstacle_map(rmap), profile, rmap.name, config.method, compare_methods)
        except PlanError as exc:
            outcome.status, outcome.reason = "plan failed", str(exc)
            continue
        p = planned.predictions
        outcome.spp_distance_m, outcome.eepp_distance_m = p["spp"].distance_m, p["eepp"].distance_m
        outcome.predicted_spp_wh, outcome.predicted_eepp_wh = p["spp"].mission_energy_wh, p["eepp"].mission_energy_wh
        if _same_path(planned, "spp", "eepp"):
            outcome.same_route = True
            outcome.status, outcome.reason = "same route", "EEPP and SPP are the same path: no saving to confirm"
            continue
        routes = list(ROUTES)
        if compare_methods:
            outcome.paper_eepp_distance_m = p[PAPER_EEPP].distance_m
            outcome.predicted_paper_eepp_wh = p[PAPER_EEPP].mission_energy_wh
            if _same_path(planned, "eepp", PAPER_EEPP):
                outcome.method_status = "same route"
                outcome.method_reason = "the default EEPP is the paper's EEPP path"
            else:
                routes.append(PAPER_EEPP)
        planned_maps[seed] = planned
        map_config = ExperimentConfig(**{**config.__dict__, "seed": config.seed + seed})
        new = make_jobs(map_config, planned, tag=f"map{seed:03d}-", routes=tuple(routes))
        jobs += new
        job_maps += [seed] * len(new)
    if progress:
        progress(f"planned {len(outcomes)} maps ({len(planned_maps)} with different routes), {len(jobs)} flights to fly")
    done = [0]

    def tick(f: FlightResult) -> None:
        done[0] += 1
        if progress:
            status = f"{f.energy_wh:.3f} Wh" if f.ok else f.error
            progress(f"flight {done[0]}/{len(jobs)}: {f.route} repeat {f.repeat}: {status} ({f.wall_s:.0f} s wall)")

    # Repeat by repeat over all maps: a study cut short by its time limit still has the
    # first repeats of every map, rather than every repeat of the first maps.
    order = sorted(range(len(jobs)), key=lambda k: jobs[k].repeat)
    flights = run_jobs([jobs[k] for k in order], config.jobs, tick, config.time_limit_s)
    by_map: dict[int, list[FlightResult]] = {}
    for k, flight in zip(order, flights, strict=True):
        by_map.setdefault(job_maps[k], []).append(flight)
    ratios = [f.energy_wh / planned_maps[seed].predictions[f.route].mission_energy_wh
              for seed, fs in by_map.items() for f in fs if f.ok and math.isfinite(f.energy_wh)]
    noise_pct = 100.0 * float(np.std(ratios, ddof=1)) if len(ratios) > 2 else math.nan
    flown = [m for m in outcomes if m.seed in planned_maps]
    for m in flown:
        pairs = _paired(by_map.get(m.seed, []), "spp", "eepp")
        m.saving_runs_pct = [percent_difference(s.energy_wh, e.energy_wh) for s, e in pairs]
        if pairs:
            m.flown_spp_wh = float(np.mean([s.energy_wh for s, _ in pairs]))
            m.flown_eepp_wh = float(np.mean([e.energy_wh for _, e in pairs]))
        if m.method_status != "same route" and compare_methods:
            pairs = _paired(by_map.get(m.seed, []), PAPER_EEPP, "eepp")
            m.method_runs_pct = [percent_difference(a.energy_wh, e.energy_wh) for a, e in pairs]
            if pairs:
                m.flown_paper_eepp_wh = float(np.mean([a.energy_wh for a, _ in pairs]))
                m.flown_method_eepp_wh = float(np.mean([e.energy_wh for _, e in pairs]))
    saving_sd = pooled_run_sd(m.saving_runs_pct for m in flown)
    method_sd = pooled_run_sd(m.method_runs_pct for m in flown)
    for m in flown:
        fs = by_map.get(m.seed, [])
        m.saving_noise_pct = mean_noise_pct(saving_sd, len(m.saving_runs_pct), noise_pct)
        m.status, m.reason = _verdict(m, m.saving_runs_pct, fs, m.flown_eepp_wh < m.flown_spp_wh,
                                      ("confirmed", "not confirmed"), _why)
        if not compare_methods or m.method_status == "same route":
            continue
        m.method_noise_pct = mean_noise_pct(method_sd, len(m.method_runs_pct), noise_pct)
        m.method_status, m.method_reason = _verdict(
            m, m.method_runs_pct, fs, m.flown_method_eepp_wh < m.flown_paper_eepp_wh,
            ("default lower", "default not lower"), _why_method)
    return RankingResult(outcomes, noise_pct, config.wind_mps, config.speed, config.command,
                         time.monotonic() - started, flights, config.method, config.repeat,
                         saving_sd, method_sd)


def _verdict(m: MapOutcome, runs: list[float], flights: list[FlightResult], lower: bool,
             statuses: tuple[str, str], why_not: Callable[[MapOutcome], str]) -> tuple[str, str]:
    """Status and reason of one comparison: statuses[0] when the candidate's mean flown energy
    is the lower, statuses[1] (and why) when not, or why there is no pair to compare."""
    if not runs:
        return _unflown(flights)
    return (statuses[0], "") if lower else (statuses[1], why_not(m))


def _why_method(m: MapOutcome) -> str:
    return (f"predicted saving {m.predicted_method_saving_pct:.2f} %, flown "
            f"{m.flown_method_saving_pct:.2f} % (noise {m.method_noise_pct:.2f} %)")


def _why(m: MapOutcome) -> str:
    saving, noise = m.predicted_saving_pct, m.saving_noise_pct
    if math.isfinite(noise) and saving < noise:
        return (f"predicted saving {saving:.2f} % is below the noise of the flown difference "
                f"({noise:.2f} %): too small for the flights to tell the routes apart")
    return (f"predicted saving {saving:.2f} %, flown {m.flown_saving_pct:.2f} %: the model "
            "misjudges these routes (see their flown/predicted ratios)")


def noise_text(result: RankingResult) -> str:
    """How the noise of a map's flown difference was obtained (measured, or assumed)."""
    if math.isfinite(result.saving_run_sd_pct):
        return (f"measured from the paired repeats: the sd of one repeat's flown "
                f"difference about its map's mean, pooled over the maps, is {_fmt(result.saving_run_sd_pct)} % "
                f"for SPP against EEPP" + (f" and {_fmt(result.method_run_sd_pct)} % for the two EEPPs"
                                            if math.isfinite(result.method_run_sd_pct) else "")
                + "; a map's mean over n repeats is off by that over sqrt(n)")
    return (f"no map has two paired repeats, so not measured: assumed sqrt(2) x the prediction scatter, "
            f"{_fmt(math.sqrt(2) * result.noise_pct)} %")


def repeats_flown(result: RankingResult) -> str:
    """How many paired SPP/EEPP repeats the decided maps flew: `3` or `2-4`."""
    n = sorted(len(m.saving_runs_pct) for m in result.decided)
    return "0" if not n else str(n[0]) if n[0] == n[-1] else f"{n[0]}-{n[-1]}"


def headline(result: RankingResult) -> list[str]:
    """The study's figures against the targets, as Markdown paragraphs."""
    d, c = result.decided, result.clear_margin
    below = [m for m in d if not m.predicted_saving_pct > m.saving_noise_pct]
    lines = [
        f"Routes planned with the **{result.method}** method; {result.repeat} paired repeat(s) per map asked for, "
        + f"{repeats_flown(result)} flown by both SPP and EEPP"
        + " (a study cut short by its time limit flies repeat by repeat over all maps); each repeat its own "
        f"vehicle seed and wind direction, the same for every route of the map; wind {result.wind_mps:g} m/s, "
        f"{result.speed:g}x real time.",
        "",
        f"Ranking, SPP against EEPP: EEPP's predicted saving confirmed by the flights (mean flown EEPP "
        f"energy below mean flown SPP) on **{_fmt(result.confirmed_pct, 1)} %** of the {len(d)} maps where "
        f"the routes differ (target >= 90 %: {_met(result.confirmed_pct)}). On the {len(c)} maps whose "
        f"predicted saving is above the noise of their flown difference: {_fmt(result.confirmed_clear_pct, 1)} %. "
        + (f"Predicted saving below that noise on {len(below)} map(s): seeds "
           + ", ".join(str(m.seed) for m in below) + "." if below else
           "No map's predicted saving is below that noise."),
        "",
        f"Noise of a flown difference: {noise_text(result)}. Prediction scatter (sd of flown / predicted "
        f"energy over all {sum(f.ok for f in result.flights)} flights, noise plus how the model's error varies "
        f"between routes): {_fmt(result.noise_pct)} %. Status counts: "
        + ", ".join(f"{k} {v}" for k, v in _counts(m.status for m in result.maps).items()) + ".",
        "",
    ]
    if result.method != "optimal":
        return lines
    md, mc, mf = result.method_decided, result.method_clear_margin, result.method_flown_apart
    same = sum(m.method_status == "same route" for m in result.maps)
    lines += [
        f"Method comparison, the default (optimal) EEPP against the paper's EEPP, flown in the same "
        f"repeats: the default spent less on **{_fmt(result.method_lower_pct(mc), 1)} %** of the {len(mc)} maps "
        f"where the two are predicted to differ by more than the flight noise (target >= 90 %: "
        f"{_met(result.method_lower_pct(mc))}); on {_fmt(result.method_lower_pct(md), 1)} % of all {len(md)} "
        f"maps flown with both; on {_fmt(result.method_lower_pct(mf), 1)} % of the {len(mf)} maps whose flown "
        f"difference exceeds the noise. {same} map(s) where the default EEPP is the paper's path were not "
        f"flown twice. Status counts: "
        + ", ".join(f"{k} {v}" for k, v in _counts(m.method_status for m in result.maps if m.method_status).items())
        + ".",
        "",
    ]
    return lines


def _met(pct: float) -> str:
    return "met" if math.isfinite(pct) and pct >= 90.0 else "NOT met"


def ranking_markdown(result: RankingResult) -> str:
    lines = [
        f"# Ranking study: {len(result.decided)} random maps with different routes, {result.method} method, "
        f"wind {result.wind_mps:g} m/s",
        "",
        f"Regenerate: `{result.command}`" if result.command else "",
        "",
        *headline(result),
        "Energies are whole missions (take-off, route, landing); flown figures are means over the "
        "repeats both routes of a comparison flew; the noise is 1 sd of that mean difference.",
        "",
        "| map seed | obstacles | SPP m | EEPP m | predicted SPP Wh | predicted EEPP Wh | predicted saving % | "
        "flown SPP Wh | flown EEPP Wh | flown saving % | noise % | status | why |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for m in result.maps:
        lines.append(
            f"| {m.seed} | {m.obstacles} | {_fmt(m.spp_distance_m, 1)} | {_fmt(m.eepp_distance_m, 1)} | "
            f"{_fmt(m.predicted_spp_wh)} | {_fmt(m.predicted_eepp_wh)} | {_fmt(m.predicted_saving_pct)} | "
            f"{_fmt(m.flown_spp_wh)} | {_fmt(m.flown_eepp_wh)} | {_fmt(m.flown_saving_pct)} | "
            f"{_fmt(m.saving_noise_pct)} | {m.status} | {m.reason} |"
        )
    if result.method == "optimal":
        lines += [
            "", "## The default EEPP against the paper's EEPP", "",
            "| map seed | paper EEPP m | default EEPP m | predicted paper Wh | predicted default Wh | "
            "predicted saving % | flown paper Wh | flown default Wh | flown saving % | noise % | status | why |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for m in result.maps:
            if not m.method_status:
                continue
            lines.append(
                f"| {m.seed} | {_fmt(m.paper_eepp_distance_m, 1)} | {_fmt(m.eepp_distance_m, 1)} | "
                f"{_fmt(m.predicted_paper_eepp_wh)} | {_fmt(m.predicted_eepp_wh)} | "
                f"{_fmt(m.predicted_method_saving_pct)} | {_fmt(m.flown_paper_eepp_wh)} | "
                f"{_fmt(m.flown_method_eepp_wh)} | {_fmt(m.flown_method_saving_pct)} | "
                f"{_fmt(m.method_noise_pct)} | {m.method_status} | {m.method_reason} |"
            )
    lines += ["", "![ranking](ranking.png)", ""]
    return "\n".join(lines)


def _fmt(v: float, digits: int = 2) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"


def _ranking_point(m: MapOutcome) -> tuple[float, float, float]:
    return m.predicted_saving_pct, m.flown_saving_pct, m.saving_noise_pct


def _method_point(m: MapOutcome) -> tuple[float, float, float]:
    return m.predicted_method_saving_pct, m.flown_method_saving_pct, m.method_noise_pct


def save_ranking(result: RankingResult, flights_dir: Path) -> Path:
    """The whole result beside the recordings, to re-render the report without flying."""
    import pickle

    flights_dir.mkdir(parents=True, exist_ok=True)
    path = flights_dir / "ranking.pickle"
    with open(path, "wb") as fh:
        pickle.dump(result, fh)
    return path


def write_ranking(result: RankingResult, out_dir: Path) -> dict[str, Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gcs.experiment.report import _write_json
    from planner.formats.atomic import atomic_write_text, atomic_write_with

    out_dir.mkdir(parents=True, exist_ok=True)
    Point = Callable[[MapOutcome], tuple[float, float, float]]
    panels: list[tuple[str, list[MapOutcome], str, tuple[str, str], Point]] = [
        ("EEPP over SPP", result.decided, "status", ("confirmed", "not confirmed"), _ranking_point)]
    if result.method == "optimal":
        panels.append(("default EEPP over the paper's EEPP", result.method_decided, "method_status",
                       ("default lower", "default not lower"), _method_point))
    fig, axes = plt.subplots(1, len(panels), figsize=(6 * len(panels), 5), squeeze=False)
    for ax, (what, maps, key, statuses, values) in zip(axes[0], panels, strict=True):
        for status, colour in zip(statuses, ("tab:green", "tab:red"), strict=True):
            ms = [m for m in maps if getattr(m, key) == status]
            xyn = np.array([values(m) for m in ms]).reshape(-1, 3)
            ax.errorbar(xyn[:, 0], xyn[:, 1], yerr=xyn[:, 2], fmt="o", color=colour, ms=4, lw=0.8,
                        label=f"{status} ({len(ms)})")
        lim = max([abs(v) for m in maps for v in values(m)[:2] if math.isfinite(v)] + [1.0])
        ax.plot([-lim, lim], [-lim, lim], color="0.6", lw=0.8, label="flown = predicted")
        ax.axhline(0, color="k", lw=0.6)
        ax.axvline(0, color="k", lw=0.6)
        ax.set_xlabel(f"predicted saving of {what} (%)")
        ax.set_ylabel("flown saving (%), bars: noise of the mean (1 sd)")
        ax.set_title(f"{result.method} routes: {what}", fontsize=10)
        ax.legend(fontsize=8)
    fig.tight_layout()
    paths = {"figure": out_dir / "ranking.png", "report": out_dir / "ranking.md", "json": out_dir / "ranking.json"}
    atomic_write_with(paths["figure"], lambda p: fig.savefig(p, dpi=110, format="png"))
    plt.close(fig)
    atomic_write_with(paths["json"], lambda p: _write_json(p, result.summary()))
    atomic_write_text(paths["report"], ranking_markdown(result))
    return paths
