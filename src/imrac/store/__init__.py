"""The session store: every real-time run, sample by sample, in SQLite (WAL) or PostgreSQL.

The runtime writes it (:class:`SessionRecorder`); the clinician interface and
``imrac sessions`` / ``imrac export`` read it.
"""

from . import _designs, _export, _recorder, _schema
from ._designs import *  # noqa: F403
from ._export import *  # noqa: F403
from ._recorder import *  # noqa: F403
from ._schema import *  # noqa: F403

__all__ = [*_designs.__all__, *_export.__all__, *_recorder.__all__, *_schema.__all__]
