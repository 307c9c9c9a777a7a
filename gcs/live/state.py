"""The one telemetry state model: events folded into "what the vehicle is doing now".

Plain Python (no Textual, no asyncio). The flight driver (`gcs.live.driver`) folds every
event of the link into one `FlightState`; `eepp fly`'s status line, the app's Fly screen and
the experiment all read that same object, so "the mission is finished", "landed", "link
lost" and "energy used" mean one thing everywhere.

`fold(event)` is cheap (it runs at the telemetry rate, 50 Hz and more); readers redraw
only when `revision` moved.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from gcs.link import events as ev

if TYPE_CHECKING:
    from gcs.live.estimator import LiveEstimate

HISTORY_POINTS = 600  # per plotted series; older samples are dropped
TRAIL_POINTS = 2000
TRAIL_MIN_STEP_DEG = 2e-6  # about 0.2 m: don't store a trail point for every 50 Hz sample
ENERGY_MAX_STEP_S = 5.0  # across a longer gap between battery samples the integral would be a guess
ENERGY_NOT_MEASURED = "not measured: the vehicle reports no battery current"
# Steady flight for the wind from the power residual (gcs.decision.wind_residual): what the
# power model prices is level flight at a constant ground velocity.
STEADY_CLIMB_MPS = 0.5
STEADY_ACCEL_MPS2 = 0.3  # horizontal, turns included, over the baseline: below PX4's ramps (MPC_ACC_HOR)
STEADY_BASELINE_S = 1.0  # the velocity change is judged over at least this long (one reading is noisy)
STEADY_VELOCITY_AGE_S = 0.5  # the velocity paired with a battery reading is at most this old
STEADY_MIN_STEP_S = 0.19  # about 5 rows a second whatever the battery rate (5 Hz kept whole)
POWER_WINDOW_ROWS = 1500  # 5 minutes at 5 Hz: more than the fit's window


def mode_is(mode: str, name: str) -> bool:
    """Whether PX4 mode `mode` is `name`, whichever naming the source used: the link's
    "AUTO.LOITER" and pymavlink's "LOITER" are the same mode; "MISSION" never matches
    "AUTO.MISSION_X" as a fragment would."""
    return mode.upper().rsplit(".", 1)[-1] == name.upper()


@dataclass
class History:
    """Bounded (t, value) samples of one plotted quantity."""

    t_s: deque[float] = field(default_factory=lambda: deque(maxlen=HISTORY_POINTS))
    values: deque[float] = field(default_factory=lambda: deque(maxlen=HISTORY_POINTS))

    def add(self, t_s: float, value: float | None) -> None:
        if value is None or not math.isfinite(value):
            return
        self.t_s.append(t_s)
        self.values.append(value)

    def __len__(self) -> int:
        return len(self.t_s)


@dataclass
class PowerWindow:
    """Steady-flight rows for the wind from the power residual: (vehicle s, ground velocity
    east, north, up, V x I) at the battery readings taken in the air while the velocity was
    steady (`gcs.decision.wind_residual.PowerSamples.from_rows` reads them)."""

    rows: deque[tuple[float, float, float, float, float]] = field(
        default_factory=lambda: deque(maxlen=POWER_WINDOW_ROWS))
    _velocity: tuple[float, float, float, float] | None = None  # latest (t, east, north, up)
    # the velocities at the last readings, to judge steadiness over STEADY_BASELINE_S
    _recent: deque[tuple[float, float, float, float]] = field(default_factory=lambda: deque(maxlen=200))

    def velocity(self, t_s: float, east: float, north: float, up: float) -> None:
        self._velocity = (t_s, east, north, up)

    def power(self, t_s: float, power_w: float, in_air: bool) -> None:
        v, recent = self._velocity, self._recent
        if not in_air or v is None or not 0.0 <= t_s - v[0] <= STEADY_VELOCITY_AGE_S:
            recent.clear()
            return
        if recent and recent[-1][0] >= v[0]:
            return  # no new velocity since the last reading: nothing to tell steadiness by
        recent.append(v)
        while len(recent) > 1 and v[0] - recent[1][0] >= STEADY_BASELINE_S:
            recent.popleft()  # keep the newest velocity at least STEADY_BASELINE_S old as the reference
        ref = recent[0]
        dt = v[0] - ref[0]
        if not STEADY_BASELINE_S <= dt <= 2.0 * STEADY_BASELINE_S or abs(v[3]) > STEADY_CLIMB_MPS:
            return
        if (math.hypot(v[1] - ref[1], v[2] - ref[2]) / dt <= STEADY_ACCEL_MPS2
                and (not self.rows or t_s - self.rows[-1][0] >= STEADY_MIN_STEP_S)):
            self.rows.append((t_s, v[1], v[2], v[3], power_w))

    def __len__(self) -> int:
        return len(self.rows)


@dataclass
class FlightState:
    url: str = ""
    link_state: str = "not connected"  # not connected | connecting | connected | lost | closed
    phase: str = "idle"  # the driver's phase (gcs.live.driver.Phase)
    heartbeat_age_s: float | None = None
    loss_pct: float = 0.0
    health: ev.LinkHealth | None = None
    mode: str = "-"
    armed: bool = False
    landed: str = "-"
    gps_fix: int | None = None
    satellites: int | None = None
    hdop: float | None = None
    position: ev.Position | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    alt_rel_m: float | None = None
    groundspeed_mps: float | None = None
    home: ev.Home | None = None
    mission_current: int | None = None
    mission_total: int | None = None
    mission_reached: int | None = None
    mission_state: int | None = None  # MISSION_CURRENT's MISSION_STATE (None: not reported)
    battery: ev.Battery | None = None
    wind: ev.WindEstimate | None = None  # the vehicle's own last estimate (WIND_COV), if it sends one
    estimate: LiveEstimate | None = None
    vehicle_s: float | None = None
    armed_at_s: float | None = None
    disarmed_at_s: float | None = None
    landed_since_s: float | None = None
    flew: bool = False  # the vehicle has left the ground since it was armed
    energy_used_j: float = 0.0
    current_measured: bool = False  # a battery sample with a current has arrived
    status_texts: deque[tuple[int, str]] = field(default_factory=lambda: deque(maxlen=6))
    status_total: int = 0  # status texts ever received (the deque keeps the last few)
    failsafe: str | None = None  # the vehicle's last critical text while armed
    armable: bool | None = None  # the vehicle's pre-arm checks pass (None: it does not say)
    preflight_problem: str | None = None  # its last error text on the ground, until armable
    trail: deque[tuple[float, float]] = field(default_factory=lambda: deque(maxlen=TRAIL_POINTS))
    voltage: History = field(default_factory=History)
    current: History = field(default_factory=History)
    soc: History = field(default_factory=History)
    soc_band: History = field(default_factory=History)  # 3 sigma, same times as soc
    sop_w: History = field(default_factory=History)
    power_w: History = field(default_factory=History)
    power_window: PowerWindow = field(default_factory=PowerWindow)  # for the wind from the power residual
    upload_fraction: float | None = None  # 0..1 while a mission upload runs
    parameters: dict[str, float] = field(default_factory=dict)  # read before the flight
    revision: int = 0
    _t0: float | None = None
    _last_power: tuple[float, float] | None = None  # (vehicle s, W) of the last battery sample

    # -- folding -----------------------------------------------------------------------------

    def fold(self, event: ev.TelemetryEvent) -> None:
        self.revision += 1
        if event.vehicle_s is not None:
            self.vehicle_s = event.vehicle_s
        handler = _HANDLERS.get(type(event))
        if handler is not None:
            handler(self, event)

    def fold_estimate(self, live: LiveEstimate) -> None:
        """Take a `gcs.live.LiveEstimate` for the battery event just folded."""
        self.revision += 1
        self.estimate = live
        t = self._plot_time(live.measurement.t_s)
        est = live.estimate
        self.soc.add(t, 100.0 * float(est.soc))
        self.soc_band.add(t, 300.0 * float(est.soc_sigma))
        self.sop_w.add(t, _finite(est.sop_power_w))

    def touch(self) -> None:
        """Something outside the event stream changed (phase, upload progress)."""
        self.revision += 1

    def _plot_time(self, t_s: float | None) -> float:
        t = t_s if t_s is not None else 0.0
        if self._t0 is None:
            self._t0 = t
        return t - self._t0

    # -- what it means -----------------------------------------------------------------------

    @property
    def link_lost(self) -> bool:
        """The link's own verdict (gcs.link.hub.LinkWatch), the only definition of "lost"."""
        return self.link_state == "lost"

    @property
    def on_ground(self) -> bool:
        return self.landed == "on_ground"

    @property
    def mission_finished(self) -> bool:
        """The last item has been reached. PX4 keeps MISSION_CURRENT on the last item when
        the mission is over and sends MISSION_ITEM_REACHED for it; a vehicle may also
        report current == count (as MAVSDK's progress does): either means finished."""
        total = self.mission_total
        if not total:
            return False
        if self.mission_current is not None and self.mission_current >= total:
            return True
        return self.mission_reached is not None and self.mission_reached >= total - 1

    @property
    def completed(self) -> bool:
        """The mission flown to its end, the vehicle back on the ground and disarmed."""
        return self.mission_finished and self.on_ground and not self.armed

    @property
    def energy_used_wh(self) -> float | None:
        """Energy drawn since connecting, from the vehicle's voltage x current; None when
        the vehicle measures no current (PX4 SITL sends -1 A): not measured is not zero."""
        return self.energy_used_j / 3600.0 if self.current_measured else None

    @property
    def flight_time_s(self) -> float | None:
        if self.armed_at_s is None:
            return None
        end = self.disarmed_at_s if self.disarmed_at_s is not None else self.vehicle_s
        return (end if end is not None else self.armed_at_s) - self.armed_at_s


def _finite(value: float) -> float | None:
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) else None


def _position(state: FlightState, e: ev.Position) -> None:
    state.position = e
    state.lat_deg, state.lon_deg, state.alt_rel_m = e.lat_deg, e.lon_deg, e.alt_rel_m
    if not state.trail or (
        abs(state.trail[-1][0] - e.lat_deg) + abs(state.trail[-1][1] - e.lon_deg)
        > TRAIL_MIN_STEP_DEG
    ):
        state.trail.append((e.lat_deg, e.lon_deg))
    if e.vehicle_s is not None:
        state.power_window.velocity(e.vehicle_s, e.vel_east_mps, e.vel_north_mps, e.vel_up_mps)


def _speed(state: FlightState, e: ev.Speed) -> None:
    state.groundspeed_mps = e.groundspeed_mps


def _mode(state: FlightState, e: ev.FlightMode) -> None:
    state.mode = e.mode


def _armed(state: FlightState, e: ev.Armed) -> None:
    state.armed = e.armed
    if e.armed:
        state.preflight_problem = None
        if state.armed_at_s is None or state.disarmed_at_s is not None:
            state.armed_at_s, state.disarmed_at_s = e.vehicle_s, None
            state.flew = state.landed in ("takeoff", "in_air", "landing")
    elif state.armed_at_s is not None:
        state.disarmed_at_s = e.vehicle_s


def _landed(state: FlightState, e: ev.LandedState) -> None:
    state.landed = e.state
    state.landed_since_s = e.vehicle_s if e.state == "on_ground" else None
    if e.state in ("takeoff", "in_air", "landing"):
        state.flew = True


def _progress(state: FlightState, e: ev.MissionProgress) -> None:
    state.mission_current, state.mission_reached = e.current, e.reached
    if e.state is not None:
        state.mission_state = e.state
    if e.total is not None:
        state.mission_total = e.total


def _gps(state: FlightState, e: ev.Gps) -> None:
    state.gps_fix, state.satellites, state.hdop = e.fix_type, e.satellites, e.hdop


def _home(state: FlightState, e: ev.Home) -> None:
    state.home = e


def _status(state: FlightState, e: ev.StatusText) -> None:
    state.status_texts.append((e.severity, e.text))
    state.status_total += 1
    serious = e.severity <= 2 or "failsafe" in e.text.lower()
    if state.armed and serious:
        state.failsafe = e.text
    elif not state.armed and e.severity <= 3 and state.armable is not True:
        # On the ground these are pre-arm check results ("Preflight Fail: heading estimate
        # not stable" while PX4's EKF settles): a reason not to arm yet, not a failsafe.
        state.preflight_problem = e.text


def _prearm(state: FlightState, e: ev.Prearm) -> None:
    state.armable = e.ready
    if e.ready:
        state.preflight_problem = None


def _battery(state: FlightState, e: ev.Battery) -> None:
    state.battery = e
    t = state._plot_time(e.vehicle_s)
    voltage = e.pack_voltage_v
    if voltage is None and e.cell_voltages_v:
        voltage = float(sum(e.cell_voltages_v))
    state.voltage.add(t, voltage)
    state.current.add(t, e.current_a)
    if voltage is None or e.current_a is None:
        return
    power = voltage * e.current_a
    state.power_w.add(t, power)
    state.current_measured = True
    last, state._last_power = state._last_power, None
    if e.vehicle_s is None:
        return
    state._last_power = (e.vehicle_s, power)
    state.power_window.power(e.vehicle_s, power, state.landed == "in_air")
    if last is not None and 0.0 < e.vehicle_s - last[0] < ENERGY_MAX_STEP_S:
        state.energy_used_j += 0.5 * (power + last[1]) * (e.vehicle_s - last[0])


def _wind(state: FlightState, e: ev.WindEstimate) -> None:
    state.wind = e


def _health(state: FlightState, e: ev.LinkHealth) -> None:
    state.health = e
    state.heartbeat_age_s = e.heartbeat_age_s
    state.loss_pct = e.loss_pct
    state.link_state = "connected" if e.connected else "lost"


# each handler takes the event type it is filed under (no annotation can say so)
_HANDLERS: dict[type[ev.TelemetryEvent], Callable[[FlightState, Any], None]] = {
    ev.Position: _position,
    ev.Speed: _speed,
    ev.FlightMode: _mode,
    ev.Armed: _armed,
    ev.LandedState: _landed,
    ev.MissionProgress: _progress,
    ev.Gps: _gps,
    ev.Home: _home,
    ev.StatusText: _status,
    ev.Prearm: _prearm,
    ev.Battery: _battery,
    ev.WindEstimate: _wind,
    ev.LinkHealth: _health,
}


def status_line(s: FlightState) -> str:
    """One compact line: phase, mode, progress, pack V, current, lowest cell SOC +- 3 sigma,
    SOP, time left (the CLI's live line)."""
    parts = [s.mode]
    if s.upload_fraction is not None and s.upload_fraction < 1.0:
        parts.append(f"uploading {100 * s.upload_fraction:.0f}%")
    if s.mission_total:
        parts.append(f"wp {min(s.mission_current or 0, s.mission_total)}/{s.mission_total}")
    b = s.battery
    if b is not None:
        parts.append("-- V" if b.pack_voltage_v is None else f"{b.pack_voltage_v:.2f} V")
        parts.append("I n/a" if b.current_a is None else f"{b.current_a:.1f} A")
    e = s.estimate
    if e is not None:
        est = e.estimate
        cell_txt = f" c{est.weakest_cell}" if est.weakest_cell is not None else ""
        parts.append(f"SOC {100 * e.soc:.1f}±{100 * e.soc_3sigma:.1f}%{cell_txt}")
        if math.isfinite(est.sop_power_w):
            parts.append(f"SOP {est.sop_power_w:.0f} W")
        if e.flight_time_left_s is not None:
            parts.append(f"left {_mmss(e.flight_time_left_s)}")
        if e.remaining is not None and e.remaining.reserve_pct is not None:
            verdict = "ok" if e.remaining.will_make_it else "SHORT"
            parts.append(f"mission {_mmss(e.remaining.time_needed_s)} reserve "
                         f"{e.remaining.reserve_pct:.0f}% {verdict}")  # fmt: skip
    if s.link_lost and s.health is not None:
        parts.append(f"LINK LOST {s.health.last_frame_age_s or 0:.1f} s")
    return "  ".join(parts)


def _mmss(seconds: float) -> str:
    seconds = max(0.0, seconds)
    return f"{int(seconds // 60)}:{int(seconds % 60):02d}"
