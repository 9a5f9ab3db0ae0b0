"""Crash-safe session recording: the loop hands samples over, a writer thread commits them.

The control loop must never wait on a disk, so :meth:`SessionRecorder.append` only writes the
packed sample to a pipe; a writer process commits whatever has arrived every ``commit_every_s``
(25 ms by default) in one transaction.  SQLite in WAL mode makes each commit durable against
the process being killed, so a killed run loses at most the samples of the last commit
interval (well inside the 100 ms the runtime promises).
"""

from __future__ import annotations

import json
import multiprocessing
import time
from multiprocessing.connection import Connection
from typing import Any

import numpy as np
from sqlalchemy import insert, update

from ..metrics._json import json_value
from ..runtime.loop import Sample
from ._schema import SAMPLE_COLUMNS, StoreError, engine_for, events, samples, sessions

__all__ = ["SessionRecorder"]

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


def _writer_main(
    conn: Connection, ready: Any, db: str, session_id: int, commit_every_s: float
) -> None:
    """The writer process: commit what arrived every ``commit_every_s``, until told to stop
    or the parent is gone (then commit what arrived and exit)."""
    engine = engine_for(db)
    ready.set()
    rows: list[dict[str, Any]] = []
    evs: list[dict[str, Any]] = []
    updates: dict[str, Any] = {}

    def commit() -> None:
        if not (rows or evs or updates):
            return
        with engine.begin() as c:
            if rows:
                c.execute(insert(samples), rows)
            if evs:
                c.execute(insert(events), evs)
            if updates:
                c.execute(update(sessions).where(sessions.c.id == session_id).values(**updates))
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
                else:
                    rows.append(_unpack(session_id, data))
                if time.monotonic() >= deadline:
                    break
        except (EOFError, OSError):
            running = False  # the parent is gone: keep what it sent
        commit()
        deadline = time.monotonic() + commit_every_s
    engine.dispose()


class SessionRecorder:
    """Record one run into the session store.

    The loop's :meth:`append` packs the sample and writes it to a pipe; a writer process
    commits every ``commit_every_s``.  A separate process, not a thread: a writer thread
    holding the GIL would delay control periods by milliseconds.  If the control process is
    killed, the writer still commits what it had received.

    Parameters
    ----------
    db : str
        Path of an SQLite file, or a database URL.
    meta : dict
        Session columns: ``device``, ``controller``, ``rate_hz`` (required), ``family``,
        ``planned_duration_s``, ``trajectory``, ``patient_id``, ``settings`` (dict).
    commit_every_s : float
        Longest time between commits (what a killed process can lose).

    Examples
    --------
    >>> import tempfile, os
    >>> path = os.path.join(tempfile.mkdtemp(), "s.db")
    >>> rec = SessionRecorder(path, {"device": "virtual", "controller": "pd", "rate_hz": 1e3})
    >>> rec.event(0.0, "note", "hello")
    >>> rec.close("completed", {"samples": 0})
    >>> rec.session_id
    1
    """

    def __init__(self, db: str, meta: dict[str, Any], commit_every_s: float = 0.025) -> None:
        self.db = db
        engine = engine_for(db)
        row = {k: v for k, v in meta.items() if k != "settings"}
        row["settings"] = json.dumps(json_value(meta.get("settings", {})))
        row["started_at"] = time.time()
        try:
            with engine.begin() as conn:
                result = conn.execute(insert(sessions).values(**row))
                pk = result.inserted_primary_key
                assert pk is not None
                self.session_id = int(pk[0])
        finally:
            engine.dispose()
        ctx = multiprocessing.get_context("spawn")  # never fork a process that has threads
        here, there = ctx.Pipe(duplex=False)
        ready = ctx.Event()
        self._conn = there
        self._proc = ctx.Process(
            target=_writer_main,
            args=(here, ready, db, self.session_id, float(commit_every_s)),
            name="imrac-recorder",
        )
        self._proc.start()
        here.close()
        # Until the writer reads, the pipe holds ~0.2 s of samples; then the loop would block.
        if not ready.wait(timeout=60) or not self._proc.is_alive():
            self._proc.kill()
            raise StoreError(f"the session writer for {db!r} did not start")
        self._closed = False

    def _control(self, msg: dict[str, Any]) -> None:
        self._conn.send_bytes(json.dumps(json_value(msg)).encode())

    def mark_start(self) -> None:
        """Set the session's start time to now (call at the first control period)."""
        self._control({"kind": "update", "column": "started_at", "value": time.time()})

    def set_gain_names(self, names: list[str]) -> None:
        """Name the entries of every sample's ``gains`` list."""
        self._control({"kind": "update", "column": "gain_names", "value": json.dumps(names)})

    def append(self, sample: Sample) -> None:
        """Send one period to the writer (a few microseconds)."""
        self._conn.send_bytes(_pack(sample))

    def event(self, t_s: float, kind: str, cause: str) -> None:
        """Record a fault, warning or note."""
        t = float(t_s) if np.isfinite(t_s) else None
        self._control({"kind": "event", "t_s": t, "what": kind, "cause": cause})

    def close(self, final_state: str, report: dict[str, Any] | None = None) -> None:
        """Flush everything, then store the outcome and the report."""
        if self._closed:
            return
        self._closed = True
        self._control({"kind": "update", "column": "ended_at", "value": time.time()})
        self._control({"kind": "update", "column": "final_state", "value": final_state})
        self._control(
            {"kind": "update", "column": "report", "value": json.dumps(json_value(report or {}))}
        )
        self._control({"kind": "stop"})
        self._conn.close()
        self._proc.join(timeout=60)
        if self._proc.exitcode != 0:
            raise StoreError(f"the session writer failed (exit code {self._proc.exitcode})")
