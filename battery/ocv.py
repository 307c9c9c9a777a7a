"""Open-circuit voltage as a function of SOC through a table, as given.

Inside the table's SOC range the curve is, as the user chooses, PCHIP
(`interpolation="pchip"`, the default: Fritsch-Carlson's shape-preserving cubic, as scipy's
PchipInterpolator and MATLAB's pchip make it; no overshoot between table points, monotone as
the table is) or straight lines between the points (`"linear"`: a measured table used
exactly as measured). Outside it the curve continues as a
straight line with the end slope, so an estimator whose SOC wanders slightly past 0 or 1
still sees a finite voltage and a non-zero slope (an EKF needs both); callers decide
whether such a SOC is acceptable. The inverse uses the same extension, so
`soc(voltage(z)) == z` everywhere.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from battery.errors import BatteryInputError
from battery.validate import increasing, series

ArrayLike = float | Sequence[float] | np.ndarray
INTERPOLATIONS = ("pchip", "linear")


class OcvCurve:
    """OCV(z) with its derivative and inverse, vectorised over numpy arrays."""

    def __init__(self, soc: Sequence[float], voltage_v: Sequence[float],
                 interpolation: str = "pchip") -> None:
        z = increasing("ocv.soc", series("ocv.soc", soc, min_len=2))
        v = series("ocv.voltage_v", voltage_v, min_len=2)
        if v.size != z.size:
            raise BatteryInputError(
                f"ocv.voltage_v has {v.size} values but ocv.soc has {z.size}"
            )
        increasing("ocv.voltage_v", v)  # the inverse needs a strictly monotone curve
        if interpolation not in INTERPOLATIONS:
            raise BatteryInputError(
                f"ocv.interpolation must be one of {INTERPOLATIONS}, got {interpolation!r}")
        self.interpolation = interpolation
        self.soc_points = z
        self.voltage_points = v
        if interpolation == "pchip":
            coef = _hermite_coefficients(z, v, pchip_slopes(z, v))
        else:  # straight lines, as cubics with zero higher terms (one code path below)
            coef = np.zeros((4, z.size - 1))
            coef[2], coef[3] = np.diff(v) / np.diff(z), v[:-1]
        self._breaks = z
        self._coef = coef  # (4, m): cubic coefficients per interval, highest power first
        self._coef_rows = np.ascontiguousarray(coef.T)  # (m, 4): one lookup per point
        self._z_lo, self._z_hi = float(z[0]), float(z[-1])
        self._v_lo, self._v_hi = float(v[0]), float(v[-1])
        # the end slopes of the curve itself (for "linear": of the first and last segment)
        h = float(z[-1] - z[-2])
        self._slope_lo = float(coef[2, 0])
        self._slope_hi = float((3.0 * coef[0, -1] * h + 2.0 * coef[1, -1]) * h + coef[2, -1])
        # dense samples for the inverse: the curve is monotone, so is this table
        self._dense_z = np.linspace(self._z_lo, self._z_hi, 4001)
        self._dense_v = self.voltage(self._dense_z)

    def taylor(self, z0: float) -> tuple[float, float, float, float]:
        """Value and first three derivatives at `z0` on the interval that starts there
        (the curve is piecewise cubic): for lookup tables built from this curve."""
        idx, dz = self._piece(np.array([z0]))
        c = self._coef[:, idx[0]]
        d = float(dz[0])
        return (float(((c[0] * d + c[1]) * d + c[2]) * d + c[3]),
                float((3.0 * c[0] * d + 2.0 * c[1]) * d + c[2]),
                float(6.0 * c[0] * d + 2.0 * c[1]), float(6.0 * c[0]))

    def _piece(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        idx = self._breaks.searchsorted(z, side="right") - 1
        idx = np.minimum(np.maximum(idx, 0), self._coef.shape[1] - 1)
        return idx, z - self._breaks[idx]

    def voltage(self, z: ArrayLike) -> np.ndarray:
        """OCV in volts at SOC `z` (fraction)."""
        z = np.asarray(z, dtype=float)
        idx, dz = self._piece(z)
        c = self._coef
        v = ((c[0, idx] * dz + c[1, idx]) * dz + c[2, idx]) * dz + c[3, idx]
        v = np.where(z < self._z_lo, self._v_lo + self._slope_lo * (z - self._z_lo), v)
        return np.where(z > self._z_hi, self._v_hi + self._slope_hi * (z - self._z_hi), v)

    def slope(self, z: ArrayLike) -> np.ndarray:
        """dOCV/dz in volts per unit SOC."""
        z = np.asarray(z, dtype=float)
        idx, dz = self._piece(z)
        c = self._coef
        d = (3.0 * c[0, idx] * dz + 2.0 * c[1, idx]) * dz + c[2, idx]
        d = np.where(z < self._z_lo, self._slope_lo, d)
        return np.where(z > self._z_hi, self._slope_hi, d)

    def voltage_and_slope(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Both at once (the EKF needs both every step): one interval lookup."""
        idx, dz = self._piece(z)
        c = self._coef_rows[idx]
        c0, c1, c2 = c[:, 0], c[:, 1], c[:, 2]
        v = ((c0 * dz + c1) * dz + c2) * dz + c[:, 3]
        d = (3.0 * c0 * dz + 2.0 * c1) * dz + c2
        if z.min() < self._z_lo or z.max() > self._z_hi:
            return self.voltage(z), self.slope(z)
        return v, d

    def soc(self, voltage_v: ArrayLike) -> np.ndarray:
        """The SOC whose OCV is `voltage_v` (inverse; linear beyond the table's ends)."""
        v = np.asarray(voltage_v, dtype=float)
        z = np.interp(v, self._dense_v, self._dense_z)
        z = z - (self.voltage(z) - v) / self.slope(z)  # one Newton step: exact to ~1e-12
        z = np.where(v < self._v_lo, self._z_lo + (v - self._v_lo) / self._slope_lo, z)
        return np.where(v > self._v_hi, self._z_hi + (v - self._v_hi) / self._slope_hi, z)


def pchip_slopes(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """PCHIP's slopes at the points of a strictly increasing table (x and y both), by the
    formulas of scipy's PchipInterpolator in its order of operations: the weighted harmonic
    mean of the neighbouring secants inside (Fritsch-Butland), the one-sided three-point
    estimate at the ends, clipped at 0 (Moler, Numerical Computing with MATLAB, 3.6).

    Written here rather than imported because scipy.interpolate costs about 1.4 s of CPU to
    import (scipy.special and scipy.optimize with it), in every process that builds a cell: the
    simulated vehicle imports nothing else of scipy. Checked against scipy's own
    (tests/battery/test_ocv_pchip.py). With both x and y increasing every secant is positive,
    so the sign cases of the general algorithm never arise."""
    h = np.diff(x)
    m = np.diff(y) / h
    if x.size == 2:
        return np.array([m[0], m[0]])
    d = np.empty_like(y)
    w1 = 2 * h[1:] + h[:-1]
    w2 = h[1:] + 2 * h[:-1]
    d[1:-1] = 1.0 / ((w1 / m[:-1] + w2 / m[1:]) / (w1 + w2))
    d[0] = _end_slope(h[0], h[1], m[0], m[1])
    d[-1] = _end_slope(h[-1], h[-2], m[-1], m[-2])
    return d


def _end_slope(h0: float, h1: float, m0: float, m1: float) -> float:
    d = ((2 * h0 + h1) * m0 - h0 * m1) / (h0 + h1)
    return d if d > 0 else 0.0  # m0 > 0: a slope of another sign would overshoot


def _hermite_coefficients(x: np.ndarray, y: np.ndarray, dydx: np.ndarray) -> np.ndarray:
    """(4, m) cubic coefficients per interval (highest power first) of the Hermite cubic
    through the points with these slopes."""
    dx = np.diff(x)
    secant = np.diff(y) / dx
    t = (dydx[:-1] + dydx[1:] - 2 * secant) / dx
    return np.stack((t / dx, (secant - dydx[:-1]) / dx - t, dydx[:-1], y[:-1]))
