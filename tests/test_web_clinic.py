"""The clinic's server side of issue 16: devices only from the server's configuration, one live
view with one cursor (no sample twice, none skipped), history that says how a session ended and
gives no figures from too few samples, patient records with record numbers and dates of birth,
archiving that can be undone, exports that leave nothing behind, and an older store migrated."""

from __future__ import annotations

import json
import os
import sqlite3
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session

from imrac.store import engine_for
from imrac.web import _app as web_app
from imrac.web import create_app, hash_password
from imrac.web._models import User

from .test_web import db, new_patient
from .test_web_sessions import login, wait_end

__all__ = ["db"]


@pytest.fixture
def app(db: str) -> Iterator[Any]:
    application = create_app(db, devices={"virtual": "virtual", "leg-2019": "virtual:amiri2019"})
    with TestClient(application) as c:
        yield application, c


def _stream(c: TestClient, url: str = "/api/sessions/live/stream",
            headers: dict[str, str] | None = None, *, until: Any,
            timeout: float = 90.0) -> list[tuple[str, str, dict[str, Any]]]:  # fmt: skip
    """(event, id, data) of a live stream's events until ``until(event, data)`` is true or the
    stream ends."""
    out: list[tuple[str, str, dict[str, Any]]] = []
    t0 = time.monotonic()
    with c.stream("GET", url, headers=headers or {}) as r:
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/event-stream")
        ev_id, event = "", "message"
        for line in r.iter_lines():
            if line.startswith("id: "):
                ev_id = line[4:]
            elif line.startswith("event: "):
                event = line[7:]
            elif line.startswith("data: "):
                data = json.loads(line[6:])
                out.append((event, ev_id, data))
                if until(event, data):
                    return out
                event = "message"
            assert time.monotonic() - t0 < timeout, "the stream did not get there"
    return out


def _events(c: TestClient, headers: dict[str, str] | None = None, *, until: Any,
            timeout: float = 90.0) -> list[tuple[str, dict[str, Any]]]:  # fmt: skip
    """(id, data) of the live stream's messages until ``until(data)`` is true."""
    got = _stream(c, headers=headers, until=lambda e, d: e == "message" and until(d),
                  timeout=timeout)  # fmt: skip
    return [(i, d) for e, i, d in got if e == "message"]


# ------------------------------------------------------------------------------ devices


def test_devices_come_from_the_server_never_from_the_page(app: Any, db: str) -> None:
    _application, c = app
    h = login(c, "physio", "physio-secret")
    listed = c.get("/api/devices").json()
    assert listed == [{"name": "virtual", "kind": "virtual", "simulated": True},
                      {"name": "leg-2019", "kind": "virtual", "simulated": True}]  # fmt: skip
    # What the issue found: the page naming a file or a host for the server to open.
    for spec in ("serial:/etc/passwd", "tcp://127.0.0.1:22", "virtual:amiri2019", "nope"):
        r = c.post("/api/sessions", json={"patient_id": 1, "duration_s": 0.5, "device": spec},
                   headers=h)  # fmt: skip
        assert r.status_code == 422, (spec, r.text)
    assert "virtual, leg-2019" in r.json()["detail"]
    assert c.get("/api/sessions/live").status_code == 404  # nothing was started
    # A configured one by its name: the record keeps the specification it stands for.
    r = c.post("/api/sessions", json={"patient_id": 1, "duration_s": 0.3, "device": "leg-2019",
                                      "family": "amiri2019"}, headers=h)  # fmt: skip
    assert r.status_code == 201, r.text
    assert wait_end(c)["outcome"] == "completed"
    con = sqlite3.connect(db)
    try:
        (device,) = con.execute("SELECT device FROM sessions").fetchone()
    finally:
        con.close()
    assert device == "virtual:amiri2019"
    # Patients do not see the server's devices.
    pat = TestClient(_application)
    login(pat, "ada", "ada-secret-1")
    assert pat.get("/api/devices").status_code == 403


@pytest.mark.parametrize(
    "devices",
    [{}, {"bad name!": "virtual"}, {"x": "serial:"}, {"x": "virtual:amiri1999"}, {"": "virtual"}],
)
def test_a_bad_device_configuration_is_refused_when_the_app_is_made(
    db: str, devices: dict[str, str]
) -> None:
    with pytest.raises(ValueError, match="device"):
        create_app(db, devices=devices)


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--device", "left=serial:/etc/passwd"], "not a serial port"),
        (["--device", "left=serial:/dev/imrac-missing"], "No such file"),
        (["--device", "left"], "NAME=SPEC"),
        (["--device", "a=virtual", "--device", "a=virtual"], "twice"),
        (["--device", "a b=virtual"], "device name"),
        (["--device", "x=tcp://nohost"], "--device"),
    ],
)
def test_serve_refuses_a_bad_device_in_one_line(
    tmp_path: Path, flags: list[str], message: str
) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "imrac", "serve", "--db", str(tmp_path / "c.db"),
         "--port", "1", *flags],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], r.stderr
    assert not (tmp_path / "c.db").exists()


# ---------------------------------------------------------------------------- live view


def test_the_live_stream_has_one_cursor_no_duplicates_and_resumes(app: Any, db: str) -> None:
    application, c = app
    h = login(c, "physio", "physio-secret")
    idle = _events(c, until=lambda d: True)
    assert idle[-1][1]["state"] == "idle" and idle[-1][1]["samples"] == []
    r = c.post("/api/sessions", json={"patient_id": 1, "duration_s": 1.5, "stride_s": 1.0},
               headers=h)  # fmt: skip
    assert r.status_code == 201, r.text
    sid = r.json()["session_id"]
    # Read part of it, then leave as a dropped connection would, keeping the last id.
    first = _events(c, until=lambda d: bool(d["samples"]) and d["t_s"] > 0.4)
    last_id = first[-1][0]
    assert last_id.startswith(f"{sid}:")
    seqs = [x["seq"] for _, d in first for x in d["samples"]]
    rest = _events(c, {"Last-Event-ID": last_id}, until=lambda d: d["summary"] is not None)
    seqs += [x["seq"] for _, d in rest for x in d["samples"]]
    # Every feed entry exactly once, in order, across the reconnection.
    assert seqs == list(range(1, len(seqs) + 1)), seqs
    times = [x["t_s"] for _, d in first + rest for x in d["samples"]]
    assert times == sorted(times) and times[-1] >= 1.4
    end = rest[-1][1]
    assert end["state"] == "ended" and end["outcome"] == "completed"
    summary = end["summary"]
    assert summary["id"] == sid and summary["strides"] == 1 and summary["duration_s"] == 1.5
    assert set(summary["rms_deg"]) == {"left_hip", "left_knee", "right_hip", "right_knee"}
    assert all(0 < v < 20 for v in summary["rms_deg"].values()), summary
    # The poll gives the same view, with the same numbering.
    polled = c.get(f"/api/sessions/live?since={seqs[-3]}").json()
    assert [x["seq"] for x in polled["samples"]] == seqs[-2:]
    assert c.get("/api/sessions/live?since=-1").status_code == 422
    # Another patient's account sees no session, not someone else's.
    bob = TestClient(application)
    with Session(engine_for(db)) as s:
        s.add(User(username="bob", password_hash=hash_password("bob-secret-1"),
                   role="patient", patient_id=2))  # fmt: skip
        s.commit()
    login(bob, "bob", "bob-secret-1")
    seen = _events(bob, until=lambda d: True)
    assert seen[-1][1]["state"] == "idle" and seen[-1][1]["session_id"] is None


def test_a_stream_ends_with_renew_and_the_next_resumes_at_its_cursor(
    app: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A stream's last event is ``renew`` naming its cursor; the page opens the next stream with
    ``after=`` it (no reconnection delay) and every sample comes exactly once across them."""
    monkeypatch.setattr(web_app, "STREAM_S", 0.7)
    _application, c = app
    h = login(c, "physio", "physio-secret")
    r = c.post("/api/sessions", json={"patient_id": 1, "duration_s": 3.0, "stride_s": 1.0},
               headers=h)  # fmt: skip
    assert r.status_code == 201, r.text
    sid = r.json()["session_id"]
    url, seqs, renewals = "/api/sessions/live/stream", [], 0
    for _ in range(200):
        got = _stream(c, url, until=lambda e, d: e == "message" and d["summary"] is not None)
        msgs = [(i, d) for e, i, d in got if e == "message"]
        seqs += [x["seq"] for _, d in msgs for x in d["samples"] if d["session_id"] == sid]
        if msgs and msgs[-1][1]["summary"] is not None:
            break
        # The stream ran out: its last event says where the next one starts.
        event, _, data = got[-1]
        assert event == "renew", got[-1]
        last_id = next(i for e, i, _ in reversed(got) if e == "message")
        assert data == {"after": last_id}, (data, last_id)
        renewals += 1
        url = f"/api/sessions/live/stream?after={data['after']}"
    assert renewals >= 2, renewals  # the 3 s session spans several streams
    assert seqs == list(range(1, len(seqs) + 1)) and len(seqs) > 40, seqs
    # Another session's cursor: the live session from its start, not from that seq.
    again = _events(c, until=lambda d: True)
    assert again[-1][1]["session_id"] == sid
    fresh = _stream(c, f"/api/sessions/live/stream?after={sid + 1}:{len(seqs) - 5}",
                    until=lambda e, d: e == "message")  # fmt: skip
    assert fresh[-1][2]["samples"][0]["seq"] == 1
    for bad in ("abc", "1:-2", "1:", "1:2:3", "x:1", "1" * 25 + ":1"):
        r = c.get(f"/api/sessions/live/stream?after={bad}")
        assert r.status_code == 422 and "after" in r.text, (bad, r.text)


def test_an_estop_reports_when_it_was_asked_and_when_the_loop_acted(app: Any) -> None:
    _application, c = app
    h = login(c, "physio", "physio-secret")
    assert c.post("/api/sessions", json={"patient_id": 1, "duration_s": 10},
                  headers=h).status_code == 201  # fmt: skip
    _events(c, until=lambda d: d["t_s"] is not None and d["t_s"] > 0.3)
    e = c.post("/api/sessions/live/estop", headers=h).json()
    end = wait_end(c)
    info = end["estop"]
    assert info["requested_epoch"] == e["requested_epoch"] and info["state"] == "running"
    assert info["by"] == "physiotherapist 'physio'"
    # The loop's first zero command after the request, on the wall clock of this machine:
    # within a control period and the feed's own latency (not a deadline on the test).
    assert info["acted_epoch"] is not None
    assert 0.0 <= info["acted_epoch"] - info["requested_epoch"] < 1.0, info


# ------------------------------------------------------------------------------ history


def test_history_says_how_a_short_session_ended_and_gives_no_figures(app: Any) -> None:
    application, c = app
    h = login(c, "physio", "physio-secret")
    assert c.post("/api/sessions", json={"patient_id": 1, "duration_s": 10},
                  headers=h).status_code == 201  # fmt: skip
    _events(c, until=lambda d: d["t_s"] is not None and d["t_s"] > 0.05)
    c.post("/api/sessions/live/estop", headers=h)
    wait_end(c)
    row = c.get("/api/sessions?patient_id=1").json()[-1]
    assert row["outcome"] == "estop" and row["final_state"] == "fault"
    assert 0 < row["duration_s"] < 2.5 and row["strides"] == 0
    assert row["tracking"] is None and row["rms_deg"] is None, row  # never "RMS 0.00"
    assert "too short" in row["metrics_note"]
    assert row["faults"][0]["cause"].startswith("emergency stop")
    assert c.get(f"/api/sessions/{row['id']}/summary").json() == row
    # The patient reads it in plain words, without the fault's technical text.
    pat = TestClient(application)
    login(pat, "ada", "ada-secret-1")
    mine = pat.get("/api/sessions").json()[-1]
    assert mine["id"] == row["id"] and mine["status"] == "Stopped with the emergency stop"
    assert all(f["cause"] == mine["status"] for f in mine["faults"])
    assert pat.get(f"/api/sessions/{row['id']}/summary").json()["faults"] == mine["faults"]


def test_a_patient_account_without_a_record_sees_nobody(app: Any, db: str) -> None:
    application, c = app
    h = login(c, "physio", "physio-secret")
    c.post("/api/sessions", json={"patient_id": 1, "duration_s": 0.2}, headers=h)
    wait_end(c)
    with Session(engine_for(db)) as s:
        s.add(User(username="loose", password_hash=hash_password("loose-secret"),
                   role="patient", patient_id=None))  # fmt: skip
        s.commit()
    loose = TestClient(application)
    login(loose, "loose", "loose-secret")
    assert loose.get("/api/sessions").json() == []
    assert loose.get("/api/patients").json() == []


# ----------------------------------------------------------------------------- patients


def test_patient_records_carry_a_unique_record_number_and_a_date_of_birth(app: Any) -> None:
    application, c = app
    h = login(c, "physio", "physio-secret")
    no_number = {k: v for k, v in new_patient().items() if k != "record_number"}
    assert c.post("/api/patients", json=no_number, headers=h).status_code == 422
    r = c.post("/api/patients", json=new_patient(name="Eve", record_number="MRN-7"), headers=h)
    assert r.status_code == 201 and r.json()["date_of_birth"] == "1961-03-14"
    # Two patients may share a name, never a record number.
    assert c.post("/api/patients", json=new_patient(name="Eve"), headers=h).status_code == 201
    dup = c.post("/api/patients", json=new_patient(name="Zoe", record_number="MRN-7"), headers=h)
    assert dup.status_code == 409 and f"patient {r.json()['id']}" in dup.json()["detail"]
    # Editing one onto another's number is refused too; keeping its own is fine.
    assert c.put("/api/patients/1", json=new_patient(record_number="MRN-7"),
                 headers=h).status_code == 409  # fmt: skip
    assert c.put("/api/patients/1", json=new_patient(record_number="R-1", notes="knee pain"),
                 headers=h).status_code == 200  # fmt: skip
    for dob in ("2999-01-01", "1850-01-01", "1990-02-30", "yesterday"):
        assert c.post("/api/patients", json=new_patient(date_of_birth=dob),
                      headers=h).status_code == 422, dob  # fmt: skip
    for number in ("", " x", "a" * 41, "R 1", "<b>"):
        assert c.post("/api/patients", json=new_patient(record_number=number),
                      headers=h).status_code == 422, number  # fmt: skip
    # A patient sees their own record without the clinical notes.
    pat = TestClient(application)
    login(pat, "ada", "ada-secret-1")
    own = pat.get("/api/patients/1").json()
    assert own["record_number"] == "R-1" and "notes" not in own
    assert "notes" not in pat.get("/api/patients").json()[0]
    assert c.get("/api/patients/1").json()["notes"] == "knee pain"


def test_archiving_can_be_undone_and_never_hides_a_running_session(app: Any) -> None:
    _application, c = app
    h = login(c, "physio", "physio-secret")
    assert c.post("/api/patients/2/archive", headers=h).json()["archived"] is True
    assert [p["id"] for p in c.get("/api/patients").json()] == [1]
    assert {p["id"] for p in c.get("/api/patients?archived=true").json()} == {1, 2}
    assert c.post("/api/patients/2/restore", headers=h).json()["archived"] is False
    assert [p["id"] for p in c.get("/api/patients").json()] == [1, 2]
    assert c.post("/api/sessions", json={"patient_id": 1, "duration_s": 20},
                  headers=h).status_code == 201  # fmt: skip
    r = c.post("/api/patients/1/archive", headers=h)
    assert r.status_code == 409 and "running" in r.json()["detail"]
    c.post("/api/sessions/live/stop", headers=h)
    wait_end(c)
    assert c.post("/api/patients/1/archive", headers=h).status_code == 200


# ------------------------------------------------------------------------------ exports


def test_exports_stream_and_leave_no_file_behind(
    app: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _application, c = app
    h = login(c, "physio", "physio-secret")
    c.post("/api/sessions", json={"patient_id": 1, "duration_s": 0.3}, headers=h)
    wait_end(c)
    sid = c.get("/api/sessions").json()[-1]["id"]
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    csv_r = c.get(f"/api/sessions/{sid}/export.csv")
    assert csv_r.status_code == 200 and csv_r.headers["content-type"].startswith("text/csv")
    assert f'filename="session-{sid}.csv"' in csv_r.headers["content-disposition"]
    lines = csv_r.text.splitlines()
    assert lines[0].startswith("k,t_s,") and len(lines) == 301
    pq_r = c.get(f"/api/sessions/{sid}/export.parquet")
    import io

    import pyarrow.parquet as pq

    assert pq.read_table(io.BytesIO(pq_r.content)).num_rows == 300
    assert list(scratch.iterdir()) == []  # the old export left a directory per download
    assert c.get(f"/api/sessions/{sid}/export.xlsx").status_code == 404
    assert c.get("/api/sessions/999/export.csv").status_code == 404


# ---------------------------------------------------------------------------- migration


def test_a_store_from_before_record_numbers_is_migrated_in_place(tmp_path: Path) -> None:
    path = tmp_path / "old.db"
    con = sqlite3.connect(path)
    con.executescript(
        "CREATE TABLE patients (id INTEGER PRIMARY KEY, name VARCHAR(200), body_mass_kg FLOAT, "
        "thigh_length_m FLOAT, shank_length_m FLOAT, hip_min_deg FLOAT, hip_max_deg FLOAT, "
        "knee_min_deg FLOAT, knee_max_deg FLOAT, notes TEXT, archived BOOLEAN);"
        "INSERT INTO patients VALUES (1, 'Old', 70, 0.45, 0.43, -20, 100, -5, 120, 'n', 0);"
    )
    con.commit()
    con.close()
    application = create_app(str(path))
    with TestClient(application) as c:
        with Session(engine_for(str(path))) as s:
            s.add(User(username="physio", password_hash=hash_password("physio-secret"),
                       role="physiotherapist"))  # fmt: skip
            s.commit()
        h = login(c, "physio", "physio-secret")
        old = c.get("/api/patients/1").json()
        assert old["name"] == "Old" and old["record_number"] is None
        assert c.put("/api/patients/1", json=new_patient(record_number="OLD-1"),
                     headers=h).status_code == 200  # fmt: skip
        dup = c.post("/api/patients", json=new_patient(record_number="OLD-1"), headers=h)
        assert dup.status_code == 409
    con = sqlite3.connect(path)
    try:
        index = con.execute("SELECT sql FROM sqlite_master WHERE name = "
                            "'ix_patients_record_number'").fetchone()  # fmt: skip
    finally:
        con.close()
    assert index is not None and "UNIQUE" in index[0].upper()
    assert os.path.getsize(path) > 0
