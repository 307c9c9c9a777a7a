"""The built-in vehicle behaves as PX4 SITL did in the recorded mission flight
(tests/px4/fixtures/px4_mission_flight.json, made by tests/px4/record_fixture.py): same mission
read-back frames, command results, mode and landed-state sequences, STATUSTEXTs, and every
message type a client uses, in both battery modes."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from gcs.link.mission_items import RawItem
from tests.px4.mavlink_flight import FlightRecord, fly
from tests.vehicle import running_vehicle

FIXTURE = Path(__file__).resolve().parents[1] / "px4" / "fixtures" / "px4_mission_flight.json"
PX4 = json.loads(FIXTURE.read_text(encoding="utf-8"))

# Periodic messages PX4 sends that clients read (MAVSDK's telemetry plugins, our decoder and
# recorder): the built-in vehicle must send each of them too, at 1 Hz at least.
CLIENT_STREAMS = ("HEARTBEAT", "SYS_STATUS", "BATTERY_STATUS", "ATTITUDE", "ATTITUDE_QUATERNION",
                  "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "GPS_RAW_INT", "VFR_HUD", "EXTENDED_SYS_STATE",
                  "HOME_POSITION", "MISSION_CURRENT", "HIGHRES_IMU", "ALTITUDE", "ESTIMATOR_STATUS",
                  "SYSTEM_TIME")
EVENTS = ("STATUSTEXT", "MISSION_ITEM_REACHED")

pytestmark = pytest.mark.timeout(240)


def rows() -> list[RawItem]:
    return [RawItem(**{k: (math.nan if v is None else v) for k, v in r.items()}) for r in PX4["uploaded"]]


@pytest.fixture(scope="module", params=["model", "px4sitl"])
def flown(request) -> FlightRecord:
    lat, lon, alt = PX4["home"]
    with running_vehicle(speed=10, battery=request.param, home=f"{lat},{lon},{alt}") as v:
        return fly(v.port, rows=rows(), wall_timeout_s=200)


def test_the_fixture_is_a_whole_px4_flight():
    assert PX4["upload_ack"] == 0 and PX4["download"]["count"] == len(PX4["uploaded"])
    assert PX4["modes"][-1] == "AUTO.MISSION" and PX4["landed_states"][-1] == 1
    assert set(CLIENT_STREAMS) | set(EVENTS) <= set(PX4["rates_hz"])


def test_mission_reads_back_in_the_int_frames_as_from_px4(flown):
    assert flown.upload_ack == PX4["upload_ack"]
    assert flown.download_count == PX4["download"]["count"]
    ours = [(i["seq"], i["type"], i["frame"], i["command"]) for i in flown.download]
    theirs = [(i["seq"], i["type"], i["frame"], i["command"]) for i in PX4["download"]["items"]]
    assert ours == theirs  # e.g. uploaded in frame 3, read back in frame 6


def test_command_results_modes_and_landed_states_as_px4(flown):
    results = {(a["command"], a["result"]) for a in flown.acks}
    assert {(a["command"], a["result"]) for a in PX4["command_results"]} <= results
    assert flown.modes == PX4["modes"]
    assert flown.landed_states == PX4["landed_states"]
    assert flown.reached == PX4["reached"]


def test_status_texts_as_px4(flown):
    ours = [(sev, text.strip()) for sev, text in flown.status_texts]
    theirs = [(sev, text.strip()) for sev, text in PX4["status_texts"]]
    it = iter(ours)
    missing = [t for t in theirs if t not in it]  # PX4's, in PX4's order
    assert not missing, f"PX4 said {missing}, the built-in vehicle did not (it said {ours})"


def test_every_message_type_clients_use_is_sent(flown):
    rates = flown.rates_hz()
    slow = {k: rates.get(k, 0.0) for k in CLIENT_STREAMS if rates.get(k, 0.0) < min(1.0, 0.9 * PX4["rates_hz"][k])}
    assert not slow, f"sent too rarely or never (Hz): {slow}"
    for k in EVENTS:
        assert rates.get(k, 0.0) > 0, k
