"""Fixtures of the PX4 SITL suite: a real PX4 per test module (shared, as a boot takes a few
seconds of a busy machine) and a fresh one for tests that break it on purpose.

Without a launcher the suite skips saying how to enable it; with EEPP_REQUIRE_PX4=1 (CI) it
fails instead, so a CI run can never pass without having flown PX4.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.px4_sitl import HOW_TO_ENABLE, REPO, Px4Sitl, find_launcher, px4_required

# PX4 runs its timeouts on the simulated clock: at N x real time a stall of the machine of
# t ms looks N times longer to it. At 5x on a 2-core machine running other jobs, PX4 repeated
# mission item requests every 50 ms faster than it and our relay answered (MAVSDK gave the
# upload up), and SIH's sensors timed out ("MAG #0 failed: TIMEOUT", "Failsafe activated").
# 2x kept every test robust there; EEPP_PX4_SPEED overrides.
SPEED = float(os.environ.get("EEPP_PX4_SPEED", "2"))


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


@pytest.fixture(scope="session")
def demo_missions(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Both demo routes as a user gets them: `eepp plan demo --out DIR` (.plan and .waypoints)."""
    out = tmp_path_factory.mktemp("demo")
    r = subprocess.run([sys.executable, "-m", "gcs", "plan", "demo", "--out", str(out)],
                       capture_output=True, text=True, timeout=300, cwd=REPO)
    assert r.returncode == 0, r.stderr
    return out


@pytest.fixture(autouse=True)
def _px4_in_the_report(request: pytest.FixtureRequest, record_property) -> None:
    """Tag the px4-marked tests in the junit report: `.ci/run` counts the passed ones (the
    contract test's replay and built-in cases live here too, and do not count)."""
    if request.node.get_closest_marker("px4") is not None:
        record_property("px4", "1")
