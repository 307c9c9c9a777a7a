"""A PX4-like commander and navigator: arming, flight modes, missions, failsafes, landing.

Modes are PX4's (main mode, sub mode) pairs: AUTO.LOITER (Hold), AUTO.MISSION, AUTO.RTL,
AUTO.LAND, AUTO.TAKEOFF, and POSCTL (held like Hold: there is no stick). Behaviour follows
PX4 1.14-1.15 where a ground station can see it:
- arming is refused with a reason (no GPS fix yet, battery below BAT_LOW_THR, a failed
  battery sensor) on STATUSTEXT and as MAV_RESULT_TEMPORARILY_REJECTED, as PX4's commander
  answers a denied arming transition; so is disarming in the air without force;
- an armed vehicle that does not take off disarms after COM_DISARM_PRFLT seconds;
- AUTO.MISSION from the ground takes off first (to the first item's altitude, at least
  MIS_TAKEOFF_ALT); at the end of a mission that does not land it holds;
- HOLD brakes at a_max and holds where it stops; RTL climbs to RTL_RETURN_ALT, flies home,
  descends to RTL_DESCEND_ALT and lands; LAND descends at MPC_Z_VEL_MAX_DN down to
  MPC_LAND_ALT2, then at MPC_LAND_SPEED;
- landing is detected after LNDMC_TRIG_TIME on the ground with low thrust, and the vehicle
  disarms COM_DISARM_LAND seconds later;
- battery failsafe on the fuel gauge: warning at BAT_LOW_THR, COM_LOW_BAT_ACT's action at
  BAT_CRIT_THR (return) and BAT_EMERGEN_THR (land);
- geofence (seen on PX4 SITL with its SIH quadrotor): a mission with an item outside the
  fence is stored but flagged ("Geofence violation for waypoint N", N = seq + 1) and
  Mission mode is refused ("Switching to Mission is currently not available",
  TEMPORARILY_REJECTED); MISSION_CURRENT reports such a mission as NO_MISSION; a new
  fence re-checks the stored mission FENCE_RECHECK_S later; legs that cross an exclusion are not checked (PX4
  flies them);
  leaving the fence in flight says "Geofence: approaching or outside geofence" and takes
  GF_ACTION (PX4's default 2, Hold: "Failsafe activated").
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from sitl import navigator as nav
from sitl.control import Controller, Setpoint
from sitl.dynamics import G, RigidBody
from sitl.geo import Home
from sitl.mission import RELATIVE_FRAMES, Geofence, MissionItem, MissionProtocol
from sitl.params import Params

MAIN_MANUAL, MAIN_ALTCTL, MAIN_POSCTL, MAIN_AUTO, MAIN_ACRO, MAIN_OFFBOARD, MAIN_STABILIZED = range(1, 8)
SUB_READY, SUB_TAKEOFF, SUB_LOITER, SUB_MISSION, SUB_RTL, SUB_LAND = range(1, 7)

HOLD = (MAIN_AUTO, SUB_LOITER)
MISSION = (MAIN_AUTO, SUB_MISSION)
RTL = (MAIN_AUTO, SUB_RTL)
LAND = (MAIN_AUTO, SUB_LAND)
TAKEOFF = (MAIN_AUTO, SUB_TAKEOFF)
POSCTL = (MAIN_POSCTL, 0)
MODE_NAMES = {HOLD: "Hold", MISSION: "Mission", RTL: "Return", LAND: "Land", TAKEOFF: "Takeoff",
              POSCTL: "Position"}

# PX4 SITL (SIH, 2x) said a new fence's verdict on the stored mission ("Geofence violation
# for waypoint N") ~1 s of wall time, 2 vehicle s, after the fence's ACK; a new mission's
# verdict came with its ACK
FENCE_RECHECK_S = 2.0
GPS_FIX_AFTER_S = 1.0  # vehicle time from boot to a 3D fix (the simulated receiver's cold start)
FORCE_MAGIC = 21196  # MAVLink's "force" value for arm/disarm param2
TAKEOFF_DETECT_M = 0.3

LANDED_ON_GROUND = mavlink.MAV_LANDED_STATE_ON_GROUND
LANDED_IN_AIR = mavlink.MAV_LANDED_STATE_IN_AIR
LANDED_TAKEOFF = mavlink.MAV_LANDED_STATE_TAKEOFF
LANDED_LANDING = mavlink.MAV_LANDED_STATE_LANDING

WARN_NONE, WARN_LOW, WARN_CRITICAL, WARN_EMERGENCY = range(4)

Status = Callable[[int, str], None]


@dataclass
class Health:
    gps_failed: bool = False
    battery_failed: bool = False


class Autopilot:
    def __init__(self, body: RigidBody, controller: Controller, params: Params, home: Home,
                 missions: MissionProtocol, status: Status, v_max: float, health: Health) -> None:
        self.body = body
        self.controller = controller
        self.params = params
        self.home = home
        self.missions = missions
        self.status = status
        self.v_max = v_max
        self.health = health
        self.t = 0.0
        self.armed = False
        self.mode = HOLD
        self.landed = True
        self.landed_state = LANDED_ON_GROUND
        self.tasks: deque[nav.Task] = deque()
        self.mission_index = 0
        self.mission_done = False
        self.mission_speed: float | None = None
        self.reached: list[int] = []  # MISSION_ITEM_REACHED to send
        self.battery_warning = WARN_NONE
        self.battery_remaining = 1.0
        self._land_timer = 0.0
        self._last_gcs_heartbeat: float | None = None
        self.link_lost = False
        self._touchdown_age: float | None = None  # seconds on the ground since a landing
        self._armed_at = 0.0
        self._item_tasks_built = False
        self._setpoint = Setpoint(idle=True)
        self.fence = Geofence([], self._local_xy)
        self.fence_violations: list[int] = []  # mission items outside the fence (seq)
        self._fence_check_at: float | None = None  # vehicle time of the re-check a new fence asks
        self.fence_breached = False
        missions.on_fence_changed = self.fence_changed

    # -- state seen from outside ---------------------------------------------------------
    @property
    def gps_fix(self) -> bool:
        return not self.health.gps_failed and self.t >= GPS_FIX_AFTER_S

    @property
    def custom_mode(self) -> int:
        main, sub = self.mode
        return (main << 16) | (sub << 24)

    @property
    def mission_state(self) -> int:
        items = self.missions.items
        if not items or self.fence_violations:  # PX4 reports a refused mission as none
            return mavlink.MISSION_STATE_NO_MISSION
        if self.mission_done:
            return mavlink.MISSION_STATE_COMPLETE
        if self.mode == MISSION and self.armed:
            return mavlink.MISSION_STATE_ACTIVE
        return mavlink.MISSION_STATE_PAUSED if self.mission_index > 0 else mavlink.MISSION_STATE_NOT_STARTED

    # -- commands --------------------------------------------------------------------------
    def arm(self, force: bool = False) -> int:
        if self.armed:
            return mavlink.MAV_RESULT_ACCEPTED
        if not force:
            reason = self.prearm_failure()
            if reason:
                self.status(mavlink.MAV_SEVERITY_CRITICAL, f"Arming denied: {reason}")
                return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        self.armed = True
        self._armed_at = self.t
        self._touchdown_age = None
        self.battery_warning = WARN_NONE
        self.status(mavlink.MAV_SEVERITY_INFO, "Armed by external command")
        if self.mode == MISSION:
            self._start_mission()
        elif self.mode != TAKEOFF:
            self._enter(self.mode)
        return mavlink.MAV_RESULT_ACCEPTED

    def prearm_failure(self) -> str | None:
        """Why arming would be refused now, or None."""
        if self.health.battery_failed:
            return "battery unhealthy"
        if not self.gps_fix and int(self.params["COM_ARM_WO_GPS"]) == 0:
            return "no GPS fix yet" if not self.health.gps_failed else "GPS lost"
        if self.battery_remaining < self.params["BAT_LOW_THR"]:
            return f"low battery ({100.0 * self.battery_remaining:.0f}% remaining)"
        return None

    def disarm(self, force: bool = False, reason: str = "Disarmed by external command") -> int:
        if not self.armed:
            return mavlink.MAV_RESULT_ACCEPTED
        if not self.landed and not force:
            self.status(mavlink.MAV_SEVERITY_CRITICAL, "Disarming denied: not landed")
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED  # what PX4's commander answers
        self.armed = False
        self.tasks.clear()
        self.status(mavlink.MAV_SEVERITY_INFO, reason)
        if self.mode in (LAND, RTL, TAKEOFF):
            self.mode = HOLD
        return mavlink.MAV_RESULT_ACCEPTED

    def set_mode(self, main: int, sub: int) -> int:
        mode = (main, sub)
        if main == MAIN_POSCTL:
            mode = POSCTL
        if mode not in MODE_NAMES:
            self.status(mavlink.MAV_SEVERITY_CRITICAL, f"Mode change denied: mode {main}.{sub} not available")
            return mavlink.MAV_RESULT_DENIED
        if mode == MISSION:
            if not self.missions.items:
                self.status(mavlink.MAV_SEVERITY_CRITICAL, "Mode change denied: no mission")
                return mavlink.MAV_RESULT_DENIED
            if self.fence_violations:  # PX4: the mission failed its feasibility check
                self.status(mavlink.MAV_SEVERITY_CRITICAL, "Switching to Mission is currently not available")
                return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
            self.mode = MISSION
            if self.armed:
                self._start_mission()
            return mavlink.MAV_RESULT_ACCEPTED
        if mode == TAKEOFF:
            return self.takeoff(math.nan)
        if mode in (RTL, LAND) and not self.armed:
            self.status(mavlink.MAV_SEVERITY_CRITICAL, f"Mode change denied: {MODE_NAMES[mode]} needs an armed vehicle")
            return mavlink.MAV_RESULT_DENIED
        self._enter(mode)
        return mavlink.MAV_RESULT_ACCEPTED

    def takeoff(self, alt_amsl: float) -> int:
        if not self.armed:
            self.status(mavlink.MAV_SEVERITY_CRITICAL, "Takeoff denied: disarmed")
            return mavlink.MAV_RESULT_DENIED
        alt = alt_amsl - self.home.alt_m if math.isfinite(alt_amsl) else self.params["MIS_TAKEOFF_ALT"]
        alt = max(alt, 1.0)
        b = self.body
        self.mode = TAKEOFF
        self.tasks = deque(self._climb((b.x, b.y, b.z), alt, self.params["NAV_ACC_RAD"]))
        return mavlink.MAV_RESULT_ACCEPTED

    def goto(self, lat: float, lon: float, alt_amsl: float) -> int:
        """DO_REPOSITION: fly there in Hold (PX4's "go to")."""
        if not self.armed or self.landed:
            return mavlink.MAV_RESULT_DENIED
        b = self.body
        x, y, z = self.home.to_local(lat, lon, alt_amsl if math.isfinite(alt_amsl) else self.home.alt_m + b.z)
        self.mode = HOLD
        leg = nav.Leg((b.x, b.y, b.z), (x, y, z), self._limits(), accept_radius=self.params["NAV_ACC_RAD"])
        self.tasks = deque([leg, nav.Hold((x, y, z), leg.yaw if leg.yaw is not None else b.yaw)])
        return mavlink.MAV_RESULT_ACCEPTED

    def change_speed(self, speed: float) -> int:
        if speed > 0:
            self.mission_speed = min(speed, self.v_max)
        return mavlink.MAV_RESULT_ACCEPTED

    def set_current(self, seq: int) -> bool:
        if not 0 <= seq < len(self.missions.items):
            return False
        self.mission_index = seq
        self.mission_done = False
        self._item_tasks_built = False
        if self.mode == MISSION and self.armed and not self.landed:
            self.tasks.clear()
        return True

    def mission_changed(self) -> None:
        """A new mission (or none) was stored: start again from its first item."""
        self.mission_index = 0
        self.mission_done = False
        self.mission_speed = None
        self._item_tasks_built = False
        if self.mode == MISSION:
            self._enter(HOLD)
        self._fence_check_at = None  # checked now, against the fence as it is
        self._check_mission_against_fence()

    def fence_changed(self) -> None:
        """A new geofence (or none) was stored: the mission is checked against it again, a
        moment later (FENCE_RECHECK_S), as PX4 does; until then its last verdict stands."""
        self.fence = Geofence(self.missions.stores[mavlink.MAV_MISSION_TYPE_FENCE], self._local_xy)
        self._fence_check_at = self.t + FENCE_RECHECK_S

    def _local_xy(self, lat: float, lon: float) -> tuple[float, float]:
        x, y, _ = self.home.to_local(lat, lon, self.home.alt_m)
        return x, y

    def _check_mission_against_fence(self) -> None:
        self.fence_violations = self.fence.violations(self.missions.items, self._local_xy)
        if self.fence_violations:  # PX4 names the first one, counting from 1
            self.status(mavlink.MAV_SEVERITY_CRITICAL,
                        f"Geofence violation for waypoint {self.fence_violations[0] + 1}")

    def _geofence_breach(self) -> None:
        """PX4's GF_ACTION when the vehicle leaves the fence in the air: 0 none, 1 warning,
        2 Hold, 3 Return, 4 flight termination (not simulated: it lands), 5 Land. Once per
        breach: flying back inside re-arms it."""
        if self.fence.empty or not self.armed or self.landed:
            return
        b = self.body
        if self.fence.inside(b.x, b.y):
            self.fence_breached = False
            return
        if self.fence_breached:
            return
        self.fence_breached = True
        action = int(self.params["GF_ACTION"])
        if action <= 0:
            return
        self.status(mavlink.MAV_SEVERITY_CRITICAL, "Geofence: approaching or outside geofence")
        target = {2: HOLD, 3: RTL, 4: LAND, 5: LAND}.get(action)
        if target is not None:
            self.status(mavlink.MAV_SEVERITY_CRITICAL, "Failsafe activated")
            self._enter(target)

    def gcs_heartbeat(self) -> None:
        self._last_gcs_heartbeat = self.t
        if self.link_lost:
            self.link_lost = False
            self.status(mavlink.MAV_SEVERITY_INFO, "Data link regained")

    def _link_loss_failsafe(self) -> None:
        """PX4's NAV_DLL_ACT: no GCS heartbeat for COM_DL_LOSS_T (vehicle) seconds.

        Off by default, as in PX4. The timeout is in vehicle time, so at --speed N a
        ground station's 1 Hz heartbeat arrives every N vehicle seconds: keep
        COM_DL_LOSS_T well above N when enabling it."""
        action = int(self.params["NAV_DLL_ACT"])
        last = self._last_gcs_heartbeat
        if action <= 0 or last is None or self.link_lost or not self.armed or self.landed:
            return
        if self.t - last > self.params["COM_DL_LOSS_T"]:
            self.link_lost = True
            target = {1: HOLD, 2: RTL, 3: LAND}.get(action)
            name = MODE_NAMES[target] if target else "warning only"
            self.status(mavlink.MAV_SEVERITY_CRITICAL, f"Connection to ground station lost: {name}")
            if target is not None:
                self._enter(target)

    def sensor_failed(self, sensor: str) -> None:
        """PX4's reaction to a sensor lost in flight: without GPS there is no position to
        hold or fly to, so it lands (the default of COM_POSCTL_NAVL with no RC); a lost
        battery monitor is only reported."""
        if self.t <= 0.0:
            return  # failed from boot: the pre-arm checks speak for it
        if sensor == "gps":
            self.status(mavlink.MAV_SEVERITY_CRITICAL, "Failsafe: no global position, landing")
            if self.armed and not self.landed:
                self._enter(LAND)
        elif sensor == "battery":
            self.status(mavlink.MAV_SEVERITY_CRITICAL, "Battery monitor lost")

    # -- mode entry ----------------------------------------------------------------------
    def _enter(self, mode: tuple[int, int]) -> None:
        b = self.body
        self.mode = mode
        self.tasks.clear()
        if not self.armed or self.landed:
            return
        lim = self._limits()
        if mode in (HOLD, POSCTL):
            brake = nav.brake_leg(b, lim)
            self.tasks.extend([brake, nav.Hold(brake.b, b.yaw)])
        elif mode == LAND:
            brake = nav.brake_leg(b, lim)
            self.tasks.extend([brake, self._descend(brake.b[0], brake.b[1])])
        elif mode == RTL:
            self.tasks.extend(self._rtl_tasks())

    def _start_mission(self) -> None:
        self.tasks.clear()
        if self.mission_done or self.mission_index >= len(self.missions.items):
            self.mission_index = 0
            self.mission_done = False
        self._item_tasks_built = False
        self.status(mavlink.MAV_SEVERITY_INFO, "Executing Mission")

    def _limits(self) -> nav.Limits:
        """PX4's trajectory constraints from the parameters (FlightTaskAuto::_updateTrajConstraints)."""
        p = self.params
        v_xy = self.mission_speed if (self.mode == MISSION and self.mission_speed) else p["MPC_XY_CRUISE"]
        return nav.Limits(min(v_xy, p["MPC_XY_VEL_MAX"]), p["MPC_Z_V_AUTO_UP"], p["MPC_Z_VEL_MAX_DN"],
                          p["MPC_ACC_HOR"], jerk=p["MPC_JERK_AUTO"], a_up=p["MPC_ACC_UP_MAX"],
                          corner_accel=p["MPC_XY_TRAJ_P"] * p["MPC_ACC_HOR"], v_takeoff=p["MPC_TKO_SPEED"],
                          takeoff_slow_alt=p["MPC_LAND_ALT1"], takeoff_ramp_s=p["MPC_TKO_RAMP_T"],
                          alt_accept=p["NAV_MC_ALT_RAD"], xy_err_max=p["MPC_XY_ERR_MAX"])

    def _climb(self, start: tuple[float, float, float], alt: float, accept_radius: float) -> list[nav.Task]:
        """A take-off from the ground: PX4's spool-up wait (COM_SPOOLUP_TIME) when it starts
        on the ground, then the climb (at MPC_TKO_SPEED below MPC_LAND_ALT1)."""
        b = self.body
        tasks: list[nav.Task] = []
        if self.landed and self.params["COM_SPOOLUP_TIME"] > 0:
            tasks.append(nav.Hold(start, b.yaw, self.params["COM_SPOOLUP_TIME"]))
        tasks.append(nav.Leg(start, (start[0], start[1], alt), self._limits(), accept_radius=accept_radius,
                             yaw=b.yaw, takeoff=self.landed))
        return tasks

    def _descend(self, x: float, y: float) -> nav.Descend:
        p = self.params
        return nav.Descend(x, y, self.body.yaw, p["MPC_Z_VEL_MAX_DN"], p["MPC_LAND_SPEED"], p["MPC_LAND_ALT2"],
                           p["MPC_LAND_ALT1"])

    def _rtl_tasks(self) -> list[nav.Task]:
        b, p, lim = self.body, self.params, self._limits()
        brake = nav.brake_leg(b, lim)
        tasks: list[nav.Task] = [brake]
        x, y, z = brake.b
        return_alt = max(z, p["RTL_RETURN_ALT"])
        if return_alt > z + 0.1:
            tasks.append(nav.Leg((x, y, z), (x, y, return_alt), lim, accept_radius=nav.UNTIL_SETPOINT_M, yaw=b.yaw))
        tasks.append(nav.Leg((x, y, return_alt), (0.0, 0.0, return_alt), lim, accept_radius=p["NAV_ACC_RAD"]))
        descend_to = min(return_alt, p["RTL_DESCEND_ALT"])
        if descend_to < return_alt - 0.1:
            tasks.append(nav.Leg((0.0, 0.0, return_alt), (0.0, 0.0, descend_to), lim, accept_radius=nav.UNTIL_SETPOINT_M))
        tasks.append(self._descend(0.0, 0.0))
        return tasks

    # -- mission items -> tasks ------------------------------------------------------------
    def _item_target(self, item: MissionItem) -> tuple[float, float, float]:
        b = self.body
        if item.has_position:
            x, y, _ = self.home.to_local(item.lat_deg, item.lon_deg, self.home.alt_m)
        else:
            x, y = b.x, b.y
        z = item.z if item.frame in RELATIVE_FRAMES else item.z - self.home.alt_m
        return x, y, z

    def _accept_radius(self, item: MissionItem) -> float:
        if item.command == mavlink.MAV_CMD_NAV_WAYPOINT and item.param2 > 0:
            return item.param2
        return self.params["NAV_ACC_RAD"]

    def _next_nav(self, start: int) -> MissionItem | None:
        for item in self.missions.items[start:]:
            if item.is_nav:
                return item
        return None

    def _build_item_tasks(self, carry: nav.Carry | None = None) -> None:
        """Tasks for the current mission item; DO items are applied on the way. `carry`: the
        trajectory the waypoint switch hands on (the finished leg's)."""
        items = self.missions.items
        b = self.body
        while self.mission_index < len(items) and not items[self.mission_index].is_nav:
            item = items[self.mission_index]
            if item.command == mavlink.MAV_CMD_DO_CHANGE_SPEED and item.param2 > 0:
                self.mission_speed = min(item.param2, self.v_max)
            self.reached.append(item.seq)  # PX4 reports a DO item reached when it is applied
            self.mission_index += 1
        if self.mission_index >= len(items):
            self._finish_mission()
            return
        item = items[self.mission_index]
        start = self._setpoint_position()
        cmd = item.command
        lim = self._limits()
        if self.landed and cmd not in (mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_CMD_NAV_LAND):
            # PX4 takes off to the first waypoint's altitude before flying to it.
            alt = max(self._item_target(item)[2], self.params["MIS_TAKEOFF_ALT"])
            self.tasks.extend(self._climb(start, alt, nav.UNTIL_SETPOINT_M))
            start = (b.x, b.y, alt)
        if cmd == mavlink.MAV_CMD_NAV_TAKEOFF:
            x, y, z = self._item_target(item)
            z = max(z, self.params["MIS_TAKEOFF_ALT"])
            if self.landed:
                self.status(mavlink.MAV_SEVERITY_INFO, f"Climb to {z:.1f} meters above home")  # as PX4
            self.tasks.extend(self._climb(start, z, self._accept_radius(item)))
        elif cmd == mavlink.MAV_CMD_NAV_WAYPOINT:
            target = self._item_target(item)
            hold_s = _seconds(item.param1)
            v_end = 0.0
            nxt = self._next_nav(self.mission_index + 1)
            if hold_s == 0 and nxt is not None and nxt.command == mavlink.MAV_CMD_NAV_WAYPOINT:
                after = self._item_target(nxt)
                turn = _turn_angle(start, target, after)
                v_end = nav.corner_speed(lim.v_xy, lim.corner_accel or lim.a_max, self._accept_radius(item), turn)
                # PX4 caps it by the speed from which it could stop on the next leg
                # (computeXYSpeedFromWaypoints).
                v_end = min(v_end, nav.brake_speed(math.dist(target, after), 0.0, lim.a_max, lim.jerk))
            # Past a waypoint PX4's trajectory goes on from its own state, each axis smoothed on
            # its own (nav.Leg's carry); a leg started otherwise (a mission begun in flight)
            # starts from the vehicle's velocity projected on it.
            dx, dy = target[0] - start[0], target[1] - start[1]
            d = math.hypot(dx, dy)
            v_start = max((b.vx * dx + b.vy * dy) / d, 0.0) if (d > 1e-6 and not self.landed) else 0.0
            leg = nav.Leg(start, target, lim, v_start=min(v_start, lim.v_xy), v_end=v_end,
                          accept_radius=self._accept_radius(item), carry=None if self.landed else carry)
            self.tasks.append(leg)
            if hold_s > 0:
                self.tasks.append(nav.Hold(target, leg.yaw if leg.yaw is not None else b.yaw, hold_s))
        elif cmd in (mavlink.MAV_CMD_NAV_LOITER_UNLIM, mavlink.MAV_CMD_NAV_LOITER_TIME):
            target = self._item_target(item)
            leg = nav.Leg(start, target, lim, accept_radius=self.params["NAV_ACC_RAD"])
            duration = None if cmd == mavlink.MAV_CMD_NAV_LOITER_UNLIM else _seconds(item.param1)
            self.tasks.extend([leg, nav.Hold(target, b.yaw, duration)])
        elif cmd == mavlink.MAV_CMD_NAV_LAND:
            x, y, _ = self._item_target(item)
            # PX4 descends at once when it is within the acceptance radius of the land point
            # (its land setpoint holds x, y there); farther away it flies there first.
            if item.has_position and math.hypot(x - b.x, y - b.y) > self.params["NAV_ACC_RAD"]:
                self.tasks.append(nav.Leg(start, (x, y, start[2]), lim, accept_radius=self.params["NAV_ACC_RAD"]))
            else:
                x, y = start[0], start[1]
            self.tasks.append(self._descend(x, y))
        elif cmd == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            self.tasks.extend(self._rtl_tasks())
        self._item_tasks_built = True

    def _setpoint_position(self) -> tuple[float, float, float]:
        sp, b = self._setpoint, self.body
        if self.landed or sp.idle or sp.z_velocity_only:
            return (b.x, b.y, b.z)
        return (sp.x, sp.y, sp.z)

    def _finish_mission(self) -> None:
        """PX4 stays in Mission mode and holds at the last item (or sits landed)."""
        self.mission_done = True
        self.mission_index = len(self.missions.items)
        self._item_tasks_built = False
        self.tasks.clear()
        if self.landed:
            self.status(mavlink.MAV_SEVERITY_INFO, "Mission finished, landed")
        else:
            self.status(mavlink.MAV_SEVERITY_INFO, "Mission finished, loitering")
            brake = nav.brake_leg(self.body, self._limits())
            self.tasks.extend([brake, nav.Hold(brake.b, self.body.yaw)])

    def _item_complete(self) -> None:
        item = self.missions.items[self.mission_index]
        if item.command != mavlink.MAV_CMD_NAV_TAKEOFF:  # PX4 sends no MISSION_ITEM_REACHED for it
            self.reached.append(item.seq)
        if item.command == mavlink.MAV_CMD_NAV_LAND or (
                item.command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH and self.landed):
            self.mission_index += 1
            self._finish_mission()
            return
        self.mission_index += 1
        self._item_tasks_built = False

    # -- the 100 Hz step ---------------------------------------------------------------------
    def step(self, dt: float) -> Setpoint:
        self.t += dt
        if self._fence_check_at is not None and self.t >= self._fence_check_at:
            self._fence_check_at = None
            self._check_mission_against_fence()
        self._detect_landing(dt)
        self._battery_failsafe()
        self._link_loss_failsafe()
        self._geofence_breach()
        b = self.body
        if not self.armed:
            self._setpoint = Setpoint(idle=True)
            return self._setpoint
        if self.mode == MISSION and not self.mission_done and not self.tasks and not self._item_tasks_built:
            self._build_item_tasks()
        while self.tasks and self.tasks[0].done:
            self._task_done()
        if not self.tasks:
            if self.landed:
                self._setpoint = Setpoint(b.x, b.y, 0.0, yaw=b.yaw, idle=True)
                self._preflight_disarm()
                return self._setpoint
            if self.mode == MISSION and not self.mission_done and not self._item_tasks_built:
                self._build_item_tasks()
            if not self.tasks:
                self.tasks.append(nav.Hold(self._setpoint_position(), b.yaw))
        task = self.tasks[0]
        sp = task.setpoint(b, dt)
        if self.landed and isinstance(task, nav.Descend):
            sp = Setpoint(b.x, b.y, 0.0, yaw=b.yaw, idle=True)
        self._setpoint = sp
        return sp

    def _task_done(self) -> None:
        finished = self.tasks.popleft()
        if self.mode == MISSION and not self.tasks and self._item_tasks_built and not self.mission_done:
            carry = finished.carry() if isinstance(finished, nav.Leg) else None
            self._item_complete()
            if not self.mission_done:
                self._build_item_tasks(carry)
        elif self.mode == TAKEOFF and not self.tasks:
            # PX4 (navigator takeoff.cpp) then loiters at the take-off altitude, not where the
            # climb was accepted (within NAV_MC_ALT_RAD of it)
            self.mode = HOLD
            target = finished.b if isinstance(finished, nav.Leg) else self._setpoint_position()
            self.tasks.append(nav.Hold(target, self.body.yaw))

    def _preflight_disarm(self) -> None:
        limit = self.params["COM_DISARM_PRFLT"]
        if limit > 0 and self.t - self._armed_at > limit and self.landed_state == LANDED_ON_GROUND:
            self.disarm(reason="Disarmed: no takeoff")

    def _detect_landing(self, dt: float) -> None:
        b = self.body
        if self.landed:
            if self.armed and b.z > TAKEOFF_DETECT_M:
                self.landed = False
                self.landed_state = LANDED_TAKEOFF if self.mode in (TAKEOFF, MISSION) else LANDED_IN_AIR
                self._land_timer = 0.0
                self._touchdown_age = None
                self.status(mavlink.MAV_SEVERITY_INFO, "Takeoff detected")
            elif not self.armed:
                self.landed_state = LANDED_ON_GROUND
            elif self._touchdown_age is not None:
                self._touchdown_age += dt
                delay = self.params["COM_DISARM_LAND"]
                if delay > 0 and self._touchdown_age >= delay:
                    self._touchdown_age = None
                    self.tasks.clear()
                    self.disarm(reason="Disarmed by landing")
            return
        if self.landed_state == LANDED_TAKEOFF and b.z > 1.5:
            self.landed_state = LANDED_IN_AIR
        descending = bool(self.tasks) and isinstance(self.tasks[0], nav.Descend)
        if descending:
            self.landed_state = LANDED_LANDING
        weight = b.mass * G
        if b.on_ground and abs(b.vz) < 0.3 and self.controller.thrust_cmd_n < 0.9 * weight:
            self._land_timer += dt
            if self._land_timer >= self.params["LNDMC_TRIG_TIME"]:
                self.landed = True
                self.landed_state = LANDED_ON_GROUND
                self._touchdown_age = 0.0
                self._armed_at = self.t
                self.status(mavlink.MAV_SEVERITY_INFO, "Landing detected")
                if self.mode == MISSION and not self.mission_done:
                    self._item_complete_after_landing()
                self.tasks.clear()
                self.tasks.append(self._descend(b.x, b.y))  # sits idle on the ground until disarmed
        else:
            self._land_timer = 0.0

    def _item_complete_after_landing(self) -> None:
        if self.mission_index < len(self.missions.items):
            item = self.missions.items[self.mission_index]
            if item.command in (mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH):
                self.reached.append(item.seq)
                self.mission_index += 1
                self._finish_mission()

    def _battery_failsafe(self) -> None:
        if not self.armed or self.landed:
            return
        r, p = self.battery_remaining, self.params
        action = int(p["COM_LOW_BAT_ACT"])
        if r <= p["BAT_EMERGEN_THR"] and self.battery_warning < WARN_EMERGENCY:
            self.battery_warning = WARN_EMERGENCY
            if action in (2, 3):
                self.status(mavlink.MAV_SEVERITY_EMERGENCY, "Emergency battery level! Landing")
                self._enter(LAND)
            else:
                self.status(mavlink.MAV_SEVERITY_EMERGENCY, "Emergency battery level! Land now")
        elif r <= p["BAT_CRIT_THR"] and self.battery_warning < WARN_CRITICAL:
            self.battery_warning = WARN_CRITICAL
            if action in (1, 3):
                self.status(mavlink.MAV_SEVERITY_CRITICAL, "Critical battery level! Executing RTL")
                self._enter(RTL)
            elif action == 2:
                self.status(mavlink.MAV_SEVERITY_CRITICAL, "Critical battery level! Landing")
                self._enter(LAND)
            else:
                self.status(mavlink.MAV_SEVERITY_CRITICAL, "Critical battery level! Return advised")
        elif r <= p["BAT_LOW_THR"] and self.battery_warning < WARN_LOW:
            self.battery_warning = WARN_LOW
            self.status(mavlink.MAV_SEVERITY_WARNING, "Low battery level! Return advised")


def _seconds(value: float) -> float:
    """A time parameter of a mission item; NaN or negative (not set) is 0."""
    return value if math.isfinite(value) and value > 0 else 0.0


def _turn_angle(a: tuple[float, float, float], b: tuple[float, float, float],
                c: tuple[float, float, float]) -> float:
    """Angle between legs a->b and b->c (0 = straight on)."""
    ux, uy, uz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    vx, vy, vz = c[0] - b[0], c[1] - b[1], c[2] - b[2]
    nu = math.sqrt(ux * ux + uy * uy + uz * uz)
    nv = math.sqrt(vx * vx + vy * vy + vz * vz)
    if nu < 1e-6 or nv < 1e-6:
        return math.pi
    cos = (ux * vx + uy * vy + uz * vz) / (nu * nv)
    return math.acos(max(-1.0, min(1.0, cos)))
