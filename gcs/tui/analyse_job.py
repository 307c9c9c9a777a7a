"""The analyse screen's work, without Textual: read a flight log, analyse its battery, and
shape the results for the plots, the track and the comparison table. Runs in a worker."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gcs.analysis.compare import METRICS  # the paper's rows, one definition
from gcs.errors import UserError
from gcs.tui.figures import Figure
from gcs.tui.map_view import MapScene
from gcs.tui.series import Series

SLOTS = ("flight a", "flight b")
SLOT_COLOURS = (("cyan", "yellow"), ("green", "red"))


@dataclass
class AnalysedFlight:
    path: Path
    series: Any  # gcs.logs.FlightSeries
    analysis: Any  # gcs.analysis result
    label: str = "A"

    def describe(self) -> str:
        s = self.series
        text = f"{self.label}: {self.path.name} ({s.format}, {s.duration_s:.0f} s"
        if s.pack_voltage_only:
            text += ", pack voltage only"
        if not s.current_measured:
            text += ", current not measured"
        if s.partial:
            text += f", damaged: {s.describe_damage()}"
        return text + ")"


def recordings_dir() -> Path:
    """Where the recorder writes flights (the default start of the open dialog)."""
    try:
        from gcs.recorder.recorder import default_directory

        return Path(default_directory())
    except (ImportError, AttributeError):
        from platformdirs import user_data_dir

        return Path(user_data_dir("eepp-gcs")) / "flights"


def latest_recording() -> Path | None:
    folder = recordings_dir()
    if not folder.is_dir():
        return None
    logs = sorted(folder.glob("*.tlog"), key=lambda p: p.stat().st_mtime)
    return logs[-1] if logs else None


def analyse(path: str | Path) -> AnalysedFlight:
    """Read and analyse one log; `UserError` with the reader's one line if it cannot."""
    from gcs.logs import read_flight

    text = str(path).strip()
    if not text:
        raise UserError("no file: type a log's path or open one (o)")
    log_path = Path(text).expanduser()
    try:
        series = read_flight(log_path)
    except OSError as exc:
        raise UserError(f"{log_path}: cannot read ({exc.strerror or exc})") from exc
    from battery.errors import BatteryInputError
    from gcs.analysis import analyze_flight

    try:
        analysis = analyze_flight(series)
    except BatteryInputError as exc:
        raise UserError(f"{log_path}: {exc}") from exc
    label = analysis.name.upper() if analysis.route else analysis.name
    return AnalysedFlight(log_path, series, analysis, label[:12])


def _relative_t(t_s: np.ndarray, t0: float) -> list[float]:
    return [float(v) for v in np.asarray(t_s, dtype=float) - t0]


def _finite_pairs(t: Sequence[float], v: np.ndarray) -> tuple[list[float], list[float]]:
    values = np.asarray(v, dtype=float)
    keep = np.isfinite(values)
    return [x for x, k in zip(t, keep, strict=True) if k], [float(y) for y in values[keep]]


def plot_series(flights: Sequence[AnalysedFlight]) -> dict[str, list[Series]]:
    """SOC (with its 3-sigma band for a single flight), SOP with the power drawn, pack
    voltage and current of each flight, on time since the flight's first battery sample."""
    out: dict[str, list[Series]] = {"soc": [], "sop": [], "voltage": [], "current": []}
    for index, flight in enumerate(flights):
        main, other = SLOT_COLOURS[index]
        battery = flight.series.battery
        if len(battery) == 0:
            continue
        t0 = float(battery.t_s[0])
        tb = _relative_t(battery.t_s, t0)
        out["voltage"].append(Series(flight.label, *_finite_pairs(tb, battery.pack_voltage_v),
                                     main))
        out["current"].append(Series(flight.label, *_finite_pairs(tb, battery.current_a), main))
        out["sop"].append(Series(f"{flight.label} draw",
                                 *_finite_pairs(tb, battery.pack_voltage_v * battery.current_a),
                                 other))
        track = flight.analysis.track
        if track is None or len(track) == 0:
            continue
        tt = _relative_t(track.t_s, t0)
        soc = 100 * np.asarray(track.soc, dtype=float)
        out["soc"].append(Series(flight.label, *_finite_pairs(tt, soc), main))
        if len(flights) == 1:
            band = 300 * np.asarray(track.soc_sigma, dtype=float)
            upper, lower = np.minimum(soc + band, 100.0), np.maximum(soc - band, 0.0)
            out["soc"].append(Series("+3σ", *_finite_pairs(tt, upper), "gray"))
            out["soc"].append(Series("-3σ", *_finite_pairs(tt, lower), "gray"))
        out["sop"].append(Series(f"{flight.label} SOP", *_finite_pairs(tt, track.sop_power_w),
                                 main))
    return out


def track_scene(flights: Sequence[AnalysedFlight]) -> MapScene:
    """The flown tracks in the local frame (metres from each flight's takeoff)."""
    scene = MapScene()
    for index, flight in enumerate(flights):
        pos = flight.series.position
        if len(pos) == 0:
            continue
        xy = np.column_stack([pos.x_m, pos.y_m])
        xy = xy[np.all(np.isfinite(xy), axis=1)]
        if len(xy) == 0:
            continue
        scene.routes[SLOTS[index]] = xy
        if index == 0:
            scene.takeoff = (float(xy[0, 0]), float(xy[0, 1]))
            scene.landing = (float(xy[-1, 0]), float(xy[-1, 1]))
    return scene


def _figure(label: str, a: Any, b: Any, decimals: int = 1) -> Figure:
    def number(value: Any) -> float | None:
        try:
            number = float(value)
        except (TypeError, ValueError):
            return None
        return number if math.isfinite(number) else None

    return Figure(label, number(a), number(b), decimals)


def compare(a: AnalysedFlight, b: AnalysedFlight) -> list[Figure]:
    """The paper's comparison rows with A as the reference: (A - B) / A in %."""
    fa, fb = a.analysis.figures(), b.analysis.figures()
    rows = [_figure(label, fa[key], fb[key], 2 if key.endswith("_wh") else 1)
            for key, label in METRICS]
    return rows


def summary(flight: AnalysedFlight) -> list[Figure]:
    """One flight's figures (the B column empty)."""
    f = flight.analysis.figures()
    return [
        _figure("distance (m)", f["distance_m"], None),
        _figure("flight time (s)", f["flight_time_s"], None),
        _figure("energy (Wh)", f["energy_wh"], None, 2),
        _figure("SOC start (%)", f["soc_start_pct"], None),
        _figure("SOC left (%)", f["soc_end_pct"], None),
        _figure("peak power (W)", f["peak_power_w"], None, 0),
        _figure("SOP min (W)", f["sop_min_w"], None, 0),
    ]
