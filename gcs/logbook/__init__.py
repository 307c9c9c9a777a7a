"""The flight logbook: every flight analysed once, kept in SQLite; packs and their health.

    from gcs.logbook import Logbook, import_logs, record_flight
    with Logbook.open() as book:                # the per-user logbook (or a path)
        report = import_logs(book, ["flights/"], pack="blue-1")
    record_flight("flight.tlog", pack="blue-1")  # after a recording; never raises

The names are imported on first use: `eepp logbook list` and `packs` need only the store,
not the analysis and the estimator behind `import_logs` (scipy alone takes a second).
"""

from __future__ import annotations

import importlib
from typing import Any

_HOME = {
    "ImportReport": "gcs.logbook.imports",
    "import_logs": "gcs.logbook.imports",
    "record_flight": "gcs.logbook.imports",
    "Logbook": "gcs.logbook.store",
    "default_path": "gcs.logbook.store",
}
__all__ = sorted(_HOME)


def __getattr__(name: str) -> Any:
    if name not in _HOME:
        raise AttributeError(f"module 'gcs.logbook' has no attribute {name!r}")
    return getattr(importlib.import_module(_HOME[name]), name)
