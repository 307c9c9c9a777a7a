import os

import pytest

from tests.battery import pybamm_truth


@pytest.fixture(scope="session", autouse=True)
def _pybamm_flights_shared_by_the_workers(tmp_path_factory: pytest.TempPathFactory):
    """The PyBaMM flights on disk for this run: under xdist each worker's temporary folder is
    in the run's own, which the workers share."""
    base = tmp_path_factory.getbasetemp()
    root = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    pybamm_truth.RUN_CACHE = root / "pybamm-flights"
    pybamm_truth.RUN_CACHE.mkdir(exist_ok=True)
    yield
    pybamm_truth.RUN_CACHE = None
