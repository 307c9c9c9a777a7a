"""What an `eepp` command imports before it answers: only its own command module.

`eepp logbook packs` used to import every command module, and with them scipy (the battery
model), most of its wall time. Each check runs the command in a fresh interpreter and looks
at `sys.modules` after it returned (how long that takes is bench/logbook.py's business).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from gcs.cli import COMMANDS, build_parser, commands_needed
from gcs.logbook import Logbook

REPO = Path(__file__).resolve().parents[2]
HEAVY = ("scipy", "battery.pack", "battery.evaluation", "pyproj", "gcs.analysis.batch")

PROBE = """
import contextlib, io, json, sys
from gcs.cli import main
out = io.StringIO()
with contextlib.redirect_stdout(out):
    code = main(sys.argv[1:])
print(json.dumps({"code": code, "out": out.getvalue(), "modules": sorted(sys.modules)}))
"""


def _run(*argv: str) -> dict:
    done = subprocess.run([sys.executable, "-c", PROBE, *argv], cwd=REPO, capture_output=True,
                          text=True, timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_logbook_packs_imports_no_other_command_and_no_scipy(tmp_path):
    with Logbook.open(tmp_path / "book.sqlite"):
        pass
    result = _run("logbook", "packs", "--logbook", str(tmp_path / "book.sqlite"), "--json")
    assert result["code"] == 0 and '"packs": []' in result["out"]
    loaded = set(result["modules"])
    commands = {m for m in loaded if m.startswith("gcs.commands.")}
    assert commands == {"gcs.commands.logbook"}
    assert not [m for m in HEAVY if m in loaded]


def test_version_imports_no_command_module():
    result = _run("--version")
    assert result["code"] == 0
    assert not [m for m in result["modules"] if m.startswith("gcs.commands.")]


def test_help_lists_every_command():
    result = _run("--help")
    for name in COMMANDS:
        assert name in result["out"]
    assert {f"gcs.commands.{n}" for n in COMMANDS} <= set(result["modules"])


@pytest.mark.parametrize(("argv", "needed"), [
    (["logbook", "packs"], ("logbook",)),
    (["fly", "--from", "-33.86,151.2"], ("fly",)),
    (["--help"], tuple(COMMANDS)),
    (["--he"], tuple(COMMANDS)),  # argparse takes an abbreviated --help
    (["no-such-command"], tuple(COMMANDS)),  # the error lists the commands there are
    (["--version"], ()),
    ([], ()),  # opens the app
    (None, tuple(COMMANDS)),
])  # fmt: skip
def test_commands_needed(argv, needed):
    assert commands_needed(argv) == needed


def test_negative_coordinates_still_parse_with_the_lazy_matcher():
    argv = ["fly", "--map", "demo", "--from", "-33.86,151.2", "--to", "-33.85,-0.5"]
    args = build_parser(argv).parse_args(argv)
    assert args.start == (-33.86, 151.2) and args.goal == (-33.85, -0.5)
