"""SOP checked against the cell: the power PyBaMM's cell really delivers for 10 s.

The pack is fitted (`battery.fit`) on a PyBaMM bench discharge of 1C pulses with HPPC
pulses (10 s at 1C, 2C, 4C at every 10 % of SOC); the filter then runs on a different
PyBaMM flight, and its SOP after the flight is compared with the largest constant current
the SPMe holds for 10 s from the flight's final state without falling below v_min
(pybamm_truth.max_current_for), times the voltage it ends at. The flights' states and
limits are not the bench's: SOC 0.2-0.9 after 3-15 min at 0.6-2.6C, v_min 3.0-3.4 V.
"""

import numpy as np
import pytest

from battery.errors import BatteryInputError
from battery.fit import fit_bench_discharge, write_pack
from battery.mismatch import run_case, trace_from_arrays
from battery.pack import load_pack_spec
from battery.sop import PULSE, PulseResistance, discharge_limits
from tests.battery import pybamm_truth

V_MIN = 3.4  # per cell: high enough that the voltage, not the C-rate, limits


@pytest.fixture(scope="module")
def fitted_pack(tmp_path_factory):
    bench = pybamm_truth.bench_discharge(hppc_rates_c=(1.0, 2.0, 4.0))
    i, v = bench.noisy(11, voltage_sigma_v=0.001, current_sigma_a=0.005)
    path, _ = write_pack(fit_bench_discharge(bench.t_s, i, v),
                         tmp_path_factory.mktemp("sop") / "m50.toml", name="m50", ns=1,
                         v_min_v=V_MIN, v_max_v=4.2, c_rate=10.0, sources=["PyBaMM bench"])
    return load_pack_spec(path)


@pytest.fixture(scope="module")
def after_flight(fitted_pack):
    """The estimator after flight (seed, minutes, soc0) with the pack's v_min set: each run
    once, as the published SOP's test reads the run of its flight's other case."""
    runs = {}

    def run(seed, minutes, soc0, v_min):
        key = (seed, minutes, soc0, v_min)
        if key not in runs:
            runs[key] = _after_flight(fitted_pack.with_overrides({"v_min_v": v_min}), seed,
                                      minutes, soc0)
        return runs[key]
    return run


def _after_flight(spec, seed, minutes, soc0):
    run = pybamm_truth.flight(seed, minutes, soc0)
    trace = trace_from_arrays(run.t_s, run.current_a, run.voltage_v[:, None], run.soc[:, None])
    return run_case("sop", spec, trace, seed=seed, sop_interval_s=0.0).extras["estimator"]


def _true_power(spec, seed, minutes, soc0, v_min):
    i_true, v_end = pybamm_truth.max_current_for(seed, minutes, soc0, spec.sop_horizon_s,
                                                 v_min, 100.0)
    return i_true * v_end


def _limits(spec, z, sigma, v1, v2, **kw):
    return discharge_limits(spec.cell_model(), z, sigma, v1, v2, c_rate=spec.c_rate,
                            v_min_v=np.asarray(spec.v_min_v), v_max_v=np.asarray(spec.v_max_v),
                            z_min=spec.z_min, horizon_s=spec.sop_horizon_s,
                            pulse=PulseResistance.from_cell(spec.cell), **kw)


def sop_of_the_filters_model(est):
    """The SOP with the filter's whole voltage model (the table's OCV plus its OCV bias,
    its resistance factor) and the pack's measured pulse resistance for the step from the
    present current: what the estimator publishes once it passes these."""
    f = est.filter
    return _limits(est.spec, f.soc, f.soc_sigma, f.v_c1, f.v_c2,
                   resistance_factor=f.resistance_factor,
                   ocv_bias_v=f.x[:, f.state_names.index("ocv_bias")],
                   current_a=est.estimate.current_a + f.current_offset_a)


def _gap(figure, why):
    return pytest.mark.xfail(strict=True, reason=f"known gap ({figure}): {why}")


CLIFF = ("the true SOP current is 4-5C after a flight; within the 10 s the SPMe's voltage "
         "falls off a cliff that a pulse resistance measured from rest does not show: the "
         "electrolyte runs out (311-441 mol/m3 at the flight's end, 0 at 10 s; from rest "
         "339-441 left), which no linear ECM state holds (docs/battery.md)")
CONSERVATIVE = ("conservative, SOC 0.3-0.4 after 6-15 min at ~1.2C: 15-56 mV of margin, the "
                "filter's voltage 11-18 mV low there, the step from rest 12 % short")


# (seed, minutes, soc0, v_min); in the comments the measured error of this SOP and of the
# one published before (the filter's resistance factor without its OCV bias, the ECM)
@pytest.mark.slow
@pytest.mark.parametrize("seed, minutes, soc0, v_min", [
    (22, 15.0, 0.9, 3.4),  # -1.3 % / +60 %
    (28, 12.0, 0.6, 3.2),  # -0.6 % / +18 %
    (31, 4.0, 0.3, 3.2),  # -0.9 % / +18 %
    pytest.param(23, 15.0, 0.7, 3.4, marks=_gap("-6.7 % / +83 %", CONSERVATIVE)),
    pytest.param(30, 6.0, 0.45, 3.3, marks=_gap("-6.8 % / +57 %", CONSERVATIVE)),
    pytest.param(24, 8.0, 0.5, 3.4, marks=_gap("+9.9 % / +120 %", "a 0.6C SOP current "
                 "(3.3 A): the 5.5 mV the filter's voltage is low are 10 % of it")),
    pytest.param(29, 3.0, 0.95, 3.4, marks=_gap("+44 % / +14 %", CLIFF)),
    pytest.param(26, 10.0, 1.0, 3.2, marks=_gap("+61 % / +39 %", CLIFF)),
    pytest.param(27, 5.0, 0.8, 3.0, marks=_gap("+51 % / +54 %", CLIFF)),
])
def test_sop_of_the_filters_model_is_within_5_percent(after_flight, seed, minutes, soc0, v_min):
    est = after_flight(seed, minutes, soc0, v_min)
    spec = est.spec
    sop = sop_of_the_filters_model(est)
    assert sop.limit == "voltage" and sop.resistance == PULSE
    assert sop.power_w == pytest.approx(_true_power(spec, seed, minutes, soc0, v_min), rel=0.05)


@pytest.mark.slow
def test_the_cliff_after_a_flight_is_the_electrolyte_running_out(fitted_pack):
    """Why the SOP misses at 4-5C after a flight (CLIFF): at the true SOP current the
    SPMe's electrolyte runs out at the end of the horizon, after a flight and not from
    rest at the same SOC, while the voltage falls off a cliff in the last half second.
    A linear ECM has no such limit; no pulse from rest measures the state it depends on."""
    seed, minutes, soc0, v_min = 29, 3.0, 0.95, 3.4
    horizon = fitted_pack.sop_horizon_s
    i_true, _ = pybamm_truth.max_current_for(seed, minutes, soc0, horizon, v_min, 100.0)
    after = pybamm_truth.hold_after_flight(seed, minutes, soc0, i_true, horizon)
    rest = pybamm_truth.hold_from_rest(float(pybamm_truth.flight(seed, minutes, soc0).soc[-1]),
                                       i_true, horizon)

    def speed_up(run):
        """How much faster the voltage falls in the last 5 % of the horizon than from
        the middle to there (V/s over V/s)."""
        mid, last = (int(np.searchsorted(run.t_s, f * horizon)) for f in (0.5, 0.95))
        v, t = run.voltage_v, run.t_s
        return ((v[last] - v[-1]) / (t[-1] - t[last])) / ((v[mid] - v[last]) / (t[last] - t[mid]))

    assert after.electrolyte_min_mol_m3[0] < 500.0  # of 1000 at rest: the flight's
    assert after.electrolyte_min_mol_m3[-1] < 50.0
    assert speed_up(after) > 2.0
    assert rest.electrolyte_min_mol_m3[-1] > 300.0
    assert speed_up(rest) < 1.5


@pytest.mark.slow
@pytest.mark.parametrize("soc, v_min", [
    (0.85, 3.4), (0.6, 3.5), (0.35, 3.3),  # -0.2 %, -0.7 %, +0.8 % (the ECM: -28, -17, -17 %)
    pytest.param(0.23, 3.2, marks=pytest.mark.xfail(strict=True, reason=(
        "known gap: -6.0 % (conservative); below SOC 0.3 the resistance rises steeply and "
        "the 2C/4C pulses are 12 % of SOC apart"))),
])
def test_sop_at_rest_is_within_5_percent(fitted_pack, soc, v_min):
    """A pack at rest (before take-off): the filter's SOC is the rested voltage's on the
    fitted OCV curve, no polarisation. The ECM's 10 s resistance alone (no pulse table)
    gave -17 to -28 % here: the cell's 10 s resistance falls from ~29 mOhm at 1C to ~20
    at 4-7C, the SOP's current."""
    spec = fitted_pack.with_overrides({"v_min_v": v_min, "c_rate": 20.0})
    z = np.atleast_1d(spec.cell.ocv.soc(pybamm_truth.ocv(np.array([soc]))))
    sop = _limits(spec, z, np.zeros(1), np.zeros(1), np.zeros(1))
    assert sop.limit == "voltage" and sop.resistance == PULSE
    i_true, v_end = pybamm_truth.max_current_from_rest(soc, spec.sop_horizon_s, v_min, 150.0)
    assert sop.power_w == pytest.approx(i_true * v_end, rel=0.05)


@pytest.mark.slow
@pytest.mark.parametrize("soc, v_min", [(0.75, 3.4), (0.45, 3.3)])
def test_sop_at_rest_of_a_pack_fitted_cold_is_within_5_percent(tmp_path, soc, v_min):
    """At 5 degC the cell's kinetics are slower (Arrhenius, 35 kJ/mol): a bench at 5 degC,
    the SOP at rest at 5 degC, at SOCs and limits the bench did not pulse at."""
    bench = pybamm_truth.bench_discharge(hppc_rates_c=(1.0, 2.0, 4.0), temperature_c=5.0)
    i, v = bench.noisy(13, voltage_sigma_v=0.001, current_sigma_a=0.005)
    path, _ = write_pack(fit_bench_discharge(bench.t_s, i, v), tmp_path / "m50_5c.toml",
                         name="m50_5c", ns=1, v_min_v=v_min, v_max_v=4.2, c_rate=20.0,
                         sources=["PyBaMM bench at 5 degC"])
    spec = load_pack_spec(path)
    z = np.atleast_1d(spec.cell.ocv.soc(pybamm_truth.ocv(np.array([soc]))))
    sop = _limits(spec, z, np.zeros(1), np.zeros(1), np.zeros(1))
    assert sop.limit == "voltage" and sop.resistance == PULSE
    i_true, v_end = pybamm_truth.max_current_from_rest(soc, spec.sop_horizon_s, v_min, 150.0,
                                                       temperature_c=5.0)
    assert sop.power_w == pytest.approx(i_true * v_end, rel=0.05)


@pytest.mark.slow
def test_published_sop_is_within_5_percent_of_what_the_cell_delivers(after_flight):
    seed, minutes, soc0 = 22, 15.0, 0.9
    est = after_flight(seed, minutes, soc0, V_MIN)
    sop = est.sop
    assert sop.limit == "voltage"
    assert sop.power_w == pytest.approx(_true_power(est.spec, seed, minutes, soc0, V_MIN),
                                        rel=0.05)


def _linear_table(spec, soc, r_ohm):
    """A table that says the cell is linear: the same 10 s resistance at every rate."""
    k = np.argsort(soc)
    return PulseResistance.from_doc({"horizon_s": 10.0, "rate_c": [1.0, 2.0, 4.0],
                                     "soc": [soc[k].tolist()] * 3, "r_ohm": [r_ohm[k].tolist()] * 3},
                                    "test", spec.cell.capacity_ah)


def test_a_linear_pulse_table_gives_the_ecms_sop():
    """The pulse path and the ECM path agree where they should: a linear cell, at rest and
    under load, with the filter's bias and resistance factor."""
    spec = load_pack_spec("f450_4s1p_3300")
    model = spec.cell_model()
    z = np.array([0.8, 0.6, 0.4, 0.5])
    e = model.ecm_at(z)
    r_h = e.r0 + sum(r * (1.0 - np.exp(-10.0 / (r * c))) for r, c in ((e.r1, e.c1), (e.r2, e.c2)))
    # the table's R is of the cell file's cell: D = R c Q_cell = r_h i
    table = _linear_table(spec, z, r_h * spec.group_capacity_ah / spec.cell.capacity_ah)
    kw = dict(c_rate=spec.c_rate, v_min_v=np.full(4, 3.6), v_max_v=np.full(4, 4.2),
              ocv_bias_v=np.array([0.0, -0.02, 0.01, -0.05]))
    for v1, v2, i_now in ((np.zeros(4), np.zeros(4), 0.0),
                          (np.full(4, 0.03), np.full(4, 0.02), 8.0)):
        ecm = discharge_limits(model, z, np.full(4, 0.01), v1, v2, **kw)
        pulse = discharge_limits(model, z, np.full(4, 0.01), v1, v2, pulse=table,
                                 current_a=i_now, **kw)
        assert (ecm.resistance, pulse.resistance) == ("ecm", PULSE)
        np.testing.assert_allclose(pulse.cell_current_a, ecm.cell_current_a, rtol=1e-9)
        assert pulse.power_w == pytest.approx(ecm.power_w, rel=1e-9)
    other = discharge_limits(model, z, np.full(4, 0.01), v1, v2, pulse=table, current_a=8.0,
                             horizon_s=5.0, **kw)
    assert other.resistance == "ecm"  # the table is for 10 s: not used for another horizon


def test_a_bad_pulse_table_says_what_is_wrong():
    spec = load_pack_spec("f450_4s1p_3300")
    good = {"horizon_s": 10.0, "rate_c": [1.0, 2.0], "soc": [[0.2, 0.8], [0.2, 0.8]],
            "r_ohm": [[0.03, 0.03], [0.025, 0.025]]}
    for change, words in (({"rate_c": [2.0, 1.0]}, "rate_c"),
                          ({"r_ohm": [[0.03, -0.01], [0.025, 0.025]]}, "r_ohm[0][1]"),
                          ({"soc": [[0.2, 0.8]]}, "one list per rate"),
                          ({"horizon_s": None}, "horizon_s")):
        doc = {k: v for k, v in {**good, **change}.items() if v is not None}
        with pytest.raises(BatteryInputError) as err:
            PulseResistance.from_doc(doc, "m50_cell.toml: [fit.pulse_resistance]",
                                     spec.cell.capacity_ah)
        assert words in str(err.value) and "\n" not in str(err.value)
