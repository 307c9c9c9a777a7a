"""The seeded point-of-no-return study FLOWN on the built-in vehicle (issue 15's target).

bench/decision.py's study steps our battery plant through the planner's power model; this
flies the same cases (its STUDY and, with --unseen, UNSEEN lists) on the built-in vehicle
(`python -m sitl`: PX4-like control, corners, accelerations, WIND_COV, the MAVLink path),
through the flight driver over MavsdkLink as `eepp fly --override-no-go [--auto-return]
--wind W` does: the same long mission (tests/decision/sim.py `long_mission`, 1.1 km between
three obstacles, its map given to the decision), the vehicle started with the case's
--seed, --initial-soc, --wind, --weak-cell, --noise cell_v=0.005 and a --truth CSV. Twice
per case: with auto-return, and without (the mission flown on; the vehicle's own battery
failsafe may land it).

Per flight: where the first warning came (`should_return` or crossed: metres along the
mission, item, vehicle time), the outcome, the reserve fixed at take-off
(FlightDecision.reserve_j) and the energy left at landing by the vehicle's OWN truth. The
truth CSV has the cells' true SOCs and the power drawn each battery step, not the RC
voltages, so the plant is rebuilt from what the vehicle was started with (`Pack(spec,
seed, initial_soc)` and the weak cell, as sitl/powertrain.py builds it) and stepped with
the truth's own power rows; its SOCs are checked against the truth's (`soc_replay_err`),
and its state at the disarm is priced as bench/decision.py prices the plant
(tests/decision/sim.py `truth_usable_j`: gcs.decision.usable.discharge_energy to the
floor, at the power the reserve was fixed at).

"Point (flown out)": the flight without acting, its true pack state where it passed each
15 m sample, and from there the plant flown home along the re-planned path by the
simulation (sim.py `path_legs`, the case's mean wind); the last sample that lands with the
reserve. A reference, not a flight home: no stop, no upload, no gusts on the way back.

The vehicle's battery plant is our own model, the equivalent circuit the EKF uses: this
checks the decision in real flights, not the battery model against a real pack.

Usage: nice -n 10 python bench/decision_flown.py [--unseen] [--only N,...] [--jobs 2]
[--speed 10]. Table first, one JSON object last.

At 20x on the shared 2-core machine the flight driver fell behind the vehicle (8 PNR
updates in a 268 s flight; the auto-return flight landed at the mission's end, 1048 m from
home, with nothing usable left); 10x, as the tests fly, kept about one update per vehicle
second (`pnr_updates_per_s`).
"""

from __future__ import annotations

import argparse
import asyncio
import copy
import csv
import functools
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from battery.pack import Pack, PackSpec  # noqa: E402
from bench.decision import STUDY, UNSEEN  # noqa: E402
from gcs.decision.live import FlightDecision  # noqa: E402
from gcs.decision.needed import Wind  # noqa: E402
from gcs.decision.pnr import PnrPlanner, PnrStatus  # noqa: E402
from gcs.decision.usable import CellStates  # noqa: E402
from gcs.output import format_table, print_json  # noqa: E402
from tests.decision.sim import fly, long_mission, path_legs, truth_usable_j  # noqa: E402

NOISE = "cell_v=0.005"
RESERVE_PCT = 20.0


@dataclass(frozen=True)
class Case:
    set: str
    name: str
    wind: Wind
    soc0: float
    seed: int
    weak: tuple[int, float, float] | None

    def sitl_args(self, truth: Path) -> list[str]:
        args = ["--seed", str(self.seed), "--initial-soc", f"{self.soc0:g}", "--noise", NOISE,
                "--truth", str(truth)]
        if self.wind.speed_mps:
            args += ["--wind", f"{self.wind.speed_mps:g},{self.wind.from_deg or 0.0:g}"]
        if self.weak is not None:
            args += ["--weak-cell", ":".join(f"{v:g}" for v in self.weak)]
        return args

    def user_wind(self) -> str:
        return "-" if not self.wind.speed_mps else f"{self.wind.speed_mps:g},{self.wind.from_deg or 0.0:g}"


class WatchedDecision(FlightDecision):
    """The decision `eepp fly` builds, keeping each per-second verdict with its vehicle time."""

    ticks: list[tuple[float, int | None, PnrStatus]]
    priced_at_w: list[float]  # the power each tick's usable energy was taken at (the wind's mission mean)
    worn_at_s: float | None  # vehicle time of the first tick with a worn cell (its whole doubt in the bound)

    def tick(self, t_s: float, position: tuple[float, float, float], mission_current: int | None,
             estimator: Any, wind_estimate: Any = None) -> PnrStatus | None:
        st = super().tick(t_s, position, mission_current, estimator, wind_estimate)
        if st is not None:
            self.ticks.append((t_s, mission_current, st))
            self.priced_at_w.append(float(self.planner.power_w))
            if self.worn_at_s is None and any(c is not None for c in CellStates.from_estimator(estimator).doubt):
                self.worn_at_s = t_s
        return st


@functools.cache
def _mission() -> tuple[Any, Any, Any, PackSpec]:
    return long_mission()


@dataclass
class Flight:
    case: Case
    auto_return: bool
    outcome: str = ""
    go: bool | None = None
    warned_at_m: float | None = None
    warned_item: int | None = None
    warned_t_s: float | None = None  # vehicle time from take-off
    warned_tick: int | None = None  # its index in the decision's ticks
    ticks: int = 0
    airborne_s: float = 0.0
    reserve_j: float = float("nan")
    reserve_power_w: float = float("nan")
    landed_left_j: float = float("nan")
    landed_from_home_m: float = float("nan")
    soc_replay_err: float = float("nan")
    point_flown_out_m: float | None = None
    returned_by: str = "-"  # "way home" (the re-planned path uploaded) or "RTL" (the vehicle's own)
    max_alt_after_warning_m: float | None = None
    turnaround_s: float | None = None  # vehicle s from the return command to the way home's start
    turnaround_priced_s: tuple[float, float] | None = None  # learnt from the link (min, max over samples)
    stop_s: float | None = None  # of the turn-around: from the return command to stopped (or the driver's bound)
    wall_s: float = 0.0
    error: str = ""
    # where a return's shortfall comes from, at the warning acted on (J): the decision's
    # figures against the vehicle's truth (see `_warning_budget`)
    budget: dict[str, float] | None = None


async def _fly(case: Case, auto_return: bool, speed: float, truth: Path, timeout_s: float,
               params: tuple[str, ...]) -> tuple[Flight, Any]:
    from gcs.link.builtin import BuiltinVehicle
    from gcs.live.driver import FlightDriver

    result, mission, profile, spec = _mission()
    decision = WatchedDecision(mission, profile, spec, result.map, case.wind, RESERVE_PCT)
    decision.ticks, decision.priced_at_w, decision.worn_at_s = [], [], None
    out = Flight(case, auto_return)
    vehicle = BuiltinVehicle((mission.home_lat, mission.home_lon, mission.home_alt_m), speed=speed,
                             extra_args=case.sitl_args(truth) + [a for p in params for a in ("--param", p)]).start()
    driver: Any = None
    summary: dict[str, Any] = {}
    try:
        await asyncio.to_thread(vehicle.wait_ready)
        driver = FlightDriver(profile=profile, record=False, app_version="bench/decision_flown.py",
                              vehicle_alive=vehicle.check_alive)
        driver.decision = decision
        driver.override_no_go = True  # the packs are too weak for the mission: that is the case
        driver.auto_return = auto_return
        await driver.connect(vehicle.url, timeout_s=30)
        try:
            summary = await asyncio.wait_for(driver.run(mission), timeout_s)
        except TimeoutError:  # the truth up to here is still measured
            summary = {"outcome": f"no end within {timeout_s:g} s wall (driver: {driver.outcome})"}
    finally:
        if driver is not None:
            await driver.close(summary)
        vehicle.stop()
    out.outcome = summary.get("outcome", driver.outcome if driver is not None else "?")
    out.go = None if decision.decision is None else bool(decision.decision.go)
    out.reserve_j = float(decision.reserve_j) if decision.reserve_j is not None else float("nan")
    out.reserve_power_w = float(decision.decision.usable.power_w) if decision.decision is not None \
        else float(decision.planner.power_w)
    out.ticks = len(decision.ticks)
    if decision.link is not None:
        out.turnaround_priced_s = decision.planner.turnaround_range()
    if driver is not None and out.outcome.startswith("returned home"):
        uploaded = any(m.startswith("flying home ") for m in driver.messages)  # around, or straight
        out.returned_by = "way home" if uploaded else "RTL"
        took = [m for m in driver.messages if m.startswith("stopping and taking the way home took ")]
        if took:
            out.turnaround_s = float(took[0].split(" took ")[1].split(" s ")[0])
            if "stopped in " in took[0]:
                out.stop_s = float(took[0].split("stopped in ")[1].split(" s")[0])
    for t, item, st in decision.ticks:
        if st.should_return or st.crossed:
            out.warned_at_m, out.warned_item, out.warned_t_s = float(st.along_m), item, float(t)
            out.warned_tick = decision.ticks.index((t, item, st))
            break
    return out, decision


def _warning_budget(case: Case, spec: PackSpec, truth: dict[str, np.ndarray], decision: WatchedDecision,
                    k: int, reserve_power_w: float) -> dict[str, float]:
    """Where the energy at landing went, from the warning acted on (J). The decision
    returned because usable_lower - reserve - home_priced was about 0; the truth lands
    with truth_left - reserve = bound_slack + margin_at_warning + home_slack + carry, where
      bound_slack = the truth's usable at the warning - the decision's lower bound (both at
                    the power the decision took it at),
      home_slack  = the way home priced - the energy the vehicle drew from the warning to
                    the disarm (the truth's power rows),
      carry       = that energy - what it took off the truth's usable energy (drawn at
                    other powers than the one usable energy is priced at: the hover and the
                    landing), plus the change of pricing power to the reserve's."""
    warned_vehicle_t_s, _, st = decision.ticks[k]
    power_w = decision.priced_at_w[k]
    t = truth["t_s"]
    w = int(np.searchsorted(t, warned_vehicle_t_s))
    snap: dict[str, Any] = {}

    def on_row(i: int, pack: Pack) -> None:
        if i == w:
            snap["pack"] = copy.deepcopy(pack)

    pack, _, last = _replay(case, spec, truth, on_row)
    at_warning = snap["pack"]
    drawn = float(np.sum(truth["power_w"][w + 1:last + 1] * np.diff(t[w:last + 1])))
    true_at_warning = truth_usable_j(at_warning, power_w)
    left = truth_usable_j(pack, reserve_power_w)
    return {"usable_lower_j": st.usable_lower_j, "true_usable_j": true_at_warning,
            "bound_slack_j": true_at_warning - st.usable_lower_j,
            "margin_at_warning_j": st.home_margin_j, "home_priced_j": st.home_j, "home_drawn_j": drawn,
            "home_slack_j": st.home_j - drawn, "carry_j": drawn - (true_at_warning - left),
            "left_minus_reserve_j": left - st.reserve_j, "priced_at_w": power_w,
            "worn_cell_found_s": np.nan if decision.worn_at_s is None else decision.worn_at_s - float(t[truth["z_m"] > 0.5][0]),
            "reserve_power_w": reserve_power_w}


def _read_truth(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{path}: the vehicle wrote no truth rows")
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def _plant(case: Case, spec: PackSpec) -> Pack:
    """The vehicle's pack at boot, built as sitl/powertrain.py builds it."""
    return Pack.with_weak_cell(spec, case.seed, case.soc0, case.weak)


def _replay(case: Case, spec: PackSpec, truth: dict[str, np.ndarray], on_row: Any = None) -> tuple[Pack, float, int]:
    """Step the rebuilt plant with the truth's power rows up to the disarm after the flight;
    on_row(i, pack) after each row. Returns (pack at the disarm, max |SOC - truth SOC|, row)."""
    from planner.power import PowerModel

    pack = _plant(case, spec)
    pack.step_power(PowerModel(_mission()[2].airframe).electrical_power_w(0.0, 0.0, 0.0), 0.0)
    armed = truth["armed"] > 0.5
    if not armed.any():
        raise ValueError("the vehicle never armed")
    last = int(np.flatnonzero(armed)[-1])
    socs = np.column_stack([truth[f"soc_cell{i}"] for i in range(spec.ns)])
    err, t_prev = 0.0, 0.0
    for i in range(last + 1):
        pack.step_power(float(truth["power_w"][i]), float(truth["t_s"][i]) - t_prev)
        t_prev = float(truth["t_s"][i])
        err = max(err, float(np.max(np.abs(pack.cell_soc - socs[i]))))
        if on_row is not None:
            on_row(i, pack)
    return pack, err, last


def _point_flown_out(case: Case, spec: PackSpec, truth: dict[str, np.ndarray], planner: PnrPlanner,
                     power_w: float, reserve_j: float) -> float | None:
    """The last 15 m sample from which the plant, in its flown state there, lands with the
    reserve when flown home by the simulation (None: not even from the first)."""
    xy = np.column_stack(planner.frame.to_local(truth["lat_deg"], truth["lon_deg"]))
    at_cruise = (truth["z_m"] >= planner.cruise_alt_m - 1.0) & (truth["armed"] > 0.5)
    state = {"k": 0, "along": -1.0, "best": None, "done": False}

    def on_row(i: int, pack: Pack) -> None:
        if state["done"] or not at_cruise[i]:
            return
        state["along"] = max(state["along"], planner.project(xy[i])[0])
        while state["k"] < len(planner.samples_s) and planner.samples_s[state["k"]] <= state["along"]:
            k = state["k"]
            trial = copy.deepcopy(pack)
            home = path_legs(planner, planner.home_paths[k], case.wind, None, None, True)
            fly(trial, home)
            if truth_usable_j(trial, power_w) < reserve_j:
                state["done"] = True
                return
            state["best"] = float(planner.samples_s[k])
            state["k"] = k + 1

    _replay(case, spec, truth, on_row)
    return state["best"]


def fly_case(case: Case, auto_return: bool, speed: float, timeout_s: float, params: tuple[str, ...] = ()) -> Flight:
    """One flight (in a worker process) and its truth; errors become the flight's `error`."""
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="decision-flown-") as tmp:
        truth_path = Path(tmp) / "truth.csv"
        try:
            out, decision = asyncio.run(_fly(case, auto_return, speed, truth_path, timeout_s, params))
            spec = _mission()[3]
            truth = _read_truth(truth_path)
            pack, out.soc_replay_err, last = _replay(case, spec, truth)
            out.landed_left_j = truth_usable_j(pack, out.reserve_power_w)
            out.landed_from_home_m = float(np.hypot(truth["x_m"][last], truth["y_m"][last]))
            flying = truth["z_m"] > 0.5
            out.airborne_s = float(truth["t_s"][flying][-1] - truth["t_s"][flying][0]) if flying.any() else 0.0
            if out.warned_t_s is not None and flying.any():
                after = truth["t_s"] >= out.warned_t_s
                out.max_alt_after_warning_m = float(truth["z_m"][after].max()) if after.any() else None
                out.warned_t_s -= float(truth["t_s"][flying][0])
            if auto_return and out.warned_tick is not None:
                out.budget = _warning_budget(case, spec, truth, decision, out.warned_tick, out.reserve_power_w)
            if not auto_return:
                out.point_flown_out_m = _point_flown_out(case, spec, truth, decision.planner,
                                                         out.reserve_power_w, out.reserve_j)
        except Exception as exc:  # one flight's failure is that flight's row, not the study's end
            out = Flight(case, auto_return, error=f"{type(exc).__name__}: {exc}".splitlines()[0][:200])
    out.wall_s = time.monotonic() - t0
    return out


def _fmt(v: float | None, nd: int = 0) -> str:
    return "-" if v is None or v != v else f"{v:.{nd}f}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--unseen", action="store_true", help="also bench/decision.py's UNSEEN cases")
    ap.add_argument("--only", default="", help="comma-separated case numbers (1-based, STUDY then UNSEEN)")
    ap.add_argument("--jobs", type=int, default=2, help="flights at a time (at most 2 on this machine)")
    ap.add_argument("--speed", type=float, default=10.0,
                    help="the vehicle's speed factor (at 20x the driver fell behind: see the docstring)")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="a vehicle parameter for every flight (python -m sitl --param)")
    ap.add_argument("--timeout", type=float, default=300.0, help="wall seconds per flight")
    args = ap.parse_args()
    if not 1 <= args.jobs <= 2:
        print("bench/decision_flown.py: --jobs must be 1 or 2", file=sys.stderr)
        return 2
    cases = [Case("issue", *c) for c in STUDY] + ([Case("unseen", *c) for c in UNSEEN] if args.unseen else [])
    if args.only:
        try:
            wanted = [int(v) for v in args.only.split(",")]
            cases = [cases[k - 1] for k in wanted]
        except (ValueError, IndexError):
            print(f"bench/decision_flown.py: --only {args.only}: not case numbers in 1..{len(cases)}",
                  file=sys.stderr)
            return 2
    t0 = time.monotonic()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        futures = [(c, pool.submit(fly_case, c, auto, args.speed, args.timeout, tuple(args.param))) for c in cases for auto in (True, False)]
        flights = [f.result() for _, f in futures]
    rows, out_cases = [], []
    for k in range(0, len(flights), 2):
        acted, unacted = flights[k], flights[k + 1]
        c = acted.case
        point = unacted.point_flown_out_m
        before = acted.warned_at_m is not None and point is not None and acted.warned_at_m <= point
        kept = acted.landed_left_j >= acted.reserve_j
        below = unacted.landed_left_j < unacted.reserve_j
        ok = not acted.error and kept and acted.warned_at_m is not None
        out_cases.append({
            "set": c.set, "case": c.name, "seed": c.seed, "initial_soc": c.soc0, "wind_mps": c.wind.speed_mps,
            "wind_from_deg": c.wind.from_deg, "weak_cell": None if c.weak is None else list(c.weak),
            "go_before_arming": acted.go, "warned_at_m": acted.warned_at_m, "warned_item": acted.warned_item,
            "warned_t_s": acted.warned_t_s, "point_flown_out_m": point, "warning_before_point": before,
            "outcome": acted.outcome, "returned_by": acted.returned_by, "turnaround_s": acted.turnaround_s,
            "turnaround_priced_s": acted.turnaround_priced_s, "stop_s": acted.stop_s,
            "max_alt_after_warning_m": acted.max_alt_after_warning_m, "reserve_wh": acted.reserve_j / 3600, "landed_left_wh": acted.landed_left_j / 3600,
            "landed_from_home_m": acted.landed_from_home_m, "reserve_kept": kept, "ok": ok,
            "unacted_outcome": unacted.outcome, "unacted_warned_at_m": unacted.warned_at_m,
            "unacted_reserve_wh": unacted.reserve_j / 3600, "unacted_left_wh": unacted.landed_left_j / 3600,
            "unacted_below_reserve": below, "pnr_updates": acted.ticks,
            # about 1 when the driver keeps up with the vehicle (at 20x here: 8 updates in 268 s flown)
            "pnr_updates_per_s": acted.ticks / acted.warned_t_s if acted.warned_t_s else None,
            "airborne_s": acted.airborne_s,
            "unacted_airborne_s": unacted.airborne_s,
            "soc_replay_err": max(acted.soc_replay_err, unacted.soc_replay_err),
            "warning_budget_wh": None if acted.budget is None else
            {(k.removesuffix("_j") + "_wh" if k.endswith("_j") else k): (v / 3600 if k.endswith("_j") else v)
             for k, v in acted.budget.items()},
            "wall_s": acted.wall_s + unacted.wall_s, "errors": [e for e in (acted.error, unacted.error) if e]})
        rows.append((c.set, c.name, c.seed, c.soc0, "-" if c.weak is None else f"{c.weak[0]}: {c.weak[1]:.2f}, {c.weak[2]:.2f}x",
                     "-" if acted.go is None else ("GO" if acted.go else "NO-GO"),
                     "-" if acted.warned_at_m is None else f"{acted.warned_at_m:.0f} (item {acted.warned_item}, "
                     f"{acted.warned_t_s:.0f} s)", _fmt(point),
                     _fmt(acted.reserve_j / 3600, 2), _fmt(acted.landed_left_j / 3600, 2),
                     acted.error or acted.outcome.replace("returned home at the point of no return (auto-return)",
                                                          f"returned by {acted.returned_by}, up to "
                                                          f"{_fmt(acted.max_alt_after_warning_m)} m"
                                                          + ("" if acted.turnaround_s is None else
                                                             f", {acted.turnaround_s:.1f} s to start"
                                                             + ("" if acted.stop_s is None else
                                                                f" (stop {acted.stop_s:.1f})"))
                                                          + ("" if acted.turnaround_priced_s is None else
                                                             f" (priced {acted.turnaround_priced_s[0]:.1f}-"
                                                             f"{acted.turnaround_priced_s[1]:.1f})")),
                     _fmt(unacted.landed_left_j / 3600, 2), unacted.error or ("yes" if below else "no"),
                     "yes" if ok else "NO"))
    print(format_table(["set", "case", "seed", "SOC0", "weak cell (i: Q, R)", "pre-arm", "warned at (m)",
                        "point, flown out (m)", "reserve (Wh)", "landed with (Wh)", "outcome (auto-return)",
                        "not acting (Wh)", "not acting below reserve", "ok"], rows))
    budget_rows = [(c["seed"], *(_fmt(b[k], 2) for k in ("usable_lower_wh", "true_usable_wh", "bound_slack_wh",
                                                           "margin_at_warning_wh", "home_priced_wh", "home_drawn_wh",
                                                           "home_slack_wh", "carry_wh", "left_minus_reserve_wh")),
                    _fmt(b["worn_cell_found_s"]))
                   for c in out_cases if (b := c["warning_budget_wh"]) is not None]
    print()
    print("where the energy at landing went, from the warning acted on (Wh; left - reserve = bound slack + "
          "margin at the warning + home slack + carry):")
    print(format_table(["seed", "usable lower", "true usable", "bound slack", "margin at warning", "home priced",
                        "home drawn", "home slack", "carry", "left - reserve", "worn cell from (s)"], budget_rows))
    n_ok = sum(c["ok"] for c in out_cases)
    n_below = sum(c["unacted_below_reserve"] for c in out_cases)
    print(f"auto-return landed with the reserve: {n_ok} of {len(out_cases)}; without acting, below the "
          f"reserve: {n_below} of {len(out_cases)}; warning before the flown-out point: "
          f"{sum(c['warning_before_point'] for c in out_cases)} of {len(out_cases)}")
    print_json({"flights_ok": n_ok, "flights_total": len(out_cases), "unacted_below_reserve": n_below,
                "warning_before_point": sum(c["warning_before_point"] for c in out_cases),
                "speed_x": args.speed, "jobs": args.jobs, "vehicle_params": args.param, "noise": NOISE, "reserve_pct": RESERVE_PCT,
                "wall_s": time.monotonic() - t0, "cases": out_cases})
    return 0


if __name__ == "__main__":
    sys.exit(main())
