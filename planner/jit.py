"""How the planner's hot loops are compiled (numba), shared by planner.compiled and
planner.compiled_px4.

`compiled` is numba.njit as battery.compiled uses it (planner may not import battery): IEEE
arithmetic as in Python and numpy (no fastmath: no reassociation, no fused multiply-add),
a division by zero gives inf/NaN as numpy does (error_model="numpy"), the machine code
cached on disk beside the source when that can be written (numba refuses to cache where it
cannot: see _choose_cache).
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


def _probe() -> None:  # a function of this folder, for numba to find its cache location
    pass


def _cache_found() -> bool:
    try:
        njit(cache=True)(_probe)
    except RuntimeError:  # numba: "cannot cache function ...: no locator available"
        return False
    return True


def _choose_cache() -> bool:
    """Beside the source, else the user's cache directory (numba's own choice), else a folder
    of this user's in the temporary directory: on a read-only installation without it every
    process compiled the planner afresh (tens of seconds of CPU before the first plan). The
    same choice as battery/compiled.py's, written twice because neither package may import
    the other (docs/interfaces.md); both pick the same folder."""
    if _cache_found():
        return True
    numba.config.CACHE_DIR = os.path.join(tempfile.gettempdir(), f"eepp-numba-cache-{os.getuid()}")  # type: ignore[attr-defined]
    if _cache_found():
        return True
    logging.getLogger(__name__).warning(
        "planner: no writable cache directory for compiled code (set NUMBA_CACHE_DIR): it is "
        "compiled again in every process")
    return False


CACHE = _choose_cache()


def compiled(function: _F) -> _F:
    """numba.njit with the options above (compiled on first call)."""
    return cast(_F, njit(cache=CACHE, error_model="numpy")(function))
