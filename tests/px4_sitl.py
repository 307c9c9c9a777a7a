"""Start a real PX4 SITL (PX4's SIH quadrotor, `run-sih`) for a test or a bench script, and
always stop it.

    with Px4Sitl(home=(35.0536, 126.7203, 0.0), speed=5) as px4:
        await mavsdk.add_any_connection(px4.url)          # udpin://0.0.0.0:14540+I
        ...
        px4.ulg_files()                                  # PX4's own logs of the armed flights

The launcher is `$EEPP_PX4_SITL` (a `run-sih`-style script: `WORKDIR --home LAT,LON,ALT
--speed N --instance I --param NAME=VALUE`), else `<repo>/../shared/px4-sitl/run-sih`;
`find_launcher()` returns None when there is neither (the px4 tests then skip, or fail when
`EEPP_REQUIRE_PX4=1`, as CI sets).

Instances: PX4 takes a POSIX lock on /tmp/px4_lock-I and uses UDP 14540+I (its API link, which
we listen on), 14580+I and 18570+I. An instance is taken only when all of those are free, and
while we run it we also hold an flock on /tmp/eepp-px4-claim-I, so pytest-xdist workers and
bench scripts started side by side never pick the same one.
"""

from __future__ import annotations

import fcntl
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from types import TracebackType

from gcs.link.builtin import DIE_WITH_PARENT

REPO = Path(__file__).resolve().parents[1]
DEFAULT_LAUNCHER = REPO.parent / "shared" / "px4-sitl" / "run-sih"
ENV_LAUNCHER = "EEPP_PX4_SITL"
ENV_REQUIRE = "EEPP_REQUIRE_PX4"
# The demo map's takeoff point (planner's demo map), so demo missions start at home.
DEMO_HOME = (35.0536, 126.7203, 0.0)
# PX4 runs its sensor and link timeouts on the simulated clock, so at N x real time a
# machine busy with the rest of the suite starves it N times harder ("MAG #0 failed:
# TIMEOUT", then a failsafe landing: seen at a load of 4.8 on 2 cores). Where the runner may
# (root, as on CI's machines), PX4 and all its threads run at this niceness, ahead of the
# rest of the suite; elsewhere at the same priority as everything else.
PX4_NICE = -10
READY = "Ready for takeoff"
BOOTED = "Startup script returned successfully"  # for a PX4 configured so it never gets ready
API_PORT_BASE = 14540
MAX_INSTANCES = 32
HOW_TO_ENABLE = (f"set {ENV_LAUNCHER}=/path/to/run-sih (a PX4 SITL launcher) or place PX4 SITL at "
                 f"{DEFAULT_LAUNCHER}")


def _px4_child_setup() -> None:
    """In PX4's child before exec: die with the test, and the priority of PX4_NICE when
    allowed (set before exec, so every thread PX4 starts has it; Linux nice is per thread)."""
    if DIE_WITH_PARENT is not None:
        DIE_WITH_PARENT()
    try:
        os.nice(PX4_NICE)
    except PermissionError:
        pass


def find_launcher() -> Path | None:
    """The PX4 SITL launcher to use, or None when none is installed."""
    env = os.environ.get(ENV_LAUNCHER)
    if env:
        path = Path(env).expanduser()
        # A variable naming a missing launcher is a setup error, not "PX4 absent": say so.
        if not (path.is_file() and os.access(path, os.X_OK)):
            raise FileNotFoundError(f"{ENV_LAUNCHER}={env}: not an executable file")
        return path
    if DEFAULT_LAUNCHER.is_file() and os.access(DEFAULT_LAUNCHER, os.X_OK):
        return DEFAULT_LAUNCHER
    return None


def px4_required() -> bool:
    return os.environ.get(ENV_REQUIRE, "") not in ("", "0")


def _udp_free(port: int, host: str = "0.0.0.0") -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def _px4_lock_free(instance: int) -> bool:
    """True when no PX4 holds /tmp/px4_lock-I (a POSIX record lock, released when PX4 dies)."""
    path = Path(f"/tmp/px4_lock-{instance}")
    if not path.exists():
        return True
    try:
        fd = os.open(path, os.O_RDWR)
    except OSError:
        return False  # someone else's file we cannot even open: leave that instance alone
    try:
        fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        fcntl.lockf(fd, fcntl.LOCK_UN)
        return True
    except OSError:
        return False
    finally:
        os.close(fd)


def _claim_instance() -> tuple[int, int]:
    """(instance, claim file descriptor held until the PX4 is stopped)."""
    for instance in range(MAX_INSTANCES):
        fd = os.open(f"/tmp/eepp-px4-claim-{instance}", os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        ports = (API_PORT_BASE + instance, 14580 + instance, 18570 + instance)
        if _px4_lock_free(instance) and all(_udp_free(p) for p in ports):
            return instance, fd
        os.close(fd)  # releases the flock
    raise RuntimeError(f"no free PX4 SITL instance among 0..{MAX_INSTANCES - 1}")


class Px4Sitl:
    """One PX4 SITL process in its own session and a fresh working directory (its rootfs).

    `workdir=None` makes a temporary one that is deleted on stop unless `keep=True` (bench
    scripts keep it for PX4's .ulg logs). `params` are PX4 parameters set at boot. Start
    returns when the console shows `ready_line` ("Ready for takeoff"; `BOOTED` for a PX4
    whose parameters keep it from ever being ready)."""

    def __init__(
        self,
        *,
        home: tuple[float, float, float] = DEMO_HOME,
        speed: float = 5.0,
        params: Mapping[str, float | int | str] | None = None,
        launcher: Path | None = None,
        workdir: Path | None = None,
        keep: bool = False,
        ready_timeout_s: float = 90.0,
        ready_line: str = READY,
    ) -> None:
        found = launcher or find_launcher()
        if found is None:
            raise FileNotFoundError(f"no PX4 SITL launcher: {HOW_TO_ENABLE}")
        self.launcher = found
        self.home = home
        self.speed = speed
        self.params = dict(params or {})
        self._given_workdir = workdir
        self.keep = keep or workdir is not None
        self.ready_timeout_s = ready_timeout_s
        self.ready_line = ready_line
        self.instance = -1
        self.workdir = Path()
        self.process: subprocess.Popen[str] | None = None
        self.output: list[str] = []  # PX4's console, for failure messages and STATUSTEXT checks
        self._claim_fd: int | None = None
        self._ready = threading.Event()

    # -- what a test uses -------------------------------------------------------------
    @property
    def api_port(self) -> int:
        return API_PORT_BASE + self.instance

    @property
    def url(self) -> str:
        """The ground station's connection URL for PX4's API link."""
        return f"udpin://0.0.0.0:{self.api_port}"

    @property
    def log_dir(self) -> Path:
        return self.workdir / "log"

    @property
    def pid(self) -> int:
        assert self.process is not None, "PX4 not started"
        return self.process.pid

    def ulg_files(self) -> list[Path]:
        """PX4's own .ulg logs (one per armed flight), oldest first."""
        if not self.log_dir.is_dir():
            return []
        return sorted(self.log_dir.rglob("*.ulg"), key=lambda p: (p.stat().st_mtime, p.name))

    def closed_ulg(self, since: float, timeout_s: float = 60.0) -> Path:
        """The newest .ulg written since `since` (epoch s), once PX4's logger has closed it.
        A size that stops growing is not enough: under load the logger's writer thread
        stalls for seconds with the landing still in its buffer (a flight's log was read
        7 s short that way), so this waits until no process of PX4's group has it open."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            written = [p for p in self.ulg_files() if p.stat().st_mtime >= since]
            if written and written[-1].stat().st_size > 0 and not self._holds_open(written[-1]):
                return written[-1]
            time.sleep(0.5)
        raise AssertionError(f"PX4 closed no .ulg under {self.log_dir} within {timeout_s:.0f} s")

    def _holds_open(self, path: Path) -> bool:
        """Whether a process of PX4's process group has `path` open (Linux /proc)."""
        target = str(path.resolve())
        group = os.getpgid(self.pid) if self.running() else None
        for proc in Path("/proc").iterdir():
            if not proc.name.isdigit():
                continue
            try:
                if group is None or os.getpgid(int(proc.name)) != group:
                    continue
                if any(os.readlink(fd) == target for fd in (proc / "fd").iterdir()):
                    return True
            except (OSError, ValueError):
                continue  # a process that ended meanwhile
        return False

    @property
    def console(self) -> str:
        return "".join(self.output)

    def running(self) -> bool:
        return self.process is not None and self.process.poll() is None

    # -- life cycle -------------------------------------------------------------------
    def start(self) -> Px4Sitl:
        self.instance, self._claim_fd = _claim_instance()
        if self._given_workdir is not None:
            self.workdir = Path(self._given_workdir)
            self.workdir.mkdir(parents=True, exist_ok=True)
        else:
            self.workdir = Path(tempfile.mkdtemp(prefix=f"px4-sitl-{self.instance}-"))
        lat, lon, alt = self.home
        cmd = [str(self.launcher), str(self.workdir), "--home", f"{lat},{lon},{alt}",
               "--speed", f"{self.speed:g}", "--instance", str(self.instance)]
        for name, value in self.params.items():
            cmd += ["--param", f"{name}={value}"]
        self.command = cmd
        self.process = subprocess.Popen(
            cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True, errors="replace", start_new_session=True, preexec_fn=_px4_child_setup)
        threading.Thread(target=self._read_console, daemon=True).start()
        deadline = time.monotonic() + self.ready_timeout_s
        while not self._ready.wait(0.2):
            if self.process.poll() is not None or time.monotonic() > deadline:
                why = (f"exited with code {self.process.returncode}" if self.process.poll() is not None
                       else f"not ready within {self.ready_timeout_s:.0f} s")
                tail = "".join(self.output[-40:])
                self.stop()
                raise RuntimeError(f"PX4 SITL {why}: {' '.join(cmd)}\n{tail}")
        return self

    def _read_console(self) -> None:
        assert self.process is not None and self.process.stdout is not None
        for line in self.process.stdout:
            if len(self.output) < 50_000:
                self.output.append(line)
            if self.ready_line in line:
                self._ready.set()

    def stop(self, timeout_s: float = 10.0) -> int | None:
        """SIGTERM to PX4's process group, then SIGKILL; releases the instance."""
        p = self.process
        code = None
        if p is not None:
            for sig in (signal.SIGCONT, signal.SIGTERM):  # SIGCONT: a test may have stopped it
                try:
                    os.killpg(p.pid, sig)
                except ProcessLookupError:
                    break
            try:
                code = p.wait(timeout_s)
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(p.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                code = p.wait(timeout_s)
        if self._claim_fd is not None:
            os.close(self._claim_fd)
            self._claim_fd = None
        if not self.keep and self.workdir != Path() and self.workdir.is_dir():
            shutil.rmtree(self.workdir, ignore_errors=True)
        return code

    def pause(self) -> None:
        """SIGSTOP the whole PX4 (a link loss as real as it gets: nothing is sent)."""
        os.killpg(self.pid, signal.SIGSTOP)

    def resume(self) -> None:
        os.killpg(self.pid, signal.SIGCONT)

    def __enter__(self) -> Px4Sitl:
        return self.start()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()



def udp_receive_errors() -> int:
    """The kernel's count of UDP datagrams dropped on arrival, machine-wide: an upper bound
    on what a socket of ours can really have lost (tests compare the link's loss with it)."""
    rows = [line.split() for line in Path("/proc/net/snmp").read_text().splitlines()
            if line.startswith("Udp:")]
    return int(dict(zip(rows[0], rows[1], strict=True))["InErrors"])
