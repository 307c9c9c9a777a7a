"""Start the built-in simulated vehicle (`python -m sitl`) for a test, and always stop it.

    with running_vehicle(speed=20, initial_soc=0.3) as v:
        await mavsdk.add_any_connection(v.url)      # udpin://127.0.0.1:PORT

The process is started by `gcs.link.builtin.BuiltinVehicle`, exactly as `eepp fly`, `eepp
demo` and the experiment start it. Keyword options become command-line options
(`initial_soc=0.3` -> `--initial-soc 0.3`; True -> a bare flag; a list or tuple -> the option
repeated). Each vehicle gets its own free UDP port on 127.0.0.1 and, unless `truth=` is
given, a ground-truth CSV in a fresh temporary directory. The process is stopped (SIGTERM,
then SIGKILL) however the block ends.
"""

from __future__ import annotations

import subprocess
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from gcs.link.builtin import BuiltinVehicle, free_udp_port

REPO = Path(__file__).resolve().parents[1]
READY_TIMEOUT_S = 20.0

__all__ = ["REPO", "VehicleProcess", "free_udp_port", "option_args", "running_vehicle"]


@dataclass
class VehicleProcess:
    url: str  # what a ground station passes to MAVSDK's add_any_connection
    port: int
    truth_path: Path | None
    vehicle: BuiltinVehicle

    @property
    def process(self) -> subprocess.Popen:
        assert self.vehicle.process is not None
        return self.vehicle.process

    @property
    def command(self) -> list[str]:
        return self.vehicle.command()

    def stop(self, timeout_s: float = 5.0) -> int:
        """SIGTERM, wait, SIGKILL if needed; returns the exit code."""
        code = self.vehicle.stop(timeout_s)
        return -1 if code is None else code

    @property
    def stderr(self) -> str:
        """What the vehicle printed (stdout and stderr)."""
        return self.vehicle.output()


def option_args(**options: Any) -> list[str]:
    args: list[str] = []
    for key, value in options.items():
        flag = "--" + key.replace("_", "-")
        if value is None or value is False:
            continue
        if value is True:
            args.append(flag)
        elif isinstance(value, (list, tuple)):
            for v in value:
                args += [flag, str(v)]
        else:
            args += [flag, str(value)]
    return args


@contextmanager
def running_vehicle(*, port: int | None = None, speed: float = 10.0, **options: Any) -> Iterator[VehicleProcess]:
    """A vehicle sending to udpout://127.0.0.1:PORT; yields once it printed its ready line."""
    tmp = None
    if "truth" not in options:
        tmp = tempfile.TemporaryDirectory(prefix="sitl-")
        options["truth"] = str(Path(tmp.name) / "truth.csv")
    truth = Path(options["truth"]) if options.get("truth") else None
    try:
        with BuiltinVehicle(None, speed=speed, port=port, extra_args=option_args(**options)) as vehicle:
            try:
                vehicle.wait_ready(READY_TIMEOUT_S)
            except Exception as exc:
                raise RuntimeError(f"the simulated vehicle did not start: "
                                   f"{' '.join(vehicle.command())}\n{vehicle.output()}") from exc
            yield VehicleProcess(vehicle.url, vehicle.port, truth, vehicle)
    finally:
        if tmp is not None:
            tmp.cleanup()


@pytest.fixture
def vehicle() -> Iterator[VehicleProcess]:
    """A vehicle at 10x with default options."""
    with running_vehicle() as v:
        yield v
