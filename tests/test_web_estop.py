"""The e-stop's own path through the server: on the event loop with no dependency, and the
logins it trusts (a login confirmed by the store within ``ESTOP_TRUST_S``) - never one this
server has ended, never a wrong CSRF token."""

from __future__ import annotations

import inspect
import sqlite3
from collections.abc import Iterator

import pytest
from fastapi.testclient import TestClient

import imrac.web._app as web_app
from imrac.web import create_app

from .test_web import db

__all__ = ["db"]

ESTOP = "/api/sessions/live/estop"


@pytest.fixture
def client(db: str) -> Iterator[TestClient]:
    with TestClient(create_app(db)) as c:
        yield c


def login(c: TestClient) -> dict[str, str]:
    r = c.post("/api/login", json={"username": "physio", "password": "physio-secret"})
    assert r.status_code == 200, r.text
    return {"X-CSRF-Token": str(r.json()["csrf"])}


def test_the_estop_runs_on_the_event_loop_with_no_dependency(db: str) -> None:
    # Each dependency or sync handler is a trip through the thread pool (measured: 8-20 ms of
    # the e-stop's 51 ms budget beside stress-ng --cpu 2).
    app = create_app(db)
    route = next(r for r in app.routes if getattr(r, "path", None) == ESTOP)
    assert inspect.iscoroutinefunction(route.endpoint)  # type: ignore[attr-defined]
    assert route.dependant.dependencies == []  # type: ignore[attr-defined]


def test_a_logged_in_estop_passes_and_names_what_is_missing(client: TestClient) -> None:
    h = login(client)
    # Authorised, nothing has run: the check passed, the session is what is missing.
    r = client.post(ESTOP, headers=h)
    assert r.status_code == 404 and r.json()["detail"] == "no session has run", r.text


def test_an_estop_without_a_login_or_the_csrf_token_is_refused(client: TestClient) -> None:
    assert client.post(ESTOP).status_code == 401
    h = login(client)
    assert client.post(ESTOP).status_code == 403  # the cookie alone: no CSRF token
    assert client.post(ESTOP, headers={"X-CSRF-Token": "x" + h["X-CSRF-Token"]}).status_code == 403
    client.cookies.clear()
    client.cookies.set("imrac_session", "not-a-token")
    assert client.post(ESTOP, headers=h).status_code == 401


def test_an_estop_after_logout_is_refused_at_once(client: TestClient) -> None:
    h = login(client)
    token = client.cookies.get("imrac_session")
    assert client.post(ESTOP, headers=h).status_code == 404  # trusted, confirmed at login
    assert client.post("/api/logout", headers=h).status_code == 200
    client.cookies.clear()
    client.cookies.set("imrac_session", str(token))  # the old cookie, replayed
    r = client.post(ESTOP, headers=h)
    assert r.status_code == 401, r.text


def test_a_login_the_store_reports_expired_is_dropped(client: TestClient, db: str) -> None:
    h = login(client)
    con = sqlite3.connect(db)
    con.execute("UPDATE web_sessions SET expires_at = 0")
    con.commit()
    con.close()
    assert client.get("/api/me").status_code == 401  # the store says so: forgotten here too
    assert client.post(ESTOP, headers=h).status_code == 401


def test_a_login_removed_behind_the_servers_back_is_forgotten_at_the_next_request(
    client: TestClient, db: str
) -> None:
    h = login(client)
    con = sqlite3.connect(db)
    con.execute("DELETE FROM web_sessions")  # e.g. `imrac user remove` from another process
    con.commit()
    con.close()
    # Every other endpoint asks the store: refused at once.
    assert client.get("/api/me").status_code == 401
    # That request forgot it: the e-stop asks the store too.
    assert client.post(ESTOP, headers=h).status_code == 401


def test_the_trust_window_is_the_only_window(
    client: TestClient, db: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    h = login(client)
    con = sqlite3.connect(db)
    con.execute("DELETE FROM web_sessions")
    con.commit()
    con.close()
    # No request since: within the window the e-stop (only it) still takes the login ...
    assert client.post(ESTOP, headers=h).status_code == 404
    # ... and past it asks the store, which no longer has it.
    monkeypatch.setattr(web_app, "ESTOP_TRUST_S", 0.0)
    assert client.post(ESTOP, headers=h).status_code == 401
    monkeypatch.undo()
    assert client.post(ESTOP, headers=h).status_code == 401  # and it stays forgotten
