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
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gcs.errors import UserError
from gcs.experiment.maps import random_map, to_obstacle_map
from gcs.experiment.planning import PlannedExperiment, plan_map
from gcs.experiment.results import ROUTES, FlightResult
from gcs.experiment.runner import ExperimentConfig, make_jobs, run_jobs
from planner.errors import PlanError
from planner.profile import load_profile

SAME_ROUTE_M = 0.5  # routes whose vertices differ by less than this are the same path


@dataclass
class MapOutcome:
    seed: int
    obstacles: int
    spp_distance_m: float = math.nan
    eepp_distance_m: float = math.nan
    predicted_spp_wh: float = math.nan
    predicted_eepp_wh: float = math.nan
    flown_spp_wh: float = math.nan
    flown_eepp_wh: float = math.nan
    same_route: bool = False
    status: str = ""  # confirmed | not confirmed | same route | plan failed | flight failed
    reason: str = ""

    @property
    def predicted_saving_pct(self) -> float:
        return 100.0 * (self.predicted_spp_wh - self.predicted_eepp_wh) / self.predicted_spp_wh

    @property
    def flown_saving_pct(self) -> float:
        return 100.0 * (self.flown_spp_wh - self.flown_eepp_wh) / self.flown_spp_wh

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["predicted_saving_pct"] = self.predicted_saving_pct
        d["flown_saving_pct"] = self.flown_saving_pct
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

    @property
    def decided(self) -> list[MapOutcome]:
        return [m for m in self.maps if m.status in ("confirmed", "not confirmed")]

    @property
    def confirmed_pct(self) -> float:
        d = self.decided
        return 100.0 * sum(m.status == "confirmed" for m in d) / len(d) if d else math.nan

    @property
    def clear_margin(self) -> list[MapOutcome]:
        """Decided maps whose predicted saving is above the scatter of a flown difference."""
        noise = math.sqrt(2.0) * self.noise_pct
        return [m for m in self.decided if math.isfinite(noise) and m.predicted_saving_pct > noise]

    @property
    def confirmed_clear_pct(self) -> float:
        d = self.clear_margin
        return 100.0 * sum(m.status == "confirmed" for m in d) / len(d) if d else math.nan

    def summary(self) -> dict[str, Any]:
        counts: dict[str, int] = {}
        for m in self.maps:
            counts[m.status] = counts.get(m.status, 0) + 1
        return {
            "maps": len(self.maps),
            "decided_maps": len(self.decided),
            "confirmed_pct": self.confirmed_pct,
            "clear_margin_maps": len(self.clear_margin),
            "confirmed_clear_margin_pct": self.confirmed_clear_pct,
            "status_counts": counts,
            "prediction_scatter_pct": self.noise_pct,
            "wind_mps": self.wind_mps,
            "speed": self.speed,
            "wall_time_s": self.wall_s,
            "command": self.command,
            "map_list": [m.as_dict() for m in self.maps],
        }


def _same_route(planned: PlannedExperiment) -> bool:
    a = np.asarray(planned.predictions["spp"].xy_m)
    b = np.asarray(planned.predictions["eepp"].xy_m)
    return a.shape == b.shape and float(np.abs(a - b).max()) < SAME_ROUTE_M


def run_ranking(
    config: ExperimentConfig,
    n_maps: int,
    first_seed: int = 1,
    progress: Callable[[str], None] | None = None,
) -> RankingResult:
    """Fly `n_maps` random maps on which EEPP and SPP differ, `config.repeat` times each.

    Seeds are drawn from `first_seed` on; maps where both routes are the same path (nothing
    to confirm) or that cannot be planned are listed but do not count, up to 10 x n_maps seeds.
    """
    config.check()
    if n_maps < 1:
        raise UserError(f"--random-maps must be at least 1 (got {n_maps})")
    started = time.monotonic()
    profile = load_profile(config.profile)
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
            planned = plan_map(to_obstacle_map(rmap), profile, rmap.name)
        except PlanError as exc:
            outcome.status, outcome.reason = "plan failed", str(exc)
            continue
        outcome.spp_distance_m = planned.predictions["spp"].distance_m
        outcome.eepp_distance_m = planned.predictions["eepp"].distance_m
        outcome.predicted_spp_wh = planned.predictions["spp"].mission_energy_wh
        outcome.predicted_eepp_wh = planned.predictions["eepp"].mission_energy_wh
        if _same_route(planned):
            outcome.same_route = True
            outcome.status, outcome.reason = "same route", "EEPP and SPP are the same path: no saving to confirm"
            continue
        planned_maps[seed] = planned
        map_config = ExperimentConfig(**{**config.__dict__, "seed": config.seed + seed})
        new = make_jobs(map_config, planned, tag=f"map{seed:03d}-")
        jobs += new
        job_maps += [seed] * len(new)
    if progress:
        progress(f"planned {len(outcomes)} maps ({len(planned_maps)} with different routes), {len(jobs)} flights to fly")
    done = [0]

    def tick(f: FlightResult) -> None:
        done[0] += 1
        if progress:
            progress(f"flight {done[0]}/{len(jobs)}: {f.route} {'ok' if f.ok else f.error}")

    flights = run_jobs(jobs, config.jobs, tick)
    by_map: dict[int, list[FlightResult]] = {}
    for seed, flight in zip(job_maps, flights, strict=True):
        by_map.setdefault(seed, []).append(flight)
    ratios = []
    for seed, planned in planned_maps.items():
        for f in by_map.get(seed, []):
            if f.ok and math.isfinite(f.energy_wh):
                ratios.append(f.energy_wh / planned.predictions[f.route].mission_energy_wh)
    noise_pct = 100.0 * float(np.std(ratios, ddof=1)) if len(ratios) > 2 else math.nan
    for outcome in outcomes:
        if outcome.seed not in planned_maps:
            continue
        got = {r: [f for f in by_map.get(outcome.seed, []) if f.route == r and f.ok] for r in ROUTES}
        if not got["spp"] or not got["eepp"]:
            failed = [f.error for f in by_map.get(outcome.seed, []) if not f.ok]
            outcome.status, outcome.reason = "flight failed", "; ".join(failed)[:200]
            continue
        outcome.flown_spp_wh = float(np.mean([f.energy_wh for f in got["spp"]]))
        outcome.flown_eepp_wh = float(np.mean([f.energy_wh for f in got["eepp"]]))
        if outcome.flown_eepp_wh < outcome.flown_spp_wh:
            outcome.status = "confirmed"
        else:
            outcome.status = "not confirmed"
            outcome.reason = _why(outcome, noise_pct)
    return RankingResult(outcomes, noise_pct, config.wind_mps, config.speed, config.command,
                         time.monotonic() - started, flights)


def _why(m: MapOutcome, noise_pct: float) -> str:
    saving = m.predicted_saving_pct
    # Two flights each off by `noise_pct` (1 sd): their difference is off by sqrt(2) times it.
    noise = math.sqrt(2.0) * noise_pct
    if math.isfinite(noise) and saving < noise:
        return (f"predicted saving {saving:.2f} % is below the scatter of a flown difference "
                f"({noise:.2f} %): too small for the flights to tell the routes apart")
    return (f"predicted saving {saving:.2f} %, flown {m.flown_saving_pct:.2f} %: the model "
            "misjudges these routes (see their flown/predicted ratios)")


def ranking_markdown(result: RankingResult) -> str:
    s = result.summary()
    lines = [
        f"# Ranking study: {len(result.decided)} random maps with different routes, wind {result.wind_mps:g} m/s",
        "",
        f"Regenerate: `{result.command}`" if result.command else "",
        "",
        f"EEPP's predicted saving over SPP confirmed by the flights on "
        f"**{_fmt(result.confirmed_pct, 1)} %** of the {len(result.decided)} maps where the routes differ "
        f"(target >= 90 %). Prediction scatter (sd of flown/predicted energy over all "
        f"flights): {_fmt(result.noise_pct, 2)} %; on the {len(result.clear_margin)} maps whose "
        f"predicted saving exceeds the scatter of a flown difference ({_fmt(math.sqrt(2) * result.noise_pct, 2)} %), "
        f"confirmed on {_fmt(result.confirmed_clear_pct, 1)} %. Status counts: "
        + ", ".join(f"{k} {v}" for k, v in s["status_counts"].items()) + ".",
        "",
        "| map seed | obstacles | SPP m | EEPP m | predicted SPP Wh | predicted EEPP Wh | predicted saving % | flown SPP Wh | flown EEPP Wh | flown saving % | status | why |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for m in result.maps:
        lines.append(
            f"| {m.seed} | {m.obstacles} | {_fmt(m.spp_distance_m, 1)} | {_fmt(m.eepp_distance_m, 1)} | "
            f"{_fmt(m.predicted_spp_wh)} | {_fmt(m.predicted_eepp_wh)} | {_fmt(m.predicted_saving_pct)} | "
            f"{_fmt(m.flown_spp_wh)} | {_fmt(m.flown_eepp_wh)} | {_fmt(m.flown_saving_pct)} | {m.status} | {m.reason} |"
        )
    lines += ["", "![ranking](ranking.png)", ""]
    return "\n".join(lines)


def _fmt(v: float, digits: int = 2) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"


def write_ranking(result: RankingResult, out_dir: Path) -> dict[str, Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gcs.experiment.report import _write_json
    from planner.formats.atomic import atomic_write_text, atomic_write_with

    out_dir.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6, 5))
    decided = result.decided
    for status, colour in (("confirmed", "tab:green"), ("not confirmed", "tab:red")):
        ms = [m for m in decided if m.status == status]
        ax.scatter([m.predicted_saving_pct for m in ms], [m.flown_saving_pct for m in ms],
                   color=colour, label=f"{status} ({len(ms)})")
    lim = max([abs(m.predicted_saving_pct) for m in decided] + [abs(m.flown_saving_pct) for m in decided] + [1.0])
    ax.plot([-lim, lim], [-lim, lim], color="0.6", lw=0.8, label="flown = predicted")
    ax.axhline(0, color="k", lw=0.6)
    ax.axvline(0, color="k", lw=0.6)
    ax.set_xlabel("predicted saving of EEPP over SPP (%)")
    ax.set_ylabel("flown saving (%)")
    ax.set_title("Ranking: predicted against flown saving per map")
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths = {"figure": out_dir / "ranking.png", "report": out_dir / "ranking.md", "json": out_dir / "ranking.json"}
    atomic_write_with(paths["figure"], lambda p: fig.savefig(p, dpi=110, format="png"))
    plt.close(fig)
    atomic_write_with(paths["json"], lambda p: _write_json(p, result.summary()))
    atomic_write_text(paths["report"], ranking_markdown(result))
    return paths
