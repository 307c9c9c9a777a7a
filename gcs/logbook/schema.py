"""The logbook's SQLite schema, versioned with `PRAGMA user_version` and migrated forward.

`MIGRATIONS[k]` takes a database from version k to k + 1; a new version is one more entry
(never an edit of an old one), so any older logbook opens and is brought up to date in
one transaction. A logbook written by a newer eepp (a version above ours) is refused
rather than guessed at.
"""

from __future__ import annotations

import sqlite3

from gcs.errors import UserError

# Version 1: flights, packs, the pack each vehicle flies now.
_V1 = """
CREATE TABLE packs (
    name TEXT PRIMARY KEY,
    serial TEXT,                      -- the autopilot's battery serial, when it sent one
    spec TEXT,                        -- the pack spec the flights were analysed with
    nominal_capacity_ah REAL,
    created_utc TEXT NOT NULL
);
CREATE TABLE vehicle_packs (          -- `--pack NAME` is remembered for the vehicle
    vehicle TEXT PRIMARY KEY,
    pack TEXT NOT NULL REFERENCES packs(name),
    since_utc TEXT NOT NULL
);
CREATE TABLE flights (
    id INTEGER PRIMARY KEY,
    file_sha256 TEXT NOT NULL UNIQUE, -- the same log imported twice is one flight
    path TEXT NOT NULL,
    format TEXT NOT NULL,             -- tlog | ulog | csv
    imported_utc TEXT NOT NULL,
    started_utc TEXT,                 -- NULL: the log does not say when it was flown
    vehicle TEXT NOT NULL,
    pack TEXT REFERENCES packs(name), -- NULL: nobody named the pack
    pack_source TEXT NOT NULL,        -- given | remembered | serial | none
    pack_spec TEXT NOT NULL,
    mission TEXT,
    route TEXT,                       -- spp | eepp | ... from our recordings' sidecar
    predicted_energy_wh REAL,
    energy_wh REAL,
    energy_source TEXT,
    predicted_time_s REAL,
    flight_time_s REAL,
    duration_s REAL,
    distance_m REAL,
    soc_start_pct REAL,
    soc_start_3sigma_pct REAL,
    soc_end_pct REAL,
    soc_end_3sigma_pct REAL,
    peak_power_w REAL,
    peak_current_a REAL,
    sop_min_w REAL,
    min_cell_v REAL,
    pnr_s REAL,                       -- point of no return (vehicle s), if the recording has it
    charge_ah REAL,
    cycles REAL,                      -- equivalent full cycles: charge / capacity
    capacity_ah REAL,                 -- EKF capacity state at the end of the flight
    capacity_sigma_ah REAL,
    resistance_factor REAL,           -- EKF resistance state (x the spec's cell table)
    resistance_factor_sigma REAL,
    resistance_ohm REAL,
    nominal_capacity_ah REAL,
    partial INTEGER NOT NULL,
    notes TEXT NOT NULL               -- JSON list of the analysis' notes
);
CREATE INDEX flights_pack_order ON flights(pack, started_utc, id);
CREATE INDEX flights_started ON flights(started_utc, id);
"""

# Version 2: `eepp logbook packs` reads only this index (no table lookups), ordered as the
# trend query numbers the flights.
_V2 = """
CREATE INDEX flights_pack_health ON flights(pack, started_utc IS NULL, started_utc, id,
    capacity_ah, resistance_factor, charge_ah, energy_wh, cycles, resistance_ohm);
"""

# Version 3: each flight keeps the battery serial its log carried (SMART_BATTERY_INFO,
# PX4's battery_status.serial_number); a serial names at most one pack.
_V3 = """
ALTER TABLE flights ADD COLUMN battery_serial TEXT;
CREATE UNIQUE INDEX packs_by_serial ON packs(serial) WHERE serial IS NOT NULL;
"""

MIGRATIONS: tuple[str, ...] = (_V1, _V2, _V3)
SCHEMA_VERSION = len(MIGRATIONS)


def version(conn: sqlite3.Connection) -> int:
    return int(conn.execute("PRAGMA user_version").fetchone()[0])


def migrate(conn: sqlite3.Connection, where: str) -> int:
    """Bring the database to SCHEMA_VERSION (one transaction); returns the version found."""
    found = version(conn)
    if found > SCHEMA_VERSION:
        raise UserError(
            f"{where}: logbook schema version {found} is newer than this eepp knows "
            f"({SCHEMA_VERSION}); update eepp-gcs to open it"
        )
    if found == SCHEMA_VERSION:
        return found
    # executescript would commit on its own; the statements run one by one inside BEGIN so
    # a failed migration leaves the old version untouched
    conn.execute("BEGIN IMMEDIATE")
    try:
        for step in MIGRATIONS[found:]:
            for statement in _statements(step):
                conn.execute(statement)
        conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
        conn.execute("COMMIT")
    except BaseException:
        conn.execute("ROLLBACK")
        raise
    return found


def _statements(script: str) -> list[str]:
    """Split a migration into statements (ours contain no ';' inside strings)."""
    lines = [line.split("--", 1)[0] for line in script.splitlines()]
    return [s.strip() for s in "\n".join(lines).split(";") if s.strip()]
