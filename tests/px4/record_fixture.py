"""Record what PX4 SITL sends during one mission flight into tests/px4/fixtures/px4_mission_flight.json.

    python -m tests.px4.record_fixture [--speed 5] [--out tests/px4/fixtures/px4_mission_flight.json]

The demo map's EEPP route (as `eepp plan` writes it) is flown by a real PX4 SITL
(tests/px4_sitl.py) over plain MAVLink (tests/px4/mavlink_flight.py). The fixture keeps the
rows uploaded, the mission as PX4 hands it back, the command results, the mode and landed-state
sequences, the STATUSTEXTs (as sent, PX4's trailing tab included), the rate of every message
type while armed (vehicle clock), PX4's flight parameters and the flight time.
tests/sitl/test_px4_conformance.py flies the same rows on the built-in vehicle and compares.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as dt
import json
import sys
from pathlib import Path

from planner.maps import load_map
from planner.mission import Mission
from planner.plan import plan_routes
from planner.profile import load_profile
from planner.px4 import PX4_FLIGHT_PARAMETERS
from tests.px4.mavlink_flight import fly
from tests.px4_sitl import Px4Sitl

FIXTURE = Path(__file__).resolve().parent / "fixtures" / "px4_mission_flight.json"
PX4_COMMIT = "02e73e3b6f4826a376d0805ee12e30b7538ada99"  # ../shared/px4-sitl/README.md


def demo_rows() -> tuple[Mission, list]:
    from gcs.link.mission_items import raw_items

    profile = load_profile()
    m = load_map("demo")
    mission = Mission.from_route(plan_routes(m, m.takeoff, m.landing, profile).eepp, profile, name="demo-eepp")
    return mission, raw_items(mission)


def record(speed: float) -> dict:
    mission, rows = demo_rows()
    with Px4Sitl(home=(mission.home_lat, mission.home_lon, 0.0), speed=speed) as px4:
        rec = fly(px4.api_port, rows=rows, params=PX4_FLIGHT_PARAMETERS)
    return {
        "source": {"autopilot": "PX4 SITL (SIH quadrotor, airframe 10040)", "px4_commit": PX4_COMMIT,
                   "speed_factor": speed, "recorded_utc": dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
                   "recorder": "tests/px4/record_fixture.py"},
        "home": [mission.home_lat, mission.home_lon, 0.0],
        "uploaded": [{k: (None if isinstance(v, float) and v != v else v) for k, v in dataclasses.asdict(r).items()}
                     for r in rows],  # NaN (JSON has none) as null
        "upload_ack": rec.upload_ack,
        "download": {"count": rec.download_count, "items": rec.download},
        "command_results": rec.acks,
        "modes": rec.modes,
        "landed_states": rec.landed_states,
        "status_texts": [[sev, text] for sev, text in rec.status_texts],
        "reached": rec.reached,
        "rates_hz": {k: round(v, 3) for k, v in rec.rates_hz().items()},
        "params": {k: rec.params[k] for k in PX4_FLIGHT_PARAMETERS if k in rec.params},
        "flight_time_s": rec.flight_time_s,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speed", type=float, default=5.0)
    ap.add_argument("--out", type=Path, default=FIXTURE)
    args = ap.parse_args(argv)
    data = record(args.speed)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    tmp.replace(args.out)
    print(f"wrote {args.out} ({len(data['rates_hz'])} message types, flight {data['flight_time_s']:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
