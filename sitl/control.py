"""Cascaded flight control: position -> velocity -> attitude -> rates -> rotor speeds.

The paper's eq. 17 writes each channel as one PID on the angle (or altitude) error; a P loop
on the angle feeding a PI loop on its rate is the same controller written as a cascade
(k_p on the angle error, k_d on the rate error), and the cascade is what PX4 flies, so we
use PX4's structure and its default gains where they carry over (MPC_XY_P 0.95,
MPC_XY_VEL_P_ACC 1.8, MPC_XY_VEL_I_ACC 0.4, MPC_XY_VEL_D_ACC 0.2 on the velocity's derivative
low-passed at MPC_VELD_LP 5 Hz, MPC_Z_P 1, MPC_Z_VEL_P_ACC 4, MPC_Z_VEL_I_ACC 2;
PositionControl::_velocityControl). Without the D term the cascade overshot a 3 m/s^2
speed-up: the attitude loop's lag leaves the vehicle behind its setpoint, the P terms add
to the acceleration feed-forward, and it reached 5.36 m/s for a 5 m/s cruise (docs/sitl.md,
"Cruise speed at PX4's defaults"). The attitude and
rate gains are chosen for this airframe's motor lag (tau_m = 0.03 s: rate loop
s^2 tau_m + s + k_r, k_r = 18 gives damping 0.68) rather than copied, because PX4's
normalised rate gains depend on its own mixer scaling. The hover thrust term of eq. 17
(sqrt(W / 4b)) appears here as the gravity feed-forward m g.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sitl.dynamics import G, RigidBody

POS_XY_P = 0.95
POS_Z_P = 1.0
VEL_XY_P = 1.8
VEL_XY_I = 0.4
VEL_XY_D = 0.2  # PX4 MPC_XY_VEL_D_ACC, on the velocity's derivative
VEL_D_LP_HZ = 5.0  # PX4 MPC_VELD_LP: that derivative's low-pass cut-off
VEL_Z_P = 4.0
VEL_Z_I = 2.0
ATT_P = 5.0
ATT_YAW_P = 2.8
RATE_P = 18.0
RATE_I = 2.0
RATE_YAW_P = 8.0
TILT_MAX_RAD = math.radians(35.0)
RATE_MAX_RADPS = math.radians(220.0)
_INT_LIMIT = 3.0  # m/s^2: the most the velocity integrators may add


@dataclass
class Setpoint:
    """What the navigator asks of the controller (ENU, SI).

    With `z_velocity_only` the vertical channel follows `vz` alone (landing, where there is
    no altitude to hold), and `idle` keeps the rotors at idle on the ground.
    """

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    vx: float = 0.0
    vy: float = 0.0
    vz: float = 0.0
    ax: float = 0.0
    ay: float = 0.0
    az: float = 0.0
    yaw: float = 0.0
    z_velocity_only: bool = False
    idle: bool = False


class Controller:
    def __init__(self, body: RigidBody, v_xy_max: float, v_up_max: float, v_down_max: float,
                 idle_rotor_radps: float, yaw_rate_max_radps: float) -> None:
        self.body = body
        self.yaw_rate_max = yaw_rate_max_radps  # the profile's yaw_rate_dps (PX4 MPC_YAWRAUTO_MAX)
        self.v_xy_max = v_xy_max
        self.v_up_max = v_up_max
        self.v_down_max = v_down_max
        self.idle_rotor_radps = idle_rotor_radps
        self.reset()

    def reset(self) -> None:
        self.ix = self.iy = self.iz = 0.0
        self.irx = self.iry = 0.0
        self.thrust_cmd_n = 0.0
        self._v_prev: tuple[float, float] | None = None
        self.dvx = self.dvy = 0.0

    def rotor_commands(self, sp: Setpoint, dt: float, armed: bool) -> list[float]:
        b = self.body
        if not armed:
            self.reset()
            return [0.0, 0.0, 0.0, 0.0]
        if sp.idle:
            self.reset()
            return [self.idle_rotor_radps] * 4

        # Position -> velocity.
        vx_c = sp.vx + POS_XY_P * (sp.x - b.x)
        vy_c = sp.vy + POS_XY_P * (sp.y - b.y)
        vh = math.hypot(vx_c, vy_c)
        limit = self.v_xy_max * 1.2  # small margin so a lagging vehicle can catch its setpoint
        if vh > limit:
            vx_c *= limit / vh
            vy_c *= limit / vh
        vz_c = sp.vz if sp.z_velocity_only else sp.vz + POS_Z_P * (sp.z - b.z)
        vz_c = min(max(vz_c, -self.v_down_max), self.v_up_max)

        # Velocity -> acceleration (PI plus feed-forward).
        ex, ey, ez = vx_c - b.vx, vy_c - b.vy, vz_c - b.vz
        if not b.on_ground:
            self.ix = _clamp(self.ix + VEL_XY_I * ex * dt, _INT_LIMIT)
            self.iy = _clamp(self.iy + VEL_XY_I * ey * dt, _INT_LIMIT)
        self.iz = _clamp(self.iz + VEL_Z_I * ez * dt, _INT_LIMIT)
        if self._v_prev is not None:
            k = 1.0 - math.exp(-2.0 * math.pi * VEL_D_LP_HZ * dt)
            self.dvx += k * ((b.vx - self._v_prev[0]) / dt - self.dvx)
            self.dvy += k * ((b.vy - self._v_prev[1]) / dt - self.dvy)
        self._v_prev = (b.vx, b.vy)
        ax_c = sp.ax + VEL_XY_P * ex + self.ix - VEL_XY_D * self.dvx
        ay_c = sp.ay + VEL_XY_P * ey + self.iy - VEL_XY_D * self.dvy
        az_c = sp.az + VEL_Z_P * ez + self.iz

        # Acceleration -> thrust vector, tilt limited (PX4 keeps altitude first).
        fz = max(az_c + G, 0.3 * G)
        fh = math.hypot(ax_c, ay_c)
        fh_max = fz * math.tan(TILT_MAX_RAD)
        if fh > fh_max:
            ax_c *= fh_max / fh
            ay_c *= fh_max / fh
        m = b.mass
        fx, fy, fz = m * ax_c, m * ay_c, m * fz
        norm = math.sqrt(fx * fx + fy * fy + fz * fz)

        # Thrust direction -> roll/pitch in the yaw frame (R = Rz Ry Rx).
        cy, sy = math.cos(b.yaw), math.sin(b.yaw)
        fxy = cy * fx + sy * fy
        fyy = -sy * fx + cy * fy
        roll_sp = math.asin(max(-1.0, min(1.0, -fyy / norm)))
        pitch_sp = math.atan2(fxy, fz)
        # Collective: the part of the wanted force along the body's current thrust axis.
        sr, cr = math.sin(b.roll), math.cos(b.roll)
        sp_, cp = math.sin(b.pitch), math.cos(b.pitch)
        ux = cr * sp_ * cy + sr * sy
        uy = cr * sp_ * sy - sr * cy
        uz = cr * cp
        thrust = max(0.0, fx * ux + fy * uy + fz * uz)
        self.thrust_cmd_n = thrust

        # Attitude -> rates -> torques.
        p = b.p
        yaw_err = (sp.yaw - b.yaw + math.pi) % (2.0 * math.pi) - math.pi
        pr_sp = _clamp(ATT_P * (roll_sp - b.roll), RATE_MAX_RADPS)
        qr_sp = _clamp(ATT_P * (pitch_sp - b.pitch), RATE_MAX_RADPS)
        rr_sp = _clamp(ATT_YAW_P * yaw_err, self.yaw_rate_max)
        erx, ery = pr_sp - b.roll_rate, qr_sp - b.pitch_rate
        if not b.on_ground:
            self.irx = _clamp(self.irx + RATE_I * erx * dt, 1.0)
            self.iry = _clamp(self.iry + RATE_I * ery * dt, 1.0)
        tau_x = p.ixx_kgm2 * (RATE_P * erx + self.irx)
        tau_y = p.iyy_kgm2 * (RATE_P * ery + self.iry)
        tau_z = p.izz_kgm2 * RATE_YAW_P * (rr_sp - b.yaw_rate)
        return b.mix(thrust, tau_x, tau_y, tau_z)


def _clamp(v: float, limit: float) -> float:
    return limit if v > limit else -limit if v < -limit else v
