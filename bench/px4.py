"""Predicted vs flown: SPP and EEPP on PX4 SITL (at its default parameters) and on the built-in
vehicle, with repeats; the energy of each flown track under our power model.

    python bench/px4.py [--repeats 2] [--speed 5] [--maps demo,random-3] [--vehicles px4,builtin]

Each route is planned with the default profile, turned into the mission `eepp plan` writes,
and flown over MAVLink (tests/px4/mavlink_flight.py: upload, read back, arm, start, to
disarmed). The vehicle's own flight parameters are read first (planner.px4's
PX4_FLIGHT_PARAMETERS) and the flight is predicted with them (planner.px4.profile_from_px4 ->
planner.predict.predict_flight): arming to disarmed, on the vehicle's clock. The built-in
vehicle flies with PX4's default values of those parameters (`--param`), so both vehicles fly
the same mission with the same tuning. "energy" prices the recorded track
(LOCAL_POSITION_NED) with planner.power.PowerModel: what this way of flying the route costs the
F450 of the profile (PX4 SITL measures no current of its own).

Prints a table, then one JSON object (keys carry units) as the last line.
"""

from __future__ import annotations

import argparse
import json
import math
import pickle
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from gcs.experiment.maps import random_map, to_obstacle_map  # noqa: E402
from gcs.output import format_table  # noqa: E402
from planner.maps import load_map  # noqa: E402
from planner.mission import Mission  # noqa: E402
from planner.plan import plan_routes  # noqa: E402
from planner.power import PowerModel  # noqa: E402
from planner.predict import predict_flight  # noqa: E402
from planner.profile import VehicleProfile, load_profile  # noqa: E402
from planner.px4 import PX4_DEFAULTS, PX4_FLIGHT_PARAMETERS, profile_from_px4  # noqa: E402
from tests.px4.mavlink_flight import FlightRecord, fly  # noqa: E402
from tests.px4_sitl import Px4Sitl  # noqa: E402
from tests.vehicle import running_vehicle  # noqa: E402


@dataclass
class Flown:
    time_s: float
    energy_wh: float
    phases_s: dict[str, float]
    params: dict[str, float]


def missions_for(map_name: str, profile: VehicleProfile) -> dict[str, Mission]:
    if map_name == "demo":
        m = load_map("demo")
        start, goal = m.takeoff, m.landing
    else:
        rmap = random_map(int(map_name.split("-")[1]))
        m = to_obstacle_map(rmap)
        start, goal = m.takeoff, m.landing
    result = plan_routes(m, start, goal, profile)
    return {name: Mission.from_route(route, profile, name=f"{map_name}-{name}")
            for name, route in (("spp", result.spp), ("eepp", result.eepp))}


def track_phases(rec: FlightRecord, cruise_m: float, accept_m: float) -> dict[str, float]:
    """Arming to the climb's acceptance, the route, the descent, touchdown to disarmed."""
    t = np.array([s.t_s for s in rec.track])
    z = np.array([s.z_m for s in rec.track])
    early = t < (rec.armed_t_s or t[0]) + 0.5
    h = z - (float(np.median(z[early])) if early.any() else float(z[0]))
    high = np.nonzero(h >= cruise_m - 1.5)[0]
    if not len(high):  # never reached the cruise altitude: no phases to show
        return {"climb": math.nan, "route": math.nan, "descent": math.nan, "landed_wait": math.nan}
    t_top = float(t[np.argmax(h >= cruise_m - accept_m)])
    t_end = float(t[high[-1]])
    down = (t > t_end) & (h < 0.2)
    t_touch = float(t[np.argmax(down)]) if down.any() else float(t[-1])
    return {"climb": t_top - rec.armed_t_s, "route": t_end - t_top, "descent": t_touch - t_end,
            "landed_wait": rec.disarmed_t_s - t_touch}


def track_energy_wh(rec: FlightRecord, profile: VehicleProfile) -> float:
    """Electrical energy of the flown track under the profile's power model: the power of the
    speed, acceleration (along and across the track) and climb rate at every sample, hover
    power on the ground before lift-off (the take-off ramp), avionics after touchdown."""
    pm = PowerModel(profile.airframe)
    t = np.array([s.t_s for s in rec.track])
    vx = np.array([s.vx_mps for s in rec.track])
    vy = np.array([s.vy_mps for s in rec.track])
    vz = np.array([s.vz_mps for s in rec.track])
    z = np.array([s.z_m for s in rec.track])
    keep = np.concatenate([[True], np.diff(t) > 1e-4])
    t, vx, vy, vz, z = t[keep], vx[keep], vy[keep], vz[keep], z[keep]
    k = max(1, int(round(0.3 / max(float(np.median(np.diff(t))), 1e-3))))  # ~0.3 s smoothing
    kern = np.ones(k) / k
    ax = np.gradient(np.convolve(vx, kern, "same"), t)
    ay = np.gradient(np.convolve(vy, kern, "same"), t)
    az = np.gradient(np.convolve(vz, kern, "same"), t)
    v = np.hypot(vx, vy)
    ux, uy = np.where(v > 0.2, vx / np.maximum(v, 1e-9), 0.0), np.where(v > 0.2, vy / np.maximum(v, 1e-9), 0.0)
    along = ax * ux + ay * uy
    across = np.abs(ax * uy - ay * ux)
    m = profile.airframe.mass_kg
    drag = pm.drag_n(v)
    a_eff = (np.hypot(m * along + drag, m * across) - drag) / m  # horizontal force as one along-track term
    p = np.asarray(pm.flight_power_w(v, a_eff, vz, az), dtype=float)
    h = z - z[0]
    airborne = np.nonzero(h > 0.3)[0]
    if len(airborne):
        p[: airborne[0]] = pm.hover_power_w()
        p[airborne[-1] + 1:] = profile.airframe.avionics_power_w
    return float(np.trapezoid(p, t)) / 3600.0


def fly_px4(missions: dict[str, Mission], routes: list[str], repeats: int, speed: float,
            workdir: Path) -> dict[str, list[FlightRecord]]:
    """Every flight on a fresh PX4 SITL at the map's home (a mission ends at the goal, so the
    next one must not start there), in turn: spp, eepp, spp, eepp, ..."""
    out: dict[str, list[FlightRecord]] = {r: [] for r in routes}
    for k in range(repeats):
        for r in routes:
            m = missions[r]
            with Px4Sitl(home=(m.home_lat, m.home_lon, 0.0), speed=speed, workdir=workdir / f"{r}-{k}") as px4:
                rec = fly(px4.api_port, m, params=PX4_FLIGHT_PARAMETERS)
            out[r].append(rec)
            (workdir / f"{r}-{k}" / "flight.pickle").write_bytes(pickle.dumps(rec))  # for a post-mortem
    return out


def fly_builtin(mission: Mission, speed: float) -> FlightRecord:
    params = [f"{k}={v:g}" for k, v in PX4_DEFAULTS.items()]
    with running_vehicle(speed=speed, param=params, home=f"{mission.home_lat},{mission.home_lon},0") as v:
        return fly(v.port, mission, params=PX4_FLIGHT_PARAMETERS)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--speed", type=float, default=5.0, help="PX4 SITL speed factor")
    ap.add_argument("--builtin-speed", type=float, default=10.0)
    ap.add_argument("--maps", default="demo,random-3")
    ap.add_argument("--routes", default="spp,eepp")
    ap.add_argument("--vehicles", default="px4,builtin")
    ap.add_argument("--workdir", default="/tmp/eepp-bench-px4")
    args = ap.parse_args(argv)
    profile = load_profile()
    routes = args.routes.split(",")
    vehicles = args.vehicles.split(",")
    rows, results = [], []
    t0 = time.monotonic()
    for map_name in args.maps.split(","):
        missions = missions_for(map_name, profile)
        flown: dict[tuple[str, str], list[FlightRecord]] = {}
        if "px4" in vehicles:
            recs = fly_px4(missions, routes, args.repeats, args.speed, Path(args.workdir) / map_name)
            for r in routes:
                flown[("px4", r)] = recs[r]
        if "builtin" in vehicles:
            for r in routes:
                flown[("builtin", r)] = [fly_builtin(missions[r], args.builtin_speed) for _ in range(args.repeats)]
        px4_mean = {}
        for (vehicle, r), recs in flown.items():
            read = recs[0].params
            pprof, used = profile_from_px4(read, profile)
            pred = predict_flight(missions[r], pprof)
            plan_pred = predict_flight(missions[r], profile)
            f = pprof.flight
            got = [Flown(rec.flight_time_s, track_energy_wh(rec, profile),
                         track_phases(rec, f.cruise_alt_m, f.alt_accept_m), rec.params) for rec in recs]
            times = [g.time_s for g in got]
            mean = float(np.mean(times))
            if vehicle == "px4":
                px4_mean[r] = mean
            res = {
                "map": map_name, "route": r, "vehicle": vehicle, "flights": len(got),
                "predicted_s": pred.time_s, "plan_predicted_s": plan_pred.time_s,
                "flown_mean_s": mean, "flown_min_s": min(times), "flown_max_s": max(times),
                "error_pct": 100.0 * (mean - pred.time_s) / pred.time_s,
                "predicted_wh": pred.energy_wh, "flown_track_wh": float(np.mean([g.energy_wh for g in got])),
                "predicted_phases_s": {k: round(v, 2) for k, v in pred.phases_s.items()},
                "flown_phases_s": {k: round(float(np.mean([g.phases_s[k] for g in got])), 2)
                                   for k in got[0].phases_s},
                "params_read": sorted(read) == sorted(PX4_FLIGHT_PARAMETERS) or sorted(read),
                "params_used": used,
            }
            results.append(res)
        for res in results:
            if res["map"] == map_name and res["vehicle"] == "builtin" and res["route"] in px4_mean:
                res["vs_px4_pct"] = 100.0 * (res["flown_mean_s"] - px4_mean[res["route"]]) / px4_mean[res["route"]]
    for res in results:
        rows.append([res["map"], res["route"], res["vehicle"], str(res["flights"]), f"{res['predicted_s']:.1f}",
                     f"{res['flown_mean_s']:.1f}", f"{res['flown_max_s'] - res['flown_min_s']:.1f}",
                     f"{res['error_pct']:+.1f}", f"{res.get('vs_px4_pct', math.nan):+.1f}",
                     f"{res['predicted_wh']:.2f}", f"{res['flown_track_wh']:.2f}"])
    print(format_table(["map", "route", "vehicle", "n", "predicted s", "flown mean s", "spread s",
                        "flown vs pred %", "vs PX4 %", "pred Wh", "track Wh"], rows))
    worst = max((abs(r["error_pct"]) for r in results), default=math.nan)
    worst_vs = max((abs(r["vs_px4_pct"]) for r in results if "vs_px4_pct" in r), default=math.nan)
    print(json.dumps({"px4_speed_factor": args.speed, "repeats": args.repeats, "results": results,
                      "worst_flown_vs_predicted_pct": worst, "worst_builtin_vs_px4_pct": worst_vs,
                      "bench_wall_s": time.monotonic() - t0}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
