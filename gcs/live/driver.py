"""The one flight driver: connect, upload and verify, pre-flight checks, arm, start, follow,
and bring the vehicle down, with live estimation and the recording.

`eepp fly`, the app's Fly screen and the experiment all fly through `FlightDriver`:

    driver = FlightDriver(profile=profile, record_dir=folder, on_message=print)
    await driver.connect(url)
    await driver.upload(mission, prediction)
    summary = await driver.fly()          # arm, start, follow, land, disarm
    await driver.close(summary)

One task folds every event of the link into `driver.state` (a `gcs.live.state.FlightState`)
and feeds the live estimator and the recorder, so every caller sees the same picture.
Commands are retried when the vehicle does not answer, and a command whose
acknowledgement was lost but whose effect shows in the telemetry counts as done. The
operator's interrupt (Ctrl-C in `eepp fly`) asks the vehicle to hold, then to return to
launch (or to land, if it refuses); a second interrupt leaves it returning. The app's quit
calls `leave()` (after the operator confirms): return to launch in the air, disarm on the
ground. The driver never leaves a vehicle flying without an instruction.

Phases (`driver.state.phase`): connecting, connected, uploading, preflight, arming,
starting, following, holding, returning, landing, landed, done (and closed).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import AsyncGenerator, Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcs.errors import UserError
from gcs.link import CommandRefused, LinkError, VehicleLink
from gcs.link import events as ev
from gcs.live.state import ENERGY_NOT_MEASURED, FlightState, mode_is
from planner.errors import PlanError
from planner.mission import NAV_WAYPOINT

if TYPE_CHECKING:
    from planner.mission import Mission

log = logging.getLogger(__name__)

READY_TIMEOUT_S = 20.0  # a vehicle that has just booted needs a GPS fix and a home first
DISARM_AFTER_LANDING_S = 3.0  # vehicle seconds on the ground, armed, before we disarm
UNACKNOWLEDGED_WAIT_S = 3.0  # how long a command's effect may take to show
CLOCK_WAIT_S = 2.0  # for the first timestamped telemetry after connecting (a vehicle sends it at once)
COMMAND_ATTEMPTS = 3
HOLD_SETTLE_S = 0.5
# before the way home is planned: Hold brakes a multirotor from cruise in a few seconds
# (PX4's MPC_ACC_HOR); slower than STOPPED_MPS counts as stopped
HOLD_STOP_S = 8.0
STOPPED_MPS = 0.5
# the way home not flown as planned: the vehicle's RTL climbs to its RTL_RETURN_ALT (PX4's
# default 60 m) where the point of no return priced the mission's cruise altitude
RTL_INSTEAD = "RTL instead (it climbs to RTL_RETURN_ALT first: not priced)"
# which return the vehicle flies (`FlightDriver.returning_by`, shown by the Fly screen)
PRICED_WAY_HOME = "the priced way home"
VEHICLE_RTL = "the vehicle's RTL (not priced)"
# PX4 judges a new mission (its feasibility check: geofence, first waypoint, takeoff and
# landing items) a moment after the upload's ACK: it says why it refuses (STATUSTEXT) and
# reports MISSION_CURRENT's state NO_MISSION for a refused mission, NOT_STARTED for a good
# one. Seen on PX4 SITL (SIH, 2x): a refusal's text came with the ACK, NOT_STARTED within
# 1.5 s of wall time (3 vehicle s) after a transient NO_MISSION. Vehicle seconds:
MISSION_VERDICT_SETTLE_S = 4.0  # a good state must hold this long after the ACK
MISSION_VERDICT_TIMEOUT_S = 12.0  # no verdict by then: the vehicle did not take the mission
# PX4 acknowledges a refused start ACCEPTED, then TEMPORARILY_REJECTED (MAVSDK reports the
# first): Mission mode in the HEARTBEAT within this many vehicle seconds is the real answer
START_CONFIRM_S = 4.0
START_GRACE_S = 1.0  # after a warning, this long for Mission mode all the same
START_GRACE_WALL_S = 1.5  # and this much wall time (a HEARTBEAT or so)
WALL_PER_VEHICLE_S = 3.0  # a bound in vehicle seconds waits at most this times it of wall time
MIN_WALL_S = 5.0  # and at least this much wall time (several HEARTBEATs, on a loaded machine too)
MISSION_STATE_NO_MISSION = 1  # MAVLink MISSION_STATE
# How PX4's mission feasibility check (navigator's FeasibilityChecker, Geofence) begins the
# texts it refuses a mission with
MISSION_REFUSALS = ("Mission rejected", "Geofence violation", "First waypoint too far",
                    "Distance between waypoint")

# What each command visibly does, to tell a lost acknowledgement from a refusal.
COMMAND_EFFECTS: dict[str, Callable[[FlightState], bool]] = {
    "arm": lambda s: s.armed,
    "disarm": lambda s: not s.armed,
    "takeoff": lambda s: mode_is(s.mode, "TAKEOFF"),
    "start": lambda s: mode_is(s.mode, "MISSION"),
    "resume": lambda s: mode_is(s.mode, "MISSION"),
    "hold": lambda s: mode_is(s.mode, "LOITER"),
    "rtl": lambda s: mode_is(s.mode, "RTL"),
    "land": lambda s: mode_is(s.mode, "LAND"),
}
COMMAND_NAMES = {"arm": "arm", "disarm": "disarm", "takeoff": "take off", "start": "start",
                 "resume": "resume", "hold": "hold", "rtl": "return to launch", "land": "land"}

# While the driver is in one of these, a flight is under way (the app refuses a 2nd start).
FLYING_PHASES = frozenset({"preflight", "arming", "starting", "following", "holding",
                           "returning", "landing"})

LinkFactory = Callable[[], VehicleLink]
# (mission, profile, vehicle parameters) -> (profile to predict with, what to show and record)
Preflight = Callable[[Any, Any, dict[str, float]], tuple[Any, dict[str, Any]]]


def _default_preflight() -> tuple[tuple[str, ...], Preflight | None]:
    """PX4's flight parameters and the planner's model of them (planner.px4)."""
    try:
        from gcs.planning import preflight_prediction, vehicle_parameter_names

        return vehicle_parameter_names(), preflight_prediction
    except ImportError:  # a planner without the PX4 flight model: nothing to re-predict with
        return (), None


class Unacknowledged(UserError):
    """A command the vehicle did not acknowledge but visibly carried out (a warning)."""


class NoGo(UserError):
    """The pre-arm go / no-go refused the flight (`reason`: the decision's line, or why the
    pack could not be judged); `override_no_go` flies it anyway."""

    def __init__(self, reason: str, hint: str) -> None:
        super().__init__(f"refusing to arm: {reason} ({hint})")
        self.reason = reason


class MissionRejected(UserError):
    """The vehicle stored the mission but refused it (its feasibility check), or a leg of it
    crosses the geofence sent with it (`override_fence` uploads it anyway)."""


class FenceCrossing(MissionRejected):
    """The ground check refused the mission before anything went up: a leg crosses the
    geofence (`line`: which, for the operator); `override_fence` uploads it anyway."""

    def __init__(self, message: str, line: str) -> None:
        super().__init__(message)
        self.line = line


class StartRefused(CommandRefused):
    """The vehicle did not enter Mission mode on "start" (`status_text`: its own reason)."""

    def __init__(self, result: str, reason: str) -> None:
        super().__init__("start mission", result, reason)
        self.args = (f"refused to start the mission: {reason}",)


def _default_link() -> VehicleLink:
    from gcs.link.mavsdk_link import MavsdkLink

    return MavsdkLink()


PRE_ARM_BATTERY_WAIT_S = 10.0  # go / no-go: how long to wait for the filter to settle


class FlightDriver:
    def __init__(
        self,
        link_factory: LinkFactory = _default_link,
        *,
        profile: Any = None,
        spec: Any = None,
        record: bool = True,
        record_dir: Path | None = None,
        record_name: str | None = None,
        app_version: str | None = None,
        connect_timeout_s: float = 10.0,
        on_message: Callable[[str], Any] | None = None,
        on_status: Callable[[FlightState], Any] | None = None,
        on_event: Callable[[ev.TelemetryEvent], Any] | None = None,
        vehicle_alive: Callable[[], None] | None = None,
        parameter_names: tuple[str, ...] | None = None,
        preflight: Preflight | None = None,
        max_flight_s: float = 3600.0,
        give_up_after_loss_s: float = 120.0,
        logbook: str | Path | None = None,
        pack: str | None = None,
    ) -> None:
        self._factory = link_factory
        self.profile = profile
        self.spec = spec
        self._record = record
        self._record_dir = record_dir
        self._record_name = record_name
        self._app_version = app_version
        self.connect_timeout_s = connect_timeout_s
        self.on_message = on_message
        self.on_status = on_status
        self.on_event = on_event
        self.vehicle_alive = vehicle_alive  # raises if a vehicle we started has died
        if parameter_names is None:  # PX4's flight parameters and the planner's use of them
            parameter_names, default = _default_preflight()
            preflight = preflight or default
        self.parameter_names = parameter_names
        self.preflight_check = preflight
        self.max_flight_s = max_flight_s
        self.give_up_after_loss_s = give_up_after_loss_s
        self.logbook = logbook  # None: the per-user logbook (gcs.logbook.default_path)
        self.pack = pack  # the physical pack's name (docs/logbook.md); None: remembered or none
        self.state = FlightState()
        self.link: VehicleLink | None = None
        self.info: Any = None
        self.estimator: Any = None  # gcs.live.LiveEstimator
        self.recorder: Any = None  # gcs.recorder.Recorder
        self._recording_path: Path | None = None
        self.mission: Any = None
        self.prediction: dict[str, Any] | None = None
        self.preflight_report: dict[str, Any] | None = None
        # gcs.decision.live.FlightDecision, set by the caller: go / no-go before arming (NO-GO
        # refuses unless override_no_go), the point of no return once a second in flight
        # (auto_return: return home by the priced way home when it says so)
        self.decision: Any = None
        self.override_no_go = False
        self.override_hint = "--override-no-go to fly anyway"  # how the caller overrides
        # a mission leg across the geofence (planner.fence.leg_crossings) refuses the upload
        # unless overridden (the vehicle would fly it until the breach, then GF_ACTION)
        self.override_fence = False
        self.override_fence_hint = "--override-fence to upload it anyway"
        self._resend_when_ready = False  # the vehicle judged the mission before it was ready
        self.auto_return = False
        self.pnr: Any = None  # the last gcs.decision.pnr.PnrStatus
        self.pnr_usable_j: float | None = None  # usable energy (the estimate) at that update
        self._pnr_said: tuple[bool, int] | None = None
        self._returning_home: str | None = None  # why it was sent home (the outcome says it)
        self.returning_by: str | None = None  # PRICED_WAY_HOME or VEHICLE_RTL once commanded
        self._link_upload: tuple[float, int] | None = None  # the last mission upload: vehicle s, items
        self.upload_report: Any = None
        self.outcome = "not started"
        self.messages: list[str] = []  # everything said to the operator
        self.interrupts = 0
        self.interrupted = asyncio.Event()
        self._pump: asyncio.Task[None] | None = None
        self._changed = asyncio.Event()

    # -- state ---------------------------------------------------------------------------

    @property
    def recording_path(self) -> Path | None:
        """The .tlog of the last connection (kept after it is closed)."""
        return self._recording_path

    @property
    def connected(self) -> bool:
        return self.link is not None and self.state.link_state in ("connected", "lost")

    def _phase(self, phase: str) -> None:
        self.state.phase = phase
        self.state.touch()
        self._changed.set()

    def _say(self, text: str) -> None:
        self.messages.append(text)
        if self.on_message is not None:
            self.on_message(text)

    def interrupt(self) -> None:
        """The operator's Ctrl-C (safe to call from a signal handler on the loop)."""
        self.interrupts += 1
        self.interrupted.set()
        self._changed.set()

    # -- connect -------------------------------------------------------------------------

    async def connect(self, url: str, timeout_s: float | None = None) -> Any:
        """Connect to `url` (recording from the first frame); raises `UserError` (the
        link's own message) if it cannot, and then leaves no recording behind."""
        timeout_s = self.connect_timeout_s if timeout_s is None else timeout_s
        await self.close()
        self.state = FlightState(url=url, link_state="connecting", phase="connecting")
        link = self._factory()
        self._recording_path = None
        self._open_recorder(link, url)
        try:
            self.info = await link.connect(url, timeout_s=timeout_s)
        except BaseException as exc:
            self.state.link_state = "not connected"
            self.state.phase = "idle"
            with contextlib.suppress(Exception):
                await link.close()
            if self.recorder is not None:
                self.recorder.discard()
                self.recorder = self._recording_path = None
            if isinstance(exc, UserError) or not isinstance(exc, Exception):
                raise
            raise UserError(f"cannot connect to {url}: {exc}") from exc
        self.link = link
        self.state.link_state = "connected"
        self._phase("connected")
        if self.recorder is not None and self.info is not None:
            self.recorder.note("vehicle", {"system_id": self.info.system_id,
                                           "autopilot": self.info.autopilot,
                                           "type": self.info.vehicle_type})
        self.estimator = self._make_estimator()
        self._pump = asyncio.create_task(self._consume(link))
        return self.info

    def _profile(self) -> Any:
        if self.profile is None:
            from planner.profile import load_profile

            self.profile = load_profile()
        return self.profile

    def _make_estimator(self) -> Any:
        from battery.pack import PackSpec
        from gcs.live.estimator import LiveEstimator

        profile = self._profile()
        if self.spec is None:
            self.spec = PackSpec.from_profile_section(profile.pack)
        return LiveEstimator(self.spec, profile=profile, mission=self.mission)

    def _open_recorder(self, link: VehicleLink, url: str) -> None:
        add_listener = getattr(link, "add_frame_listener", None)
        if not self._record or add_listener is None:  # a replay has no raw frames to keep
            self.recorder = None
            return
        from gcs import __version__
        from gcs.logs.sidecar import profile_note
        from gcs.recorder import Recorder

        self.recorder = Recorder.open(self._record_dir, name=self._record_name)
        self._recording_path = Path(self.recorder.tlog_path)
        add_listener(self.recorder.write_frame)  # from the first frame, as a replay sees it
        self.recorder.note("url", url)
        if self._app_version:
            self.recorder.note("app_version", f"eepp {__version__} ({self._app_version})")
        self.recorder.note("profile", profile_note(self._profile()))

    def note(self, key: str, value: Any) -> None:
        """Put `value` into the recording's sidecar (nothing without a recording)."""
        if self.recorder is not None:
            self.recorder.note(key, value)

    async def _consume(self, link: VehicleLink) -> None:
        stream = link.events()
        try:
            async for event in stream:
                self.feed(event)
        finally:
            if isinstance(stream, AsyncGenerator):  # the hub's subscription: end it now
                with contextlib.suppress(Exception):
                    await stream.aclose()
            if self.link is link:
                self.state.link_state = "closed"

    def feed(self, event: ev.TelemetryEvent) -> None:
        """One event of the link into the state, the estimator, the recorder and the
        caller's hook, in that order (the one path every event takes, live or in a test)."""
        state = self.state
        if isinstance(event, ev.LinkHealth):
            self._link_change(state, event)
        elif isinstance(event, ev.StatusText) and event.severity <= 6:
            self._say(f"vehicle: {event.text}")
        state.fold(event)
        if self.estimator is None:
            self.estimator = self._make_estimator()
        live = self.estimator.feed(event)
        if live is not None:
            state.fold_estimate(live)
        if self.recorder is not None:
            self.recorder.on_event(event)
        if self.on_event is not None:
            self.on_event(event)  # after the estimator has seen it
        self._changed.set()

    def _link_change(self, state: FlightState, event: ev.LinkHealth) -> None:
        if state.health is None or state.health.connected == event.connected:
            return
        if event.connected:
            self._say("link back")
        else:
            self._say(f"link lost: no frame from the vehicle for {event.last_frame_age_s or 0:.1f} s")

    def _require_link(self) -> VehicleLink:
        if self.link is None:
            raise UserError("not connected to a vehicle: connect first (fly screen, URL field)")
        return self.link

    # -- upload and pre-flight -------------------------------------------------------------

    # The geofence uploaded (and verified) before each mission: `planner.fence.Fence.items()`
    # of the map it was planned on; None leaves the vehicle's fence as it is (`--no-fence`).
    fence: Any = None

    async def _upload_fence(self, link: VehicleLink) -> None:
        try:
            report = await link.upload_fence(self.fence)
        except CommandRefused as exc:
            raise UserError(f"the vehicle refused the geofence ({exc.result}"
                            f"{': ' + exc.status_text if exc.status_text else ''}): not flying "
                            "(--no-fence flies without it)") from None
        self.note("fence", {"items": report.items, "verified": report.verified})
        self._say(f"geofence uploaded and verified: {report.items} vertices")

    async def upload(self, mission: Any, prediction: dict[str, Any] | None = None,
                     profile: Any = None, progress: Callable[[float], Any] | None = None) -> Any:
        """Upload and verify `mission`; later estimates predict the rest of it with
        `profile` (the one it was planned with; None: keep the current one). The mission
        and its whole-mission prediction go into the recording as data."""
        from gcs.logs.sidecar import mission_note, profile_note

        link = self._require_link()
        state = self.state

        def moved(fraction: float) -> None:
            state.upload_fraction = fraction
            state.touch()
            if progress is not None:
                progress(fraction)
            if self.on_status is not None:
                self.on_status(state)

        self.note("mission", mission_note(mission))  # what was meant to fly, even if it fails
        if prediction is not None:
            self.prediction = prediction
            self.note("prediction", prediction)
        self._check_legs(mission)  # on the ground, before anything goes up
        resend, self._resend_when_ready = self._resend_when_ready, False
        self._phase("uploading")
        moved(0.0)
        try:
            # from before the fence: PX4 SITL checks its stored mission against a new fence
            # ~1 s after the fence's ACK, and an unchanged mission is not checked again
            texts_before = state.status_total
            if self.fence is not None:  # first: the vehicle checks the mission against it
                await self._upload_fence(link)
            if state.vehicle_s is None:  # just connected: the turn-around is timed on its clock
                await self._shows(lambda s: s.vehicle_s is not None, CLOCK_WAIT_S)
            sent_at = state.vehicle_s
            report = await link.upload(mission, moved)
            if (sent_at is not None and state.vehicle_s is not None and self._returning_home is None
                    and not report.mismatches):  # one upload's turn-around, not two
                self._link_upload = (state.vehicle_s - sent_at, int(report.items))  # the turn-around's
            state.upload_fraction = None
            refusal = await self._mission_verdict(texts_before)
        finally:
            state.upload_fraction = None
            self._phase("connected")
        self.upload_report = None
        self.mission = mission
        if refusal is not None:
            if resend or self._vehicle_ready():
                self.outcome = "the vehicle rejected the mission"
                self.note("mission_rejected", refusal)
                raise MissionRejected(f"the vehicle rejected the mission: {refusal}")
            # judged before it had a home or passing checks: sent again once it is ready
            self._resend_when_ready = True
            self._say(f"the vehicle judged the mission before it was ready ({refusal}): "
                      "it is sent again once the vehicle is ready")
        self.upload_report = report
        state.mission_total = report.items
        state.mission_current = state.mission_reached = None
        if profile is not None:
            self.profile = profile
            self.note("profile", profile_note(profile))
        if self.estimator is not None:
            self.estimator.profile = self._profile()
            self.estimator.set_mission(mission)
        if report.mismatches:
            self._say(f"the vehicle's first read-back differed ({report.mismatches[0]}): "
                      "uploaded again")
        self._say(f"mission uploaded and verified: {report.items} items")
        return report

    def _check_legs(self, mission: Any) -> None:
        """Refuse (MissionRejected) a mission with a leg across the geofence to be sent with
        it, unless `override_fence`: neither PX4 nor the built-in vehicle checks legs before
        take-off; they fly such a leg until the breach, then take GF_ACTION."""
        if not self.fence:
            return
        from planner.fence import leg_crossings, polygons_from_items

        s = self.state
        here = (s.lat_deg, s.lon_deg) if s.lat_deg is not None and s.lon_deg is not None else None
        crossings = leg_crossings(mission, polygons_from_items(self.fence), here)
        if not crossings:
            return
        line = crossings[0].line() + (f" (and {len(crossings) - 1} more)" if len(crossings) > 1 else "")
        self.note("fence_crossings", [c.line() for c in crossings])
        if not self.override_fence:
            self.outcome = "refused to upload: a mission leg crosses the geofence"
            raise FenceCrossing(f"refusing to upload: {line} ({self.override_fence_hint})", line)
        self._say(f"{line}; overridden: uploading it anyway")

    def _texts_since(self, count_before: int) -> list[tuple[int, str]]:
        """The vehicle's status texts that arrived since `status_total` was `count_before`
        (as many as the state keeps)."""
        s = self.state
        fresh = min(s.status_total - count_before, len(s.status_texts))
        return list(s.status_texts)[len(s.status_texts) - fresh:] if fresh > 0 else []

    async def _within(self, done: Callable[[], bool], vehicle_s: float,
                      min_wall_s: float = MIN_WALL_S) -> bool:
        """Whether `done()` comes true within `vehicle_s` seconds of the vehicle's clock
        from now (PX4 SITL runs its checks on it, at any speed), and at most
        WALL_PER_VEHICLE_S times that of wall time (a vehicle whose clock stalls, or that
        sends no time: then wall seconds count). Never before `min_wall_s` of wall time: a
        vehicle flying 50x real time still reports its mode in a HEARTBEAT about once a wall
        second (the built-in vehicle in the experiment was judged "stayed in AUTO.LOITER"
        80 ms after its start)."""
        loop = asyncio.get_running_loop()
        wall_start = loop.time()
        wall_end = wall_start + max(vehicle_s * WALL_PER_VEHICLE_S, min_wall_s)
        elapsed_s = self._timer()
        while not done():
            late = elapsed_s() >= vehicle_s and loop.time() - wall_start >= min_wall_s
            if late or loop.time() > wall_end:
                return done()
            await self._wait_change(0.1)
        return True

    def _timer(self) -> Callable[[], float]:
        """Vehicle seconds since now (wall seconds from a vehicle that sends no time)."""
        v0, w0 = self.state.vehicle_s, time.monotonic()

        def elapsed_s() -> float:
            nonlocal v0
            now = self.state.vehicle_s
            if v0 is None and now is not None:
                v0 = now  # its first time came after the start: count from it
            return now - v0 if now is not None and v0 is not None else time.monotonic() - w0

        return elapsed_s

    def _warnings_since(self, count_before: int) -> list[str]:
        """The vehicle's warnings or worse since `status_total` was `count_before`."""
        return [text for sev, text in self._texts_since(count_before) if sev <= 4]

    def _mission_refusal_since(self, texts_before: int) -> str | None:
        """The vehicle's refusal of a mission (its feasibility check's text) since then, if any."""
        return next((text for sev, text in self._texts_since(texts_before)
                     if sev <= 3 and text.startswith(MISSION_REFUSALS)), None)

    async def _mission_verdict(self, texts_before: int) -> str | None:
        """Wait for the vehicle's verdict on the mission just uploaded: None when it took it,
        else its reason (its own text, or that it reports no valid mission)."""
        s = self.state

        def refusal() -> str | None:
            return self._mission_refusal_since(texts_before)

        since = self._timer()

        def judged() -> bool:
            return refusal() is not None or (since() >= MISSION_VERDICT_SETTLE_S
                                             and s.mission_state != MISSION_STATE_NO_MISSION)

        await self._within(judged, MISSION_VERDICT_TIMEOUT_S)
        why = refusal()
        if why is None and s.mission_state == MISSION_STATE_NO_MISSION:
            said = self._warnings_since(texts_before)
            why = (f"it reports no valid mission {MISSION_VERDICT_TIMEOUT_S:g} s after the upload"
                   + (f" (its last message: {said[-1]})" if said else ""))
        return why

    async def preflight(self) -> dict[str, Any] | None:
        """Read the vehicle's flight parameters and re-predict the mission with them; the
        values used (read, or PX4's defaults for those the vehicle lacks) go into the state,
        the recording and the summary, and the live estimate predicts with them."""
        if (self.link is None or self.mission is None or not self.parameter_names
                or self.preflight_check is None):
            return None
        self._phase("preflight")
        try:
            params = await self.link.read_parameters(list(self.parameter_names))
        except UserError as exc:
            self._say(f"pre-flight: cannot read the vehicle's parameters ({exc}); "
                      "the prediction keeps the profile's values")
            return None
        self.state.parameters = dict(params)
        try:
            profile, report = self.preflight_check(self.mission, self._profile(), dict(params))
        except (UserError, PlanError) as exc:
            self._say(f"pre-flight: the vehicle's parameters give no prediction ({exc}); "
                      "the prediction keeps the profile's values")
            return None
        self.profile = profile
        if self.estimator is not None:
            self.estimator.profile = profile
        self.preflight_report = report
        self.note("preflight", report)
        shown = ", ".join(f"{k}={v:g}" for k, v in sorted(report["parameters_used"].items())
                          if k in params)
        defaults = report.get("defaults_used") or []
        self._say(f"pre-flight: vehicle parameters {shown or 'none read'}"
                  + (f" (PX4 defaults for {', '.join(defaults)})" if defaults else "")
                  + f"; mission predicted {report['mission_time_s']:.0f} s, "
                  f"{report['mission_energy_wh']:.2f} Wh")
        return report

    # -- commands ------------------------------------------------------------------------

    async def command(self, name: str) -> None:
        """Run one of the link's commands by name (arm, takeoff, start, hold, resume, rtl,
        land, disarm). No answer is retried (a lossy link loses commands and their
        acknowledgements); raises `Unacknowledged` (a warning) when the vehicle never
        answered but visibly did it, `CommandRefused` with the vehicle's reason otherwise."""
        link = self._require_link()
        if name not in COMMAND_EFFECTS:
            raise UserError(f"unknown vehicle command {name!r}")
        for attempt in range(1, COMMAND_ATTEMPTS + 1):
            try:
                await getattr(link, name)()
                self._carried_out(name)
                return
            except CommandRefused as exc:
                if exc.result != "TIMEOUT":
                    raise
                if await self._shows(COMMAND_EFFECTS[name]):
                    self._carried_out(name)
                    raise Unacknowledged(
                        f"{name}: the vehicle did not acknowledge, but it did it") from None
                if attempt == COMMAND_ATTEMPTS:
                    raise
                self._say(f"{COMMAND_NAMES[name]}: no answer, again "
                          f"(attempt {attempt + 1} of {COMMAND_ATTEMPTS})")
            except LinkError as exc:
                if attempt == COMMAND_ATTEMPTS or self.link is None:
                    raise
                self._say(f"{COMMAND_NAMES[name]}: {exc} (attempt {attempt} of {COMMAND_ATTEMPTS})")
                await asyncio.sleep(1.0)

    def _carried_out(self, name: str) -> None:
        if name == "rtl":  # whoever asked (the operator, a fallback), it is the unpriced return
            self.returning_by = VEHICLE_RTL

    async def _safely(self, name: str) -> bool:
        """A command whose failure is shown, never raised (the flight goes on)."""
        try:
            await self.command(name)
        except Unacknowledged as exc:
            self._say(str(exc))
        except UserError as exc:
            self._say(str(exc))
            return False
        return True

    async def _shows(self, effect: Callable[[FlightState], bool],
                     timeout_s: float = UNACKNOWLEDGED_WAIT_S) -> bool:
        """Whether the telemetry shows `effect` within `timeout_s`."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        while not effect(self.state):
            if loop.time() > deadline:
                return False
            await self._wait_change(0.05)
        return True

    async def _wait_change(self, timeout_s: float) -> None:
        self._changed.clear()
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(self._changed.wait(), timeout_s)

    # -- the flight ------------------------------------------------------------------------

    async def run(self, mission: Any, prediction: dict[str, Any] | None = None) -> dict[str, Any]:
        """Upload `mission`, then `fly()` it (the CLI's and the experiment's whole flight)."""
        self.outcome = "uploading"
        report = await self._unless_interrupted(self.upload(mission, prediction))
        if report is None:
            self.outcome = "interrupted before takeoff"
            return self.summary()
        return await self.fly()

    async def fly(self) -> dict[str, Any]:
        """Fly the uploaded mission: pre-flight, arm (if not yet), start, follow it to the
        landing and the disarm; returns the summary. Raises `UserError` when the vehicle
        refuses to arm or start (with its reason)."""
        self._require_link()
        if self.upload_report is None:
            raise UserError("nothing to fly: upload a mission first")
        self._returning_home = self.returning_by = None  # a flight after a return
        try:
            await self.preflight()
            self.outcome = "arming"
            if not self.state.armed:
                self._phase("arming")
                if not await self._wait_ready():
                    self.outcome = "interrupted before takeoff"
                    return self.summary()
                if self._resend_when_ready:
                    self._say("sending the mission again, for the vehicle to judge it now")
                    await self.upload(self.mission)
                await self._go_no_go()
                await self._acknowledged("arm")
            self._phase("starting")
            await self._start_mission()
            self.outcome = "flying"
            self._say("mission started")
            self._phase("following")
            await self._follow()
        finally:
            if self.state.phase not in ("done", "closed"):
                self._phase("done")
        return self.summary()

    async def _start_mission(self) -> None:
        """Start the mission and see it start: Mission mode in the HEARTBEAT within
        START_CONFIRM_S, else StartRefused with the vehicle's first word against it since the
        command (disarmed first, if it is armed on the ground)."""
        s = self.state
        texts_before = s.status_total
        result, reason = "ACCEPTED", None
        asked_at = s.vehicle_s
        try:
            await self._acknowledged("start")
        except CommandRefused as exc:
            result, reason = exc.result, exc.status_text
        else:
            self._learn_link(asked_at)

        def in_mission() -> bool:
            return mode_is(s.mode, "MISSION")

        def in_mission_or_warned() -> bool:
            return in_mission() or bool(self._warnings_since(texts_before))

        if result == "ACCEPTED":
            # a warning ends the wait early (PX4 says "Switching to Mission is currently not
            # available" at once; its EKF drifts on the armed, idle vehicle meanwhile under
            # load); a HEARTBEAT's grace after it, for a warning not about the start
            await self._within(in_mission_or_warned, START_CONFIRM_S)
            if in_mission() or (self._warnings_since(texts_before) and await self._within(
                    in_mission, START_GRACE_S, min_wall_s=START_GRACE_WALL_S)):
                return
        if reason is None:
            warnings = self._warnings_since(texts_before)
            if not warnings and result == "ACCEPTED":
                # acknowledged, no word against it, only slow to show it (the built-in vehicle
                # at 30x on a loaded CI machine): followed, not refused; a vehicle that then
                # disarms on the ground ends the flight so ("disarmed before taking off")
                self._say(f"the vehicle took the start but still reports {s.mode} after "
                          f"{START_CONFIRM_S:g} s: following it")
                return
            reason = warnings[0] if warnings else f"it stayed in {s.mode}"
        if result == "ACCEPTED":
            result = "ACCEPTED, yet not in Mission mode"
        self.outcome = f"refused to start the mission: {reason}"
        self.note("start_refused", {"result": result, "reason": reason})
        if not s.armed:  # its arm was acknowledged: a HEARTBEAT can be slower to show it
            await self._shows(lambda st: st.armed)
        if s.armed and s.on_ground:  # not `flew`: PX4's land detector can flicker at arming
            # seen disarmed before the error goes up: the operator's screen shows it so
            if await self._safely("disarm") and not await self._shows(lambda st: not st.armed):
                self._say("disarm: the vehicle acknowledged it but still reports armed")
        raise StartRefused(result, reason)

    def _learn_link(self, start_asked_at: float | None) -> None:
        """The way home's turn-around priced from this link (gcs.decision.pnr.LinkTiming):
        the pre-flight upload and the start just acknowledged, in vehicle seconds, as the
        way home will be uploaded and started in flight."""
        s = self.state
        if self.decision is None or self._link_upload is None or start_asked_at is None or s.vehicle_s is None:
            return
        from gcs.decision.pnr import LinkTiming

        upload_s, items = self._link_upload
        link = LinkTiming(upload_s, items, s.vehicle_s - start_asked_at, stopped_below_mps=STOPPED_MPS)
        self.decision.learn_link(link)
        lo, hi = self.decision.planner.turnaround_range()
        self.note("link_timing", {"upload_s": round(upload_s, 2), "items": items, "start_s": round(link.start_s, 2),
                                  "turnaround_s": [round(lo, 2), round(hi, 2)]})
        self._say(f"the way home's turn-around priced from this link: {lo:.1f}-{hi:.1f} s (upload of "
                  f"{items} items {upload_s:.1f} s, start {link.start_s:.1f} s, vehicle time)")

    async def _acknowledged(self, name: str) -> None:
        try:
            await self.command(name)
        except Unacknowledged as exc:
            self._say(str(exc))

    async def _unless_interrupted(self, coro: Any) -> Any:
        task = asyncio.ensure_future(coro)
        stop = asyncio.create_task(self.interrupted.wait())
        done, _ = await asyncio.wait({task, stop}, return_when=asyncio.FIRST_COMPLETED)
        if task in done:
            stop.cancel()
            return task.result()
        task.cancel()  # the link cancels its transfer on the way out
        await asyncio.gather(task, return_exceptions=True)
        return None

    def _vehicle_ready(self) -> bool:
        """A 3D fix, a home position, and pre-arm checks that pass (or are not reported)."""
        s = self.state
        return s.gps_fix is not None and s.gps_fix >= 3 and s.home is not None and s.armable is not False

    async def _wait_ready(self) -> bool:
        """Wait for a 3D fix, a home position and (from a vehicle that reports them) passing
        pre-arm checks; past the deadline arm anyway, so the vehicle says itself why it will
        not arm. False if interrupted."""
        s = self.state
        ready = self._vehicle_ready
        deadline = time.monotonic() + READY_TIMEOUT_S
        said = False
        while not ready():
            if self.interrupts:
                return False
            if time.monotonic() > deadline:
                break
            if not said:
                why = f": {s.preflight_problem}" if s.preflight_problem else ""
                self._say("waiting for the vehicle to be ready (GPS fix, home position, "
                          f"pre-arm checks){why}")
                said = True
            await self._wait_change(0.5)
        return not self.interrupts

    async def _follow(self) -> None:
        s = self.state
        asked_to_land = asked_to_disarm = False
        handled = 0
        started = s.vehicle_s
        while True:
            if self.on_status is not None:
                self.on_status(s)
            if self.interrupts > handled:
                handled = self.interrupts
                if handled >= 2:
                    self.outcome = "left returning to launch"
                    return
                self.outcome = await self._hold_then_return()
            if s.on_ground and not s.armed and (s.flew or self.interrupts):
                self._phase("landed")
                if self._returning_home and not self.interrupts:
                    self.outcome = f"returned home {self._returning_home}"
                elif s.mission_finished and not self.interrupts:
                    self.outcome = "completed"
                elif not self.interrupts:
                    self.outcome = f"landed before the end of the mission (in {s.mode})"
                    self._say(self.outcome)
                return
            if s.on_ground and not s.armed and not s.flew and s.disarmed_at_s is not None:
                self.outcome = "the vehicle disarmed before taking off"
                self._say(self.outcome)
                return
            if self._mission_over_in_the_air() and not self.interrupts:
                if not asked_to_land and mode_is(s.mode, "LOITER"):
                    asked_to_land = True  # a mission without a landing item ends hovering
                    self._say("mission finished: landing")
                    self._phase("landing")
                    await self._safely("land")
            if self.interrupts and s.on_ground and not s.flew and s.armed and not asked_to_disarm:
                asked_to_disarm = True  # stopped before it took off: nothing to return from
                await self._safely("disarm")
            since = s.landed_since_s if s.on_ground and s.flew else None
            if since is not None and s.armed and s.vehicle_s is not None and not asked_to_disarm:
                if s.vehicle_s - since > DISARM_AFTER_LANDING_S:
                    asked_to_disarm = True
                    await self._safely("disarm")
            if self.vehicle_alive is not None:
                self.vehicle_alive()
            await self._point_of_no_return()
            if s.link_lost and s.health is not None:
                silent = s.health.last_frame_age_s or 0.0
                if silent > self.give_up_after_loss_s:
                    self.outcome = "link lost: the vehicle is on its own (its failsafe decides)"
                    self._say(f"no frame from the vehicle for {silent:.0f} s: giving up")
                    return
            if started is not None and s.vehicle_s is not None:
                if s.vehicle_s - started > self.max_flight_s:
                    self._say("flight took longer than expected: returning to launch")
                    self._phase("returning")
                    await self._safely("rtl")
                    started = None
            await self._wait_change(0.5)

    def _pack_estimator(self) -> Any:
        """The live estimator's per-cell filter (None before the first connection)."""
        return None if self.estimator is None else self.estimator.pack_estimator

    async def settled_pack(self) -> Any:
        """The per-cell filter once it has measured the pack (`LiveEstimator.settled`), waiting
        at most PRE_ARM_BATTERY_WAIT_S for it: judged on its first sample, a full PX4 SITL pack
        read as NO-GO (its SOC sigma still the prior's). After the wait, as it is (wider: the
        verdict errs towards NO-GO, which can be overridden); None before the first connection."""
        deadline = time.monotonic() + PRE_ARM_BATTERY_WAIT_S
        while (self.estimator is not None and not self.estimator.settled
               and time.monotonic() < deadline):
            await self._wait_change(0.5)
        return self._pack_estimator()

    async def _go_no_go(self) -> None:
        """Before arming: the mission against the pack as the filter reads it (gcs.decision)."""
        if self.decision is None:
            return
        self.decision.follow(lambda: self.state)  # the vehicle's wind (WIND_COV) when it sends one
        # the homes from every point of the mission are re-planned once (seconds on a long
        # mission): off the event loop, so an app on the same loop keeps drawing
        await asyncio.to_thread(lambda: self.decision.planner)
        pack = await self.settled_pack()
        try:
            if pack is None:
                raise UserError("no pack estimator")
            d = self.decision.pre_arm(pack)
        except UserError as exc:
            reason = str(exc) if str(exc).startswith("go / no-go") else f"go / no-go: {exc}"
            if not self.override_no_go:
                self.outcome = "refused to arm: no go / no-go"
                raise NoGo(reason, self.override_hint) from None
            self._say(f"{reason}; overridden")
            return
        self.note("go_no_go", d.as_dict())
        self._say(f"pre-arm {d.reason}")
        if not d.go:
            if not self.override_no_go:
                self.outcome = "refused to arm: NO-GO"
                raise NoGo(d.reason, self.override_hint)
            self._say("NO-GO overridden: arming anyway")

    def update_decision(self) -> Any:
        """The point of no return from where the vehicle is now (`self.pnr`, a
        `gcs.decision.pnr.PnrStatus`, and `pnr_usable_j` beside its lower bound): at most
        once a vehicle second, in flight, with a decision and battery telemetry; None when
        it did not update. The flight loop calls it; so can whoever feeds the events."""
        s = self.state
        pack = self._pack_estimator()
        if (self.decision is None or pack is None or not s.flew or s.lat_deg is None
                or s.vehicle_s is None or self._returning_home is not None):
            return None
        self.decision.follow(lambda: self.state)  # (a decision set after arming, too)
        st = self.decision.tick(s.vehicle_s, (s.lat_deg, s.lon_deg, s.alt_rel_m or 0.0),
                                s.mission_current, pack)
        if st is None:
            return None
        self.pnr = st
        self.pnr_usable_j = self._usable_estimate_j(pack)
        s.touch()  # the screens redraw on the state's revision
        return st

    async def _point_of_no_return(self) -> None:
        """Once a second in flight: the PNR line when it changes, and --auto-return."""
        st = self.update_decision()
        if st is None:
            return
        said = (st.crossed, -1 if st.time_to_pnr_s is None else int(st.time_to_pnr_s // 30))
        if said != self._pnr_said:  # on crossing, and every 30 s of time to it
            self._pnr_said = said
            self._say(st.line())
        if self.auto_return and st.should_return:
            self._say("point of no return: returning home (auto-return)")
            await self.return_home("at the point of no return (auto-return)")

    def _mission_over_in_the_air(self) -> bool:
        """The mission's last item reached, the vehicle still flying: a mission without a
        landing ends hovering, and the driver lands it. Not on the way home: it ends with its
        own landing, and the vehicle's MISSION_ITEM_REACHED of the mission before it (seq 2
        of 5, say) reads as the 2-item way home's last one (seen: PX4 SITL and the built-in
        vehicle told to land where they were, 88 m from home, just after its upload)."""
        s = self.state
        return s.mission_finished and not s.on_ground and self._returning_home is None

    async def return_home(self, why: str = "on the operator's command") -> None:
        """Home along the decision's re-planned collision-free route, straight or around
        obstacles: uploaded in flight and started, so that the vehicle flies the way home the
        point of no return priced (at the mission's cruise altitude, landing at home). The
        vehicle's RTL only without a decision or when the vehicle does not take the upload
        or the start (said): RTL climbs to RTL_RETURN_ALT first, which is not priced.
        `why` ends the flight's outcome ("returned home <why>")."""
        if not await self._start_priced_return(why):
            await self._safely("rtl")

    async def _start_priced_return(self, why: str) -> bool:
        """The returning phase, and the priced way home flown if it can be (False: not
        flown, the caller's fallback follows); Home, auto-return, Ctrl-C and leaving share it."""
        self._returning_home = why
        self._phase("returning")
        return await self._fly_the_planned_way_home()

    async def home(self) -> str:
        """The operator's Home: in the air, `return_home` (the priced way home, the
        vehicle's RTL only as its fallback); returns which flies (`returning_by`). Raises
        UserError on the ground or when it flies home already."""
        s = self.state
        self._require_link()
        if s.on_ground or not s.armed:
            raise UserError("home: the vehicle is not in the air")
        if self.returning_by == PRICED_WAY_HOME and self._returning_home is not None and mode_is(s.mode, "MISSION"):
            raise UserError("home: it is flying the priced way home already")
        await self.return_home("on the operator's command")
        return self.returning_by or VEHICLE_RTL

    async def _fly_the_planned_way_home(self) -> bool:
        """Stop, re-plan home from where the vehicle stopped and fly it (False: not flown, RTL)."""
        s = self.state
        if self.decision is None or s.lat_deg is None or s.lon_deg is None:
            return False
        asked_at = s.vehicle_s
        await self._stop_to_plan_home()
        stopped_at = s.vehicle_s
        back = self.decision.return_mission((s.lat_deg, s.lon_deg, s.alt_rel_m or 0.0))
        if not await self._upload_and_start_way_home(back):
            return False
        self.returning_by = PRICED_WAY_HOME
        if asked_at is not None and s.vehicle_s is not None:  # priced as the turn-around's hover
            stop = None if stopped_at is None else round(stopped_at - asked_at, 2)
            self.note("way_home_turnaround_s", round(s.vehicle_s - asked_at, 2))
            self.note("way_home_stop_s", stop)
            self._say(f"stopping and taking the way home took {s.vehicle_s - asked_at:.1f} s (vehicle time"
                      + ("" if stop is None else f"; stopped in {stop:.1f} s") + ")")
        return True

    async def _stop_to_plan_home(self) -> None:
        """Hold, and wait (bounded) until the vehicle has stopped, so that the way home starts
        where it is: planned on the move, it started where the vehicle had been, and with the
        upload taking seconds (a slow radio; PX4 SITL under load) its first leg, flown from
        where the vehicle had got to by then, cut through the obstacle it was planned around."""
        s = self.state
        if s.on_ground:
            return
        # Ctrl-C has commanded the hold already (_hold_then_return): not asked twice
        if not mode_is(s.mode, "LOITER") and not await self._safely("hold"):
            return
        await self._within(lambda: s.groundspeed_mps is not None and s.groundspeed_mps < STOPPED_MPS,
                           HOLD_STOP_S)

    async def _upload_and_start_way_home(self, back: Mission) -> bool:
        """Upload the re-planned way home in flight and start it: PX4 SITL and the built-in
        vehicle both fly a mission uploaded in the air from its first item (tried on both:
        to the waypoint, then to the landing at home; the straight way, one waypoint at home
        and the landing, too). False, said, when the vehicle does not take it (then RTL)."""
        link = self._require_link()
        turns = sum(it.command == NAV_WAYPOINT for it in back.items) - 1  # the corners before home
        texts_before = self.state.status_total
        try:
            report = await link.upload(back)
        except UserError as exc:
            self._say(f"the way home could not be uploaded ({exc}): " + RTL_INSTEAD)
            return False
        if not report.verified:
            self._say("the way home was not read back as sent: " + RTL_INSTEAD)
            return False
        # PX4 says a refusal with the upload's ACK (see MISSION_VERDICT_SETTLE_S): in the air
        # that is not waited for longer, as the start's Mission mode shows whether it took it
        refused = self._mission_refusal_since(texts_before)
        if refused is not None:
            self._say(f"the vehicle refused the way home ({refused}): " + RTL_INSTEAD)
            return False
        self.mission = back
        if self.estimator is not None:
            self.estimator.set_mission(back)
        self.note("auto_return_mission", [[it.lat, it.lon, it.alt] for it in back.items])
        if not await self._safely("start"):
            said = self._warnings_since(texts_before)
            self._say("the vehicle did not start the way home" + (f" ({said[0]})" if said else "")
                      + ": " + RTL_INSTEAD)
            return False
        if turns:
            self._say(f"flying home around the obstacles ({turns} turn{'s' if turns != 1 else ''}, "
                      "then the landing at home)")
        else:
            self._say("flying home along the planned way (straight, at the mission's altitude, "
                      "then the landing at home)")
        return True

    def _usable_estimate_j(self, pack: Any) -> float:
        """The usable energy itself (the point of no return judges by its lower bound), at
        the same power, for the operator to see both."""
        from gcs.decision.usable import CellStates, discharge_energy

        power = self.decision.planner.power_w
        return float(discharge_energy(self.decision.spec, CellStates.from_estimator(pack), power).energy_j)

    async def _hold_then_return(self) -> str:
        """Ctrl-C: hold, then home by the way the point of no return priced (collision-free,
        at the mission's altitude), the vehicle's RTL only if it does not take that; returns
        the flight's outcome. A second Ctrl-C is acted on once the return is commanded."""
        self._say("interrupted: asking the vehicle to hold")
        self._phase("holding")
        await self._safely("hold")
        await asyncio.sleep(HOLD_SETTLE_S)
        self._say("returning home (Ctrl-C again to leave it so)")
        if await self._start_priced_return("on Ctrl-C"):
            return "interrupted: returning home"
        self._say("asking the vehicle to return to launch")
        if not await self._safely("rtl"):
            self._say("return refused: asking the vehicle to land here")
            self._phase("landing")
            await self._safely("land")
        return "interrupted: returning to launch"

    # -- the operator leaves -----------------------------------------------------------------

    def needs_instruction(self) -> str | None:
        """What the vehicle will be told if the operator leaves now (the app quits), for
        the question to ask first: in the air (or with its landed state unknown) "return
        home by the priced way home" with a decision, else "return to launch"; "disarm"
        armed on the ground; None when there is nothing to say (not connected, disarmed,
        or already returning or landing)."""
        s = self.state
        if self.link is None or not s.armed:
            return None
        if s.on_ground:
            return "disarm"
        if mode_is(s.mode, "RTL") or mode_is(s.mode, "LAND") or self.returning_by == PRICED_WAY_HOME:
            return None
        return "return home by the priced way home" if self.decision is not None else "return to launch"

    async def leave(self) -> str | None:
        """Before the link is closed under a vehicle that is still armed: send it home (with
        a decision the priced way home, as Ctrl-C and auto-return do; else, or when the
        vehicle does not take that, its RTL; to land here if it refuses that too), or disarm
        it on the ground, so it is never left flying without an instruction; returns what it
        was told (None: nothing)."""
        what = self.needs_instruction()
        if what is None:
            return None
        if what == "disarm":
            await self._safely("disarm")
            return what
        if self.decision is not None:  # the way home the point of no return priced, as Ctrl-C
            self._say("the operator is leaving: the vehicle flies the priced way home")
            if await self._start_priced_return("as the operator left"):
                self.outcome = "operator left: returning home by the priced way home"
                return what
        self._say("the operator is leaving: asking the vehicle to return to launch")
        self.outcome = "operator left: returning to launch"
        self._phase("returning")
        if not await self._safely("rtl"):
            self._say("return refused: asking the vehicle to land here")
            self._phase("landing")
            await self._safely("land")
            return "land"
        await self._shows(COMMAND_EFFECTS["rtl"])  # so the recording shows it returning
        return what

    # -- the summary ---------------------------------------------------------------------------

    def summary(self) -> dict[str, Any]:
        s = self.state
        out: dict[str, Any] = {"outcome": self.outcome, "final_mode": s.mode}
        if self.upload_report is not None:
            out["mission_items"] = self.upload_report.items
            out["upload_verified"] = self.upload_report.verified
            out["upload_time_s"] = self.upload_report.time_s
        if s.flight_time_s is not None:
            out["flight_time_s"] = s.flight_time_s
        out["energy_used_wh"] = s.energy_used_wh
        if s.energy_used_wh is None:
            out["energy_note"] = ENERGY_NOT_MEASURED
        if s.battery is not None and s.battery.consumed_j is not None:
            out["vehicle_energy_consumed_wh"] = s.battery.consumed_j / 3600.0
        e = s.estimate
        if e is not None:
            est = e.estimate
            out["soc_pct"] = 100.0 * e.soc
            out["soc_3sigma_pct"] = 100.0 * e.soc_3sigma
            out["cell_soc_pct"] = [100.0 * float(z) for z in est.cell_soc]
            out["weakest_cell"] = est.weakest_cell
            out["sop_power_w"] = est.sop_power_w
            out["sop_current_a"] = est.sop_current_a
            out["estimator_mode"] = f"{est.mode}, {est.current_mode}"
            if e.battery.pack_voltage_v is not None:
                out["pack_voltage_v"] = e.battery.pack_voltage_v
        if s.health is not None:
            out["received_packets"] = s.health.received_packets
            out["lost_packets"] = s.health.lost_packets
        if self.preflight_report is not None:
            report = self.preflight_report
            out["vehicle_parameters"] = dict(report["parameters_used"])
            out["vehicle_parameters_defaulted"] = list(report.get("defaults_used") or [])
            out["preflight_mission_energy_wh"] = report["mission_energy_wh"]
            out["preflight_mission_time_s"] = report["mission_time_s"]
        gaps = getattr(self.link, "gaps", [])
        out["link_gaps"] = [
            {"start_unix_s": a, "duration_s": None if b is None else b - a} for a, b in gaps
        ]
        return out

    # -- the end ---------------------------------------------------------------------------

    async def close(self, summary: dict[str, Any] | None = None) -> None:
        """Close the link (MAVSDK with it) and the recording (with `summary`, if given); a
        recorded flight then goes into the logbook (`self.logbook`, with `self.pack`)."""
        link, self.link = self.link, None
        if link is not None:
            with contextlib.suppress(Exception):
                await link.close()
        if self._pump is not None:
            self._pump.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._pump
            self._pump = None
        if self.recorder is not None:
            recorder, self.recorder = self.recorder, None
            try:
                recorder.close(**(summary or {}))
            except Exception as exc:  # noqa: BLE001 - a full disk must not hide the flight's end
                self._say(f"the recording could not be closed: {exc}")
            else:
                if self.state.flew:  # a connection that never left the ground is no flight
                    from gcs.logbook import record_flight  # the analysis: imported when needed

                    await asyncio.to_thread(record_flight, recorder.tlog_path,
                                            logbook=self.logbook, pack=self.pack)
        if self.state.link_state in ("connected", "lost", "connecting"):
            self.state.link_state = "closed"
        if self.state.phase != "idle":
            self.state.phase = "closed"


__all__ = ["COMMAND_EFFECTS", "FLYING_PHASES", "FlightDriver", "FenceCrossing", "MissionRejected", "NoGo", "StartRefused",
           "Unacknowledged"]
