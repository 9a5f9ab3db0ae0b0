"""The live session's state machine on the server (issue 16): an e-stop while a session is
starting reaches that session before any motion and is recorded with who asked; a second start
is refused naming the running one; patients control only their own session; bad numbers and
ids are 4xx, never 500."""

from __future__ import annotations

import json
import os
import sqlite3
import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient

from imrac.web import create_app

from .test_web import db, new_patient

# The same store as the API tests': two patients, a physiotherapist and Ada's account.
__all__ = ["db"]


@pytest.fixture
def app(db: str) -> Iterator[Any]:
    application = create_app(db)
    with TestClient(application) as c:
        yield application, c


def login(c: TestClient, user: str, pw: str) -> dict[str, str]:
    r = c.post("/api/login", json={"username": user, "password": pw})
    assert r.status_code == 200, r.text
    return {"X-CSRF-Token": str(r.json()["csrf"])}


def wait_end(c: TestClient, timeout: float = 60.0) -> dict[str, Any]:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        r = c.get("/api/sessions/live")
        if r.status_code == 200 and not r.json()["running"]:
            return dict(r.json())
        time.sleep(0.02)
    raise AssertionError("the session did not end")


def test_an_estop_while_starting_stops_that_session_before_any_motion(app: Any, db: str) -> None:
    _application, c = app
    h = login(c, "physio", "physio-secret")
    started: dict[str, Any] = {}

    def start() -> None:
        r = c.post("/api/sessions", json={"patient_id": 1, "duration_s": 5}, headers=h)
        started["r"] = r

    t = threading.Thread(target=start)
    t.start()
    # The standby process of a fresh server is still warming up: the session is "starting"
    # for a while; the state is the server's, not the page's guess.
    seen = None
    t0 = time.monotonic()
    while time.monotonic() - t0 < 60:
        r = c.get("/api/sessions/live")
        if r.status_code == 200:
            seen = r.json()["state"]
            break
        time.sleep(0.005)
    assert seen == "starting", seen
    # A second start while it starts: refused, naming it and its patient.
    r2 = c.post("/api/sessions", json={"patient_id": 2, "duration_s": 1}, headers=h)
    assert r2.status_code == 409 and "patient 1" in r2.json()["detail"], r2.text
    e = c.post("/api/sessions/live/estop", headers=h)
    assert e.status_code == 200 and e.json()["state"] in ("starting", "stopping"), e.text
    t.join(timeout=120)
    assert started["r"].status_code == 201, started["r"].text
    sid = started["r"].json()["session_id"]
    end = wait_end(c)
    assert end["outcome"] == "estop" and end["final_state"] == "fault", end
    assert end["faults"][0]["cause"].startswith("emergency stop")
    # Nothing moved: every recorded period commanded 0 V; the record keeps the e-stop with
    # its time (the first period) and who asked for it.
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        volts = con.execute(
            "SELECT max(abs(voltage_left_hip_v) + abs(voltage_left_knee_v) + "
            "abs(voltage_right_hip_v) + abs(voltage_right_knee_v)), count(*) FROM samples "
            "WHERE session_id = ?", (sid,),
        ).fetchone()  # fmt: skip
        evs = con.execute("SELECT t_s, kind, cause FROM events WHERE session_id = ?",
                          (sid,)).fetchall()  # fmt: skip
    finally:
        con.close()
    assert volts[1] >= 1 and volts[0] == 0.0, volts
    faults = [ev for ev in evs if ev[1] == "fault"]
    assert faults and faults[0][0] == 0.0 and faults[0][2].startswith("emergency stop")
    assert any(ev[1] == "audit" and "physiotherapist 'physio'" in ev[2] for ev in evs), evs


def test_the_record_says_how_the_loop_was_scheduled(app: Any, db: str) -> None:
    """The loop on the virtual (simulated) exoskeleton runs under the ordinary scheduler; as
    root an e-stop would have raised it to real time.  The session's report keeps both: a
    system that allows no real-time thread is not a silent difference."""
    _application, c = app
    h = login(c, "physio", "physio-secret")
    r = c.post("/api/sessions", json={"patient_id": 1, "duration_s": 0.3}, headers=h)
    assert r.status_code == 201, r.text
    sid = r.json()["session_id"]
    wait_end(c)
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        (report,) = con.execute("SELECT report FROM sessions WHERE id = ?", (sid,)).fetchone()
    finally:
        con.close()
    allowed = os.geteuid() == 0  # root: the watcher may be real-time
    assert json.loads(report)["scheduling"] == {"loop": "ordinary", "realtime_on_estop": allowed}


def test_a_patient_controls_only_their_own_session(app: Any) -> None:
    application, phys = app
    hp = login(phys, "physio", "physio-secret")
    pat = TestClient(application)
    ha = login(pat, "ada", "ada-secret-1")
    r = phys.post("/api/sessions", json={"patient_id": 2, "duration_s": 20}, headers=hp)
    assert r.status_code == 201, r.text
    for path in ("stop", "estop", "pause", "resume"):
        got = pat.post(f"/api/sessions/live/{path}", headers=ha)
        assert got.status_code == 403, (path, got.text)
    state = phys.get("/api/sessions/live").json()
    assert state["state"] == "running", state  # untouched by the other patient
    phys.post("/api/sessions/live/stop", headers=hp)
    assert wait_end(phys)["outcome"] == "stopped"
    # Their own session: they may pause and stop it.
    r = phys.post("/api/sessions", json={"patient_id": 1, "duration_s": 20}, headers=hp)
    assert r.status_code == 201, r.text
    assert pat.post("/api/sessions/live/pause", headers=ha).json()["state"] == "paused"
    assert pat.post("/api/sessions/live/stop", headers=ha).status_code == 200
    assert wait_end(phys)["outcome"] == "stopped"
    # Ended: nothing to pause.
    assert phys.post("/api/sessions/live/pause", headers=hp).status_code == 409


@pytest.mark.parametrize(
    ("method", "path", "body"),
    [
        ("POST", "/api/login", '{"username": "physio", "password": NaN}'),
        ("POST", "/api/patients", json.dumps({**new_patient(), "body_mass_kg": float("nan")})),
        ("POST", "/api/patients", json.dumps({**new_patient(), "thigh_length_m": float("inf")})),
        ("PUT", "/api/patients/1", json.dumps({**new_patient(), "shank_length_m": float("-inf")})),
        ("POST", "/api/sessions", '{"patient_id": 1, "duration_s": Infinity}'),
        ("POST", "/api/sessions", '{"patient_id": 1, "stride_s": NaN}'),
        ("POST", "/api/sessions", '{"patient_id": 99999999999999999999999}'),
        ("GET", "/api/patients/99999999999999999999999", None),
        ("GET", "/api/sessions?patient_id=99999999999999999999999", None),
        ("GET", "/api/sessions/99999999999999999999999/samples", None),
        ("GET", "/api/designs/99999999999999999999999/file", None),
    ],
)
def test_bad_numbers_and_ids_are_4xx_never_500(
    app: Any, method: str, path: str, body: str | None
) -> None:
    _application, c = app
    h = login(c, "physio", "physio-secret")
    r = c.request(method, path, content=body, headers={**h, "Content-Type": "application/json"})
    assert 400 <= r.status_code < 500, (r.status_code, r.text)
    assert r.json().get("detail"), r.text


def test_an_estop_while_the_start_is_checked_reaches_the_new_session(
    db: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The start's settings take a moment to check (a design, the walk against the range of
    # motion); an e-stop in that moment used to reach the previous session, or none.
    import imrac.web._app as app_module

    checked = threading.Event()
    original = app_module._session_settings
    calls = []

    def slow(*args: Any, **kwargs: Any) -> Any:
        calls.append(1)
        if len(calls) == 2:  # the second start (the first makes the previous session)
            checked.set()
            time.sleep(1.0)
        return original(*args, **kwargs)

    monkeypatch.setattr(app_module, "_session_settings", slow)
    with TestClient(create_app(db)) as c:
        h = login(c, "physio", "physio-secret")
        assert c.post("/api/sessions", json={"patient_id": 2, "duration_s": 0.2},
                      headers=h).status_code == 201  # fmt: skip
        wait_end(c)  # a previous session, ended
        started: dict[str, Any] = {}
        t = threading.Thread(
            target=lambda: started.update(
                r=c.post("/api/sessions", json={"patient_id": 1, "duration_s": 5}, headers=h)
            )
        )
        t.start()
        try:
            assert checked.wait(30)
            e = c.post("/api/sessions/live/estop", headers=h)
        finally:
            # Never leave the client with a request of another thread in flight: closing
            # the client's portal under it does not return.
            t.join(60)
        assert e.status_code == 200 and e.json()["state"] in ("starting", "stopping"), e.text
        assert started["r"].status_code == 201, started["r"].text
        end = wait_end(c)
        assert end["outcome"] == "estop" and end["patient_id"] == 1, end
        # A refused start gives the live view back to the session before it.
        r = c.post("/api/sessions", json={"patient_id": 1, "duration_s": 5, "device": "nope"},
                   headers=h)  # fmt: skip
        assert r.status_code == 422
        assert c.get("/api/sessions/live").json()["session_id"] == end["session_id"]
