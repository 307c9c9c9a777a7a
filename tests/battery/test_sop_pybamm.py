"""SOP checked against the cell: the power PyBaMM's cell really delivers for 10 s."""

import pytest

from battery.fit import fit_bench_discharge, write_pack
from battery.mismatch import run_case, trace_from_arrays
from battery.pack import load_pack_spec
from tests.battery import pybamm_truth

V_MIN = 3.4  # per cell: high enough that the voltage, not the C-rate, limits


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="known gap: the fitted pack's SOP is 60-80 % above what "
                   "the SPMe cell holds for 10 s at 2-4C (its 10 s resistance at that rate is "
                   "~1.6x the one fitted from 1C pulses)")
def test_published_sop_is_within_5_percent_of_what_the_cell_delivers(tmp_path):
    bench = pybamm_truth.bench_discharge()
    i, v = bench.noisy(11, voltage_sigma_v=0.001, current_sigma_a=0.005)
    path, _ = write_pack(fit_bench_discharge(bench.t_s, i, v), tmp_path / "m50.toml",
                         name="m50", ns=1, v_min_v=V_MIN, v_max_v=4.2, c_rate=10.0,
                         sources=["PyBaMM bench"])
    spec = load_pack_spec(path)
    seed, minutes, soc0 = 22, 15.0, 0.9
    run = pybamm_truth.flight(seed, minutes, soc0)
    trace = trace_from_arrays(run.t_s, run.current_a, run.voltage_v[:, None], run.soc[:, None])
    est = run_case("sop", spec, trace, seed=seed, sop_interval_s=0.0).extras["estimator"]
    sop = est.sop
    assert sop.limit == "voltage"
    i_true, v_end = pybamm_truth.max_current_for(seed, minutes, soc0, spec.sop_horizon_s,
                                                 V_MIN, 80.0)
    assert sop.power_w == pytest.approx(i_true * v_end, rel=0.05)
