"""The per-cell EKF and the pack estimator: convergence, weak cell, modes, bad samples."""

import math

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter

from battery.baseline import Px4StyleEstimator
from battery.ekf import CellEkf, EkfNoise
from battery.errors import BatteryInputError
from battery.estimator import PackEstimator
from battery.evaluation import run_flight
from battery.flights import power_profile
from battery.measurement import Measurement
from battery.pack import Pack, load_pack_spec
from battery.simulate import simulate_power_trace
from battery.sop import discharge_limits


@pytest.fixture(scope="module")
def spec():
    return load_pack_spec()


def test_vectorised_filter_equals_filterpy_step_for_step(spec):
    model = spec.cell_model()
    noise = EkfNoise()
    ours = CellEkf(model, np.full(4, 0.7), np.full(4, 0.3), noise)
    ref = ExtendedKalmanFilter(dim_x=3, dim_z=1, dim_u=1)
    ref.x = np.array([0.0, 0.0, 0.7])
    ref.P = np.diag([noise.initial_vc_sigma_v**2] * 2 + [0.09])
    ref.R = np.eye(1)
    pack = Pack(spec, seed=0, initial_soc=0.8)  # the SOC stays inside [0, 1] (no projection)
    rng = np.random.default_rng(1)
    i_prev = 0.0
    for _ in range(200):
        dt = float(rng.uniform(0.05, 0.3))
        state = pack.step_power(float(rng.uniform(150, 350)), dt)
        i = state.current_a
        v = state.cell_voltages_v
        # filterpy with the same linearisation, cell 0
        z = ref.x[2]
        e = model.ecm_at(np.full(4, z))
        a1, a2 = math.exp(-dt / (e.r1[0] * e.c1[0])), math.exp(-dt / (e.r2[0] * e.c2[0]))
        b = np.array([[e.r1[0] * (1 - a1)], [e.r2[0] * (1 - a2)], [-dt / (3600 * model.capacity_ah[0])]])
        ref.F = np.diag([a1, a2, 1.0])
        ref.B = b
        ref.Q = noise.current_sigma_a**2 * (b @ b.T) + np.diag(
            [noise.vc_rw_v_per_sqrt_s**2 * dt] * 2 + [noise.soc_rw_per_sqrt_s**2 * dt])
        ref.predict(u=np.array([i_prev]))
        r0 = e.r0[0]
        ref.R = np.array([[noise.voltage_sigma_v**2 + (r0 * noise.current_sigma_a) ** 2]])

        def hj(x, i=i, e=e):
            return np.array([[-1.0, -1.0, float(model.ocv.slope(x[2])) - i * e.dr0_dz[0]]])

        def hx(x, i=i, r0=r0):
            return np.array([float(model.ocv.voltage(x[2])) - x[0] - x[1] - r0 * i])

        ref.update(np.array([v[0]]), hj, hx)
        ours.step(dt, i_prev, i, v, np.ones(4, bool))
        i_prev = i
        assert ours.x[0] == pytest.approx(ref.x, abs=1e-9)
        assert ours.p[0] == pytest.approx(ref.P, abs=1e-12)


def test_converges_from_a_30_percent_wrong_start(spec):
    run = run_flight(spec, "cruise", 3.0, seed=2, start_error=-0.3)
    assert run.ekf.converge_time_s <= 60.0
    err = np.abs(run.ekf_soc - run.truth_soc)
    assert err[run.t_s >= 60.0].max() < 0.02
    # (3-sigma coverage is the bench's figure: with the pack's resistance spread the
    # nominal-model filter is overconfident on single cells, see docs/battery.md)
    assert abs(run.ekf_soc[-1] - run.truth_soc[-1]) < 0.02
    assert np.diff(run.t_s).max() > 0.15  # samples were dropped: irregular time steps


def test_a_weak_cell_is_reported_as_the_weakest(spec):
    def weaken(pack):
        pack.weaken_cell(2, capacity_factor=0.8, resistance_factor=1.3)

    run = run_flight(spec, "cruise", 4.0, seed=5, start_error=0.0, weaken=weaken)
    assert run.weakest_cell == 2
    assert int(np.argmin(run.ekf_cell_soc[-1])) == 2
    assert abs(run.ekf_soc[-1] - run.trace.cell_soc[-1, 2]) <= min(0.03, 3 * run.ekf_sigma[-1])
    # the filter learned why: less capacity and more resistance than its neighbours
    ekf = run.extras["estimator"].filter
    others = [0, 1, 3]
    assert ekf.capacity_ah[2] < ekf.capacity_ah[others].min()
    assert ekf.resistance_factor[2] > ekf.resistance_factor[others].max()


def test_each_cells_sigma_is_honest(spec):
    # cells differ from the nominal table (spread) and the current sensor is biased: the
    # augmented filter must still keep each cell's error inside its own 3 sigma
    run = run_flight(spec, "aggressive", 3.0, seed=7, start_error=-0.3)
    for cell in run.ekf_cells:
        assert cell.coverage_3sigma >= 0.99
        assert cell.rmse < 0.01


def test_sop_is_voltage_limited_near_empty_and_c_rate_limited_when_full(spec):
    model = spec.cell_model()
    zeros = np.zeros(4)
    kw = dict(c_rate=spec.c_rate, v_min_v=np.array(spec.v_min_v), v_max_v=np.array(spec.v_max_v))
    full = discharge_limits(model, np.ones(4), np.zeros(4), zeros, zeros, **kw)
    assert full.limit == "c_rate"
    # with a SOC sigma, equation 29 ((z - 3 sigma) C_rate Q) is just below the C-rate at full;
    # the horizon form of the SOC limit leaves the C-rate in charge
    unsure = discharge_limits(model, np.ones(4), np.full(4, 0.005), zeros, zeros, **kw)
    assert unsure.limit == "soc"
    horizon = discharge_limits(model, np.ones(4), np.full(4, 0.005), zeros, zeros,
                               soc_limit="horizon", **kw)
    assert horizon.limit == "c_rate"
    assert full.current_a == pytest.approx(spec.c_rate * spec.capacity_ah)
    low = discharge_limits(model, np.full(4, 0.15), np.full(4, 0.005), zeros, zeros, **kw)
    assert low.limit == "voltage"
    assert low.current_a < full.current_a
    # the weakest cell (highest v_min, cell 0 at 3.679 V) limits the pack at the voltage limit
    assert low.weakest_cell == 0
    assert low.power_w < full.power_w
    # at the voltage limit the predicted terminal voltage is exactly v_min
    e = model.ecm_at(np.full(4, 0.15))
    tau1, tau2 = e.r1 * e.c1, e.r2 * e.c2
    r_h = e.r0 + e.r1 * (1 - np.exp(-10 / tau1)) + e.r2 * (1 - np.exp(-10 / tau2))
    v0 = model.ocv.voltage(0.15) - r_h[0] * low.current_a
    assert v0 == pytest.approx(spec.v_min_v[0])


def _samples(spec, seconds=60.0, seed=0):
    pack = Pack(spec, seed=seed, initial_soc=0.9)
    out = []
    for k in range(int(seconds * 10)):
        s = pack.step_power(250.0, 0.1)
        out.append((round((k + 1) * 0.1, 6), s))
    return pack, out


def test_pack_voltage_only_and_voltage_only_modes_are_flagged(spec):
    pack, samples = _samples(spec)
    per_pack = PackEstimator(spec, initial_soc=0.6, initial_soc_sigma=0.3)
    no_current = PackEstimator(spec, initial_soc=0.6, initial_soc_sigma=0.3)
    for t, s in samples:
        a = per_pack.update(Measurement(t, s.current_a, None, s.pack_voltage_v))
        b = no_current.update(Measurement(t, None, list(s.cell_voltages_v), s.pack_voltage_v))
    assert a.mode == "pack_voltage_only" and a.weakest_cell is None
    assert "pack_voltage_only" in a.flags and len(set(a.cell_soc)) == 1
    assert abs(a.soc - pack.cell_soc.mean()) < 0.03
    assert b.current_mode == "voltage_only" and "voltage_only" in b.flags
    # the voltage-only filter estimates the current (weakly observable); both are honest
    assert b.current_a > 0.0
    assert abs(a.soc - pack.cell_soc.mean()) < 3 * a.soc_sigma
    assert abs(b.soc - pack.cell_soc.min()) < 3 * b.soc_sigma + 0.01


def test_missing_cells_repeated_times_and_missing_current(spec):
    _, samples = _samples(spec, 20.0)
    est = PackEstimator(spec, initial_soc=0.9, initial_soc_sigma=0.05)
    for k, (t, s) in enumerate(samples):
        cells = list(s.cell_voltages_v) + [None] * 6  # MAVLink's 10 slots
        if k % 3 == 0:
            cells[1] = None  # cell 1 not measured this time
        if k % 7 == 0:
            cells[2] = float("nan")
        e = est.update(Measurement(t, None if k % 11 == 5 else s.current_a, cells, s.pack_voltage_v))
        if k == 50:
            again = est.update(Measurement(t, s.current_a, cells, s.pack_voltage_v))
            assert again.skipped_samples == 1 and again.t_s == e.t_s
            before = est.update(Measurement(t - 5.0, s.current_a, cells, s.pack_voltage_v))
            assert before.skipped_samples == 2
    assert e.missing_current_samples > 0 and "current_held" in e.flags
    assert all(math.isfinite(z) for z in e.cell_soc)


def test_resting_voltage_start(spec):
    pack = Pack(spec, seed=0, initial_soc=0.55)
    v = pack.model.terminal_voltage(pack.state, 0.0)
    est = PackEstimator(spec)
    e = est.update(Measurement(0.0, 0.0, list(v), float(v.sum())))
    assert np.allclose(e.cell_soc, pack.cell_soc, atol=1e-6)


def test_px4_style_baseline_counts_coulombs_and_reads_voltage(spec):
    pack, samples = _samples(spec, 30.0)
    base = Px4StyleEstimator(spec)
    for t, s in samples:
        e = base.update(Measurement(t, s.current_a, None, s.pack_voltage_v))
    drawn_ah = samples[-1][1].charge_drawn_c / 3600.0
    assert base.discharged_ah == pytest.approx(drawn_ah, rel=0.01)
    assert 0.0 <= e.soc <= 1.0 and math.isnan(e.soc_sigma)
    assert base.r_estimate >= 0.0


def test_telemetry_conventions_for_unmeasured_cells(spec):
    pack, samples = _samples(spec, 5.0)
    t, s = samples[0]
    est = PackEstimator(spec)
    # MAVLink: pack voltage in cell 0, the other slots empty -> pack voltage only
    e = est.update(Measurement(t, s.current_a, [s.pack_voltage_v] + [None] * 9, None))
    assert e.mode == "pack_voltage_only"
    # PX4 logs: 0 V = not measured
    est = PackEstimator(spec)
    cells = list(s.cell_voltages_v)
    cells[3] = 0.0
    e = est.update(Measurement(t, s.current_a, cells + [0.0] * 10, s.pack_voltage_v))
    assert e.mode == "per_cell"
    with pytest.raises(BatteryInputError, match=r"cell_voltages_v\[1\] = 12\.0 V"):
        est.update(Measurement(t + 1, s.current_a, [3.9, 12.0, 3.9, 3.9], None))
    with pytest.raises(BatteryInputError, match="expected ns = 4"):
        est.update(Measurement(t + 1, s.current_a, [3.9, 3.9, 3.9], None))


def test_start_from_a_loaded_voltage_mid_flight(spec):
    # the estimator joins two minutes into a cruise: no SOC given, the pack under load, its
    # RC branches charged. It cannot tell the sag from a low SOC at once: its sigma must say
    # so, and it must find the SOC as the RC voltages show themselves (minutes).
    t, p = power_profile("cruise", 9.0, seed=3, dt_s=0.2)  # 5 Hz telemetry
    trace = simulate_power_trace(spec, t, p, seed=3)
    est = PackEstimator(spec)
    errors, sigmas = [], []
    for k in range(600, trace.t_s.size):
        e = est.update(Measurement(float(trace.t_s[k]), float(trace.current_a[k]),
                                   trace.cell_voltages_v[k].tolist(), None))
        errors.append(abs(e.soc - trace.soc[k]))
        sigmas.append(e.soc_sigma)
    errors, sigmas = np.array(errors), np.array(sigmas)
    assert errors[0] > 0.05  # the loaded voltage does read low at first
    assert np.mean(errors <= 3 * sigmas) >= 0.99
    assert errors[-200:].max() < 0.02


def _steady_flight(spec, est, seed, weak=None, noise_v=0.005):
    """A rested sample, then a take-off and a long steady cruise at 1 Hz (the current nearly
    constant: the resistance shows mainly at the two steps), cell voltages with sensor noise."""
    rng = np.random.default_rng(seed)
    pack = Pack(spec, seed=seed, initial_soc=0.9)
    if weak is not None:
        pack.weaken_cell(weak[0], capacity_factor=weak[1], resistance_factor=weak[2])
    t = 0.0
    for power, seconds in ((0.0, 1.0), (195.0, 13.0), (157.0, 150.0)):
        for _ in range(int(seconds)):
            s = pack.step_power(power, 1.0)
            v = s.cell_voltages_v + noise_v * rng.standard_normal(spec.ns)
            est.update(Measurement(t, s.current_a, [float(x) for x in v], float(np.sum(v))))
            t += 1.0
    return pack


@pytest.mark.parametrize("seed, weak", [(7, (2, 0.7, 2.0)), (3, (0, 0.75, 2.3)), (11, (3, 0.85, 1.7))])
def test_a_worn_cell_unlike_its_siblings_is_filtered_again_with_a_worn_cells_prior(spec, seed, weak):
    """A cell worn beyond the 10 % resistance prior on a steady flight: under that prior alone
    its resistance stays far below the truth (its sag read as a lower SOC); found unlike its
    siblings, it is filtered again from its first sample and its resistance is learnt."""
    k, _, r_true = weak
    est = PackEstimator(spec)
    pack = _steady_flight(spec, est, seed, weak)
    assert list(np.flatnonzero(est.unlike_siblings)) == [k]
    assert "cell_unlike_siblings" in est.estimate.flags
    r = est.filter.resistance_factor / pack.resistance_factor
    assert abs(r[k] - 1.0) < 0.2, r
    never = PackEstimator(spec, noise=EkfNoise(unlike_siblings_threshold=1e9))
    _steady_flight(spec, never, seed, weak)
    assert not never.unlike_siblings.any()
    assert never.filter.resistance_factor[k] / pack.resistance_factor[k] < r[k]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matched_cells_are_not_found_unlike_their_siblings(spec, seed):
    est = PackEstimator(spec)
    _steady_flight(spec, est, seed)
    assert not est.unlike_siblings.any()
    run = run_flight(spec, "aggressive", 4.0, seed=seed, start_error=0.0)
    assert not run.extras["estimator"].unlike_siblings.any()
