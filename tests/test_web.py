"""The clinician interface's HTTP API: authorisation matrix, CSRF, cookies, rate limit, range of
motion refused before anything moves, a live session stopped by the emergency stop."""

from __future__ import annotations

import io
import itertools
import sqlite3
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session

from imrac.cli import main
from imrac.store import engine_for
from imrac.web import create_app, hash_password
from imrac.web._models import Patient, User

PATIENT = {"name": "Ada", "body_mass_kg": 62.0, "thigh_length_m": 0.44, "shank_length_m": 0.42}
_numbers = itertools.count(100)


def new_patient(**fields: Any) -> dict[str, Any]:
    """A patient as the page sends one: a fresh record number each time (they are unique)."""
    return {**PATIENT, "record_number": f"R-{next(_numbers)}", "date_of_birth": "1961-03-14",
            **fields}  # fmt: skip


@pytest.fixture
def db(tmp_path: Path) -> str:
    path = str(tmp_path / "web.db")
    engine = engine_for(path)
    with Session(engine) as s:
        s.add(Patient(**PATIENT, record_number="R-1", date_of_birth="1958-07-02"))
        s.add(
            Patient(**{**PATIENT, "name": "Bob"}, record_number="R-2", date_of_birth="1970-01-30")
        )
        s.flush()
        s.add(User(username="physio", password_hash=hash_password("physio-secret"),
                   role="physiotherapist"))  # fmt: skip
        s.add(User(username="ada", password_hash=hash_password("ada-secret-1"), role="patient",
                   patient_id=1))  # fmt: skip
        s.commit()
    engine.dispose()
    return path


@pytest.fixture
def app(db: str) -> Iterator[TestClient]:
    with TestClient(create_app(db)) as c:
        yield c


def login(c: TestClient, user: str, pw: str) -> str:
    r = c.post("/api/login", json={"username": user, "password": pw})
    assert r.status_code == 200, r.text
    return str(r.json()["csrf"])


def clients(db: str) -> dict[str, tuple[TestClient, str | None]]:
    # One application (one live session), three browsers (three cookie jars).
    app = create_app(db)
    out: dict[str, tuple[TestClient, str | None]] = {"anonymous": (TestClient(app), None)}
    c = TestClient(app)
    out["patient"] = (c, login(c, "ada", "ada-secret-1"))
    c = TestClient(app)
    out["physiotherapist"] = (c, login(c, "physio", "physio-secret"))
    return out


# (method, path, body, expected status for anonymous / patient / physiotherapist)
MATRIX = [
    ("GET", "/api/me", None, (401, 200, 200)),
    ("GET", "/api/patients", None, (401, 200, 200)),
    ("GET", "/api/patients/1", None, (401, 200, 200)),
    ("GET", "/api/patients/2", None, (401, 403, 200)),
    ("POST", "/api/patients", new_patient(), (401, 403, 201)),
    ("PUT", "/api/patients/2", new_patient(notes="x"), (401, 403, 200)),
    ("POST", "/api/patients/2/archive", None, (401, 403, 200)),
    ("POST", "/api/sessions", {"patient_id": 1, "duration_s": 0.5}, (401, 403, 201)),
    ("GET", "/api/sessions", None, (401, 200, 200)),
    # Pause and resume depend on the live session's state and owner (a patient may pause
    # their own, not another's): tests/test_web_sessions.py.
    ("GET", "/api/sessions/live", None, (401, 200, 200)),
    ("POST", "/api/sessions/live/stop", None, (401, 200, 200)),
    ("POST", "/api/sessions/live/estop", None, (401, 200, 200)),
]


def test_authorisation_matrix(db: str) -> None:
    cs = clients(db)
    # A session must exist for the live endpoints: the physiotherapist starts one first.
    phys, tok = cs["physiotherapist"]
    for pid in (2, 1):  # the patient's own session last: the live endpoints show it
        r = phys.post("/api/sessions", json={"patient_id": pid, "duration_s": 0.3},
                      headers={"X-CSRF-Token": tok or ""})  # fmt: skip
        assert r.status_code == 201, r.text
        _wait_end(phys)
    for method, path, body, expected in MATRIX:
        for (role, (c, token)), want in zip(cs.items(), expected, strict=True):
            headers = {"X-CSRF-Token": token} if token else {}
            if path == "/api/sessions" and method == "POST" and role == "physiotherapist":
                _wait_end(c)
            r = c.request(method, path, json=body, headers=headers)
            assert r.status_code == want, f"{role} {method} {path}: {r.status_code} {r.text}"
    # A patient's history holds only their own sessions; another patient's session is closed
    # to them (samples and exports), open to the physiotherapist.
    pat, _ = cs["patient"]
    assert {s["patient_id"] for s in pat.get("/api/sessions").json()} <= {1}
    _wait_end(phys)
    sessions = phys.get("/api/sessions").json()
    own = next(s["id"] for s in sessions if s["patient_id"] == 1)
    other = next(s["id"] for s in sessions if s["patient_id"] == 2)
    anon, _ = cs["anonymous"]
    for path in (f"/api/sessions/{own}/samples", f"/api/sessions/{own}/export.csv",
                 f"/api/sessions/{own}/export.parquet"):  # fmt: skip
        assert anon.get(path).status_code == 401
        assert pat.get(path).status_code == 200
        assert phys.get(path).status_code == 200
    assert pat.get(f"/api/sessions/{other}/samples").status_code == 403
    assert pat.get(f"/api/sessions/{other}/export.csv").status_code == 403
    assert phys.get(f"/api/sessions/{other}/samples").status_code == 200
    assert anon.get("/api/sessions/live/stream").status_code == 401
    # Logging out needs the CSRF token and ends the session.
    assert pat.post("/api/logout").status_code == 403
    assert (
        pat.post("/api/logout", headers={"X-CSRF-Token": cs["patient"][1] or ""}).status_code == 200
    )
    assert pat.get("/api/me").status_code == 401


def _wait_end(c: TestClient, timeout: float = 15.0) -> dict:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        r = c.get("/api/sessions/live")
        if r.status_code == 404 or not r.json()["running"]:
            return r.json() if r.status_code == 200 else {}
        time.sleep(0.05)
    raise AssertionError("the session did not end")


def test_csrf_required_on_every_state_change(app: TestClient) -> None:
    tok = login(app, "physio", "physio-secret")
    body = new_patient()
    assert app.post("/api/patients", json=body).status_code == 403
    assert app.post("/api/patients", json=body, headers={"X-CSRF-Token": "x"}).status_code == 403
    assert app.post("/api/patients", json=body, headers={"X-CSRF-Token": tok}).status_code == 201


def test_cookie_flags_and_password_hashes(app: TestClient, db: str) -> None:
    r = app.post("/api/login", json={"username": "physio", "password": "physio-secret"})
    cookie = r.headers["set-cookie"].lower()
    assert "httponly" in cookie and "samesite=strict" in cookie
    con = sqlite3.connect(db)
    hashes = [h for (h,) in con.execute("SELECT password_hash FROM users")]
    con.close()
    assert all(h.startswith("$argon2id$") for h in hashes)
    assert not any("secret" in h for h in hashes)


def test_login_rate_limited(app: TestClient) -> None:
    for _ in range(5):
        assert (
            app.post("/api/login", json={"username": "physio", "password": "nope"}).status_code
            == 401
        )
    r = app.post("/api/login", json={"username": "physio", "password": "physio-secret"})
    assert r.status_code == 429  # even the right password, until the window passes


def test_bad_form_input_gets_a_clear_message(app: TestClient) -> None:
    tok = login(app, "physio", "physio-secret")
    h = {"X-CSRF-Token": tok}
    r = app.post("/api/patients", json=new_patient(body_mass_kg=-3), headers=h)
    assert r.status_code == 422 and "body_mass_kg" in r.text
    narrow = {**new_patient(), "knee_min_deg": 5, "knee_max_deg": 20, "hip_min_deg": 0,
              "hip_max_deg": 10}  # fmt: skip
    r = app.post("/api/patients", json=narrow, headers=h)
    assert r.status_code == 201


def test_walk_beyond_the_patients_range_is_refused_before_anything_moves(
    app: TestClient, db: str
) -> None:
    tok = login(app, "physio", "physio-secret")
    h = {"X-CSRF-Token": tok}
    stiff = app.post("/api/patients", json=new_patient(name="Stiff", knee_max_deg=30),
                     headers=h).json()  # fmt: skip
    # Normal walking flexes the knee to 59°; 80 % of it is 47° > 30°.
    r = app.post("/api/sessions", json={"patient_id": stiff["id"], "amplitude_pct": 80,
                                        "duration_s": 2}, headers=h)  # fmt: skip
    assert r.status_code == 422 and "refused" in r.json()["detail"]
    assert app.get("/api/sessions/live").status_code == 404  # nothing ran
    con = sqlite3.connect(db)
    assert con.execute("SELECT COUNT(*) FROM sessions").fetchone()[0] == 0
    con.close()


def test_live_session_emergency_stop_zero_within_one_period(app: TestClient, db: str) -> None:
    tok = login(app, "physio", "physio-secret")
    h = {"X-CSRF-Token": tok}
    sid = app.post("/api/sessions", json={"patient_id": 1, "duration_s": 10}, headers=h).json()[
        "session_id"
    ]
    t0 = time.monotonic()
    while len(seen := app.get("/api/sessions/live").json()["samples"]) < 20:  # ~0.8 s of feed
        assert time.monotonic() - t0 < 10
        time.sleep(0.05)
    r = app.post("/api/sessions/live/estop", headers=h).json()
    requested = r["requested_at_s"]
    state = _wait_end(app)
    assert state["final_state"] == "fault"
    fault = state["faults"][0]
    assert fault["cause"].startswith("emergency stop")
    # The virtual device runs on its own time, paced to the wall clock: a session's time never
    # runs ahead of the wall's (under load it falls behind).  So the e-stop is not late if its
    # time is at most the request's wall time since the start, plus a period and 1 ms of
    # jitter; and it came after what the page had already seen before pressing it.
    assert seen[-1]["t_s"] <= fault["t_s"] <= requested + 2e-3, (seen[-1]["t_s"], requested)
    data = app.get(f"/api/sessions/{sid}/samples?every=1").json()
    cols = data["columns"]
    t_i = cols.index("t_s")
    volts = [cols.index(f"voltage_{j}_v") for j in ("left_hip", "left_knee", "right_hip",
                                                     "right_knee")]  # fmt: skip
    after = [row for row in data["rows"] if row[t_i] >= fault["t_s"] - 1e-9]
    assert after and all(row[i] == 0.0 for row in after for i in volts)
    before = [row for row in data["rows"] if row[t_i] < fault["t_s"]]
    assert any(abs(row[i]) > 0 for row in before for i in volts)
    # History with its metrics, and exports.
    hist = app.get("/api/sessions?patient_id=1").json()
    assert hist[-1]["id"] == sid and hist[-1]["outcome"] == "estop"
    # Tracking figures only from a whole stride (2.5 s) or more (issue 16, item 4).
    if hist[-1]["duration_s"] < 2.5:
        assert hist[-1]["tracking"] is None and "too short" in hist[-1]["metrics_note"]
    else:
        assert hist[-1]["tracking"]["hip"]["rms"] > 0
    csv_text = app.get(f"/api/sessions/{sid}/export.csv").text
    assert csv_text.startswith("k,t_s,") and csv_text.count("\n") == len(data["rows"]) + 1
    import pyarrow.parquet as pq

    pq_table = pq.read_table(io.BytesIO(app.get(f"/api/sessions/{sid}/export.parquet").content))
    assert pq_table.num_rows == len(data["rows"])


def test_pause_holds_zero_volts(app: TestClient) -> None:
    tok = login(app, "physio", "physio-secret")
    h = {"X-CSRF-Token": tok}
    app.post("/api/sessions", json={"patient_id": 1, "duration_s": 4}, headers=h)
    time.sleep(0.8)
    app.post("/api/sessions/live/pause", headers=h)
    time.sleep(0.5)
    paused = [x for x in app.get("/api/sessions/live").json()["samples"] if x["paused"]]
    assert paused and all(v == 0.0 for x in paused[2:] for v in x["voltage_v"])
    app.post("/api/sessions/live/stop", headers=h)
    assert _wait_end(app)["final_state"] == "stopped"


def test_openapi_document(app: TestClient) -> None:
    doc = app.get("/openapi.json").json()
    assert "/api/login" in doc["paths"] and "/api/sessions/live/estop" in doc["paths"]


def test_user_add_cli(
    db: str, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr("sys.stdin", io.StringIO("a-long-password\n"))
    assert main(["user", "add", "maria", "--role", "physiotherapist", "--db", db]) == 0
    with TestClient(create_app(db)) as c:
        assert login(c, "maria", "a-long-password")
    monkeypatch.setattr("sys.stdin", io.StringIO("short\n"))
    assert main(["user", "add", "jo", "--role", "physiotherapist", "--db", db]) == 2
    monkeypatch.setattr("sys.stdin", io.StringIO("a-long-password\n"))
    assert main(["user", "add", "maria", "--role", "physiotherapist", "--db", db]) == 2
    assert main(["user", "add", "pat", "--role", "patient", "--db", db]) == 2  # no --patient-id
    # There is no way to pass a password as an argument.
    assert main(["user", "add", "x", "--role", "patient", "--password", "pw", "--db", db]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 4 and all(e.startswith("imrac: error:") for e in err)
    assert "unrecognized arguments: --password" in err[-1]


def test_tuning_from_the_page_reports_progress(app: TestClient) -> None:
    tok = login(app, "physio", "physio-secret")
    h = {"X-CSRF-Token": tok}
    job = app.post("/api/tune", json={"plant": "amiri2023:knee", "method": "pso"}, headers=h)
    assert job.status_code == 202
    jid = job.json()["job_id"]
    seen = set()
    t0 = time.monotonic()
    while True:
        j = app.get(f"/api/jobs/{jid}").json()
        seen.add(j["done"])
        if j["status"] != "running":
            break
        assert time.monotonic() - t0 < 600
        time.sleep(0.05)
    assert j["status"] == "done" and j["total"] == j["done"] > 1
    assert len(seen) > 2  # progress was visible while it ran
    from imrac.tuning import default_bounds

    box = default_bounds("pd")
    for name, lo, hi in zip(box.names, box.lower, box.upper, strict=True):
        assert lo <= j["result"]["gains"][name] <= hi
    assert app.post("/api/tune", json={"plant": "nosuch"}, headers=h).status_code == 422
    pat = TestClient(app.app)
    tok2 = login(pat, "ada", "ada-secret-1")
    assert pat.post("/api/tune", json={}, headers={"X-CSRF-Token": tok2}).status_code == 403
    assert pat.get(f"/api/jobs/{jid}").status_code == 403


def test_campaign_from_the_page_reports_progress(app: TestClient) -> None:
    tok = login(app, "physio", "physio-secret")
    h = {"X-CSRF-Token": tok}
    r = app.post("/api/campaign", json={"n_plants": 40, "duration_s": 1.0}, headers=h)
    assert r.status_code == 202
    jid = r.json()["job_id"]
    t0 = time.monotonic()
    while (j := app.get(f"/api/jobs/{jid}").json())["status"] == "running":
        assert time.monotonic() - t0 < 600
        time.sleep(0.1)
    assert j["status"] == "done", j["error"]
    assert j["done"] == j["total"] == 4 and j["result"]["n_plants"] == 40
    assert {"mrac", "imrac-zn", "imrac"} <= set(j["result"]["summary"])
    assert app.post("/api/campaign", json={"n_plants": 0}, headers=h).status_code == 422
    bad = {"n_plants": 4, "target": "masses"}
    assert app.post("/api/campaign", json=bad, headers=h).status_code == 422
    r = app.post("/api/campaign", json={"n_plants": 4, "duration_s": 0.3, "target": "physical"},
                 headers=h)  # fmt: skip
    jid = r.json()["job_id"]
    while (j := app.get(f"/api/jobs/{jid}").json())["status"] == "running":
        assert time.monotonic() - t0 < 900
        time.sleep(0.1)
    assert j["status"] == "done", j["error"]
    assert j["result"]["settings"]["target"] == "physical"


def _gone(pid: int) -> bool:
    """The process has exited (a zombie waiting for its reaper counts as exited)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return True
    return stat.rpartition(")")[2].split()[0] == "Z"


def test_sessions_start_in_a_warm_standby_process(db: str) -> None:
    from imrac.web import _live

    with TestClient(create_app(db)) as c:
        # Served: a standby session process is started with the app, before any request.
        first = _live._STANDBY.process
        assert first is not None and first.is_alive()
        h = {"X-CSRF-Token": login(c, "physio", "physio-secret")}
        r = c.post("/api/sessions", json={"patient_id": 1, "duration_s": 30}, headers=h)
        assert r.status_code == 201, r.text
        # It ran in the standby ("warming" if it came before the warm-up was over).
        assert r.json()["standby"] in ("ready", "warming")
        assert r.json()["startup_s"] > 0
        assert _live._STANDBY.process is None  # none warms up beside a running session
        c.post("/api/sessions/live/stop", headers=h)
        assert _wait_end(c)["final_state"] == "stopped"
        # After the run, a fresh standby is prepared for the next session.
        second = _live._STANDBY.process
        assert second is not None and second.is_alive() and second.pid != first.pid
        assert not first.is_alive()
        # A standby that died is not used: the next session is spawned as before.
        second.kill()
        second.join(5)
        r = c.post("/api/sessions", json={"patient_id": 1, "duration_s": 0.3}, headers=h)
        assert r.status_code == 201, r.text
        assert r.json()["standby"] == "none"
        assert _wait_end(c)["final_state"] == "completed"
        third = _live._STANDBY.process
        assert third is not None and third.is_alive()
    # The application's shutdown dismisses the standby: no process is left behind.
    third.join(10)
    assert not third.is_alive() and _live._STANDBY.process is None


def test_a_standby_exits_when_the_server_dies(tmp_path: Path) -> None:
    import os
    import signal
    import subprocess
    import sys

    code = (
        "import time\nfrom imrac.web import _live\n_live._STANDBY.open()\n"
        "print(_live._STANDBY.process.pid, flush=True)\ntime.sleep(120)\n"
    )
    server = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                              env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})  # fmt: skip
    assert server.stdout is not None
    pid = int(server.stdout.readline())
    assert not _gone(pid)
    server.send_signal(signal.SIGKILL)  # no shutdown, no atexit: only the parent watch is left
    server.wait(10)
    server.stdout.close()
    t0 = time.monotonic()
    while not _gone(pid):
        assert time.monotonic() - t0 < 10, "the standby outlived its server"
        time.sleep(0.05)


def test_the_standby_warm_up_runs_every_step() -> None:
    import queue

    from imrac.web import _live

    # Each step for real (a failing step would only be reported on stderr in a standby).
    assert _live._warm_up(queue.Queue(), strict=True) is _live._PENDING
    # A message on the queue (the next session's settings, or a dismissal) ends it at once.
    q: queue.Queue[object] = queue.Queue()
    q.put(None)
    assert _live._warm_up(q, strict=True) is None
