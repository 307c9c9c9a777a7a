"""Mission and map file formats: QGC WPL 110, QGC .plan, GeoJSON and KML exports.

Every writer is atomic (planner.formats.atomic: temporary file in the same folder, fsync,
rename), so an error never leaves a half-written file behind; inside `atomic_set()` a set of
files appears together or not at all.
"""

from pathlib import Path

from planner.formats.atomic import (
    atomic_set,
    atomic_write_bytes,
    atomic_write_text,
    atomic_write_with,
)
from planner.formats.plan import read_plan, read_plan_fence, write_plan
from planner.formats.wpl import read_wpl, write_wpl
from planner.mission import Mission


def read_mission(path: str | Path) -> Mission:
    """Read a QGC .plan mission, or a WPL 110 file (.waypoints, .txt, .mission, ...)."""
    return read_plan(path) if Path(path).suffix.lower() == ".plan" else read_wpl(path)


__all__ = ["atomic_set", "atomic_write_bytes", "atomic_write_text", "atomic_write_with", "read_mission", "read_plan", "read_plan_fence", "read_wpl", "write_plan", "write_wpl"]
