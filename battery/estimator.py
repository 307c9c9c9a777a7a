"""The pack estimator: one EKF per cell, pack SOC = the weakest cell (equation 27), SOP.

Rules for imperfect telemetry (see docs/battery.md):
- The first usable sample fixes the mode. With cell voltages: one filter per cell
  (`per_cell`). With only the pack voltage: one filter for the average cell, reported as
  Ns equal cells (`pack_voltage_only`, no weakest cell; its sigma includes the pack spec's
  cell spread). With a current: the paper's filter plus current-offset, capacity and
  resistance states (`current_measured`; `estimate_*=False` gives the paper's 3 states);
  without: per-cell 4-state filters that also estimate the current (`voltage_only`).
- A sample whose time is not after the last accepted one (dt <= 0) is skipped and counted.
- A cell voltage that is None, NaN or 0 V is not fused (that filter only predicts); a lone
  value above 5 V in slot 0 is MAVLink's "pack voltage in cell 0"; in
  per_cell mode a sample with no cell voltages only predicts. In current_measured mode a
  missing current is replaced by the last one and counted.
- per_cell with a current and 3 or more cells: a cell whose innovations stay apart from its
  siblings' is filtered again from its first sample with a worn cell's resistance prior
  (once per cell; flag `cell_unlike_siblings`; see `PackEstimator._compare_siblings`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

import battery.ekf
from battery.cell import CellModel, EcmValues
from battery.ekf import (
    C1,
    C2,
    OCV,
    R0,
    R1,
    R2,
    CellEkf,
    CellLookup,
    EkfNoise,
    StateBounds,
    VoltageOnlyEkf,
)
from battery.ekf_kernel import SOP_ROWS, drift_from_siblings, sop_inputs
from battery.errors import BatteryInputError
from battery.measurement import Measurement
from battery.ocv import OcvCurve
from battery.ocv_bank import OcvBank, bank_tables
from battery.pack import PackSpec
from battery.sop import PulseResistance, SopResult, discharge_limits_from_ecm, unchecked
from battery.validate import fraction, non_negative, positive

PER_CELL = "per_cell"
PACK_VOLTAGE_ONLY = "pack_voltage_only"
CURRENT_MEASURED = "current_measured"
VOLTAGE_ONLY = "voltage_only"


@dataclass(frozen=True)
class PackEstimate:
    t_s: float
    soc: float  # pack SOC = min over cells
    soc_sigma: float  # 1-sigma of the weakest cell's SOC
    cell_soc: tuple[float, ...]
    cell_sigma: tuple[float, ...]
    weakest_cell: int | None  # None when only the pack voltage is known
    sop_current_a: float
    sop_power_w: float
    mode: str  # per_cell | pack_voltage_only
    current_mode: str  # current_measured | voltage_only
    current_a: float  # the current used (measured, held, or estimated)
    sop_limit: str = ""  # c_rate | soc | voltage: what limits the weakest cell
    skipped_samples: int = 0
    missing_current_samples: int = 0
    flags: tuple[str, ...] = field(default=())

    def as_dict(self) -> dict:
        return {
            "t_s": self.t_s,
            "soc_pct": 100.0 * self.soc,
            "soc_sigma_pct": 100.0 * self.soc_sigma,
            "cell_soc_pct": [100.0 * z for z in self.cell_soc],
            "cell_sigma_pct": [100.0 * s for s in self.cell_sigma],
            "weakest_cell": self.weakest_cell,
            "sop_current_a": self.sop_current_a,
            "sop_power_w": self.sop_power_w,
            "sop_limit": self.sop_limit,
            "mode": self.mode,
            "current_mode": self.current_mode,
            "current_a": self.current_a,
            "skipped_samples": self.skipped_samples,
        }


CELL_VOLTAGE_MAX_V = 5.0
# samples kept to filter a cell again that turns out unlike its siblings: an hour at 10 Hz
MAX_HISTORY = 36_000
# a first sample above this current (in C) is not a rested voltage: its SOC is doubted more
UNDER_LOAD_C = 0.2  # no lithium cell sits above this; a larger "cell" is a pack voltage


def _cell_vector(values: Sequence[float | None], ns: int
                 ) -> tuple[np.ndarray | None, float | None, bool]:
    """Cell voltages as (ns,) with NaN for "not measured", or None and the pack voltage;
    and whether every cell was measured.

    Conventions of the telemetry we read: None/NaN and exactly 0 V (how PX4 logs an
    unmeasured cell) mean "not measured"; slots beyond ns must be empty; MAVLink's
    BATTERY_STATUS puts the whole pack voltage in cell 0 when cells are not measured.
    """
    try:
        arr = np.array(values, dtype=float)  # None becomes NaN
    except (TypeError, ValueError):
        raise BatteryInputError(f"cell_voltages_v must be numbers or None, got {values!r}") from None
    if arr.ndim != 1:
        raise BatteryInputError(f"cell_voltages_v must be a flat list, got {values!r}")
    # checked on Python floats: for a pack's few cells several times faster than numpy calls
    volts = arr.tolist()
    if len(volts) == ns and all(0.0 < v <= CELL_VOLTAGE_MAX_V for v in volts):
        return arr, None, True  # the usual sample: every cell measured (NaN fails the test)
    measured = [v != 0.0 and math.isfinite(v) for v in volts]
    if ns > 1 and measured and measured[0] and not any(measured[1:]) \
            and volts[0] > CELL_VOLTAGE_MAX_V:
        return None, volts[0], False
    if len(volts) < ns or any(measured[ns:]):
        raise BatteryInputError(
            f"cell_voltages_v has {sum(measured)} measured cells in "
            f"{len(volts)} slots, expected ns = {ns}: {list(values)!r}"
        )
    for k in range(ns):
        if measured[k] and not 0.0 <= volts[k] <= CELL_VOLTAGE_MAX_V:
            raise BatteryInputError(f"cell_voltages_v[{k}] = {volts[k]!r} V is not a cell voltage")
    if not any(measured[:ns]):
        return None, None, False
    arr = arr[:ns]
    complete = all(measured[:ns])
    if not complete:
        arr = np.where(arr == 0.0, np.nan, arr)
    return arr, None, complete


def _pack_voltage(m: Measurement, cells: np.ndarray | None,
                  slot0_pack_v: float | None) -> float | None:
    """The pack voltage: measured, else MAVLink's cell 0 slot, else the sum of the cells."""
    pack_v = m.pack_voltage_v
    if pack_v is not None and not math.isfinite(pack_v):
        pack_v = None
    if pack_v is None:
        pack_v = slot0_pack_v
    if pack_v is None and cells is not None and np.all(np.isfinite(cells)):
        pack_v = float(np.sum(cells))
    return pack_v


class PackEstimator:
    """Per-cell SOC (with sigma) and SOP from battery telemetry."""

    def __init__(
        self,
        spec: PackSpec,
        initial_soc: float | Sequence[float] | None = None,
        initial_soc_sigma: float | None = None,
        noise: EkfNoise | None = None,
        cell_capacity_ah: Sequence[float] | None = None,
        sop_horizon_s: float | None = None,
        soc_limit: str = "paper",
        estimate_resistance: bool = True,
        estimate_offset: bool = True,
        estimate_capacity: bool = True,
        sop_interval_s: float = 1.0,
        estimate_ocv_bias: bool = True,
        bounds: StateBounds | None = None,
        ocv_bank: bool | None = None,
    ) -> None:
        self.spec = spec
        # weigh the bank of chemistries' OCV curves beside the cell's (battery.ocv_bank;
        # None: as the pack says, PackSpec.ocv_bank); only with a measured current
        self.ocv_bank = spec.ocv_bank if ocv_bank is None else bool(ocv_bank)
        self.estimate_ocv_bias = estimate_ocv_bias
        self.bounds = bounds or StateBounds()
        self.estimate_resistance = estimate_resistance
        self.estimate_offset = estimate_offset
        self.estimate_capacity = estimate_capacity
        self.noise = noise or EkfNoise()
        if initial_soc is not None:
            soc = np.broadcast_to(np.asarray(initial_soc, dtype=float), (spec.ns,))
            for i, z in enumerate(soc):
                fraction(f"initial_soc[{i}]", z)
            self._soc0: np.ndarray | None = soc.copy()
        else:
            self._soc0 = None
        self._sigma0 = None if initial_soc_sigma is None else positive(
            "initial_soc_sigma", initial_soc_sigma)
        if cell_capacity_ah is not None:
            caps = np.asarray(cell_capacity_ah, dtype=float)
            if caps.shape != (spec.ns,):
                raise BatteryInputError(
                    f"cell_capacity_ah needs {spec.ns} values, got {list(cell_capacity_ah)!r}")
            factors = np.array([positive(f"cell_capacity_ah[{i}]", q) for i, q in
                                enumerate(caps)]) / spec.group_capacity_ah
        else:
            factors = np.ones(spec.ns)
        self._capacity_factor = factors
        self.horizon_s = positive("sop_horizon_s", sop_horizon_s or spec.sop_horizon_s)
        # the cell's measured 10 s pulse resistance per rate (None: the ECM's)
        self._sop_pulse = PulseResistance.from_cell(spec.cell)
        self.soc_limit = soc_limit
        self._v_min = np.asarray(spec.v_min_v)
        self._v_max = np.asarray(spec.v_max_v)
        self.filter: CellEkf | VoltageOnlyEkf | OcvBank | None = None
        self._no_cells = np.full(spec.ns, np.nan)
        self.mode = ""
        self.current_mode = ""
        self._t_last = math.nan
        self._i_last = 0.0
        self.skipped_samples = 0
        self.missing_current_samples = 0
        # per cell: how far its innovation runs apart from its siblings' and whether it was
        # found unlike them (see _compare_siblings); what its filter started from and the
        # samples since (a per-cell pack with current and resistance states, >= 3 cells)
        self._unlike = np.zeros(spec.ns)
        self._found_unlike = np.zeros(spec.ns, dtype=bool)
        self._newly_unlike = np.zeros(spec.ns, dtype=bool)
        self._any_unlike = False
        # the mask of a sample with every cell measured (never written: history keeps it)
        self._all_cells = np.ones(spec.ns, dtype=bool)
        self._first: tuple[CellModel, np.ndarray, np.ndarray, np.ndarray,
                           list[OcvCurve] | None] | None = None
        self._history: list[tuple[float, float, float, np.ndarray, np.ndarray]] | None = None
        self.estimate: PackEstimate | None = None
        # SOP looks sop_horizon_s ahead; refreshing it every sample would triple the cost
        self.sop_interval_s = non_negative("sop_interval_s", sop_interval_s)
        self._sop_last: SopResult | None = None
        self._sop_t = -math.inf
        # a CellEkf of every cell steps, compares and reads in one compiled call
        # (CellEkf.step_pack): not the bank, nor a filter class swapped in for a comparison
        # (bench/battery_accuracy.py's numpy step)
        self._packed: CellEkf | None = None
        self._readout = np.empty((2, spec.ns))  # the cells' SOC and sigma after step_pack
        self._sop_rows = np.empty((SOP_ROWS, spec.ns))  # what sop_inputs writes
        self._siblings = (self._unlike, self.noise.unlike_siblings_window_s,
                          self.noise.unlike_siblings_threshold, self._found_unlike,
                          self._newly_unlike)

    # -- set-up on the first sample -------------------------------------------------------
    def _start(self, m: Measurement, cells: np.ndarray | None, pack_v: float | None) -> None:
        spec = self.spec
        self.mode = PER_CELL if cells is not None else PACK_VOLTAGE_ONLY
        self.current_mode = CURRENT_MEASURED if m.current_a is not None else VOLTAGE_ONLY
        if cells is not None:
            model = spec.cell_model(self._capacity_factor)
            v = cells
        else:
            assert pack_v is not None  # update() refuses a first sample without a voltage
            model = spec.cell_model(float(np.mean(self._capacity_factor))).subset(slice(0, 1))
            v = np.array([pack_v / spec.ns])
        current = 0.0 if m.current_a is None else m.current_a
        ecm = model.ecm_at(np.full(model.n, 0.5))
        # Started from a voltage under load, the RC branches hold somewhere between nothing
        # (load just applied) and their steady state R i: start them at nothing, with that
        # much doubt on them and on the SOC read through them.
        vc_doubt = np.stack((ecm.r1, ecm.r2)) * abs(current)
        vc_ss = (ecm.r1 + ecm.r2) * abs(current)
        curves: list[OcvCurve] | None = None
        if self.ocv_bank and self.current_mode == CURRENT_MEASURED:
            tables = bank_tables()
            names = [spec.cell.name] + [t.name for t in tables]
            curves = [model.ocv] + [t.curve for t in tables]
            starts = [self._first_soc(curve, model, v, m, current, ecm, vc_ss) for curve in curves]
            z0, sig = np.concatenate([a for a, _ in starts]), np.concatenate([b for _, b in starts])
            vc_doubt = np.tile(vc_doubt, len(curves))
        else:
            z0, sig = self._first_soc(model.ocv, model, v, m, current, ecm, vc_ss)
        if self.current_mode != CURRENT_MEASURED:
            self.filter = VoltageOnlyEkf(model, z0, sig, self.noise)
        else:
            if curves is None:
                self.filter = self._cell_filter(model, z0, sig, vc_doubt, self.noise)
                if self.mode == PER_CELL and type(self.filter) is battery.ekf.CellEkf:
                    self._packed = self.filter
            else:
                self.filter = bank = OcvBank(model, names, curves, z0, sig, self.noise,
                                             self.estimate_resistance, self.estimate_offset,
                                             self.estimate_capacity, self.estimate_ocv_bias,
                                             self.bounds)
                self._add_vc_doubt(bank.filters, vc_doubt)
            if self.mode == PER_CELL and self.estimate_resistance and spec.ns >= 3:
                self._first = (model, np.array(z0, float), np.array(sig, float), vc_doubt, curves)
                self._history = []
        self._i_last = current
        # SOP is for the pack's Ns cells (without cell voltages: the average cell, Ns times)
        self._sop_model = model if self.mode == PER_CELL else spec.cell_model(
            float(np.mean(self._capacity_factor)))
        self._sop_lookups = [CellLookup(self._sop_model, ocv_curves=[c] * self._sop_model.n)
                             for c in curves] if curves is not None else []
        # (a CellEkf of every cell has the SOP's table already: the same model, its own curve)
        self._sop_lookup = self._packed.lookup if self._packed is not None \
            else CellLookup(self._sop_model)

    def _first_soc(self, curve: OcvCurve, model: CellModel, v: np.ndarray, m: Measurement,
                   current: float, ecm: EcmValues, vc_ss: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
        """The start SOC and its sigma per cell, read through `curve`."""
        # what the first voltage says: OCV = v + R0 i + v_c1 + v_c2, through the inverse OCV
        # curve, with the doubt of the RC voltages and (under load) of R0 i as SOC
        guess = np.where(np.isfinite(v), v, np.nanmean(v))
        z_v = np.clip(curve.soc(guess + ecm.r0 * current), 0.0, 1.0)
        under_load = abs(current) > UNDER_LOAD_C * float(model.capacity_ah.min())
        base = (0.05 if m.current_a is not None else 0.15) * (2.0 if under_load else 1.0)
        slope = np.maximum(curve.slope(z_v), 0.1)
        sig_v = np.hypot(base, np.hypot(vc_ss, ecm.r0 * abs(current)) / slope)
        if self._soc0 is not None:
            z0 = self._soc0 if self.mode == PER_CELL else np.array([self._soc0.mean()])
            sig = np.full(model.n, self._sigma0 if self._sigma0 is not None else 0.1)
            if np.all(np.isfinite(v)):
                # fused with the voltage's SOC here, in SOC, rather than by the filter's
                # first update, linearised at a SOC that may be 30 % off (it overshoots)
                w = sig**2 / (sig**2 + sig_v**2)
                z0, sig = z0 + w * (z_v - z0), np.sqrt(w) * sig_v
        else:
            z0 = z_v
            sig = np.full(model.n, self._sigma0) if self._sigma0 is not None else sig_v
        return z0, sig

    def _cell_filter(self, model: CellModel, z0: np.ndarray, sig: np.ndarray, vc_doubt: np.ndarray,
                     noise: EkfNoise, curves: Sequence[OcvCurve] | None = None) -> CellEkf:
        # (the curves only when given: bench/battery_accuracy.py swaps in the reference step)
        more = {} if curves is None else {"ocv_curves": curves}
        f = CellEkf(model, z0, sig, noise, self.estimate_resistance, self.estimate_offset,
                    self.estimate_capacity, self.estimate_ocv_bias, self.bounds, **more)
        self._add_vc_doubt(f, vc_doubt)
        return f

    @staticmethod
    def _add_vc_doubt(f: CellEkf, vc_doubt: np.ndarray) -> None:
        f.p[:, 0, 0] += vc_doubt[0] ** 2
        f.p[:, 1, 1] += vc_doubt[1] ** 2

    # -- one sample ------------------------------------------------------------------------
    def update(self, m: Measurement) -> PackEstimate:
        """Fuse one sample; returns the estimate after it (the last one if it was skipped)."""
        cells, slot0_pack_v, complete = (None, None, False) if m.cell_voltages_v is None \
            else _cell_vector(m.cell_voltages_v, self.spec.ns)

        if self.filter is None:
            pack_v = _pack_voltage(m, cells, slot0_pack_v)
            if cells is None and pack_v is None:
                raise BatteryInputError(
                    f"the first battery sample (t = {m.t_s} s) has no voltage to start from")
            self._start(m, cells, pack_v)
            self._t_last = m.t_s
            return self._publish(m.t_s)

        dt = m.t_s - self._t_last
        if not dt > 0.0:
            self.skipped_samples += 1
            return self._publish(self._t_last)

        # the filters do not read a voltage where mask is False
        if self.mode == PER_CELL and complete and cells is not None:
            v, mask = cells, self._all_cells
        elif self.mode == PER_CELL:
            v = cells if cells is not None else self._no_cells
            mask = np.isfinite(v)
        else:
            pack_v = _pack_voltage(m, cells, slot0_pack_v)
            if pack_v is not None:
                v = np.array([pack_v / self.spec.ns])
            elif cells is not None:
                v = np.array([np.nanmean(cells)])
            else:
                v = np.array([np.nan])
            mask = np.isfinite(v)

        f = self.filter
        if isinstance(f, (CellEkf, OcvBank)):
            current = m.current_a
            if current is None:
                self.missing_current_samples += 1
                current = self._i_last
            if self._history is not None:
                if len(self._history) < MAX_HISTORY:
                    # v and mask are this sample's own arrays (never written afterwards)
                    self._history.append((dt, self._i_last, current, v, mask))
                else:  # a flight this long: the cells are compared no more, memory is kept
                    self._history = None
            i_prev, self._i_last = self._i_last, current
            if self._packed is not None:
                weakest, newly_unlike = self._packed.step_pack(
                    dt, i_prev, current, v, mask,
                    None if self._history is None else self._siblings, self._readout)
                self._t_last = m.t_s
                if not newly_unlike:
                    cell_soc, cell_sigma = self._readout.tolist()
                    return self._published(m.t_s, cell_soc, cell_sigma, weakest)
                self._refilter_unlike(f)
            else:
                f.step(dt, i_prev, current, v, mask)
                if self._history is not None:
                    self._compare_siblings(f, dt, mask)
        elif f is not None:
            f.step(dt, v, mask, m.current_a)
            self._i_last = float(np.mean(f.current_a))
        self._t_last = m.t_s
        return self._publish(m.t_s)

    def _compare_siblings(self, f: CellEkf | OcvBank, dt: float, mask: np.ndarray) -> None:
        """Cells in series carry one current and share one table, so what the model gets
        wrong for all of them (another chemistry, a sensor offset) shows in all their
        innovations alike. A cell whose innovation stays apart from its siblings' median is
        one the filter's prior is wrong about: a worn cell, with more resistance and less
        capacity than a 10 % resistance prior allows. On a steady flight its resistance
        shows mainly at the current steps (take-off), which under that prior were read as a
        lower SOC and an OCV error, so its voltage floor was predicted too late. Such a cell
        is filtered again from its first sample with a worn cell's resistance prior
        (EkfNoise.worn_resistance_sigma): what the flight so far says about it under the
        prior that fits it (once per cell). The comparison is compiled
        (battery.ekf_kernel.drift_from_siblings): it runs on every sample (for a CellEkf
        within its step, CellEkf.step_pack)."""
        nz = self.noise
        weight = min(1.0, dt / nz.unlike_siblings_window_s)
        if drift_from_siblings(f.normalized_innovation, mask, self._unlike, weight,
                               nz.unlike_siblings_threshold, self._found_unlike,
                               self._newly_unlike):
            self._refilter_unlike(f)

    def _refilter_unlike(self, f: CellEkf | OcvBank) -> None:
        """The cells just found unlike their siblings filtered again (see _compare_siblings)."""
        self._any_unlike = True
        for k in np.flatnonzero(self._newly_unlike).tolist():
            self._refilter_cell(f, k)

    @property
    def unlike_siblings(self) -> np.ndarray:
        """Per cell: was it found unlike its siblings (and filtered again)? See _compare_siblings."""
        return self._found_unlike.copy()

    def _refilter_cell(self, f: CellEkf | OcvBank, k: int) -> None:
        """Cell k's filter run again over the flight's samples with a worn cell's prior
        (with the bank: cell k of every hypothesis)."""
        assert self._first is not None and self._history is not None
        model, z0, sig, vc_doubt, curves = self._first
        ns = self.spec.ns
        rows = np.arange(k, z0.size, ns)  # cell k in every hypothesis (one filter: just k)
        noise = replace(self.noise, initial_resistance_sigma=max(self.noise.initial_resistance_sigma,
                                                                 self.noise.worn_resistance_sigma))
        one = self._cell_filter(model.subset(rows % ns), z0[rows], sig[rows], vc_doubt[:, rows],
                                noise, None if curves is None else [curves[r // ns] for r in rows])
        for dt, i_prev, i_now, v, mask in self._history:
            one.step(dt, i_prev, i_now, np.full(rows.size, v[k]), np.full(rows.size, mask[k]))
        inner = f.filters if isinstance(f, OcvBank) else f
        inner.x[rows], inner.p[rows] = one.x, one.p

    def _publish(self, t_s: float) -> PackEstimate:
        f = self.filter
        assert f is not None  # set by the first sample
        ns = self.spec.ns
        z, sigma = f.soc, f.soc_sigma
        if self.mode == PACK_VOLTAGE_ONLY:
            # the pack voltage shows the average cell; how far the weakest one lies below it
            # is the spread the pack spec states, which sigma must then include
            sp = self.spec.spread
            spread = np.hypot(sp.initial_soc_sigma, sp.capacity_sigma * max(1.0 - float(z[0]), 0.0))
            z, sigma = np.repeat(z, ns), np.repeat(np.hypot(sigma, spread), ns)
        return self._published(t_s, z.tolist(), sigma.tolist(), int(z.argmin()))

    def _published(self, t_s: float, cell_soc: list[float], cell_sigma: list[float],
                   weakest: int) -> PackEstimate:
        """The estimate at t_s of cells with these SOCs and sigmas, the lowest SOC's cell
        `weakest`; the SOP refreshed when sop_interval_s has passed."""
        if self._sop_last is None or t_s - self._sop_t >= self.sop_interval_s or t_s < self._sop_t:
            self._sop_last = self._sop_now()
            self._sop_t = t_s
        sop = self._sop_last
        flags: tuple[str, ...] = (self.mode, self.current_mode)
        if self.skipped_samples:
            flags += ("skipped_samples",)
        if self.missing_current_samples:
            flags += ("current_held",)
        if self._any_unlike:
            flags += ("cell_unlike_siblings",)
        self.estimate = unchecked(
            PackEstimate,
            t_s=float(t_s),
            soc=cell_soc[weakest],
            soc_sigma=cell_sigma[weakest],
            cell_soc=tuple(cell_soc),
            cell_sigma=tuple(cell_sigma),
            weakest_cell=weakest if self.mode == PER_CELL else None,
            sop_current_a=sop.current_a,
            sop_power_w=sop.power_w,
            sop_limit=sop.limit,
            mode=self.mode,
            current_mode=self.current_mode,
            current_a=float(self._i_last),
            skipped_samples=self.skipped_samples,
            missing_current_samples=self.missing_current_samples,
            flags=flags,
        )
        return self.estimate

    def _sop_now(self) -> SopResult:
        f = self.filter
        assert f is not None  # set by the first sample
        if self._packed is not None:  # the cells' state and table read in one compiled call
            rows = self._sop_rows
            sop_inputs(self._packed.x, self._packed.p, self._i_last, *self._sop_lookup.arrays,
                       self._packed.state_indices, rows)
            return self._limits(*rows)
        lookup = self._sop_lookup
        z, sigma, v1, v2, rf = f.soc, f.soc_sigma, f.v_c1, f.v_c2, f.resistance_factor
        if isinstance(f, OcvBank):  # the most likely curve's filter and table, the mixture's sigma
            lookup, z = self._sop_lookups[f.best], f.filters.soc[f.block(f.best)]
        if isinstance(f, CellEkf | OcvBank):
            names = f.state_names
            bias = f.x[:, names.index("ocv_bias")] if "ocv_bias" in names else np.zeros(z.size)
            i_now = self._i_last + f.current_offset_a
        else:
            bias, i_now = np.zeros(f.soc.size), np.asarray(f.current_a, dtype=float)
        if self.mode == PACK_VOLTAGE_ONLY:  # the average cell, as Ns cells
            z, sigma, v1, v2, rf, bias, i_now = (np.repeat(a, self.spec.ns)
                                                 for a in (z, sigma, v1, v2, rf, bias, i_now))
        values = lookup.evaluate(z)[0]
        return self._limits(z, sigma, v1, v2, values[:, OCV] + bias, values[:, R0], values[:, R1],
                            values[:, C1], values[:, R2], values[:, C2], rf, i_now)

    def _limits(self, z: np.ndarray, sigma: np.ndarray, v1: np.ndarray, v2: np.ndarray,
                ocv: np.ndarray, r0: np.ndarray, r1: np.ndarray, c1: np.ndarray,
                r2: np.ndarray, c2: np.ndarray, rf: np.ndarray, i_now: np.ndarray) -> SopResult:
        """The SOP of the pack's cells in this state (OCV as the filter believes it, the
        table's ECM at z, the estimated resistance factor, the true current)."""
        model = self._sop_model
        return discharge_limits_from_ecm(
            model.capacity_ah, model.eta, z, sigma, v1, v2, ocv, r0, r1, c1, r2, c2,
            c_rate=self.spec.c_rate, v_min_v=self._v_min, v_max_v=self._v_max,
            z_min=self.spec.z_min, horizon_s=self.horizon_s, soc_limit=self.soc_limit,
            resistance_factor=rf, pulse=self._sop_pulse, current_a=i_now,
        )

    @property
    def sop(self) -> SopResult:
        """The full SOP breakdown now (per-cell limits), computed afresh."""
        if self.filter is None:
            raise BatteryInputError("no battery sample yet: SOP is not available")
        return self._sop_now()
