"""How the battery package compiles its hot loops (numba) and where it keeps them.

`compiled(signature)` is numba.njit as used here: with a signature the function is
compiled when its module is imported (never on a live sample); arithmetic is IEEE as in
numpy (no fastmath: no reassociation, no fused multiply-add) and a division by zero gives
inf/NaN as numpy does (error_model="numpy"), so compiled code gives numpy's numbers to
rounding; the machine code is cached on disk, so only the first import compiles. It runs
without the GIL (nogil): a long filter run in a thread (an analysis, a logbook import) must
leave the app's event loop and MAVSDK's callbacks running, or a live link looks lost.

numba keeps that cache in `__pycache__` beside the source or, where the installation is
read-only, in the user's cache directory (NUMBA_CACHE_DIR overrides both). Where neither is
writable numba refuses to cache at all (RuntimeError at import: the app would not start),
so the cache then goes to a folder of this user's in the temporary directory, and, if even
that cannot be written, the functions are compiled afresh in every process (~6 s CPU,
logged as a warning).
"""

from __future__ import annotations

import logging
import os
import tempfile
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba
from numba import njit

_F = TypeVar("_F", bound=Callable[..., Any])
_log = logging.getLogger(__name__)


def _probe() -> None:  # a function of this folder, for numba to find its cache location
    pass


def _cache_found() -> bool:
    """Can numba cache a function of this folder? (Making a cached dispatcher looks for
    the location; nothing is compiled.)"""
    try:
        njit(cache=True)(_probe)
    except RuntimeError:  # numba: "cannot cache function ...: no locator available"
        return False
    return True


def _choose_cache() -> bool:
    if _cache_found():
        return True
    folder = os.path.join(tempfile.gettempdir(), f"eepp-numba-cache-{os.getuid()}")
    numba.config.CACHE_DIR = folder  # type: ignore[attr-defined]  # what NUMBA_CACHE_DIR sets
    if _cache_found():
        _log.info("battery: compiled code cached in %s (the package and the user's cache "
                  "directory are read-only)", folder)
        return True
    _log.warning("battery: no writable cache directory for compiled code (set NUMBA_CACHE_DIR):"
                 " it is compiled again in every process")
    return False


CACHE = _choose_cache()


def compiled(signature: str | None = None) -> Callable[[_F], _F]:
    """numba.njit with this package's options (see the module's docstring)."""
    if signature is None:
        return cast(Callable[[_F], _F], njit(cache=CACHE, error_model="numpy", nogil=True))
    return cast(Callable[[_F], _F], njit(signature, cache=CACHE, error_model="numpy", nogil=True))
