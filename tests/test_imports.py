"""Import hygiene: the package rules of docs/interfaces.md and the app's plain modules.

- battery imports nothing of ours; planner imports nothing of gcs, sitl or battery;
  sitl and gcs never import each other (they talk MAVLink only).
- The app's plain model modules (docs/app.md "the logic in plain modules", and every
  module whose docstring says it has no Textual) import no Textual, not even indirectly.

The package rules are checked statically (`ast`, every import statement of every source
file, inside functions and `TYPE_CHECKING` blocks too); the plain modules by importing each
in a fresh interpreter and looking at `sys.modules`, which also catches indirect imports.
"""

from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
OURS = ("battery", "planner", "sitl", "gcs")
FORBIDDEN = {
    "battery": {"planner", "sitl", "gcs"},
    "planner": {"battery", "sitl", "gcs"},
    "sitl": {"gcs"},
    "gcs": {"sitl"},
}
# docs/app.md, "For developers": the logic in plain modules
DOCUMENTED_PLAIN = ("plan_job", "analyse_job", "alerts", "braille", "map_view", "figures", "bars",
                    "series")
# The flight driver and its state: shared by `eepp fly`, the app and the experiment
PLAIN_ELSEWHERE = ("gcs.live.state", "gcs.live.driver")
# Violations found by this test in files their owners still have to fix: strict xfail, so the
# test fails (and this entry must go) as soon as the import is gone.
KNOWN_TEXTUAL: dict[str, str] = {}
NO_TEXTUAL = re.compile(r"\b(no|without) Textual\b", re.IGNORECASE)


def _module_name(path: Path) -> str:
    parts = path.relative_to(REPO).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imported(path: Path) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in the file."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = _module_name(path).split(".")
    if path.name != "__init__.py":
        package = package[:-1]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against the file's package
                base = package[: len(package) - node.level + 1]
                name = ".".join([*base, *([node.module] if node.module else [])])
            else:
                name = node.module or ""
            found.append((node.lineno, name))
    return found


def _sources(package: str) -> list[Path]:
    return sorted(p for p in (REPO / package).rglob("*.py") if "__pycache__" not in p.parts)


def violations() -> list[str]:
    bad = []
    for package, forbidden in FORBIDDEN.items():
        for path in _sources(package):
            for line, name in _imported(path):
                top = name.split(".")[0]
                if top in forbidden:
                    bad.append(f"{path.relative_to(REPO)}:{line}: {package} imports {name}")
    return bad


def test_the_checker_sees_relative_and_function_level_imports(tmp_path, monkeypatch):
    # the checker itself must be able to fail: a planner file importing gcs lazily
    fake = tmp_path / "planner" / "sub"
    fake.mkdir(parents=True)
    (fake / "__init__.py").write_text("")
    (fake / "x.py").write_text("def f():\n    from gcs.cli import main\n    from ..geo import LocalFrame\n")
    monkeypatch.setattr(sys.modules[__name__], "REPO", tmp_path)
    assert _imported(fake / "x.py") == [(2, "gcs.cli"), (3, "planner.geo")]
    assert violations() == ["planner/sub/x.py:2: planner imports gcs.cli"]


def test_package_rules_of_docs_interfaces():
    bad = violations()
    assert not bad, "imports across the package rules:\n" + "\n".join(bad)


def plain_modules() -> list[str]:
    names = {f"gcs.tui.{m}" for m in DOCUMENTED_PLAIN} | set(PLAIN_ELSEWHERE)
    for path in _sources("gcs"):
        head = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
        if NO_TEXTUAL.search(head):
            names.add(_module_name(path))
    return sorted(names)


def test_the_documented_plain_modules_exist():
    for name in plain_modules():
        assert (REPO / Path(*name.split("."))).with_suffix(".py").is_file(), name


@pytest.mark.parametrize("module", [
    pytest.param(m, marks=pytest.mark.xfail(strict=True, reason=KNOWN_TEXTUAL[m])) if m in KNOWN_TEXTUAL else m
    for m in plain_modules()
])
def test_plain_module_imports_no_textual(module):
    code = (f"import sys, json; import {module}; "
            "print(json.dumps(sorted(m for m in sys.modules if m == 'textual' or m.startswith('textual.'))))")
    done = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    loaded = json.loads(done.stdout.strip().splitlines()[-1])
    assert loaded == [], f"{module} pulls in Textual: {loaded[:5]}"
