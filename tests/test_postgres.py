"""The store and the web interface on PostgreSQL: the same SQLAlchemy code as on SQLite.

``scripts/test`` starts the server and sets ``IMRAC_TEST_POSTGRES_URL``; each test gets a fresh
database of its own."""

from __future__ import annotations

import os
import secrets
import time
from collections.abc import Iterator

import numpy as np
import pytest
import sqlalchemy as sa
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session

from imrac.runtime.loop import Sample
from imrac.store import SessionRecorder, engine_for, list_sessions, load_session
from imrac.web import create_app, hash_password
from imrac.web._models import User

from .conftest import require

pytestmark = pytest.mark.postgres

BASE = os.environ.get("IMRAC_TEST_POSTGRES_URL", "")


@pytest.fixture
def pg_url() -> Iterator[str]:
    require(
        bool(BASE),
        "PostgreSQL",
        "IMRAC_TEST_POSTGRES_URL is not set (scripts/test starts a server and sets it)",
    )
    name = f"imrac_t_{secrets.token_hex(4)}"
    admin = sa.create_engine(BASE, isolation_level="AUTOCOMMIT")
    with admin.connect() as c:
        c.execute(sa.text(f'CREATE DATABASE "{name}"'))
    url = BASE.rsplit("/", 1)[0] + "/" + name
    try:
        yield url
    finally:
        with admin.connect() as c:
            c.execute(sa.text(f'DROP DATABASE "{name}" WITH (FORCE)'))
        admin.dispose()


def test_store_round_trip_on_postgres(pg_url: str) -> None:
    rec = SessionRecorder(pg_url, {"device": "virtual", "controller": "pd", "rate_hz": 1000.0})
    z = np.zeros(4)
    for k in range(300):
        q = np.array([0.001 * k, 0.0, 0.0, float("nan") if k == 7 else 0.0])
        rec.append(
            Sample(k, k * 1e-3, z, q, z, z, (1, 2, 3, 4), (0, 1, 0, 1), np.array([1.5]), 0, 0)
        )
    rec.event(0.1, "fault", "test fault")
    rec.set_gain_names(["g"])
    rec.close("fault", {"samples": 300})
    rows = list_sessions(pg_url)
    assert rows[-1]["samples"] == 300 and rows[-1]["final_state"] == "fault"
    data = load_session(pg_url, rows[-1]["id"])
    col = data["columns"].index("measured_left_hip_rad")
    assert data["rows"][100][col] == pytest.approx(0.1)
    assert data["rows"][7][data["columns"].index("measured_right_knee_rad")] is None
    assert data["columns"][-3] == "gain_g" and data["events"][0]["cause"] == "test fault"
    engine = engine_for(pg_url)
    assert engine.dialect.name == "postgresql"
    engine.dispose()


def test_web_session_on_postgres(pg_url: str) -> None:
    engine = engine_for(pg_url)
    with Session(engine) as s:
        s.add(User(username="pt", password_hash=hash_password("pg-password-1"),
                   role="physiotherapist"))  # fmt: skip
        s.commit()
    engine.dispose()
    with TestClient(create_app(pg_url)) as c:
        tok = c.post("/api/login", json={"username": "pt", "password": "pg-password-1"}).json()[
            "csrf"
        ]
        h = {"X-CSRF-Token": tok}
        pid = c.post("/api/patients", headers=h, json={
            "name": "P", "body_mass_kg": 70, "thigh_length_m": 0.45, "shank_length_m": 0.43,
            "record_number": f"PG-{time.time_ns()}", "date_of_birth": "1980-05-01",
        }).json()["id"]  # fmt: skip
        assert c.post("/api/sessions", headers=h, json={"patient_id": pid, "duration_s": 0.5}
                      ).status_code == 201  # fmt: skip
        t0 = time.monotonic()
        while c.get("/api/sessions/live").json()["running"]:
            assert time.monotonic() - t0 < 30
            time.sleep(0.05)
        hist = c.get(f"/api/sessions?patient_id={pid}").json()
        assert hist and hist[0]["final_state"] == "completed" and hist[0]["samples"] == 500
