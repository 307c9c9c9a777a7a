"""A bank of OCV curves: doubt about which chemistry's curve the cell has.

One table cannot say "this may be another curve": a flight from full cannot tell another
curve from less capacity (docs/battery.md, the mismatch section). The bank runs one
CellEkf per candidate curve (the pack's declared table and the chemistries of
battery/data/ocv/, derived from PyBaMM's published parameter sets), all in one compiled
step, and weighs them by how well each predicts the cell voltages (a multiple-model
estimator): the published SOC is the mixture, its variance the weighted variances plus
the spread of the means, so its 3 sigma is wide while the curves disagree.

The weights are per pack, not per cell: the cells of a pack share a chemistry, so every
cell's likelihood counts towards one weight per curve. Settings (chosen from reasoning
before any flight was run, not tuned):
- prior: the declared table DECLARED_PRIOR, the others sharing the rest equally;
- every sample's log-likelihood counts in full (the textbook multiple-model filter). Chosen
  first instead: counting it min(1, dt / tau) times, tau the cell's fast RC time constant
  R1 C1 (what the ECM gets wrong changes no faster than the ECM's fastest dynamics). It kept
  the weights near the prior: on an ECM cell with another bank chemistry's curve the
  declared table still won after 8 minutes, so it is only an option (`correlation_s`);
- a floor WEIGHT_FLOOR on every weight: a hypothesis is never lost for good on a few
  samples (~7 nats of evidence bring one back), and at its floor a curve 30 % of SOC away
  adds under 1 % to the published sigma.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from battery.cell import CellModel
from battery.compiled import compiled
from battery.ekf import CellEkf, EkfNoise, StateBounds
from battery.errors import BatteryInputError
from battery.ocv import OcvCurve
from battery.validate import data_file, read_toml, strict_section

OCV_DIR = Path(__file__).parent / "data" / "ocv"
DECLARED_PRIOR = 0.5
WEIGHT_FLOOR = 1e-3


@dataclass(frozen=True)
class OcvTable:
    """One candidate curve: a chemistry's OCV(SOC), cited in its file."""

    name: str
    chemistry: str
    curve: OcvCurve
    source_path: Path | None = None


def load_ocv_table(name_or_path: str | Path) -> OcvTable:
    """battery/data/ocv/<name>.toml or a TOML path (strict keys)."""
    path = data_file("ocv", name_or_path)
    doc = read_toml(path)
    where = str(path)
    strict_section(where, doc, ("name", "ocv"), ("chemistry", "parameter_set"))
    ocv = strict_section(f"{where} [ocv]", doc["ocv"], ("soc", "voltage_v"), ("interpolation",))
    try:
        curve = OcvCurve(ocv["soc"], ocv["voltage_v"], str(ocv.get("interpolation", "pchip")))
    except BatteryInputError as exc:
        raise BatteryInputError(f"{where}: {exc}") from None
    return OcvTable(str(doc["name"]), str(doc.get("chemistry", "")), curve, path)


@lru_cache(maxsize=1)
def bank_tables() -> tuple[OcvTable, ...]:
    """Every chemistry of battery/data/ocv/, by name."""
    return tuple(load_ocv_table(p) for p in sorted(OCV_DIR.glob("*.toml")))


MIX_SIGNATURE = ("void(float64[:, ::1], float64[:, :, ::1], float64[::1], float64[::1], "
                 "float64[::1], float64[::1], float64, float64[::1], float64[::1], float64[::1])")
LOG_2PI = math.log(2.0 * math.pi)


@compiled(MIX_SIGNATURE)
def mix_hypotheses(x: np.ndarray, p: np.ndarray, normalized: np.ndarray, variance: np.ndarray,
                   log_w: np.ndarray, temper: np.ndarray, log_floor: float, soc: np.ndarray,
                   soc_var: np.ndarray, weights: np.ndarray) -> None:
    """The bank's weights after a step, and the mixture SOC of every cell.

    x, P: the filters of K hypotheses x N cells, hypothesis j's cells in rows j N ...
    j N + N - 1; normalized and variance: their last innovations over sigma and S (S = 0:
    not read). log_w (K,) gets each hypothesis's Gaussian log-likelihood times temper[j],
    is normalised and held at log_floor or above; weights = exp(log_w); soc and soc_var
    (N,) get the mixture's mean and variance (weighted variances + spread of the means)."""
    k_count, n = log_w.size, soc.size
    for j in range(k_count):
        ll = 0.0
        for c in range(n):
            s = variance[j * n + c]
            if s > 0.0:
                nu = normalized[j * n + c]
                ll -= 0.5 * (nu * nu + math.log(s) + LOG_2PI)
        log_w[j] += temper[j] * ll
    for _ in range(2):  # normalise, floor, normalise again
        top = log_w[0]
        for j in range(1, k_count):
            top = max(top, log_w[j])
        total = 0.0
        for j in range(k_count):
            total += math.exp(log_w[j] - top)
        norm = top + math.log(total)
        for j in range(k_count):
            log_w[j] = max(log_w[j] - norm, log_floor)
    total = 0.0
    for j in range(k_count):
        weights[j] = math.exp(log_w[j])
        total += weights[j]
    for j in range(k_count):
        weights[j] /= total
    for c in range(n):
        mean = 0.0
        for j in range(k_count):
            mean += weights[j] * x[j * n + c, 2]
        var = 0.0
        for j in range(k_count):
            d = x[j * n + c, 2] - mean
            var += weights[j] * (max(p[j * n + c, 2, 2], 0.0) + d * d)
        soc[c], soc_var[c] = mean, var


class OcvBank:
    """K CellEkf hypotheses (one OCV curve each) over the same N cells, as one CellEkf of
    K x N filters (hypothesis-major), weighed per pack; SOC published as their mixture.

    `filters` is that CellEkf; `block(j)` the rows of hypothesis j; `best` the most likely
    one; soc, soc_sigma and normalized_innovation are the mixture's.
    """

    def __init__(self, model: CellModel, names: Sequence[str], curves: Sequence[OcvCurve],
                 soc0: np.ndarray, soc_sigma0: np.ndarray, noise: EkfNoise | None = None,
                 estimate_resistance: bool = False, estimate_offset: bool = False,
                 estimate_capacity: bool = False, estimate_ocv_bias: bool = False,
                 bounds: StateBounds | None = None, prior: Sequence[float] | None = None,
                 correlation_s: float = 0.0) -> None:
        """`model` is the N cells; soc0 and soc_sigma0 are (K, N) or (K N,), per
        hypothesis its start; prior (K,) defaults to DECLARED_PRIOR on the first curve."""
        k_count, n = len(curves), model.n
        if len(names) != k_count or k_count < 1:
            raise BatteryInputError(f"OcvBank: {len(names)} names for {k_count} curves")
        self.names = tuple(names)
        self.curves = tuple(curves)
        self.n_cells = n
        self.model = model  # the N cells (the filters' own model holds them K times)
        self.cell_curves = [c for c in curves for _ in range(n)]
        self.filters = CellEkf(model.subset(np.tile(np.arange(n), k_count)), np.ravel(soc0), np.ravel(soc_sigma0), noise,
                               estimate_resistance, estimate_offset, estimate_capacity,
                               estimate_ocv_bias, bounds, ocv_curves=self.cell_curves)
        self.noise = self.filters.noise
        if prior is None:
            rest = (1.0 - DECLARED_PRIOR) / max(k_count - 1, 1)
            prior = [DECLARED_PRIOR if k_count > 1 else 1.0] + [rest] * (k_count - 1)
        w = np.asarray(prior, dtype=float)
        if w.shape != (k_count,) or np.any(w <= 0.0):
            raise BatteryInputError(f"OcvBank: prior needs {k_count} positive weights, got {prior!r}")
        self._log_w = np.log(w / w.sum())
        self._log_floor = math.log(WEIGHT_FLOOR)
        # how far apart two samples count as independent evidence (0: every sample)
        self.correlation_s = float(correlation_s)
        self._temper = np.zeros(k_count)  # each hypothesis's share of a sample this step
        self.weights = np.exp(self._log_w)
        self._soc, self._var = np.zeros(n), np.zeros(n)
        self._mix()
        self._i_prev, self._i_now = np.zeros(k_count * n), np.zeros(k_count * n)
        self._v, self._mask = np.zeros(k_count * n), np.zeros(k_count * n, dtype=bool)
        self._i_prev_rows, self._i_now_rows, self._v_rows, self._mask_rows = (
            a.reshape(k_count, n) for a in (self._i_prev, self._i_now, self._v, self._mask))

    def _mix(self) -> None:
        f = self.filters
        mix_hypotheses(f.x, f.p, f._normalized, f._variance, self._log_w, self._temper,
                       self._log_floor, self._soc, self._var, self.weights)

    def block(self, j: int) -> slice:
        return slice(j * self.n_cells, (j + 1) * self.n_cells)

    @property
    def best(self) -> int:
        return int(np.argmax(self.weights))

    # the most likely hypothesis's states, for callers that read a CellEkf's
    def _of_best(self, values: np.ndarray) -> np.ndarray:
        return values[self.block(self.best)]

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.filters.state_names

    @property
    def x(self) -> np.ndarray:
        return self._of_best(self.filters.x)

    @property
    def p(self) -> np.ndarray:
        return self._of_best(self.filters.p)

    @property
    def v_c1(self) -> np.ndarray:
        return self._of_best(self.filters.v_c1)

    @property
    def v_c2(self) -> np.ndarray:
        return self._of_best(self.filters.v_c2)

    @property
    def resistance_factor(self) -> np.ndarray:
        return self._of_best(self.filters.resistance_factor)

    @property
    def capacity_ah(self) -> np.ndarray:
        return self._of_best(self.filters.capacity_ah)

    @property
    def current_offset_a(self) -> np.ndarray:
        return self._of_best(self.filters.current_offset_a)

    @property
    def soc(self) -> np.ndarray:
        return self._soc.copy()

    @property
    def soc_sigma(self) -> np.ndarray:
        return np.sqrt(self._var)

    @property
    def normalized_innovation(self) -> np.ndarray:
        """Per cell, the hypotheses' normalized innovations weighed by their weights."""
        nu = self.filters._normalized.reshape(len(self.curves), self.n_cells)
        return np.asarray(self.weights @ nu)

    def step(self, dt_s: float, current_prev_a: float | np.ndarray,
             current_a: float | np.ndarray, voltage_v: np.ndarray, mask: np.ndarray) -> None:
        """CellEkf.step of every hypothesis (one compiled call), then the weights."""
        # every hypothesis reads the same cells: rows of (K, N) views of the step's inputs
        self._i_prev_rows[...] = current_prev_a
        self._i_now_rows[...] = current_a
        self._v_rows[...] = voltage_v
        self._mask_rows[...] = mask
        self.filters.step(dt_s, self._i_prev, self._i_now, self._v, self._mask)
        self._temper[:] = min(1.0, dt_s / self.correlation_s) if self.correlation_s > 0.0 else 1.0
        self._mix()
