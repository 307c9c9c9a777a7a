"""The compiled discharge (battery.ekf_kernel.discharge, behind
gcs.decision.usable.discharge_energy) against the numpy loop it replaced, kept as the
reference (tests/decision/discharge_reference.py): same energy, time and end on random cell
states.

Tolerance: the two differ only by rounding. The compiled one reads the OCV and the ECM from
the filter's table (CellLookup: equal to OcvCurve's and ecm_at's values to ~1e-15), applies
the resistance factor to the table's resistances instead of building them scaled, and takes
the time constant as one polynomial instead of R x C; each step's numbers are then within a
few ulps, and a discharge of up to ~500 steps sums them. The end is continuous in those
numbers: where a last step's margin is a rounding away from zero one loop stops there and
the other a step later, back-interpolated to the same point. So 1e-9 relative is a bound
with room (measured: below 1e-12, printed by the test), far below the physics' doubt
(SOC_STEP's 0.5 %), and far above what a wrong index or step would give (>= 1e-4).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from battery.errors import BatteryInputError
from battery.ocv import OcvCurve
from battery.pack import PackSpec, load_pack_spec
from gcs.decision.usable import STEP_S, CellStates, Discharge, discharge_energy
from tests.decision.discharge_reference import reference_discharge

RELATIVE = 1e-9


def _specs() -> list[tuple[str, PackSpec]]:
    f450 = load_pack_spec()
    cell = f450.cell
    linear = replace(cell, ocv=OcvCurve(cell.ocv.soc_points, cell.ocv.voltage_points, "linear"))
    # 6S2P, its own floors (low ones: the SOC floor or the power limit comes first), a SOC
    # floor, the cell file's tables unscaled, and a linear OCV curve
    other = replace(f450, cell=linear, ns=6, np=2, v_min_v=(3.3, 1.6, 2.2, 1.8, 1.5, 1.9),
                    v_max_v=(4.2,) * 6, z_min=0.05, resistance_scale=0.6, ecm_capacity_ah=None)
    return [("f450", f450), ("6s2p linear", other)]


def _random_cells(rng: np.random.Generator, ns: int) -> CellStates:
    soc = rng.uniform(0.3, 1.0) + rng.normal(0.0, 0.05, ns)  # unequal cells
    low = rng.random(ns) < 0.05  # a cell below the ECM's table (held there) or below 0 (clipped)
    soc[low] = rng.uniform(-0.05, 0.12, low.sum())
    on_grid = rng.random(ns) < 0.1  # exactly on a table point: an interval's edge
    soc[on_grid] = rng.choice([0.1, 0.2, 0.5, 0.9, 1.0], on_grid.sum())
    soc = np.minimum(soc, 1.1)  # above the table: clipped to 1
    if rng.random() < 0.2:  # equal cells
        soc[:] = soc[0]
    return CellStates(
        soc=soc, sigma=rng.uniform(0.0, 0.03, ns), v_c1=rng.uniform(-0.01, 0.04, ns),
        v_c2=rng.uniform(-0.01, 0.02, ns), resistance_factor=rng.uniform(0.5, 2.5, ns),
        capacity_factor=rng.uniform(0.5, 1.2, ns), source="test",
        ocv_bias_v=None if rng.random() < 0.5 else rng.normal(0.0, 0.03, ns))


def _random_power(rng: np.random.Generator) -> float:
    kind = rng.random()
    if kind < 0.15:  # a few W: the 4 h time bound ends it
        return float(rng.uniform(1.0, 10.0))
    if kind < 0.3:  # at or past what the pack can give
        return float(rng.uniform(500.0, 3000.0))
    return float(np.exp(rng.uniform(np.log(30.0), np.log(600.0))))  # flight powers


def _agree(a: Discharge, b: Discharge) -> tuple[float, float]:
    assert a.ended_by == b.ended_by, (a, b)
    assert a.energy_j == pytest.approx(b.energy_j, rel=RELATIVE, abs=1e-9)
    assert a.time_s == pytest.approx(b.time_s, rel=RELATIVE, abs=1e-12)
    return (abs(a.energy_j - b.energy_j) / max(abs(b.energy_j), 1e-300),
            abs(a.time_s - b.time_s) / max(abs(b.time_s), 1e-300))


def test_compiled_discharge_gives_the_reference_numbers():
    rng = np.random.default_rng(2026)
    ends: set[str] = set()
    for name, spec in _specs():
        worst = 0.0
        for _ in range(150):
            cells = _random_cells(rng, spec.ns)
            power = _random_power(rng)
            offset = float(rng.choice([0.0, -3.0, 3.0]))
            step_s = float(rng.choice([STEP_S, 5.0]))
            got = discharge_energy(spec, cells, power, offset, step_s)
            want = reference_discharge(spec, cells, power, offset, step_s)
            worst = max(worst, *_agree(got, want))
            ends.add("zero" if want.ended_by.startswith("voltage") and want.energy_j == 0.0
                     else want.ended_by.split(",")[0])
        print(f"{name}: worst relative difference {worst:.1e}")
    # every way a discharge ends was compared (the draws are seeded: this is what they reach;
    # the SOC floor only on the low floors of the second pack)
    assert ends == {"power limit", "voltage floor", "SOC floor", "time bound", "zero"}, ends


def test_one_shared_table_serves_every_factor():
    """The table is built once per spec at factor 1: a change of factors between calls (every
    tick) must not reuse the previous call's numbers."""
    spec = load_pack_spec()
    rng = np.random.default_rng(7)
    cells = _random_cells(rng, spec.ns)
    cells = replace(cells, soc=np.full(spec.ns, 0.8))
    for rf in (1.0, 2.0, 0.7):
        moved = replace(cells, resistance_factor=np.full(spec.ns, rf))
        _agree(discharge_energy(spec, moved, 200.0), reference_discharge(spec, moved, 200.0))
    scaled = replace(spec, resistance_scale=0.5)  # another spec: its own table
    _agree(discharge_energy(scaled, cells, 200.0), reference_discharge(scaled, cells, 200.0))


def test_the_power_limit_reached_on_the_way():
    """Asked for nearly all the pack can give, it stops giving it as its voltage falls (its
    floors below half the EMF, where the power peaks)."""
    spec = replace(_specs()[1][1], v_min_v=(1.0,) * 6)
    cells = CellStates.rested(spec, 0.9, 0.0)
    model = spec.cell_model()
    e = float(np.sum(model.ocv.voltage(cells.soc)))
    r = float(np.sum(model.ecm_at(cells.soc).r0))
    want = reference_discharge(spec, cells, 0.98 * e * e / (4.0 * r))
    assert want.ended_by == "power limit" and want.energy_j > 0.0
    _agree(discharge_energy(spec, cells, 0.98 * e * e / (4.0 * r)), want)


@pytest.mark.parametrize("field", ["capacity_factor", "resistance_factor"])
def test_a_factor_that_is_not_positive_is_refused(field):
    spec = load_pack_spec()
    cells = CellStates.rested(spec, 0.8, 0.01)
    bad = np.ones(spec.ns)
    bad[2] = 0.0
    with pytest.raises(BatteryInputError, match=r"\[2\] must be > 0"):
        discharge_energy(spec, replace(cells, **{field: bad}), 200.0)
