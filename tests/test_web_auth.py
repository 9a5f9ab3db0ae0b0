"""Logins and accounts (issue #16, items 7 and 8): failed logins throttled per address and per
account, forwarded headers only from a trusted proxy, one argon2 verification for unknown user
names too, the security headers, the ``Secure`` cookie, and ``imrac user
list|remove|passwd|link``."""

from __future__ import annotations

import contextlib
import http.client
import io
import json
import os
import re
import shutil
import socket
import sqlite3
import ssl
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from importlib import resources
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session

from imrac.cli import main
from imrac.store import engine_for
from imrac.web import _auth, create_app, hash_password
from imrac.web._models import Patient, User

from .conftest import require

PATIENT = {"name": "Ada", "body_mass_kg": 62.0, "thigh_length_m": 0.44, "shank_length_m": 0.42}
PHYSIO = {"username": "physio", "password": "physio-secret"}
WRONG = {"username": "physio", "password": "not-the-password"}
ADA = {"username": "ada", "password": "ada-secret-1"}


@pytest.fixture
def db(tmp_path: Path) -> str:
    path = str(tmp_path / "auth.db")
    engine = engine_for(path)
    with Session(engine) as s:
        s.add(Patient(**PATIENT))
        s.add(Patient(**{**PATIENT, "name": "Bob"}))
        s.flush()
        s.add(User(username="physio", password_hash=hash_password("physio-secret"),
                   role="physiotherapist"))  # fmt: skip
        s.add(User(username="ada", password_hash=hash_password("ada-secret-1"), role="patient",
                   patient_id=1))  # fmt: skip
        s.commit()
    engine.dispose()
    return path


class Clock:
    """A wall clock the test moves (the throttle's windows are minutes to an hour)."""

    def __init__(self) -> None:
        self.t = 1_800_000_000.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture
def served(db: str) -> tuple[Any, Clock]:
    # No `with`: the lifespan (and its standby session process) is not needed for logins.
    app = create_app(db)
    clock = Clock()
    app.state.login_throttle.clock = clock
    return app, clock


def browser(app: Any, addr: str, **kw: Any) -> TestClient:
    """A client connecting from ``addr``."""
    return TestClient(app, client=(addr, 40000), **kw)


def post_login(c: TestClient, body: dict[str, str]) -> Any:
    return c.post("/api/login", json=body)


def rows(db: str) -> list[tuple[str, float]]:
    con = sqlite3.connect(db)
    try:
        return list(con.execute("SELECT key, at FROM login_attempts ORDER BY id"))
    finally:
        con.close()


# ------------------------------------------------------------------------- throttling


def test_an_address_that_keeps_failing_backs_off_doubling(served: tuple[Any, Clock]) -> None:
    app, clock = served
    a = browser(app, "198.51.100.1")
    for _ in range(5):
        assert post_login(a, WRONG).status_code == 401
    r = post_login(a, PHYSIO)  # the right password too: this address is throttled
    assert r.status_code == 429 and r.headers["Retry-After"] == "60"
    clock.t += 59
    assert post_login(a, PHYSIO).headers["Retry-After"] == "1"
    clock.t += 1
    assert post_login(a, WRONG).status_code == 401  # one more try, then twice the wait
    assert post_login(a, WRONG).headers["Retry-After"] == "120"
    clock.t += 120
    assert post_login(a, WRONG).status_code == 401
    assert post_login(a, PHYSIO).headers["Retry-After"] == "240"
    clock.t += 240
    assert post_login(a, PHYSIO).status_code == 200


def test_one_address_cannot_lock_out_another_addresss_correct_login(
    served: tuple[Any, Clock], db: str
) -> None:
    app, clock = served
    attacker = browser(app, "198.51.100.1")
    # As fast as the address's back-off lets them through (half an hour), until the window
    # holds as many failures against the account as the account has free ones: counted in
    # full, they would now slow down the victim, who tries right after the last one.
    for _ in range(40):
        if sum(k.startswith("acct:") for k, _ in rows(db)) >= _auth.ACCOUNT_FREE:
            break
        r = post_login(attacker, WRONG)
        if r.status_code == 429:
            clock.t += int(r.headers["Retry-After"])
    else:
        raise AssertionError("the attacker never got that many tries in")
    victim = browser(app, "203.0.113.9")
    assert post_login(victim, PHYSIO).status_code == 200
    # The attacker's own address stays throttled, whatever X-Forwarded-For it sends (the app
    # reads the connection's address; forwarded headers are uvicorn's, and off by default).
    assert post_login(attacker, PHYSIO).status_code == 429
    r = attacker.post("/api/login", json=PHYSIO, headers={"X-Forwarded-For": "192.0.2.77"})
    assert r.status_code == 429


def test_many_addresses_give_the_account_a_short_back_off(served: tuple[Any, Clock]) -> None:
    app, clock = served
    # Three tries from each of twelve addresses, waiting whenever told to.
    for i in range(12):
        a = browser(app, f"198.51.100.{10 + i}")
        for _ in range(3):
            r = post_login(a, WRONG)
            if i < 3:  # 9 counted: below the account's 10 free
                assert r.status_code == 401
            elif r.status_code == 429:
                assert 0 < int(r.headers["Retry-After"]) <= _auth.ACCOUNT_MAX_S
                clock.t += int(r.headers["Retry-After"])
    fresh = browser(app, "203.0.113.9")
    r = post_login(fresh, PHYSIO)
    # Doubling from 1 s, it would be hours by now: capped.
    assert r.status_code == 429 and r.headers["Retry-After"] == str(int(_auth.ACCOUNT_MAX_S))
    # Another account is not slowed down, from that address either.
    assert post_login(fresh, ADA).status_code == 200
    clock.t += int(r.headers["Retry-After"])
    assert post_login(fresh, PHYSIO).status_code == 200


def test_one_address_counts_little_towards_an_account(served: tuple[Any, Clock]) -> None:
    app, _ = served
    # Three addresses, each at its own limit of 5 failures, count 3 each towards the account:
    for i in range(3):
        a = browser(app, f"198.51.100.{10 + i}")
        for _ in range(5):
            assert post_login(a, WRONG).status_code == 401
    # 9 of its 10 free, so no back-off for the account from a fourth address.
    assert post_login(browser(app, "203.0.113.9"), PHYSIO).status_code == 200


def test_unknown_user_names_count_against_the_address_only(
    served: tuple[Any, Clock], db: str
) -> None:
    app, _ = served
    a = browser(app, "198.51.100.1")
    for i in range(5):
        r = post_login(a, {"username": f"typed-password-{i}", "password": "x"})
        assert r.status_code == 401 and r.json()["detail"] == "wrong user name or password"
    assert post_login(a, PHYSIO).status_code == 429
    assert post_login(browser(app, "203.0.113.9"), PHYSIO).status_code == 200
    keys = [k for k, _ in rows(db)]
    assert keys == ["ip:198.51.100.1"] * 5  # no row for the names, none of them stored


def test_ipv6_addresses_are_throttled_by_their_64(served: tuple[Any, Clock]) -> None:
    app, _ = served
    for i in range(5):  # a new address of the same /64 each time
        assert post_login(browser(app, f"2001:db8:1:2::{i + 1:x}"), WRONG).status_code == 401
    assert post_login(browser(app, "2001:db8:1:2:ffff::1"), PHYSIO).status_code == 429
    assert post_login(browser(app, "2001:db8:1:3::1"), PHYSIO).status_code == 200


def test_old_attempts_are_purged(served: tuple[Any, Clock], db: str) -> None:
    app, clock = served
    a = browser(app, "198.51.100.1")
    # An address hammering for five hours: the table holds at most the last hour's failures.
    start = clock.t
    most = 0
    while clock.t < start + 5 * 3600:
        r = post_login(a, WRONG)
        if r.status_code == 429:
            clock.t += int(r.headers["Retry-After"])
        most = max(most, len(rows(db)))
        clock.t += 1
    assert 0 < most <= 2 * (_auth.ADDR_FREE + 8)  # two rows a failure, ~13 in an hour
    clock.t += _auth.WINDOW_S + 1
    assert post_login(browser(app, "203.0.113.9"), PHYSIO).status_code == 200
    assert rows(db) == []


def test_a_successful_login_keeps_the_addresss_count(served: tuple[Any, Clock]) -> None:
    app, _ = served
    a = browser(app, "198.51.100.1")
    # Logging in to one's own account between guesses does not reset the address's count.
    for _ in range(4):
        assert post_login(a, {"username": "ada", "password": "wrong-guess"}).status_code == 401
    assert post_login(a, PHYSIO).status_code == 200
    assert post_login(a, {"username": "ada", "password": "wrong-guess"}).status_code == 401
    assert post_login(a, ADA).status_code == 429


class SpyHasher:
    """The real hasher, counting verifications."""

    def __init__(self) -> None:
        self.real = _auth.PasswordHasher()
        self.verified: list[str] = []

    def verify(self, stored: str, password: str) -> bool:
        self.verified.append(stored)
        return bool(self.real.verify(stored, password))

    def hash(self, password: str) -> str:
        return str(self.real.hash(password))


def test_unknown_users_cost_one_argon2_verification_too(
    served: tuple[Any, Clock], monkeypatch: pytest.MonkeyPatch
) -> None:
    app, _ = served
    spy = SpyHasher()
    monkeypatch.setattr(_auth, "_hasher", spy)
    times: dict[str, list[float]] = {"physio": [], "nobody": []}
    for i in range(3):
        for name in times:
            c = browser(app, f"198.51.100.{i}{len(name)}")  # fresh: no back-off in the way
            n = len(spy.verified)
            t0 = time.perf_counter()
            r = post_login(c, {"username": name, "password": "not-the-password"})
            times[name].append(time.perf_counter() - t0)
            assert r.status_code == 401
            assert len(spy.verified) == n + 1, name
            assert spy.verified[-1].startswith("$argon2id$v=19$m=65536,t=3,p=4$")
    # Loosely (a loaded 2-core machine): without the dummy verification an unknown name
    # answers ~20x faster.
    known, unknown = sorted(times["physio"])[1], sorted(times["nobody"])[1]
    assert 1 / 3 < unknown / known < 3, times


# ---------------------------------------------------------------- headers and cookies

CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
    "connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'self'; "
    "object-src 'none'"
)


def test_security_headers_on_every_response(served: tuple[Any, Clock]) -> None:
    app, _ = served
    c = browser(app, "198.51.100.1")
    tok = c.post("/api/login", json=PHYSIO).json()["csrf"]
    answers = {
        "page": c.get("/"), "script": c.get("/static/app.js"), "missing": c.get("/static/x"),
        "me": c.get("/api/me"), "patients": c.get("/api/patients"),
        "refused": c.post("/api/patients", json=PATIENT),
        "invalid": c.post("/api/patients", json={}, headers={"X-CSRF-Token": tok}),
        "export": c.get("/api/sessions/1/export.csv"),
    }  # fmt: skip
    for what, r in answers.items():
        assert r.headers["content-security-policy"] == CSP, what
        assert r.headers["x-frame-options"] == "DENY", what
        assert r.headers["x-content-type-options"] == "nosniff", what
        assert r.headers["referrer-policy"] == "no-referrer", what
        api = what not in ("page", "script", "missing")
        assert (r.headers.get("cache-control") == "no-store") == api, what
    assert answers["refused"].status_code == 403 and answers["invalid"].status_code == 422


def test_security_headers_on_a_server_error(db: str) -> None:
    app = create_app(db)

    @app.get("/api/boom")
    def boom() -> None:
        raise RuntimeError("a bug")

    r = TestClient(app, raise_server_exceptions=False).get("/api/boom")
    assert r.status_code == 500
    assert r.headers["content-security-policy"] == CSP
    assert r.headers["x-frame-options"] == "DENY" and r.headers["cache-control"] == "no-store"


def test_the_page_has_no_inline_script_or_style() -> None:
    # The policy forbids them: the page would break silently in a browser.
    html = (resources.files("imrac.web") / "static" / "index.html").read_text()
    assert not re.search(r"<script(?![^>]*\bsrc=)[^>]*>", html)
    assert "<style" not in html and " style=" not in html
    assert not re.search(r"\son[a-z]+\s*=", html)  # onclick= and the like


def cookie(r: Any) -> list[str]:
    return [p.strip().lower() for p in r.headers["set-cookie"].split(";")]


def test_cookie_secure_over_https_only(db: str) -> None:
    app = create_app(db)
    r = TestClient(app, base_url="https://testserver").post("/api/login", json=PHYSIO)
    assert r.status_code == 200 and "secure" in cookie(r)
    r = TestClient(app).post("/api/login", json=PHYSIO)
    assert r.status_code == 200 and "secure" not in cookie(r)
    assert {"httponly", "samesite=strict", "path=/"} <= set(cookie(r))


def test_cookie_secure_always_when_asked(db: str) -> None:
    c = TestClient(create_app(db, secure_cookies=True))
    r = c.post("/api/login", json=PHYSIO)
    assert r.status_code == 200 and "secure" in cookie(r)
    # The logout's clearing cookie carries the same flags (a browser matches them).
    c.cookies.set("imrac_session", r.cookies["imrac_session"])  # the jar keeps it for https
    out = c.post("/api/logout", headers={"X-CSRF-Token": r.json()["csrf"]})
    assert out.status_code == 200 and "secure" in cookie(out)


# ------------------------------------------------------------ forwarded headers, served


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def serving(db: str, *flags: str) -> Iterator[int]:
    """``imrac serve`` in a process of its own (uvicorn's proxy-header handling is in the
    server, not in the application a TestClient calls)."""
    port = _free_port()
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    p = subprocess.Popen(
        [sys.executable, "-m", "imrac", "serve", "--port", str(port), "--db", db, *flags],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
                break
            except OSError:
                if p.poll() is not None:
                    err = p.stderr.read() if p.stderr else ""
                    raise AssertionError(f"imrac serve exited: {err}") from None
                assert time.monotonic() < deadline, "imrac serve did not start"
                time.sleep(0.1)
        yield port
    finally:
        p.terminate()
        p.wait(timeout=20)
        if p.stderr is not None:
            p.stderr.close()


def http_login(port: int, body: dict[str, str], headers: dict[str, str]) -> tuple[int, str]:
    """Status and Set-Cookie of a login over a real connection from 127.0.0.1."""
    con = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
    try:
        con.request("POST", "/api/login", json.dumps(body),
                    {"Content-Type": "application/json", **headers})  # fmt: skip
        r = con.getresponse()
        r.read()
        return r.status, (r.getheader("set-cookie") or "").lower()
    finally:
        con.close()


def _flags(set_cookie: str) -> list[str]:
    return [p.strip() for p in set_cookie.split(";")]


def test_forwarded_headers_only_from_a_trusted_proxy(db: str) -> None:
    https = {"X-Forwarded-Proto": "https"}
    with serving(db) as port:
        # uvicorn's default believes forwarded headers from loopback; `imrac serve` does not:
        # an X-Forwarded-Proto from 127.0.0.1 gives no Secure cookie over plain HTTP...
        status, set_cookie = http_login(port, PHYSIO, https)
        assert status == 200 and "secure" not in _flags(set_cookie)
        # ...and a rotated X-Forwarded-For does not make new clients: the sixth try is
        # throttled, the address is the connection's.
        for i in range(5):
            status, _ = http_login(port, WRONG, {"X-Forwarded-For": f"192.0.2.{i + 1}"})
            assert status == 401
        status, _ = http_login(port, PHYSIO, {"X-Forwarded-For": "192.0.2.99"})
        assert status == 429
    with serving(db, "--trusted-proxy", "127.0.0.1") as port:
        # From a trusted proxy each forwarded address is a client of its own (127.0.0.1's
        # failures above are still in the table, and do not count against them)...
        for i in range(6):
            status, _ = http_login(port, WRONG, {"X-Forwarded-For": f"192.0.2.{i + 1}"})
            assert status == 401, i
        # ...and its X-Forwarded-Proto makes the request HTTPS: the cookie is Secure.
        status, set_cookie = http_login(port, PHYSIO, {"X-Forwarded-For": "192.0.2.100", **https})
        assert status == 200 and "secure" in _flags(set_cookie)


def test_served_over_tls_the_cookie_is_secure(db: str, tmp_path: Path) -> None:
    openssl = shutil.which("openssl")
    require(openssl is not None, "openssl", "it makes the test's self-signed certificate")
    assert openssl is not None
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    subprocess.run([openssl, "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1",
                    "-subj", "/CN=127.0.0.1", "-keyout", str(key), "-out", str(cert)],
                   check=True, capture_output=True)  # fmt: skip
    with serving(db, "--ssl-certfile", str(cert), "--ssl-keyfile", str(key)) as port:
        ctx = ssl.create_default_context(cafile=str(cert))
        ctx.check_hostname = False  # the certificate names 127.0.0.1 as its CN only
        con = http.client.HTTPSConnection("127.0.0.1", port, timeout=30, context=ctx)
        try:
            con.request("POST", "/api/login", json.dumps(PHYSIO),
                        {"Content-Type": "application/json"})  # fmt: skip
            r = con.getresponse()
            r.read()
            assert r.status == 200
            assert "secure" in _flags((r.getheader("set-cookie") or "").lower())
        finally:
            con.close()


def test_serve_secure_cookies_flag(db: str) -> None:
    with serving(db, "--secure-cookies") as port:
        status, set_cookie = http_login(port, PHYSIO, {})
        assert status == 200 and "secure" in _flags(set_cookie)


# ----------------------------------------------------------------------- imrac user


def cli(argv: list[str], monkeypatch: pytest.MonkeyPatch, stdin: str = "") -> int:
    monkeypatch.setattr("sys.stdin", io.StringIO(stdin))
    return main(argv)


def error_line(capsys: pytest.CaptureFixture[str]) -> str:
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert out == "" and len(lines) == 1 and lines[0].startswith("imrac: error: "), err
    assert "Traceback" not in err
    return lines[0]


def test_user_list(db: str, capsys: pytest.CaptureFixture[str], monkeypatch: Any) -> None:
    assert cli(["user", "list", "--db", db], monkeypatch) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].split() == ["user", "role", "patient"]
    assert [ln.split() for ln in out[1:]] == [["ada", "patient", "1"],
                                              ["physio", "physiotherapist"]]  # fmt: skip
    assert cli(["user", "list", "--db", db, "--json"], monkeypatch) == 0
    text = capsys.readouterr().out
    assert json.loads(text) == [
        {"username": "ada", "role": "patient", "patient_id": 1},
        {"username": "physio", "role": "physiotherapist", "patient_id": None},
    ]
    assert "argon2" not in text


def test_user_passwd_ends_the_old_sessions(
    served: tuple[Any, Clock], db: str, capsys: pytest.CaptureFixture[str], monkeypatch: Any
) -> None:
    app, _ = served
    old = browser(app, "198.51.100.1")
    assert post_login(old, PHYSIO).status_code == 200
    assert old.get("/api/me").status_code == 200
    argv = ["user", "passwd", "physio", "--db", db]
    assert cli(argv, monkeypatch, "a-new-password-1\n") == 0
    assert capsys.readouterr().out.strip() == (
        "changed the password of 'physio' (1 web session(s) ended)"
    )
    assert old.get("/api/me").status_code == 401
    c = browser(app, "198.51.100.2")
    assert post_login(c, PHYSIO).status_code == 401
    new = {"username": "physio", "password": "a-new-password-1"}
    assert post_login(c, new).status_code == 200
    # The same rules as `user add`; nothing changes on a refusal.
    assert cli(argv, monkeypatch, "short\n") == 2
    assert "at least 10 characters" in error_line(capsys)
    assert post_login(browser(app, "198.51.100.3"), new).status_code == 200


def test_user_remove_ends_the_sessions_and_keeps_a_physiotherapist(
    served: tuple[Any, Clock], db: str, capsys: pytest.CaptureFixture[str], monkeypatch: Any
) -> None:
    app, _ = served
    ada = browser(app, "198.51.100.1")
    assert post_login(ada, ADA).status_code == 200
    assert post_login(ada, {"username": "ada", "password": "a-wrong-one"}).status_code == 401
    assert cli(["user", "remove", "ada", "--db", db], monkeypatch) == 0
    assert "removed patient 'ada' (1 web session(s) ended)" in capsys.readouterr().out
    assert ada.get("/api/me").status_code == 401
    assert post_login(browser(app, "198.51.100.2"), ADA).status_code == 401
    con = sqlite3.connect(db)
    left = con.execute("SELECT COUNT(*) FROM users WHERE username = 'ada'").fetchone()[0]
    con.close()
    assert left == 0 and not [k for k, _ in rows(db) if k.startswith("acct:2@")]
    # The last physiotherapist stays (nobody could add patients or start anything).
    assert cli(["user", "remove", "physio", "--db", db], monkeypatch) == 2
    assert "last physiotherapist" in error_line(capsys)
    assert post_login(browser(app, "198.51.100.3"), PHYSIO).status_code == 200
    add = ["user", "add", "maria", "--role", "physiotherapist", "--db", db]
    assert cli(add, monkeypatch, "marias-password\n") == 0
    assert cli(["user", "remove", "physio", "--db", db], monkeypatch) == 0


def test_user_link_moves_a_patient_account(
    served: tuple[Any, Clock], db: str, capsys: pytest.CaptureFixture[str], monkeypatch: Any
) -> None:
    app, _ = served
    before = browser(app, "198.51.100.1")
    assert post_login(before, ADA).status_code == 200
    assert before.get("/api/patients/2").status_code == 403
    assert cli(["user", "link", "ada", "--patient-id", "2", "--db", db], monkeypatch) == 0
    assert capsys.readouterr().out.strip() == ("linked 'ada' to patient 2 (1 web session(s) ended)")
    assert before.get("/api/me").status_code == 401
    after = browser(app, "198.51.100.2")
    assert post_login(after, ADA).json()["patient_id"] == 2
    assert after.get("/api/patients/2").status_code == 200
    assert after.get("/api/patients/1").status_code == 403


BAD = [
    (["user", "list", "--db", "{missing}"], "", "is no database"),
    (["user", "list", "--db", "{text}"], "", "is not an SQLite database"),
    (["user", "remove", "nobody", "--db", "{db}"], "", "no user 'nobody'"),
    (["user", "remove", "physio", "--db", "{missing}"], "", "is no database"),
    (["user", "passwd", "nobody", "--db", "{db}"], "a-long-password\n", "no user 'nobody'"),
    (["user", "passwd", "ada", "--db", "{db}"], "", "at least 10 characters"),
    (["user", "passwd", "ada", "--db", "{db}"], "pass\tword-with-tab\n", "printable"),
    (["user", "passwd", "ada", "--password", "x", "--db", "{db}"], "", "unrecognized arguments"),
    (["user", "link", "ada", "--db", "{db}"], "", "--patient-id"),
    (["user", "link", "ada", "--patient-id", "99", "--db", "{db}"], "", "no patient 99"),
    (["user", "link", "ada", "--patient-id", "0", "--db", "{db}"], "", "--patient-id"),
    (["user", "link", "physio", "--patient-id", "1", "--db", "{db}"], "", "only patient"),
    (["user", "link", "nobody", "--patient-id", "1", "--db", "{db}"], "", "no user"),
    (["serve", "--trusted-proxy", "*", "--db", "{db}"], "", "--trusted-proxy must be"),
    (["serve", "--trusted-proxy", "proxy.local", "--db", "{db}"], "", "--trusted-proxy must"),
    (["serve", "--ssl-certfile", "{text}", "--db", "{db}"], "", "go together"),
    (
        ["serve", "--ssl-certfile", "{missing}", "--ssl-keyfile", "{text}", "--db", "{db}"],
        "",
        "is not a file",
    ),
    (
        ["serve", "--ssl-certfile", "{text}", "--ssl-keyfile", "{text}", "--db", "{db}"],
        "",
        "cannot load them",
    ),
]


@pytest.mark.parametrize(("argv", "stdin", "says"), BAD, ids=[" ".join(a[:3]) + f"-{i}"
                         for i, (a, _, _) in enumerate(BAD)])  # fmt: skip
def test_bad_user_input_is_one_line_and_exit_2(
    argv: list[str], stdin: str, says: str, db: str, tmp_path: Path,
    capsys: pytest.CaptureFixture[str], monkeypatch: Any,
) -> None:  # fmt: skip
    text = tmp_path / "notes.txt"
    text.write_text("not a database\n")
    files = {"db": db, "missing": str(tmp_path / "missing.db"), "text": str(text)}
    before = accounts(db)
    assert cli([a.format(**files) for a in argv], monkeypatch, stdin) == 2
    assert says in error_line(capsys)
    assert not (tmp_path / "missing.db").exists()  # nothing created
    assert accounts(db) == before  # nothing changed
    assert text.read_text() == "not a database\n"


def accounts(db: str) -> list[tuple[Any, ...]]:
    con = sqlite3.connect(db)
    try:
        return list(con.execute("SELECT * FROM users ORDER BY id"))
    finally:
        con.close()


class SlowHasher(SpyHasher):
    """Verifications that wait for each other (up to 2 s): tries made at once stay in flight
    together, as on a loaded server."""

    def __init__(self, together: int) -> None:
        super().__init__()
        self.together = together
        self.cond = threading.Condition()

    def verify(self, stored: str, password: str) -> bool:
        with self.cond:
            self.verified.append(stored)
            self.cond.notify_all()
            self.cond.wait_for(lambda: len(self.verified) >= self.together, timeout=2.0)
        return bool(self.real.verify(stored, password))


def test_a_burst_of_simultaneous_tries_gets_no_more_through(
    served: tuple[Any, Clock], monkeypatch: pytest.MonkeyPatch
) -> None:
    app, _ = served
    n = 12
    slow = SlowHasher(together=n)
    monkeypatch.setattr(_auth, "_hasher", slow)
    # All at once from one address: a check that counted only finished failures would let
    # every one of them through to a verification.
    with ThreadPoolExecutor(n) as pool:
        codes = list(pool.map(lambda _: post_login(browser(app, "198.51.100.1"), WRONG).status_code,
                              range(n)))  # fmt: skip
    assert sorted(codes) == [401] * _auth.ADDR_FREE + [429] * (n - _auth.ADDR_FREE), codes
    assert len(slow.verified) == _auth.ADDR_FREE
