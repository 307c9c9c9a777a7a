"""Write files so that they appear whole or not at all: the one atomic-write helper.

Every file the project writes for the user (mission files, maps, reports, CSV exports) goes
through here: the data goes to a temporary file in the destination folder, is flushed to
disk (fsync), gets the mode an ordinary `open()` would give (0666 minus the umask; mkstemp
alone makes 0600), and is renamed over the destination; the folder is fsynced so the rename
survives a power cut. On any failure, Ctrl-C included, the temporary file is removed and the
old file (or no file) stays.

`atomic_set()` extends this to a set of files (the six files of `eepp plan`): inside it the
writes are staged, and only when the block ends without an error are they all renamed into
place; otherwise every staged temporary file is removed and none of the set appears.
"""

from __future__ import annotations

import contextvars
import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from planner.errors import PlanError

# (temporary path, destination) of the files staged by the innermost atomic_set()
_staged: contextvars.ContextVar[list[tuple[Path, Path]] | None] = contextvars.ContextVar(
    "planner_atomic_set", default=None)


def _umask() -> int:
    # os.umask() can only be read by setting it, which races with other threads (the app's
    # workers write files too); Linux shows it in /proc.
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:  # not every platform or file system lets a folder be opened
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _destination(path: str | Path) -> Path:
    """The checked destination: its folder must exist and be a folder, it must not be one."""
    path = Path(path)
    folder = path.parent
    if path.is_dir():
        raise PlanError(f"{path}: is a folder, cannot write a file there")
    if not folder.is_dir():
        what = "is a file, not a folder" if folder.exists() else "no such folder"
        raise PlanError(f"{folder}: {what} (writing {path.name})")
    return path


def _temporary(path: Path) -> tuple[int, Path]:
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except PermissionError:
        raise PlanError(f"{path.parent}: permission denied, cannot write {path.name} there") from None
    except OSError as exc:
        raise PlanError(f"{path.parent}: cannot write {path.name} there ({exc.strerror})") from None
    return fd, Path(tmp)


def atomic_write_with(path: str | Path, write: Callable[[Path], None]) -> Path:
    """Let `write(tmp_path)` make the file (e.g. matplotlib's savefig), then put it in place."""
    dest = _destination(path)
    fd, tmp = _temporary(dest)
    os.close(fd)
    try:
        write(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        _commit_or_stage(tmp, dest)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return dest


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write `data` to `path` whole or not at all."""
    def write(tmp: Path) -> None:
        tmp.write_bytes(data)

    return atomic_write_with(path, write)


def atomic_write_text(path: str | Path, text: str, newline: str = "\n") -> Path:
    """Write `text` (UTF-8; "\\n" written as `newline`, "" = as given) whole or not at all."""
    if not isinstance(text, str):
        raise TypeError(f"atomic_write_text needs a str, got {type(text).__name__}")
    if newline not in ("", "\n"):
        text = text.replace("\n", newline)
    return atomic_write_bytes(path, text.encode("utf-8"))


def _commit_or_stage(tmp: Path, dest: Path) -> None:
    staged = _staged.get()
    if staged is not None:
        staged.append((tmp, dest))
        return
    os.replace(tmp, dest)
    _fsync_dir(dest.parent)


@contextmanager
def atomic_set() -> Iterator[None]:
    """Files written by the atomic writers inside this block appear together or not at all.

    The set is per thread (and per asyncio task): open it in the thread that writes.
    """
    staged: list[tuple[Path, Path]] = []
    token = _staged.set(staged)
    try:
        yield
    except BaseException:
        for tmp, _ in staged:
            tmp.unlink(missing_ok=True)
        raise
    finally:
        _staged.reset(token)
    placed: list[tuple[Path, bool]] = []
    try:
        for tmp, dest in staged:
            existed = dest.exists()
            os.replace(tmp, dest)
            placed.append((dest, existed))
    except BaseException:
        # interrupted while renaming (rare: renames take microseconds): take back the new
        # files of the set so that it is still none of it (files it replaced stay replaced)
        for tmp, _ in staged:
            tmp.unlink(missing_ok=True)
        for dest, existed in placed:
            if not existed:
                dest.unlink(missing_ok=True)
        raise
    for folder in {dest.parent for _, dest in staged}:
        _fsync_dir(folder)
