import os
import sys

import pytest


@pytest.fixture(scope="session", autouse=True)
def _pybamm_flights_shared_by_the_workers(tmp_path_factory: pytest.TempPathFactory):
    """The PyBaMM flights on disk for this run: under xdist each worker's temporary folder is
    in the run's own, which the workers share. Only if a collected test module imported
    pybamm_truth (importing PyBaMM costs seconds that the other battery tests do not need)."""
    truth = sys.modules.get("tests.battery.pybamm_truth")
    if truth is None:
        yield
        return
    base = tmp_path_factory.getbasetemp()
    root = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    truth.RUN_CACHE = root / "pybamm-flights"
    truth.RUN_CACHE.mkdir(exist_ok=True)
    yield
    truth.RUN_CACHE = None
