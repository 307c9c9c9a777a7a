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
