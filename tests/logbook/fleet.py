"""Seeded synthetic flights of named packs for the logbook tests and bench.

Each flight is `tests.analysis.logfactory.Flight` (its kinematics and .tlog writer) with
two things changed: the battery plant is `battery.pack.Pack` of one physical pack (the
same seeded cells every flight) whose capacity is scaled per flight (ageing), and the
current profile varies with the flight's seed, so no two logs are copies of each other.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from battery.pack import Pack, load_pack_spec
from tests.analysis.logfactory import Flight, write_tlog

# What a lean telemetry link carries: enough for the logbook, quick to write and read.
FLEET_RATES = {
    "HEARTBEAT": 1,
    "SYS_STATUS": 1,
    "BATTERY_STATUS": 1,
    "SYSTEM_TIME": 1,
    "GLOBAL_POSITION_INT": 2,
    "MISSION_CURRENT": 1,
}
DAY_S = 86_400.0
PLANT_DT_S = 1.0  # the plant holds each current for 1 s, exactly integrated: as often as the telemetry
START_WALL_S = 1_760_000_000.0


@dataclass
class PackFlight(Flight):
    """A flight of pack `pack_seed` at `capacity_factor` of the spec's capacity."""

    capacity_factor: float = 1.0
    pack_seed: int = 7

    def __post_init__(self) -> None:
        rng = np.random.default_rng(self.seed)
        # each flight its own loads (payload, wind): +-10 % on the phase currents
        self._scale = {p: float(1.0 + 0.1 * rng.uniform(-1, 1))
                       for p in ("takeoff", "cruise", "hover", "landing")}  # fmt: skip
        self._wobble = float(rng.uniform(0, 2 * np.pi))

    def current_a(self, t: float) -> float:
        base = super().current_a(t)
        return base * self._scale[self.phase(t)] * (1.0 + 0.05 * np.sin(t / 7.0 + self._wobble))

    def _trace(self) -> dict[str, np.ndarray]:
        if self._truth is None:
            base = load_pack_spec()
            spec = base.with_overrides({"capacity_ah": base.capacity_ah * self.capacity_factor})
            pack = Pack(spec, seed=self.pack_seed, initial_soc=self.initial_soc)
            n = int(self.duration_s / PLANT_DT_S) + 2
            cells, soc, charge = np.empty((n, spec.ns)), np.empty((n, spec.ns)), np.empty(n)
            state = pack.step_current(self.current_a(0.0), 0.0)
            for k in range(n):
                cells[k], soc[k], charge[k] = state.cell_voltages_v, state.cell_soc, state.charge_drawn_c
                state = pack.step_current(self.current_a(k * PLANT_DT_S), PLANT_DT_S)
            self._truth = {"cells": cells, "soc": soc, "charge": charge,
                           "capacity_ah": float(np.mean(pack.capacity_factor)) * spec.capacity_ah}
        return self._truth

    def _at(self, key: str, t: float):
        trace = self._trace()[key]
        return trace[min(int(round(t / PLANT_DT_S)), len(trace) - 1)]

    @property
    def true_capacity_ah(self) -> float:
        """The pack's capacity this flight (mean of its cells), as the logbook estimates it."""
        return self._trace()["capacity_ah"]


def fading_pack(folder: Path, flights: int, fade_per_flight: float, duration_s: float = 600.0,
                pack_seed: int = 7, first_seed: int = 100, current_scale: float = 1.0,
                ) -> list[tuple[Path, float]]:
    """`flights` .tlog files of one pack, a day apart, its capacity falling linearly by
    `fade_per_flight` (a fraction of the first flight's) each flight; with each file the
    pack's true capacity (Ah)."""
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for k in range(flights):
        f = PackFlight(duration_s=duration_s, seed=first_seed + k, pack_seed=pack_seed,
                       capacity_factor=1.0 - fade_per_flight * k, current_scale=current_scale)
        path = write_tlog(folder / f"pack{pack_seed}-{k:03d}.tlog", f, rates=FLEET_RATES,
                          start_wall_s=START_WALL_S + k * DAY_S)
        out.append((path, f.true_capacity_ah))
    return out


def distinct_flights(folder: Path, count: int, duration_s: float = 120.0, seed: int = 0) -> list[Path]:
    """`count` different short flights (own seed, length and pack each)."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for k in range(count):
        rng = np.random.default_rng(seed + k)
        f = PackFlight(duration_s=float(duration_s * rng.uniform(0.8, 1.2)), seed=seed + k,
                       pack_seed=int(rng.integers(0, 5)), capacity_factor=float(rng.uniform(0.85, 1.0)))
        paths.append(write_tlog(folder / f"flight-{seed + k:04d}.tlog", f, rates=FLEET_RATES,
                                start_wall_s=START_WALL_S + (seed + k) * 3600.0))
    return paths
