"""Planner benchmark: the default (optimal) method against the paper's routes on many maps
(energy of each, the lower bound, the gap), planning time on the demo map, exact EEPP
against the paper's enumeration, a series of random maps from 10 to 1000 obstacles (time,
peak memory) and a city district of 10,000 building footprints read from GeoJSON.

Targets: default EEPP's predicted mission energy <= min(paper EEPP, paper EEPP smoothed,
visibility path) on every map, within 3 % of the lower bound on the median map; demo map
<= 50 ms (the paper: SPP 11.51 s, EEPP 20.34 s in MATLAB); 1000 obstacles <= 2 s; the
10,000-footprint city <= 10 s and <= 1 GB; exact search >= 100x faster than enumeration
wherever enumeration finishes (each enumeration is cut at a time limit).

Usage: .venv/bin/python bench/planner.py [--quick] [--skip-city] [--city N] [--speed-only [--px4] [--compare-old | --compare-rev REV]] [--json]
(--px4: instead, planning time flown PX4's way, trajectory = "px4" at PX4's defaults, beside the
paper's rule on the demo, 1000 obstacles, three study maps and the city (unless --skip-city);
with --compare-rev also PX4's way by that revision's planner.)
(--compare-old: the speed targets also with the visibility search as it was before issue 13's
shadows and column bands, `old_search`, side by side; --compare-rev REV: the demo, 1000
obstacles and the city also planned by the planner package of git revision REV, in a child
process.)
Prints tables, then as its last line one JSON object of the figures (--json: only that).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc

# Run as `python bench/planner.py`, this file's folder comes first on sys.path and its
# name would shadow the `planner` package.
_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != _HERE]

import numpy as np  # noqa: E402
from shapely.geometry import Polygon  # noqa: E402

from planner.geo import LocalFrame  # noqa: E402
from planner.maps import ObstacleMap, load_map  # noqa: E402
from planner.plan import plan_routes  # noqa: E402
from planner.profile import VehicleProfile, load_profile  # noqa: E402
from planner.search import energy_optimal_path, enumerate_routes  # noqa: E402

PAPER_SPP_S, PAPER_EEPP_S = 11.51, 20.34
ORIGIN = (35.0536, 126.7203)


def random_map(n: int, seed: int = 0) -> tuple[ObstacleMap, tuple, tuple]:
    """n rectangles at a constant density (one per 40 m x 40 m) in a square area."""
    rng = np.random.default_rng(seed)
    side = 40.0 * np.sqrt(n) + 40.0
    frame = LocalFrame(*ORIGIN)

    def poly(xy):
        return Polygon(frame.xy_to_latlon(np.asarray(xy))[:, ::-1])

    obstacles = []
    while len(obstacles) < n:
        cx, cy = rng.uniform(20, side - 20, 2)
        if min(np.hypot(cx - 5, cy - 5), np.hypot(cx - side + 5, cy - side + 5)) < 30:
            continue  # keep takeoff and landing clear
        w, h = rng.uniform(6, 18, 2)
        a = rng.uniform(0, np.pi)
        c, s = np.cos(a), np.sin(a)
        corners = [(cx + c * dx - s * dy, cy + s * dx + c * dy) for dx, dy in ((-w, -h), (w, -h), (w, h), (-w, h))]
        obstacles.append(poly(np.array(corners) / 2 + np.array([cx, cy]) / 2))
    boundary = poly([(-5, -5), (side + 5, -5), (side + 5, side + 5), (-5, side + 5)])
    start = tuple(float(v) for v in frame.to_gps(5.0, 5.0))
    goal = tuple(float(v) for v in frame.to_gps(side - 5.0, side - 5.0))
    return ObstacleMap(boundary, obstacles, f"random {n}", f"random {n}"), start, goal


def timed_plan(m, start, goal, profile, model="physics", repeats=5, method="paper"):
    """The plan and its timings: the best of `repeats` runs (other processes on a shared
    machine only ever add time), with the medians under `median_*` keys. `cpu_*` keys are
    the planner's own CPU time (process time), which contention does not inflate."""
    runs = []
    for _ in range(repeats):
        r = plan_routes(m, start, goal, profile, model, method=method)
        runs.append(r.timings_s)
    best = {k: min(t[k] for t in runs) for k in runs[0]}
    best.update({f"median_{k}": statistics.median(t[k] for t in runs) for k in runs[0]})
    return r, best


def exact_vs_enumeration(result, limit_s):
    t0 = time.perf_counter()
    reps = 20
    for _ in range(reps):
        _, exact_j = energy_optimal_path(result.edges, result.model)
    exact_s = (time.perf_counter() - t0) / reps
    enum = enumerate_routes(result.roadmap, result.edges, result.model, time_limit_s=limit_s)
    return {
        "exact_s": exact_s,
        "enumeration_s": enum.elapsed_s,
        "enumeration_complete": enum.complete,
        "candidates": enum.candidates,
        "ratio": enum.elapsed_s / exact_s if exact_s > 0 else float("inf"),
        "same_energy": bool(enum.complete and abs(enum.best_energy_j - exact_j) <= 1e-9 * exact_j),
        "exact_energy_wh": exact_j / 3600.0,
        "enumeration_best_wh": enum.best_energy_j / 3600.0,
    }


def peak_memory_mb(m, start, goal, profile, method="optimal") -> float:
    """Peak of Python's own allocations (tracemalloc; GEOS memory is not counted here, the
    city run measures the whole process's resident set instead)."""
    tracemalloc.start()
    plan_routes(m, start, goal, profile, method=method)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak / 1e6


def seeded_maps(quick: bool) -> list[tuple[str, ObstacleMap, tuple, tuple]]:
    """The demo, the ranking study's 30 seeded maps, and maps the planner was not tuned on:
    other seeds with fewer, bigger obstacles over a wider area, and this file's rectangles."""
    from gcs.experiment.maps import random_map as study_map
    from gcs.experiment.maps import to_obstacle_map

    demo = load_map("demo")
    out = [("demo", demo, demo.takeoff, demo.landing)]
    for seed in range(10 if quick else 30):
        m = to_obstacle_map(study_map(seed))
        out.append((f"study-{seed}", m, m.takeoff, m.landing))
    for seed in range(100, 103 if quick else 110):  # not tuned on
        m = to_obstacle_map(study_map(seed, length_m=320.0, width_m=220.0, n_obstacles=(4, 9), radius_m=(12.0, 30.0)))
        out.append((f"untuned-{seed}", m, m.takeoff, m.landing))
    for n in (10, 30) if quick else (10, 20, 30, 60):
        m, s, g = random_map(n, seed=7 * n + 1)
        out.append((f"rect-{n}", m, s, g))
    return out


def method_comparison(profile, quick: bool) -> dict:
    """Per map: predicted mission energy (Wh, climb + route + landing) of the default EEPP,
    the paper's EEPP, that EEPP shortcut-smoothed, the visibility path and the default SPP;
    the lower bound; EEPP's gap to it; the default method's planning CPU time."""
    print("Default (optimal) method against the paper's routes: predicted mission energy (Wh)")
    print(f"{'map':12} {'obst':>4} {'EEPP':>6} {'paper':>6} {'p.smth':>6} {'visib':>6} {'SPP':>6} {'bound':>6} "
          f"{'gap %':>6} {'<=min':>5} {'cpu ms':>7} {'from':>18}")
    rows = {}
    for name, m, s, g in seeded_maps(quick):
        t0 = time.process_time()
        r = plan_routes(m, s, g, profile)
        cpu = time.process_time() - t0

        def wh(route, r=r):
            return r.mission_energy_j(route) / 3600.0

        row = {"obstacles": len(m.obstacles), "eepp_wh": wh(r.eepp), "paper_eepp_wh": wh(r.paper["paper_eepp"]),
               "paper_eepp_smoothed_wh": wh(r.paper["paper_eepp_smoothed"]), "visibility_wh": wh(r.visibility),
               "spp_wh": wh(r.spp), "lower_bound_wh": r.lower_bound_mission_j / 3600.0, "gap_pct": r.gap_pct,
               "cpu_time_s": cpu, "eepp_from": r.eepp_from}
        row["beats_all"] = bool(row["eepp_wh"] <= min(row["paper_eepp_wh"], row["paper_eepp_smoothed_wh"], row["visibility_wh"]) + 1e-9)
        row["vs_visibility_pct"] = 100.0 * (row["eepp_wh"] / row["visibility_wh"] - 1.0)
        rows[name] = row
        print(f"{name:12} {row['obstacles']:4d} {row['eepp_wh']:6.3f} {row['paper_eepp_wh']:6.3f} "
              f"{row['paper_eepp_smoothed_wh']:6.3f} {row['visibility_wh']:6.3f} {row['spp_wh']:6.3f} "
              f"{row['lower_bound_wh']:6.3f} {row['gap_pct']:6.2f} {str(row['beats_all']):>5} {cpu * 1e3:7.0f} "
              f"{r.eepp_from:>18}")
    gaps = [r["gap_pct"] for r in rows.values()]
    saving = [100.0 * (1 - r["eepp_wh"] / r["paper_eepp_wh"]) for r in rows.values()]
    summary = {"maps": len(rows), "beats_all_maps": sum(r["beats_all"] for r in rows.values()),
               "median_gap_pct": statistics.median(gaps), "max_gap_pct": max(gaps),
               "worst_vs_visibility_pct": max(r["vs_visibility_pct"] for r in rows.values()),
               "median_saving_vs_paper_eepp_pct": statistics.median(saving)}
    print(f"EEPP <= min(paper EEPP, smoothed, visibility) on {summary['beats_all_maps']}/{summary['maps']} maps "
          f"(worst: {summary['worst_vs_visibility_pct']:+.2f} % against the visibility path); gap to the bound: "
          f"median {summary['median_gap_pct']:.2f} %, max {summary['max_gap_pct']:.2f} %; "
          f"median saving against the paper's EEPP {summary['median_saving_vs_paper_eepp_pct']:.1f} %")
    return {"maps": rows, "summary": summary}


def city_geojson(footprints: int = 10000, seed: int = 1) -> tuple[str, tuple, tuple]:
    """A city district as an OpenStreetMap export would give it: square blocks between 24 m
    streets, four building footprints per block (jittered rectangles, some touching), the
    grid turned by 17 degrees. Returns (GeoJSON text, takeoff, landing)."""
    rng = np.random.default_rng(seed)
    frame = LocalFrame(*ORIGIN)
    per_side = int(np.ceil(np.sqrt(footprints / 4)))
    block, street = 72.0, 24.0
    pitch = block + street
    turn = np.radians(17.0)
    rot = np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]])
    features, count = [], 0
    for i in range(per_side):
        for j in range(per_side):
            for q in range(4):
                if count >= footprints:
                    break
                cx = i * pitch + (q % 2 + 0.5) * block / 2 + rng.uniform(-3, 3)
                cy = j * pitch + (q // 2 + 0.5) * block / 2 + rng.uniform(-3, 3)
                w, h = rng.uniform(20, 32, 2)
                corners = np.array([(-w, -h), (w, -h), (w, h), (-w, h)]) / 2 + (cx, cy)
                ll = frame.xy_to_latlon(corners @ rot.T)
                ring = [[float(lon), float(lat)] for lat, lon in ll] + [[float(ll[0, 1]), float(ll[0, 0])]]
                features.append({"type": "Feature", "properties": {"building": "yes", "name": f"building {count + 1}"},
                                 "geometry": {"type": "Polygon", "coordinates": [ring]}})
                count += 1
    side = per_side * pitch
    edge = np.array([(-40, -40), (side + 20, -40), (side + 20, side + 20), (-40, side + 20)]) @ rot.T
    ll = frame.xy_to_latlon(edge)
    ring = [[float(lon), float(lat)] for lat, lon in ll] + [[float(ll[0, 1]), float(ll[0, 0])]]
    features.insert(0, {"type": "Feature", "properties": {"role": "boundary", "name": "district"},
                        "geometry": {"type": "Polygon", "coordinates": [ring]}})
    start = frame.xy_to_latlon(np.array([(-street / 2, -street / 2)]) @ rot.T)[0]
    goal = frame.xy_to_latlon(np.array([(side - street / 2, side * 0.83 - street / 2)]) @ rot.T)[0]
    doc = {"type": "FeatureCollection", "features": features}
    return json.dumps(doc), (float(start[0]), float(start[1])), (float(goal[0]), float(goal[1]))


@contextlib.contextmanager
def old_search():
    """The visibility search as it was before issue 13's shadows and column bands, kept here
    only to be compared with: every sight line goes to GEOS (`FreeSpace.segments_ok`, not
    `fan_ok`) and every occupied cell of the grid is looked at. Same routes, slower."""
    from planner import freespace, visibility

    saved = freespace.FreeSpace.fan_ok, visibility._Grid._band
    freespace.FreeSpace.fan_ok = lambda self, here, targets: self.segments_ok(here, targets)
    visibility._Grid._band = lambda self, here, budget: slice(None)
    try:
        yield
    finally:
        freespace.FreeSpace.fan_ok, visibility._Grid._band = saved


def city_run(footprints: int, old: bool = False, px4: bool = False) -> dict:
    """Plan across the city once, in this process (run in a child process, so that its
    peak resident memory is the plan's own); `old`: with `old_search`; `px4`: flown PX4's
    way at PX4's defaults (`px4_profile`)."""
    with old_search() if old else contextlib.nullcontext():
        return _city_run(footprints, px4_profile(load_profile()) if px4 else load_profile())


def px4_profile(profile: VehicleProfile) -> VehicleProfile:
    """`profile` flown PX4's way at PX4's defaults (planner.px4.px4_default_limits)."""
    from dataclasses import replace

    from planner.px4 import px4_default_limits

    return replace(profile, flight=px4_default_limits(profile.flight))


def _city_run(footprints: int, profile: VehicleProfile) -> dict:
    text, start, goal = city_geojson(footprints)
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "district.geojson")
        with open(path, "w") as f:
            f.write(text)
        t0, c0 = time.perf_counter(), time.process_time()
        m = load_map(path)
        t1, c1 = time.perf_counter(), time.process_time()
        r = plan_routes(m, start, goal, profile)
        t2, c2 = time.perf_counter(), time.process_time()
    return {"footprints": len(m.obstacles), "buffer_zones": len(r.free.pieces), "load_s": t1 - t0, "cpu_load_s": c1 - c0,
            "plan_s": t2 - t1, "cpu_plan_s": c2 - c1, "total_s": t2 - t0, "cpu_total_s": c2 - c0,
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
            "spp_distance_m": r.spp.distance_m, "eepp_distance_m": r.eepp.distance_m,
            "eepp_mission_wh": r.mission_energy_j(r.eepp) / 3600.0, "eepp_wh": r.eepp.energy_wh, "gap_pct": r.gap_pct,
            "timings_s": {k: v for k, v in r.timings_s.items() if k.startswith("cpu_")}, "notes": r.notes}


def city_child(n: int, timeout_s: float, old: bool = False, px4: bool = False) -> dict:
    """Plan across an n-footprint city in a child process (its own peak memory); prints
    one line of figures. `old`: with `old_search`; `px4`: flown PX4's way."""
    print(f"\nCity district, {n} building footprints from GeoJSON (default method, a child process"
          f"{', the old visibility search' if old else ''}{', flown PX4s way' if px4 else ''})")
    try:
        child = subprocess.run([sys.executable, os.path.abspath(__file__), "--city-only", str(n),
                                *(["--old-search"] if old else []), *(["--city-px4"] if px4 else [])],
                               capture_output=True, text=True, timeout=timeout_s, check=False)
    except subprocess.TimeoutExpired:
        print(f"did not finish within {timeout_s:g} s")
        return {"footprints": n, "finished": False, "timeout_s": timeout_s}
    if child.returncode != 0:
        print(child.stderr.strip().splitlines()[-1] if child.stderr.strip() else f"exit {child.returncode}")
        return {"footprints": n, "finished": False, "exit_code": child.returncode}
    city = {**json.loads(child.stdout.strip().splitlines()[-1]), "finished": True}
    print(f"{city['footprints']} footprints, {city['buffer_zones']} buffer zones: load {city['load_s']:.2f} s, "
          f"plan {city['plan_s']:.2f} s wall ({city['cpu_plan_s']:.2f} s CPU), peak RSS {city['peak_rss_mb']:.0f} MB; "
          f"SPP {city['spp_distance_m']:.0f} m, EEPP {city['eepp_distance_m']:.0f} m, gap {city['gap_pct']:.1f} %")
    for note in city["notes"]:
        print(f"  note: {note}")
    return city


def _visibility_cpu(t: dict) -> float:
    """CPU time of the default method's two visibility searches (plain buffers, and the
    corner space that gives SPP)."""
    return t.get("cpu_visibility_s", 0.0) + t.get("cpu_spp_search_s", 0.0)


def _demo_and_largest(profile) -> tuple[dict, dict]:
    """The demo map (best of 7) and 1000 random obstacles (best of 2), default method."""
    d = load_map("demo")
    r, t = timed_plan(d, d.takeoff, d.landing, profile, "physics", 7, method="optimal")
    demo = {"cpu_eepp_time_s": t["cpu_eepp_s"], "eepp_time_s": t["eepp_s"], "cpu_phases_s": t,
            "eepp_mission_wh": r.mission_energy_j(r.eepp) / 3600.0}
    m, s, g = random_map(1000, seed=1000)
    r, t = timed_plan(m, s, g, profile, "physics", repeats=2, method="optimal")
    largest = {"cpu_eepp_time_s": t["cpu_eepp_s"], "eepp_time_s": t["eepp_s"],
               "cpu_visibility_searches_s": _visibility_cpu(t), "eepp_mission_wh": r.mission_energy_j(r.eepp) / 3600.0}
    return demo, largest


def maps_mission_wh(profile: VehicleProfile) -> dict[str, float]:
    """The default EEPP's predicted mission energy (Wh) on `seeded_maps` (the demo, the 30
    study maps and the untuned ones): what `--compare-rev` puts beside the revision's."""
    out = {}
    for name, m, s, g in seeded_maps(False):
        r = plan_routes(m, s, g, profile)
        out[name] = r.mission_energy_j(r.eepp) / 3600.0
    return out


def _compare_maps_wh(rev: str, before: dict[str, float], now: dict[str, float]) -> dict:
    """Prints the seeded maps' EEPP mission energies by the revision and today side by side."""
    print(f"\nDefault EEPP's predicted mission energy, Wh: {rev} beside today's")
    print(f"{'map':12} {rev[:10]:>10} {'now':>10} {'change %':>9}")
    for name, wh in now.items():
        old = before.get(name)
        change = "-" if old is None else f"{100.0 * (wh - old) / old:+.4f}"
        print(f"{name:12} {'-' if old is None else f'{old:.4f}':>10} {wh:10.4f} {change:>9}")
    worse = [name for name, wh in now.items() if name in before and wh > before[name]]
    print(f"dearer than {rev} on {len(worse)} of {len(now)} maps{': ' + ', '.join(worse) if worse else ''}")
    return {"rev": rev, "rev_wh": before, "now_wh": now, "dearer": worse}


def revision_child(rev: str, city_n: int | None = None, timeout_s: float = 1500.0, px4: bool = False) -> dict | None:
    """The demo (best of 7) and 1000 random obstacles (best of 2), and the city of `city_n`
    footprints once, planned in a child process by the `planner` package as it was at git
    revision `rev` (extracted with `git archive` into a temporary folder put first on the
    path; the maps and this script are today's). None, with one line saying why, when the
    revision or the child fails. `px4`: instead `px4_rows` flown PX4's way only."""
    repo = os.path.dirname(_HERE)
    archive = subprocess.run(["git", "-C", repo, "archive", rev, "planner"], capture_output=True, check=False)
    if archive.returncode != 0:
        print(f"--compare-rev {rev}: {archive.stderr.decode().strip().splitlines()[-1]}")
        return None
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run(["tar", "-x", "-C", tmp], input=archive.stdout, check=True)
        env = {**os.environ, "PYTHONPATH": tmp + os.pathsep + os.environ.get("PYTHONPATH", "")}
        try:
            city = ["--speed-child-city", str(city_n)] if city_n else []
            city += ["--speed-child-px4"] if px4 else []
            child = subprocess.run([sys.executable, os.path.abspath(__file__), "--speed-child", tmp, *city], env=env,
                                   capture_output=True, text=True, timeout=timeout_s, check=False)
        except subprocess.TimeoutExpired:
            print(f"--compare-rev {rev}: did not finish within {timeout_s:g} s")
            return None
    if child.returncode != 0:
        print(f"--compare-rev {rev}: " + (child.stderr.strip().splitlines() or [f"exit {child.returncode}"])[-1])
        return None
    return json.loads(child.stdout.strip().splitlines()[-1])


def _speed_child(folder: str, city_n: int | None, px4: bool = False) -> dict:
    """`revision_child`'s side: refuses to measure a planner imported from anywhere else."""
    import planner

    if not os.path.abspath(planner.__file__).startswith(os.path.abspath(folder)):
        raise SystemExit(f"planner imported from {planner.__file__}, not from {folder}")
    if px4:
        out = {"px4": px4_rows(load_profile(), ("px4",))}
        if city_n:
            out["city"] = city_run(city_n, px4=True)
        return out
    demo, largest = _demo_and_largest(load_profile())
    out = {"demo": demo, "random_1000": largest, "maps_wh": maps_mission_wh(load_profile())}
    if city_n:
        out["city"] = city_run(city_n)
    return out


def speed_targets(profile, demo: dict | None, largest: dict | None, city_n: int | None, city_timeout_s: float | None,
                  city: dict | None = None, compare_old: bool = False, compare_rev: str | None = None) -> dict:
    """The issue's three speed targets side by side (default method, planner CPU time):
    the demo map (<= 50 ms), 1000 random obstacles (<= 2 s), the city (<= 10 s, <= 1 GB).
    Figures already measured are passed in; missing ones are measured here. `compare_old`:
    each also with `old_search` (column `old CPU s`); `compare_rev`: the demo, 1000 obstacles
    and the city also planned by the planner package of that git revision (`revision_child`,
    same column)."""
    if demo is None or largest is None:
        demo, largest = _demo_and_largest(profile)
    if city is None and city_n:
        city = city_child(city_n, city_timeout_s or 600.0)
    old: dict[str, float | None] = {}
    old_wh: dict[str, float] = {}  # the revision's EEPP mission energy, beside today's
    maps_wh: dict = {}  # ... and on the seeded maps
    if compare_rev:
        before_rev = revision_child(compare_rev, city_n)
        if before_rev is not None:
            old = {"demo": before_rev["demo"]["cpu_eepp_time_s"],
                   "random_1000": before_rev["random_1000"]["cpu_eepp_time_s"]}
            old_wh = {name: before_rev[name]["eepp_mission_wh"] for name in ("demo", "random_1000")
                      if "eepp_mission_wh" in before_rev[name]}
            if "city" in before_rev:
                old[f"city_{city_n}"] = before_rev["city"]["cpu_total_s"]
                old_wh[f"city_{city_n}"] = before_rev["city"]["eepp_mission_wh"]
            maps_wh = _compare_maps_wh(compare_rev, before_rev.get("maps_wh", {}), maps_mission_wh(profile))
    if compare_old:
        with old_search():
            old_demo, old_largest = _demo_and_largest(profile)
        old = {"demo": old_demo["cpu_eepp_time_s"], "random_1000": old_largest["cpu_eepp_time_s"]}
        if city_n:
            old_city = city_child(city_n, city_timeout_s or 600.0, old=True)
            old[f"city_{city_n}"] = old_city["cpu_total_s"] if old_city.get("finished") else None
    rows = {"demo": (7, demo["cpu_eepp_time_s"], demo["eepp_time_s"], _visibility_cpu(demo["cpu_phases_s"]), 0.05,
                     demo.get("eepp_mission_wh")),
            "random_1000": (1000, largest["cpu_eepp_time_s"], largest["eepp_time_s"],
                            largest["cpu_visibility_searches_s"], 2.0, largest.get("eepp_mission_wh"))}
    if city and city.get("finished"):
        rows[f"city_{city['footprints']}"] = (city["footprints"], city["cpu_total_s"], city["total_s"],
                                              _visibility_cpu(city["timings_s"]), 10.0, city.get("eepp_mission_wh"))
    print("\nSpeed targets, default method (CPU time of the planner; wall time on a shared machine; EEPP's "
          "predicted mission energy, and with --compare-rev the revision's)")
    print(f"{'map':12} {'obstacles':>9} {'old CPU s':>9} {'CPU s':>8} {'wall s':>8} {'visib. s':>8} {'target s':>8} "
          f"{'met':>5} {'old Wh':>9} {'EEPP Wh':>9}")
    out: dict = {}
    for name, (n, cpu, wall, vis, target, wh) in rows.items():
        # the city's target is for 10,000 footprints: a smaller district only shows the trend
        met = cpu <= target if not name.startswith("city") or n >= 10000 else None
        before = old.get(name)
        before_text = "-" if before is None else f"{before:.3f}"
        wh_text = "-" if wh is None else f"{wh:.4f}"
        old_wh_text = f"{old_wh[name]:.4f}" if name in old_wh else "-"
        print(f"{name:12} {n:9d} {before_text:>9} {cpu:8.3f} {wall:8.3f} {vis:8.3f} {target:8.2f} "
              f"{'-' if met is None else str(met):>5} {old_wh_text:>9} {wh_text:>9}")
        out[name] = {"obstacles": n, "cpu_time_s": cpu, "wall_time_s": wall, "cpu_visibility_searches_s": vis,
                     "target_s": target, "met": met, "eepp_mission_wh": wh}
        if compare_old:
            out[name]["old_search_cpu_time_s"] = before
        if compare_rev:
            out[name]["rev_cpu_time_s"] = before
            out[name]["rev"] = compare_rev
            out[name]["rev_eepp_mission_wh"] = old_wh.get(name)
    if city is not None and not city.get("finished"):
        print(f"city_{city['footprints']:<7} {city['footprints']:9d}  did not finish")
        out[f"city_{city['footprints']}"] = {"obstacles": city["footprints"], "finished": False}
    elif city:
        out[f"city_{city['footprints']}"]["peak_rss_mb"] = city["peak_rss_mb"]
    if maps_wh:
        out["maps_mission_wh"] = maps_wh
    return out


def _px4_maps() -> list[tuple[str, ObstacleMap, tuple, tuple, int]]:
    """(name, map, start, goal, repeats) of the PX4-way table."""
    demo = load_map("demo")
    m, s, g = random_map(1000, seed=1000)
    studies = [(name, mm, ss, gg, 1) for name, mm, ss, gg in seeded_maps(True)[1:4]]
    return [("demo", demo, demo.takeoff, demo.landing, 3), ("random_1000", m, s, g, 1), *studies]


def px4_rows(profile: VehicleProfile, rules: tuple[str, ...] = ("paper", "px4")) -> dict:
    """Default method's planner CPU time and EEPP route flown each way on `_px4_maps`: "paper"
    (the profile's rule) and "px4" (PX4's defaults: `px4_profile`)."""
    profiles = {"paper": profile, "px4": px4_profile(profile)}
    demo = load_map("demo")
    for rule in rules:  # compiled code loaded (or compiled) before anything is timed
        plan_routes(demo, demo.takeoff, demo.landing, profiles[rule])
    out: dict = {}
    for name, m, s, g, repeats in _px4_maps():
        for rule in rules:
            r, t = timed_plan(m, s, g, profiles[rule], "physics", repeats, method="optimal")
            out[f"{name}/{rule}"] = {"cpu_time_s": t["cpu_eepp_s"], "eepp_energy_wh": r.eepp.energy_wh,
                                     "eepp_length_m": r.eepp.distance_m}
    return out


def px4_speed(profile: VehicleProfile, compare_rev: str | None, city_n: int | None = None,
              city_timeout_s: float = 600.0) -> dict:
    """The PX4-way table: planner CPU time flown PX4's way beside the paper's rule (target:
    the demo <= 50 ms, as the paper's rule; the city of `city_n` footprints <= 10 s, its
    time the whole process's, loading the map included), and with `compare_rev` PX4's way
    planned by that revision's planner (same maps, route energy beside today's)."""
    now = px4_rows(profile)
    before = {}
    if compare_rev:
        child = revision_child(compare_rev, city_n, px4=True, timeout_s=3600.0)
        before = child["px4"] if child else {}
        if child and "city" in child:
            before["city/px4"] = _city_row(child["city"])
    names = [name for name, *_ in _px4_maps()]
    if city_n:
        for rule in ("paper", "px4"):
            city = city_child(city_n, city_timeout_s, px4=rule == "px4")
            if city.get("finished"):
                now[f"city/{rule}"] = _city_row(city)
        names += ["city"] if "city/px4" in now and "city/paper" in now else []
    print("\nFlown PX4's way (trajectory px4, PX4's defaults) beside the paper's rule: default method, "
          "planner CPU s; EEPP route energy")
    print(f"{'map':12} {'paper s':>8} {'px4 s':>8} {'rev px4 s':>9} {'px4 Wh':>8} {'rev px4 Wh':>10} {'met':>5}")
    out: dict = {}
    for name in names:
        paper, px4, old = now[f"{name}/paper"], now[f"{name}/px4"], before.get(f"{name}/px4")
        target = {"demo": 0.05, "city": 10.0}.get(name) if name != "city" or city_n == 10000 else None
        met = px4["cpu_time_s"] <= target if target is not None else None
        old_s = "-" if old is None else f"{old['cpu_time_s']:.3f}"
        old_wh = "-" if old is None else f"{old['eepp_energy_wh']:.4f}"
        print(f"{name:12} {paper['cpu_time_s']:8.3f} {px4['cpu_time_s']:8.3f} {old_s:>9} {px4['eepp_energy_wh']:8.4f} "
              f"{old_wh:>10} {'-' if met is None else str(met):>5}")
        out[name] = {"paper_cpu_time_s": paper["cpu_time_s"], "px4_cpu_time_s": px4["cpu_time_s"],
                     "px4_eepp_energy_wh": px4["eepp_energy_wh"], "paper_eepp_energy_wh": paper["eepp_energy_wh"]}
        if old is not None:
            out[name].update(rev=compare_rev, rev_px4_cpu_time_s=old["cpu_time_s"],
                             rev_px4_eepp_energy_wh=old["eepp_energy_wh"])
        if met is not None:
            out[name]["target_s"], out[name]["met"] = target, met
        if "cpu_phases_s" in px4:  # the city: where its time goes
            out[name]["px4_cpu_phases_s"] = px4["cpu_phases_s"]
    return out


def _city_row(city: dict) -> dict:
    """A city run (`city_run`) as a row of the PX4-way table."""
    return {"cpu_time_s": city["cpu_total_s"], "eepp_energy_wh": city["eepp_wh"], "eepp_length_m": city["eepp_distance_m"],
            "cpu_phases_s": city["timings_s"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats and a shorter series")
    ap.add_argument("--skip-city", action="store_true", help="leave out the city district")
    ap.add_argument("--city", type=int, default=10000, metavar="N", help="footprints of the city district (10000)")
    ap.add_argument("--city-timeout", type=float, default=600.0, metavar="S", help="give the city up after S s (600)")
    ap.add_argument("--speed-only", action="store_true",
                    help="only the speed targets: the demo, 1000 obstacles and the city, side by side")
    ap.add_argument("--compare-old", action="store_true",
                    help="with --speed-only: also with the visibility search before issue 13's speed work")
    ap.add_argument("--compare-rev", metavar="REV",
                    help="with --speed-only: also the demo, 1000 obstacles and the city planned by the planner of "
                         "git revision REV")
    ap.add_argument("--px4", action="store_true",
                    help="with --speed-only: instead, planning time flown PX4's way beside the paper's rule")
    ap.add_argument("--json", action="store_true", help="print only the one JSON object, no tables")
    ap.add_argument("--speed-child", metavar="DIR", help=argparse.SUPPRESS)  # revision_child's process
    ap.add_argument("--speed-child-city", type=int, metavar="N", help=argparse.SUPPRESS)  # ... and its city
    ap.add_argument("--speed-child-px4", action="store_true", help=argparse.SUPPRESS)  # ... or px4_rows
    ap.add_argument("--city-only", type=int, metavar="N", help=argparse.SUPPRESS)  # the child process
    ap.add_argument("--old-search", action="store_true", help=argparse.SUPPRESS)  # ... with old_search
    ap.add_argument("--city-px4", action="store_true", help=argparse.SUPPRESS)  # ... or flown PX4's way
    args = ap.parse_args()
    if (args.compare_old or args.compare_rev or args.px4) and not args.speed_only:
        ap.error("--compare-old, --compare-rev and --px4 go with --speed-only")
    if args.px4 and args.compare_old:
        ap.error("--px4 compares with --compare-rev, not --compare-old")
    if args.compare_old and args.compare_rev:
        ap.error("--compare-old or --compare-rev, not both (they share a column)")
    if args.speed_child:
        print(json.dumps(_speed_child(args.speed_child, args.speed_child_city, args.speed_child_px4), default=_plain))
        return
    if args.city_only:
        print(json.dumps(city_run(args.city_only, old=args.old_search, px4=args.city_px4)))
        return
    with contextlib.redirect_stdout(io.StringIO()) if args.json else contextlib.nullcontext():
        figures = run(args)
    print(json.dumps(figures, default=_plain))


def run(args: argparse.Namespace) -> dict:
    """Every table (printed) and the figures behind them."""
    profile = load_profile()
    if args.speed_only and args.px4:
        return {"px4": px4_speed(profile, args.compare_rev, None if args.skip_city else args.city, args.city_timeout),
                "load_average_1min": os.getloadavg()[0]}
    if args.speed_only:
        figures = {"speed": speed_targets(profile, None, None, None if args.skip_city else args.city, args.city_timeout,
                                          compare_old=args.compare_old, compare_rev=args.compare_rev)}
        figures["load_average_1min"] = os.getloadavg()[0]
        return figures
    repeats = 3 if args.quick else 7
    demo = load_map("demo")
    figures: dict = {"methods": method_comparison(profile, args.quick)}

    print(f"\nDemo map (best of {repeats} runs; the paper: SPP {PAPER_SPP_S:.2f} s, EEPP {PAPER_EEPP_S:.2f} s)")
    r, t = timed_plan(demo, demo.takeoff, demo.landing, profile, "physics", repeats, method="optimal")
    figures["demo_optimal"] = {"spp_time_s": t["spp_s"], "eepp_time_s": t["eepp_s"], "cpu_spp_time_s": t["cpu_spp_s"],
                               "cpu_eepp_time_s": t["cpu_eepp_s"], "median_eepp_time_s": t["median_eepp_s"],
                               "cpu_phases_s": {k: v for k, v in t.items() if k.startswith("cpu_")}}
    print(f"default (optimal) method: SPP {t['spp_s'] * 1e3:.1f} ms, EEPP (everything) {t['eepp_s'] * 1e3:.1f} ms wall; "
          f"CPU {t['cpu_spp_s'] * 1e3:.1f} / {t['cpu_eepp_s'] * 1e3:.1f} ms (of which the paper's roadmap "
          f"{t['cpu_roadmap_s'] * 1e3:.1f} ms, optimisation {t['cpu_eepp_search_s'] * 1e3:.1f} ms)")
    print("paper method:")
    print(f"{'model':8} {'SPP ms':>8} {'EEPP ms':>8} {'SPP cpu':>8} {'EEPP cpu':>8} {'vis ms':>7} {'SPP m':>7} {'EEPP m':>7} {'SPP Wh':>7} {'EEPP Wh':>7} {'saving %':>8}")
    for model in ("physics", "paper"):
        r, t = timed_plan(demo, demo.takeoff, demo.landing, profile, model, repeats)
        print(f"{model:8} {t['spp_s'] * 1e3:8.1f} {t['eepp_s'] * 1e3:8.1f} {t['cpu_spp_s'] * 1e3:8.1f} {t['cpu_eepp_s'] * 1e3:8.1f} {t['visibility_s'] * 1e3:7.1f} "
              f"{r.spp.distance_m:7.1f} {r.eepp.distance_m:7.1f} {r.spp.energy_wh:7.3f} {r.eepp.energy_wh:7.3f} {r.saving_pct:8.2f}")
        figures[f"demo_{model}"] = {"spp_time_s": t["spp_s"], "eepp_time_s": t["eepp_s"], "roadmap_time_s": t["roadmap_s"],
                                    "median_spp_time_s": t["median_spp_s"], "median_eepp_time_s": t["median_eepp_s"],
                                    "cpu_spp_time_s": t["cpu_spp_s"], "cpu_eepp_time_s": t["cpu_eepp_s"],
                                    "visibility_time_s": t["visibility_s"], "spp_distance_m": r.spp.distance_m,
                                    "eepp_distance_m": r.eepp.distance_m, "visibility_distance_m": r.visibility.distance_m,
                                    "spp_energy_wh": r.spp.energy_wh, "eepp_energy_wh": r.eepp.energy_wh,
                                    "saving_pct": r.saving_pct}
        if model == "physics":
            demo_result = r
    figures["demo_speedup_vs_paper"] = {"spp": PAPER_SPP_S / figures["demo_physics"]["spp_time_s"],
                                        "eepp": PAPER_EEPP_S / figures["demo_physics"]["eepp_time_s"]}

    limit = 5.0 if args.quick else 30.0
    print(f"\nExact EEPP against the paper's enumeration of all simple paths (limit {limit:g} s)")
    print(f"{'map':14} {'edges':>6} {'exact ms':>9} {'enum s':>8} {'done':>5} {'paths':>9} {'ratio':>9} {'same':>5}")
    cmp_rows = {}
    cases = [("demo", demo_result)]
    sizes = [10, 30, 100, 300, 1000] if not args.quick else [10, 30, 100, 300]
    series = {}
    maps = {n: random_map(n, seed=n) for n in sizes}
    for n in (10, 30):
        m, s, g = maps[n]
        cases.append((f"random {n}", plan_routes(m, s, g, profile, method="paper")))
    for name, r in cases:
        c = exact_vs_enumeration(r, limit)
        cmp_rows[name] = c
        print(f"{name:14} {r.roadmap.graph.number_of_edges():6d} {c['exact_s'] * 1e3:9.2f} {c['enumeration_s']:8.2f} "
              f"{'yes' if c['enumeration_complete'] else 'no':>5} {c['candidates']:9d} {c['ratio']:9.0f} {str(c['same_energy']):>5}")
    figures["exact_vs_enumeration"] = cmp_rows

    print("\nRandom maps (one obstacle per 40 m x 40 m): route planning time (best of 3) and peak memory")
    print(f"{'method':8} {'obstacles':>9} {'area km2':>8} {'nodes':>6} {'SPP s':>7} {'EEPP s':>7} {'EEPP cpu':>8} {'vis s':>7} {'peak MB':>8} {'SPP m':>8} {'vis m':>8}")
    for method in ("paper", "optimal"):
        series[method] = {}
        for n in sizes:
            m, s, g = maps[n]
            r, t = timed_plan(m, s, g, profile, "physics", repeats=3 if n < 1000 else 2, method=method)
            mem = peak_memory_mb(m, s, g, profile, method)
            side = 40.0 * np.sqrt(n) + 50.0
            print(f"{method:8} {n:9d} {side * side / 1e6:8.3f} {r.roadmap.graph.number_of_nodes():6d} {t['spp_s']:7.3f} {t['eepp_s']:7.3f} "
                  f"{t['cpu_eepp_s']:8.3f} {t['visibility_s']:7.3f} {mem:8.1f} {r.spp.distance_m:8.1f} {r.visibility.distance_m:8.1f}")
            series[method][str(n)] = {"spp_time_s": t["spp_s"], "eepp_time_s": t["eepp_s"], "roadmap_time_s": t["roadmap_s"],
                                      "median_eepp_time_s": t["median_eepp_s"], "cpu_spp_time_s": t["cpu_spp_s"],
                                      "cpu_eepp_time_s": t["cpu_eepp_s"], "cpu_visibility_searches_s": _visibility_cpu(t),
                                      "visibility_time_s": t["visibility_s"], "peak_memory_mb": mem,
                                      "nodes": r.roadmap.graph.number_of_nodes(),
                                      "spp_distance_m": r.spp.distance_m, "visibility_distance_m": r.visibility.distance_m}
    figures["series"] = series

    city = None if args.skip_city else city_child(args.city, args.city_timeout)
    figures["city"] = city
    figures["speed"] = speed_targets(profile, figures["demo_optimal"], series["optimal"].get("1000"), None, None, city)

    largest = series["paper"][str(sizes[-1])]
    largest_opt = series["optimal"][str(sizes[-1])]
    summary = figures["methods"]["summary"]
    finished = [c for c in cmp_rows.values() if c["enumeration_complete"]]
    targets = {
        "default_eepp_le_min_of_paper_smoothed_visibility_every_map": summary["beats_all_maps"] == summary["maps"],
        "default_median_gap_le_3pct": summary["median_gap_pct"] <= 3.0,
        "default_demo_le_50ms": figures["demo_optimal"]["eepp_time_s"] <= 0.05,
        "default_demo_le_50ms_cpu": figures["demo_optimal"]["cpu_eepp_time_s"] <= 0.05,
        "default_largest_le_2s": largest_opt["eepp_time_s"] <= 2.0,
        "default_largest_le_2s_cpu": largest_opt["cpu_eepp_time_s"] <= 2.0,
        "city_le_10s": city["finished"] and city["total_s"] <= 10.0 if city else None,
        "city_le_10s_cpu": city["finished"] and city["cpu_total_s"] <= 10.0 if city else None,
        "city_le_1gb": city["finished"] and city["peak_rss_mb"] <= 1024.0 if city else None,
        "city_footprints": city["footprints"] if city else None,
        "demo_route_le_50ms": max(figures["demo_physics"]["spp_time_s"], figures["demo_physics"]["eepp_time_s"]) <= 0.05,
        "demo_route_le_50ms_cpu": max(figures["demo_physics"]["cpu_spp_time_s"], figures["demo_physics"]["cpu_eepp_time_s"]) <= 0.05,
        "largest_le_2s": max(largest["spp_time_s"], largest["eepp_time_s"]) <= 2.0,
        "largest_le_2s_cpu": max(largest["cpu_spp_time_s"], largest["cpu_eepp_time_s"]) <= 2.0,
        "largest_obstacles": sizes[-1],
        "exact_ge_100x_where_enumeration_finishes": all(c["ratio"] >= 100 for c in finished) if finished else None,
        "enumerations_finished": len(finished),
    }
    figures["targets"] = targets
    load = os.getloadavg()[0]
    figures["load_average_1min"] = load
    print("\nTargets: " + ", ".join(f"{k} = {v}" for k, v in targets.items()))
    print(f"(1-minute load average at the end: {load:.1f} on {os.cpu_count()} cores; other processes slow every figure)")
    return figures


def _plain(value):
    """numpy scalars (np.bool_, np.float64 results of comparisons) as Python values."""
    if hasattr(value, "item"):
        return value.item()
    raise TypeError(f"not JSON: {type(value).__name__}")


if __name__ == "__main__":
    main()
