"""The clinic's controller designs: stored per patient, shown with their provenance, applied
to a session (issue 13)."""

from __future__ import annotations

import json
import sqlite3
import time
from collections.abc import Iterator

import pytest
from fastapi.testclient import TestClient

from imrac.experiments import ControllerSpec, DesignSettings, design_controller
from imrac.plants import preset_family
from imrac.web import create_app

from .test_web import db, login  # noqa: F401  (the shared store fixture)

SMALL = DesignSettings(particles=8, iterations=4, n_perturbed=1, adapt_duration_s=2.0)


@pytest.fixture(scope="module")
def spec() -> ControllerSpec:
    return design_controller(preset_family("amiri2023"), SMALL).spec


@pytest.fixture
def physio(db: str) -> Iterator[tuple[TestClient, str]]:  # noqa: F811
    with TestClient(create_app(db)) as c:
        yield c, login(c, "physio", "physio-secret")


def test_upload_list_and_download(physio: tuple[TestClient, str], spec: ControllerSpec) -> None:
    c, csrf = physio
    h = {"X-CSRF-Token": csrf}
    r = c.post("/api/patients/1/designs/upload", json={"controller": spec.to_dict(),
                                                       "name": "lab"}, headers=h)  # fmt: skip
    assert r.status_code == 201, r.text
    listed = c.get("/api/patients/1/designs").json()
    assert len(listed) == 1
    d = listed[0]
    assert d["name"] == "lab" and d["law"] == "mit-pd-2023"
    assert d["joints"]["hip"]["gains"] == spec.joints["hip"].gains
    assert d["provenance"]["method"] == "pso" and d["provenance"]["seed"] == 0
    assert d["joints"]["knee"]["pole_radius"] <= 0.99
    # The file comes back exactly as stored.
    f = c.get(f"/api/designs/{d['id']}/file")
    assert ControllerSpec.from_json(f.text) == spec
    # Another patient's list does not show it.
    assert c.get("/api/patients/2/designs").json() == []


def test_a_corrupt_or_foreign_file_is_refused(physio: tuple[TestClient, str],
                                              spec: ControllerSpec) -> None:  # fmt: skip
    c, csrf = physio
    bad = spec.to_dict()
    bad["joints"]["hip"]["gains"]["K"] = 1e9
    r = c.post("/api/patients/1/designs/upload", json={"controller": bad},
               headers={"X-CSRF-Token": csrf})  # fmt: skip
    assert r.status_code == 422 and "controller file" in r.json()["detail"]
    bad = {**spec.to_dict(), "version": 7}
    r = c.post("/api/patients/1/designs/upload", json={"controller": bad},
               headers={"X-CSRF-Token": csrf})  # fmt: skip
    assert r.status_code == 422 and "version 7" in r.json()["detail"]
    assert c.get("/api/patients/1/designs").json() == []


def test_patients_cannot_add_designs(db: str, spec: ControllerSpec) -> None:  # noqa: F811
    with TestClient(create_app(db)) as c:
        csrf = login(c, "ada", "ada-secret-1")
        r = c.post("/api/patients/1/designs/upload", json={"controller": spec.to_dict()},
                   headers={"X-CSRF-Token": csrf})  # fmt: skip
        assert r.status_code == 403
        assert c.get("/api/patients/1/designs").status_code == 200
        assert c.get("/api/patients/2/designs").status_code == 403


def test_a_session_applies_the_design(physio: tuple[TestClient, str], spec: ControllerSpec,
                                      db: str) -> None:  # noqa: F811  # fmt: skip
    c, csrf = physio
    h = {"X-CSRF-Token": csrf}
    d = c.post("/api/patients/1/designs/upload", json={"controller": spec.to_dict()},
               headers=h).json()  # fmt: skip

    # A design belongs to its patient: not applicable to another one.
    def start(patient: int, controller: str) -> object:
        body = {"patient_id": patient, "controller": controller, "design_id": d["id"],
                "duration_s": 0.3}  # fmt: skip
        return c.post("/api/sessions", json=body, headers=h)

    assert start(2, "imrac").status_code == 422
    assert start(1, "imrac-zn").status_code == 422
    r = start(1, "imrac")
    assert r.status_code == 201, r.text
    deadline = time.monotonic() + 120
    while c.get("/api/sessions/live").json()["running"]:
        assert time.monotonic() < deadline
        time.sleep(0.1)
    con = sqlite3.connect(db)
    settings = json.loads(con.execute("SELECT settings FROM sessions").fetchone()[0])
    assert settings["initial_gains"]["hip"] == spec.joints["hip"].gains
    assert ControllerSpec.from_dict(settings["controller_spec"]) == spec


def test_design_job_stores_a_design(physio: tuple[TestClient, str]) -> None:
    c, csrf = physio
    r = c.post("/api/patients/1/designs", json={"seed": 3, "name": "for Ada"},
               headers={"X-CSRF-Token": csrf})  # fmt: skip
    assert r.status_code == 202
    job = r.json()["job_id"]
    deadline = time.monotonic() + 600
    while (j := c.get(f"/api/jobs/{job}").json())["status"] == "running":
        assert time.monotonic() < deadline
        time.sleep(0.5)
    assert j["status"] == "done", j
    listed = c.get("/api/patients/1/designs").json()
    assert [d["name"] for d in listed] == ["for Ada"]
    assert listed[0]["provenance"]["seed"] == 3
    # Designed for Ada's body (62 kg, thigh 0.44 m, shank 0.42 m), not the family's leg.
    from imrac.experiments import models_digest
    from imrac.plants import preset_family

    made_for = listed[0]["provenance"]["body"]
    assert made_for == {"patient_id": 1, "body_mass_kg": 62.0, "thigh_length_m": 0.44,
                        "shank_length_m": 0.42, "family": "amiri2023"}  # fmt: skip
    assert listed[0]["models_digest"] != models_digest(preset_family("amiri2023"))
    assert listed[0]["compared"] is None  # the first one has nothing to compare with
    # Applied to a session: the models in use are Ada's.
    h = {"X-CSRF-Token": csrf}
    r = c.post("/api/sessions", json={"patient_id": 1, "controller": "imrac", "duration_s": 0.2,
                                      "design_id": listed[0]["id"]}, headers=h)  # fmt: skip
    assert r.status_code == 201, r.text
    deadline = time.monotonic() + 120
    while c.get("/api/sessions/live").json()["running"]:
        assert time.monotonic() < deadline
        time.sleep(0.1)
    assert c.get("/api/sessions/live").json()["outcome"] == "completed"
    # A second design is compared with the first, gain by gain.
    up = c.post(
        "/api/patients/1/designs/upload",
        json={
            "controller": json.loads(c.get(f"/api/designs/{listed[0]['id']}/file").text),
            "name": "copy",
        },
        headers=h,
    )
    assert up.status_code == 201, up.text
    two = c.get("/api/patients/1/designs").json()
    cmp = two[1]["compared"]
    assert cmp["previous_id"] == listed[0]["id"] and cmp["same_law"] is True
    assert all(v == 0.0 for j in cmp["joints"].values() for v in j["gains"].values())
    # Once the record changes (a new body mass), the design no longer fits the body.
    record = c.get("/api/patients/1").json()
    edited = {k: v for k, v in record.items() if k not in ("id", "archived")}
    assert c.put("/api/patients/1", json={**edited, "body_mass_kg": 80.0},
                 headers=h).status_code == 200  # fmt: skip
    r = c.post("/api/sessions", json={"patient_id": 1, "controller": "imrac", "duration_s": 0.2,
                                      "design_id": listed[0]["id"]}, headers=h)  # fmt: skip
    assert r.status_code == 422 and "record has changed" in r.json()["detail"], r.text
