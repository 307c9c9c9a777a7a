"""The flight recorder: every MAVLink frame of a session into a standard .tlog, plus a sidecar.

.tlog is what QGroundControl, MAVProxy and pymavlink read: for each frame an 8-byte
big-endian count of microseconds since the Unix epoch, then the raw frame. The file is
flushed at least once a second, so a crash loses under a second. The sidecar
`<name>.json` holds what the frames do not: the mission uploaded, the vehicle profile, the
planner's prediction, the app version, and the link-loss gaps. It is rewritten atomically
(temporary file + rename), so it is never half-written. A session that ends without a
single frame leaves neither file behind.
"""

from __future__ import annotations

import json
import os
import struct
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from gcs import __version__
from gcs.errors import UserError
from gcs.link import events as ev
from gcs.output import _jsonable

FLUSH_PERIOD_S = 0.5
_STAMP = struct.Struct(">Q")


def default_directory() -> Path:
    """The per-user folder where flights go unless told otherwise."""
    from platformdirs import user_data_dir

    return Path(user_data_dir("eepp-gcs", appauthor=False)) / "flights"


class Recorder:
    """`rec = Recorder.open()`; `link.add_frame_listener(rec.write_frame)`; `rec.close()`."""

    def __init__(self, tlog_path: Path) -> None:
        self.tlog_path = tlog_path
        self.sidecar_path = tlog_path.with_suffix(".json")
        try:
            self._file = open(tlog_path, "xb")  # never overwrite a recording
        except FileExistsError:
            raise UserError(f"{tlog_path}: a recording with this name exists already") from None
        self.frames_written = 0
        self.bytes_written = 0
        self._last_flush = time.monotonic()
        self._gap_open: float | None = None
        self.meta: dict[str, Any] = {
            "app": "eepp-gcs",
            "app_version": __version__,
            "started_utc": datetime.now(UTC).isoformat(timespec="seconds"),
            "tlog": tlog_path.name,
            "gaps": [],
        }
        self._write_sidecar()

    @classmethod
    def open(cls, directory: str | Path | None = None, name: str | None = None) -> Recorder:
        """A new recording in `directory` (default: the per-user data folder)."""
        folder = Path(directory) if directory is not None else default_directory()
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"{folder}: cannot create the recordings folder: {exc.strerror}") from None
        stem = name or datetime.now().strftime("flight-%Y%m%d-%H%M%S")
        path = folder / f"{stem}.tlog"
        n = 1
        while path.exists() or path.with_suffix(".json").exists():
            n += 1
            path = folder / f"{stem}-{n}.tlog"
        return cls(path)

    def write_frame(self, wall_us: int, frame: bytes) -> None:
        if self._file.closed:
            return
        self._file.write(_STAMP.pack(wall_us))
        self._file.write(frame)
        self.frames_written += 1
        self.bytes_written += 8 + len(frame)
        now = time.monotonic()
        if now - self._last_flush >= FLUSH_PERIOD_S:
            self.flush(now)

    def flush(self, now: float | None = None) -> None:
        """Push buffered frames to the OS (the link calls it too when frames stop)."""
        if not self._file.closed:
            self._file.flush()
            self._last_flush = time.monotonic() if now is None else now

    def note(self, key: str, value: Any) -> None:
        """Put `value` (JSON-able: dicts, lists, numbers, paths) into the sidecar."""
        self.meta[key] = _jsonable(value)
        self._write_sidecar()

    def on_event(self, event: ev.TelemetryEvent) -> None:
        """Mark link-loss gaps (from LinkHealth transitions) and keep the file flushed."""
        if not isinstance(event, ev.LinkHealth):
            return
        if not event.connected and self._gap_open is None:
            age = event.last_frame_age_s or 0.0
            self._gap_open = event.wall_s - age
            self.meta["gaps"].append({"start_unix_s": self._gap_open, "end_unix_s": None})
            self._write_sidecar()
        elif event.connected and self._gap_open is not None:
            gap = self.meta["gaps"][-1]
            gap["end_unix_s"] = event.wall_s
            gap["duration_s"] = event.wall_s - self._gap_open
            self._gap_open = None
            self._write_sidecar()
        if time.monotonic() - self._last_flush >= FLUSH_PERIOD_S:
            self.flush()

    def close(self, **final: Any) -> None:
        """Finish the recording; one without a single frame (a session aborted before it
        reached a vehicle: Ctrl-C, a bad option, an unreachable URL) leaves no files."""
        if self._file.closed:
            return
        if self.frames_written == 0:
            self.discard()
            return
        self._file.close()
        self.meta.update(_jsonable(final))
        self.meta["frames"] = self.frames_written
        self.meta["bytes"] = self.bytes_written
        self.meta["ended_utc"] = datetime.now(UTC).isoformat(timespec="seconds")
        self._write_sidecar()

    def discard(self) -> None:
        """Remove the recording (a session that never reached a vehicle leaves no files)."""
        self._file.close()
        for path in (self.tlog_path, self.sidecar_path):
            path.unlink(missing_ok=True)

    def _write_sidecar(self) -> None:
        tmp = self.sidecar_path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(self.meta, indent=1, allow_nan=False) + "\n")
        os.replace(tmp, self.sidecar_path)

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
