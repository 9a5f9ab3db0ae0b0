"""The session store: what is recorded comes back (database, CSV, Parquet), and a killed
control process loses at most the last 100 ms."""

from __future__ import annotations

import csv
import math
import mmap
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest

from imrac.runtime.loop import Sample
from imrac.store import (
    SAMPLE_COLUMNS,
    SessionRecorder,
    StoreError,
    export_session,
    list_sessions,
    load_session,
)

JOINTS = ("left_hip", "left_knee", "right_hip", "right_knee")
GAIN_NAMES = ["K[0]", "K[1]", "Lambda[0]"]
EXPECTED_COLUMNS = [
    "k",
    "t_s",
    *(f"{sig}_{j}{unit}" for sig, unit in (("desired", "_rad"), ("measured", "_rad"),
                                          ("command", "_v"), ("voltage", "_v"),
                                          ("duty", ""), ("direction", "")) for j in JOINTS),
    "gain_K[0]",
    "gain_K[1]",
    "gain_Lambda[0]",
    "faults",
    "mcu_faults",
]  # fmt: skip
META = {
    "device": "virtual",
    "controller": "imrac",
    "family": "amiri2023",
    "rate_hz": 1000.0,
    "planned_duration_s": 0.05,
    "trajectory": "synthetic",
    "patient_id": 17,
    "settings": {"stride_s": 2.5, "note": "test"},
}
N = 40
NAN_K = 7  # this sample's left-knee measurement and second gain are NaN


def _sample(k: int, offset: float = 0.0) -> Sample:
    """Known, exactly representable values (multiples of 1/8 and 1/1024)."""
    base = offset + k / 8
    measured = np.array([base + 0.5, base + 0.625, base - 0.5, -base])
    gains = np.array([k * 0.25, 2.0 + k / 16, -1.5])  # the store keeps 9 decimals of a gain
    if k == NAN_K:
        measured[1] = math.nan
        gains[1] = math.nan
    return Sample(
        k=k,
        t_s=k / 1000 + offset,
        desired_rad=np.array([base, base + 0.125, base - 0.25, -base - 1.0]),
        measured_rad=measured,
        command_v=np.array([k * 0.5, -k * 0.5, 13.0, -13.0]),
        voltage_v=np.array([min(k * 0.5, 12.0), -min(k * 0.5, 12.0), 12.0, -12.0]),
        duty=(k % 256, (3 * k) % 256, 255, 255),
        direction=(0, 1, 0, 1),
        gains=gains,
        faults=k % 3,
        mcu_faults=0x0004 if k == NAN_K else 0,
    )


def _expected_row(k: int, offset: float = 0.0) -> tuple[Any, ...]:
    """The row as the store must return it, written out from the sample by hand."""
    s = _sample(k, offset)

    def none_if_nan(xs: Any) -> list[Any]:
        return [None if math.isnan(x) else float(x) for x in xs]

    return (
        k, s.t_s, *none_if_nan(s.desired_rad), *none_if_nan(s.measured_rad),
        *none_if_nan(s.command_v), *none_if_nan(s.voltage_v), *s.duty, *s.direction,
        *none_if_nan(s.gains), s.faults, s.mcu_faults,
    )  # fmt: skip


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[str, int]:
    db = str(tmp_path_factory.mktemp("store") / "sessions.db")
    rec = SessionRecorder(db, META)
    rec.set_gain_names(GAIN_NAMES)
    rec.mark_start()
    for k in range(N):
        rec.append(_sample(k))
    rec.event(0.012, "warning", "soft range-of-motion limit, left knee")
    rec.event(math.nan, "note", "no time")
    rec.close("completed", {"samples": N, "max_abs_voltage_v": 12.0})
    return db, rec.session_id


def test_sample_columns_are_the_documented_ones() -> None:
    assert list(SAMPLE_COLUMNS) == EXPECTED_COLUMNS[2:-5]
    assert len(SAMPLE_COLUMNS) == 24


def test_load_session_returns_what_was_recorded(recorded: tuple[str, int]) -> None:
    db, sid = recorded
    data = load_session(db, sid)
    assert data["columns"] == EXPECTED_COLUMNS
    assert len(data["rows"]) == N
    for k, row in enumerate(data["rows"]):
        assert tuple(row) == _expected_row(k), k
    nan_row = dict(zip(data["columns"], data["rows"][NAN_K], strict=True))
    assert nan_row["measured_left_knee_rad"] is None and nan_row["gain_K[1]"] is None
    assert nan_row["measured_left_hip_rad"] == NAN_K / 8 + 0.5
    assert data["events"] == [
        {"t_s": 0.012, "kind": "warning", "cause": "soft range-of-motion limit, left knee"},
        {"t_s": None, "kind": "note", "cause": "no time"},
    ]
    info = data["session"]
    assert info["device"] == "virtual" and info["controller"] == "imrac"
    assert info["patient_id"] == 17 and info["rate_hz"] == 1000.0
    assert info["final_state"] == "completed"
    assert info["ended_at"] >= info["started_at"] > 0


def test_list_sessions_shows_counts_and_outcome(recorded: tuple[str, int]) -> None:
    db, sid = recorded
    (s,) = [r for r in list_sessions(db) if r["id"] == sid]
    assert s["samples"] == N
    assert s["final_state"] == "completed"
    assert s["report"] == {"samples": N, "max_abs_voltage_v": 12.0}
    assert s["settings"] == {"stride_s": 2.5, "note": "test"}
    assert s["gain_names"] == GAIN_NAMES
    assert s["trajectory"] == "synthetic" and s["family"] == "amiri2023"


def _same(cell: Any, expected: Any) -> bool:
    if expected is None:
        return cell is None or cell == ""
    return float(cell) == float(expected)


def test_export_csv_gives_the_same_numbers(recorded: tuple[str, int], tmp_path: Path) -> None:
    db, sid = recorded
    out = tmp_path / "run.csv"
    assert export_session(db, sid, out) == N
    with open(out, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == EXPECTED_COLUMNS
    assert len(rows) == N + 1
    for k, row in enumerate(rows[1:]):
        expected = _expected_row(k)
        assert len(row) == len(expected)
        assert all(_same(c, e) for c, e in zip(row, expected, strict=True)), (k, row)
    assert rows[1 + NAN_K][EXPECTED_COLUMNS.index("measured_left_knee_rad")] == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv"]


def test_export_parquet_gives_the_same_numbers(recorded: tuple[str, int], tmp_path: Path) -> None:
    db, sid = recorded
    out = tmp_path / "run.parquet"
    assert export_session(db, sid, out) == N
    table = pq.read_table(out)
    assert table.column_names == EXPECTED_COLUMNS
    cols = table.to_pydict()
    for k in range(N):
        expected = _expected_row(k)
        got = tuple(cols[name][k] for name in EXPECTED_COLUMNS)
        assert got == expected, k
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.parquet"]


@pytest.mark.parametrize("name", ["run.txt", "run", "run.csv.gz", "run.parq"])
def test_bad_export_extension_raises_and_writes_nothing(
    recorded: tuple[str, int], tmp_path: Path, name: str
) -> None:
    db, sid = recorded
    with pytest.raises(StoreError, match=r"\.csv or \.parquet"):
        export_session(db, sid, tmp_path / name)
    assert list(tmp_path.iterdir()) == []


def test_unknown_session_raises(recorded: tuple[str, int], tmp_path: Path) -> None:
    db, _ = recorded
    with pytest.raises(StoreError, match="no session 99"):
        load_session(db, 99)
    with pytest.raises(StoreError, match="no session 99"):
        export_session(db, 99, tmp_path / "x.csv")
    assert list(tmp_path.iterdir()) == []


def test_the_database_is_in_wal_mode(recorded: tuple[str, int]) -> None:
    db, _ = recorded
    con = sqlite3.connect(db)
    try:
        assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    finally:
        con.close()


def test_two_sessions_in_one_db_keep_separate_rows(tmp_path: Path) -> None:
    db = str(tmp_path / "two.db")
    a = SessionRecorder(db, {**META, "controller": "pd"})
    b = SessionRecorder(db, {**META, "controller": "pid", "patient_id": None})
    assert a.session_id != b.session_id
    a.set_gain_names(GAIN_NAMES)
    b.set_gain_names(GAIN_NAMES)
    for k in range(25):  # interleaved, both writers committing at once
        a.append(_sample(k))
        if k < 15:
            b.append(_sample(k, offset=100.0))
    b.close("fault", {"why": "test"})
    a.close("completed")
    rows_a = load_session(db, a.session_id)["rows"]
    rows_b = load_session(db, b.session_id)["rows"]
    assert [tuple(r) for r in rows_a] == [_expected_row(k) for k in range(25)]
    assert [tuple(r) for r in rows_b] == [_expected_row(k, 100.0) for k in range(15)]
    listed = {r["id"]: r for r in list_sessions(db)}
    assert listed[a.session_id]["samples"] == 25 and listed[b.session_id]["samples"] == 15
    assert listed[a.session_id]["final_state"] == "completed"
    assert listed[b.session_id]["final_state"] == "fault"
    assert listed[b.session_id]["controller"] == "pid"


# ------------------------------------------------------------------------ crash safety

CHILD = textwrap.dedent(
    """
    import mmap, os, sys, time
    import numpy as np
    from imrac.runtime.loop import Sample
    from imrac.store import SessionRecorder

    db, shared, n_max = sys.argv[1], sys.argv[2], int(sys.argv[3])
    fd = os.open(shared, os.O_RDWR)
    board = np.frombuffer(mmap.mmap(fd, 8 * (n_max + 4)), dtype=np.float64)
    t_start = time.time()
    rec = SessionRecorder(
        db, {"device": "virtual", "controller": "pd", "rate_hz": 1000.0,
             "settings": {"t_start": t_start}},
    )
    board[1] = rec._proc.pid
    z = np.zeros(4)
    t0 = time.monotonic()
    k = 0
    while k < n_max and time.monotonic() - t0 < 1.5:
        deadline = t0 + k * 1e-3
        while time.monotonic() < deadline:
            time.sleep(1e-4)
        t_s = time.time() - t_start
        rec.append(Sample(k, t_s, z, z, z, z, (0,) * 4, (0,) * 4, np.zeros(0), 0, 0))
        board[4 + k] = t_s  # what was appended, and when ...
        k += 1
        board[0] = k  # ... published after it
    time.sleep(120)  # never closes: it is killed
    """
)


def _children(pid: int) -> list[int]:
    out = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        if int(stat.rpartition(")")[2].split()[1]) == pid:
            out.append(int(entry))
    return out


def _running(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rpartition(")")[2].split()[0] not in ("Z", "X")


def test_a_killed_run_keeps_all_but_the_last_100_ms(tmp_path: Path) -> None:
    db = str(tmp_path / "crash.db")
    shared = tmp_path / "board"
    n_max = 3000
    shared.write_bytes(bytes(8 * (n_max + 4)))
    fd = os.open(shared, os.O_RDWR)
    board = np.frombuffer(mmap.mmap(fd, 8 * (n_max + 4)), dtype=np.float64)
    os.close(fd)
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    errors = tmp_path / "child-stderr.txt"
    with open(errors, "wb") as err:
        child = subprocess.Popen(
            [sys.executable, "-c", CHILD, db, str(shared), str(n_max)],
            stdout=subprocess.DEVNULL,
            stderr=err,
            env=env,
        )
    descendants: set[int] = set()
    try:
        deadline = time.monotonic() + 120
        while board[0] < 300:
            assert child.poll() is None, errors.read_text()
            assert time.monotonic() < deadline, "the child never got going"
            time.sleep(0.01)
        time.sleep(0.4)  # well inside its 1.5 s of appending
        descendants = set(_children(child.pid)) | {int(board[1])}
        t_kill = time.time()
        os.kill(child.pid, signal.SIGKILL)
        child.wait(10)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait(10)
    n_appended = int(board[0])
    appended = board[4 : 4 + n_appended].copy()
    assert n_appended < n_max
    # The writer sees end-of-file, commits what it received and exits: no orphan left.
    deadline = time.monotonic() + 15
    while any(_running(p) for p in descendants) and time.monotonic() < deadline:
        time.sleep(0.05)
    left = [p for p in descendants if _running(p)]
    for p in left:
        os.kill(p, signal.SIGKILL)
    assert not left, f"processes left running after the control process died: {left}"

    (session,) = list_sessions(db)
    t_start = session["settings"]["t_start"]
    kill_s = t_kill - t_start
    assert appended[-1] > kill_s - 0.25, "the child was not appending when it was killed"
    con = sqlite3.connect(db)
    try:
        rows = con.execute(
            "SELECT k, t_s FROM samples WHERE session_id = ? ORDER BY k", (session["id"],)
        ).fetchall()
    finally:
        con.close()
    ks = [k for k, _ in rows]
    assert ks == list(range(len(rows)))  # a prefix, no gaps
    # At most the one sample appended after its time was published, nothing invented.
    assert len(rows) <= n_appended + 1
    for k, t_s in rows[:n_appended]:
        assert t_s == appended[k]
    must_have = int(np.count_nonzero(appended <= kill_s - 0.1))
    assert must_have > 200
    assert len(rows) >= must_have, (
        f"{must_have - len(rows)} samples appended more than 100 ms before the kill are lost"
    )


def test_a_writer_started_ahead_records_the_same_session(tmp_path: Path) -> None:
    # The clinic's standby starts the writer before a session exists (its start-up is most
    # of a session's); the session it then records is the same as with a writer of its own.
    from imrac.store import SessionWriter

    writer = SessionWriter()
    db = str(tmp_path / "ahead.db")
    rec = SessionRecorder(db, META, writer=writer)
    assert writer.used and rec._proc is writer.proc  # that process, not a new one
    rec.set_gain_names(GAIN_NAMES)
    for k in range(N):
        rec.append(_sample(k))
    summary = rec.close("completed", {"samples": N})
    assert summary.stored_samples == N and summary.error is None
    data = load_session(db, rec.session_id)
    assert data["rows"] == [_expected_row(k) for k in range(N)]
    assert writer.proc.exitcode == 0
    # A writer is for one session: given again, the recorder starts its own.
    again = SessionRecorder(db, META, writer=writer)
    assert again._proc is not writer.proc
    again.close("completed", {})
    # One nobody takes goes when dismissed, and a dead one is replaced.
    unused = SessionWriter()
    unused.dismiss()
    assert not unused.proc.is_alive()
    dead = SessionWriter()
    dead.proc.kill()
    dead.proc.join()
    third = SessionRecorder(db, META, writer=dead)
    third.append(_sample(0))
    assert third.close("completed", {}).stored_samples == 1


def test_a_session_says_how_it_ended(tmp_path: Path) -> None:
    from imrac.store import session_outcome

    db = str(tmp_path / "ends.db")
    done = SessionRecorder(db, META)
    done.close("completed", {"faults": []})
    stopped = SessionRecorder(db, META)
    stopped.close("fault", {"faults": [{"t_s": 0.2, "cause": "emergency stop: stop request"}]})
    cut = SessionRecorder(db, META)
    cut._proc.kill()  # the process gone before its outcome was written
    cut._proc.join()
    rows = {r["id"]: r["outcome"] for r in list_sessions(db)}
    assert rows == {done.session_id: "completed", stopped.session_id: "estop",
                    cut.session_id: "unfinished"}  # fmt: skip
    assert session_outcome("fault", [{"cause": "overspeed left knee"}]) == "fault"
    assert session_outcome("no_device", None) == "fault"
    assert session_outcome("stopped", []) == "stopped"
