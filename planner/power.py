"""Electrical power of a multirotor from momentum theory: the `physics` model's core.

One implementation shared by route prediction (planner.energy) and the built-in simulated
vehicle (sitl), so a prediction can be checked against a simulated flight. Every method
takes floats or numpy arrays.

Per rotor, thrust T_r = T / n. Induced velocity from Glauert's forward-flight momentum
theory with the disk nearly level (edgewise airspeed V, axial climb V_c):
    v_i * sqrt(V^2 + (V_c + v_i)^2) = v_h^2,  v_h^2 = T_r / (2 rho A)
(Leishman, Principles of Helicopter Aerodynamics, 2nd ed., 2006, chapter 2 and 5).
Shaft power = kappa T v_i (induced, kappa the induced power factor) + T V_c (climb)
  + P_0 (1 + K mu^2) (profile; for fixed-pitch props P_0 scales as T^1.5, set so that
    hover power is ideal power / figure of merit)
  + 1/2 rho f V^3 (parasite drag of the body, f = C_D A)
(the induced + profile + parasite structure of Liu et al. 2017, "A power consumption
model for multi-rotor small unmanned aircraft systems", ICUAS). Electrical power =
shaft / (motor+ESC efficiency) + avionics.
"""

from __future__ import annotations

from typing import overload

import numpy as np

from planner.profile import Airframe

G = 9.80665
NEWTON_STEPS = 8  # quadratic convergence from v_h: far below 1e-9 m/s after 8 steps


# A flight-state quantity: one value or many (numpy broadcasting). All floats give a float;
# a 0-d array counts as one value and gives a float too, which the overloads cannot tell apart
# from a longer array (they say array).
Values = float | np.ndarray


def _out(x: np.ndarray) -> Values:
    return float(x) if np.ndim(x) == 0 else x


class PowerModel:
    """Electrical power drawn from the pack for a flight state."""

    def __init__(self, airframe: Airframe) -> None:
        self.airframe = airframe
        a = airframe
        self._two_rho_area = 2.0 * a.air_density_kgpm3 * a.disk_area_m2
        self._profile_share = 1.0 / a.figure_of_merit - a.induced_power_factor
        self._weight_n = a.mass_kg * G

    @overload
    def drag_n(self, airspeed_mps: float) -> float: ...
    @overload
    def drag_n(self, airspeed_mps: np.ndarray) -> np.ndarray: ...
    def drag_n(self, airspeed_mps: Values) -> Values:
        """Body drag at this airspeed."""
        a = self.airframe
        return _out(0.5 * a.air_density_kgpm3 * a.drag_area_m2 * np.square(airspeed_mps))

    @overload
    def thrust_n(self, airspeed_mps: float = 0.0, accel_mps2: float = 0.0,
                 vertical_accel_mps2: float = 0.0) -> float: ...
    @overload
    def thrust_n(self, airspeed_mps: np.ndarray, accel_mps2: Values = 0.0,
                 vertical_accel_mps2: Values = 0.0) -> np.ndarray: ...
    @overload
    def thrust_n(self, airspeed_mps: Values = 0.0, accel_mps2: Values = 0.0,
                 vertical_accel_mps2: Values = 0.0) -> Values: ...
    def thrust_n(self, airspeed_mps: Values = 0.0, accel_mps2: Values = 0.0,
                 vertical_accel_mps2: Values = 0.0) -> Values:
        """Total thrust balancing weight, body drag and the commanded acceleration.

        `accel_mps2` is along the direction of flight (negative when braking).
        """
        m = self.airframe.mass_kg
        horizontal = m * np.asarray(accel_mps2, dtype=float) + self.drag_n(airspeed_mps)
        vertical = m * (G + np.asarray(vertical_accel_mps2, dtype=float))
        return _out(np.hypot(horizontal, vertical))

    @overload
    def induced_velocity_mps(self, thrust_per_rotor_n: float, airspeed_mps: float, climb_mps: float) -> float: ...
    @overload
    def induced_velocity_mps(self, thrust_per_rotor_n: np.ndarray, airspeed_mps: Values,
                             climb_mps: Values) -> np.ndarray: ...
    @overload
    def induced_velocity_mps(self, thrust_per_rotor_n: Values, airspeed_mps: Values, climb_mps: Values) -> Values: ...
    def induced_velocity_mps(self, thrust_per_rotor_n: Values, airspeed_mps: Values, climb_mps: Values) -> Values:
        """Glauert induced velocity, by Newton's method from the hover value."""
        tr = np.maximum(np.asarray(thrust_per_rotor_n, dtype=float), 0.0)
        vh2 = tr / self._two_rho_area
        v = np.sqrt(vh2)
        V2 = np.square(np.asarray(airspeed_mps, dtype=float))
        vc = np.asarray(climb_mps, dtype=float)
        for _ in range(NEWTON_STEPS):
            w = vc + v
            root = np.sqrt(V2 + w * w)
            f = v * root - vh2
            df = root + v * w / np.maximum(root, 1e-12)
            v = np.maximum(v - f / np.maximum(df, 1e-12), 0.0)
        return _out(v)

    @overload
    def shaft_power_w(self, thrust_n: float, airspeed_mps: float, climb_mps: float) -> float: ...
    @overload
    def shaft_power_w(self, thrust_n: np.ndarray, airspeed_mps: Values, climb_mps: Values) -> np.ndarray: ...
    @overload
    def shaft_power_w(self, thrust_n: Values, airspeed_mps: Values, climb_mps: Values) -> Values: ...
    def shaft_power_w(self, thrust_n: Values, airspeed_mps: Values, climb_mps: Values) -> Values:
        a = self.airframe
        T = np.maximum(np.asarray(thrust_n, dtype=float), 0.0)
        V = np.asarray(airspeed_mps, dtype=float)
        vc = np.asarray(climb_mps, dtype=float)
        per_rotor = T / a.n_rotors
        vi = self.induced_velocity_mps(per_rotor, V, vc)
        induced = a.induced_power_factor * T * vi + T * vc
        # Profile power of a fixed-pitch prop at this thrust: (1/FM - kappa) times the
        # ideal hover power of this thrust, growing with advance ratio.
        vh = np.sqrt(per_rotor / self._two_rho_area)
        tip = a.tip_speed_mps * np.sqrt(np.maximum(T, 1e-9) / self._weight_n)
        mu = V / tip
        profile = self._profile_share * T * vh * (1.0 + a.profile_mu_factor * mu * mu)
        parasite = 0.5 * a.air_density_kgpm3 * a.drag_area_m2 * np.abs(V) ** 3
        return _out(np.maximum(induced + profile + parasite, 0.0))

    @overload
    def electrical_power_w(self, thrust_n: float, airspeed_mps: float, climb_mps: float) -> float: ...
    @overload
    def electrical_power_w(self, thrust_n: np.ndarray, airspeed_mps: Values, climb_mps: Values) -> np.ndarray: ...
    @overload
    def electrical_power_w(self, thrust_n: Values, airspeed_mps: Values, climb_mps: Values) -> Values: ...
    def electrical_power_w(self, thrust_n: Values, airspeed_mps: Values, climb_mps: Values) -> Values:
        """Power drawn from the battery (W) for total thrust, airspeed and climb rate."""
        a = self.airframe
        return _out(np.asarray(self.shaft_power_w(thrust_n, airspeed_mps, climb_mps)) / a.motor_esc_efficiency
                    + a.avionics_power_w)

    @overload
    def flight_power_w(self, speed_mps: float, accel_mps2: float = 0.0, climb_mps: float = 0.0,
                       vertical_accel_mps2: float = 0.0) -> float: ...
    @overload
    def flight_power_w(self, speed_mps: np.ndarray, accel_mps2: Values = 0.0, climb_mps: Values = 0.0,
                       vertical_accel_mps2: Values = 0.0) -> np.ndarray: ...
    @overload
    def flight_power_w(self, speed_mps: Values, accel_mps2: Values = 0.0, climb_mps: Values = 0.0,
                       vertical_accel_mps2: Values = 0.0) -> Values: ...
    def flight_power_w(self, speed_mps: Values, accel_mps2: Values = 0.0, climb_mps: Values = 0.0,
                       vertical_accel_mps2: Values = 0.0) -> Values:
        """Electrical power flying at `speed_mps`, accelerating along track, climbing."""
        thrust = self.thrust_n(speed_mps, accel_mps2, vertical_accel_mps2)
        return self.electrical_power_w(thrust, speed_mps, climb_mps)

    def hover_power_w(self) -> float:
        return float(self.flight_power_w(0.0))
