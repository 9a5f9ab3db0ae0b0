"""The session store: every real-time run, sample by sample, in SQLite (WAL) or PostgreSQL.

The runtime writes it (:class:`SessionRecorder`); the clinician interface and
``imrac sessions`` / ``imrac export`` read it.
"""

from ._designs import cached_design, design_cache_dir
from ._export import (
    OUTCOMES,
    export_session,
    list_sessions,
    load_session,
    session_outcome,
    write_session,
)
from ._recorder import RecordSummary, SessionRecorder, SessionWriter, append_event
from ._schema import SAMPLE_COLUMNS, StoreError, engine_for, metadata

__all__ = [
    "OUTCOMES",
    "SAMPLE_COLUMNS",
    "RecordSummary",
    "SessionRecorder",
    "SessionWriter",
    "StoreError",
    "append_event",
    "cached_design",
    "design_cache_dir",
    "engine_for",
    "export_session",
    "list_sessions",
    "load_session",
    "metadata",
    "session_outcome",
    "write_session",
]
