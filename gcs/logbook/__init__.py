"""The flight logbook: every flight analysed once, kept in SQLite; packs and their health.

    from gcs.logbook import Logbook, import_logs, record_flight
    with Logbook.open() as book:                # the per-user logbook (or a path)
        report = import_logs(book, ["flights/"], pack="blue-1")
    record_flight("flight.tlog", pack="blue-1")  # after a recording; never raises
"""

from gcs.logbook.imports import ImportReport, import_logs, record_flight
from gcs.logbook.store import Logbook, default_path

__all__ = ["ImportReport", "Logbook", "default_path", "import_logs", "record_flight"]
