"""Wind: a steady mean plus gusts as first-order Gauss-Markov noise (a Dryden-like spectrum).

The gust on each axis is low-pass filtered white noise with time constant L / V (turbulence
length scale over mean wind speed) and standard deviation `gust_ratio` times the mean speed;
for low-altitude light wind MIL-HDBK-1797's Dryden model gives an intensity of roughly
0.1-0.2 of the mean wind and length scales of tens to a few hundred metres.
"""

from __future__ import annotations

import math
import random

LENGTH_SCALE_M = 50.0
GUST_RATIO = 0.15


class Wind:
    def __init__(self, speed_mps: float, from_deg: float, seed: int, gust_ratio: float = GUST_RATIO) -> None:
        # Meteorological convention: the direction the wind blows FROM, clockwise from north.
        to = math.radians(from_deg + 180.0)
        self.mean = (speed_mps * math.sin(to), speed_mps * math.cos(to), 0.0)
        self.sigma = gust_ratio * speed_mps
        self.tau = LENGTH_SCALE_M / speed_mps if speed_mps > 0 else 1.0
        self.rng = random.Random(seed * 6007 + 11)
        self.gust = [0.0, 0.0, 0.0]
        self.now = self.mean

    def step(self, dt: float) -> tuple[float, float, float]:
        if self.sigma > 0:
            a = math.exp(-dt / self.tau)
            k = self.sigma * math.sqrt(1.0 - a * a)
            g = self.gust
            for i in range(3):
                g[i] = a * g[i] + k * self.rng.gauss(0.0, 1.0) * (0.5 if i == 2 else 1.0)
            m = self.mean
            self.now = (m[0] + g[0], m[1] + g[1], m[2] + g[2])
        return self.now


# The vehicle's own wind estimate, as PX4's EKF2 gives it with drag fusion (EKF2_DRAG_CTRL=1,
# the only wind estimate a multirotor without an airspeed sensor has): the wind states start
# at zero with a 1 m/s doubt when the vehicle takes off, follow the air's velocity with a lag
# of some seconds, and the doubt shrinks as drag is fused. An imitation of that behaviour
# (what a ground station sees), not of EKF2's equations. PX4 SITL (SIH, EKF2_DRAG_CTRL=1, no
# wind) sent var_horiz 1.98 m^2/s^2 at take-off (1.0 per axis), 0.16 after 47 s in the air.
ESTIMATE_LAG_S = 8.0
ESTIMATE_VAR0_M2S2 = 1.0  # per axis, at take-off
ESTIMATE_VAR_MIN_M2S2 = 0.05  # per axis, converged
ESTIMATE_VAR_TAU_S = 15.0


class WindEstimate:
    def __init__(self) -> None:
        self.active = False
        self.east = self.north = 0.0
        self.var_axis = ESTIMATE_VAR0_M2S2

    def step(self, air: tuple[float, float, float], in_air: bool, dt: float) -> None:
        """Follow the air's velocity (east, north, up) while in the air; on the ground EKF2
        stops fusing drag and the next take-off starts again from zero."""
        if not in_air:
            self.active = False
            return
        if not self.active:
            self.active, self.east, self.north, self.var_axis = True, 0.0, 0.0, ESTIMATE_VAR0_M2S2
        a = 1.0 - math.exp(-dt / ESTIMATE_LAG_S)
        self.east += a * (air[0] - self.east)
        self.north += a * (air[1] - self.north)
        shrink = math.exp(-dt / ESTIMATE_VAR_TAU_S)
        self.var_axis = ESTIMATE_VAR_MIN_M2S2 + (self.var_axis - ESTIMATE_VAR_MIN_M2S2) * shrink
