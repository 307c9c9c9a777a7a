"""The bank of OCV curves (battery.ocv_bank): its tables, its weights, its mixture."""

from __future__ import annotations

import re
from dataclasses import replace

import numpy as np
import pytest

from battery.ekf import CellEkf, CellLookup
from battery.errors import BatteryInputError
from battery.estimator import PackEstimator
from battery.flights import power_profile
from battery.measurement import Measurement
from battery.mismatch import ecm_cases, run_case
from battery.ocv_bank import WEIGHT_FLOOR, OcvBank, bank_tables, load_ocv_table
from battery.pack import Pack, load_pack_spec
from battery.simulate import simulate_power_trace

# the LG M50 sets the PyBaMM tests use as the truth: never in the bank
TRUTH_SETS = {"Chen2020", "OKane2022", "ORegan2022"}


@pytest.fixture(scope="module")
def spec():
    return load_pack_spec()


def test_tables_load_monotonic_and_cited():
    tables = bank_tables()
    assert len(tables) >= 5
    for t in tables:
        v = t.curve.voltage(np.linspace(0.0, 1.0, 501))
        assert np.all(np.diff(v) > 0.0), t.name
        assert 1.9 < v[0] < v[-1] < 4.3
        text = re.sub(r"\n#\s*", " ", t.source_path.read_text())  # the comment as one line
        assert "Source: PyBaMM's" in text and "J. Electrochem. Soc." in text, t.name
        set_name = text.split('parameter_set = "')[1].split('"')[0]
        assert set_name not in TRUTH_SETS
    assert load_ocv_table(tables[0].name).name == tables[0].name


def test_one_curve_lookup_and_bank_are_the_single_filter_bit_for_bit(spec):
    model = spec.cell_model()
    z = np.linspace(-0.05, 1.05, model.n)
    a = CellLookup(model).evaluate(z)[0].copy()
    b = CellLookup(model, ocv_curves=[model.ocv] * model.n).evaluate(z)[0]
    assert np.array_equal(a, b)
    z0, s0 = np.full(4, 0.8), np.full(4, 0.1)
    one = CellEkf(model, z0, s0, estimate_offset=True, estimate_capacity=True,
                  estimate_resistance=True, estimate_ocv_bias=True)
    bank = OcvBank(model, ["declared"], [model.ocv], z0, s0, None, True, True, True, True)
    rng = np.random.default_rng(3)
    for k in range(200):
        v = 3.95 - 0.0005 * k + 0.002 * rng.standard_normal(4)
        mask = rng.random(4) > 0.2
        one.step(0.1, 12.0, 12.5, v, mask)
        bank.step(0.1, 12.0, 12.5, v, mask)
    assert np.array_equal(one.x, bank.filters.x) and np.array_equal(one.p, bank.filters.p)
    assert np.array_equal(one.soc, bank.soc)
    assert np.array_equal(one.soc_sigma, bank.soc_sigma)
    assert bank.weights.tolist() == [1.0]


def _run(spec, truth_spec, seed=0, minutes=6.0, z0=0.95):
    t, p = power_profile("cruise", minutes, seed=seed)
    trace = simulate_power_trace(truth_spec, t, p, pack=Pack(truth_spec, seed=seed, initial_soc=z0))
    return run_case("bank", spec, trace, seed=seed, ocv_bank=True)


def test_weights_sum_to_one_and_mixture_variance(spec):
    r = _run(spec, spec)
    bank = r.extras["estimator"].filter
    assert isinstance(bank, OcvBank)
    w = bank.weights
    assert w.sum() == pytest.approx(1.0, abs=1e-12)
    assert np.all(w >= 0.99 * WEIGHT_FLOOR)  # floored, then normalised
    k, n = len(bank.curves), bank.n_cells
    z = bank.filters.soc.reshape(k, n)
    var = bank.filters.p[:, 2, 2].reshape(k, n)
    mean = w @ z
    np.testing.assert_allclose(bank.soc, mean, rtol=1e-12)
    # the spread of the means is in the published sigma, beside the weighted variances
    np.testing.assert_allclose(bank.soc_sigma**2, w @ var + w @ (z - mean) ** 2, rtol=1e-10)
    assert np.all(w @ (z - mean) ** 2 > 0)  # the curves disagree: a spread the sigma must carry


def test_declared_chemistry_wins_on_its_own_ecm_truth(spec):
    """The LiPo (LCO) table's own cell: the weight goes to it and to the bank's other LCO
    curve that differs from it by what the OCV-bias state takes up (Ai2020: 6 minutes
    from 95 % do not tell the two apart), the other chemistries fall to their floor, and
    the mixture meets the targets."""
    name, trace, kw = ecm_cases(spec, seed=0)[0]
    assert name == "matched"
    r = run_case(name, spec, trace, seed=0, ocv_bank=True, **kw)
    bank = r.extras["estimator"].filter
    assert bank.names[0] == spec.cell.name
    lco = [bank.names.index(spec.cell.name), bank.names.index("ai2020_lco")]
    assert bank.weights[lco].sum() > 0.95
    assert r.met


@pytest.mark.parametrize("chemistry", ["mohtat2020_nmc532", "kim2011_nca"])
def test_a_cell_of_a_bank_chemistry_is_found(spec, chemistry):
    table = load_ocv_table(chemistry)
    truth = replace(spec, cell=replace(spec.cell, ocv=table.curve))
    r = _run(spec, truth, minutes=8.0)
    bank = r.extras["estimator"].filter
    assert bank.names[bank.best] == chemistry
    assert r.inside_3sigma >= 0.95


def test_pack_setting_switches_the_bank(spec):
    on = spec.with_overrides({"ocv_candidates": "chemistries"})
    off = spec.with_overrides({"ocv_candidates": "declared"})
    assert on.ocv_bank and not off.ocv_bank
    assert on.to_dict()["ocv_candidates"] == "chemistries"
    est = PackEstimator(on, initial_soc=0.9)
    est.update(Measurement(0.0, 1.0, [4.0, 4.0, 4.0, 4.0], 16.0))
    assert isinstance(est.filter, OcvBank)
    with pytest.raises(BatteryInputError, match="ocv_candidates"):
        spec.with_overrides({"ocv_candidates": "all"})
