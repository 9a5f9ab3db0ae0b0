"""The runtime CLI (run, virtual-device, relay, sessions, export): every bad input ends with
one line and exit status 2, before anything is opened or written; one real run end to end."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from imrac.cli import main
from imrac.runtime.loop import Sample
from imrac.store import SessionRecorder

from .cli_helpers import usage_error

RUN = ["run", "--device", "virtual", "--controller", "pd", "--duration", "0.1"]


def _files(root: Path) -> set[Path]:
    return set(root.rglob("*"))


@pytest.fixture
def workdir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _csv(path: Path, rows: list[str]) -> Path:
    path.write_text("t_s,hip_deg,knee_deg\n" + "\n".join(rows) + "\n", encoding="utf-8")
    return path


# ---------------------------------------------------------------------------- imrac run


RUN_CASES = {
    "bogus-device": (["run", "--device", "bogus", "--controller", "pd"], ["bogus"]),
    "rate-zero": ([*RUN, "--rate", "0"], ["--rate"]),
    "rate-negative": ([*RUN, "--rate", "-5"], ["--rate"]),
    "rate-nan": ([*RUN, "--rate", "nan"], ["--rate", "finite"]),
    "duration-zero": (
        ["run", "--device", "virtual", "--controller", "pd", "--duration", "0"],
        ["--duration"],
    ),
    "controller-foo": (
        ["run", "--device", "virtual", "--controller", "foo"],
        ["--controller", "foo"],
    ),
    "gains-count": (
        [*RUN[:4], "imrac-paper", "--duration", "0.1", "--gains", "hip:K=1"],
        ["--gains", "missing Lambda"],
    ),
    "gains-knee-missing": (
        [*RUN[:4], "imrac-paper", "--duration", "0.1", "--gains", "hip:K=1,Lambda=2"],
        ["--gains", "knee"],
    ),
    "gains-not-numbers": (
        [
            *RUN[:4],
            "imrac-paper",
            "--duration",
            "0.1",
            "--gains",
            "hip:K=a,Lambda=1;knee:K=1,Lambda=2",
        ],
        ["--gains", "not a number"],
    ),
    "gains-by-position": (  # the form before the one format of gains: named now
        [*RUN[:4], "imrac-paper", "--duration", "0.1", "--gains", "hip=5.34,19.9;knee=1,2"],
        ["--gains", "name each one", "hip:K=..,Lambda=.."],
    ),
    "gains-pid-names-on-the-2023-law": (
        [*RUN[:4], "imrac-paper", "--duration", "0.1", "--gains", "Kp=1,Ki=1,Kd=1"],
        ["--gains", "unknown gain name", "K, Lambda"],
    ),
    "trajectory-missing": (
        [*RUN, "--trajectory", "/nonexistent.csv"],
        ["--trajectory", "/nonexistent.csv"],
    ),
    "amplitude": ([*RUN, "--amplitude", "2"], ["--amplitude"]),
    "counts-per-rev": ([*RUN, "--counts-per-rev", "0"], ["--counts-per-rev"]),
    "family": ([*RUN, "--family", "nosuch"], ["--family", "nosuch"]),
}


@pytest.mark.parametrize("case", sorted(RUN_CASES))
def test_run_rejects_bad_input_before_recording(
    capsys: pytest.CaptureFixture[str], workdir: Path, case: str
) -> None:
    argv, words = RUN_CASES[case]
    before = _files(workdir)
    usage_error(capsys, [*argv, "--record", str(workdir / "s.db")], *words)
    assert _files(workdir) == before  # no session store created


@pytest.mark.parametrize(
    ("rows", "words"),
    [
        (["0,0,0", "0.5,nan,1", "1,2,2"], ["NaN"]),
        (["0,0,0", "0.5,1,1", "0.4,2,2", "1,2,2"], ["increase"]),
    ],
    ids=["nan", "non-monotonic"],
)
def test_run_rejects_a_bad_trajectory_csv(
    capsys: pytest.CaptureFixture[str], workdir: Path, rows: list[str], words: list[str]
) -> None:
    traj = _csv(workdir / "traj.csv", rows)
    before = _files(workdir)
    usage_error(
        capsys, [*RUN, "--trajectory", str(traj), "--record", str(workdir / "s.db")], *words
    )
    assert _files(workdir) == before


def test_run_rejects_a_record_path_in_a_missing_directory(
    capsys: pytest.CaptureFixture[str], workdir: Path
) -> None:
    target = workdir / "no" / "such" / "s.db"
    usage_error(capsys, [*RUN, "--record", str(target)], "--record", "does not exist")
    assert not (workdir / "no").exists()


def test_run_on_a_missing_serial_port_is_one_line(
    capsys: pytest.CaptureFixture[str], workdir: Path
) -> None:
    before = _files(workdir)
    argv = [*RUN, "--family", "amiri2023"]
    argv[2] = "serial:/nonexistent/port"
    usage_error(capsys, argv, "/nonexistent/port")
    assert _files(workdir) == before


# ------------------------------------------------------------ virtual-device and relay


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["virtual-device"], ["--pty"]),
        (["virtual-device", "--pty", "--corrupt", "1.5"], ["--corrupt"]),
        (["virtual-device", "--pty", "--drop", "-0.1"], ["--drop"]),
        (["relay", "--serial", "/nonexistent", "--listen", "127.0.0.1:0"], ["/nonexistent"]),
        (["relay", "--serial", "/nonexistent", "--listen", "nonsense"], ["--listen"]),
    ],
    ids=["no-pty", "corrupt", "drop", "relay-serial", "relay-listen"],
)
def test_device_side_commands_reject_bad_input(
    capsys: pytest.CaptureFixture[str], workdir: Path, argv: list[str], words: list[str]
) -> None:
    before = _files(workdir)
    usage_error(capsys, argv, *words)
    assert _files(workdir) == before


# -------------------------------------------------------------------- sessions, export


@pytest.fixture(scope="module")
def small_db(tmp_path_factory: pytest.TempPathFactory) -> Path:
    db = tmp_path_factory.mktemp("db") / "s.db"
    rec = SessionRecorder(str(db), {"device": "virtual", "controller": "pd", "rate_hz": 1e3})
    z = np.zeros(4)
    for k in range(5):
        rec.append(Sample(k, k * 1e-3, z, z, z, z, (0,) * 4, (0,) * 4, np.zeros(0), 0, 0))
    rec.close("completed", {"samples": 5})
    return db


def test_sessions_on_a_missing_db(capsys: pytest.CaptureFixture[str], workdir: Path) -> None:
    usage_error(capsys, ["sessions", "--db", "/nonexistent.db"], "/nonexistent.db")
    assert not Path("/nonexistent.db").exists()
    usage_error(capsys, ["sessions", "--db", "missing.db"], "missing.db")
    assert _files(workdir) == set()


def test_export_rejects_a_bad_extension(
    capsys: pytest.CaptureFixture[str], workdir: Path, small_db: Path
) -> None:
    argv = ["export", "--db", str(small_db), "--session", "1", "--out", "x.txt"]
    usage_error(capsys, argv, "x.txt")
    assert _files(workdir) == set()


def test_export_rejects_an_unknown_session(
    capsys: pytest.CaptureFixture[str], workdir: Path, small_db: Path
) -> None:
    argv = ["export", "--db", str(small_db), "--session", "99", "--out", "x.csv"]
    usage_error(capsys, argv, "99")
    assert _files(workdir) == set()
    # The database is untouched: still the one session of five samples.
    assert main(["sessions", "--db", str(small_db), "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert [(s["id"], s["samples"]) for s in listed] == [(1, 5)]


# ---------------------------------------------------------------------- a real run


def test_run_records_and_exports(capsys: pytest.CaptureFixture[str], workdir: Path) -> None:
    db = workdir / "run.db"
    argv = ["run", "--device", "virtual", "--controller", "imrac-zn", "--duration", "0.3",
            "--json", "--record", str(db)]  # fmt: skip
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == 0, err
    report = json.loads(out)
    assert isinstance(report, dict)
    assert report["samples"] == 300
    assert report["final_state"] == "completed"
    assert isinstance(report["missed_deadlines"], int) and report["missed_deadlines"] >= 0
    pe = report["period_error_us"]
    assert set(pe) >= {"p50", "p99", "max"}
    assert 0 <= pe["p50"] <= pe["p99"] <= pe["max"]
    assert report["faults"] == []
    assert 0 <= report["max_abs_voltage_v"] <= 12.0
    for joint in ("hip", "knee"):
        t = report["tracking"][joint]
        for key in ("me", "ae", "rms"):
            assert math.isfinite(t[key]) and t[key] >= 0, (joint, key, t)
        assert t["me"] >= t["ae"]  # maximum error bounds the average absolute error

    assert main(["sessions", "--db", str(db), "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert len(listed) == 1
    session = listed[0]
    assert session["samples"] == 300
    assert session["final_state"] == "completed"
    assert session["controller"] == "imrac-zn" and session["device"] == "virtual"
    assert session["id"] == report["session_id"]

    out_csv = workdir / "run.csv"
    code = main(["export", "--db", str(db), "--session", str(session["id"]), "--out", str(out_csv)])
    assert code == 0, capsys.readouterr().err
    capsys.readouterr()
    with open(out_csv, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    header, data = rows[0], rows[1:]
    assert len(data) == 300
    assert header[:2] == ["k", "t_s"]
    assert [int(r[0]) for r in data] == list(range(300))
    # Recorded times follow the 1 kHz schedule.
    t = np.array([float(r[1]) for r in data])
    assert np.all(np.diff(t) > 0) and abs(t[-1] - 0.299) < 0.05
