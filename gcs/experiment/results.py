"""What an experiment produces: the predictions per route, the flights, and their comparison.

Plain dataclasses that cross process boundaries (flights run in worker processes) and turn
into the `--json` object; the report and the ranking study read only these.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from gcs.experiment.stats import Spread, error_pct, percent_difference

ROUTES = ("spp", "eepp")
PHASES = ("climb", "route", "descent")


@dataclass
class RoutePrediction:
    """The planner's figures for one route (before any flight)."""

    route: str
    distance_m: float
    time_s: float
    energy_wh: float  # the model the route was planned with (physics)
    energy_wh_physics: float  # route only (no climb/descent)
    energy_wh_paper: float
    mission_energy_wh: float  # the whole uploaded mission (takeoff, route, landing), physics
    mission_time_s: float
    peak_power_w: float
    max_speed_mps: float
    min_speed_mps: float
    mass_kg: float
    soc_left_pct: float  # pack model run over the mission's predicted power trace
    plan_time_s: float
    waypoints: int
    xy_m: list[list[float]] = field(default_factory=list)  # planned track, local ENU
    # phase -> (time s, energy Wh): climb to cruise altitude, the route, descent and landing
    phases: dict[str, tuple[float, float]] = field(default_factory=dict)


@dataclass
class FlownSeries:
    """Down-sampled series of one flight, for the figures (vehicle seconds from arming)."""

    t_s: list[float] = field(default_factory=list)
    voltage_v: list[float] = field(default_factory=list)
    current_a: list[float] = field(default_factory=list)
    soc_t_s: list[float] = field(default_factory=list)  # time axis of the EKF's output
    soc_pct: list[float] = field(default_factory=list)
    soc_3sigma_pct: list[float] = field(default_factory=list)
    sop_w: list[float] = field(default_factory=list)
    track_t_s: list[float] = field(default_factory=list)
    x_m: list[float] = field(default_factory=list)
    y_m: list[float] = field(default_factory=list)
    z_m: list[float] = field(default_factory=list)


@dataclass
class FlightResult:
    """One flown mission, as analysed from its recording."""

    route: str
    repeat: int
    seed: int
    wind_mps: float
    wind_dir_deg: float
    recording: str
    ok: bool
    error: str = ""
    energy_wh: float = math.nan  # integral of recorded voltage x current over the flight
    energy_truth_wh: float = math.nan  # the vehicle's own ground truth (not seen by the GCS)
    phases: dict[str, tuple[float, float]] = field(default_factory=dict)  # as RoutePrediction.phases
    time_s: float = math.nan  # armed time
    distance_m: float = math.nan  # flown horizontal path
    max_speed_mps: float = math.nan
    mean_power_w: float = math.nan
    peak_power_w: float = math.nan
    soc_left_pct: float = math.nan  # EKF pack SOC at the end of the flight
    soc_left_truth_pct: float = math.nan
    sop_peak_w: float = math.nan
    current_measured: bool = True
    pack_voltage_only: bool = False
    notes: list[str] = field(default_factory=list)
    wall_s: float = math.nan
    series: FlownSeries = field(default_factory=FlownSeries)


FIGURES = (
    # (key of RoutePrediction or None, key of FlightResult, label)
    ("distance_m", "distance_m", "Total trajectory distance (m)"),
    ("min_speed_mps", None, "Min speed of UAV (m/s)"),
    ("max_speed_mps", "max_speed_mps", "Max speed of UAV (m/s)"),
    ("mass_kg", None, "Weight of UAV (kg)"),
    ("mission_energy_wh", "energy_wh", "Total UEC (Wh)"),
    ("mission_time_s", "time_s", "Flight time (s)"),
    ("plan_time_s", None, "Algorithm run time (s)"),
    ("soc_left_pct", "soc_left_pct", "SOC leftover (%)"),
    ("peak_power_w", "peak_power_w", "Peak power drawn (W)"),
    (None, "sop_peak_w", "SOP peak (W)"),
)


@dataclass
class ExperimentResult:
    """An experiment: conditions, both predictions and every flight."""

    map_name: str
    home: tuple[float, float, float]
    wind_mps: float
    repeat: int
    speed: float
    predictions: dict[str, RoutePrediction]
    flights: list[FlightResult]
    obstacles_xy: list[list[list[float]]] = field(default_factory=list)
    boundary_xy: list[list[float]] = field(default_factory=list)
    command: str = ""
    wall_s: float = 0.0
    method: str = "paper"  # the planning method of both routes (planner.plan.METHODS)

    def ok_flights(self, route: str) -> list[FlightResult]:
        return [f for f in self.flights if f.route == route and f.ok]

    def flown(self, route: str, key: str) -> Spread:
        return Spread.of(getattr(f, key) for f in self.ok_flights(route))

    def paired(self) -> list[tuple[FlightResult, FlightResult]]:
        """SPP and EEPP flights of the same repeat (same seed and wind), both successful."""
        by_repeat = {(f.route, f.repeat): f for f in self.flights if f.ok}
        return [
            (by_repeat[("spp", r)], by_repeat[("eepp", r)])
            for r in range(self.repeat)
            if ("spp", r) in by_repeat and ("eepp", r) in by_repeat
        ]

    def flown_phase(self, route: str, phase: str, index: int) -> Spread:
        """Time (index 0) or energy (1) of one phase over the flights of a route."""
        return Spread.of(f.phases[phase][index] for f in self.ok_flights(route) if phase in f.phases)

    def flown_difference_pct(self, key: str) -> Spread:
        """(SPP - EEPP)/SPP % of a flown figure, over paired repeats."""
        return Spread.of(percent_difference(getattr(s, key), getattr(e, key)) for s, e in self.paired())

    def predicted_difference_pct(self, key: str) -> float:
        s, e = self.predictions["spp"], self.predictions["eepp"]
        return percent_difference(getattr(s, key), getattr(e, key))

    def model_error_pct(self, route: str, model: str) -> Spread:
        """Error of an energy model's mission prediction against each flight of a route."""
        return Spread.of(error_pct(self.predicted_energy_wh(route, model), f.energy_wh) for f in self.ok_flights(route))

    def predicted_energy_wh(self, route: str, model: str) -> float:
        """A model's prediction of the flown energy. `physics`: the whole mission (climb,
        route, descent). `paper`: its route energy alone, as the paper compared it (its
        equation 2 has no take-off or landing)."""
        p = self.predictions[route]
        return p.mission_energy_wh if model == "physics" else p.energy_wh_paper

    def summary(self) -> dict[str, Any]:
        """The figures of the report as one JSON-able dict (units in the keys)."""
        out: dict[str, Any] = {
            "map": self.map_name,
            "method": self.method,
            "home": list(self.home),
            "wind_mps": self.wind_mps,
            "repeat": self.repeat,
            "speed": self.speed,
            "flights": len(self.flights),
            "flights_ok": sum(f.ok for f in self.flights),
            "wall_time_s": self.wall_s,
            "command": self.command,
            "routes": {},
        }
        for route in ROUTES:
            p = self.predictions[route]
            out["routes"][route] = {
                "predicted": {k: v for k, v in asdict(p).items() if k != "xy_m"},
                "planned_xy_m": p.xy_m,
                "flown": {
                    key: self.flown(route, key).as_dict()
                    for _, key, _ in FIGURES
                    if key is not None
                }
                | {"energy_truth_wh": self.flown(route, "energy_truth_wh").as_dict()},
                "phases": {
                    phase: {
                        "predicted_time_s": p.phases.get(phase, (math.nan, math.nan))[0],
                        "predicted_energy_wh": p.phases.get(phase, (math.nan, math.nan))[1],
                        "flown_time_s": self.flown_phase(route, phase, 0).as_dict(),
                        "flown_energy_wh": self.flown_phase(route, phase, 1).as_dict(),
                    }
                    for phase in PHASES
                },
                "energy_error_pct": {
                    "physics": self.model_error_pct(route, "physics").as_dict(),
                    "paper": self.model_error_pct(route, "paper").as_dict(),
                },
            }
        out["difference_pct"] = {
            "predicted_energy": self.predicted_difference_pct("mission_energy_wh"),
            "predicted_distance": self.predicted_difference_pct("distance_m"),
            **{
                f"flown_{key}": self.flown_difference_pct(key).as_dict()
                for _, key, _ in FIGURES
                if key is not None
            },
        }
        out["flight_list"] = [
            {k: v for k, v in asdict(f).items() if k != "series"} for f in self.flights
        ]
        return out


def downsample(t: np.ndarray, n: int = 400) -> np.ndarray:
    """Indices of at most `n` evenly spread samples (figures need no more)."""
    if len(t) <= n:
        return np.arange(len(t))
    return np.unique(np.linspace(0, len(t) - 1, n).round().astype(int))
