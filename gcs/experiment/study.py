"""The complete study behind docs/results.md, run by `bench/experiment.py --study`.

Parts, each an `eepp experiment` / `eepp calibrate` run written to its own folder:
1. the paper's simulation (no wind) and its experiment day (2 m/s wind), N repeats each;
2. calibration: a "real" vehicle that differs from the nominal profile is flown, the
   profile is calibrated on those recordings, and new flights (other seeds, not fitted on)
   are predicted with the calibrated profile;
3. the ranking study over random maps;
4. the whole app on PX4-SITL-like telemetry (no current, pack voltage only);
5. the default (optimal) routes on the same random maps, with paired repeats: its SPP
   against its EEPP, and its EEPP against the paper's.
Parts 1-4 fly the paper's routes (`--method paper`), as the paper's tables do.
Every number in the Markdown comes from these runs.
"""

from __future__ import annotations

import math
import pickle
import subprocess
from collections.abc import Callable
from dataclasses import dataclass, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from gcs.experiment.calibration import (
    Calibration,
    calibrated_profile_text,
    fit,
    profile_text,
    replace_airframe_values,
    samples_from_series,
    write_profile,
)
from gcs.experiment.ranking import (
    RankingResult,
    headline,
    repeats_flown,
    run_ranking,
    write_ranking,
)
from gcs.experiment.report import (
    comparison_table,
    difference_table,
    energy_error_table,
    phase_table,
    write_report,
)
from gcs.experiment.results import ROUTES, ExperimentResult
from gcs.experiment.runner import ExperimentConfig, run_experiment
from gcs.logs import read_flight
from planner.profile import load_profile

# The "real" vehicle of the calibration part: what a built F450 might really be compared
# with the nominal profile (a less efficient motor/ESC set, a draggier body, more avionics).
REAL_VEHICLE = {"motor_esc_efficiency": 0.66, "drag_area_m2": 0.06, "avionics_power_w": 8.0}


@dataclass
class Study:
    calm: ExperimentResult
    windy: ExperimentResult
    cal_before: ExperimentResult
    calibration: Calibration
    cal_after: ExperimentResult
    ranking: RankingResult
    px4: ExperimentResult
    command: str
    out_dir: Path
    fit_on: list[Path]
    held: list[Path]
    ranking_optimal: RankingResult | None = None  # part 5 (absent from studies before it)


def run_study(
    out_md: Path,
    work_dir: Path,
    *,
    repeat: int = 5,
    maps: int = 30,
    ranking_repeat: int = 3,
    speed: float = 50.0,
    jobs: int = 2,
    command: str = "",
    say: Callable[[str], None] = print,
) -> Study:
    figs = out_md.parent / out_md.stem  # docs/results.md -> docs/results/
    base = ExperimentConfig(method="paper", repeat=repeat, speed=speed, jobs=jobs)

    def experiment(name: str, **changes: Any) -> ExperimentResult:  # ExperimentConfig fields
        cfg = replace(base, out_dir=figs / name, flights_dir=work_dir / name, **changes)
        cfg.command = _command(cfg)
        say(f"{name}: {2 * cfg.repeat} flights")
        result = run_experiment(cfg, lambda f: say(f"  {f.route} {f.repeat}: {'ok' if f.ok else f.error}"))
        write_report(result, cfg.out_dir)
        return result

    calm = experiment("calm", wind_mps=0.0, seed=1)
    windy = experiment("wind2", wind_mps=2.0, seed=2)

    cal_dir = figs / "calibration"
    cal_dir.mkdir(parents=True, exist_ok=True)
    real_path = cal_dir / "f450-real.toml"
    write_profile(real_path, replace_airframe_values(
        profile_text(None), REAL_VEHICLE,
        "the study's 'real' vehicle differs from the nominal profile here (nominal {old})"))
    cal_repeat = max(3, repeat // 2 + 1)
    before = experiment("calibration/before", wind_mps=2.0, seed=3, repeat=cal_repeat, vehicle_profile=real_path)
    recordings = [Path(f.recording) for f in before.flights if f.ok]
    fit_on, held = recordings[: len(recordings) * 2 // 3], recordings[len(recordings) * 2 // 3 :]
    nominal = load_profile()
    calibration = fit(nominal.airframe, [samples_from_series(read_flight(p)) for p in fit_on],
                      [samples_from_series(read_flight(p)) for p in held])
    cal_path = cal_dir / "f450-calibrated.toml"
    write_profile(cal_path, calibrated_profile_text(profile_text(None), calibration, [str(p) for p in fit_on]))
    after = experiment("calibration/after", wind_mps=2.0, seed=4, repeat=cal_repeat,
                       profile=cal_path, vehicle_profile=real_path)

    say(f"ranking: {maps} random maps")
    rcfg = replace(base, repeat=1, wind_mps=2.0, seed=5, out_dir=figs / "ranking", flights_dir=work_dir / "ranking")
    ranking = _ranking(rcfg, maps, say)

    px4 = experiment("px4sitl", wind_mps=0.0, seed=6, repeat=1, battery="px4sitl")
    say(f"ranking with the default method: {maps} random maps, {ranking_repeat} repeats")
    ocfg = replace(rcfg, method="optimal", repeat=ranking_repeat, out_dir=figs / "ranking-optimal",
                   flights_dir=work_dir / "ranking-optimal")
    optimal = _ranking(ocfg, maps, say)
    study = Study(calm, windy, before, calibration, after, ranking, px4, command, figs, fit_on, held, optimal)
    with open(work_dir / "study.pickle", "wb") as fh:  # to re-render the page without flying
        pickle.dump(study, fh)
    render(study, out_md)
    return study


def _ranking(cfg: ExperimentConfig, maps: int, say: Callable[[str], None]) -> RankingResult:
    cfg.command = (f"eepp experiment --random-maps {maps} --method {cfg.method} --repeat {cfg.repeat} "
                   f"--wind {cfg.wind_mps:g} --seed {cfg.seed} --speed {cfg.speed:g} --jobs {cfg.jobs} --out {cfg.out_dir}")
    result = run_ranking(cfg, maps, 1, say)
    write_ranking(result, cfg.out_dir)
    return result


def render(study: Study, out_md: Path) -> None:
    out_md.write_text(results_markdown(study, study.fit_on, study.held))


def _command(cfg: ExperimentConfig) -> str:
    parts = [f"eepp experiment --map {cfg.map} --method {cfg.method} --repeat {cfg.repeat} --wind {cfg.wind_mps:g}",
             f"--seed {cfg.seed} --speed {cfg.speed:g} --jobs {cfg.jobs}"]
    if cfg.profile:
        parts.append(f"--profile {cfg.profile}")
    if cfg.vehicle_profile:
        parts.append(f"--vehicle-profile {cfg.vehicle_profile}")
    if cfg.battery != "model":
        parts.append(f"--battery {cfg.battery}")
    parts.append(f"--out {cfg.out_dir}")
    return " ".join(parts)


def _f(v: float, digits: int = 2) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"


def _rel(path: Path, root: Path) -> str:
    try:
        return str(path.relative_to(root))
    except ValueError:
        return str(path)


def _git_revision() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=5)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _worst_physics(result: ExperimentResult) -> float:
    errs = [result.model_error_pct(r, "physics") for r in ROUTES]
    return max(max(abs(e.min), abs(e.max)) for e in errs)


def results_markdown(s: Study, fit_on: list[Path], held: list[Path]) -> str:
    root = s.out_dir.parent
    d = s.out_dir.name
    lines = [
        "# Results: the paper's experiment in simulation",
        "",
        "Every number and figure on this page was produced by one command (about 20-30 minutes "
        "on 2 cores; each flight is a real MAVLink session with the built-in vehicle, at "
        f"{s.calm.speed:g}x real time):",
        "",
        f"    {s.command}",
        "",
        f"Generated {datetime.now(UTC).strftime('%Y-%m-%d %H:%M UTC')} at revision {_git_revision()}. "
        "Each part below also names the `eepp` command that repeats it alone. Flown figures are "
        "mean ± sample standard deviation over the repeats; each repeat has its own vehicle "
        "seed and wind direction, the same for SPP and EEPP.",
        "",
        *_summary(s),
        "How a flight is made: the planner plans SPP and EEPP on the demo map (`planner/data/maps/demo.geojson`); "
        "each route becomes a mission (take off to 30 m, the route at up to 5 m/s, land at the goal); "
        "the built-in vehicle (`python -m sitl`, its own process) is started; the mission is "
        "uploaded and flown through `MavsdkLink` with the live estimator, every frame recorded "
        "to a .tlog; the recording is then analysed like `eepp analyze` does (per-cell EKF SOC, "
        "SOP). Flown energy is the recorded pack voltage × current integrated from arming to "
        "disarming; the vehicle's own ground truth is shown beside it as a check.",
        "",
    ]
    for title, res in (
        ("## 1. Simulation without wind (cf. paper tables 2 and 3, figures 13 and 14)", s.calm),
        ("## 2. With 2 m/s wind, the paper's experiment day (cf. paper tables 4 and 5, figures 15-17)", s.windy),
    ):
        sub = _rel(res_dir(s, res), root)
        lines += [
            title, "", f"`{res.command}` — full report: [{sub}/report.md]({sub}/report.md)", "",
            comparison_table(res), "", difference_table(res), "",
            f"![trajectories]({sub}/trajectories.png)", "",
            f"![current and voltage]({sub}/current_voltage.png)", "",
            f"![SOC and SOP]({sub}/soc_sop.png)", "",
            f"![differences]({sub}/difference_pct.png)", "",
        ]
    lines += [
        "## 3. Energy prediction against flight",
        "",
        "Target for the `physics` model: within ±10 % of the flown energy on every route. The "
        "paper's own model was 61 % low in its simulation and 44 % low in its flight.",
        "",
        "Without wind:", "", energy_error_table(s.calm), "",
        "With 2 m/s wind:", "", energy_error_table(s.windy), "",
        f"Worst single-flight error of the physics model: {_f(_worst_physics(s.calm), 1)} % (no wind), "
        f"{_f(_worst_physics(s.windy), 1)} % (2 m/s wind).",
        "",
        "Where the error comes from (2 m/s wind), phase by phase:", "", phase_table(s.windy), "",
        f"![energy]({_rel(res_dir(s, s.windy), root)}/energy_prediction.png)", "",
        "## 4. Calibration (`eepp calibrate`)",
        "",
        "The vehicle flown here is not the nominal profile: its airframe has "
        + ", ".join(f"{k} = {v:g}" for k, v in REAL_VEHICLE.items())
        + f" ([{d}/calibration/f450-real.toml]({d}/calibration/f450-real.toml)). It was flown "
        f"{len(s.cal_before.flights)} times (wind 2 m/s, seed 3) with predictions from the nominal profile; "
        f"the profile was calibrated on {len(fit_on)} of those recordings (the other {len(held)} held out), "
        f"written to [{d}/calibration/f450-calibrated.toml]({d}/calibration/f450-calibrated.toml), and the "
        f"calibrated profile then planned and predicted {len(s.cal_after.flights)} new flights (seed 4) "
        "that the fit never saw.",
        "",
        f"    {s.cal_before.command}",
        "    eepp calibrate RECORDINGS... --holdout RECORDING... --out f450-calibrated.toml",
        f"    {s.cal_after.command}",
        "",
        "| coefficient | nominal | calibrated | the real vehicle |",
        "|---|---|---|---|",
    ]
    for name, v in s.calibration.coefficients().items():
        real = REAL_VEHICLE.get(name, getattr(s.calibration.before, name))
        lines.append(f"| {name} | {v['before']:.4g} | {v['after']:.4g} | {real:.4g} |")
    lines += [
        "",
        "Power model along the held-out recordings (the flown trajectory, measured V × I):",
        "",
        "| recording | flown Wh | nominal Wh | nominal error % | calibrated Wh | calibrated error % | power RMSE nominal → calibrated (W) |",
        "|---|---|---|---|---|---|---|",
    ]
    for b, a in zip(s.calibration.holdout_before, s.calibration.holdout_after, strict=True):
        lines.append(
            f"| {'/'.join(Path(b.source).parts[-2:])} | {_f(b.measured_energy_wh)} | {_f(b.model_energy_wh)} | "
            f"{_f(b.energy_error_pct, 1)} | {_f(a.model_energy_wh)} | {_f(a.energy_error_pct, 1)} | "
            f"{_f(b.power_rmse_w, 1)} → {_f(a.power_rmse_w, 1)} |"
        )
    lines += ["", "Whole-mission prediction against flight, before (nominal profile) and after (calibrated, new flights):", ""]
    lines += ["| route | model | nominal: error % | calibrated: error % |", "|---|---|---|---|"]
    for route in ROUTES:
        for model in ("physics", "paper"):
            lines.append(f"| {route.upper()} | {model} | {s.cal_before.model_error_pct(route, model).text(1)} | "
                         f"{s.cal_after.model_error_pct(route, model).text(1)} |")
    lines += ["", "Route phase only (cruise altitude), physics model:", "",
              "| route | nominal: predicted / flown Wh | calibrated: predicted / flown Wh |", "|---|---|---|"]
    for route in ROUTES:
        cells = []
        for res in (s.cal_before, s.cal_after):
            pe = res.predictions[route].phases.get("route", (math.nan, math.nan))[1]
            cells.append(f"{_f(pe)} / {res.flown_phase(route, 'route', 1).text()}")
        lines.append(f"| {route.upper()} | {cells[0]} | {cells[1]} |")
    r = s.ranking
    rsub = f"{d}/ranking"
    lines += [
        "",
        "## 5. Ranking over random maps (paper routes)",
        "",
        f"`{r.command}` — full table: [{rsub}/ranking.md]({rsub}/ranking.md)",
        "",
        f"Seeded random maps (10-16 random polygon obstacles in a 220 m × 140 m area, takeoff "
        "west, landing east; `gcs/experiment/maps.py`) were drawn until "
        f"{len(r.decided) + sum(m.status == 'flight failed' for m in r.maps)} had different SPP and EEPP routes "
        f"({len(r.maps)} drawn); on each, both routes were flown once under the same "
        f"conditions (2 m/s wind). EEPP's predicted saving over SPP was confirmed by the flights on "
        f"**{_f(r.confirmed_pct, 1)} %** of the {len(r.decided)} maps where the two routes differ "
        "(target ≥ 90 %). Status counts: "
        + ", ".join(f"{k}: {v}" for k, v in r.summary()["status_counts"].items())
        + f". Prediction scatter (sd of flown / predicted energy over all flights: flight-to-flight "
        f"noise plus how the model's error varies between routes): {_f(r.noise_pct, 2)} %. "
        f"On the {len(r.clear_margin)} maps whose predicted saving exceeds the scatter of a flown "
        f"difference (√2 × that, {_f(math.sqrt(2) * r.noise_pct, 2)} %) the saving was confirmed on "
        f"{_f(r.confirmed_clear_pct, 1)} %.",
        "",
    ]
    failures = [m for m in r.maps if m.status not in ("confirmed", "same route")]
    if failures:
        lines += ["Not confirmed or not flown, and why:", "", "| map seed | predicted saving % | flown saving % | status | why |", "|---|---|---|---|---|"]
        for m in failures:
            lines.append(f"| {m.seed} | {_f(m.predicted_saving_pct)} | {_f(m.flown_saving_pct)} | {m.status} | {m.reason} |")
        lines.append("")
    lines += [f"![ranking]({rsub}/ranking.png)", ""]
    if s.ranking_optimal is not None:
        lines += optimal_ranking_section(s.ranking_optimal, f"{d}/ranking-optimal")
    p = s.px4
    psub = _rel(res_dir(s, p), root)
    lines += [
        "## 6. PX4-SITL-like telemetry",
        "",
        f"`{p.command}` — [{psub}/report.md]({psub}/report.md)",
        "",
        "The built-in vehicle sending exactly what PX4 SITL sends (no current, the pack voltage in "
        "cell slot 0, 0.5 Hz BATTERY_STATUS; see [px4.md](px4.md)). The same app path flies and "
        "analyses it; the figures that need a current sensor are reported as not available rather "
        "than invented. PX4 SITL's battery is a timer (a linear voltage drop while armed), not a "
        "pack: the voltage-only SOC follows that voltage, so it is not comparable with the pack "
        "model's SOC in the last column (shown only to make the point):",
        "",
        "| route | completed | current measured | pack voltage only | SOC left, from the voltage (%) | pack model SOC (%) | energy (Wh) |",
        "|---|---|---|---|---|---|---|",
    ]
    for f in p.flights:
        lines.append(f"| {f.route.upper()} | {f.ok} | {f.current_measured} | {f.pack_voltage_only} | "
                     f"{_f(f.soc_left_pct, 1)} | {_f(f.soc_left_truth_pct, 1)} | {_f(f.energy_wh)} |")
    lines += ["", "## 7. Against the paper", "", _paper_table(s.calm, s.windy), ""]
    return "\n".join(lines)


def optimal_ranking_section(r: RankingResult, rsub: str) -> list[str]:
    """Section 5b: the default method's routes flown on the random maps, with paired repeats."""
    lines = [
        "## 5b. The default (optimal) routes on the same random maps, paired repeats",
        "",
        f"`{r.command}` — full tables: [{rsub}/ranking.md]({rsub}/ranking.md)",
        "",
        "The same seeded maps and wind; on each, three routes flown in every repeat under the same "
        "conditions: the default method's SPP and EEPP and the paper's EEPP (`paper_eepp`, the roadmap "
        "route the default method compared against). Each repeat has its own vehicle seed and wind "
        "direction. A map's saving is confirmed when its mean flown EEPP energy is below its mean "
        "flown SPP energy over the repeats both flew.",
        "",
        *headline(r),
    ]
    below = [m for m in r.decided if not m.predicted_saving_pct > m.saving_noise_pct]
    below += [m for m in r.method_decided if not abs(m.predicted_method_saving_pct) > m.method_noise_pct]
    failed = [m for m in r.maps if m.status not in ("confirmed", "same route")
              or m.method_status not in ("default lower", "same route")]
    if failed or below:
        lines += ["Maps not confirmed, not flown, or whose predicted difference is below the flight noise:", "",
                  "| map seed | SPP-EEPP predicted / flown % | noise % | status | default-paper predicted / flown % | "
                  "noise % | status | why |", "|---|---|---|---|---|---|---|---|"]
        for m in sorted({m.seed: m for m in failed + below}.values(), key=lambda m: m.seed):
            lines.append(
                f"| {m.seed} | {_f(m.predicted_saving_pct)} / {_f(m.flown_saving_pct)} | {_f(m.saving_noise_pct)} | "
                f"{m.status} | {_f(m.predicted_method_saving_pct)} / {_f(m.flown_method_saving_pct)} | "
                f"{_f(m.method_noise_pct)} | {m.method_status} | {'; '.join(dict.fromkeys(x for x in (m.reason, m.method_reason) if x))} |")
        lines.append("")
    return [*lines, f"![ranking, default method]({rsub}/ranking.png)", ""]


def _summary(s: Study) -> list[str]:
    """The headline figures against the issue's targets, computed from the runs."""
    worst = max(_worst_physics(s.calm), _worst_physics(s.windy))
    r = s.ranking
    noise = [100.0 * s.windy.flown(route, "energy_wh").sd / s.windy.flown(route, "energy_wh").mean
             for route in ROUTES]
    before = max(abs(s.cal_before.model_error_pct(route, "physics").mean) for route in ROUTES)
    after = max(abs(s.cal_after.model_error_pct(route, "physics").mean) for route in ROUTES)
    paper = [s.calm.model_error_pct(route, "paper").mean for route in ROUTES]
    planned = [m for m in r.maps if math.isfinite(m.predicted_spp_wh)]
    never_more = all(m.predicted_eepp_wh <= m.predicted_spp_wh + 1e-9 for m in planned) and (
        s.calm.predictions["eepp"].mission_energy_wh <= s.calm.predictions["spp"].mission_energy_wh)
    failed = [m.predicted_saving_pct for m in r.decided if m.status != "confirmed"]
    ok = sum(f.ok for res in (s.calm, s.windy, s.cal_before, s.cal_after, s.px4) for f in res.flights)
    ok += sum(f.ok for f in r.flights)
    total = sum(len(res.flights) for res in (s.calm, s.windy, s.cal_before, s.cal_after, s.px4)) + len(r.flights)
    return [
        "## Summary",
        "",
        f"- Flights: {ok} of {total} completed.",
        f"- Energy prediction, `physics` model: worst single flight {_f(worst, 1)} % off the flown "
        f"energy (target ±10 %: {'met' if worst <= 10.0 else 'NOT met'}). The paper's model, compared as "
        f"the paper did, is {_f(-max(paper), 0)} to {_f(-min(paper), 0)} % low (the paper found its model "
        "61 % low in simulation).",
        f"- Calibration: on a vehicle that differs from the profile, the mission prediction's worst mean "
        f"error went from {_f(before, 1)} % (nominal) to {_f(after, 1)} % (calibrated, on flights not fitted on).",
        f"- EEPP predicted to cost no more than SPP on the demo map and on all {len(planned)} planned "
        f"random maps: {'yes' if never_more else 'NO'}. Demo map: "
        f"{_f(s.calm.predicted_difference_pct('mission_energy_wh'), 1)} % predicted saving, "
        f"{s.calm.flown_difference_pct('energy_wh').text(1)} % flown.",
        f"- Ranking over {len(r.decided)} random maps where the routes differ: EEPP's saving confirmed on "
        f"{_f(r.confirmed_pct, 1)} % (target ≥ 90 %: {'met' if r.confirmed_pct >= 90.0 else 'NOT met'}); "
        f"on the {len(r.clear_margin)} maps whose predicted saving is above the scatter of a flown "
        f"difference, {_f(r.confirmed_clear_pct, 1)} %."
        + (f" Every failure had a predicted saving of at most {_f(max(failed), 2)} %." if failed else ""),
        f"- Flight-to-flight noise of one route over repeats (2 m/s wind): {_f(min(noise), 1)}-{_f(max(noise), 1)} % "
        "of its energy (sd / mean).",
        *_optimal_summary(s.ranking_optimal),
        "",
    ]


def _optimal_summary(r: RankingResult | None) -> list[str]:
    if r is None:
        return []
    mc = r.method_clear_margin
    return [
        f"- Default (optimal) routes, {repeats_flown(r)} paired repeats on each of {len(r.decided)} random maps: EEPP's saving "
        f"over SPP confirmed on {_f(r.confirmed_pct, 1)} % (target ≥ 90 %: "
        f"{'met' if r.confirmed_pct >= 90.0 else 'NOT met'}); the default EEPP spent less than the paper's "
        f"EEPP on {_f(r.method_lower_pct(mc), 1)} % of the {len(mc)} maps where they are predicted to differ "
        f"by more than the flight noise (target ≥ 90 %: {'met' if r.method_lower_pct(mc) >= 90.0 else 'NOT met'}).",
    ]


def res_dir(s: Study, res: ExperimentResult) -> Path:
    for name, r in (("calm", s.calm), ("wind2", s.windy), ("px4sitl", s.px4),
                    ("calibration/before", s.cal_before), ("calibration/after", s.cal_after)):
        if r is res:
            return s.out_dir / name
    return s.out_dir


def _paper_table(calm: ExperimentResult, windy: ExperimentResult) -> str:
    """The paper's reported figures (section 6, tables 2 and 4) beside ours."""
    # (figure, paper simulation, paper experiment, ours from one experiment)
    rows: list[tuple[str, str, str, Callable[[ExperimentResult], str]]] = [
        ("SPP distance (m)", "204.63 / 193.30", "205.75 / 174.11",
         lambda r: f"{_f(r.predictions['spp'].distance_m, 1)} / {r.flown('spp', 'distance_m').text(1)}"),
        ("EEPP distance (m)", "208.76 / 201.08", "212.17 / 183.64",
         lambda r: f"{_f(r.predictions['eepp'].distance_m, 1)} / {r.flown('eepp', 'distance_m').text(1)}"),
        ("SPP UEC predicted / flown (Wh)", "4.47 / 11.54", "4.47 / 7.94",
         lambda r: f"{_f(r.predictions['spp'].mission_energy_wh)} / {r.flown('spp', 'energy_wh').text()}"),
        ("EEPP UEC predicted / flown (Wh)", "5.71 / 11.99", "5.71 / 7.41",
         lambda r: f"{_f(r.predictions['eepp'].mission_energy_wh)} / {r.flown('eepp', 'energy_wh').text()}"),
        ("SOC left SPP / EEPP (%)", "72.00 / 70.80", "83.73 / 84.53",
         lambda r: f"{r.flown('spp', 'soc_left_pct').text(1)} / {r.flown('eepp', 'soc_left_pct').text(1)}"),
        ("SOP peak SPP / EEPP (W)", "566.20 / 543.47", "448.85 / 498.37",
         lambda r: f"{r.flown('spp', 'sop_peak_w').text(0)} / {r.flown('eepp', 'sop_peak_w').text(0)}"),
        ("(SPP-EEPP)/SPP flown UEC (%)", "-3.90", "6.68",
         lambda r: r.flown_difference_pct("energy_wh").text()),
        ("planning time SPP / EEPP (s)", "11.51 / 20.34 (MATLAB, i5-4590)", "same",
         lambda r: f"{_f(r.predictions['spp'].plan_time_s, 3)} / {_f(r.predictions['eepp'].plan_time_s, 3)}"),
    ]
    lines = ["| figure | paper, simulation | paper, experiment | ours, no wind | ours, 2 m/s wind |",
             "|---|---|---|---|---|"]
    for label, ps, pe, ours in rows:
        lines.append(f"| {label} | {ps} | {pe} | {ours(calm)} | {ours(windy)} |")
    return "\n".join(lines)
