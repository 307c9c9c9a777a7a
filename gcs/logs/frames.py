"""Walking the frames of a .tlog without decoding them.

A .tlog is, for each frame, an 8-byte big-endian microseconds timestamp followed by one raw
MAVLink 1 (0xFE) or 2 (0xFD) frame. Reading the header bytes is enough to know the sender and
the message id, so only the few message types an analysis needs are handed to pymavlink for
decoding (and CRC checking); everything else is skipped at the cost of a few byte reads.
That is what makes the analysis cheaper than pymavlink's full parse of the same file.

Damage is reported, not hidden: a frame cut by the end of the file, or bytes that are not a
frame (the walk then resynchronises on the next plausible timestamp + magic byte), become
`Damage` records with their byte offset.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass, field

from gcs.logs.series import Damage

MAGIC_V1 = 0xFE
MAGIC_V2 = 0xFD
_TS = struct.Struct(">Q")
# Timestamps a real .tlog can hold: microseconds between 2000 and 2100.
_TS_MIN_US = 946_684_800 * 10**6
_TS_MAX_US = 4_102_444_800 * 10**6
# How far (forward) a resynchronised timestamp may be from the last good one.
_RESYNC_WINDOW_US = 3600 * 10**6
CHAIN = 3  # frames in a row that make a resynchronisation (or a time jump) believable


@dataclass
class Frame:
    offset: int  # byte offset of the frame's timestamp in the file
    time_us: int  # the tlog timestamp (ground arrival time, µs since the Unix epoch)
    sysid: int
    compid: int
    msgid: int
    start: int  # offset of the magic byte
    end: int  # one past the frame's last byte


@dataclass
class FrameWalk:
    """Iterates frames of `data`; `damage` fills in as the walk meets it."""

    data: bytes
    wanted: frozenset[int] | None = None  # message ids to yield; None = all
    damage: list[Damage] = field(default_factory=list)
    frames: int = 0  # every good frame walked, yielded or not
    time_jumps: int = 0  # timestamps jumping by more than the window, between good frames

    def __iter__(self) -> Iterator[Frame]:
        data = self.data
        n = len(data)
        pos = 0
        last_us: int | None = None
        wanted = self.wanted
        while pos < n:
            if n - pos < 8 + 8:  # not even a timestamp and the smallest frame
                self.damage.append(
                    Damage(pos, "truncated", f"{n - pos} trailing bytes, too short for a frame")
                )
                return
            magic = data[pos + 8]
            if magic == MAGIC_V2:
                length = 12 + data[pos + 9] + (13 if data[pos + 10] & 0x01 else 0)
                sysid, compid = data[pos + 13], data[pos + 14]
                msgid = data[pos + 15] | data[pos + 16] << 8 | data[pos + 17] << 16
            elif magic == MAGIC_V1:
                length = 8 + data[pos + 9]
                sysid, compid, msgid = data[pos + 11], data[pos + 12], data[pos + 13]
            else:
                length = 0
            time_us = _TS.unpack_from(data, pos)[0]
            good = length > 0 and _TS_MIN_US <= time_us <= _TS_MAX_US
            if good and not _follows(time_us, last_us):
                # a recording paused for hours, or two sessions in one file: a jump between
                # frames that chain well is time, not damage
                good = self._chain_ok(pos)
                self.time_jumps += good
            if not good:
                resumed = self._resync(pos + 1)
                skipped = (resumed if resumed is not None else n) - pos
                where = f"resumed at byte {resumed}" if resumed is not None else "no frame after it"
                self.damage.append(
                    Damage(pos, "corrupt", f"{skipped} bytes are not MAVLink frames, {where}")
                )
                if resumed is None:
                    return
                pos, last_us = resumed, None
                continue
            end = pos + 8 + length
            if end > n:
                self.damage.append(
                    Damage(pos, "truncated", f"last frame cut: {n - pos - 8} of {length} bytes")
                )
                return
            last_us = time_us
            self.frames += 1
            if wanted is None or msgid in wanted:
                yield Frame(pos, time_us, sysid, compid, msgid, pos + 8, end)
            pos = end

    def _frame_length(self, pos: int) -> int:
        """Length of the frame whose timestamp is at `pos`, 0 if there is none there."""
        data = self.data
        if pos + 16 > len(data):
            return 0
        if not _TS_MIN_US <= _TS.unpack_from(data, pos)[0] <= _TS_MAX_US:
            return 0
        magic = data[pos + 8]
        if magic == MAGIC_V2:
            return 12 + data[pos + 9] + (13 if data[pos + 10] & 0x01 else 0)
        if magic == MAGIC_V1:
            return 8 + data[pos + 9]
        return 0

    def _chain_ok(self, pos: int, count: int = CHAIN) -> bool:
        """`count` frames in a row from `pos`, each timestamp following the one before
        (running into the end of the file counts as fine: a cut is reported on its own)."""
        last_us = None
        for _ in range(count):
            if pos >= len(self.data):
                return last_us is not None
            length = self._frame_length(pos)
            if not length:
                return False
            time_us = _TS.unpack_from(self.data, pos)[0]
            if not _follows(time_us, last_us):
                return False
            last_us, pos = time_us, pos + 8 + length
        return True

    def _resync(self, start: int) -> int | None:
        """The offset of the next timestamp + magic byte that starts a chain of frames."""
        data, n = self.data, len(self.data)
        next_at = {m: data.find(m, start + 8) for m in (b"\xfd", b"\xfe")}
        while True:
            live = [at for at in next_at.values() if at >= 0]
            if not live:
                return None
            magic_at = min(live)
            if self._chain_ok(magic_at - 8):
                return magic_at - 8
            key = b"\xfd" if next_at[b"\xfd"] == magic_at else b"\xfe"
            next_at[key] = data.find(key, magic_at + 1)
            if magic_at + 8 > n:
                return None


def _follows(time_us: int, last_us: int | None) -> bool:
    """Frames are written in arrival order; allow a little jitter backwards."""
    return last_us is None or last_us - 10**6 <= time_us <= last_us + _RESYNC_WINDOW_US


def looks_like_tlog(head: bytes) -> bool:
    """True when the file starts like a .tlog: a plausible timestamp then a magic byte."""
    if len(head) < 9 or head[8] not in (MAGIC_V1, MAGIC_V2):
        return False
    return bool(_TS_MIN_US <= _TS.unpack_from(head, 0)[0] <= _TS_MAX_US)
