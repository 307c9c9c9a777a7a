"""Start and stop the built-in simulated vehicle (`python -m sitl`) as a separate process.

The ground station never imports `sitl`: it runs it like any other vehicle and talks to it
over MAVLink on 127.0.0.1, so what works here works against PX4.
"""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from gcs.link.base import LinkError


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that nothing is bound to right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _pdeathsig_setter() -> Callable[[], object] | None:
    """On Linux, a function for the child (run between fork and exec) that asks the kernel
    for SIGTERM when the ground station dies, so a killed `eepp fly` never leaves a vehicle
    simulating on its own. Resolved here, in the parent: the child only makes the call."""
    if not sys.platform.startswith("linux"):
        return None
    import ctypes

    prctl = ctypes.CDLL(None, use_errno=True).prctl
    pr_set_pdeathsig = 1
    return lambda: prctl(pr_set_pdeathsig, int(signal.SIGTERM))


DIE_WITH_PARENT = _pdeathsig_setter()

PX4_DISARM_PREFLIGHT_S = 10.0  # PX4's COM_DISARM_PRFLT default


def preflight_disarm_param(speed: float) -> str:
    """COM_DISARM_PRFLT for a vehicle running `speed` times faster than the wall clock.

    The vehicle counts PX4's preflight auto-disarm (armed, no takeoff) in its own time, as
    PX4 does, but the ground station's arm-to-start is wall time: the arm's COMMAND_ACK back
    through MAVSDK, then the mission-start command out again, 0.1 to 0.4 s on a loaded
    machine, which is 10 to 40 vehicle seconds at 100x, past PX4's 10 s. So the window
    keeps PX4's 10 s in the ground station's time: 10 s x speed of vehicle time (off at
    an unbounded speed, where any wall time is too long)."""
    if not math.isfinite(speed):
        return "COM_DISARM_PRFLT=-1"
    return f"COM_DISARM_PRFLT={PX4_DISARM_PREFLIGHT_S * max(speed, 1.0):g}"


class BuiltinVehicle:
    """`with BuiltinVehicle(home=(lat, lon, alt), speed=10) as v: link.connect(v.url)`.

    The one way a vehicle process is started: `eepp fly`, `eepp demo`, the experiment and
    the tests all come here (`home=None`: the vehicle's own default home)."""

    def __init__(
        self,
        home: tuple[float, float, float] | None,
        *,
        speed: float = 1.0,
        truth_path: str | Path | None = None,
        extra_args: Sequence[str] = (),
        port: int | None = None,
    ) -> None:
        self.home = home
        self.speed = speed
        self.port = port or free_udp_port()
        self.truth_path = Path(truth_path) if truth_path is not None else None
        self.extra_args = list(extra_args)
        self.url = f"udpin://127.0.0.1:{self.port}"
        self.process: subprocess.Popen | None = None
        self._log = tempfile.NamedTemporaryFile(mode="w+", prefix="eepp-sitl-", suffix=".log")

    def command(self) -> list[str]:
        cmd = [
            sys.executable, "-m", "sitl",
            "--connect", f"udpout://127.0.0.1:{self.port}",
            "--speed", f"{self.speed:g}",
        ]  # fmt: skip
        if self.home is not None:
            lat, lon, alt = self.home
            cmd += ["--home", f"{lat:.8f},{lon:.8f},{alt:.2f}"]
        if self.truth_path is not None:
            cmd += ["--truth", str(self.truth_path)]
        # before the caller's own arguments: a COM_DISARM_PRFLT there wins (applied later)
        cmd += ["--param", preflight_disarm_param(self.speed)]
        return cmd + self.extra_args

    def start(self) -> BuiltinVehicle:
        """Start it (from a thread that outlives the vehicle: on Linux the vehicle gets
        SIGTERM when the thread that started it ends)."""
        env = dict(os.environ, PYTHONUNBUFFERED="1", MAVLINK20="1")
        try:
            # Its own session: a Ctrl-C at the terminal is for `eepp fly` (hold, return),
            # not a kill signal for the vehicle that must carry those out.
            self.process = subprocess.Popen(
                self.command(), stdout=self._log, stderr=subprocess.STDOUT, env=env,
                start_new_session=True, preexec_fn=DIE_WITH_PARENT,
            )
        except OSError as exc:
            raise LinkError(f"cannot start the built-in vehicle: {exc}") from None
        return self

    def wait_ready(self, timeout_s: float = 30.0) -> None:
        """Block until the vehicle prints its ready line (it imports a lot on a cold start)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.check_alive()
            if "sitl: ready" in self.output():
                return
            time.sleep(0.05)
        raise LinkError(f"the built-in vehicle did not start within {timeout_s:g} s")

    def check_alive(self) -> None:
        """Raise with the vehicle's own last words if it has exited."""
        if self.process is not None and self.process.poll() is not None:
            raise LinkError(
                f"the built-in vehicle exited (code {self.process.returncode}): {self.output_tail()}"
            )

    def output(self) -> str:
        with open(self._log.name, encoding="utf-8", errors="replace") as f:
            return f.read()

    def output_tail(self) -> str:
        lines = [line for line in self.output().splitlines() if line.strip()]
        return lines[-1] if lines else "no output"

    def stop(self, timeout_s: float = 5.0) -> int | None:
        """SIGTERM, then SIGKILL if it does not end; returns its exit code."""
        p = self.process
        if p is None:
            return None
        if p.poll() is None:
            p.terminate()
            try:
                p.wait(timeout_s)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout_s)
        return p.returncode

    def __enter__(self) -> BuiltinVehicle:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
        self._log.close()
