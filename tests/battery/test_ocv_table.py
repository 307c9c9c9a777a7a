"""A measured OCV table is used as given: the interpolation is the user's choice."""

import numpy as np
import pytest

from battery.cell import CellModel, load_cell_parameters
from battery.ekf import OCV, SLOPE, CellLookup
from battery.errors import BatteryInputError
from battery.ocv import OcvCurve

SOC = [0.0, 0.1, 0.3, 0.6, 1.0]
VOLTS = [3.0, 3.5, 3.65, 3.8, 4.15]


def test_linear_table_is_straight_between_its_points():
    ocv = OcvCurve(SOC, VOLTS, interpolation="linear")
    z = np.linspace(0.0, 1.0, 1001)
    assert ocv.voltage(z) == pytest.approx(np.interp(z, SOC, VOLTS), abs=1e-12)
    assert ocv.slope(0.45) == pytest.approx((3.8 - 3.65) / 0.3)
    assert ocv.soc(ocv.voltage(z)) == pytest.approx(z, abs=1e-9)
    # beyond the ends: the end segments continued
    assert ocv.voltage(1.1) == pytest.approx(4.15 + 0.1 * (4.15 - 3.8) / 0.4)
    pchip = OcvCurve(SOC, VOLTS)
    assert abs(float(pchip.voltage(0.45)) - float(ocv.voltage(0.45))) > 1e-4  # a real choice


def test_unknown_interpolation_is_named():
    with pytest.raises(BatteryInputError, match="interpolation"):
        OcvCurve(SOC, VOLTS, interpolation="cubic")


def test_filter_lookup_follows_the_chosen_interpolation(tmp_path):
    base = load_cell_parameters("chen2006_lipo")
    path = tmp_path / "measured.toml"
    path.write_text(
        'name = "measured"\ncapacity_ah = 2.0\n'
        f'[ocv]\nsoc = {SOC}\nvoltage_v = {VOLTS}\ninterpolation = "linear"\nsigma_v = 0.004\n'
        "[ecm]\nsoc = [0.0, 1.0]\nr0_ohm = [0.02, 0.02]\nr1_ohm = [0.01, 0.01]\n"
        "c1_f = [2000.0, 2000.0]\nr2_ohm = [0.01, 0.01]\nc2_f = [20000.0, 20000.0]\n")
    cell = load_cell_parameters(path)
    assert cell.ocv.interpolation == "linear" and cell.ocv_sigma_v == 0.004
    assert base.ocv.interpolation == "pchip" and base.ocv_sigma_v is None
    model = CellModel(cell, np.array([2.0, 1.9]))
    z = np.array([0.05, 0.45, 0.45, 0.95])
    values, _ = CellLookup(model, points=2).evaluate(z)
    assert values[:, OCV] == pytest.approx(cell.ocv.voltage(z), abs=1e-12)
    assert values[:, SLOPE] == pytest.approx(cell.ocv.slope(z), abs=1e-12)
    # the tables as given: no scaling by the 1.9 Ah capacity
    assert model.ecm_at(np.array([0.5, 0.5])).r0 == pytest.approx([0.02, 0.02])
