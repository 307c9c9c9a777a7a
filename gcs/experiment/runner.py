"""The experiment: plan both routes, fly each several times, analyse, compare.

For each repeat r the two routes are flown under the same conditions (vehicle seed and
wind speed/direction drawn from r), so SPP and EEPP are compared pair by pair. Each flight
runs in a worker process: it starts the built-in vehicle (`python -m sitl`), flies the
mission through `MavsdkLink` with the live estimator, records a .tlog, and analyses the
recording; `jobs` flights run at the same time, each worker process flying one after another.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gcs.errors import UserError
from gcs.experiment.flight import fly_mission
from gcs.experiment.flown import analyse_recording
from gcs.experiment.planning import PlannedExperiment, plan_experiment
from gcs.experiment.results import ROUTES, ExperimentResult, FlightResult
from gcs.experiment.vehicle import VehicleOptions
from gcs.experiment.workers import fly_in_workers
from planner.mission import Mission


@dataclass
class ExperimentConfig:
    map: str = "demo"
    method: str = "optimal"  # planner.plan.METHODS; docs/results.md's paper tables use "paper"
    repeat: int = 3
    wind_mps: float = 2.0
    speed: float = 50.0
    jobs: int = 2
    seed: int = 1
    out_dir: Path = Path("experiment")
    flights_dir: Path | None = None  # recordings and vehicle truth (default out_dir/flights)
    profile: Path | None = None  # what the planner predicts with
    vehicle_profile: Path | None = None  # what the simulated vehicle really is (default: same)
    battery: str = "model"
    timeout_s: float | None = None  # per flight, wall; default from the predicted time
    time_limit_s: float | None = None  # wall: no flight starts after this (the rest: not flown)
    command: str = ""

    def check(self) -> None:
        from planner.plan import METHODS

        if self.method not in METHODS:
            raise UserError(f"--method must be one of {', '.join(METHODS)} (got {self.method!r})")
        if self.repeat < 1:
            raise UserError(f"--repeat must be at least 1 (got {self.repeat})")
        if self.jobs < 1:
            raise UserError(f"--jobs must be at least 1 (got {self.jobs})")
        if not (self.speed > 0 and math.isfinite(self.speed)):
            raise UserError(f"--speed must be a positive number (got {self.speed})")
        if not (self.wind_mps >= 0 and math.isfinite(self.wind_mps)):
            raise UserError(f"--wind must be >= 0 m/s (got {self.wind_mps})")
        if self.timeout_s is not None and not (self.timeout_s > 0 and math.isfinite(self.timeout_s)):
            raise UserError(f"--flight-timeout must be a positive number of seconds (got {self.timeout_s:g})")
        if self.time_limit_s is not None and not (self.time_limit_s > 0 and math.isfinite(self.time_limit_s)):
            raise UserError(f"--time-limit must be a positive number of minutes (got {self.time_limit_s / 60.0:g})")


@dataclass
class FlightJob:
    """Everything a worker process needs for one flight (picklable)."""

    route: str
    repeat: int
    seed: int
    wind_mps: float
    wind_dir_deg: float
    mission: Mission
    vehicle: VehicleOptions
    workdir: Path
    profile: Path | None
    timeout_s: float
    notes: dict[str, Any] = field(default_factory=dict)


def conditions(repeat: int, base_seed: int) -> tuple[int, float]:
    """Vehicle seed and wind direction (degrees, where the wind comes from) of a repeat."""
    seed = base_seed * 1000 + repeat
    direction = float(np.random.default_rng(seed).uniform(0.0, 360.0))
    return seed, direction


def run_flight(job: FlightJob) -> FlightResult:
    """Fly one job end to end (vehicle process, link, recorder, analysis); never raises."""
    started = time.monotonic()
    result = FlightResult(job.route, job.repeat, job.seed, job.wind_mps, job.wind_dir_deg, "", ok=False)
    try:
        from battery.pack import PackSpec
        from planner.profile import load_profile

        profile = load_profile(job.profile)
        spec = PackSpec.from_profile_section(profile.pack)
        with job.vehicle.vehicle(job.workdir) as vehicle:
            assert vehicle.process is not None  # `with` started it
            (job.workdir / "vehicle.pid").write_text(str(vehicle.process.pid))
            flight = fly_mission(vehicle.url, job.mission, job.workdir, spec=spec, profile=profile,
                                 notes=job.notes)
            try:
                log = asyncio.run(asyncio.wait_for(flight, job.timeout_s))
            except TimeoutError:
                vehicle.check_alive()
                raise UserError(f"flight did not finish within {job.timeout_s:.0f} s (wall)") from None
            truth = vehicle.truth_path
        result = analyse_recording(log.recording, truth, result, spec, profile.flight.cruise_alt_m)
    except Exception as exc:  # noqa: BLE001 - one failed flight must not end the study
        result.ok = False
        result.error = " ".join(str(exc).split())[:200] or type(exc).__name__
    result.wall_s = time.monotonic() - started
    return result


def make_jobs(config: ExperimentConfig, planned: PlannedExperiment, tag: str = "",
              routes: tuple[str, ...] = ROUTES) -> list[FlightJob]:
    """The flights of `routes`, `config.repeat` times each; every route of a repeat is flown
    under the same conditions (vehicle seed, wind), so they compare pair by pair."""
    jobs = []
    for r in range(config.repeat):
        seed, direction = conditions(r, config.seed)
        for route in routes:
            p = planned.predictions[route]
            timeout = config.timeout_s or (60.0 + 4.0 * p.mission_time_s / config.speed + 30.0)
            jobs.append(
                FlightJob(
                    route=route, repeat=r, seed=seed, wind_mps=config.wind_mps, wind_dir_deg=direction,
                    mission=planned.missions[route],
                    vehicle=VehicleOptions(
                        home=planned.home, speed=config.speed, seed=seed, wind_mps=config.wind_mps,
                        wind_dir_deg=direction, battery=config.battery,
                        profile=config.vehicle_profile or config.profile,
                    ),
                    workdir=(config.flights_dir or config.out_dir / "flights") / f"{tag}{route}-{r}",
                    profile=config.profile,
                    timeout_s=timeout,
                    notes={
                        "experiment": {"map": planned.map_name, "method": config.method, "repeat": r, "seed": seed,
                                       "wind_mps": config.wind_mps, "wind_from_deg": direction},
                        "profile": {"source": str(config.profile or "bundled f450"), "pack": planned.pack},
                        "prediction": {"source": "planner physics model, whole mission", "route": route,
                                       "mission_energy_wh": p.mission_energy_wh,
                                       "mission_time_s": p.mission_time_s,
                                       "route_energy_wh": p.energy_wh, "distance_m": p.distance_m},
                    },
                )
            )
    return jobs


def run_jobs(jobs: list[FlightJob], n_workers: int, progress: Callable[[FlightResult], None] | None = None,
             time_limit_s: float | None = None) -> list[FlightResult]:
    """Fly `jobs` in `n_workers` worker processes (gcs.experiment.workers); results in job
    order, `NOT_FLOWN` for those past `time_limit_s`."""
    return fly_in_workers(run_flight, jobs, n_workers, progress, time_limit_s)


def run_experiment(config: ExperimentConfig, progress: Callable[[FlightResult], None] | None = None) -> ExperimentResult:
    config.check()
    started = time.monotonic()
    planned = plan_experiment(config.map, config.profile, config.method)
    jobs = make_jobs(config, planned)
    flights = run_jobs(jobs, config.jobs, progress, config.time_limit_s)
    return ExperimentResult(
        map_name=planned.map_name,
        home=planned.home,
        wind_mps=config.wind_mps,
        repeat=config.repeat,
        speed=config.speed,
        predictions=planned.predictions,
        flights=flights,
        obstacles_xy=planned.obstacles_xy,
        boundary_xy=planned.boundary_xy,
        command=config.command,
        wall_s=time.monotonic() - started,
        method=config.method,
    )
