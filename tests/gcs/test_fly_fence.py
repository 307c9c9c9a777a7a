"""`eepp fly mission.plan` and the plan's own geoFence, on the built-in vehicle: the fence
goes up before the mission, a leg across one of its exclusions is refused on the ground
(one line, non-zero exit; --override-fence flies it), and --no-fence leaves it out."""

from __future__ import annotations

import json

import pytest

from planner.formats import write_plan
from tests.gcs.helpers import HOME, eepp, short_mission
from tests.gcs.test_fence import AROUND, LEG_ACROSS, block_fence

pytestmark = pytest.mark.slow

SPEED = "10"


@pytest.fixture(autouse=True)
def _own_data_folder(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))


def _fly(tmp_path, legs, *extra: str):
    plan = write_plan(short_mission(legs, home=HOME), tmp_path / "m.plan", fence=block_fence())
    return eepp("fly", str(plan), "--speed", SPEED, "--override-no-go", "--json",
                "--record-dir", str(tmp_path / "rec"), *extra, timeout=240)


def test_the_plans_geofence_goes_up_before_its_mission(tmp_path):
    r = _fly(tmp_path, AROUND)
    assert r.returncode == 0, r.stderr
    fence = block_fence()
    vertices = len(fence.inclusion or []) + sum(map(len, fence.exclusions))
    assert f"eepp: geofence uploaded and verified: {vertices} vertices" in r.stderr
    assert json.loads(r.stdout.strip().splitlines()[-1])["outcome"] == "completed"


def test_a_leg_across_the_plans_geofence_is_refused_on_the_ground(tmp_path):
    r = _fly(tmp_path, LEG_ACROSS)
    assert r.returncode != 0
    errors = [x for x in r.stderr.splitlines() if x.startswith("eepp: error:")]
    assert len(errors) == 1 and "Traceback" not in r.stderr, r.stderr
    assert errors[0].startswith("eepp: error: refusing to upload: mission leg from item 3 to item 4 "
                                "crosses geofence exclusion 1 (the obstacle at "), errors[0]
    assert "--override-fence" in errors[0]
    assert "geofence uploaded" not in r.stderr  # nothing went up


def test_no_fence_flies_the_plan_without_its_geofence(tmp_path):
    r = _fly(tmp_path, LEG_ACROSS, "--no-fence")
    assert "geofence uploaded" not in r.stderr and "refusing to upload" not in r.stderr, r.stderr
    assert r.returncode == 0, r.stderr
