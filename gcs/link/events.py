"""Typed telemetry events: what a `VehicleLink` yields, whatever the vehicle or the log.

Every event carries `wall_s` (ground arrival time, Unix seconds, rounded to the microsecond
the recorder writes) and `vehicle_s` (the vehicle's boot clock in seconds, from
`gcs.vehicle_clock.VehicleClock`; None until the first timestamped message). Filters run
on `vehicle_s`, because the built-in vehicle may fly faster than real time.

Units are SI; battery current is positive while discharging; `None` means "the vehicle
did not say" (MAVLink's -1 / 65535 / NaN sentinels never reach consumers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True, kw_only=True)
class TelemetryEvent:
    wall_s: float
    vehicle_s: float | None


@dataclass(frozen=True, slots=True, kw_only=True)
class Position(TelemetryEvent):
    """GLOBAL_POSITION_INT: where the vehicle is and how it moves (NED velocity turned ENU)."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    alt_rel_m: float
    vel_east_mps: float
    vel_north_mps: float
    vel_up_mps: float
    heading_deg: float | None


@dataclass(frozen=True, slots=True, kw_only=True)
class Home(TelemetryEvent):
    """HOME_POSITION."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float


@dataclass(frozen=True, slots=True, kw_only=True)
class Attitude(TelemetryEvent):
    roll_rad: float
    pitch_rad: float
    yaw_rad: float


@dataclass(frozen=True, slots=True, kw_only=True)
class Speed(TelemetryEvent):
    """VFR_HUD."""

    groundspeed_mps: float
    airspeed_mps: float
    climb_mps: float
    throttle_pct: float | None


@dataclass(frozen=True, slots=True, kw_only=True)
class FlightMode(TelemetryEvent):
    """Emitted when the mode changes. `mode` uses PX4's names (`AUTO.MISSION`, `AUTO.RTL`, ...)."""

    mode: str
    custom_mode: int


@dataclass(frozen=True, slots=True, kw_only=True)
class Armed(TelemetryEvent):
    """Emitted when the armed state changes."""

    armed: bool


@dataclass(frozen=True, slots=True, kw_only=True)
class LandedState(TelemetryEvent):
    """EXTENDED_SYS_STATE, on change: `on_ground`, `takeoff`, `in_air`, `landing`, `undefined`."""

    state: str


@dataclass(frozen=True, slots=True, kw_only=True)
class MissionProgress(TelemetryEvent):
    """MISSION_CURRENT / MISSION_ITEM_REACHED: `current` is the item being flown to
    (0-based, as on the vehicle; == total when finished), `reached` the last item reached.
    `state` is MISSION_CURRENT's MISSION_STATE (None: the vehicle does not say): PX4 reports
    a stored mission that failed its feasibility check as NO_MISSION (1), with its total."""

    current: int
    total: int | None
    reached: int | None
    state: int | None = None


@dataclass(frozen=True, slots=True, kw_only=True)
class Gps(TelemetryEvent):
    """GPS_RAW_INT."""

    fix_type: int
    satellites: int | None
    hdop: float | None


@dataclass(frozen=True, slots=True, kw_only=True)
class StatusText(TelemetryEvent):
    """STATUSTEXT: `severity` is MAV_SEVERITY (0 emergency .. 7 debug)."""

    severity: int
    text: str


@dataclass(frozen=True, slots=True, kw_only=True)
class Prearm(TelemetryEvent):
    """SYS_STATUS's pre-arm check bit (MAV_SYS_STATUS_PREARM_CHECK in the health mask):
    whether the vehicle's own arming checks pass now. Emitted when it changes, and only by a
    vehicle that reports the bit (PX4 sets it in the health mask alone; others declare it in
    the present mask)."""

    ready: bool


@dataclass(frozen=True, slots=True, kw_only=True)
class Battery(TelemetryEvent):
    """BATTERY_STATUS (or SYS_STATUS when the vehicle sends no BATTERY_STATUS).

    `cell_voltages_v` is None when the vehicle gives no per-cell voltages; PX4 SITL puts the
    whole pack voltage in slot 0, which is recognised and reported as `pack_voltage_v` only
    (`note` says so). `current_a` is None when not measured (MAVLink -1).
    """

    battery_id: int
    pack_voltage_v: float | None
    cell_voltages_v: tuple[float, ...] | None
    current_a: float | None
    consumed_ah: float | None
    consumed_j: float | None
    remaining_pct: float | None
    temperature_c: float | None
    source: str
    note: str = ""


@dataclass(frozen=True, slots=True, kw_only=True)
class WindEstimate(TelemetryEvent):
    """WIND_COV: the vehicle's own estimate of the wind (PX4: EKF2's wind states, which are
    active only with an airspeed sensor, sideslip fusion or drag fusion, EKF2_DRAG_CTRL), as
    the velocity of the air (where it blows TO), NED turned ENU.

    `variance_horiz_m2s2` is what PX4 puts in `var_horiz`: the sum of its north and east
    variances (m^2/s^2), not the RMS the MAVLink text describes; `alt_amsl_m` where it was
    estimated (None: the vehicle did not say). PX4 fills neither accuracy field (0).
    """

    air_east_mps: float
    air_north_mps: float
    air_up_mps: float
    variance_horiz_m2s2: float | None
    alt_amsl_m: float | None

    @property
    def speed_mps(self) -> float:
        return math.hypot(self.air_east_mps, self.air_north_mps)

    @property
    def from_deg(self) -> float:
        """The direction the wind blows FROM, degrees clockwise from north (meteorological)."""
        return math.degrees(math.atan2(-self.air_east_mps, -self.air_north_mps)) % 360.0

    @property
    def sigma_mps(self) -> float | None:
        """One standard deviation of the horizontal estimate (per axis), None if not sent."""
        v = self.variance_horiz_m2s2
        return None if v is None else math.sqrt(max(v, 0.0) / 2.0)


@dataclass(frozen=True, slots=True, kw_only=True)
class LinkHealth(TelemetryEvent):
    """Emitted about twice a second by the link itself, and at once when `connected` flips.

    `heartbeat_age_s` and `last_frame_age_s` are wall seconds since the vehicle's last
    HEARTBEAT / last frame of any kind; `lost_packets` counts gaps in the vehicle's MAVLink
    sequence numbers (per sending system and component) since connecting;
    `decode_errors` counts vehicle frames the decoder could not use (still recorded).
    """

    connected: bool
    heartbeat_age_s: float | None
    last_frame_age_s: float | None
    received_packets: int
    lost_packets: int
    decode_errors: int = 0

    @property
    def loss_pct(self) -> float:
        total = self.received_packets + self.lost_packets
        return 100.0 * self.lost_packets / total if total else 0.0


EVENT_TYPES: tuple[type[TelemetryEvent], ...] = (
    Position,
    Home,
    Attitude,
    Speed,
    FlightMode,
    Armed,
    LandedState,
    MissionProgress,
    Gps,
    StatusText,
    Prearm,
    Battery,
    WindEstimate,
    LinkHealth,
)
