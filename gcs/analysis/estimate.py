"""The battery helper's per-cell EKF run over a whole recorded flight, and a smoother.

Forward pass: `battery.estimator.PackEstimator.update` on every battery sample, in vehicle
time, exactly as the live estimator would have seen it. Smoother: with a measured current,
SOC follows coulomb counting almost exactly between samples, so what the filter learns late
in the flight (where the OCV curve is steeper and the filter has converged) also pins down
the SOC early on. A Rauch-Tung-Striebel backward pass over each cell's SOC (the filter's
stored mean and variance, the coulomb-counting transition with the filter's own current and
random-walk noise) carries it back. It is an approximation (the RC-branch states and their
cross-covariance are left out), used only where the current is measured; without a current
sensor the SOC transition is the estimate itself and a backward pass adds nothing honest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from battery.ekf import EkfNoise
from battery.estimator import CURRENT_MEASURED, PackEstimator
from battery.measurement import Measurement
from battery.pack import PackSpec, load_pack_spec
from gcs.analysis.health import PackHealth, pack_health
from gcs.logs.series import FlightSeries
from gcs.logs.sidecar import pack_section

DEFAULT_PACK = "f450_4s1p_3300"
SMOOTHER_GATE_SIGMA = 3.0
SMOOTHER_SOC_SLACK = 0.05  # how far outside 0..1 a smoothed SOC may stray (model error)


@dataclass
class SocTrack:
    """The estimator's output at every battery sample (SOC as fractions)."""

    t_s: np.ndarray
    soc: np.ndarray
    soc_sigma: np.ndarray
    cell_soc: np.ndarray  # (N, ns)
    cell_sigma: np.ndarray
    sop_power_w: np.ndarray
    sop_current_a: np.ndarray
    current_a: np.ndarray  # the current the filter used (measured, held or estimated)
    mode: str  # per_cell | pack_voltage_only
    current_mode: str  # current_measured | voltage_only
    skipped_samples: int = 0
    soc_smooth: np.ndarray | None = None
    soc_smooth_sigma: np.ndarray | None = None
    cell_soc_smooth: np.ndarray | None = None
    cell_sigma_smooth: np.ndarray | None = None
    # the capacity and resistance the forward pass ended the flight with (the logbook's)
    health: PackHealth | None = None

    def __len__(self) -> int:
        return len(self.t_s)

    @property
    def smoothed(self) -> bool:
        return self.soc_smooth is not None

    def start(self) -> tuple[float, float]:
        """Pack SOC and sigma at the first sample: smoothed when there is a smoother (the
        forward filter has only seen one sample there), else the forward pass."""
        if self.soc_smooth is not None and self.soc_smooth_sigma is not None:
            return float(self.soc_smooth[0]), float(self.soc_smooth_sigma[0])
        return float(self.soc[0]), float(self.soc_sigma[0])

    def end(self) -> tuple[float, float]:
        """At the last sample the forward pass has seen everything (smoothed = forward)."""
        return float(self.soc[-1]), float(self.soc_sigma[-1])


def choose_spec(series: FlightSeries, spec: PackSpec | None = None) -> tuple[PackSpec, str]:
    """The pack spec to analyse with and where it came from. The log's cell count wins
    over the spec's: a 6S log with a 4S spec keeps the spec's cell model and capacity, with
    six cells in series (and says so)."""
    if spec is not None:
        source = f"given ({spec.name})"
    elif (section := pack_section(series.sidecar)) is not None:
        spec = PackSpec.from_profile_section(section)
        source = f"recording's vehicle profile ({spec.name})"
    else:
        spec = load_pack_spec(DEFAULT_PACK)
        named = (series.sidecar or {}).get("profile")
        if named:  # a recording that names its profile but not the pack (older app sidecars)
            source = (f"default pack ({spec.name}; the recording names profile {named!r} "
                      "but not its pack)")
            series.note(f"pack: {source}")  # said where it is read, not only in the figures
        else:
            source = f"default pack ({spec.name}; the log does not say which pack flew)"
    n = series.cell_count
    if n and n != spec.ns:
        spec = spec.with_overrides(
            {"ns": n, "v_min_v": min(spec.v_min_v), "v_max_v": max(spec.v_max_v)},
            "pack spec resized to the log's cell count",
        )
        source += f", resized to the log's {n} cells (capacity and cell model assumed)"
    if series.pack_voltage_only:
        series.note(f"pack voltage shared over the spec's {spec.ns} cells (no per-cell voltages)")
    return spec, source


def run_estimator(
    series: FlightSeries, spec: PackSpec, noise: EkfNoise | None = None
) -> SocTrack | None:
    """Forward pass over every battery sample with a voltage; None when there is none."""
    b = series.battery
    ok = np.isfinite(b.pack_voltage_v)
    if b.cell_voltages_v is not None:
        ok |= np.isfinite(b.cell_voltages_v).any(axis=1)
    idx = np.flatnonzero(ok)
    if not len(idx):
        return None
    estimator = PackEstimator(spec, noise=noise)
    n, ns = len(idx), spec.ns
    out = {k: np.empty(n) for k in ("soc", "sigma", "sop_p", "sop_i", "cur")}
    cell_soc, cell_sigma = np.empty((n, ns)), np.empty((n, ns))
    cells = b.cell_voltages_v
    for j, i in enumerate(idx):
        current = b.current_a[i]
        est = estimator.update(
            Measurement(
                t_s=float(b.t_s[i]),
                current_a=float(current) if np.isfinite(current) else None,
                cell_voltages_v=None if cells is None else cells[i].tolist(),
                pack_voltage_v=float(b.pack_voltage_v[i]) if np.isfinite(b.pack_voltage_v[i]) else None,
            )
        )
        out["soc"][j], out["sigma"][j] = est.soc, est.soc_sigma
        out["sop_p"][j], out["sop_i"][j], out["cur"][j] = est.sop_power_w, est.sop_current_a, est.current_a
        cell_soc[j], cell_sigma[j] = est.cell_soc, est.cell_sigma
    track = SocTrack(
        t_s=b.t_s[idx],
        soc=out["soc"],
        soc_sigma=out["sigma"],
        cell_soc=cell_soc,
        cell_sigma=cell_sigma,
        sop_power_w=out["sop_p"],
        sop_current_a=out["sop_i"],
        current_a=out["cur"],
        mode=estimator.mode,
        current_mode=estimator.current_mode,
        skipped_samples=estimator.skipped_samples,
        health=pack_health(estimator, float(b.t_s[-1] - b.t_s[0]), spec),
    )
    if track.current_mode == CURRENT_MEASURED and n >= 3:
        assert estimator.filter is not None  # a current mode is set with the first filter
        model = estimator.filter.model
        k_cell = np.asarray(model.eta / (3600.0 * np.asarray(model.capacity_ah)), dtype=float)
        if track.cell_soc.shape[1] != np.size(k_cell):  # pack-voltage-only: one average cell
            k_cell = np.full(track.cell_soc.shape[1], float(np.mean(k_cell)))
        _smooth(track, k_cell, estimator.noise)
        _check_smoother(series, track)
    return track


def _check_smoother(series: FlightSeries, track: SocTrack) -> None:
    """A smoothed SOC outside the forward pass's own 3 sigma, or outside 0..100 %, means
    the cell model and the coulomb count disagree (a wrong capacity, a biased current
    sensor): keep the forward pass alone and say so, rather than report a confident wrong
    start."""
    zs, zf = track.cell_soc_smooth, track.cell_soc
    if zs is None:  # nothing smoothed, nothing to check
        return
    gap = np.abs(zs - zf) / np.maximum(track.cell_sigma, 1e-6)
    worst = float(100 * np.nanmax(np.abs(zs - zf)))
    if np.nanmax(gap) > SMOOTHER_GATE_SIGMA:
        why = f"it differs from the forward pass by up to {worst:.1f} % SOC (more than 3 sigma)"
    elif np.nanmax(zs) > 1.0 + SMOOTHER_SOC_SLACK or np.nanmin(zs) < -SMOOTHER_SOC_SLACK:
        why = f"it leaves 0..100 % (from {100 * np.nanmin(zs):.0f} to {100 * np.nanmax(zs):.0f} %)"
    else:
        return
    series.note(
        f"smoother dropped: {why}, so the pack spec's capacity or the current sensor does "
        "not fit this pack"
    )
    track.soc_smooth = track.soc_smooth_sigma = None
    track.cell_soc_smooth = track.cell_sigma_smooth = None


def _smooth(track: SocTrack, k_cell: np.ndarray, noise: EkfNoise) -> None:
    """RTS backward pass over each cell's SOC (see the module docstring)."""
    z, p = track.cell_soc, track.cell_sigma**2
    zs, ps = z.copy(), p.copy()
    dt = np.diff(track.t_s)
    for k in range(len(dt) - 1, -1, -1):
        if dt[k] <= 0.0:
            zs[k], ps[k] = zs[k + 1], ps[k + 1]
            continue
        drop = k_cell * dt[k]
        q = (drop * noise.current_sigma_a) ** 2 + noise.soc_rw_per_sqrt_s**2 * dt[k]
        p_pred = p[k] + q
        gain = p[k] / p_pred
        zs[k] = z[k] + gain * (zs[k + 1] - (z[k] - drop * track.current_a[k]))
        ps[k] = p[k] + gain**2 * (ps[k + 1] - p_pred)
    sigma = np.sqrt(np.maximum(ps, 0.0))
    weakest = np.argmin(zs, axis=1)
    rows = np.arange(len(zs))
    track.cell_soc_smooth, track.cell_sigma_smooth = zs, sigma
    track.soc_smooth, track.soc_smooth_sigma = zs[rows, weakest], sigma[rows, weakest]
