"""A pack of Ns x Np cells: its specification (TOML) and the simulated plant.

A parallel group of Np cells is modelled as one equivalent cell of Np times the capacity
(Np equal cells in parallel share the current equally, so R / Np and C x Np): every "cell"
in our outputs is one series position, which is also what a balance connector measures.
Series cells carry the same current; the plant draws a power from the whole string.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy import ndarray  # `np` is also a PackSpec field (cells in parallel)

from battery.cell import (
    CellModel,
    CellParameters,
    PowerSolution,
    current_for_power,
    load_cell_parameters,
)
from battery.errors import BatteryInputError
from battery.validate import (
    data_file,
    finite,
    fraction,
    non_negative,
    positive,
    positive_int,
    read_toml,
    series,
    strict_section,
)

_PACK_KEYS = ("name", "cell", "ns", "np", "capacity_ah", "c_rate", "v_min_v", "v_max_v")
_PACK_OPTIONAL = ("z_min", "resistance_scale", "sop_horizon_s", "spread", "ecm_capacity_ah",
                  "ocv_candidates")
# which OCV curves the estimator weighs (battery.ocv_bank): the cell file's table alone, or
# it and the bank of chemistries; unset: a table measured on the cell (`eepp battery fit`)
# alone, a published one as DEFAULT_BANK_FOR_PUBLISHED_TABLE says (off: the bank misses the
# accuracy targets, docs/battery.md "A bank of OCV curves")
OCV_CANDIDATES = ("declared", "chemistries")
DEFAULT_BANK_FOR_PUBLISHED_TABLE = False
_SPREAD_KEYS = ("capacity_sigma", "resistance_sigma", "initial_soc_sigma")


@dataclass(frozen=True)
class Spread:
    """Cell-to-cell spread (1-sigma): relative capacity, relative resistance, SOC."""

    capacity_sigma: float = 0.0
    resistance_sigma: float = 0.0
    initial_soc_sigma: float = 0.0


@dataclass(frozen=True)
class PackSpec:
    """What a pack is: topology, capacity, limits, the cell parameter set and its spread."""

    name: str
    cell: CellParameters
    ns: int
    np: int
    capacity_ah: float  # of one physical cell
    c_rate: float
    v_min_v: tuple[float, ...]  # per series cell
    v_max_v: tuple[float, ...]
    z_min: float = 0.0
    resistance_scale: float = 1.0
    sop_horizon_s: float = 10.0
    spread: Spread = field(default_factory=Spread)
    # the size of one physical cell the cell file's R/C tables are scaled to (same response
    # per C-rate); None: the tables as given, for the cell file's own capacity
    ecm_capacity_ah: float | None = None
    ocv_candidates: str | None = None  # see OCV_CANDIDATES; None: by the cell's table

    @property
    def ocv_bank(self) -> bool:
        """Does the estimator weigh the bank of chemistries beside the cell's table?"""
        if self.ocv_candidates is None:
            return self.cell.fit is None and DEFAULT_BANK_FOR_PUBLISHED_TABLE
        return self.ocv_candidates == "chemistries"

    @property
    def group_capacity_ah(self) -> float:
        """Capacity of one series position (Np cells in parallel)."""
        return self.capacity_ah * self.np

    @property
    def nominal_voltage_v(self) -> float:
        return self.ns * float(self.cell.ocv.voltage(0.5))

    def cell_model(
        self, capacity_factor: ndarray | float = 1.0, resistance_factor: ndarray | float = 1.0
    ) -> CellModel:
        """The Ns series positions as cells (nominal unless factors are given).

        A capacity factor changes the charge a cell holds, not its resistance (that is the
        resistance factor's job)."""
        cap = self.group_capacity_ah * np.broadcast_to(np.asarray(capacity_factor, float), (self.ns,))
        rf = self.resistance_scale * np.broadcast_to(np.asarray(resistance_factor, float), (self.ns,))
        # Np in parallel: R / Np and C x Np, through the ECM's scaling capacity
        one = self.cell.capacity_ah if self.ecm_capacity_ah is None else self.ecm_capacity_ah
        return CellModel(self.cell, cap, rf, ecm_capacity_ah=one * self.np)

    def with_overrides(self, overrides: Mapping[str, Any], where: str = "pack overrides") -> PackSpec:
        """A copy with some fields replaced, checked like a pack file."""
        strict_section(where, overrides, (), _PACK_KEYS[1:] + _PACK_OPTIONAL)
        doc = self.to_dict()
        for key, value in overrides.items():
            if key == "spread":
                merged = dict(doc["spread"])
                merged.update(strict_section(f"{where} [spread]", value, (), _SPREAD_KEYS))
                doc["spread"] = merged
            else:
                doc[key] = value
        return _spec_from_dict(doc, where, base_dir=None)

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "cell": str(self.cell.source_path) if self.cell.source_path else self.cell.name,
            "ns": self.ns,
            "np": self.np,
            "capacity_ah": self.capacity_ah,
            "c_rate": self.c_rate,
            "v_min_v": list(self.v_min_v),
            "v_max_v": list(self.v_max_v),
            "z_min": self.z_min,
            "resistance_scale": self.resistance_scale,
            "sop_horizon_s": self.sop_horizon_s,
            **({} if self.ecm_capacity_ah is None else {"ecm_capacity_ah": self.ecm_capacity_ah}),
            **({} if self.ocv_candidates is None else {"ocv_candidates": self.ocv_candidates}),
            "spread": {
                "capacity_sigma": self.spread.capacity_sigma,
                "resistance_sigma": self.spread.resistance_sigma,
                "initial_soc_sigma": self.spread.initial_soc_sigma,
            },
        }

    @classmethod
    def from_profile_section(cls, d: Mapping[str, Any]) -> PackSpec:
        """The vehicle profile's [pack] section: `spec = "<name or path>"` plus overrides."""
        strict_section("profile [pack]", d, ("spec",), _PACK_KEYS[1:] + _PACK_OPTIONAL)
        base = load_pack_spec(d["spec"])
        overrides = {k: v for k, v in d.items() if k != "spec"}
        return base.with_overrides(overrides, "profile [pack]") if overrides else base


def _per_cell(where: str, key: str, value: Any, ns: int) -> tuple[float, ...]:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return (positive(key, value),) * ns
    arr = series(f"{where}: {key}", value)
    if arr.size != ns:
        raise BatteryInputError(f"{where}: {key} has {arr.size} values, expected ns = {ns}")
    for i, v in enumerate(arr):
        positive(f"{key}[{i}]", v)
    return tuple(float(v) for v in arr)


def _spec_from_dict(doc: Mapping[str, Any], where: str, base_dir: Path | None) -> PackSpec:
    strict_section(where, doc, _PACK_KEYS, _PACK_OPTIONAL)
    ns = positive_int(f"{where}: ns", doc["ns"])
    np_ = positive_int(f"{where}: np", doc["np"])
    cell_ref = str(doc["cell"])
    if base_dir is not None and cell_ref.endswith(".toml") and not Path(cell_ref).is_absolute():
        cell_ref = str(base_dir / cell_ref)
    v_min = _per_cell(where, "v_min_v", doc["v_min_v"], ns)
    v_max = _per_cell(where, "v_max_v", doc["v_max_v"], ns)
    for i, (lo, hi) in enumerate(zip(v_min, v_max, strict=True)):
        if lo >= hi:
            raise BatteryInputError(f"{where}: v_min_v[{i}] = {lo} must be below v_max_v[{i}] = {hi}")
    spread_doc = strict_section(f"{where} [spread]", doc.get("spread", {}), (), _SPREAD_KEYS)
    spread = Spread(**{k: non_negative(f"spread.{k}", v) for k, v in spread_doc.items()})
    return PackSpec(
        name=str(doc["name"]),
        cell=load_cell_parameters(cell_ref),
        ns=ns,
        np=np_,
        capacity_ah=positive(f"{where}: capacity_ah", doc["capacity_ah"]),
        c_rate=positive(f"{where}: c_rate", doc["c_rate"]),
        v_min_v=v_min,
        v_max_v=v_max,
        z_min=fraction(f"{where}: z_min", doc.get("z_min", 0.0)),
        resistance_scale=positive(f"{where}: resistance_scale", doc.get("resistance_scale", 1.0)),
        sop_horizon_s=positive(f"{where}: sop_horizon_s", doc.get("sop_horizon_s", 10.0)),
        spread=spread,
        ecm_capacity_ah=None if doc.get("ecm_capacity_ah") is None else positive(
            f"{where}: ecm_capacity_ah", doc["ecm_capacity_ah"]),
        ocv_candidates=_ocv_candidates(where, doc.get("ocv_candidates")),
    )


def _ocv_candidates(where: str, value: Any) -> str | None:
    if value is not None and value not in OCV_CANDIDATES:
        raise BatteryInputError(f"{where}: ocv_candidates must be one of {OCV_CANDIDATES}, "
                                f"got {value!r}")
    return None if value is None else str(value)


def load_pack_spec(name_or_path: str | Path = "f450_4s1p_3300") -> PackSpec:
    """A pack from battery/data/packs/<name>.toml or a TOML path (unknown keys raise)."""
    path = data_file("packs", name_or_path)
    try:
        return _spec_from_dict(read_toml(path), str(path), base_dir=path.parent)
    except BatteryInputError as exc:
        if str(path) in str(exc):
            raise
        raise BatteryInputError(f"{path}: {exc}") from None


@dataclass(frozen=True)
class PackState:
    """The plant after a step: voltages at the end of the step with the current flowing."""

    t_s: float
    current_a: float
    power_w: float  # delivered at the start of the step (P = v_t i there)
    pack_voltage_v: float
    cell_voltages_v: np.ndarray
    cell_soc: np.ndarray
    charge_drawn_c: float
    energy_drawn_j: float
    power_limited: bool = False  # the power asked for was more than the pack could give
    max_power_w: float = float("nan")


class Pack:
    """The simulated pack (truth): Ns cells with seeded spread of capacity, R and SOC."""

    def __init__(self, spec: PackSpec, seed: int | None = 0, initial_soc: float = 1.0) -> None:
        initial_soc = fraction("initial_soc", initial_soc)
        self.spec = spec
        rng = np.random.default_rng(seed)
        s = spec.spread
        self.capacity_factor = np.clip(1.0 + s.capacity_sigma * rng.standard_normal(spec.ns), 0.5, 1.5)
        self.resistance_factor = np.clip(
            1.0 + s.resistance_sigma * rng.standard_normal(spec.ns), 0.5, 2.0
        )
        soc0 = np.clip(initial_soc + s.initial_soc_sigma * rng.standard_normal(spec.ns), 0.0, 1.0)
        self.model = spec.cell_model(self.capacity_factor, self.resistance_factor)
        self.state = self.model.rest_state(soc0)
        self.t_s = 0.0
        self.charge_drawn_c = 0.0
        self.energy_drawn_j = 0.0
        self.current_a = 0.0

    @classmethod
    def with_weak_cell(cls, spec: PackSpec, seed: int | None, initial_soc: float,
                       weak_cell: tuple[int, float, float] | None) -> Pack:
        """The built-in vehicle's pack at boot (`--seed`, `--initial-soc`, `--weak-cell`): the
        one construction, so a bench that rebuilds it from the truth gets the same pack."""
        pack = cls(spec, seed=seed, initial_soc=initial_soc)
        if weak_cell is not None:
            pack.weaken_cell(*weak_cell)
        return pack

    def weaken_cell(self, index: int, capacity_factor: float = 1.0, resistance_factor: float = 1.0) -> None:
        """Make one cell weaker (or stronger); its SOC and RC voltages are kept."""
        if not 0 <= index < self.spec.ns:
            raise BatteryInputError(f"cell index must be in 0..{self.spec.ns - 1}, got {index!r}")
        self.capacity_factor[index] *= positive("capacity_factor", capacity_factor)
        self.resistance_factor[index] *= positive("resistance_factor", resistance_factor)
        self.model = self.spec.cell_model(self.capacity_factor, self.resistance_factor)

    @property
    def cell_soc(self) -> np.ndarray:
        return self.state.z.copy()

    def _advance(self, current_a: float, dt_s: float, power_w: float, limited: bool,
                 p_max: float) -> PackState:
        self.state = self.model.step(self.state, current_a, dt_s)
        self.t_s += dt_s
        self.current_a = current_a
        self.charge_drawn_c += current_a * dt_s
        self.energy_drawn_j += power_w * dt_s
        cells = self.model.terminal_voltage(self.state, current_a)
        return PackState(
            t_s=self.t_s,
            current_a=current_a,
            power_w=power_w,
            pack_voltage_v=float(np.sum(cells)),
            cell_voltages_v=cells,
            cell_soc=self.state.z.copy(),
            charge_drawn_c=self.charge_drawn_c,
            energy_drawn_j=self.energy_drawn_j,
            power_limited=limited,
            max_power_w=p_max,
        )

    def step_current(self, current_a: float, dt_s: float) -> PackState:
        """Hold `current_a` (A, discharge positive) for `dt_s` seconds."""
        current_a = finite("current_a", current_a)
        dt_s = non_negative("dt_s", dt_s)
        v_start = self.model.terminal_voltage(self.state, current_a)
        return self._advance(current_a, dt_s, float(np.sum(v_start)) * current_a, False, float("nan"))

    def solve_power(self, power_w: float) -> PowerSolution:
        """The current that draws `power_w` now (P = v_t i), without stepping."""
        emf = self.model.emf(self.state)
        r0 = self.model.ecm_at(self.state.z).r0
        return current_for_power(emf, r0, finite("power_w", power_w))

    def step_power(self, power_w: float, dt_s: float) -> PackState:
        """Draw `power_w` (W) for `dt_s`: the current solves P = v_t i at the step's start.

        If the pack cannot give that power, it delivers its maximum power instead and the
        returned state says `power_limited=True`.
        """
        dt_s = non_negative("dt_s", dt_s)
        sol = self.solve_power(power_w)
        delivered = power_w if not sol.power_limited else sol.max_power_w
        return self._advance(sol.current_a, dt_s, delivered, sol.power_limited, sol.max_power_w)
