"""The logbook file: one SQLite database, every write one transaction.

SQLite's journal makes each transaction all-or-nothing even when the process is killed
(-9) in the middle, so a flight is either in the logbook with every column or not at all.
WAL mode lets `eepp logbook list` (or the app) read while an import writes.
`synchronous=NORMAL` with WAL survives a killed process; only a power cut can lose the
last transactions (never corrupt the file).
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Iterable, Mapping
from datetime import UTC, datetime
from pathlib import Path
from types import TracebackType
from typing import Any

from gcs.errors import UserError
from gcs.logbook.schema import migrate

BUSY_TIMEOUT_S = 30.0  # another eepp writing the same logbook: wait this long for it


def default_path() -> Path:
    """`logbook.sqlite` in the per-user data folder (beside the recordings' folder)."""
    from gcs.recorder import default_directory

    return default_directory().parent / "logbook.sqlite"


def utc_now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


class Logbook:
    """`with Logbook.open(path) as book: book.add_flight(row)`."""

    def __init__(self, conn: sqlite3.Connection, path: Path) -> None:
        self.conn = conn
        self.path = path

    @classmethod
    def open(cls, path: str | Path | None = None) -> Logbook:
        path = Path(path) if path is not None else default_path()
        if path.is_dir():
            raise UserError(f"{path}: is a folder; --logbook wants a file (e.g. {path}/logbook.sqlite)")
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            conn = sqlite3.connect(path, timeout=BUSY_TIMEOUT_S, isolation_level=None)
            conn.row_factory = sqlite3.Row
            conn.execute("PRAGMA journal_mode=WAL")
            conn.execute("PRAGMA synchronous=NORMAL")
            conn.execute("PRAGMA foreign_keys=ON")
            migrate(conn, str(path))
        except sqlite3.DatabaseError as exc:
            raise UserError(f"{path}: not a logbook (SQLite says: {exc})") from None
        except OSError as exc:
            raise UserError(f"{path}: cannot open the logbook ({exc.strerror or exc})") from None
        return cls(conn, path)

    def close(self) -> None:
        self.conn.close()

    def __enter__(self) -> Logbook:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- writing ---------------------------------------------------------------------------
    def add_flight(self, row: Mapping[str, Any], remember_pack: bool = False) -> int | None:
        """Insert one flight (and its pack, if new) in one transaction; returns its id, or
        None when a flight with the same file hash is in already. `remember_pack` makes
        the row's pack the one its vehicle flies from now on."""
        row = dict(row)
        row.setdefault("imported_utc", utc_now())
        if isinstance(row.get("notes"), list):
            row["notes"] = json.dumps(row["notes"])
        cols = ", ".join(row)
        marks = ", ".join(f":{k}" for k in row)
        with self._transaction():
            self._add_pack(row)
            if row.get("pack") and remember_pack:
                self._remember(row["vehicle"], row["pack"])
            cur = self.conn.execute(f"INSERT OR IGNORE INTO flights ({cols}) VALUES ({marks})", row)
            return cur.lastrowid if cur.rowcount == 1 else None

    def add_flights(self, rows: Iterable[Mapping[str, Any]]) -> int:
        """Many rows in one transaction (bulk loads, the bench); returns how many were new."""
        added = 0
        with self._transaction():
            for row in rows:
                row = dict(row)
                row.setdefault("imported_utc", utc_now())
                if isinstance(row.get("notes"), list):
                    row["notes"] = json.dumps(row["notes"])
                self._add_pack(row)
                cols, marks = ", ".join(row), ", ".join(f":{k}" for k in row)
                added += self.conn.execute(
                    f"INSERT OR IGNORE INTO flights ({cols}) VALUES ({marks})", row).rowcount
        return added

    def _add_pack(self, row: Mapping[str, Any]) -> None:
        """The row's pack into `packs` if new; the flight's battery serial becomes the pack's
        when neither has one yet (a serial names at most one pack)."""
        if not row.get("pack"):
            return
        self.conn.execute(
            "INSERT OR IGNORE INTO packs (name, spec, nominal_capacity_ah, created_utc) "
            "VALUES (?, ?, ?, ?)",
            (row["pack"], row.get("pack_spec"), row.get("nominal_capacity_ah"), utc_now()),
        )
        if row.get("battery_serial"):
            self.conn.execute(
                "UPDATE packs SET serial = :serial WHERE name = :name AND serial IS NULL "
                "AND NOT EXISTS (SELECT 1 FROM packs WHERE serial = :serial)",
                {"serial": row["battery_serial"], "name": row["pack"]},
            )

    def remember_pack(self, vehicle: str, pack: str) -> None:
        """From now on `vehicle` flies `pack` (until told another)."""
        with self._transaction():
            self.conn.execute("INSERT OR IGNORE INTO packs (name, created_utc) VALUES (?, ?)",
                              (pack, utc_now()))  # fmt: skip
            self._remember(vehicle, pack)

    def _remember(self, vehicle: str, pack: str) -> None:
        self.conn.execute(
            "INSERT INTO vehicle_packs (vehicle, pack, since_utc) VALUES (?, ?, ?) "
            "ON CONFLICT(vehicle) DO UPDATE SET pack = excluded.pack, since_utc = excluded.since_utc "
            "WHERE vehicle_packs.pack != excluded.pack",
            (vehicle, pack, utc_now()),
        )

    def _transaction(self) -> _Transaction:
        return _Transaction(self.conn)

    # -- reading ---------------------------------------------------------------------------
    def pack_of_vehicle(self, vehicle: str) -> str | None:
        row = self.conn.execute("SELECT pack FROM vehicle_packs WHERE vehicle = ?", (vehicle,)).fetchone()
        return row["pack"] if row else None

    def pack_of_serial(self, serial: str) -> str | None:
        """The pack whose battery serial this is (None: no pack has it yet)."""
        row = self.conn.execute("SELECT name FROM packs WHERE serial = ?", (serial,)).fetchone()
        return row["name"] if row else None

    def known_hashes(self, hashes: Iterable[str]) -> dict[str, int]:
        """Which of `hashes` are in the logbook already: hash -> flight id."""
        found: dict[str, int] = {}
        hashes = list(hashes)
        for i in range(0, len(hashes), 500):  # SQLite's limit on bound parameters
            chunk = hashes[i : i + 500]
            marks = ", ".join("?" * len(chunk))
            for r in self.conn.execute(
                f"SELECT id, file_sha256 FROM flights WHERE file_sha256 IN ({marks})", chunk
            ):
                found[r["file_sha256"]] = r["id"]
        return found

    def flights(self, pack: str | None = None, vehicle: str | None = None,
                since: str | None = None, until: str | None = None,
                limit: int | None = None) -> list[dict[str, Any]]:
        """Flights in the order they were flown (unknown times last, by import order)."""
        where, args = [], []
        for column, op, value in (("pack", "=", pack), ("vehicle", "=", vehicle),
                                  ("started_utc", ">=", since), ("started_utc", "<", until)):
            if value is not None:
                where.append(f"{column} {op} ?")
                args.append(value)
        sql = "SELECT * FROM flights"
        if where:
            sql += " WHERE " + " AND ".join(where)
        sql += " ORDER BY started_utc IS NULL, started_utc, id"
        if limit is not None:
            sql += f" LIMIT {int(limit)}"
        return [_row(r) for r in self.conn.execute(sql, args)]

    def flight(self, key: str) -> dict[str, Any]:
        """One flight by id, or by (a unique prefix of) its file hash."""
        if key.isdigit():
            r = self.conn.execute("SELECT * FROM flights WHERE id = ?", (int(key),)).fetchone()
            if r is None:
                raise UserError(f"flight {key}: no such flight in {self.path}")
            return _row(r)
        rows = self.conn.execute("SELECT * FROM flights WHERE file_sha256 LIKE ? LIMIT 2",
                                 (key.lower() + "%",)).fetchall()  # fmt: skip
        if len(rows) != 1:
            why = "no flight has" if not rows else "more than one flight has"
            raise UserError(f"flight {key}: {why} a file hash starting so in {self.path}")
        return _row(rows[0])

    def count(self) -> int:
        return int(self.conn.execute("SELECT COUNT(*) FROM flights").fetchone()[0])


def _row(r: sqlite3.Row) -> dict[str, Any]:
    d = dict(r)
    if isinstance(d.get("notes"), str):
        d["notes"] = json.loads(d["notes"])
    d["partial"] = bool(d.get("partial"))
    return d


class _Transaction:
    """BEGIN IMMEDIATE ... COMMIT, ROLLBACK on any exception (the connection is in
    autocommit mode, so nothing else opens transactions behind our back)."""

    def __init__(self, conn: sqlite3.Connection) -> None:
        self.conn = conn

    def __enter__(self) -> None:
        self.conn.execute("BEGIN IMMEDIATE")

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.conn.execute("ROLLBACK" if exc_type else "COMMIT")
