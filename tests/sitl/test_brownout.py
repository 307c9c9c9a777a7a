"""A pack drained to the end browns out (issue 12): the ESCs cut the motors, the voltage floors
above 0 V and every battery figure still fits its MAVLink field."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from sitl.endpoint import i16_ca, u16_mv
from sitl.powertrain import BROWNOUT_CELL_V
from tests.sitl.test_physics import run_until, simulation, take_off


def test_a_drained_pack_browns_out_and_its_figures_stay_in_their_fields(tmp_path):
    # 4 % left and no battery failsafe: it hovers until the pack gives out
    sim = simulation(tmp_path, "--initial-soc", "0.04", "--param", "COM_LOW_BAT_ACT=0",
                     "--param", "BAT_LOW_THR=0.01")
    take_off(sim, 10.0)
    seen = {"sys": 0, "bat": 0}

    def encode_both() -> bool:
        # what the endpoint sends: packing raises struct.error if a figure leaves its field
        sim.endpoint._msg_sys_status().pack(sim.endpoint.mav)
        sim.endpoint._msg_battery_status().pack(sim.endpoint.mav)
        seen["sys"] += 1
        return sim.power.browned_out

    run_until(sim, encode_both, max_steps=400_000)
    assert min(sim.power.state.cell_voltages_v) < BROWNOUT_CELL_V or sim.power.state.power_limited
    # the motors are cut, the vehicle comes down, and the pack (avionics load only) keeps a
    # positive voltage while the ground station goes on reading it
    run_until(sim, lambda: sim.body.on_ground, max_steps=100_000)
    for _ in range(3000):  # 30 s on the ground, still armed, still reporting
        sim.step()
        msg = sim.endpoint._msg_sys_status()
        msg.pack(sim.endpoint.mav)
        assert 0 <= msg.voltage_battery <= 65534
        bat = sim.endpoint._msg_battery_status()
        bat.pack(sim.endpoint.mav)
    assert sim.power.state.pack_voltage_v > 0
    assert sim.controller is not None and sim.body.thrust_n < 1.0  # no thrust: motors stopped
    assert seen["sys"] > 0
    sim.close()


def test_field_clamps():
    assert u16_mv(-3.2) == 0 and u16_mv(70.0) == 65534 and u16_mv(float("nan")) == 65535
    assert u16_mv(16.2) == 16200
    assert i16_ca(1000.0) == 32767 and i16_ca(-1000.0) == -32767
    assert i16_ca(-0.01) == 0  # never MAVLink's -1 "not measured" by rounding
    assert i16_ca(12.34) == 1234
    assert mavlink.MAVLINK_MSG_ID_SYS_STATUS == 1
