"""`eepp battery fit`: a pack identified from a PyBaMM bench discharge, then used."""

import numpy as np
import pytest

from battery.fit import fit_bench_discharge
from battery.mismatch import run_case, trace_from_arrays
from battery.pack import load_pack_spec
from battery.sop import PulseResistance
from gcs.cli import main
from tests.battery import pybamm_truth


@pytest.fixture(scope="module")
def bench_csv(tmp_path_factory):
    """What a battery tester logs: 1 mV and 5 mA of noise (seeded)."""
    run = pybamm_truth.bench_discharge()
    i, v = run.noisy(11, voltage_sigma_v=0.001, current_sigma_a=0.005)
    path = tmp_path_factory.mktemp("fit") / "m50_gitt.csv"
    with open(path, "w") as fh:
        fh.write("# LG M50 (PyBaMM Chen2020 SPMe), 1C pulses of 5 %, 30 min rests\n")
        fh.write("t_s,current_a,voltage_v\n")
        for row in zip(run.t_s, i, v, strict=True):
            fh.write(",".join(f"{x:.6f}" for x in row) + "\n")
    return path, run, i, v


@pytest.fixture(scope="module")
def fitted_pack(bench_csv, tmp_path_factory):
    path = tmp_path_factory.mktemp("pack") / "m50.toml"
    rc = main(["battery", "fit", str(bench_csv[0]), "--out", str(path), "--ns", "1",
               "--v-min", "2.5", "--v-max", "4.2", "--c-rate", "3", "--pack", "f450_4s1p_3300"])
    assert rc == 0
    return load_pack_spec(path)


def test_fit_recovers_the_cell(bench_csv):
    _, run, i, v = bench_csv
    fit = fit_bench_discharge(run.t_s, i, v)
    assert fit.capacity_ah == pytest.approx(run.capacity_ah, rel=0.03)
    z = np.linspace(0.15, 0.95, 33)
    assert np.max(np.abs(fit.ocv_curve().voltage(z) - pybamm_truth.ocv(z))) < 0.03
    assert fit.rests >= 15 and fit.residual_rms_v < 0.025
    for k, value in fit.ecm.items():
        assert value > 0 and 0 < fit.ecm_sigma[k] < value, k
    assert fit.ecm["r1_ohm"] * fit.ecm["c1_f"] < fit.ecm["r2_ohm"] * fit.ecm["c2_f"]


@pytest.fixture(scope="module")
def hppc_fit():
    """The bench with HPPC pulses (10 s at 1C, 2C and 4C at every 10 % of SOC)."""
    run = pybamm_truth.bench_discharge(hppc_rates_c=(1.0, 2.0, 4.0))
    i, v = run.noisy(12, voltage_sigma_v=0.001, current_sigma_a=0.005)
    return fit_bench_discharge(run.t_s, i, v)


def test_fit_measures_the_pulse_resistance_at_each_rate(hppc_fit):
    p = hppc_fit.pulse
    assert p is not None and p.horizon_s == 10.0
    assert p.rate_c == pytest.approx([1.0, 2.0, 4.0], rel=0.03)
    assert all(z.size >= 7 for z in p.soc)
    # the 10 s drop the table gives against the cell's own, at SOCs and rates between the
    # pulses it was measured at
    for soc in (0.25, 0.45, 0.62, 0.85):
        rates, drops = p.drops_v(soc)
        for rate in (1.5, 3.0):
            assert np.interp(rate, rates, drops) == pytest.approx(
                pybamm_truth.pulse_drop_v(soc, rate), rel=0.05), (soc, rate)


def test_the_ecm_is_not_fitted_to_the_faster_pulses(hppc_fit, bench_csv):
    """The linear ECM from the HPPC bench is the one from the plain 1C bench: its 10 s
    step resistance to 10 % (fitted to the 4C pulses too, R1 and tau1 were 60 % off)."""
    _, run, i, v = bench_csv
    plain = fit_bench_discharge(run.t_s, i, v)
    assert plain.pulse is not None and plain.pulse.rate_c.size == 1  # its 1C pulses

    def r_10s(e):
        return e["r0_ohm"] + sum(e[r] * (1.0 - np.exp(-10.0 / (e[r] * e[c])))
                                 for r, c in (("r1_ohm", "c1_f"), ("r2_ohm", "c2_f")))
    assert r_10s(hppc_fit.ecm) == pytest.approx(r_10s(plain.ecm), rel=0.10)


def test_fitted_pack_file_is_a_pack(fitted_pack):
    spec = fitted_pack
    assert spec.ns == 1 and spec.cell.ocv.interpolation == "linear"
    assert spec.cell.ocv_sigma_v is not None and spec.cell.fit["residual_rms_v"] > 0
    # the tables as fitted: no capacity scaling of R
    assert spec.cell_model().ecm_at(np.array([0.5])).r0[0] == pytest.approx(
        spec.cell.ecm[0, 0])
    pulse = PulseResistance.from_cell(spec.cell)  # the 1C pulses' table reads back
    assert pulse is not None and pulse.rate_c.size == 1


@pytest.mark.parametrize("seed, soc0, minutes", [
    (22, 0.9, 15.0), (23, 0.7, 15.0),
    pytest.param(21, 1.0, 20.0, marks=[pytest.mark.slow, pytest.mark.xfail(
        strict=True, reason="known gap: 20 min at 1.2-2.6C from full (3.4 % RMSE, 17 % "
        "inside 3 sigma): the resistance state reads the SPMe's small-signal resistance "
        "(0.62x), and the current offset takes the drop it misses (+1.0 A)")]),
])
def test_ekf_on_a_different_flight_with_the_fitted_pack(fitted_pack, seed, soc0, minutes):
    run = pybamm_truth.flight(seed, minutes, soc0)
    trace = trace_from_arrays(run.t_s, run.current_a, run.voltage_v[:, None], run.soc[:, None])
    r = run_case("fitted", fitted_pack, trace, seed=seed)
    assert r.nonphysical_samples == 0
    assert r.soc_rmse <= 0.02, r.as_dict()
    assert r.inside_3sigma >= 0.95, r.as_dict()


def test_fit_says_what_is_wrong_with_a_bad_file(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,current_a,voltage_v\n0,1.0,3.9\n1,1.0,oops\n")
    assert main(["battery", "fit", str(bad), "--out", str(tmp_path / "p.toml"),
                 "--pack", "f450_4s1p_3300"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("eepp: error:") and "line 3" in err and "\n" not in err
    assert not (tmp_path / "p.toml").exists()
    short = tmp_path / "norest.csv"
    short.write_text("t_s,current_a,voltage_v\n" + "".join(
        f"{k},5.0,{4.1 - 0.001 * k}\n" for k in range(50)))
    assert main(["battery", "fit", str(short), "--out", str(tmp_path / "p.toml"),
                 "--pack", "f450_4s1p_3300"]) == 2
    assert "rests" in capsys.readouterr().err
