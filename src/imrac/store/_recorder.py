"""Crash-safe session recording: the loop hands samples over, a writer process commits them.

The control loop must never wait on a disk, so :meth:`SessionRecorder.append` only writes the
packed sample to a pipe; a writer process commits whatever has arrived every ``commit_every_s``
(25 ms by default) in one transaction.  SQLite in WAL mode makes each commit durable against
the process being killed, so a killed run loses at most the samples of the last commit
interval (well inside the 100 ms the runtime promises).

A commit that fails (a full disk, a database gone) is never silent: the writer raises
:attr:`SessionRecorder.failure` (a shared flag the loop reads every period: it faults, the
motors go to zero), tries to record the fault itself in a transaction of its own, and counts
exactly what was stored, so the run's report can say what was lost
(:meth:`SessionRecorder.close` returns it).
"""

from __future__ import annotations

import contextlib
import json
import multiprocessing
import os
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

import numpy as np
from sqlalchemy import insert, update

from ..metrics import json_value
from ..runtime.loop import Sample
from ._schema import (
    SAMPLE_COLUMNS,
    StoreError,
    _first_line,
    engine_for,
    events,
    samples,
    sessions,
)

__all__ = ["RecordSummary", "SessionRecorder", "SessionWriter", "append_event"]

_N_FIXED = 2 + len(SAMPLE_COLUMNS) + 2  # k, t_s, the joint columns, faults, mcu_faults


def _pack(s: Sample) -> bytes:
    """One sample as float64s: cheap to send, so the control loop never waits on the writer."""
    return np.concatenate(
        (
            [float(s.k), s.t_s],
            s.desired_rad, s.measured_rad, np.asarray(s.command_v, dtype=float).reshape(-1),
            s.voltage_v, np.asarray(s.duty, dtype=float), np.asarray(s.direction, dtype=float),
            [float(s.faults), float(s.mcu_faults)],
            s.gains,
        )
    ).tobytes()  # fmt: skip


def _unpack(session_id: int, data: bytes) -> dict[str, Any]:
    a = np.frombuffer(data, dtype=np.float64)
    n = len(SAMPLE_COLUMNS)
    row: dict[str, Any] = {"session_id": session_id, "k": int(a[0]), "t_s": float(a[1])}
    for name, v in zip(SAMPLE_COLUMNS, a[2 : 2 + n].tolist(), strict=True):
        row[name] = int(v) if name.startswith(("duty_", "direction_")) else v
    row["faults"] = int(a[2 + n])
    row["mcu_faults"] = int(a[3 + n])
    # Shortest round-trip repr: the gains come back bit for bit.
    row["gains"] = json.dumps([g if np.isfinite(g) else None for g in a[_N_FIXED:].tolist()])
    # JSON and some databases have no NaN: a non-finite value (what faulted the run) is NULL.
    for key, v in row.items():
        if isinstance(v, float) and not np.isfinite(v):
            row[key] = None
    return row


# Shared flags between the writer and the loop (one byte each: read every period for free).
_OK, _FAILED = 0, 1


def _writer_main(
    conn: Connection, ready: Any, db: str | None, session_id: int, commit_every_s: float,
    shared: Any, back: Connection,
) -> None:  # fmt: skip
    """The writer process: commit what arrived every ``commit_every_s``, until told to stop
    or the parent is gone (then commit what arrived and exit).

    ``shared`` holds ``[failed, stored samples, outcome recorded]``; ``back`` carries the
    first error's text to the parent.  A writer started ahead of time (``db`` None: a
    :class:`SessionWriter`) first waits for the session it records."""
    if db is None:
        try:
            first = json.loads(conn.recv_bytes())
        except (EOFError, OSError):
            return  # dismissed unused
        db, session_id = str(first["db"]), int(first["session_id"])
        commit_every_s = float(first["commit_every_s"])
    engine = engine_for(db, create=False)
    ready.set()
    rows: list[dict[str, Any]] = []
    evs: list[dict[str, Any]] = []
    updates: dict[str, Any] = {}
    failed = False

    def fail(exc: BaseException) -> None:
        nonlocal failed
        failed = True
        shared[0] = _FAILED
        with contextlib.suppress(OSError):
            back.send_bytes(f"recording failed: {_first_line(exc)}".encode())
        # The fault itself, where the disk still allows it: a small transaction of its own.
        with contextlib.suppress(Exception), engine.begin() as c:
            c.execute(insert(events).values(session_id=session_id, t_s=None, kind="fault",
                      cause=f"recording failed: {_first_line(exc)}"))  # fmt: skip
            c.execute(update(sessions).where(sessions.c.id == session_id)
                      .values(final_state="fault"))  # fmt: skip

    def commit(final: bool = False) -> None:
        if failed:
            # What arrives after a failed commit is counted as lost (never half-stored);
            # only the outcome (a few hundred bytes) is tried once more at the end.
            rows.clear()
            if not final:
                evs.clear()
                return
        if not (rows or evs or updates):
            return
        try:
            with engine.begin() as c:
                if rows:
                    c.execute(insert(samples), rows)
                if evs:
                    c.execute(insert(events), evs)
                if updates:
                    c.execute(update(sessions).where(sessions.c.id == session_id)
                              .values(**updates))  # fmt: skip
        except Exception as exc:  # a full disk, a database gone: sqlalchemy's many types
            if not failed:
                fail(exc)
            rows.clear()
            evs.clear()
            return
        shared[1] += len(rows)
        if "final_state" in updates:
            shared[2] = 1
        rows.clear()
        evs.clear()
        updates.clear()

    deadline = time.monotonic() + commit_every_s
    running = True
    while running:
        try:
            while running and conn.poll(max(0.0, deadline - time.monotonic())):
                data = conn.recv_bytes()
                if data[:1] == b"{":
                    msg = json.loads(data)
                    if msg["kind"] == "stop":
                        running = False
                    elif msg["kind"] == "event":
                        evs.append({"session_id": session_id, "t_s": msg["t_s"],
                                    "kind": msg["what"], "cause": msg["cause"]})  # fmt: skip
                    else:
                        updates[msg["column"]] = msg["value"]
                elif not failed:
                    rows.append(_unpack(session_id, data))
                if time.monotonic() >= deadline:
                    break
        except (EOFError, OSError):
            running = False  # the parent is gone: keep what it sent
        commit(final=not running)
        deadline = time.monotonic() + commit_every_s
    engine.dispose()


@dataclass(frozen=True)
class RecordSummary:
    """What a recorder stored: the run's report says it, so nothing is lost silently."""

    session_id: int
    sent_samples: int
    stored_samples: int
    error: str | None
    """The first failure (``recording failed: database or disk is full``), or None."""
    outcome_recorded: bool
    """Whether the session's outcome and report reached the database."""

    @property
    def lost_samples(self) -> int:
        """Samples the loop handed over that are not in the database."""
        return self.sent_samples - self.stored_samples

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (with ``lost_samples``)."""
        return {
            "session_id": self.session_id, "sent_samples": self.sent_samples,
            "stored_samples": self.stored_samples, "lost_samples": self.lost_samples,
            "error": self.error, "outcome_recorded": self.outcome_recorded,
        }  # fmt: skip


def _sqlite_file(db: str) -> str | None:
    """The file of an SQLite ``db`` (a bare path or ``sqlite:///PATH``), else None."""
    if "://" not in db:
        return db
    if db.startswith("sqlite:///"):
        return db[len("sqlite:///") :] or None
    return None


def _remove_sqlite(path: str) -> None:
    for suffix in ("", "-wal", "-shm", "-journal"):
        with contextlib.suppress(OSError):
            os.unlink(path + suffix)


class SessionWriter:
    """A recorder's writer process, started ahead of time.

    Starting the writer (a spawned interpreter importing the store) takes seconds on a busy
    machine, which a session's start would wait for; a clinic's standby session process
    (:mod:`imrac.web`) prepares one while it waits.  Give it to one
    :class:`SessionRecorder`; :meth:`dismiss` one that was never used.
    """

    def __init__(self) -> None:
        ctx = multiprocessing.get_context("spawn")  # never fork a process that has threads
        here, there = ctx.Pipe(duplex=False)
        back_here, back_there = ctx.Pipe(duplex=False)
        self.ready = ctx.Event()
        # [failed, stored samples, outcome recorded]: read by the loop without a system call.
        self.shared = ctx.Array("q", 3, lock=False)
        self.conn, self.back = there, back_here
        self.proc = ctx.Process(
            target=_writer_main,
            args=(here, self.ready, None, -1, 0.0, self.shared, back_there),
            name="imrac-recorder",
        )
        self.proc.start()
        here.close()
        back_there.close()
        self.used = False

    def _open(self, db: str, session_id: int, commit_every_s: float) -> None:
        self.used = True
        self.conn.send_bytes(json.dumps({"db": db, "session_id": session_id,
                                         "commit_every_s": commit_every_s}).encode())  # fmt: skip

    def dismiss(self) -> None:
        """End a writer no recorder took (it exits when its pipe closes)."""
        if self.used:
            return
        self.used = True
        self.conn.close()
        self.back.close()
        # It may still be starting (it reads its pipe only then): it holds nothing yet.
        self.proc.join(0.2)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join(5.0)


class SessionRecorder:
    """Record one run into the session store.

    The loop's :meth:`append` packs the sample and writes it to a pipe; a writer process
    commits every ``commit_every_s``.  A separate process, not a thread: a writer thread
    holding the GIL would delay control periods by milliseconds.  If the control process is
    killed, the writer still commits what it had received.

    A session that never moved a motor (the device did not open, its clock was refused) is
    taken back with :meth:`discard`: nothing is left of it, not even a database file this
    recorder created.

    Parameters
    ----------
    db : str
        Path of an SQLite file, or a database URL.
    meta : dict
        Session columns: ``device``, ``controller``, ``rate_hz`` (required), ``family``,
        ``planned_duration_s``, ``trajectory``, ``patient_id``, ``settings`` (dict).
    commit_every_s : float
        Longest time between commits (what a killed process can lose).
    writer : SessionWriter, optional
        A writer process started ahead of time (else one is started here).

    Raises
    ------
    StoreError
        The database cannot be opened or written (nothing is left behind: a database file
        this call created is removed).

    Examples
    --------
    >>> import tempfile, os
    >>> path = os.path.join(tempfile.mkdtemp(), "s.db")
    >>> rec = SessionRecorder(path, {"device": "virtual", "controller": "pd", "rate_hz": 1e3})
    >>> rec.event(0.0, "note", "hello")
    >>> rec.close("completed", {"samples": 0}).stored_samples
    0
    >>> rec.session_id
    1
    """

    def __init__(
        self, db: str, meta: dict[str, Any], commit_every_s: float = 0.025,
        writer: SessionWriter | None = None,
    ) -> None:  # fmt: skip
        self.db = db
        self._closed = True
        file = _sqlite_file(db)
        self._created_file = file if file is not None and not os.path.exists(file) else None
        row = {k: v for k, v in meta.items() if k != "settings"}
        row["settings"] = json.dumps(json_value(meta.get("settings", {})))
        row["started_at"] = time.time()
        try:
            engine = engine_for(db)
            try:
                with engine.begin() as conn:
                    result = conn.execute(insert(sessions).values(**row))
                    pk = result.inserted_primary_key
                    assert pk is not None
                    self.session_id = int(pk[0])
            except Exception as exc:  # a full disk, a value the column cannot hold
                raise StoreError(f"cannot record in {db!r}: {_first_line(exc)}") from None
            finally:
                engine.dispose()
        except StoreError:
            if self._created_file is not None:
                _remove_sqlite(self._created_file)
            raise
        if writer is not None and not writer.used and writer.proc.is_alive():
            try:
                writer._open(db, self.session_id, float(commit_every_s))
            except OSError:  # it died just now: start one as if none was given
                writer = None
        else:
            writer = None
        if writer is None:
            writer = SessionWriter()
            writer._open(db, self.session_id, float(commit_every_s))
        self._conn, self._back, self._shared, self._proc = (
            writer.conn, writer.back, writer.shared, writer.proc)  # fmt: skip
        ready = writer.ready
        self._sent = 0
        self._error: str | None = None
        # Until the writer reads, the pipe holds ~0.2 s of samples; then the loop would block.
        if not ready.wait(timeout=60) or not self._proc.is_alive():
            self._proc.kill()
            raise StoreError(f"the session writer for {db!r} did not start")
        self._closed = False

    @property
    def failure(self) -> str | None:
        """Why recording failed (the loop faults on it), or None while all is stored."""
        if self._error is None and self._shared[0] == _FAILED:
            self._error = "recording failed"
            with contextlib.suppress(OSError, EOFError):
                if self._back.poll(1.0):
                    self._error = self._back.recv_bytes().decode(errors="replace")
        return self._error

    def _send(self, data: bytes) -> None:
        try:
            self._conn.send_bytes(data)
        except OSError as exc:  # the writer is gone (killed, crashed): that too is a failure
            if self._error is None:
                self._error = f"recording failed: the session writer is gone ({exc})"
            self._shared[0] = _FAILED

    def _control(self, msg: dict[str, Any]) -> None:
        self._send(json.dumps(json_value(msg)).encode())

    def mark_start(self) -> None:
        """Set the session's start time to now (call at the first control period)."""
        self._control({"kind": "update", "column": "started_at", "value": time.time()})

    def set_gain_names(self, names: list[str]) -> None:
        """Name the entries of every sample's ``gains`` list."""
        self._control({"kind": "update", "column": "gain_names", "value": json.dumps(names)})

    def append(self, sample: Sample) -> None:
        """Send one period to the writer (a few microseconds)."""
        self._sent += 1
        if self._shared[0] != _FAILED:
            self._send(_pack(sample))

    def event(self, t_s: float, kind: str, cause: str) -> None:
        """Record a fault, warning or note."""
        t = float(t_s) if np.isfinite(t_s) else None
        self._control({"kind": "event", "t_s": t, "what": kind, "cause": cause})

    def _stop_writer(self) -> None:
        self._control({"kind": "stop"})
        self._conn.close()
        self._proc.join(timeout=60)
        if self._proc.is_alive():  # pragma: no cover - a writer stuck on a dead database
            self._proc.kill()
            self._proc.join()
        if self._proc.exitcode != 0 and self._error is None:
            self._error = f"recording failed: the session writer exited with {self._proc.exitcode}"

    def close(self, final_state: str, report: dict[str, Any] | None = None) -> RecordSummary:
        """Flush everything, store the outcome and the report; say what was stored.

        Never raises for a failed write: the returned :class:`RecordSummary` tells (its
        ``error``, ``lost_samples``, ``outcome_recorded``)."""
        if not self._closed:
            self._closed = True
            self._control({"kind": "update", "column": "ended_at", "value": time.time()})
            self._control({"kind": "update", "column": "final_state", "value": final_state})
            self._control(
                {
                    "kind": "update",
                    "column": "report",
                    "value": json.dumps(json_value(report or {})),
                }
            )
            self._stop_writer()
        return self.summary()

    def summary(self) -> RecordSummary:
        """What is stored so far (final after :meth:`close`)."""
        error = self.failure
        return RecordSummary(
            session_id=self.session_id, sent_samples=self._sent,
            stored_samples=int(self._shared[1]), error=error,
            outcome_recorded=bool(self._shared[2]),
        )  # fmt: skip

    def discard(self) -> None:
        """Take the session back before any motion: its rows go, and a database file this
        recorder created is removed (a refused run leaves nothing behind)."""
        if not self._closed:
            self._closed = True
            self._stop_writer()
        if self._created_file is not None:
            _remove_sqlite(self._created_file)
            return
        with contextlib.suppress(Exception):
            engine = engine_for(self.db, create=False)
            try:
                with engine.begin() as c:
                    c.execute(events.delete().where(events.c.session_id == self.session_id))
                    c.execute(samples.delete().where(samples.c.session_id == self.session_id))
                    c.execute(sessions.delete().where(sessions.c.id == self.session_id))
            finally:
                engine.dispose()


def append_event(db: str, session_id: int, t_s: float | None, kind: str, cause: str) -> None:
    """Add one event to a session already recorded (an audit note after the run: who asked
    for its emergency stop).

    Raises
    ------
    StoreError
        The database cannot be written.
    """
    engine = engine_for(db, create=False)
    try:
        with engine.begin() as c:
            c.execute(insert(events).values(session_id=session_id, t_s=t_s, kind=kind,
                                            cause=cause))  # fmt: skip
    except Exception as exc:
        raise StoreError(f"cannot record in {db!r}: {_first_line(exc)}") from None
    finally:
        engine.dispose()
