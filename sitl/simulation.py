"""The vehicle process: builds the parts and runs physics in vehicle time, paced to the wall.

Physics, control, battery and telemetry all advance in fixed 10 ms steps of vehicle time;
the loop runs as many steps as the wall clock times the speed factor allows, then serves
the network, then sleeps in select() until the next step is due or a datagram arrives.
Everything random (wind, sensor noise, link faults, cell spread) draws from streams seeded
by --seed, so a run with the same seed and the same commands at the same vehicle times is
the same run.
"""

from __future__ import annotations

import argparse
import functools
import math
import select
import time
from pathlib import Path

from battery.pack import PackSpec
from planner.profile import load_profile
from sitl.autopilot import LANDED_ON_GROUND, Autopilot, Health
from sitl.control import Controller
from sitl.dynamics import RigidBody, RigidBodyParams
from sitl.endpoint import Endpoint, Faults, encoder, send_statustext
from sitl.geo import Home
from sitl.link import Link, LinkFaults, parse_url
from sitl.mission import MissionProtocol
from sitl.params import ParamError, default_params
from sitl.powertrain import PowerTrain, SensorNoise
from sitl.truth import TruthWriter
from sitl.wind import Wind

DT = 0.01  # 100 Hz physics
MAX_BATCH_WALL_S = 0.01  # serve the network at least this often
IDLE_ROTOR_FRACTION = 0.25  # armed on the ground: PX4 spins the motors at idle


class Simulation:
    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        profile = load_profile(args.profile)
        spec = PackSpec.from_profile_section(profile.pack)
        dyn = RigidBodyParams.from_profile_section(profile.dynamics, f"{profile.source} [dynamics]")
        a, f = profile.airframe, profile.flight
        self.home = Home(*args.home)
        self.speed = args.speed
        self.body = RigidBody(dyn, a.mass_kg, a.drag_area_m2, a.air_density_kgpm3)
        self.params = default_params(f, spec.ns, spec.capacity_ah * spec.np * 1000.0)
        for name, value in args.param:
            try:
                self.params.set(name, value)
            except ParamError as exc:
                raise ParamError(f"--param {name}: {exc}") from None
        noise = SensorNoise.parse(args.noise)
        if args.weak_cell is not None and not 0 <= args.weak_cell[0] < spec.ns:
            raise ValueError(f"--weak-cell {args.weak_cell[0]}: the pack has cells 0..{spec.ns - 1}")
        self.power = PowerTrain(a, spec, self.params, args.seed, args.initial_soc, args.battery, noise,
                                args.weak_cell, 1.0 / args.battery_rate)
        self.controller = Controller(self.body, f.v_max_mps, self.params["MPC_Z_VEL_MAX_UP"],
                                     self.params["MPC_Z_VEL_MAX_DN"],
                                     IDLE_ROTOR_FRACTION * dyn.rotor_speed_max_radps,
                                     math.radians(f.yaw_rate_dps))
        self.wind = Wind(args.wind[0], args.wind[1], args.seed)
        endpoints = [parse_url(u) for u in args.connect]
        self.link = Link(endpoints, LinkFaults(args.loss, args.duplicate, args.reorder, args.latency / 1000.0),
                         args.seed)
        self.gcs_url = endpoints[0].gcs_url
        self.faults = Faults(frozenset(args.deny_command), frozenset(args.ignore_command),
                             gps_noise_m=noise.gps_m)
        self.health = Health()
        self.pending_failures = sorted(((t, name) for name, t in args.fail_sensor), reverse=True)
        mav = encoder(self.link)
        status = functools.partial(send_statustext, mav)
        self.missions = MissionProtocol(mav, mav.send, status, self._mission_changed)
        self.missions.forget_missions = args.forget_mission
        self.autopilot = Autopilot(self.body, self.controller, self.params, self.home, self.missions,
                                   status, f.v_max_mps, self.health)
        self.endpoint = Endpoint(mav, self.link, self.body, self.autopilot, self.power, self.params, self.home,
                                 self.faults, args.seed, 1.0 / args.battery_rate)
        self.autopilot.battery_remaining = self.power.gauge()
        while self.pending_failures and self.pending_failures[-1][0] <= 0.0:
            self._fail(self.pending_failures.pop()[1])  # failed from boot
        try:
            self.truth = TruthWriter(Path(args.truth), spec.ns) if args.truth else None
        except OSError as exc:
            self.link.close()
            raise ValueError(f"--truth {args.truth}: cannot write it ({exc.strerror})") from None
        self.t = 0.0
        self.steps = 0
        self.running = True

    def _mission_changed(self) -> None:
        self.autopilot.mission_changed()

    # -- one 10 ms step ----------------------------------------------------------------------
    def step(self) -> None:
        b, ap = self.body, self.autopilot
        sp = ap.step(DT)
        cmd = self.controller.rotor_commands(sp, DT, ap.armed)
        if self.power.browned_out:
            cmd = [0.0] * len(cmd)  # the drained pack's ESCs cut the motors
        wind = self.wind.step(DT)
        b.step(cmd, wind, DT)
        self.t += DT
        self.steps += 1
        ax, ay, az = b.vx - wind[0], b.vy - wind[1], b.vz - wind[2]
        airspeed = math.sqrt(ax * ax + ay * ay + az * az)
        if self.power.accumulate(b.thrust_n, airspeed, b.vz, DT, ap.armed):
            ap.battery_remaining = self.power.gauge()
            if self.truth is not None:
                self._truth_row(self.truth, airspeed)
        while self.pending_failures and self.pending_failures[-1][0] <= self.t:
            self._fail(self.pending_failures.pop()[1])
        args = self.args
        if args.drop_link_at is not None:
            self.link.down = args.drop_link_at <= self.t < args.drop_link_at + args.drop_link_for
        self.endpoint.wind = wind
        if self.params["EKF2_DRAG_CTRL"]:
            self.endpoint.wind_estimate.step(wind, ap.landed_state != LANDED_ON_GROUND, DT)
        self.endpoint.tick(self.t)

    def _fail(self, sensor: str) -> None:
        """A sensor stops working: what it reports changes, and the autopilot notices."""
        f = self.faults
        if sensor == "gps":
            f.gps_failed = self.health.gps_failed = True
        elif sensor == "battery":
            f.battery_failed = self.health.battery_failed = True
        elif sensor == "current":
            f.current_failed = True
        elif sensor == "cells":
            f.cells_failed = True
        self.autopilot.sensor_failed(sensor)

    def _truth_row(self, truth: TruthWriter, airspeed: float) -> None:
        s, b = self.power.state, self.body
        lat, lon, alt = self.home.to_geodetic(b.x, b.y, b.z)
        truth.row([self.t, *[float(z) for z in s.cell_soc], float(min(s.cell_soc)), b.x, b.y, b.z,
                   lat, lon, alt, float(s.current_a), float(s.pack_voltage_v), float(s.energy_drawn_j),
                   float(s.charge_drawn_c), *[float(v) for v in s.cell_voltages_v], float(s.power_w),
                   airspeed, b.thrust_n, int(self.autopilot.armed), self.autopilot.custom_mode,
                   self.autopilot.mission_index, self.power.gauge()])

    # -- the loop --------------------------------------------------------------------------
    def run(self) -> None:
        wall0 = time.monotonic()
        t0 = self.t
        socks = self.link.sockets
        fast = math.isinf(self.speed)
        duration = self.args.duration
        while self.running:
            now = time.monotonic()
            target = math.inf if fast else t0 + (now - wall0) * self.speed
            batch_end = now + MAX_BATCH_WALL_S
            while self.t + DT * 0.5 <= target:
                self.step()
                if duration is not None and self.t >= duration:
                    self.running = False
                    break
                if (self.steps & 7) == 0 and time.monotonic() > batch_end:
                    break
            if not fast and target - self.t > 0.5 * self.speed:
                wall0, t0 = time.monotonic(), self.t  # far behind (slow machine): slip, don't burst
            self.endpoint.receive()
            self.missions.poll()
            self.link.flush_delayed()
            if fast or not self.running:
                continue
            wait = wall0 + (self.t + DT - t0) / self.speed - time.monotonic()
            delayed = self.link.next_delayed_s()
            if delayed is not None:
                wait = min(wait, delayed)
            if wait > 0:
                select.select(socks, [], [], min(wait, 0.05))

    def close(self) -> None:
        if self.truth is not None:
            self.truth.close()
        self.link.close()
