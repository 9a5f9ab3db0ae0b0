"""The session store's schema (SQLAlchemy Core): one definition for SQLite and PostgreSQL.

``sessions``  one row per run (device, controller, settings, outcome, report);
``samples``   one row per control period (SI units, joints LH LK RH RK);
``events``    faults, warnings and notes with their time and cause.
"""

from __future__ import annotations

from typing import Any

from sqlalchemy import (
    Column,
    Engine,
    Float,
    ForeignKey,
    Integer,
    MetaData,
    String,
    Table,
    Text,
    create_engine,
    event,
)

from ..errors import InputError
from ..hw.protocol import JOINTS

__all__ = ["SAMPLE_COLUMNS", "StoreError", "engine_for", "metadata"]


class StoreError(InputError):
    """A database URL or session that cannot be used."""


metadata = MetaData()

sessions = Table(
    "sessions",
    metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    Column("started_at", Float, nullable=False, doc="Unix time of the first period, s"),
    Column("ended_at", Float),
    Column("device", String(200), nullable=False),
    Column("controller", String(40), nullable=False),
    Column("family", String(40)),
    Column("rate_hz", Float, nullable=False),
    Column("planned_duration_s", Float),
    Column("trajectory", Text),
    Column("gain_names", Text, doc="JSON list naming the samples' gains"),
    Column("patient_id", Integer, nullable=True),
    Column("final_state", String(40)),
    Column("report", Text, doc="JSON run report"),
    Column("settings", Text, doc="JSON settings of the run"),
)

SAMPLE_COLUMNS: tuple[str, ...] = (
    *(f"desired_{j}_rad" for j in JOINTS),
    *(f"measured_{j}_rad" for j in JOINTS),
    *(f"command_{j}_v" for j in JOINTS),
    *(f"voltage_{j}_v" for j in JOINTS),
    *(f"duty_{j}" for j in JOINTS),
    *(f"direction_{j}" for j in JOINTS),
)
"""Per-joint signal columns of ``samples``, in order (after ``k`` and ``t_s``)."""

samples = Table(
    "samples",
    metadata,
    Column("session_id", Integer, ForeignKey("sessions.id"), primary_key=True),
    Column("k", Integer, primary_key=True),
    Column("t_s", Float, nullable=False),
    *(
        Column(name, Integer if name.startswith(("duty_", "direction_")) else Float)
        for name in SAMPLE_COLUMNS
    ),
    Column("gains", Text, doc="JSON list, named by sessions.gain_names"),
    Column("faults", Integer, nullable=False),
    Column("mcu_faults", Integer, nullable=False),
)

events = Table(
    "events",
    metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    Column("session_id", Integer, ForeignKey("sessions.id"), nullable=False, index=True),
    Column("t_s", Float),
    Column("kind", String(20), nullable=False),
    Column("cause", Text, nullable=False),
)


def _first_line(exc: BaseException) -> str:
    # sqlalchemy appends "(Background on this error at: ...)" on a second line, and starts
    # with the driver's class, "(sqlite3.OperationalError) database or disk is full".
    text = str(exc).strip()
    if not text:
        return type(exc).__name__
    line = text.splitlines()[0]
    if line.startswith("(") and ") " in line:
        line = line.split(") ", 1)[1]
    return line if len(line) <= 200 else line[:197] + "..."


def database_url(db: str) -> str:
    """A path or URL -> SQLAlchemy URL (a bare path is an SQLite file)."""
    if "://" in db:
        return db
    if not db:
        raise StoreError("empty database path")
    return f"sqlite:///{db}"


def _add_new_columns(engine: Engine) -> None:
    """A store made by an earlier version gets the nullable columns (and their indexes) added
    since: ``create_all`` creates missing tables only, never a missing column."""
    from sqlalchemy import inspect

    insp = inspect(engine)
    present = set(insp.get_table_names())
    with engine.begin() as conn:
        for table in metadata.sorted_tables:
            if table.name not in present:
                continue
            have = {c["name"] for c in insp.get_columns(table.name)}
            added = False
            for col in table.columns:
                if col.name in have or not col.nullable or col.primary_key:
                    continue
                kind = col.type.compile(dialect=engine.dialect)
                conn.exec_driver_sql(f'ALTER TABLE "{table.name}" ADD COLUMN "{col.name}" {kind}')
                added = True
            if added:
                for index in table.indexes:
                    index.create(conn, checkfirst=True)


def engine_for(db: str, create: bool = True) -> Engine:
    """Engine for ``db`` (path, ``sqlite:///PATH`` or ``postgresql://...``), tables created.

    SQLite runs in WAL mode with ``synchronous=NORMAL``: a committed transaction survives the
    process being killed, and readers (the clinician interface) never block the writer.
    """
    url = database_url(db)
    kwargs: dict[str, Any] = {}
    if url.startswith("sqlite"):
        kwargs["connect_args"] = {"check_same_thread": False, "timeout": 30}
    try:
        engine = create_engine(url, **kwargs)
    except Exception as exc:  # sqlalchemy raises several types for a bad URL
        raise StoreError(f"cannot use database {db!r}: {_first_line(exc)}") from None
    if url.startswith("sqlite"):

        @event.listens_for(engine, "connect")
        def _pragmas(dbapi_conn: Any, _record: Any) -> None:
            cur = dbapi_conn.cursor()
            cur.execute("PRAGMA journal_mode=WAL")
            cur.execute("PRAGMA synchronous=NORMAL")
            cur.execute("PRAGMA foreign_keys=ON")
            cur.close()

    if create:
        try:
            metadata.create_all(engine)
            _add_new_columns(engine)
        except Exception as exc:
            raise StoreError(f"cannot open database {db!r}: {_first_line(exc)}") from None
    return engine
