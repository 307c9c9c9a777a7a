"""Our 2-RC cell model against PyBaMM's own Thevenin (equivalent-circuit) model.

Same OCV curve, same R0/R1/C1/R2/C2 tables, same current: the two codes must give the same
terminal voltage. PyBaMM integrates the circuit's ODEs with its own solver and its own
interpolants; ours is the exact zero-order hold with parameters frozen per step.
"""

import numpy as np
import pybamm
import pytest

from battery.pack import load_pack_spec
from tests.battery import pybamm_truth


def _thevenin_voltage(model, t_s, current_a, soc0):
    """PyBaMM's Thevenin model with 2 RC elements and our cell's curve and tables."""
    ocv = model.ocv
    z_dense = np.linspace(-0.2, 1.2, 2801)
    grid = np.concatenate(([-0.5], model.params.ecm_soc, [1.5]))  # held beyond the table
    values = model.ecm_at(grid.clip(model.params.ecm_soc[0], model.params.ecm_soc[-1]))

    def table(name, y):
        return lambda T_cell, current, soc: pybamm.Interpolant(grid, y, soc, name)

    p = pybamm.ParameterValues("ECM_Example")
    p.update({
        "Cell capacity [A.h]": float(model.capacity_ah[0]),
        "Nominal cell capacity [A.h]": float(model.capacity_ah[0]),
        "Initial SoC": soc0,
        "Open-circuit voltage [V]": lambda soc: pybamm.Interpolant(
            z_dense, ocv.voltage(z_dense), soc, "ocv"),
        "Entropic change [V/K]": 0.0,
        "R0 [Ohm]": table("r0", values.r0),
        "R1 [Ohm]": table("r1", values.r1),
        "C1 [F]": table("c1", values.c1),
        "R2 [Ohm]": table("r2", values.r2),
        "C2 [F]": table("c2", values.c2),
        "Element-2 initial overpotential [V]": 0.0,
        "Upper voltage cut-off [V]": 5.0,
        "Lower voltage cut-off [V]": 2.0,
        "Current function [A]": pybamm_truth.held_current(t_s, current_a),
    }, check_already_exists=False)
    sim = pybamm.Simulation(
        pybamm.equivalent_circuit.Thevenin(options={"number of rc elements": 2}),
        # rtol 1e-6: its own error is ~2 uV RMS against ours (0.1 uV at 1e-8, in 4x the time),
        # well below the 1 mV checked
        parameter_values=p, solver=pybamm.IDAKLUSolver(rtol=1e-6, atol=1e-8))
    sol = sim.solve(t_eval=[float(t_s[0]), float(t_s[-1])], t_interp=t_s)
    return sol["Voltage [V]"].entries


def test_our_ecm_matches_pybamm_thevenin_within_1_mv():
    spec = load_pack_spec()
    model = spec.cell_model()
    model = model.subset(slice(0, 1))
    # a flight-like current in this cell's C-rates, over a wide SOC range (seeded)
    t, c = pybamm_truth.flight_current(seed=7, minutes=15.0, dt_s=0.1, hover_c=2.4)
    current = c / pybamm_truth.capacity_ah() * float(model.capacity_ah[0])
    soc0 = 0.95
    ours = np.empty(t.size)
    state = model.rest_state(soc0)
    for k in range(t.size):
        # the voltage at t[k] with the current that starts flowing there
        ours[k] = model.terminal_voltage(state, current[k])[0]
        if k + 1 < t.size:
            state = model.step(state, current[k], t[k + 1] - t[k])
    theirs = _thevenin_voltage(model, t, current, soc0)
    # PyBaMM's held current switches 1 us before t[k]: at t[k] both see current[k]
    err = ours - theirs
    rms = float(np.sqrt(np.mean(err**2)))
    assert state.z[0] < 0.5  # the run crossed most of the SOC range
    assert rms <= 1e-3, f"ECM vs PyBaMM Thevenin: {1e3 * rms:.3f} mV RMS"
    assert float(np.max(np.abs(err))) < 5e-3
    assert np.ptp(theirs) > 0.3  # a real excursion, not two flat lines


def test_truth_cell_is_a_different_chemistry():
    """The truth's OCV is not our table's: the mismatch cases need that."""
    spec = load_pack_spec()
    z = np.linspace(0.1, 0.9, 9)
    diff = pybamm_truth.ocv(z) - spec.cell.ocv.voltage(z)
    assert np.max(np.abs(diff)) > 0.1
    assert pybamm_truth.ocv(np.array([0.0, 1.0])) == pytest.approx([2.5, 4.2], abs=1e-3)
