"""The PX4 SITL launcher itself: PX4 boots, sends on the API port we were told, and stops."""

from __future__ import annotations

import os
import socket

import pytest
from pymavlink.dialects.v20 import common as mavlink

from tests.px4.conftest import SPEED
from tests.px4_sitl import Px4Sitl, _px4_lock_free

pytestmark = pytest.mark.px4


def test_px4_sends_heartbeats_on_its_api_port_and_stops(px4_launcher) -> None:
    with Px4Sitl(launcher=px4_launcher, speed=SPEED) as px4:
        assert px4.url == f"udpin://0.0.0.0:{px4.api_port}"
        assert not _px4_lock_free(px4.instance)  # PX4 holds its instance lock
        mav = mavlink.MAVLink(None)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("0.0.0.0", px4.api_port))
            s.settimeout(10.0)
            heartbeat = None
            for _ in range(2000):  # bounded: PX4 sends ~hundreds of frames a second
                data, _addr = s.recvfrom(4096)
                for msg in mav.parse_buffer(data) or []:
                    if msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 1:
                        heartbeat = msg
                if heartbeat is not None:
                    break
        assert heartbeat is not None
        assert heartbeat.autopilot == mavlink.MAV_AUTOPILOT_PX4
        workdir, pid, instance = px4.workdir, px4.pid, px4.instance
    with pytest.raises(ProcessLookupError):
        os.killpg(pid, 0)  # the whole group is gone
    assert not workdir.exists()
    assert _px4_lock_free(instance)
