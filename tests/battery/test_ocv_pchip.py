"""The OCV curve's PCHIP against scipy's PchipInterpolator (the reference we did not write):
the bundled tables, the OCV bank's curves and random increasing tables, values and slopes."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import PchipInterpolator

from battery.cell import load_cell_parameters
from battery.ocv import OcvCurve, pchip_slopes
from battery.ocv_bank import bank_tables


def _tables() -> list[tuple[str, np.ndarray, np.ndarray]]:
    cell = load_cell_parameters("chen2006_lipo")
    out = [("chen2006_lipo", cell.ocv.soc_points, cell.ocv.voltage_points)]
    out += [(t.name, t.curve.soc_points, t.curve.voltage_points) for t in bank_tables()]
    rng = np.random.default_rng(7)
    for k in range(40):
        n = int(rng.integers(2, 40))
        # uneven spacing, and steps from nearly flat to steep (the flat middle of a LiPo curve)
        z = np.cumsum(rng.uniform(0.001, 0.2, n))
        v = 3.0 + np.cumsum(rng.choice([1e-5, 1e-3, 0.05, 0.3], n) * rng.uniform(0.5, 1.5, n))
        out.append((f"random-{k}", z, v))
    return out


@pytest.mark.parametrize(("name", "z", "v"), _tables(), ids=lambda t: t if isinstance(t, str) else "")
def test_values_and_slopes_are_scipys(name: str, z: np.ndarray, v: np.ndarray) -> None:
    ref = PchipInterpolator(z, v, extrapolate=False)
    if z.size > 2:
        assert pchip_slopes(z, v) == pytest.approx(ref.derivative()(z), rel=1e-13, abs=1e-13)
    curve = OcvCurve(z, v)
    inside = np.concatenate([z, np.linspace(z[0], z[-1], 997)])
    assert curve.voltage(inside) == pytest.approx(ref(inside), rel=1e-14, abs=1e-13)
    assert curve.slope(inside) == pytest.approx(ref(inside, 1), rel=1e-12, abs=1e-11)
    volts, slopes = curve.voltage_and_slope(inside)
    assert volts == pytest.approx(ref(inside), rel=1e-14, abs=1e-13)
    assert slopes == pytest.approx(ref(inside, 1), rel=1e-12, abs=1e-11)
    # beyond the ends: straight on with the end slopes of the curve itself
    span = z[-1] - z[0]
    assert curve.voltage(z[-1] + 0.1 * span) == pytest.approx(v[-1] + 0.1 * span * ref(z[-1], 1), rel=1e-13)
    assert curve.voltage(z[0] - 0.1 * span) == pytest.approx(v[0] - 0.1 * span * ref(z[0], 1), rel=1e-13)


def test_a_steep_last_step_keeps_the_end_slope_from_going_negative() -> None:
    # the three-point estimate at the start is negative here; PCHIP clips it to 0 (no overshoot)
    z, v = np.array([0.0, 0.5, 0.6]), np.array([3.0, 3.01, 4.0])
    assert pchip_slopes(z, v)[0] == 0.0 == PchipInterpolator(z, v).derivative()(0.0)
    dense = np.linspace(0.0, 0.6, 601)
    assert np.all(np.diff(OcvCurve(z, v).voltage(dense)) >= 0)
