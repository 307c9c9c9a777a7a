"""The route kind (spp / eepp) of a flight flown from a mission file `eepp plan` wrote.

`eepp fly demo-eepp.plan` records the mission (named by the file's stem) and a prediction
of the mission file, which does not say which route it is: the logbook's route column was
empty for those flights.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import pytest

from gcs.cli import main
from gcs.commands.fly import load_mission
from gcs.logbook import Logbook
from gcs.logs.sidecar import mission_note, route_name
from planner.profile import load_profile
from tests.gcs.helpers import eepp


@pytest.fixture(scope="module")
def demo_missions(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("missions")
    assert main(["plan", "demo", "--out", str(out)]) == 0
    return out


def _sidecar_of(path: Path) -> dict:
    """The sidecar's mission and prediction as `eepp fly MISSION_FILE` records them."""
    args = argparse.Namespace(mission=str(path), map=None)
    mission, prediction, _ = load_mission(args, load_profile(None))
    return {"mission": mission_note(mission), "prediction": prediction}


@pytest.mark.parametrize("kind", ["spp", "eepp"])
@pytest.mark.parametrize("suffix", [".plan", ".waypoints"])
def test_a_mission_file_of_eepp_plan_names_its_route(demo_missions, kind, suffix):
    assert route_name(_sidecar_of(demo_missions / f"demo-{kind}{suffix}")) == kind


def test_a_mission_file_named_otherwise_has_no_route(demo_missions, tmp_path):
    mine = tmp_path / "tuesday-survey.plan"  # nothing says which route it is: no guess
    shutil.copy(demo_missions / "demo-eepp.plan", mine)
    assert route_name(_sidecar_of(mine)) is None


@pytest.mark.slow
def test_eepp_fly_of_a_plan_file_puts_its_route_in_the_logbook(demo_missions, tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))
    book = tmp_path / "book.sqlite"
    r = eepp("fly", str(demo_missions / "demo-spp.plan"), "--speed", "20", "--record-dir",
             str(tmp_path / "rec"), "--logbook", str(book), "--json", timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr
    with Logbook.open(book) as lb:
        (row,) = lb.flights()
    assert row["route"] == "spp"
    assert row["mission"].startswith("demo-spp (")
