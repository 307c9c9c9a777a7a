"""A time plot's data, without Textual: labelled series and their decimation, shaped by the
plain job modules (analyse_job) and drawn by gcs.tui.widgets.plots."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

MAX_POINTS = 100  # per series: plotext's cost grows with points, the screen shows ~80 columns


def decimate(t_s: Sequence[float], values: Sequence[float],
             max_points: int = MAX_POINTS) -> tuple[list[float], list[float]]:
    """At most `max_points` evenly strided samples, always keeping the last one."""
    n = len(t_s)
    if n <= max_points:
        return list(t_s), list(values)
    step = -(-n // max_points)
    index = list(range(0, n, step))
    if index[-1] != n - 1:
        index.append(n - 1)
    t, v = list(t_s), list(values)
    return [t[i] for i in index], [v[i] for i in index]


@dataclass(frozen=True)
class Series:
    label: str
    t_s: Sequence[float]
    values: Sequence[float]
    color: str = "cyan"
