"""Injected faults: a link that drops out, a messy link, failed sensors, a weak cell."""

from __future__ import annotations

import csv
import time

import pytest
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from pymavlink.dialects.v20 import common as mavlink

from tests.sitl.client import autopilot, raw_mission, same_items, zigzag
from tests.sitl.test_mavlink_wire import Gcs
from tests.sitl.test_physics import run_until, simulation, take_off
from tests.vehicle import running_vehicle

pytestmark = pytest.mark.timeout(60)


def test_the_link_drops_for_the_window_and_comes_back():
    with running_vehicle(speed=5, drop_link_at=8.0, drop_link_for=3.0) as v:
        g = Gcs(v.port)
        try:
            boot_ms: list[int] = []
            end = time.monotonic() + 3.0
            while time.monotonic() < end:
                m = g.recv("ATTITUDE", timeout_s=0.5)
                if m is not None:
                    boot_ms.append(m.time_boot_ms)
            gaps = [b - a for a, b in zip(boot_ms, boot_ms[1:], strict=False)]
            assert max(gaps) >= 2900  # ~3 s of vehicle time with nothing on the link
            assert boot_ms[0] < 8000 and boot_ms[-1] > 11000  # before, and telemetry again after
        finally:
            g.close()


async def test_upload_through_duplicated_reordered_delayed_packets():
    items = raw_mission(zigzag(20), takeoff=False, land=False)
    with running_vehicle(speed=5, duplicate=0.2, reorder=0.2, latency=30, seed=5) as v:
        async with autopilot(v.url, timeout_s=15) as system:
            raw = MissionRawAsync(system)
            await raw.upload_mission(items)
            assert same_items(await raw.download_mission(), items)


def test_failed_gps_refuses_arming_with_the_reason():
    with running_vehicle(speed=10, fail_sensor=["gps"]) as v:
        g = Gcs(v.port)
        try:
            # Bounded by time, not by a count of messages (10x telemetry is ~900 a second). A
            # command left unanswered is sent again each second with the confirmation count
            # raised, as the MAVLink command protocol has a ground station do: on UDP an ACK
            # can be lost however the client reads, and PX4 answers every refused arm again.
            seen = {}
            end = time.monotonic() + 10.0
            confirmation = 0
            while len(seen) < 2 and time.monotonic() < end:
                g.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, confirmation,
                                        1, 0, 0, 0, 0, 0, 0)
                confirmation = min(confirmation + 1, 255)
                retry_at = time.monotonic() + 1.0
                while len(seen) < 2 and time.monotonic() < retry_at:
                    m = g.recv(["COMMAND_ACK", "STATUSTEXT"], timeout_s=retry_at - time.monotonic(),
                               where=lambda m: (m.get_type() == "COMMAND_ACK"
                                                and m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM)
                               or (m.get_type() == "STATUSTEXT" and "Arming denied" in m.text))
                    if m is not None:
                        seen[m.get_type()] = m
            assert set(seen) == {"COMMAND_ACK", "STATUSTEXT"}, f"within 10 s the vehicle answered only {sorted(seen)}"
            assert seen["COMMAND_ACK"].result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
            assert "GPS" in seen["STATUSTEXT"].text
            assert g.recv("GPS_RAW_INT").fix_type == mavlink.GPS_FIX_TYPE_NO_FIX
        finally:
            g.close()


def test_failed_current_sensor_and_cell_taps_report_like_a_pack_voltage_monitor():
    with running_vehicle(speed=10, fail_sensor=["current", "cells"]) as v:
        g = Gcs(v.port)
        try:
            b = g.recv("BATTERY_STATUS")
            assert b.current_battery == -1 and b.current_consumed == -1 and b.energy_consumed == -1
            assert 15500 < b.voltages[0] < 17000 and list(b.voltages[1:]) == [65535] * 9
            assert g.recv("SYS_STATUS").current_battery == -1
        finally:
            g.close()


def test_a_weak_cell_drains_first_and_sags_most(tmp_path):
    sim = simulation(tmp_path, "--weak-cell", "2:0.7:2.0", "--seed", "4")
    take_off(sim)
    run_until(sim, lambda: sim.autopilot.t > 120.0)
    sim.close()
    last = list(csv.DictReader((tmp_path / "truth.csv").open()))[-1]
    soc = [float(last[f"soc_cell{i}"]) for i in range(4)]
    volts = [float(last[f"v_cell{i}"]) for i in range(4)]
    assert min(range(4), key=soc.__getitem__) == 2 and float(last["soc_pack"]) == soc[2]
    assert min(range(4), key=volts.__getitem__) == 2
    others = [s for i, s in enumerate(soc) if i != 2]
    assert 1.0 - soc[2] > 1.3 * (1.0 - max(others))  # 0.7x capacity: ~1.4x the SOC drop


def test_current_bias_shows_in_the_fuel_gauge_but_not_in_the_truth(tmp_path):
    sim = simulation(tmp_path, "--noise", "current_a=0,current_bias_a=2.0")
    take_off(sim)
    run_until(sim, lambda: sim.autopilot.t > 60.0)
    sim.close()
    last = list(csv.DictReader((tmp_path / "truth.csv").open()))[-1]
    gauge_drop = 1.0 - float(last["gauge"])
    true_drop = 1.0 - float(last["soc_pack"])
    # 2 A of bias over ~60 s overstates the charge drawn by ~120 C = 1 % of 3.3 Ah.
    assert gauge_drop - true_drop == pytest.approx(2.0 * float(last["t_s"]) / (3.3 * 3600), abs=0.004)


def test_gps_lost_in_flight_makes_it_land(tmp_path):
    sim = simulation(tmp_path, "--fail-sensor", "gps@30")
    take_off(sim)
    assert sim.autopilot.mode[1] == 3  # holding at 10 m when the receiver fails
    run_until(sim, lambda: not sim.autopilot.armed)
    assert 30.0 < sim.autopilot.t < 60.0 and sim.body.z == 0.0
    assert sim.faults.gps_failed and not sim.autopilot.gps_fix


def test_link_loss_failsafe_returns_when_enabled(tmp_path):
    sim = simulation(tmp_path, "--param", "NAV_DLL_ACT=2", "--param", "RTL_RETURN_ALT=12")
    take_off(sim)
    sim.autopilot.gcs_heartbeat()
    heard_at = sim.autopilot.t
    run_until(sim, lambda: sim.autopilot.link_lost)
    assert sim.autopilot.t - heard_at == pytest.approx(10.0, abs=0.05)  # COM_DL_LOSS_T
    assert sim.autopilot.mode == (4, 5)  # AUTO.RTL
    sim.autopilot.gcs_heartbeat()
    assert not sim.autopilot.link_lost
    sim.close()
