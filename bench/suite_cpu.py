"""Where the test suite's time goes: sums the per-test figures that `EEPP_TEST_CPU=FILE ./dev
test` writes (tests/conftest.py), by test and by module, CPU beside wall.

    EEPP_TEST_CPU=/tmp/cpu.jsonl ./dev test && .venv/bin/python bench/suite_cpu.py /tmp/cpu.jsonl

A test whose wall time is far above its CPU time waits (a vehicle flying in real time, PX4 at 2x);
one whose CPU is high keeps a core busy. The suite's budget is 20 minutes on 2 cores.

`--write-order tests/module_seconds.json` writes each test file's wall seconds, the order
tests/conftest.py runs the files in (longest first); FILE may also be a CI run's junit report
(.venv-ci/junit.xml).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("file", type=Path)
    ap.add_argument("--top", type=int, default=25, help="tests shown (most CPU first)")
    ap.add_argument("--json", action="store_true", help="only the JSON figures")
    ap.add_argument("--write-order", type=Path, metavar="JSON", help="write each file's wall seconds there")
    args = ap.parse_args()
    try:
        rows = _junit_rows(args.file) if args.file.suffix == ".xml" else \
            [json.loads(line) for line in args.file.read_text().splitlines() if line.strip()]
    except (OSError, ValueError, KeyError) as exc:  # ElementTree's ParseError is a ValueError
        print(f"suite_cpu: cannot read {args.file}: {exc}", file=sys.stderr)
        return 2
    by_module: dict[str, list[float]] = defaultdict(lambda: [0.0, 0.0, 0])
    for r in rows:
        m = by_module[r["test"].split("::")[0]]
        m[0] += r["cpu_s"]
        m[1] += r["wall_s"]
        m[2] += 1
    cpu, wall = sum(r["cpu_s"] for r in rows), sum(r["wall_s"] for r in rows)
    figures = {"tests": len(rows), "cpu_s": round(cpu, 1), "wall_s": round(wall, 1),
               "cpu_per_wall": round(cpu / wall, 3) if wall and cpu else None}
    if not args.json:
        print(f"{'cpu s':>8} {'wall s':>8}  test (top {args.top} by CPU)")
        for r in sorted(rows, key=lambda r: -r["cpu_s"])[:args.top]:
            print(f"{r['cpu_s']:8.1f} {r['wall_s']:8.1f}  {r['test']}")
        print(f"\n{'cpu s':>8} {'wall s':>8} {'tests':>5}  module")
        for name, (c, w, n) in sorted(by_module.items(), key=lambda kv: -kv[1][0])[:args.top]:
            print(f"{c:8.1f} {w:8.1f} {n:5d}  {name}")
        print(f"\n{cpu:8.1f} {wall:8.1f} {len(rows):5d}  all (sum over workers)")
    if args.write_order is not None:
        order = {name: round(w) for name, (_c, w, _n) in sorted(by_module.items(), key=lambda kv: -kv[1][1])
                 if w >= 1.0}
        args.write_order.write_text(json.dumps(order, indent=0) + "\n")
    print(json.dumps(figures))
    return 0


def _junit_rows(path: Path) -> list[dict]:
    """A junit report's tests as rows (no CPU figure there: cpu_s is 0)."""
    import xml.etree.ElementTree as ET

    return [{"test": f"{c.get('classname', '').replace('.', '/')}.py::{c.get('name')}", "cpu_s": 0.0,
             "wall_s": float(c.get("time", 0.0))} for c in ET.parse(path).iter("testcase")]


if __name__ == "__main__":
    sys.exit(main())
