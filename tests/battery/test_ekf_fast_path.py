"""The EKF's fast single-pack step: its lookup table and its bookkeeping match the model."""

import numpy as np
import pytest

from battery.cell import CellModel
from battery.ekf import C1, C2, OCV, R0, R1, R2, SLOPE, TAU1, TAU2, CellEkf, CellLookup
from battery.pack import load_pack_spec
from battery.sop import discharge_limits


@pytest.fixture(scope="module")
def model():
    spec = load_pack_spec()
    # cells that differ, so a mixed-up cell index shows
    return CellModel(spec.cell, np.array([3.3, 3.0, 3.5, 3.2]), np.array([0.26, 0.3, 0.22, 0.28]))


def test_lookup_equals_ocv_curve_and_ecm_everywhere(model):
    n = model.n
    grid = np.union1d(model.ocv.soc_points, model.params.ecm_soc)
    # table points (both sides), between them, and beyond both ends
    z = np.concatenate((grid, np.nextafter(grid, -1.0), np.linspace(-0.2, 1.2, 701)))
    z = np.resize(z, (z.size + n - 1) // n * n)
    points = z.size // n
    lookup = CellLookup(model, points=points)
    values, coef = lookup.evaluate(z)
    zc = z.reshape(points, n)
    ecm = [model.ecm_at(row) for row in zc]
    expect = {
        OCV: model.ocv.voltage(zc), SLOPE: model.ocv.slope(zc),
        R0: [e.r0 for e in ecm], R1: [e.r1 for e in ecm], R2: [e.r2 for e in ecm],
        C1: [e.c1 for e in ecm], C2: [e.c2 for e in ecm],
        TAU1: [e.r1 * e.c1 for e in ecm], TAU2: [e.r2 * e.c2 for e in ecm],
    }
    for row, want in expect.items():
        want = np.ravel(want)
        assert values[:, row] == pytest.approx(want, rel=1e-12, abs=1e-12), row
    assert coef[:, R0, 2] == pytest.approx(np.ravel([e.dr0_dz for e in ecm]), rel=1e-9, abs=1e-12)


def test_a_cell_not_measured_only_predicts_even_with_a_nan_voltage(model):
    a = CellEkf(model, np.full(4, 0.8), np.full(4, 0.1), None, True, True, True)
    b = CellEkf(model, np.full(4, 0.8), np.full(4, 0.1), None, True, True, True)
    volts = np.array([3.95, 3.96, 3.94, 3.95])
    mask = np.array([True, False, True, True])
    for _ in range(5):
        a.step(0.1, 10.0, 10.0, volts, np.ones(4, bool))
        b.step(0.1, 10.0, 10.0, np.where(mask, volts, np.nan), mask)
    assert np.all(np.isfinite(b.x)) and np.all(np.isfinite(b.p))
    # the measured cells fuse the same voltages; the unmeasured one's doubt grows instead
    assert b.x[mask] == pytest.approx(a.x[mask], abs=1e-12)
    assert b.p[1, 2, 2] > a.p[1, 2, 2]


def test_state_arrays_are_new_after_each_step_and_may_be_edited_between(model):
    ekf = CellEkf(model, np.full(4, 0.8), np.full(4, 0.1), None, True, True, True)
    x0, p0 = ekf.x, ekf.p
    kept_x, kept_p = x0.copy(), p0.copy()
    ekf.step(0.1, 10.0, 10.0, np.full(4, 3.95), np.ones(4, bool))
    assert ekf.x is not x0 and ekf.p is not p0
    assert np.array_equal(x0, kept_x) and np.array_equal(p0, kept_p)  # old references kept
    ekf.p[:, 0, 0] += 1e-4  # as PackEstimator does for a start under load
    before = ekf.p[:, 0, 0].copy()
    ekf.step(0.1, 10.0, 10.0, np.full(4, 3.95), np.ones(4, bool))
    assert np.all(ekf.p[:, 0, 0] > 0.5 * before)  # the edit was carried into the step


def test_the_estimators_sop_equals_discharge_limits(model):
    from battery.estimator import PackEstimator
    from battery.measurement import Measurement

    spec = load_pack_spec()
    est = PackEstimator(spec, initial_soc=0.6, initial_soc_sigma=0.05)
    for k in range(30):
        est.update(Measurement(0.1 * k, 20.0, [3.70, 3.71, 3.69, 3.70], 14.8))
    f = est.filter
    assert "ocv_bias" in f.state_names  # the SOP's voltage model is the filter's: OCV + bias
    bias = f.x[:, f.state_names.index("ocv_bias")]
    ref = discharge_limits(f.model, f.soc, f.soc_sigma, f.v_c1, f.v_c2, c_rate=spec.c_rate,
                           v_min_v=np.asarray(spec.v_min_v), v_max_v=np.asarray(spec.v_max_v),
                           z_min=spec.z_min, horizon_s=spec.sop_horizon_s,
                           resistance_factor=f.resistance_factor, ocv_bias_v=bias,
                           current_a=20.0 + f.current_offset_a)
    got = est.sop
    assert got.power_w == pytest.approx(ref.power_w, rel=1e-12)
    assert got.cell_current_a == pytest.approx(ref.cell_current_a, rel=1e-12)
    assert (got.limit, got.cell_limit, got.weakest_cell) == (ref.limit, ref.cell_limit,
                                                               ref.weakest_cell)
