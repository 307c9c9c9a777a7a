"""Command line of the simulated vehicle (`python -m sitl`, `eepp sitl`)."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Sequence
from typing import Any, NoReturn

from planner.errors import PlanError
from planner.geo import NUMBER_LIST_PATTERN, parse_latlon
from sitl.powertrain import BATTERY_MODELS

DEFAULT_HOME = (47.397742, 8.545594, 488.0)  # PX4 SITL's default home (Zurich)
DEFAULT_CONNECT = "udpout://127.0.0.1:14540"
SENSORS = ("gps", "battery", "current", "cells")


class OptionError(ValueError):
    """A bad command-line value; the message names the option."""


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        # "--home -33.86,151.2,20": a list of numbers is a value, not an option
        self._negative_number_matcher = NUMBER_LIST_PATTERN

    def error(self, message: str) -> NoReturn:  # one line, not usage + message
        raise OptionError(message)


def _probability(name: str) -> Callable[[str], float]:
    def parse(text: str) -> float:
        v = _float(name, text)
        if not 0.0 <= v <= 1.0:
            raise argparse.ArgumentTypeError(f"{name} must be in [0, 1], got {text}")
        return v
    return parse


def _float(name: str, text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{name}: '{text}' is not a number") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{name}: '{text}' must be finite")
    return v


def _non_negative(name: str) -> Callable[[str], float]:
    def parse(text: str) -> float:
        v = _float(name, text)
        if v < 0:
            raise argparse.ArgumentTypeError(f"{name} must be >= 0, got {text}")
        return v
    return parse


def _home(text: str) -> tuple[float, float, float]:
    # planner's one coordinate parser: its range checks keep the altitude inside what the
    # MAVLink position fields can carry (1e9 m overflowed GPS_RAW_INT after "ready").
    try:
        # with_alt=True gives three numbers; parse_latlon's union return type cannot say so
        return parse_latlon(text, with_alt=True)  # type: ignore[return-value]
    except PlanError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _speed(text: str) -> float:
    if text == "max":
        return math.inf
    v = _float("--speed", text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"--speed must be > 0 (or 'max'), got {text}")
    return v


def _wind(text: str) -> tuple[float, float]:
    parts = text.split(",")
    if len(parts) > 2:
        raise argparse.ArgumentTypeError(f"--wind '{text}': expected SPEED[,FROM_DEG]")
    speed = _float("--wind", parts[0])
    if speed < 0:
        raise argparse.ArgumentTypeError("--wind speed must be >= 0")
    return speed, _float("--wind", parts[1]) if len(parts) == 2 else 0.0


def _weak_cell(text: str) -> tuple[int, float, float]:
    parts = text.split(":")
    try:
        index = int(parts[0])
    except ValueError:
        raise argparse.ArgumentTypeError(f"--weak-cell '{text}': cell index must be an integer") from None
    cap = _float("--weak-cell", parts[1]) if len(parts) > 1 else 0.8
    res = _float("--weak-cell", parts[2]) if len(parts) > 2 else 1.5
    if len(parts) > 3 or cap <= 0 or res <= 0:
        raise argparse.ArgumentTypeError(f"--weak-cell '{text}': expected I[:CAPACITY_FACTOR[:RESISTANCE_FACTOR]]")
    return index, cap, res


def _param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"--param '{text}': expected NAME=VALUE")
    return name, _float("--param", value)


def _sensor(text: str) -> tuple[str, float]:
    """NAME (failed from boot) or NAME@T (fails at vehicle time T seconds)."""
    name, sep, when = text.partition("@")
    if name not in SENSORS:
        raise argparse.ArgumentTypeError(f"--fail-sensor '{text}': NAME[@T] with NAME one of {', '.join(SENSORS)}")
    t = _float("--fail-sensor", when) if sep else 0.0
    if t < 0:
        raise argparse.ArgumentTypeError(f"--fail-sensor '{text}': T must be >= 0")
    return name, t


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m sitl", description="The built-in simulated vehicle: a PX4-like quadrotor "
                "with a per-cell battery pack, speaking MAVLink 2 over UDP.")
    p.add_argument("--home", type=_home, default=DEFAULT_HOME, metavar="LAT,LON,ALT",
                   help="home / takeoff point, degrees and metres AMSL (default PX4's Zurich home)")
    p.add_argument("--speed", type=_speed, default=1.0, metavar="N",
                   help="simulation speed factor (vehicle seconds per wall second), or 'max'")
    p.add_argument("--profile", metavar="FILE", help="vehicle profile TOML (default: the F450 profile)")
    p.add_argument("--connect", action="append", metavar="URL",
                   help=f"udpout://HOST:PORT to send to, udpin://HOST:PORT to listen on; repeatable "
                   f"(default {DEFAULT_CONNECT})")
    p.add_argument("--seed", type=int, default=0, help="seed of every random stream (default 0)")
    p.add_argument("--battery", choices=BATTERY_MODELS, default="model",
                   help="model: the per-cell pack; px4sitl: what PX4 SITL reports (no current, pack voltage)")
    p.add_argument("--battery-rate", type=_non_negative("--battery-rate"), metavar="HZ",
                   help="BATTERY_STATUS rate in vehicle time (default 5, px4sitl 0.5; at most 50)")
    p.add_argument("--truth", metavar="FILE", help="write ground truth CSV here")
    p.add_argument("--wind", type=_wind, default=(0.0, 0.0), metavar="SPEED[,FROM_DEG]",
                   help="mean wind (m/s, from-direction clockwise from north) with gusts")
    p.add_argument("--weak-cell", type=_weak_cell, metavar="I[:CAP[:R]]",
                   help="weaken cell I (capacity x CAP, default 0.8; resistance x R, default 1.5)")
    p.add_argument("--initial-soc", type=_probability("--initial-soc"), default=1.0, metavar="Z",
                   help="state of charge of the pack at boot, 0..1")
    p.add_argument("--noise", default="", metavar="NAME=V,...",
                   help="sensor noise: cell_v, current_a, current_bias_a, gps_m")
    p.add_argument("--param", type=_param, action="append", default=[], metavar="NAME=VALUE",
                   help="set a vehicle parameter at boot (e.g. COM_LOW_BAT_ACT=0)")
    p.add_argument("--loss", type=_probability("--loss"), default=0.0, metavar="P", help="packet loss, each way")
    p.add_argument("--duplicate", type=_probability("--duplicate"), default=0.0, metavar="P")
    p.add_argument("--reorder", type=_probability("--reorder"), default=0.0, metavar="P")
    p.add_argument("--latency", type=_non_negative("--latency"), default=0.0, metavar="MS",
                   help="one-way latency, wall milliseconds")
    p.add_argument("--deny-command", type=int, action="append", default=[], metavar="ID",
                   help="answer this MAV_CMD with MAV_RESULT_DENIED")
    p.add_argument("--ignore-command", type=int, action="append", default=[], metavar="ID",
                   help="never answer this MAV_CMD")
    p.add_argument("--drop-link-at", type=_non_negative("--drop-link-at"), metavar="T",
                   help="vehicle time (s) at which the link goes down")
    p.add_argument("--drop-link-for", type=_non_negative("--drop-link-for"), default=10.0, metavar="N",
                   help="how long the link stays down, vehicle seconds (default 10)")
    p.add_argument("--forget-mission", type=int, default=0, metavar="N",
                   help="empty the mission store right after ACCEPTING each of the first N mission "
                   "uploads (PX4 SITL did so under load: its read-back held 0 items)")
    p.add_argument("--fail-sensor", type=_sensor, action="append", default=[], metavar="NAME[@T]",
                   help=f"a sensor that fails at boot or at vehicle time T: {', '.join(SENSORS)}")
    p.add_argument("--duration", type=_non_negative("--duration"), metavar="S",
                   help="stop after S vehicle seconds")
    return p


def parse_options(argv: Sequence[str] | None = None) -> argparse.Namespace:
    args = build_parser().parse_args(argv)
    if not args.connect:
        args.connect = [DEFAULT_CONNECT]
    if args.battery_rate is None:
        args.battery_rate = 0.5 if args.battery == "px4sitl" else 5.0
    if args.forget_mission < 0:
        raise OptionError(f"--forget-mission must be >= 0, got {args.forget_mission}")
    if not 0 < args.battery_rate <= 50:
        raise OptionError(f"--battery-rate must be in (0, 50] Hz, got {args.battery_rate:g}")
    return args
