"""Reading the session store back: list sessions, load one, export to CSV or Parquet."""

from __future__ import annotations

import csv
import io
import json
import os
import tempfile
from pathlib import Path
from typing import Any, BinaryIO

from sqlalchemy import func, select
from sqlalchemy.exc import SQLAlchemyError

from ._schema import (
    SAMPLE_COLUMNS,
    StoreError,
    _first_line,
    engine_for,
    events,
    samples,
    sessions,
)

__all__ = [
    "OUTCOMES",
    "export_session",
    "list_sessions",
    "load_session",
    "session_outcome",
    "write_session",
]


def _not_a_store(db: str, exc: Exception) -> StoreError:
    return StoreError(f"{db} is not an imrac session store ({_first_line(exc)})")


OUTCOMES = ("completed", "stopped", "estop", "fault", "error", "unfinished")


def session_outcome(final_state: str | None, faults: list[dict[str, Any]] | None) -> str:
    """How a recorded session ended: ``completed``, ``stopped``, ``estop``, ``fault``,
    ``error``, or ``unfinished`` (the record has no outcome: the process was killed, the
    machine lost power, its disk filled before the end)."""
    if final_state is None:
        return "unfinished"
    if final_state == "fault" and any(
        str(f.get("cause", "")).startswith("emergency stop") for f in faults or []
    ):
        return "estop"
    if final_state in OUTCOMES:
        return final_state
    return "fault" if final_state == "no_device" else "error"


def list_sessions(
    db: str, *, patient_id: int | None = None, session_id: int | None = None
) -> list[dict[str, Any]]:
    """Every session with its outcome and sample count, oldest first (reading only); only
    ``patient_id``'s, or only session ``session_id``, when given."""
    where = []
    if patient_id is not None:
        where.append(sessions.c.patient_id == patient_id)
    if session_id is not None:
        where.append(sessions.c.id == session_id)
    engine = engine_for(db, create=False)
    try:
        with engine.connect() as conn:
            rows = conn.execute(
                select(sessions).where(*where).order_by(sessions.c.id)
            ).mappings().all()  # fmt: skip
            ids = [int(r["id"]) for r in rows]
            count = select(samples.c.session_id, func.count()).group_by(samples.c.session_id)
            if where:
                count = count.where(samples.c.session_id.in_(ids))
            counts: dict[int, int] = {int(sid): int(n) for sid, n in conn.execute(count).all()}
    except SQLAlchemyError as exc:
        raise _not_a_store(db, exc) from None
    finally:
        engine.dispose()
    out = []
    for r in rows:
        d = dict(r)
        d["report"] = json.loads(d["report"]) if d.get("report") else None
        d["settings"] = json.loads(d["settings"]) if d.get("settings") else None
        d["gain_names"] = json.loads(d["gain_names"]) if d.get("gain_names") else []
        d["samples"] = int(counts.get(d["id"], 0))
        d["outcome"] = session_outcome(d.get("final_state"), (d["report"] or {}).get("faults"))
        out.append(d)
    return out


def load_session(db: str, session_id: int) -> dict[str, Any]:
    """One session: ``{"session": {...}, "columns": [...], "rows": [...], "events": [...]}``.

    ``rows`` are tuples in ``columns`` order; the gains are expanded into one column each,
    named by the session's ``gain_names``.
    """
    engine = engine_for(db, create=False)
    try:
        with engine.connect() as conn:
            meta = conn.execute(select(sessions).where(sessions.c.id == session_id)).mappings()
            found = meta.first()
            if found is None:
                raise StoreError(f"no session {session_id} in {db}")
            info = dict(found)
            data = conn.execute(
                select(samples).where(samples.c.session_id == session_id).order_by(samples.c.k)
            ).mappings()
            sample_rows = [dict(r) for r in data]
            evs = [
                dict(r)
                for r in conn.execute(
                    select(events.c.t_s, events.c.kind, events.c.cause)
                    .where(events.c.session_id == session_id)
                    .order_by(events.c.id)
                ).mappings()
            ]
    except SQLAlchemyError as exc:
        raise _not_a_store(db, exc) from None
    finally:
        engine.dispose()
    gain_names = json.loads(info["gain_names"]) if info.get("gain_names") else []
    columns = ["k", "t_s", *SAMPLE_COLUMNS, *(f"gain_{g}" for g in gain_names), "faults",
               "mcu_faults"]  # fmt: skip
    rows = []
    for r in sample_rows:
        gains = json.loads(r["gains"]) if r["gains"] else []
        gains = (gains + [None] * len(gain_names))[: len(gain_names)]
        rows.append(
            (r["k"], r["t_s"], *(r[c] for c in SAMPLE_COLUMNS), *gains, r["faults"],
             r["mcu_faults"])
        )  # fmt: skip
    return {"session": info, "columns": columns, "rows": rows, "events": evs}


def write_session(db: str, session_id: int, fh: BinaryIO, kind: str) -> int:
    """Write one session's samples to the open binary file ``fh`` as ``kind`` (``"csv"`` or
    ``"parquet"``); returns the rows (the web streams exports from an unnamed file)."""
    if kind not in ("csv", "parquet"):
        raise StoreError(f"export as csv or parquet, not {kind!r}")
    data = load_session(db, session_id)
    if kind == "csv":
        text = io.TextIOWrapper(fh, encoding="utf-8", newline="", write_through=True)
        w = csv.writer(text)
        w.writerow(data["columns"])
        w.writerows(data["rows"])
        text.detach()  # leave ``fh`` open for the caller
    else:
        import pyarrow as pa
        import pyarrow.parquet as pq

        cols = list(zip(*data["rows"], strict=True)) if data["rows"] else [()] * len(
            data["columns"])  # fmt: skip
        table = pa.table({name: list(col) for name, col in zip(data["columns"], cols,
                                                                 strict=True)})  # fmt: skip
        pq.write_table(table, fh)
    return len(data["rows"])


def export_session(db: str, session_id: int, path: str | os.PathLike[str]) -> int:
    """Write one session's samples to ``path`` (``.csv`` or ``.parquet``); returns the rows.

    The file appears complete or not at all (written beside it, then renamed).
    """
    target = Path(path)
    kind = target.suffix.lower()
    if kind not in (".csv", ".parquet"):
        raise StoreError(f"export file must end in .csv or .parquet, got {target.name!r}")
    fd, tmp = tempfile.mkstemp(dir=target.parent or ".", prefix=".export-", suffix=kind)
    try:
        with os.fdopen(fd, "wb") as fh:
            n = write_session(db, session_id, fh, kind[1:])
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return n
