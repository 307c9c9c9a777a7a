"""The long mission of the decision tests, planned once per session."""

from __future__ import annotations

import pytest

from tests.decision.sim import long_mission


@pytest.fixture(scope="session")
def long_plan():
    return long_mission()
