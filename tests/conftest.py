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


@pytest.fixture
def udp_port() -> int:
    return free_udp_port()


@pytest.fixture
def sample_ulog_dir() -> Path:
    # a missing folder is a broken checkout: fail, do not skip
    assert any(SAMPLE_ULOG.glob("*.ulg")), f"the real PX4 sample logs are missing from {SAMPLE_ULOG}"
    return SAMPLE_ULOG
