"""Deterministic telemetry for the fly screen's tests and snapshots: a pack simulated by
`battery.pack.Pack` (the real plant model) drawn at a fixed power, events stamped on a
fixed clock, fed through the app's own flight driver (`FlightDriver.feed`, the step its
link task takes for every event). No wall clock, no network."""

from __future__ import annotations

from collections.abc import Iterator, Sequence

from battery.pack import Pack, PackSpec
from gcs.link import events as ev
from gcs.live.driver import FlightDriver
from planner.profile import load_profile
from tests.decision.sim import start_flight

T0_WALL_S = 1_750_000_000.0


def flight_events(path_latlon: Sequence[tuple[float, float]], duration_s: float = 120.0,
                  power_w: float = 190.0, rate_hz: float = 5.0, initial_soc: float = 0.9,
                  weak_cell: int | None = None, items: int = 8) -> Iterator[ev.TelemetryEvent]:
    """A mission of `items` items flown along `path_latlon` (linear in time) with battery
    telemetry; at the end it flies to the last item."""
    profile = load_profile()
    spec = PackSpec.from_profile_section(profile.pack)
    pack = Pack(spec, seed=0, initial_soc=initial_soc)
    if weak_cell is not None:
        pack.weaken_cell(weak_cell, capacity_factor=0.8, resistance_factor=1.5)
    kw = {"wall_s": T0_WALL_S, "vehicle_s": 0.0}
    yield ev.LinkHealth(**kw, connected=True, heartbeat_age_s=0.4, last_frame_age_s=0.02,
                        received_packets=12_000, lost_packets=12)
    yield ev.FlightMode(**kw, mode="AUTO.MISSION", custom_mode=0x04040000)
    yield ev.Armed(**kw, armed=True)
    yield ev.LandedState(**kw, state="in_air")
    yield ev.Gps(**kw, fix_type=3, satellites=14, hdop=0.7)
    steps = int(duration_s * rate_hz)
    dt = 1.0 / rate_hz
    consumed = 0.0
    for k in range(steps + 1):
        t = k * dt
        kw = {"wall_s": T0_WALL_S + t, "vehicle_s": t}
        f = t / duration_s
        seg = min(len(path_latlon) - 2, int(f * (len(path_latlon) - 1)))
        local = f * (len(path_latlon) - 1) - seg
        (lat0, lon0), (lat1, lon1) = path_latlon[seg], path_latlon[seg + 1]
        yield ev.Position(**kw, lat_deg=lat0 + (lat1 - lat0) * local,
                          lon_deg=lon0 + (lon1 - lon0) * local, alt_amsl_m=30.0, alt_rel_m=30.0,
                          vel_east_mps=3.0, vel_north_mps=1.0, vel_up_mps=0.0, heading_deg=70.0)
        yield ev.Speed(**kw, groundspeed_mps=4.2, airspeed_mps=4.2, climb_mps=0.0,
                       throttle_pct=48.0)
        if k:
            state = pack.step_power(power_w, dt)
            consumed += state.current_a * dt / 3600.0
            yield ev.Battery(**kw, battery_id=0, pack_voltage_v=float(state.pack_voltage_v),
                             cell_voltages_v=tuple(float(v) for v in state.cell_voltages_v),
                             current_a=float(state.current_a), consumed_ah=consumed,
                             consumed_j=float(state.energy_drawn_j),
                             remaining_pct=round(100 * float(min(state.cell_soc))),
                             temperature_c=None, source="BATTERY_STATUS")
        done = int(f * (items - 2))
        yield ev.MissionProgress(**kw, current=1 + done, total=items, reached=done)


def fixed_flight(path_latlon: Sequence[tuple[float, float]], mission: object = None,
                 decision: object = None, **options: object) -> FlightDriver:
    """The app's `FlightDriver` after the events of `flight_events` (no link attached),
    with `mission` as the uploaded one; with `decision` (a `gcs.decision.live.FlightDecision`
    of that mission) judged on the first battery sample, as before arming, and its point
    of no return updated as the driver's flight loop does (`update_decision`)."""
    flight = FlightDriver(profile=load_profile(), record=False)
    flight.mission = mission
    flight.decision = decision
    flight.state.url = "udpin://127.0.0.1:14540"
    if mission is not None:
        options.setdefault("items", len(mission.items))
    if decision is not None:  # before arming: the pack at rest, as the filter first reads it
        spec = PackSpec.from_profile_section(flight.profile.pack)
        decision.pre_arm(start_flight(spec, float(options.get("initial_soc", 0.9)), 0, None)[1])
    for event in flight_events(path_latlon, **options):
        flight.feed(event)
        if decision is not None:
            flight.update_decision()
    return flight
