"""`eepp fly`: upload a mission, fly it with live battery estimation, record it, summarise.

    eepp fly mission.plan --connect udpin://0.0.0.0:14540
    eepp fly --map planner/data/maps/demo.geojson --from LAT,LON --to LAT,LON --route eepp
    eepp fly mission.txt --speed 10 --json     # on the built-in vehicle, 10x real time

The geofence goes up first (read back and verified): with --map the map's (boundary
inclusion, buffered obstacles exclusion), with a .plan the plan's own geoFence (a mission
file and --map cannot be given together, so there is never a choice between them); a WPL
file has none. A vehicle that refuses it is not flown unless --no-fence. A mission leg that
crosses the fence is refused before anything goes up, unless --override-fence.
"""

from __future__ import annotations

import argparse
import asyncio
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

from gcs.cli import latlon_type
from gcs.errors import UserError
from gcs.output import format_table, print_json

EXIT_INTERRUPTED = 130


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "fly",
        help="upload and fly a mission with live SOC/SOP, recording it",
        description="Upload a mission (a file, or a route planned on a map), verify it, arm, "
        "fly it with a live status line, land, and print a summary. Every MAVLink frame is "
        "recorded as a .tlog (+ sidecar .json) and the flight goes into the logbook. Without "
        "--connect the built-in simulated vehicle is started at the mission's home. Ctrl-C "
        "asks the vehicle to hold, then flies it home by the planned way (its RTL if it refuses).",
    )
    p.add_argument("mission", nargs="?", help="mission file: QGC WPL 110 (.txt/.waypoints) or .plan")
    p.add_argument("--map", help="obstacle map (GeoJSON, KML, image) to plan a route on")
    p.add_argument("--from", dest="start", type=latlon_type(), metavar="LAT,LON", help="takeoff point (with --map)")
    p.add_argument("--to", dest="goal", type=latlon_type(), metavar="LAT,LON", help="landing point (with --map)")
    p.add_argument("--route", choices=("spp", "eepp"), default="eepp", help="which route to fly")
    p.add_argument("--connect", metavar="URL", help="vehicle URL, e.g. udpin://0.0.0.0:14540")
    p.add_argument("--speed", type=float, default=1.0,
                   help="built-in vehicle only: simulation speed factor (default 1)")  # fmt: skip
    p.add_argument("--profile", help="vehicle profile TOML (default: the F450 profile)")
    p.add_argument("--record-dir", help="folder for the recording (default: per-user data dir)")
    p.add_argument("--pack", metavar="NAME",
                   help="the physical pack that flies, for the logbook (see docs/logbook.md)")
    p.add_argument("--logbook", metavar="PATH",
                   help="logbook the flight goes into (default: the per-user one)")
    p.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for the vehicle")
    p.add_argument("--sitl-arg", action="append", default=[], metavar="ARG",
                   help="extra argument for the built-in vehicle (repeatable)")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--reserve", type=float, default=20.0, metavar="PCT",
                   help="go / no-go: energy kept in reserve, %% of the usable energy (default 20)")
    p.add_argument("--wind", metavar="SPEED[,FROM_DEG]",
                   help="go / no-go and point of no return: wind in m/s, from FROM_DEG (default: calm)")
    p.add_argument("--override-no-go", action="store_true",
                   help="arm even when the go / no-go says the pack cannot fly the mission with the reserve")
    p.add_argument("--no-fence", action="store_true",
                   help="do not upload a geofence before the mission (the map's with --map: "
                   "boundary inclusion, buffered obstacles exclusion; a .plan's geoFence)")
    p.add_argument("--override-fence", action="store_true",
                   help="upload a mission even when one of its legs crosses the geofence "
                   "(the vehicle flies it until the breach, then takes its GF_ACTION)")
    p.add_argument("--auto-return", action="store_true",
                   help="at the point of no return, return home (RTL)")
    p.set_defaults(func=run)


def _latlon(value: tuple[float, float] | None, option: str) -> tuple[float, float]:
    if value is None:  # parsed and range-checked by gcs.cli.latlon_type
        raise UserError(f"{option} LAT,LON is needed with --map")
    return value


def load_mission(args: argparse.Namespace, profile: Any) -> tuple[Any, dict[str, Any], dict[str, Any] | None]:
    """The mission to fly, the planner's whole-mission prediction for it, and the map it
    was planned on (`gcs.logs.sidecar.map_note`; None for a mission file)."""
    mission, prediction, planned_on, _ = load_flight(args, profile)
    return mission, prediction, planned_on


def load_flight(args: argparse.Namespace, profile: Any) -> tuple[Any, dict[str, Any], dict[str, Any] | None, Any]:
    """`load_mission`, and the geofence items to upload before it (`planner.fence`): the
    map's boundary and buffered obstacles of a planned route, None for a mission file or
    with --no-fence."""
    if (args.mission is None) == (args.map is None):
        raise UserError("give either a MISSION_FILE or --map MAP --from LAT,LON --to LAT,LON")
    if args.mission is not None:
        from planner.formats import read_mission

        path = Path(args.mission)
        if not path.is_file():
            raise UserError(f"{path}: no such mission file")
        mission = read_mission(path)
        if not mission.items:
            raise UserError(f"{path}: the mission has no items")
        return mission, _predict(mission, profile), None, _file_fence(path, args)
    from gcs.logs.sidecar import map_note
    from planner.maps import load_map
    from planner.mission import Mission
    from planner.plan import plan_routes

    obstacle_map = load_map(args.map)
    result = plan_routes(obstacle_map, _latlon(args.start, "--from"),
                         _latlon(args.goal, "--to"), profile)  # fmt: skip
    from gcs.planning import mission_prediction

    route = result.eepp if args.route == "eepp" else result.spp
    mission = Mission.from_route(route, profile)
    prediction = mission_prediction(route, f"planned {args.route} route, whole mission")
    fence = None
    if not getattr(args, "no_fence", False):  # callers that build their own args may lack it
        from planner.fence import plan_fence_or_why

        planned, why = plan_fence_or_why(result)
        if planned is None:  # more vertices than the vehicle stores
            raise UserError(f"{args.map}: {why}")
        fence = planned.items()
    return mission, prediction, map_note(obstacle_map), fence


def _file_fence(path: Path, args: argparse.Namespace) -> Any:
    """The fence items of a .plan's geoFence (None: a WPL file, a plan without one, or
    --no-fence)."""
    if path.suffix.lower() != ".plan" or getattr(args, "no_fence", False):
        return None
    from planner.formats import read_plan_fence

    fence = read_plan_fence(path)
    return None if fence is None else fence.items()


def _predict(mission: Any, profile: Any) -> dict[str, Any]:
    """The whole mission file's prediction (climb, items, descent), as a planned route's."""
    from gcs.live.remaining import remaining_mission

    r = remaining_mission(mission, 0, None, profile)
    return {"source": "planner.predict over the mission file, whole mission (physics)",
            "mission_energy_wh": r.energy_needed_j / 3600.0,
            "mission_time_s": r.time_needed_s}  # fmt: skip


def _decision(args: argparse.Namespace, mission: Any, profile: Any, planned_on: dict[str, Any] | None) -> Any:
    """gcs.decision for this flight: go / no-go before arming, the point of no return."""
    from battery.pack import PackSpec
    from gcs.decision.go import check_reserve
    from gcs.decision.live import FlightDecision
    from gcs.decision.needed import CALM, parse_wind
    from gcs.decision.replay import map_from_sidecar

    wind = parse_wind(args.wind) if args.wind else CALM
    obstacle_map = map_from_sidecar({"map": planned_on}) if planned_on is not None else None
    return FlightDecision(mission, profile, PackSpec.from_profile_section(profile.pack), obstacle_map,
                          wind, check_reserve(args.reserve))


def _check_options(args: argparse.Namespace) -> None:
    if not args.speed > 0:
        raise UserError(f"--speed {args.speed:g}: must be a positive factor")
    if args.connect is not None and (args.speed != 1.0 or args.sitl_arg):
        raise UserError("--speed and --sitl-arg are for the built-in vehicle: drop them with --connect")
    if not args.timeout > 0:
        raise UserError(f"--timeout {args.timeout:g}: must be a positive number of seconds")
    if args.logbook is not None and Path(args.logbook).is_dir():  # said now, not after the flight
        raise UserError(f"--logbook {args.logbook}: is a folder; give a file (e.g. "
                        f"{Path(args.logbook) / 'logbook.sqlite'})")


class _Console:
    """The live status line on stderr (redrawn in place on a terminal) and messages above it."""

    def __init__(self) -> None:
        self.tty = sys.stderr.isatty()
        self._last = 0.0
        self._shown = ""

    def status(self, picture: Any) -> None:
        from gcs.live.state import status_line

        now = time.monotonic()
        if now - self._last < (0.2 if self.tty else 2.0):
            return
        self._last = now
        line = status_line(picture)
        if self.tty:
            sys.stderr.write("\r" + line[:160].ljust(len(self._shown)))
            self._shown = line[:160]
        else:
            sys.stderr.write(line + "\n")
        sys.stderr.flush()

    def message(self, text: str) -> None:
        if self.tty and self._shown:
            sys.stderr.write("\r" + " " * len(self._shown) + "\r")
            self._shown = ""
        sys.stderr.write(f"eepp: {text}\n")
        sys.stderr.flush()


async def fly(args: argparse.Namespace) -> tuple[dict[str, Any], int]:
    from gcs.link.builtin import BuiltinVehicle
    from gcs.live.driver import FlightDriver
    from planner.profile import load_profile

    _check_options(args)
    profile = load_profile(args.profile)
    mission, prediction, planned_on, fence = load_flight(args, profile)
    decision = _decision(args, mission, profile, planned_on)
    console = _Console()
    vehicle = None
    driver: FlightDriver | None = None
    summary: dict[str, Any] = {}
    code = 1
    try:
        url = args.connect
        if url is None:
            home = (mission.home_lat, mission.home_lon, mission.home_alt_m)
            vehicle = BuiltinVehicle(home, speed=args.speed, extra_args=args.sitl_arg).start()
            await asyncio.to_thread(vehicle.wait_ready)
            url = vehicle.url
            console.message(f"started the built-in vehicle (speed {args.speed:g}x) on {url}")
        driver = FlightDriver(profile=profile, record_dir=args.record_dir, app_version="eepp fly",
                              logbook=args.logbook, pack=args.pack,
                              on_message=console.message, on_status=console.status,
                              vehicle_alive=vehicle.check_alive if vehicle else None)
        driver.decision = decision
        driver.fence = fence
        driver.override_no_go, driver.auto_return = args.override_no_go, args.auto_return
        driver.override_fence = getattr(args, "override_fence", False)
        try:
            info = await driver.connect(url, timeout_s=args.timeout)
        except UserError:
            if vehicle is not None:
                vehicle.check_alive()
            raise
        console.message(f"connected to {info.autopilot} {info.vehicle_type} (system {info.system_id})")
        if planned_on is not None:
            driver.note("map", planned_on)
        loop = asyncio.get_running_loop()
        loop.add_signal_handler(signal.SIGINT, driver.interrupt)
        try:
            summary = await driver.run(mission, prediction)
        finally:
            loop.remove_signal_handler(signal.SIGINT)
        if driver.interrupts:
            code = EXIT_INTERRUPTED
        elif summary.get("outcome") == "completed":
            code = 0
        summary["predicted_mission_energy_wh"] = prediction["mission_energy_wh"]
        summary["predicted_mission_time_s"] = prediction["mission_time_s"]
        summary["prediction_source"] = prediction["source"]
        summary["url"] = url
        summary["decision"] = decision.summary()
    finally:
        if driver is not None:
            recording, recorder = driver.recording_path, driver.recorder
            if recording is not None and recorder is not None:
                summary["recording"] = str(recording)
                summary["sidecar"] = str(recording.with_suffix(".json"))
            await driver.close(summary)
            if recording is not None and recorder is not None:
                # counted once the link is closed: frames arrive until then, all recorded
                summary["frames_recorded"] = recorder.frames_written
        if vehicle is not None:
            vehicle.stop()
    return summary, code


def run(args: argparse.Namespace) -> int:
    # In the air Ctrl-C is always ours (hold, then return): the wait for a vehicle takes it
    # too, even from a parent that started us with SIGINT ignored (a background job, a test
    # runner's worker), where asyncio would leave it ignored and the wait ran to its timeout
    if threading.current_thread() is threading.main_thread():  # signals are the main thread's
        signal.signal(signal.SIGINT, signal.default_int_handler)
    summary, code = asyncio.run(fly(args))
    if args.json:
        print_json(summary)
    else:
        rows = [(k, _cell(v)) for k, v in summary.items() if not isinstance(v, (list, dict))]
        print(format_table(["figure", "value"], rows))
    return code


def _cell(v: Any) -> Any:
    return "-" if v is None else v
