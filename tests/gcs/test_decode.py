"""The frame -> event translation on real pymavlink frames (what both links share)."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from gcs.link import events as ev
from gcs.link.decode import TelemetryDecoder, px4_mode_name

MAV = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)


def frame(msg):
    """Pack and parse back, so the decoder sees exactly what arrives over UDP."""
    data = msg.pack(MAV)
    MAV.seq = (MAV.seq + 1) % 256
    return mavlink.MAVLink(None).parse_buffer(data)[0]


def heartbeat(custom_mode=4 << 16 | 4 << 24, armed=True):
    base = 1 | (128 if armed else 0)
    return frame(mavlink.MAVLink_heartbeat_message(2, 12, base, custom_mode, 4, 3))


def battery(voltages, current_ca=1500, consumed=100, ext=(0, 0, 0, 0)):
    slots = list(voltages) + [65535] * (10 - len(voltages))
    return frame(mavlink.MAVLink_battery_status_message(
        0, 0, 0, 2500, slots, current_ca, consumed, -1, 77, 0, 0, list(ext), 0, 0))  # fmt: skip


def decoder_with_vehicle() -> TelemetryDecoder:
    d = TelemetryDecoder()
    d.decode(heartbeat(), 100.0)
    d.decode(frame(mavlink.MAVLink_attitude_message(5000, 0, 0, 0, 0, 0, 0)), 100.0)
    return d


def test_px4_mode_names():
    assert px4_mode_name(1, 4 << 16 | 4 << 24) == "AUTO.MISSION"
    assert px4_mode_name(1, 4 << 16 | 3 << 24) == "AUTO.LOITER"
    assert px4_mode_name(1, 4 << 16 | 5 << 24) == "AUTO.RTL"
    assert px4_mode_name(1, 3 << 16) == "POSCTL"


def test_first_heartbeat_gives_mode_and_armed_then_only_changes():
    d = TelemetryDecoder()
    first = d.decode(heartbeat(), 1.0)
    assert [type(e) for e in first] == [ev.FlightMode, ev.Armed]
    assert first[0].mode == "AUTO.MISSION" and first[1].armed
    assert d.decode(heartbeat(), 2.0) == []
    (mode,) = d.decode(heartbeat(4 << 16 | 5 << 24), 3.0)
    assert mode.mode == "AUTO.RTL"


def test_ground_station_frames_are_not_the_vehicle():
    d = TelemetryDecoder(ground_sysid=245)
    gcs = mavlink.MAVLink(None, srcSystem=245, srcComponent=190)
    data = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(gcs)
    assert d.decode(mavlink.MAVLink(None).parse_buffer(data)[0], 1.0) == []
    assert d.vehicle_sysid is None


def test_battery_cells_current_and_vehicle_time():
    d = decoder_with_vehicle()
    (b,) = d.decode(battery([4100, 4090, 4080, 4070]), 100.0)
    assert b.cell_voltages_v == (4.1, 4.09, 4.08, 4.07)
    assert abs(b.pack_voltage_v - 16.34) < 1e-9
    assert b.current_a == 15.0 and b.consumed_ah == 0.1 and b.remaining_pct == 77
    assert b.vehicle_s == 5.0  # the vehicle's clock, not the arrival time


def test_battery_sentinels_become_none():
    d = decoder_with_vehicle()
    (b,) = d.decode(battery([3900] * 4, current_ca=-1, consumed=-1), 100.0)
    assert b.current_a is None and b.consumed_ah is None and b.consumed_j is None


def test_px4_sitl_pack_voltage_in_slot_zero_is_not_a_cell():
    d = decoder_with_vehicle()
    (b,) = d.decode(battery([16200], current_ca=-1), 100.0)
    assert b.cell_voltages_v is None and b.pack_voltage_v == 16.2
    assert "pack voltage" in b.note


def test_cells_beyond_ten_come_from_voltages_ext():
    d = decoder_with_vehicle()
    (b,) = d.decode(battery([3800] * 10, ext=(3700, 3750, 0, 0)), 100.0)
    assert len(b.cell_voltages_v) == 12 and b.cell_voltages_v[-2:] == (3.7, 3.75)


def test_sys_status_is_used_only_without_battery_status():
    d = decoder_with_vehicle()  # first vehicle frame at t = 100 s
    sys_status = mavlink.MAVLink_sys_status_message(0, 0, 0, 500, 16100, 1200, 80, 0, 0, 0, 0, 0, 0)
    assert _batteries(d.decode(frame(sys_status), 101.0)) == []  # BATTERY_STATUS may still come
    (b,) = _batteries(d.decode(frame(sys_status), 106.0))
    assert b.source == "SYS_STATUS" and b.pack_voltage_v == 16.1 and b.current_a == 12.0
    d.decode(battery([4000] * 4), 107.0)
    assert _batteries(d.decode(frame(sys_status), 108.0)) == []


def _batteries(events):
    return [e for e in events if isinstance(e, ev.Battery)]


def _sys_status(present: int, health: int):
    return frame(mavlink.MAVLink_sys_status_message(present, present, health, 500, 16100, -1, -1,
                                                    0, 0, 0, 0, 0, 0))


def test_pre_arm_checks_from_px4_which_sets_the_bit_in_the_health_mask_only():
    """As PX4 SITL sends it (measured): present and enabled never carry the bit, health does
    from the moment commander says "Ready for takeoff"; emitted on a change, and again once a
    second for a subscriber that joins later."""
    bit = mavlink.MAV_SYS_STATUS_PREARM_CHECK
    d = decoder_with_vehicle()  # a PX4 heartbeat
    (booting,) = [e for e in d.decode(_sys_status(0, 0), 100.1) if isinstance(e, ev.Prearm)]
    assert booting.ready is False
    assert not [e for e in d.decode(_sys_status(0, 0), 100.3) if isinstance(e, ev.Prearm)]
    (ready,) = [e for e in d.decode(_sys_status(0, bit), 102.0) if isinstance(e, ev.Prearm)]
    assert ready.ready is True
    assert not [e for e in d.decode(_sys_status(0, bit), 102.5) if isinstance(e, ev.Prearm)]
    (again,) = [e for e in d.decode(_sys_status(0, bit), 103.1) if isinstance(e, ev.Prearm)]
    assert again.ready is True


def test_pre_arm_checks_not_claimed_for_a_vehicle_that_does_not_report_them():
    d = TelemetryDecoder()
    d.decode(frame(mavlink.MAVLink_heartbeat_message(2, 3, 1, 0, 4, 3)), 100.0)  # ArduPilot
    assert not [e for e in d.decode(_sys_status(0, 0), 100.1) if isinstance(e, ev.Prearm)]
    bit = mavlink.MAV_SYS_STATUS_PREARM_CHECK
    (e,) = [e for e in d.decode(_sys_status(bit, 0), 100.2) if isinstance(e, ev.Prearm)]
    assert e.ready is False


def test_lost_frames_counted_from_sequence_gaps():
    d = decoder_with_vehicle()
    MAV.seq = (MAV.seq + 5) % 256  # five frames "lost" on the way
    d.decode(battery([4000] * 4), 100.0)
    assert d.seq.lost == 5


def test_highres_imu_moves_the_clock_from_its_microsecond_stamp():
    """PX4 sends HIGHRES_IMU (time_usec, no time_boot_ms): it once raised per frame."""
    d = decoder_with_vehicle()
    imu = frame(mavlink.MAVLink_highres_imu_message(
        9_000_000, 0, 0, -9.8, 0, 0, 0, 0, 0, 0, 1013, 0, 0, 20, 0))  # fmt: skip
    assert d.decode(imu, 104.0) == []
    assert d.clock.now(104.0) == 9.0
    assert not d.decode_errors


def test_a_frame_the_decoder_cannot_use_is_counted_once_by_type_and_never_raises(caplog):
    d = decoder_with_vehicle()
    bad = frame(mavlink.MAVLink_vfr_hud_message(1, 2, 3, 4, 5, 6))
    bad.throttle = None  # float(None) raises inside the VFR_HUD handler
    for k in range(50):
        assert d.decode(bad, 101.0 + k) == []
    assert d.decode_errors == {"VFR_HUD": 50}
    assert len([r for r in caplog.records if "VFR_HUD" in r.getMessage()]) == 1
    assert d.health(200.0, True).decode_errors == 50
    assert d.decode(heartbeat(custom_mode=4 << 16 | 3 << 24), 200.0)  # still decoding


def test_packet_loss_is_counted_per_system_and_component():
    """Two components of one vehicle interleave their own sequence numbers: no loss."""
    d = decoder_with_vehicle()
    cam = mavlink.MAVLink(None, srcSystem=1, srcComponent=100)
    parse = mavlink.MAVLink(None)
    for k in range(300):
        d.decode(heartbeat(), 101.0 + k)
        data = mavlink.MAVLink_heartbeat_message(30, 8, 0, 0, 4, 3).pack(cam)
        cam.seq = (cam.seq + 1) % 256
        d.decode(parse.parse_buffer(data)[0], 101.0 + k)
    h = d.health(500.0, True)
    assert h.received_packets == 602 and h.lost_packets == 0 and h.loss_pct == 0.0
    MAV.seq = (MAV.seq + 5) % 256  # five frames of the autopilot lost on the way
    d.decode(heartbeat(), 501.0)
    assert d.health(502.0, True).lost_packets == 5


def _frames_with_seq(seqs, msg_factory):
    out = []
    for s in seqs:
        MAV.seq = s % 256
        out.append(frame(msg_factory()))
    return out


def test_duplicate_and_reordered_sequence_numbers_are_not_loss():
    """A duplicate (10, 11, 13, 13) or frames one place out of order (14, 16, 15) are not
    loss; really missing numbers are."""
    MAV.seq = 8
    d = decoder_with_vehicle()  # frames 8 and 9
    att = lambda: mavlink.MAVLink_attitude_message(6000, 0, 0, 0, 0, 0, 0)  # noqa: E731
    for f in _frames_with_seq([10, 11, 13, 13, 14, 16, 15, 17] + list(range(18, 300)), att):
        d.decode(f, 101.0)
    assert d.health(102.0, True).lost_packets == 0
    for f in _frames_with_seq([300, 303, 304], att):  # two really lost
        d.decode(f, 103.0)
    assert d.health(104.0, True).lost_packets == 2


def test_a_long_statustext_in_chunks_is_one_message():
    """PX4's refusal reason arrives in two STATUSTEXT chunks of the same id."""
    d = decoder_with_vehicle()
    first = "Arming denied: Resolve system health failures firs"
    a = d.decode(frame(mavlink.MAVLink_statustext_message(2, first.encode(), 7, 0)), 101.0)
    b = d.decode(frame(mavlink.MAVLink_statustext_message(2, b"t\t", 7, 1)), 101.01)
    assert a == [] and [e.text for e in b] == ["Arming denied: Resolve system health failures first"]
    assert d.status_since(100.5) == "Arming denied: Resolve system health failures first"
    short = d.decode(frame(mavlink.MAVLink_statustext_message(6, b"Takeoff detected", 0, 0)), 102.0)
    assert [e.text for e in short] == ["Takeoff detected"]


def test_a_message_pymavlink_does_not_know_keeps_its_sender_and_sequence():
    """PX4 sends ids pymavlink lacks (e.g. 380): they count for their sender, so the
    numbers they use are not taken for lost frames."""
    from gcs.link.decode import with_header

    MAV.seq = 40
    d = decoder_with_vehicle()  # 40, 41
    payload = bytes(range(20))
    raw = bytearray([0xFD, len(payload), 0, 0, 42, 1, 1, 380 & 0xFF, 380 >> 8, 0]) + payload + b"\0\0"
    unknown = with_header(mavlink.MAVLink(None).parse_buffer(bytes(raw))[0])
    assert unknown.get_type() == "UNKNOWN_380" and unknown.get_seq() == 42
    assert (unknown.get_srcSystem(), unknown.get_srcComponent()) == (1, 1)
    assert d.decode(unknown, 101.0) == []
    MAV.seq = 43
    d.decode(heartbeat(), 101.1)
    assert d.health(102.0, True).lost_packets == 0 and d.frames_from_vehicle == 4


def test_a_chunked_statustext_whose_end_never_comes_is_still_shown():
    """PX4 sends a text of exactly 50 characters with an id and no second chunk."""
    d = decoder_with_vehicle()
    text = "Preflight Fail: Vehicle is in safety configuration"
    assert len(text) == 50
    assert d.decode(frame(mavlink.MAVLink_statustext_message(2, text.encode(), 1, 0)), 101.0) == []
    later = d.decode(frame(mavlink.MAVLink_attitude_message(7000, 0, 0, 0, 0, 0, 0)), 101.6)
    assert [e.text for e in later if isinstance(e, ev.StatusText)] == [text]
    assert d.status_since(100.9) == text


def wind_cov(north, east, var_horiz=0.16, alt=35.2, t_us=69_436_000):
    """WIND_COV as PX4 fills it (WIND_COV.hpp): no vertical wind, no accuracies."""
    return frame(mavlink.MAVLink_wind_cov_message(t_us, north, east, 0.0, var_horiz, 0.0, alt, 0.0, 0.0))


def test_wind_cov_is_the_air_velocity_turned_enu_with_where_it_blows_from():
    d = decoder_with_vehicle()
    (w,) = d.decode(wind_cov(-3.0, -4.0), 101.0)  # air moving south-west: a north-east wind
    assert isinstance(w, ev.WindEstimate)
    assert (w.air_east_mps, w.air_north_mps, w.air_up_mps) == (-4.0, -3.0, 0.0)
    assert w.speed_mps == 5.0
    assert abs(w.from_deg - 53.13) < 0.01  # from the north-east, clockwise from north
    assert abs(w.variance_horiz_m2s2 - 0.16) < 1e-6 and abs(w.sigma_mps - 0.2828) < 1e-4
    assert abs(w.alt_amsl_m - 35.2) < 1e-4
    assert w.vehicle_s is not None and w.wall_s == 101.0


def test_wind_from_the_west_blows_east():
    (w,) = decoder_with_vehicle().decode(wind_cov(0.0, 6.0), 101.0)
    assert abs(w.from_deg - 270.0) < 1e-9 and w.speed_mps == 6.0


def test_wind_cov_without_an_estimate_gives_nothing_and_unknown_fields_are_none():
    d = decoder_with_vehicle()
    assert d.decode(wind_cov(float("nan"), float("nan")), 101.0) == []
    (w,) = d.decode(wind_cov(1.0, 0.0, var_horiz=float("nan"), alt=float("nan")), 102.0)
    assert w.variance_horiz_m2s2 is None and w.sigma_mps is None and w.alt_amsl_m is None
    assert sum(d.decode_errors.values()) == 0


def test_the_flight_state_keeps_the_last_wind_estimate():
    from gcs.live.state import FlightState

    d, s = decoder_with_vehicle(), FlightState()
    assert s.wind is None
    for e in d.decode(wind_cov(0.0, 2.0), 101.0) + d.decode(wind_cov(0.0, 3.0), 102.0):
        s.fold(e)
    assert s.wind is not None and s.wind.speed_mps == 3.0 and s.vehicle_s == s.wind.vehicle_s


def _progress(d: TelemetryDecoder, msg) -> ev.MissionProgress:
    (event,) = [e for e in d.decode(frame(msg), 100.0) if isinstance(e, ev.MissionProgress)]
    return event


def test_a_new_mission_forgets_the_item_reached_in_the_one_before():
    d = decoder_with_vehicle()
    assert _progress(d, mavlink.MAVLink_mission_current_message(2, 5)).reached is None
    assert _progress(d, mavlink.MAVLink_mission_item_reached_message(2)).reached == 2
    # a 2-item way home uploaded in flight: item 2 of the 5 is not its end
    assert _progress(d, mavlink.MAVLink_mission_current_message(0, 2)).reached is None
    assert _progress(d, mavlink.MAVLink_mission_item_reached_message(0)).reached == 0
    assert _progress(d, mavlink.MAVLink_mission_current_message(1, 2)).reached == 0
    # the same count uploaded again: the current item goes back before the one reached
    assert _progress(d, mavlink.MAVLink_mission_item_reached_message(1)).reached == 1
    assert _progress(d, mavlink.MAVLink_mission_current_message(0, 2)).reached is None
