"""Post-flight analysis speed: a 30-minute QGroundControl-like recording, end to end, against
a bare pymavlink parse doing the same decoding work; then a batch of 20 distinct flights on
1 and on 2 cores.

Run: .venv/bin/python bench/analysis.py [--minutes 30] [--batch 20] [--repeat 3]
Prints a table, then as the last line one JSON object of the figures.

Equal work: our reader decodes 8 message types (gcs.logs.tlog.WANTED) and thins the
clock-only ones to CLOCK_SPACING_S; the baseline walks the same file with the least code
that can (timestamp, header, length) and has pymavlink decode exactly those messages under
the same rule, doing nothing with them. Target: analysis time (read + SOC/SOP + energy +
phases) <= 1.3 x that baseline. pymavlink decoding every message of the file is shown too,
for scale only. Each timing is the best of --repeat runs, the contenders interleaved, so a
busy machine slows them alike. The batch is distinct flights (seeded, different durations,
currents and initial SOC), so no file is read from a cache the previous one warmed.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import struct
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from gcs.analysis import analyze_flight  # noqa: E402
from gcs.analysis.batch import analyze_many  # noqa: E402
from gcs.logs import read_flight  # noqa: E402
from gcs.logs.tlog import (  # noqa: E402
    CLOCK_ONLY,
    CLOCK_SPACING_S,
    LOCAL_POSITION_NED,
    WANTED,
)
from gcs.output import format_table, print_json  # noqa: E402
from tests.analysis.logfactory import QGC_RATES, Flight, write_tlog  # noqa: E402

TARGET_RATIO = 1.3


def _cpu_s() -> float:
    """CPU seconds of this process and its finished children (the batch workers)."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def _burn(n: int) -> int:
    total = 0
    for i in range(n):
        total += i * i
    return total


def machine_speedup(tasks: int = 8, n: int = 2_000_000) -> float:
    """What 2 processes give over 1 on this machine right now, for pure CPU work: on a
    shared machine the batch cannot beat this."""
    t0 = time.perf_counter()
    for _ in range(tasks):
        _burn(n)
    serial = time.perf_counter() - t0
    t0 = time.perf_counter()
    with ProcessPoolExecutor(2) as pool:
        list(pool.map(_burn, [n] * tasks))
    return serial / (time.perf_counter() - t0)


# messages that carry time_boot_ms: decoding one resets the thinning clock (as in tlog.py)
CLOCK_BEARING = frozenset({mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, LOCAL_POSITION_NED, *CLOCK_ONLY})
THINNED = frozenset({LOCAL_POSITION_NED, *CLOCK_ONLY})
_STAMP = struct.Struct(">Q")


def bare_same_messages(path: Path) -> tuple[float, int]:
    """pymavlink decoding the messages our reader decodes (same types, same thinning), in
    the least code that can: no damage detection, no resynchronisation, no series built."""
    start = time.perf_counter()
    data = Path(path).read_bytes()
    parser = mavlink.MAVLink(None)
    pos, n, size = 0, 0, len(data)
    last: dict[int, float] = {}
    while pos + 8 < size:
        wall_s = _STAMP.unpack_from(data, pos)[0] / 1e6
        head = pos + 8
        if data[head] == 0xFD:  # MAVLink 2: 10-byte header, CRC, optional 13-byte signature
            end = head + 12 + data[head + 1] + (13 if data[head + 2] & 1 else 0)
            sysid, msgid = data[head + 5], int.from_bytes(data[head + 7 : head + 10], "little")
        else:  # MAVLink 1 (0xFE): 6-byte header, CRC
            end = head + 8 + data[head + 1]
            sysid, msgid = data[head + 3], data[head + 5]
        pos = end
        if msgid not in WANTED:
            continue
        if msgid in THINNED and wall_s - last.get(sysid, -np.inf) < CLOCK_SPACING_S:
            continue
        parser.decode(bytearray(data[head:end]))
        n += 1
        if msgid in CLOCK_BEARING:
            last[sysid] = wall_s
    return time.perf_counter() - start, n


def bare_parse(path: Path) -> tuple[float, int]:
    """pymavlink decoding every message of the file, doing nothing with them (for scale)."""
    start = time.perf_counter()
    log = mavutil.mavlink_connection(str(path))
    n = 0
    while log.recv_msg() is not None:
        n += 1
    log.close()
    return time.perf_counter() - start, n


def ours(path: Path):
    start = time.perf_counter()
    analysis = analyze_flight(read_flight(path))
    return time.perf_counter() - start, analysis


def batch_flight(i: int, minutes: float) -> Flight:
    """The i-th flight of the batch: its own seed (cell spread), length, currents, start SOC."""
    rng = np.random.default_rng(1000 + i)
    return Flight(duration_s=60.0 * minutes * rng.uniform(0.8, 1.2), speed_mps=rng.uniform(4.0, 8.0),
                  current_scale=rng.uniform(0.7, 1.0), initial_soc=rng.uniform(0.85, 1.0), seed=i)  # fmt: skip


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--batch", type=int, default=20)
    ap.add_argument("--batch-minutes", type=float, default=3.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="eepp-bench-analysis-"))
    try:
        # a 3.3 Ah pack lasts: 0.3 of the factory currents over 30 minutes
        scale = min(1.0, 0.3 * 30.0 / max(args.minutes, 1e-3))
        flight = Flight(duration_s=60.0 * args.minutes, current_scale=scale)
        t0 = time.perf_counter()
        path = write_tlog(work / "long.tlog", flight, speed=1.0)
        gen_s = time.perf_counter() - t0
        file_mb = path.stat().st_size / 1e6
        bare, every, analysed = [], [], []
        for _ in range(args.repeat):
            t, n_decoded = bare_same_messages(path)
            bare.append(t)
            t, analysis = ours(path)
            analysed.append(t)
            t, n_messages = bare_parse(path)
            every.append(t)
        bare_s, every_s, ours_s = min(bare), min(every), min(analysed)
        track = analysis.track
        truth = np.array([flight.pack_soc(t) for t in track.t_s])
        soc_rmse_pct = float(100 * np.sqrt(np.mean((track.soc - truth) ** 2)))

        files = [write_tlog(work / f"batch-{i:02d}.tlog", batch_flight(i, args.batch_minutes), speed=1.0)
                 for i in range(args.batch)]  # fmt: skip
        batch_mb = sum(f.stat().st_size for f in files) / 1e6
        control = machine_speedup()
        batch, cpu = {}, {}
        for jobs in (1, 2):
            t0 = time.perf_counter()
            c0 = _cpu_s()
            items = analyze_many(files, jobs=jobs)
            batch[jobs] = time.perf_counter() - t0
            cpu[jobs] = _cpu_s() - c0
            assert all(i.error is None for i in items), [i.error for i in items if i.error]
    finally:
        shutil.rmtree(work, ignore_errors=True)

    ratio = ours_s / bare_s
    figures = {
        "recording_min": args.minutes,
        "messages": n_messages,
        "messages_per_s_of_flight": n_messages / flight.duration_s,
        "file_mb": file_mb,
        "generate_s": gen_s,
        "messages_decoded": n_decoded,
        "bare_same_messages_time_s": bare_s,
        "bare_every_message_time_s": every_s,
        "analysis_time_s": ours_s,
        "analysis_messages_per_s": n_messages / ours_s,
        "bare_same_messages_per_s": n_messages / bare_s,
        "ratio_to_bare_same_messages": ratio,
        "ratio_to_bare_every_message": ours_s / every_s,
        "target_ratio": TARGET_RATIO,
        "meets_target": ratio <= TARGET_RATIO,
        "soc_rmse_pct": soc_rmse_pct,
        "energy_wh": analysis.energy.energy_wh,
        "batch_files": args.batch,
        "batch_distinct_files": True,
        "batch_file_min": args.batch_minutes,
        "batch_mb": batch_mb,
        "batch_1_job_time_s": batch[1],
        "batch_2_jobs_time_s": batch[2],
        "batch_speedup": batch[1] / batch[2],
        "machine_2_process_speedup": control,
        "batch_1_job_cpu_s": cpu[1],
        "batch_2_jobs_cpu_s": cpu[2],
        "cpu_count": os.cpu_count(),
        # a shared machine: other work on the cores caps the speed-up; this says how busy
        "load_average_1min": os.getloadavg()[0],
    }
    rate_text = ", ".join(f"{k} {v}" for k, v in QGC_RATES.items())
    print(f"recording: {args.minutes:g} min, {n_messages} messages ({rate_text} per s), "
          f"{n_decoded} of them decoded by both contenders")
    print(format_table(
        ["measure", "value"],
        [["pymavlink bare parse, the same messages (s)", bare_s],
         ["eepp analysis end to end (s)", ours_s],
         ["ratio (target <= 1.3)", ratio], ["analysis messages/s", n_messages / ours_s],
         ["for scale: pymavlink decoding every message (s)", every_s],
         ["SOC RMSE vs plant (%)", soc_rmse_pct],
         [f"batch of {args.batch} distinct flights of ~{args.batch_minutes:g} min, 1 job (s)", batch[1]],
         ["same, 2 jobs (s)", batch[2]], ["speed-up", batch[1] / batch[2]],
         ["CPU s, 1 job / 2 jobs", f"{cpu[1]:.1f} / {cpu[2]:.1f}"],
         ["pure-CPU control: 2 processes vs 1", control],
         ["load average (1 min)", os.getloadavg()[0]]],
    ))  # fmt: skip
    print_json(figures)
    return 0


if __name__ == "__main__":
    sys.exit(main())
