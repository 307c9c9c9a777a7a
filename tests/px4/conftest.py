"""Fixtures of the PX4 SITL suite: a real PX4 per test module (shared, as a boot takes a few
seconds of a busy machine) and a fresh one for tests that break it on purpose.

Without a launcher the suite skips saying how to enable it; with EEPP_REQUIRE_PX4=1 (CI) it
fails instead, so a CI run can never pass without having flown PX4.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.px4_sitl import HOW_TO_ENABLE, Px4Sitl, find_launcher, px4_required

# PX4's mission protocol re-requests an item after 250 ms of its simulated time, 50 ms of wall
# time at 5x: on a 2-core machine running the rest of the suite beside it, PX4 and the
# ground station's Python relay answer slower than that, MAVSDK counts the repeats as
# retries and gives the upload up. 3x keeps every test robust there; EEPP_PX4_SPEED overrides.
SPEED = float(os.environ.get("EEPP_PX4_SPEED", "3"))


@pytest.fixture(scope="session")
def px4_launcher() -> Path:
    try:
        launcher = find_launcher()
    except FileNotFoundError as e:
        pytest.fail(str(e))
    if launcher is None:
        if px4_required():
            pytest.fail(f"EEPP_REQUIRE_PX4 is set but no PX4 SITL was found: {HOW_TO_ENABLE}")
        pytest.skip(f"PX4 SITL not found: {HOW_TO_ENABLE}")
    return launcher


@pytest.fixture(scope="module")
def px4(px4_launcher: Path) -> Iterator[Px4Sitl]:
    """One PX4 at the demo map's takeoff for the whole module (tests leave it landed, disarmed)."""
    with Px4Sitl(launcher=px4_launcher, speed=SPEED) as sitl:
        yield sitl


@pytest.fixture
def fresh_px4(px4_launcher: Path) -> Iterator[Px4Sitl]:
    """A PX4 of its own, for a test that stops it, changes parameters or reads its logs."""
    with Px4Sitl(launcher=px4_launcher, speed=SPEED) as sitl:
        yield sitl
