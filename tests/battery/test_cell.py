"""The cell: OCV curve, RC branches against their analytic step response, power steps."""

import numpy as np
import pytest

from battery.cell import CellModel, current_for_power, load_cell_parameters
from battery.pack import load_pack_spec


@pytest.fixture(scope="module")
def params():
    return load_cell_parameters("chen2006_lipo")


def test_ocv_is_monotone_inverse_and_derivative(params):
    ocv = params.ocv
    z = np.linspace(-0.1, 1.1, 2401)
    v = ocv.voltage(z)
    assert np.all(np.diff(v) > 0)
    # table points are reproduced, no overshoot between them
    assert np.allclose(ocv.voltage(params.ocv.soc_points), params.ocv.voltage_points)
    assert np.allclose(ocv.soc(v), z, atol=1e-9)
    h = 1e-6
    inner = np.linspace(0.01, 0.99, 97)
    fd = (ocv.voltage(inner + h) - ocv.voltage(inner - h)) / (2 * h)
    assert np.allclose(ocv.slope(inner), fd, rtol=1e-4, atol=1e-4)
    # beyond the table: a straight line with the end slope
    assert ocv.voltage(1.05) == pytest.approx(ocv.voltage(1.0) + 0.05 * ocv.slope(1.0))
    assert ocv.slope(-0.2) == pytest.approx(ocv.slope(0.0))


def test_each_rc_branch_follows_its_analytic_step_response(params):
    # near full charge every table value is constant (0.9 and 1.0 rows equal), so the exact
    # ZOH solution must match the analytic response at any, irregular, time steps
    model = CellModel(params, 3.3)
    ecm = model.ecm_at(np.array([0.99]))
    r1, c1, r2, c2, r0 = ecm.r1[0], ecm.c1[0], ecm.r2[0], ecm.c2[0], ecm.r0[0]
    current = 5.0
    state = model.rest_state(1.0)
    rng = np.random.default_rng(3)
    t = 0.0
    for dt in rng.uniform(0.01, 3.0, 60):
        state = model.step(state, current, float(dt))
        t += float(dt)
        assert state.v_c1[0] == pytest.approx(r1 * current * (1 - np.exp(-t / (r1 * c1))), rel=1e-12)
        assert state.v_c2[0] == pytest.approx(r2 * current * (1 - np.exp(-t / (r2 * c2))), rel=1e-12)
    assert state.z[0] == pytest.approx(1.0 - current * t / (3600 * 3.3), rel=1e-12)
    v = model.terminal_voltage(state, current)[0]
    expected = params.ocv.voltage(state.z[0]) - r0 * current - state.v_c1[0] - state.v_c2[0]
    assert v == pytest.approx(float(expected))
    # relaxation after the current stops: each branch decays with its own time constant
    v1, v2 = state.v_c1[0], state.v_c2[0]
    rest = model.step(state, 0.0, 20.0)
    assert rest.v_c1[0] == pytest.approx(v1 * np.exp(-20.0 / (r1 * c1)))
    assert rest.v_c2[0] == pytest.approx(v2 * np.exp(-20.0 / (r2 * c2)))


def test_capacity_scaling_keeps_time_constants(params):
    small = CellModel(params, params.capacity_ah).ecm_at(np.array([0.5]))
    big = CellModel(params, 4 * params.capacity_ah, resistance_factor=0.5,
                    ecm_capacity_ah=4 * params.capacity_ah).ecm_at(np.array([0.5]))
    assert big.r0[0] == pytest.approx(small.r0[0] / 4 * 0.5)
    assert big.r1[0] * big.c1[0] == pytest.approx(small.r1[0] * small.c1[0])
    assert big.r2[0] * big.c2[0] == pytest.approx(small.r2[0] * small.c2[0])


def test_a_capacity_alone_leaves_r_and_c_as_given(params):
    """Setting a (measured) capacity changes the charge, never the resistances silently."""
    given = CellModel(params, params.capacity_ah).ecm_at(np.array([0.5]))
    measured = CellModel(params, 0.8 * params.capacity_ah).ecm_at(np.array([0.5]))
    for name in ("r0", "r1", "c1", "r2", "c2"):
        assert getattr(measured, name)[0] == getattr(given, name)[0]
    spec = load_pack_spec()
    smaller = spec.with_overrides({"capacity_ah": 0.8 * spec.capacity_ah})
    assert smaller.cell_model().ecm_at(np.full(4, 0.5)).r0 == pytest.approx(
        spec.cell_model().ecm_at(np.full(4, 0.5)).r0)
    assert smaller.cell_model().capacity_ah == pytest.approx(0.8 * spec.cell_model().capacity_ah)


def test_constant_power_current_satisfies_p_equals_v_i():
    spec = load_pack_spec()
    model = spec.cell_model()
    state = model.rest_state(0.6)
    for power in (50.0, 250.0, 400.0, -30.0):
        sol = current_for_power(model.emf(state), model.ecm_at(state.z).r0, power)
        assert not sol.power_limited
        v_pack = float(np.sum(model.terminal_voltage(state, sol.current_a)))
        assert v_pack * sol.current_a == pytest.approx(power, rel=1e-9)


def test_too_much_power_is_flagged_and_capped_at_the_maximum():
    spec = load_pack_spec()
    model = spec.cell_model()
    state = model.rest_state(0.5)
    emf, r0 = model.emf(state), model.ecm_at(state.z).r0
    sol = current_for_power(emf, r0, 1e6)
    assert sol.power_limited
    assert sol.current_a == pytest.approx(emf.sum() / (2 * r0.sum()))
    v_pack = float(np.sum(model.terminal_voltage(state, sol.current_a)))
    assert v_pack * sol.current_a == pytest.approx(sol.max_power_w)
