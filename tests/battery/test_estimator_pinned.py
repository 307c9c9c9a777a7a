"""PackEstimator's published estimates pinned: every field of every fourth estimate (and the
last) on recorded telemetry, in every mode, against the numbers the estimator gave before
its update was moved into compiled code (commit 5a9ec11's estimator, the file
estimator_pinned.npz beside this one). The update must give them to 1e-12 relative.

The telemetry is stored in the file too (simulated with the project's pack model, then
recorded), so a change to the simulator does not move these numbers. A deliberate change of
the estimator's numbers rewrites the file: `.venv/bin/python -m tests.battery.test_estimator_pinned`
(say why in the commit).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from battery.estimator import PackEstimate, PackEstimator
from battery.measurement import Measurement
from battery.pack import PackSpec, load_pack_spec

PINNED = Path(__file__).with_name("estimator_pinned.npz")
EVERY = 4  # every fourth estimate is pinned (and the last): a deviation carries on in the state
FLOATS = ("t_s", "soc", "soc_sigma", "sop_current_a", "sop_power_w", "current_a")
INTS = ("weakest_cell", "skipped_samples", "missing_current_samples")
STRINGS = ("mode", "current_mode", "sop_limit", "flags")


def _record() -> dict[str, np.ndarray]:
    """The telemetry the cases read: a gappy 10 Hz cruise (the bench's sensor), and a 1 Hz
    steady flight with one worn cell (found unlike its siblings and filtered again)."""
    from battery.evaluation import SensorNoise, telemetry
    from battery.flights import power_profile
    from battery.pack import Pack
    from battery.simulate import simulate_power_trace

    spec = load_pack_spec()
    sensor = SensorNoise(cell_voltage_sigma_v=0.005, current_sigma_a=0.1, current_bias_a=0.2,
                         drop_fraction=0.2)
    t, p = power_profile("cruise", 1.5, seed=3)
    _, samples = telemetry(simulate_power_trace(spec, t, p, seed=3), sensor, 3)
    cruise = np.array([[m.t_s, m.current_a, m.pack_voltage_v, *m.cell_voltages_v]
                       for m in samples])
    rng = np.random.default_rng(7)
    pack = Pack(spec, seed=7, initial_soc=0.9)
    pack.weaken_cell(2, capacity_factor=0.7, resistance_factor=2.0)
    rows, t_s = [], 0.0
    for power, seconds in ((0.0, 1.0), (195.0, 13.0), (157.0, 150.0)):
        for _ in range(int(seconds)):
            s = pack.step_power(power, 1.0)
            v = s.cell_voltages_v + 0.005 * rng.standard_normal(spec.ns)
            rows.append([t_s, s.current_a, float(np.sum(v)), *v.tolist()])
            t_s += 1.0
    return {"cruise": cruise, "worn": np.array(rows)}


def _damaged(m: Measurement, k: int) -> Measurement:
    """The telemetry's faults: MAVLink's 10 slots, cells not measured (None, NaN, 0 V), a
    missing current, the pack voltage in slot 0 (the first sample whole: it fixes the mode)."""
    assert m.cell_voltages_v is not None
    if k == 0:
        return m
    cells: list[float | None] = list(m.cell_voltages_v) + [None] * 6
    if k % 3 == 0:
        cells[1] = None
    if k % 7 == 0:
        cells[2] = float("nan")
    if k % 13 == 0:
        cells[3] = 0.0
    if k % 17 == 0:
        cells = [m.pack_voltage_v] + [None] * 9
    if k % 19 == 0:
        cells = [None] * 10
    return Measurement(m.t_s, None if k % 11 == 5 else m.current_a, cells, m.pack_voltage_v)


def _cases(spec: PackSpec, tele: dict[str, np.ndarray]) -> dict[str, list[PackEstimate]]:
    def samples(name: str) -> list[Measurement]:
        return [Measurement(float(r[0]), float(r[1]), r[3:].tolist(), float(r[2]))
                for r in tele[name]]

    def run(est: PackEstimator, ms: list[Measurement]) -> list[PackEstimate]:
        return [est.update(m) for m in ms]

    cruise = samples("cruise")
    # the same sample again and one from the past: skipped and counted
    repeated = cruise[:40] + [cruise[39], cruise[20]] + cruise[40:]
    return {
        "per_cell": run(PackEstimator(spec, initial_soc=0.7, initial_soc_sigma=0.3), repeated),
        "per_cell_faults": run(PackEstimator(spec, initial_soc=0.9, initial_soc_sigma=0.05),
                               [_damaged(m, k) for k, m in enumerate(cruise)]),
        "horizon_every_sample": run(PackEstimator(spec, soc_limit="horizon", sop_interval_s=0.0,
                                                  sop_horizon_s=5.0), cruise),
        "paper_states": run(PackEstimator(spec, estimate_resistance=False, estimate_offset=False,
                                          estimate_capacity=False, estimate_ocv_bias=False),
                            cruise),
        "worn_cell": run(PackEstimator(spec), samples("worn")),
        "voltage_only": run(PackEstimator(spec, initial_soc=0.8),
                            [Measurement(m.t_s, None, m.cell_voltages_v, m.pack_voltage_v)
                             for m in cruise]),
        "pack_voltage_only": run(PackEstimator(spec, initial_soc=0.8),
                                 [Measurement(m.t_s, m.current_a, None, m.pack_voltage_v)
                                  for m in cruise]),
        "ocv_bank": run(PackEstimator(spec, ocv_bank=True), cruise),
    }


def _table(estimates: list[PackEstimate]) -> tuple[np.ndarray, np.ndarray]:
    """(floats, strings) of the pinned estimates: the scalars, then the cells' SOC and sigma."""
    kept = estimates[::EVERY] + estimates[-1:]
    floats = np.array([[getattr(e, f) for f in FLOATS]
                       + [-1 if e.weakest_cell is None else e.weakest_cell, e.skipped_samples,
                          e.missing_current_samples]
                       + list(e.cell_soc) + list(e.cell_sigma) for e in kept], dtype=float)
    strings = np.array(["|".join((e.mode, e.current_mode, e.sop_limit, ",".join(e.flags)))
                        for e in kept])
    return floats, strings


@pytest.fixture(scope="module")
def pinned():
    with np.load(PINNED) as f:
        return dict(f)


@pytest.fixture(scope="module")
def computed(pinned):
    tele = {name: pinned[f"telemetry_{name}"] for name in ("cruise", "worn")}
    return {name: _table(e) for name, e in _cases(load_pack_spec(), tele).items()}


CASES = ("per_cell", "per_cell_faults", "horizon_every_sample", "paper_states", "worn_cell",
         "voltage_only", "pack_voltage_only", "ocv_bank")


@pytest.mark.parametrize("case", CASES)
def test_published_estimates_are_the_pinned_ones(case, pinned, computed):
    floats, strings = computed[case]
    want_floats, want_strings = pinned[f"{case}_floats"], pinned[f"{case}_strings"]
    assert floats.shape == want_floats.shape
    np.testing.assert_array_equal(strings, want_strings)
    np.testing.assert_allclose(floats, want_floats, rtol=1e-12, atol=0.0)


def test_the_cases_cover_what_they_are_for(computed):
    """The pinned flights do reach the paths they pin: a worn cell found unlike its
    siblings, skipped samples, held currents, every SOP limit, every mode."""
    flags = {c: set(",".join(s.split("|")[3] for s in computed[c][1]).split(",")) for c in CASES}
    assert "cell_unlike_siblings" in flags["worn_cell"]
    assert "cell_unlike_siblings" not in flags["per_cell"]
    assert {"skipped_samples"} <= flags["per_cell"]
    assert {"current_held"} <= flags["per_cell_faults"]
    assert "voltage_only" in flags["voltage_only"] and "pack_voltage_only" in flags["pack_voltage_only"]
    limits = {s.split("|")[2] for c in CASES for s in computed[c][1]}
    assert {"c_rate", "soc", "voltage"} <= limits, limits
    assert {s.split("|")[0] for s in computed["per_cell_faults"][1]} == {"per_cell"}
    assert all(math.isfinite(x) for c in CASES for x in computed[c][0][:, 1])


def _write() -> None:
    tele = _record()
    out = {f"telemetry_{name}": rows for name, rows in tele.items()}
    for name, estimates in _cases(load_pack_spec(), tele).items():
        out[f"{name}_floats"], out[f"{name}_strings"] = _table(estimates)
    np.savez_compressed(PINNED, **out)
    print(f"wrote {PINNED} ({PINNED.stat().st_size:,} bytes)", file=sys.stderr)


if __name__ == "__main__":
    _write()
