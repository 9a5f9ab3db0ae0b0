"""No run loses data silently: a disk that fills, a file-size limit, a refused device, a port
another run holds, readers that never create (issue 15).

The runs are real ``imrac run`` processes on the in-process virtual device (simulated time:
no wall-clock deadline is judged here).  The disk is a real full file system (a small tmpfs,
mounted when the tests run as root, as in CI) or a real ``RLIMIT_FSIZE`` (anyone): SQLite's
own errors, no mock of the recorder.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import resource
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

IMRAC = [sys.executable, "-m", "imrac"]
ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}


def _limit_file_size(limit: int) -> None:
    # In the child, before exec: files beyond ``limit`` bytes fail with EFBIG (SIGXFSZ
    # ignored, as a daemon would), the way a quota does.
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))


def _rows(db: Path) -> tuple[int, int | None, list[tuple]]:
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        n, kmax = con.execute("SELECT count(*), max(k) FROM samples").fetchone()
        states = con.execute("SELECT id, final_state FROM sessions").fetchall()
        assert con.execute("PRAGMA integrity_check").fetchone() == ("ok",)
    finally:
        con.close()
    return n, kmax, states


def _assert_fault_report(r: subprocess.CompletedProcess[str], db: Path) -> dict:
    assert r.returncode == 3, (r.returncode, r.stderr)
    out = json.loads(r.stdout)
    rec = out["recording"]
    assert out["final_state"] == "fault"
    assert rec["error"] and rec["error"].startswith("recording failed")
    assert any(f["cause"].startswith("recording failed") for f in out["faults"])
    # Motors to zero at the fault: the last recorded samples and the run's end are at 0 V
    # (the run stopped at the fault, long before its planned end).
    assert out["samples"] < 8000
    assert rec["sent_samples"] == out["samples"]
    assert rec["lost_samples"] == rec["sent_samples"] - rec["stored_samples"] > 0
    # Nothing reported as stored is missing: the database holds exactly that, k = 0..n-1.
    n, kmax, _ = _rows(db)
    assert n == rec["stored_samples"] and kmax == n - 1
    assert "recording failed" in r.stderr and f"stored {n} of {out['samples']}" in r.stderr
    assert "Traceback" not in r.stderr
    return out


def test_a_file_size_limit_reached_mid_run_is_a_fault_with_what_was_lost(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    r = subprocess.run(
        [*IMRAC, "run", "--device", "virtual", "--controller", "imrac-zn", "--duration", "8",
         "--json", "--record", str(db)],
        capture_output=True, text=True, env=ENV, cwd=tmp_path, timeout=300,
        preexec_fn=lambda: _limit_file_size(1_500_000),
    )  # fmt: skip
    _assert_fault_report(r, db)


@contextlib.contextmanager
def _tmpfs(path: Path, size: str) -> Iterator[Path]:
    path.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a small tmpfs needs root (CI runs as root)")
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                       capture_output=True, text=True)  # fmt: skip
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False)


def _fill(folder: Path) -> None:
    with open(folder / "filler", "wb") as fh:
        with contextlib.suppress(OSError):
            while True:
                fh.write(b"\0" * 65536)
                fh.flush()


def test_a_disk_that_fills_during_a_recorded_run_is_a_fault_with_a_report(tmp_path: Path) -> None:
    with _tmpfs(tmp_path / "disk", "8m") as disk:
        db = disk / "s.db"
        p = subprocess.Popen(
            [*IMRAC, "run", "--device", "virtual", "--controller", "imrac-zn", "--duration",
             "8", "--json", "--record", str(db)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV, cwd=tmp_path,
        )  # fmt: skip
        assert p.stderr is not None
        banner = p.stderr.readline()  # printed when the loop starts
        assert "imrac run:" in banner, banner

        # Something is stored first, then the disk fills (another program, a log, a camera).
        def stored() -> int:  # WAL mode: the samples reach s.db-wal first
            return sum(f.stat().st_size for f in disk.glob("s.db*"))

        while stored() < 200_000:
            assert p.poll() is None, p.stderr.read()
            time.sleep(0.01)
        _fill(disk)
        out, err = p.communicate(timeout=300)
        r = subprocess.CompletedProcess(p.args, p.returncode, out, banner + err)
        report = _assert_fault_report(r, db)
        assert "database or disk is full" in report["recording"]["error"]
        (disk / "filler").unlink()
        # The cut-off session reads as such.
        s = subprocess.run([*IMRAC, "sessions", "--db", str(db)], capture_output=True,
                           text=True, env=ENV)  # fmt: skip
        assert s.returncode == 0 and ("unfinished" in s.stdout or "fault" in s.stdout)
        assert "None" not in s.stdout


def test_a_disk_without_room_for_the_session_is_refused_before_it_starts(tmp_path: Path) -> None:
    with _tmpfs(tmp_path / "disk", "2m") as disk:
        r = subprocess.run(
            [*IMRAC, "run", "--device", "virtual", "--controller", "pd", "--duration", "600",
             "--record", str(disk / "s.db")],
            capture_output=True, text=True, env=ENV, timeout=120,
        )  # fmt: skip
        assert r.returncode == 2 and "MB free" in r.stderr, r.stderr
        assert r.stderr.count("\n") == 1 and list(disk.iterdir()) == []


def test_a_database_that_cannot_be_written_at_start_leaves_no_file(tmp_path: Path) -> None:
    # Room by the file system's count, but no byte can be written (a quota): the session
    # cannot begin, and no empty database is left behind.
    r = subprocess.run(
        [*IMRAC, "run", "--device", "virtual", "--controller", "pd", "--duration", "1",
         "--record", str(tmp_path / "s.db")],
        capture_output=True, text=True, env=ENV, cwd=tmp_path, timeout=120,
        preexec_fn=lambda: _limit_file_size(0),
    )  # fmt: skip
    assert r.returncode == 2, r.stderr
    # (A design that cannot be cached says so first: a progress note, not an error.)
    errors = [ln for ln in r.stderr.splitlines() if not ln.startswith("imrac design:")]
    assert len(errors) == 1 and errors[0].startswith("imrac: error: "), r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_a_device_that_does_not_open_takes_the_session_back(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    with socket_port() as port:  # nothing listens there
        r = subprocess.run(
            [*IMRAC, "run", "--device", f"tcp://127.0.0.1:{port}", "--controller", "pd",
             "--duration", "1", "--record", str(db)],
            capture_output=True, text=True, env=ENV, timeout=120,
        )  # fmt: skip
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert not db.exists() and list(tmp_path.iterdir()) == []
    # An existing store keeps exactly its sessions.
    ok = subprocess.run(
        [*IMRAC, "run", "--device", "virtual", "--controller", "pd", "--duration", "0.05",
         "--record", str(db)], capture_output=True, text=True, env=ENV, timeout=120,
    )  # fmt: skip
    assert ok.returncode == 0, ok.stderr
    with socket_port() as port:
        r = subprocess.run(
            [*IMRAC, "run", "--device", f"tcp://127.0.0.1:{port}", "--controller", "pd",
             "--duration", "1", "--record", str(db)],
            capture_output=True, text=True, env=ENV, timeout=120,
        )  # fmt: skip
    assert r.returncode == 2
    assert [s for s, _ in _rows(db)[2]] == [1]


@contextlib.contextmanager
def socket_port() -> Iterator[int]:
    """A local TCP port nobody listens on (bound, then closed)."""
    import socket

    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    yield port


def test_readers_never_create_or_change_a_file(tmp_path: Path) -> None:
    empty = tmp_path / "empty.db"
    empty.touch()
    text = tmp_path / "notes.db"
    text.write_text("not a database\n")
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    for argv in (
        ["sessions", "--db", str(empty)],
        ["sessions", "--db", str(text)],
        ["sessions", "--db", str(tmp_path / "missing.db")],
        ["export", "--db", str(empty), "--session", "1", "--out", str(tmp_path / "x.csv")],
    ):
        r = subprocess.run([*IMRAC, *argv], capture_output=True, text=True, env=ENV)
        assert r.returncode == 2, (argv, r.stderr)
        assert r.stderr.startswith("imrac: error: ") and r.stderr.count("\n") == 1, r.stderr
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


def test_a_second_run_on_the_same_port_is_refused_before_it_disturbs_the_first(
    tmp_path: Path,
) -> None:
    dev = subprocess.Popen([*IMRAC, "virtual-device", "--pty"], stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True, env=ENV)  # fmt: skip
    assert dev.stdout is not None
    port = dev.stdout.readline().strip()
    assert port.startswith("/dev/"), port
    first = None
    try:
        first = subprocess.Popen(
            [*IMRAC, "run", "--device", f"serial:{port}", "--controller", "pd", "--duration",
             "4", "--json"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV,
        )  # fmt: skip
        assert first.stderr is not None
        banner: list[str] = []
        reader = threading.Thread(target=lambda: banner.append(first.stderr.readline()))
        reader.start()
        reader.join(timeout=120)
        assert banner and "imrac run:" in banner[0], banner  # the first one is moving
        second = subprocess.run(
            [*IMRAC, "run", "--device", f"serial:{port}", "--controller", "pd", "--duration",
             "1", "--record", str(tmp_path / "s.db")],
            capture_output=True, text=True, env=ENV, timeout=120,
        )  # fmt: skip
        assert second.returncode == 2, second.stderr
        assert f"in use by process {first.pid}" in second.stderr, second.stderr
        assert not (tmp_path / "s.db").exists()
        out, err = first.communicate(timeout=300)
        report = json.loads(out)
        assert first.returncode == 0 and report["final_state"] == "completed", err
        assert report["samples"] == 4000 and report["faults"] == []
    finally:
        if first is not None and first.poll() is None:
            first.kill()
        dev.send_signal(signal.SIGTERM)
        dev.wait(timeout=30)
        for f in (dev.stdout, dev.stderr):
            if f is not None:
                f.close()


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EFBIG, errno.EDQUOT, errno.EROFS])
def test_a_cache_that_cannot_be_written_is_one_line_not_a_traceback(
    code: int, capsys: pytest.CaptureFixture[str]
) -> None:
    # Seen in a run whose numba cache index was stale under a file-size limit: numba's own
    # save raised EFBIG out of the design step.  Whatever cache meets a full disk on the way
    # (numba's, the design cache), the command says which file, in one line.
    import argparse

    from imrac.cli import EXIT_USAGE, run

    def command(_args: argparse.Namespace) -> int:
        raise OSError(code, os.strerror(code), "/cache/index.nbi")

    assert run(argparse.Namespace(func=command)) == EXIT_USAGE
    err = capsys.readouterr().err
    assert err == f"imrac: error: cannot write /cache/index.nbi: {os.strerror(code)}\n"

    # Any other OSError is not hidden behind that line.
    def other(_args: argparse.Namespace) -> int:
        raise OSError(errno.EIO, "I/O error")

    with pytest.raises(OSError, match="I/O error"):
        run(argparse.Namespace(func=other))
