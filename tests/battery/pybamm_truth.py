"""PyBaMM as the independent truth: an electrochemical cell, not our ECM.

The cell is PyBaMM's SPMe (single particle model with electrolyte) with the published
Chen2020 parameter set: an LG M50 21700 cell, NMC811 / graphite-SiOx, 5 Ah nominal
(C.-H. Chen et al., "Development of Experimental Techniques for Parameterization of
Multi-scale Lithium-ion Battery Models", J. Electrochem. Soc. 167, 080534, 2020; shipped
with PyBaMM as `pybamm.ParameterValues("Chen2020")`). Its OCV curve and its dynamics
(solid diffusion with time constants of 20 min to 2 h, electrolyte polarisation,
Butler-Volmer kinetics) are not those of our 2-RC table, which is the point.

The true SOC is the stoichiometry window PyBaMM itself uses for `initial_soc` (the cell's
OCV between its 2.5 V and 4.2 V limits): SOC = z0 - charge / capacity_ah, with
capacity_ah = (x_100 - x_0) Q_negative from `get_min_max_stoichiometries`.

Every run is cached for the session (lru_cache), and a flight also on disk for the test
run's other xdist workers (RUN_CACHE, set by tests/battery/conftest.py): a flight takes
2-8 s, and the fit and SOP tests fly the same ones. Every flight is one built model
(_chunk_simulation, compiled to C once: about 6 s of gcc on the first flight of a machine),
every hold from rest one per temperature and every hold after a flight one for all flights:
a PyBaMM model costs about 2 s to build, a solve of it ms to s.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import pybamm

PARAMETER_SET = "Chen2020"
CUTOFF_V = (2.5, 4.2)
RUN_CACHE: Path | None = None  # a folder of this test run (never kept beyond it)


@dataclass(frozen=True)
class CellRun:
    """A run of one cell: every array has one row per output time."""

    t_s: np.ndarray
    current_a: np.ndarray  # discharge positive
    voltage_v: np.ndarray
    soc: np.ndarray  # the true SOC (fraction)
    capacity_ah: float

    def noisy(self, seed: int, voltage_sigma_v: float = 0.0, current_sigma_a: float = 0.0,
              current_offset_a: float = 0.0, current_gain: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """What a sensor would read: (current, voltage) with seeded noise, offset and gain
        (the measured current is gain x true + offset)."""
        rng = np.random.default_rng(seed)
        i = current_gain * self.current_a + current_offset_a
        i = i + current_sigma_a * rng.standard_normal(i.size)
        v = self.voltage_v + voltage_sigma_v * rng.standard_normal(self.voltage_v.size)
        return i, v


@lru_cache(maxsize=1)
def parameter_values() -> pybamm.ParameterValues:
    return pybamm.ParameterValues(PARAMETER_SET)


@lru_cache(maxsize=1)
def _window() -> tuple[float, float, float, float, float]:
    """x_0, x_100, y_100, y_0 and the capacity (Ah) between them."""
    p = parameter_values()
    x0, x100, y100, y0 = (float(v) for v in pybamm.lithium_ion.get_min_max_stoichiometries(p))
    q_neg = float(p.evaluate(pybamm.LithiumIonParameters().n.prim.Q_init))
    return x0, x100, y100, y0, (x100 - x0) * q_neg


def capacity_ah() -> float:
    return _window()[4]


def ocv(soc: np.ndarray) -> np.ndarray:
    """The cell's true open-circuit voltage U_p(y) - U_n(x) at SOC `soc` (25 degC)."""
    p = parameter_values()
    x0, x100, y100, y0, _ = _window()
    z = np.atleast_1d(np.asarray(soc, dtype=float))
    x = pybamm.Array(x0 + z * (x100 - x0))
    y = pybamm.Array(y0 - z * (y0 - y100))
    u_p = p.evaluate(p["Positive electrode OCP [V]"](y))
    u_n = p.evaluate(p["Negative electrode OCP [V]"](x))
    return np.asarray(u_p - u_n, dtype=float).ravel()


@lru_cache(maxsize=2)
def _sim_parameters(temperature_c: float = 25.0) -> pybamm.ParameterValues:
    """The set the runs use: the SOC window is taken (above) from the published cut-offs;
    a start at SOC 1 sits exactly on the 4.2 V one, which PyBaMM would read as an event.
    The cell is isothermal at `temperature_c` (Chen2020's exchange currents follow
    Arrhenius, 35 kJ/mol; its OCPs have no entropic term, so the SOC window is the same)."""
    p = parameter_values().copy()
    p["Upper voltage cut-off [V]"] = 4.4
    for key in ("Ambient temperature [K]", "Initial temperature [K]"):
        p[key] = 273.15 + temperature_c
    return p


def _model() -> pybamm.BaseModel:
    return pybamm.lithium_ion.SPMe()


def sampled(solution: pybamm.Solution, *names: str) -> list[np.ndarray]:
    """The variables `names` once per output time: experiment steps and the steps of
    solve_held_current repeat their boundary time (to within rounding), one sample per ms."""
    keep = np.concatenate(([True], np.diff(solution["Time [s]"].entries) > 1e-3))
    return [solution[name].entries[keep] for name in names]


def _run(solution: pybamm.Solution, soc0: float) -> CellRun:
    # charge drawn, integrated by PyBaMM itself (exact for its current)
    t, i, v, q = sampled(solution, "Time [s]", "Current [A]", "Voltage [V]",
                         "Discharge capacity [A.h]")
    return CellRun(t, i, v, soc0 - q / capacity_ah(), capacity_ah())


@lru_cache(maxsize=4)
def bench_discharge(rate_c: float = 1.0, pulse_soc: float = 0.05, rest_min: float = 30.0,
                    soc0: float = 1.0, hppc_rates_c: tuple[float, ...] = (),
                    hppc_every: int = 2, temperature_c: float = 25.0) -> CellRun:
    """A GITT-like bench discharge: rest, then pulses of `pulse_soc` at `rate_c` each
    followed by `rest_min` of rest, down to the 2.5 V cut-off (the last pulse ends there).
    Sampled every second under load, every 5 s at rest (what a battery tester logs).

    With `hppc_rates_c`, after every `hppc_every`-th rest a hybrid pulse power
    characterisation: a 10 s discharge pulse at each rate, each followed by a rest, as in
    the HPPC test of the FreedomCAR Battery Test Manual for Power-Assist Hybrid Electric
    Vehicles (DOE/ID-11069, INEEL, October 2003, section 3.3: 10 s pulses at every 10 %
    of depth of discharge after a rest at open circuit; its rest between the discharge and
    the regen pulse is 40 s, here 2 min so that one pulse's relaxation is mostly over
    before the next starts; several discharge rates as its multi-rate variants do)."""
    q = capacity_ah()
    pulse_min = 60.0 * pulse_soc / rate_c
    steps = ["Rest for 10 minutes (5 second period)"]
    pulse = (f"Discharge at {rate_c * q:.6f} A for {pulse_min:.6f} minutes or until "
             f"{CUTOFF_V[0]} V (1 second period)")
    hppc = []
    for c in hppc_rates_c:
        hppc += [f"Discharge at {c * q:.6f} A for 10 seconds or until {CUTOFF_V[0]} V "
                 "(1 second period)", "Rest for 2 minutes (1 second period)"]
    for k in range(int(np.ceil(soc0 / pulse_soc))):
        steps += [pulse, f"Rest for {rest_min:g} minutes (5 second period)"]
        if hppc and k % hppc_every == hppc_every - 1:
            steps += hppc
    experiment = pybamm.Experiment(steps)
    sim = pybamm.Simulation(_model(), parameter_values=_sim_parameters(temperature_c),
                            experiment=experiment)
    return _run(sim.solve(initial_soc=soc0), soc0)


def flight_current(seed: int, minutes: float, dt_s: float = 0.1, hover_c: float = 1.2,
                   rest_s: float = 20.0) -> tuple[np.ndarray, np.ndarray]:
    """A multirotor-like cell current (A): on the ground for `rest_s`, then a hover near
    `hover_c` that wanders slowly, with seeded climbs and dashes up to ~2.6C and
    descents down to ~0.6C (the shapes of battery.flights, in C-rates of this cell)."""
    rng = np.random.default_rng(seed)
    q = capacity_ah()
    t = np.arange(0.0, rest_s + 60.0 * minutes + dt_s / 2, dt_s)
    c = np.full(t.size, hover_c)
    # slow wander of the hover load (wind, attitude): a smoothed random walk
    walk = np.cumsum(rng.standard_normal(t.size)) * np.sqrt(dt_s) * 0.01
    c += walk - np.convolve(walk, np.ones(600) / 600, mode="same")
    k = int(rest_s / dt_s) + int(20.0 / dt_s)
    while k < t.size:
        length = int(rng.uniform(4.0, 25.0) / dt_s)
        level = rng.choice([rng.uniform(1.8, 2.6), rng.uniform(0.6, 0.9)])
        c[k:k + length] = level + 0.05 * rng.standard_normal(min(length, t.size - k))
        k += length + int(rng.uniform(15.0, 60.0) / dt_s)
    c[t < rest_s] = 0.0
    return t, c * q


@lru_cache(maxsize=32)
def flight(seed: int, minutes: float = 10.0, soc0: float = 1.0, dt_s: float = 0.1,
           hover_c: float = 1.2, rest_s: float = 20.0) -> CellRun:
    """A flight of one cell from rest at `soc0` (see flight_current), sampled every dt_s."""
    key = (seed, minutes, soc0, dt_s, hover_c, rest_s)
    path = None if RUN_CACHE is None else RUN_CACHE / f"flight-{_digest(key)}.npz"
    if path is not None and path.exists():
        with np.load(path) as f:
            return CellRun(f["t_s"], f["current_a"], f["voltage_v"], f["soc"],
                           float(f["capacity_ah"]))
    run = _run(_flight_solution(*key), soc0)
    if path is not None:
        part = path.with_name(f"{path.stem}-{os.getpid()}.part")
        with open(part, "wb") as fh:
            np.savez(fh, **{k: np.asarray(v) for k, v in vars(run).items()})
        os.replace(part, path)  # whole, or not there: the other worker may read it now
    return run


def _digest(key: tuple) -> str:
    """The run's arguments, PyBaMM's version and this file (how the runs are made)."""
    text = repr((key, pybamm.__version__, Path(__file__).read_bytes()))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _flight_solution(seed: int, minutes: float, soc0: float, dt_s: float = 0.1,
                     hover_c: float = 1.2, rest_s: float = 20.0) -> pybamm.Solution:
    # one cache key however the arguments are given (flight and max_current_for differ)
    return _flight_solution_of((seed, float(minutes), float(soc0), float(dt_s),
                                float(hover_c), float(rest_s)))


@lru_cache(maxsize=32)
def _flight_solution_of(key: tuple[int, float, float, float, float, float]) -> pybamm.Solution:
    seed, minutes, soc0, dt_s, hover_c, rest_s = key
    t, i = flight_current(seed, minutes, dt_s, hover_c, rest_s)
    return solve_held_current(t, i, soc0)


def _solver(rtol: float, atol: float, compiled: bool = False) -> pybamm.IDAKLUSolver:
    """PyBaMM's IDAKLU at these tolerances; `compiled`: its model functions compiled to C
    (the system's C compiler, once per model and machine: PyBaMM keeps the library in
    $TMPDIR/pybamm_casadi_aot) rather than run by CasADi's virtual machine, the same
    functions (measured: the same voltages to 0.1 uV). PyBaMM falls back to the virtual
    machine where no compiler is found."""
    return pybamm.IDAKLUSolver(rtol=rtol, atol=atol, options={"compile": compiled})


def held_current(t: np.ndarray, i: np.ndarray) -> pybamm.Interpolant:
    """i[k] held from t[k] to t[k + 1] (a zero-order hold, as our ECM and a real
    current sensor's samples see it), as a PyBaMM current function."""
    tt = np.repeat(t, 2)[1:]
    ii = np.repeat(i, 2)[:-1]
    tt[1::2] -= HOLD_RAMP_S
    return pybamm.Interpolant(tt, ii, pybamm.t, interpolator="linear")


HOLD_RAMP_S = 1e-6  # a held current steps to the next sample over its last microsecond
# samples per solver step of solve_held_current: 20 against 10, a 12-min flight 6.2 s ->
# 3.9-4.6 s, its voltages within 13 uV (rtol 1e-6); 30 and 80 put whole samples on the
# wrong current (at 30 every ~10th sample: rounding in CasADi's interpolants, not found),
# which the check in solve_held_current catches
CHUNK_SAMPLES = 20
CHUNK_NAMES = tuple(f"Chunk current {k} [A]" for k in range(CHUNK_SAMPLES + 1))


@lru_cache(maxsize=2)
def _chunk_simulation(dt: float) -> pybamm.Simulation:
    """The SPMe under CHUNK_SAMPLES held samples of `dt` as input parameters (CHUNK_NAMES,
    each on a box of 4 knots in the chunk's own time), built once for every flight: a
    flight is its initial SOC and its inputs (see solve_held_current)."""
    m = CHUNK_SAMPLES
    chunk_start = pybamm.InputParameter("Chunk start [s]")
    tau = pybamm.t - chunk_start
    far = 1e7  # beyond any run: the boxes are flat (zero) outside the chunk, never extrapolated

    def box(k: int) -> pybamm.Interpolant:
        """1 while sample k of the chunk is held, ramping as held_current does; k = 0 is
        on from the chunk's start, k = m ramps in at its end (the next chunk's first)."""
        on, off = k * dt, (k + 1) * dt
        if k == 0:
            x, y = [-far, off - HOLD_RAMP_S, off, far], [1.0, 1.0, 0.0, 0.0]
        elif k == m:
            x, y = [-far, on - HOLD_RAMP_S, on, far], [0.0, 0.0, 1.0, 1.0]
        else:
            x = [-far, on - HOLD_RAMP_S, on, off - HOLD_RAMP_S, off, far]
            y = [0.0, 0.0, 1.0, 1.0, 0.0, 0.0]
        return pybamm.Interpolant(np.array(x), np.array(y), tau, interpolator="linear")

    p = _sim_parameters().copy()
    p["Current function [A]"] = sum(
        (pybamm.InputParameter(n) * box(k) for k, n in enumerate(CHUNK_NAMES)), pybamm.Scalar(0.0))
    # compiled: the flights are most of the truth's CPU (measured: a 12-min flight 13.7 s ->
    # 6.3 s, the compile about 4 s of gcc once); a hold is 15 solves of ms, not worth it
    return pybamm.Simulation(_model(), parameter_values=p, solver=_solver(1e-6, 1e-8, True))


def solve_held_current(t: np.ndarray, i: np.ndarray, initial_soc: float) -> pybamm.Solution:
    """The cell from rest at `initial_soc` under `held_current(t, i)`, output at every t
    (from 0; read it with `sampled`), solved CHUNK_SAMPLES samples per solver step.

    The same current as one `held_current` interpolant, but CasADi copies an interpolant's
    whole table at each evaluation (a 15-min flight at 0.1 s: 18 000 knots), which grows with
    the square of the length and suffers most on a busy machine (measured: a 15-min flight
    25 s -> 15 s on the loaded 2-core machine; 20 min alone 7.1 s -> 6.5 s); and a table is
    a model of its own to build for each flight (2 s). Here one model (_chunk_simulation) is
    stepped chunk by chunk: linear in the length. `t` must be evenly spaced (the flights'
    sensor samples)."""
    dt = float(t[1] - t[0])
    if t[0] != 0.0 or not np.allclose(np.diff(t), dt, rtol=0.0, atol=1e-9 * max(1.0, abs(t[-1]))):
        raise ValueError("solve_held_current: the sample times must start at 0 and be evenly spaced")
    m = CHUNK_SAMPLES
    sim = _chunk_simulation(dt)
    sol: pybamm.Solution = pybamm.EmptySolution()
    start = 0
    while start < t.size - 1:
        n = min(m, t.size - 1 - start)
        # a short last chunk: no sample after its end, so nothing ramps in there
        held = np.zeros(m + 1)
        held[:n] = i[start:start + n]
        if n == m:
            held[m] = i[start + m]
        inputs = dict(zip(CHUNK_NAMES, held.tolist(), strict=True))
        inputs["Chunk start [s]"] = float(sol.t[-1]) if start else 0.0
        if not start:  # this flight's initial state (the model is built at the first)
            sim.build(inputs=inputs, initial_soc=initial_soc)
        sol = sim.step(n * dt, t_eval=np.array([0.0, n * dt]), t_interp=np.arange(n + 1) * dt,
                       inputs=inputs, starting_solution=sol)
        start += n
    (held_a,) = sampled(sol, "Current [A]")
    if held_a.size != i.size or np.max(np.abs(held_a - i)) > 1e-6 * max(1.0, np.max(np.abs(i))):
        raise RuntimeError("solve_held_current: PyBaMM's current is not the held samples'")
    return sol


def max_current_for(seed: int, minutes: float, soc0: float, horizon_s: float, v_min: float,
                    i_hi: float) -> tuple[float, float]:
    """After `flight(seed, minutes, soc0)`: the largest constant current the cell holds for
    `horizon_s` without its voltage falling below `v_min`, and the voltage at the end of
    the horizon (bisection over PyBaMM runs started from the flight's final state)."""
    sim, start = _hold_after_flight(), _flight_end(seed, minutes, soc0)
    return _largest_current(lambda current: _hold(sim, current, horizon_s, start=start),
                            v_min, i_hi)


@lru_cache(maxsize=16)
def _flight_end(seed: int, minutes: float, soc0: float) -> pybamm.Solution:
    """The flight's final state (one time), what a hold after it starts from."""
    return _flight_solution(seed, minutes, soc0).last_state


@lru_cache(maxsize=1)
def _hold_after_flight() -> pybamm.Simulation:
    """The constant-current simulation (see _hold_simulation) that starts from a flight's
    final state: one for every flight (a flight is its starting state). Not the one from
    rest: a step from another model's state sets this model's initial state."""
    sim = _hold_simulation(_model())
    sim.build(inputs={"Current function [A]": 0.0})
    return sim


def max_current_from_rest(soc: float, horizon_s: float, v_min: float, i_hi: float,
                          temperature_c: float = 25.0) -> tuple[float, float]:
    """`max_current_for` from rest at `soc` (a pack before take-off)."""
    sim = _hold_from_rest(temperature_c)
    return _largest_current(lambda current: _hold(sim, current, horizon_s, soc), v_min, i_hi)


@lru_cache(maxsize=2)
def _hold_from_rest(temperature_c: float = 25.0) -> pybamm.Simulation:
    """The constant-current simulation from rest, for every SOC: built at its first solve,
    which gives it the SOC and the current (built without a current, PyBaMM warns); another
    SOC is another initial state of the same built model."""
    return _hold_simulation(_model(), temperature_c)


def _hold_simulation(model: pybamm.BaseModel, temperature_c: float = 25.0) -> pybamm.Simulation:
    """A simulation of `model` under a constant current that is an input parameter: built
    once (about 2 s), then each current is a solve of a few ms (the bisection's 15 runs).
    PyBaMM's default solver for the SPMe (IDAKLU, rtol 1e-4, atol 1e-6)."""
    q = _sim_parameters(temperature_c).copy()
    q["Current function [A]"] = "[input]"
    q["Lower voltage cut-off [V]"] = 0.0  # we look for the crossing ourselves
    return pybamm.Simulation(model, parameter_values=q, solver=_solver(1e-4, 1e-6))


def _hold(sim: pybamm.Simulation, current_a: float, horizon_s: float,
          soc: float | None = None, start: pybamm.Solution | None = None) -> tuple[float, float]:
    """(min, end) of the voltage over `horizon_s` (201 samples) of `current_a` held."""
    v = _hold_voltage(sim, current_a, horizon_s, soc, start)
    return float(v.min()), float(v[-1])


def _hold_voltage(sim: pybamm.Simulation, current_a: float, horizon_s: float,
                  soc: float | None = None, start: pybamm.Solution | None = None) -> np.ndarray:
    return np.asarray(_hold_solution(sim, current_a, horizon_s, soc, start)["Voltage [V]"].entries)


def _hold_solution(sim: pybamm.Simulation, current_a: float, horizon_s: float,
                   soc: float | None = None, start: pybamm.Solution | None = None
                   ) -> pybamm.Solution:
    """From rest at `soc`, or from the state `start` (its times then run on from its own:
    save=False leaves that state, at the flight's current, out of the result)."""
    inputs = {"Current function [A]": current_a}
    t_interp = np.linspace(0.0, horizon_s, 201)
    if start is not None:
        return sim.step(horizon_s, t_eval=np.array([0.0, horizon_s]), t_interp=t_interp,
                        inputs=inputs, starting_solution=start, save=False)
    return sim.solve(t_eval=[0.0, horizon_s], t_interp=t_interp, initial_soc=soc, inputs=inputs)


@dataclass(frozen=True)
class HoldRun:
    """A constant current held from a state: per output time (201 over the horizon)."""

    t_s: np.ndarray
    voltage_v: np.ndarray
    electrolyte_min_mol_m3: np.ndarray  # the lowest electrolyte concentration across the cell


def _hold_run(sim: pybamm.Simulation, current_a: float, horizon_s: float,
              soc: float | None = None, start: pybamm.Solution | None = None) -> HoldRun:
    s = _hold_solution(sim, current_a, horizon_s, soc, start)
    c_e = np.asarray(s["Electrolyte concentration [mol.m-3]"].entries)  # (x, t)
    t = np.asarray(s["Time [s]"].entries)
    return HoldRun(t - t[0], np.asarray(s["Voltage [V]"].entries), c_e.min(axis=0))


def hold_after_flight(seed: int, minutes: float, soc0: float, current_a: float,
                      horizon_s: float) -> HoldRun:
    """`current_a` held for `horizon_s` from the final state of `flight(seed, minutes, soc0)`."""
    return _hold_run(_hold_after_flight(), current_a, horizon_s,
                     start=_flight_end(seed, minutes, soc0))


def hold_from_rest(soc: float, current_a: float, horizon_s: float) -> HoldRun:
    """`current_a` held for `horizon_s` from rest at `soc`."""
    return _hold_run(_hold_from_rest(), current_a, horizon_s, soc)


def _largest_current(hold: Callable[[float], tuple[float, float]], v_min: float,
                     i_hi: float) -> tuple[float, float]:
    """Bisection: the largest current whose run (min voltage, end voltage) stays >= v_min."""
    lo, hi = 0.0, i_hi
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if hold(mid)[0] >= v_min:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-3 * max(lo, 1.0):
            break
    return lo, hold(lo)[1]


def pulse_drop_v(soc: float, rate_c: float, horizon_s: float = 10.0) -> float:
    """How far the cell's voltage falls after `horizon_s` of a discharge at `rate_c` from
    rest at `soc` (from its open-circuit voltage there): an HPPC pulse on the cell."""
    v = _hold_voltage(_hold_from_rest(), rate_c * capacity_ah(), horizon_s, soc)
    return float(ocv(np.array([soc]))[0] - v[-1])
