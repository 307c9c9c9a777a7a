"""Shared test helpers: free loopback ports and the real PX4 sample logs (tests/data/ulog)."""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")  # before any pymavlink import in the tests

import pytest  # noqa: E402

from gcs.link.builtin import free_udp_port  # noqa: E402,F401 - re-exported for the tests

REPO = Path(__file__).resolve().parents[1]
# pyulog's real PX4 sample logs (BSD 3-Clause, see LICENSE-pyulog.md there), in the repo so
# that every clone runs the real-log tests
SAMPLE_ULOG = REPO / "tests" / "data" / "ulog"


@pytest.fixture(scope="session", autouse=True)
def _no_user_data_folder(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Recordings, the logbook every recorded flight goes into, and the keymap live in tmp for
    the whole session (module-scoped flights included), never in the user's own folders."""
    for name in ("XDG_DATA_HOME", "XDG_CONFIG_HOME"):
        os.environ[name] = str(tmp_path_factory.mktemp(name.lower()))


@pytest.fixture
def udp_port() -> int:
    return free_udp_port()


@pytest.fixture
def sample_ulog_dir() -> Path:
    # a missing folder is a broken checkout: fail, do not skip
    assert any(SAMPLE_ULOG.glob("*.ulg")), f"the real PX4 sample logs are missing from {SAMPLE_ULOG}"
    return SAMPLE_ULOG



# The longest test files first (tests/module_seconds.json: seconds per file, from a CI run's
# junit via bench/suite_cpu.py --write-order): with `--dist loadfile` (./dev test) each file
# runs whole on one worker, and longest-first leaves no long file alone at the end of the run
# while the other core idles. A file missing there runs after the listed ones.
_MODULE_SECONDS = REPO / "tests" / "module_seconds.json"


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    import json

    _leave_out_known_gaps(config, items)
    try:
        seconds = json.loads(_MODULE_SECONDS.read_text())
    except (OSError, ValueError):
        return
    items.sort(key=lambda item: -float(seconds.get(item.nodeid.split("::")[0], 0.0)))  # stable


def _is_known_gap(item: pytest.Item) -> bool:
    return any(str(m.kwargs.get("reason", "")).startswith("known gap") and m.kwargs.get("strict")
               for m in item.iter_markers("xfail"))


def _leave_out_known_gaps(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The known gaps (strict xfails whose reason starts "known gap") are measurements of what
    does not meet its target yet, two minutes of PyBaMM on 2 cores: run on demand with
    EEPP_KNOWN_GAPS=1 (a gap that closes then fails as XPASS), left out of the default run."""
    if os.environ.get("EEPP_KNOWN_GAPS"):
        return
    gaps = [item for item in items if _is_known_gap(item)]
    if gaps:
        config.hook.pytest_deselected(items=gaps)
        left_out = set(gaps)
        items[:] = [item for item in items if item not in left_out]

# EEPP_TEST_CPU=FILE: each test's CPU seconds (the worker's own and its finished children's:
# vehicles, PX4, `eepp` subprocesses) and wall seconds appended to FILE, one JSON line a test,
# to see where the suite's 20 minutes go (bench/suite_cpu.py sums it)
if os.environ.get("EEPP_TEST_CPU"):
    import json
    import resource
    import time

    def _cpu_s() -> float:
        own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
        return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None):
        cpu, wall = _cpu_s(), time.monotonic()
        yield
        with open(os.environ["EEPP_TEST_CPU"], "a") as f:
            f.write(json.dumps({"test": item.nodeid, "cpu_s": round(_cpu_s() - cpu, 2),
                                "wall_s": round(time.monotonic() - wall, 2)}) + "\n")
