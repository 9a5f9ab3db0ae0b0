"""The session store: every real-time run, sample by sample, in SQLite (WAL) or PostgreSQL.

The runtime writes it (:class:`SessionRecorder`); the clinician interface and
``imrac sessions`` / ``imrac export`` read it.
"""

from ._export import export_session, list_sessions, load_session, write_session
from ._recorder import RecordSummary, SessionRecorder, SessionWriter, append_event
from ._schema import SAMPLE_COLUMNS, StoreError, engine_for

__all__ = [
    "SAMPLE_COLUMNS",
    "RecordSummary",
    "SessionRecorder",
    "SessionWriter",
    "StoreError",
    "append_event",
    "engine_for",
    "export_session",
    "list_sessions",
    "load_session",
    "write_session",
]
