"""`eepp sitl ...`: run the built-in simulated vehicle.

The vehicle is its own process (`python -m sitl`): the ground station never imports it and
talks to it over MAVLink only, as it would to PX4. Every argument is passed through
(`eepp sitl --help` shows the vehicle's options); SIGINT and SIGTERM are forwarded so the
vehicle shuts down cleanly, and its exit code is ours.

Not `gcs.link.builtin.BuiltinVehicle`: that one runs the vehicle for a ground station in
the same process (its own port, `--connect` and `--speed` added, output into a log file, its
own session, dying with its parent), while here the operator's own options, `--help` among
them, go through untouched and the vehicle talks to the terminal in the foreground.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = subparsers.add_parser(
        "sitl",
        help="run the built-in simulated vehicle (a PX4-like quadrotor over MAVLink)",
        description="Run the built-in simulated vehicle; all options go to `python -m sitl`.",
        add_help=False,
        prefix_chars="\x00",  # hand every option, --help included, to the vehicle unparsed
    )
    parser.add_argument("args", nargs=argparse.REMAINDER)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    env = dict(os.environ, MAVLINK20="1")
    proc = subprocess.Popen([sys.executable, "-m", "sitl", *args.args], env=env)

    def forward(signum: int, frame: object) -> None:
        if proc.poll() is None:
            proc.send_signal(signum)

    previous = {s: signal.signal(s, forward) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return proc.wait()
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
