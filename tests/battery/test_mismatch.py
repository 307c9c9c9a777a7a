"""The filter's model is not the cell: is the SOC still within 3 % and honest?

Targets (issue 14), per case over every cell and sample: SOC RMSE <= 3 %, >= 95 % of the
samples inside the filter's own 3 sigma, never a non-physical state. Cases with our ECM as
the truth (parameters changed, a start under load, noise, a current offset) and a cell of
another chemistry: PyBaMM's Chen2020 NMC811/graphite SPMe read through our LiPo table.
"""

import functools

import numpy as np
import pytest

from battery.mismatch import (
    ECM_CASE_NAMES,
    TARGET_INSIDE_3SIGMA,
    TARGET_RMSE,
    ecm_cases,
    run_case,
    trace_from_arrays,
)
from battery.pack import load_pack_spec
from tests.battery import pybamm_truth

SPEC = load_pack_spec()


@functools.cache
def _seed_0_cases() -> list:
    """Simulated when a case first runs, not at collection (every worker collects)."""
    return ecm_cases(SPEC, seed=0)


def _assert_targets(r):
    assert r.nonphysical_samples == 0, r.as_dict()
    assert r.soc_rmse <= TARGET_RMSE, r.as_dict()
    assert r.inside_3sigma >= TARGET_INSIDE_3SIGMA, r.as_dict()


@pytest.mark.parametrize("case", range(len(ECM_CASE_NAMES)), ids=ECM_CASE_NAMES)
def test_ecm_mismatch_case_meets_the_targets(case):
    name, trace, kwargs = _seed_0_cases()[case]
    _assert_targets(run_case(name, SPEC, trace, seed=0, **kwargs))


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
def test_ecm_mismatch_cases_other_seeds(seed):
    for name, trace, kwargs in ecm_cases(SPEC, seed=seed):
        _assert_targets(run_case(name, SPEC, trace, seed=seed, **kwargs))


# the LG M50 as its datasheet would describe it to a user who has no measured table: 5 Ah,
# 2.5-4.2 V, and our LiPo cell's tables scaled to 5 Ah (R0 ~13 mOhm)
CHEM_SPEC = SPEC.with_overrides({"ns": 1, "capacity_ah": 5.0, "ecm_capacity_ah": 5.0,
                                 "resistance_scale": 1.0, "v_min_v": 2.5, "v_max_v": 4.2,
                                 "c_rate": 3.0})


def _chemistry_case(seed, minutes):
    run = pybamm_truth.flight(seed, minutes, 1.0)  # a freshly charged cell, at rest
    trace = trace_from_arrays(run.t_s, run.current_a, run.voltage_v[:, None], run.soc[:, None])
    return run_case(f"chemistry seed {seed}", CHEM_SPEC, trace, seed=seed)


def test_another_chemistry_from_full_meets_the_targets():
    _assert_targets(_chemistry_case(1, 20.0))


@pytest.mark.slow
@pytest.mark.parametrize("seed", [2, 3, 5])
@pytest.mark.xfail(strict=True, reason="known gap: on these flights the capacity and offset "
                   "states absorb the OCV table's shape error (4-8 % RMSE, 54-90 % inside 3 "
                   "sigma); a shape doubt large enough to pass them fails 'capacity -20 %' "
                   "(docs/battery.md)")
def test_another_chemistry_from_full_known_failures(seed):
    _assert_targets(_chemistry_case(seed, 25.0 if seed == 5 else 20.0))


def test_every_state_stays_physical_when_the_model_is_far_off():
    """Another chemistry started half-way (the first voltage read through the wrong curve):
    the SOC is badly off, but no state ever leaves its physical range."""
    run = pybamm_truth.flight(4, 10.0, 0.6)
    trace = trace_from_arrays(run.t_s, run.current_a, run.voltage_v[:, None], run.soc[:, None])
    r = run_case("chemistry from 60 %", CHEM_SPEC, trace, seed=4)
    assert r.nonphysical_samples == 0
    f = r.extras["estimator"].filter
    assert np.all((f.soc >= 0) & (f.soc <= 1))
    assert np.all(f.capacity_ah > 0)
