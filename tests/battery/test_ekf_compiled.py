"""The compiled parts of the battery estimator (battery.ekf_kernel, battery.compiled) as a
caller meets them: the inputs the numpy step took, no compile after import, and a cache
where the installation is read-only. Their numbers against the numpy step are checked in
tests/battery/test_ekf_reference.py."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from battery.ekf import CellEkf
from battery.ekf_kernel import (
    binding_limits,
    cell_limits,
    drift_from_siblings,
    evaluate_table,
    first_lowest,
    numpy_sum,
    pack_limits,
    sop_inputs,
    step_cells,
    step_pack,
)
from battery.estimator import PackEstimator
from battery.measurement import Measurement
from battery.pack import load_pack_spec

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def spec():
    return load_pack_spec()


def test_the_step_takes_what_the_numpy_step_took_with_the_same_numbers(spec):
    """Lists and tuples, integer currents and masks, a row of a recorded (N, k) array (not
    contiguous) and per-filter currents: converted, not refused, and nothing is compiled
    for them (each compiled function keeps its one signature)."""
    model = spec.cell_model()
    plain = CellEkf(model, np.full(4, 0.8), np.full(4, 0.1), None, True, True, True, True)
    other = CellEkf(model, np.full(4, 0.8), np.full(4, 0.1), None, True, True, True, True)
    rng = np.random.default_rng(1)
    volts = 3.9 + 0.01 * rng.standard_normal((4, 50))  # column k is step k: strided rows
    for k in range(50):
        v = volts[:, k]
        mask = np.array([True, k % 7 != 0, True, True])
        current = 12 + k % 3
        plain.step(0.1, float(current), float(current), np.ascontiguousarray(v), mask)
        if k % 3 == 0:
            other.step(0.1, current, current, v.tolist(), mask.tolist())
        elif k % 3 == 1:
            other.step(0.1, np.full(4, current), np.full(4, current), v, mask.astype(int))
        else:
            other.step(0.1, current, current, tuple(v.tolist()), tuple(mask.tolist()))
        np.testing.assert_array_equal(other.x, plain.x)
        np.testing.assert_array_equal(other.p, plain.p)
    for function in (step_cells, evaluate_table, drift_from_siblings, cell_limits,
                     binding_limits, step_pack, sop_inputs, pack_limits):
        assert len(function.signatures) == 1, function


def test_the_first_live_sample_compiles_nothing(spec):
    """Compiled at import: a new estimator's first samples (every mode) find the machine
    code there; numba would otherwise add signatures as it compiled them."""
    before = {f: len(f.overloads) for f in (step_cells, evaluate_table, drift_from_siblings,
                                            step_pack, sop_inputs, cell_limits, binding_limits,
                                            pack_limits)}
    for current, cells in ((10.0, [3.9, 3.91, 3.9, 3.89]), (10.0, None), (None, [3.9] * 4)):
        est = PackEstimator(spec, initial_soc=0.8)
        for k in range(3):
            est.update(Measurement(0.1 * k, current, cells, 15.6))
        assert est.estimate is not None and np.isfinite(est.estimate.soc)
    assert {f: len(f.overloads) for f in before} == before


def test_the_packed_step_is_the_step_then_the_sibling_check_and_the_readout(spec):
    """CellEkf.step_pack (PackEstimator's per-sample call) gives step's x and P, the sibling
    check's drift and findings, the cells' SOC and sigma and np.argmin's weakest cell, to
    the bit: masked cells, a cell drifting apart, with and without the check."""
    model = spec.cell_model()
    packed = CellEkf(model, np.full(4, 0.8), np.full(4, 0.1), None, True, True, True, True)
    plain = CellEkf(model, np.full(4, 0.8), np.full(4, 0.1), None, True, True, True, True)
    rng = np.random.default_rng(5)
    drift, found, newly = np.zeros(4), np.zeros(4, bool), np.zeros(4, bool)
    want_drift, want_found, want_newly = drift.copy(), found.copy(), newly.copy()
    readout = np.empty((2, 4))
    total = 0
    for k in range(300):
        v = 3.9 + 0.01 * rng.standard_normal(4) - 0.002 * k * (np.arange(4) == 1)
        mask = rng.random(4) > 0.2
        dt, i_prev, i_now = 0.05 + 0.2 * rng.random(), 12.0 + k % 3, 12.0 + (k + 1) % 3
        compare = k % 50 != 7
        before = packed.x
        weakest, count = packed.step_pack(dt, i_prev, i_now, v, mask,
                                          (drift, 30.0, 0.25, found, newly) if compare else None,
                                          readout)
        plain.step(dt, i_prev, i_now, v, mask)
        want_count = drift_from_siblings(plain.normalized_innovation, mask, want_drift,
                                         min(1.0, dt / 30.0), 0.25, want_found,
                                         want_newly) if compare else 0
        assert packed.x is not before  # new arrays every step, as step's
        np.testing.assert_array_equal(packed.x, plain.x)
        np.testing.assert_array_equal(packed.p, plain.p)
        np.testing.assert_array_equal(packed.normalized_innovation, plain.normalized_innovation)
        np.testing.assert_array_equal(readout, [plain.soc, plain.soc_sigma])
        assert weakest == int(np.argmin(plain.soc)) and count == want_count
        np.testing.assert_array_equal(drift, want_drift)
        np.testing.assert_array_equal(found, want_found)
        total += count
    assert total >= 1 and found[1]  # the drifting cell was found


def test_the_compiled_sum_is_numpys_to_the_bit():
    """numpy_sum (the SOP's pack power) adds in np.sum's order: 8 partial sums from 8 values on."""
    rng = np.random.default_rng(4)
    for n in [*range(1, 41), 64, 127, 128]:
        for _ in range(200):
            a = rng.standard_normal(n) * 10.0 ** rng.uniform(-3, 3, n)
            assert numpy_sum(a) == np.sum(a), n


def test_first_lowest_is_numpys_argmin():
    rng = np.random.default_rng(3)
    cases = [[3.0, 1.0, 1.0, 2.0], [np.nan, 1.0, 0.0], [1.0, np.nan, 0.0, np.nan], [2.0, 2.0],
             [5.0], [1.0, 0.0, np.nan], [-np.inf, -np.inf, 0.0]]
    cases += [np.where(rng.random(6) < 0.1, np.nan, rng.integers(0, 3, 6)).tolist()
              for _ in range(200)]
    for values in cases:
        a = np.array(values, dtype=float)
        assert first_lowest(a) == int(np.argmin(a)), values
        assert first_lowest(a[::-1]) == int(np.argmin(a[::-1])), values  # strided


def _can_mount_read_only() -> bool:
    if shutil.which("unshare") is None:
        return False
    probe = subprocess.run(["unshare", "-m", "true"], capture_output=True)
    return probe.returncode == 0


@pytest.mark.skipif(not _can_mount_read_only(), reason="needs a mount namespace (unshare -m)")
@pytest.mark.parametrize("package", ["battery", "planner"])  # planner/compiled.py makes the same choice
def test_a_read_only_install_with_a_read_only_home_still_caches(tmp_path, package):
    """numba caches beside the source or in the user's cache directory and raises
    RuntimeError at import when neither can be written (the app would not start):
    battery.compiled then caches in the user's folder in the temporary directory. The
    package is copied into a folder mounted read-only (root ignores file modes), which is
    also HOME."""
    ro = tmp_path / "ro"
    shutil.copytree(ROOT / package, ro / package, ignore=shutil.ignore_patterns("__pycache__"))
    (ro / "home").mkdir()
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    script = tmp_path / "probe.py"
    script.write_text(
        "import errno, sys\n"
        "sys.path.insert(0, sys.argv[1])\n"
        "import numba\n"
        f"import {package}.compiled as c\n"
        "try:\n"
        "    open(sys.argv[1] + '/w', 'w')\n"
        "    read_only = False\n"
        "except OSError as e:\n"
        "    read_only = e.errno == errno.EROFS\n"
        "print(c.CACHE, numba.config.CACHE_DIR, read_only)\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env.update(HOME=str(ro / "home"), XDG_CACHE_HOME=str(ro / "home" / ".cache"),
               TMPDIR=str(tmp), PYTHONDONTWRITEBYTECODE="1")
    shell = (f"mount --bind {ro} {ro} && mount -o remount,ro,bind {ro} && "
             f"exec {sys.executable} {script} {ro}")
    run = subprocess.run(["unshare", "-m", "sh", "-c", shell], env=env,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    cached, folder, read_only = run.stdout.split()
    assert read_only == "True"  # the package's folder could not be written
    assert cached == "True" and folder == str(tmp / f"eepp-numba-cache-{os.getuid()}")


def test_the_estimators_sop_reads_the_filters_state_as_its_properties_say(spec):
    """PackEstimator's SOP of a CellEkf (its state and table read by the compiled
    sop_inputs) is battery.sop.discharge_limits of the filter's properties (SOC, sigma,
    physical RC voltages, resistance factor, OCV bias, true current) through the cell
    model's own ECM and OCV curve."""
    from battery.sop import discharge_limits

    rng = np.random.default_rng(2)
    for soc_limit in ("paper", "horizon"):
        est = PackEstimator(spec, initial_soc=0.6, soc_limit=soc_limit)
        for k in range(120):
            current = 5.0 + 25.0 * (k % 40 > 20)
            cells = (3.85 - 0.002 * current + 0.005 * rng.standard_normal(4)).tolist()
            est.update(Measurement(0.1 * k, current, cells, None))
        f = est.filter
        assert isinstance(f, CellEkf)
        got = est.sop
        want = discharge_limits(
            f.model, f.soc, f.soc_sigma, f.v_c1, f.v_c2, c_rate=spec.c_rate,
            v_min_v=np.asarray(spec.v_min_v), v_max_v=np.asarray(spec.v_max_v),
            z_min=spec.z_min, horizon_s=est.horizon_s, soc_limit=soc_limit,
            resistance_factor=f.resistance_factor,
            ocv_bias_v=f.x[:, f.state_names.index("ocv_bias")],
            current_a=est.estimate.current_a + f.current_offset_a)
        assert got.cell_limit == want.cell_limit and got.weakest_cell == want.weakest_cell
        np.testing.assert_allclose(got.cell_current_a, want.cell_current_a, rtol=1e-12)
        np.testing.assert_allclose([got.current_a, got.power_w], [want.current_a, want.power_w],
                                   rtol=1e-12)
