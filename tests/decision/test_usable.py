"""Usable energy: below SOC x capacity, consistent with the battery plant (battery.pack.Pack,
which is our own model of a pack: the same equivalent circuit, so this checks the
integration, not the model against a real pack), and bounded below by the filter's 3 sigma."""

from __future__ import annotations

import numpy as np
import pytest

from battery.errors import BatteryInputError
from battery.estimator import PackEstimator
from battery.measurement import Measurement
from battery.pack import Pack, load_pack_spec
from gcs.decision.go import charged_pack
from gcs.decision.usable import CellStates, discharge_energy, usable_energy
from tests.decision.sim import truth_usable_j


@pytest.fixture(scope="module")
def spec():
    return load_pack_spec()


def _plant_to_floor(pack: Pack, power_w: float, dt_s: float = 0.5) -> float:
    """Draw power_w from the plant until a cell's terminal voltage is below its floor."""
    v_min = np.asarray(pack.spec.v_min_v)
    e0 = pack.energy_drawn_j
    for _ in range(200_000):
        sol = pack.solve_power(power_w)
        v = pack.model.terminal_voltage(pack.state, sol.current_a)
        if sol.power_limited or np.any(v < v_min):
            return pack.energy_drawn_j - e0
        pack.step_power(power_w, dt_s)
    raise AssertionError("the plant never reached its floor")


@pytest.mark.parametrize("soc0, power_w", [(1.0, 400.0), (0.8, 250.0), (0.7, 150.0)])
def test_usable_matches_the_plant_and_is_below_soc_times_capacity(spec, soc0, power_w):
    pack = Pack(spec, seed=3, initial_soc=soc0)
    pack.step_power(power_w, 20.0)  # under load: RC branches charged
    predicted = truth_usable_j(pack, power_w)
    flown = _plant_to_floor(pack, power_w)
    assert predicted == pytest.approx(flown, rel=0.01, abs=50.0)
    cells = CellStates(pack.state.z, np.zeros(4), pack.state.v_c1, pack.state.v_c2,
                       pack.resistance_factor, pack.capacity_factor, "plant")
    u = usable_energy(spec, cells, power_w)
    assert u.energy_j < u.soc_capacity_j
    if power_w >= 250.0:  # at high power the voltage floor costs a large share
        assert u.energy_j < 0.6 * u.soc_capacity_j


def test_steps_do_not_change_the_answer(spec):
    cells = charged_pack(spec, 0.9)
    coarse = discharge_energy(spec, cells, 220.0)
    fine = discharge_energy(spec, cells, 220.0, step_s=0.5)
    assert coarse.energy_j == pytest.approx(fine.energy_j, rel=0.005)
    assert coarse.ended_by.startswith("voltage floor")


def test_lower_bound_from_the_filter_bounds_the_plant(spec):
    """The EKF reads the plant for 3 minutes of flight power; SOC - 3 sigma gives a usable
    energy below what the plant can still give, and the mean estimate near it."""
    pack = Pack(spec, seed=7, initial_soc=0.85)
    est = PackEstimator(spec)
    st = pack.step_power(0.0, 0.1)
    est.update(Measurement(0.0, 0.0, [float(v) for v in st.cell_voltages_v], st.pack_voltage_v))
    for k in range(1, 181):
        st = pack.step_power(200.0 if k % 20 else 260.0, 1.0)
        est.update(Measurement(float(k), st.current_a, [float(v) for v in st.cell_voltages_v], st.pack_voltage_v))
    cells = CellStates.from_estimator(est)
    assert cells.source == "filter"
    u = usable_energy(spec, cells, 200.0)
    truth = truth_usable_j(pack, 200.0)
    assert u.lower_j < truth
    assert u.lower_j < u.energy_j
    assert u.energy_j == pytest.approx(truth, rel=0.15)


def test_empty_pack_and_bad_power(spec):
    low = CellStates.rested(spec, 0.1, 0.01)
    assert usable_energy(spec, low, 200.0).energy_j == 0.0
    with pytest.raises(BatteryInputError, match="power"):
        usable_energy(spec, low, float("nan"))


def _fly_steps(pack: Pack, est: PackEstimator, seconds: int, t0: int = 0):
    """A take-off (the climb's current step), then cruise; the filter reads the plant each
    second. Yields the second after each sample."""
    for k in range(t0 + 1, t0 + seconds + 1):
        st = pack.step_power(0.0 if k < 3 else 260.0 if k < 15 else 160.0, 1.0)
        est.update(Measurement(float(k), st.current_a, [float(v) for v in st.cell_voltages_v], st.pack_voltage_v))
        yield k


def _started(spec, seed, soc0, weak=None) -> tuple[Pack, PackEstimator]:
    pack = Pack.with_weak_cell(spec, seed, soc0, weak)
    est = PackEstimator(spec)
    st = pack.step_power(0.0, 0.1)
    est.update(Measurement(0.0, 0.0, [float(v) for v in st.cell_voltages_v], st.pack_voltage_v))
    return pack, est


def test_a_worn_cell_is_bounded_by_its_whole_doubt(spec):
    """A cell with 0.66 of its capacity and twice its resistance (bench/decision.py's
    unseen seed 25): the filter finds it unlike its siblings within the first seconds, but
    its capacity stays barely known, so SOC - 3 sigma alone promises more than the plant has
    (flown: 0.46 Wh more at the warning); with the cell's whole doubt the bound holds at
    every second after it is found."""
    pack, est = _started(spec, 25, 0.87, (3, 0.66, 1.97))
    soc_only_over, found_at = [], None
    for k in _fly_steps(pack, est, 60):
        cells = CellStates.from_estimator(est)
        if not est.unlike_siblings[3]:
            continue
        found_at = found_at or k
        assert cells.doubt[3] is not None and all(c is None for c in cells.doubt[:3])
        truth = truth_usable_j(pack, 160.0)
        u = usable_energy(spec, cells, 160.0)
        assert u.lower_j < truth, k
        assert "whole doubt" in u.lower_ended_by
        soc_only_over.append(discharge_energy(spec, cells, 160.0, -3.0).energy_j > truth)
    assert found_at is not None and found_at <= 30
    assert any(soc_only_over)  # what the bound was before: above the plant's energy


def test_cells_like_their_siblings_keep_the_soc_bound(spec):
    """A matched pack (seeded spread only): no cell found unlike, no extra doubt, the
    lower bound is SOC - 3 sigma as before (the go / no-go and the reserve are unchanged)."""
    pack, est = _started(spec, 2, 0.72)
    for _ in _fly_steps(pack, est, 60):
        pass
    cells = CellStates.from_estimator(est)
    assert not est.unlike_siblings.any() and cells.doubt == ()
    u = usable_energy(spec, cells, 160.0)
    assert u.lower_j == discharge_energy(spec, cells, 160.0, -3.0).energy_j


def test_a_bank_of_ocv_curves_gives_its_likeliest_filters_states(spec):
    """With the pack's OCV bank on (battery.ocv_bank), the usable energy reads the likeliest
    curve's filter: its capacity and OCV bias, not the pack file's nominal capacity."""
    from battery.ocv_bank import OcvBank

    est = PackEstimator(spec.with_overrides({"ocv_candidates": "chemistries"}), initial_soc=0.9)
    volts = [float(v) for v in spec.cell.ocv.voltage(np.full(spec.ns, 0.9))]
    est.update(Measurement(0.0, 1.0, volts, float(sum(volts))))
    bank = est.filter
    assert isinstance(bank, OcvBank)
    # every hypothesis a capacity state of its own (one step leaves them all nominal), the
    # likeliest (the last curve, not the declared first) 20 % short: only its filter gives
    # the cells' capacity
    bank.weights[:] = 0.01
    bank.weights[-1] = 1.0 - 0.01 * (len(bank.weights) - 1)
    assert bank.best == len(bank.curves) - 1
    kappa = bank.state_names.index("capacity")
    for j in range(len(bank.curves)):
        bank.filters.x[bank.block(j), kappa] = 0.25 if j == bank.best else 0.01 * j
    cells = CellStates.from_estimator(est)
    nominal = bank.model.capacity_ah / est.spec.group_capacity_ah
    np.testing.assert_allclose(cells.capacity_factor, nominal / 1.25)
    assert cells.ocv_bias_v is not None
    np.testing.assert_allclose(cells.ocv_bias_v, bank.x[:, bank.state_names.index("ocv_bias")])
