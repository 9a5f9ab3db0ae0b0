"""The clinician and patient interface: a FastAPI application over the runtime and the store.

Security: accounts with argon2id password hashes, roles ``physiotherapist`` and ``patient``; a
login gives a random session token in an HttpOnly, SameSite=Strict cookie (``Secure`` over
HTTPS, or always if asked) and a CSRF token that every state-changing request must echo in
``X-CSRF-Token``; failed logins are throttled per client address and per account
(:mod:`imrac.web._auth`); every response carries a content security policy and the other
security headers; a patient sees only their own record and sessions and can start nothing;
every motor-control endpoint requires the physiotherapist role.  A session whose walk would
leave the patient's range of motion is refused before anything moves.
"""

import contextlib
import dataclasses
import datetime
import math
import re
import secrets
import threading
import time
from collections.abc import AsyncIterator, Iterator, Mapping
from importlib import resources
from pathlib import Path
from typing import Annotated, Any

from fastapi import Cookie, Depends, FastAPI, Header, HTTPException, Query, Request, Response
from fastapi import Path as PathParam
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, StreamingResponse
from pydantic import BaseModel, ConfigDict, Field
from sqlalchemy import Engine, delete, select
from sqlalchemy.orm import Session, sessionmaker

from ..store import StoreError, engine_for, list_sessions, load_session, write_session
from ._auth import LoginThrottle, SecurityHeaders, address_key
from ._history import PLAIN_OUTCOME, summarize
from ._jobs import Jobs, campaign_job, design_job, tune_job
from ._live import LiveSession
from ._models import Design, Patient, User, WebSession

__all__ = ["DEFAULT_DEVICES", "check_devices", "create_app"]

ROLES = ("physiotherapist", "patient")
SESSION_TTL_S = 8 * 3600
COOKIE = "imrac_session"
DEVICE_NAME = r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,39}$"
DEFAULT_DEVICES = {"virtual": "virtual"}
RECORD_NUMBER = r"^[A-Za-z0-9][A-Za-z0-9/._-]*$"
STREAM_S = 20.0  # a live stream's length; the browser reconnects where it left off
ESTOP_TRUST_S = 30.0
"""How long the e-stop trusts a login the store confirmed, without asking it again.

Every other request, and every reconnect of an open page's live stream (at least one each
:data:`STREAM_S`), confirms its login in the store; the e-stop takes that answer rather than
pay for two key lookups of its own (2-4 ms of CPU beside ``stress-ng --cpu 2``, of its
51 ms budget).  A login ended in this server (log out, expiry) is refused at once; one
removed behind its back (``imrac user remove`` or ``passwd`` from another process) can still
stop the exoskeleton, and only stop it, for up to this long."""
_PENDING = object()


class _Body(BaseModel):
    """Every request body: NaN and Infinity are not numbers a clinic enters (a 422, never a
    500 from arithmetic on them)."""

    model_config = ConfigDict(allow_inf_nan=False)


# A record number as the store's INTEGER key holds it: a larger one is a 422, not an overflow.
Id = Annotated[int, PathParam(ge=1, le=2**63 - 1)]


class LoginIn(_Body):
    username: str = Field(min_length=1, max_length=100)
    password: str = Field(min_length=1, max_length=200)


class PatientIn(_Body):
    name: str = Field(min_length=1, max_length=200)
    # The clinic's record number (unique: two patients may share a name, never this) and the
    # date of birth, which tell namesakes apart on the page.
    record_number: str = Field(
        min_length=1, max_length=40, pattern=r"^[A-Za-z0-9][A-Za-z0-9/._-]*$"
    )
    date_of_birth: datetime.date
    body_mass_kg: float = Field(gt=10, lt=300)
    thigh_length_m: float = Field(gt=0.2, lt=0.8)
    shank_length_m: float = Field(gt=0.2, lt=0.8)
    hip_min_deg: float = Field(default=-20.0, ge=-45, le=0)
    hip_max_deg: float = Field(default=100.0, ge=10, le=130)
    knee_min_deg: float = Field(default=-5.0, ge=-10, le=10)
    knee_max_deg: float = Field(default=120.0, ge=20, le=150)
    notes: str = Field(default="", max_length=5000)


class TuneIn(_Body):
    plant: str = Field(default="amiri2023:hip", max_length=100)
    method: str = Field(default="pso", pattern="^(zn|relay|ga|pso|de)$")
    controller: str = Field(default="pd", pattern="^(pd|pid)$")
    saturate: bool = False
    seed: int = Field(default=0, ge=0)


class CampaignIn(_Body):
    family: str = Field(default="amiri2023", pattern="^amiri20(19|23)$")
    n_plants: int = Field(default=100, ge=1, le=2000)
    perturb: float = Field(default=0.2, ge=0.0, lt=1.0)
    duration_s: float = Field(default=10.0, gt=0, le=78.0)
    target: str = Field(default="coefficients", pattern="^(coefficients|physical)$")
    seed: int = Field(default=0, ge=0)


class DesignIn(_Body):
    family: str = Field(default="amiri2023", pattern="^amiri20(19|23)$")
    amplitude_pct: float = Field(default=50.0, ge=5.0, le=100.0)
    stride_s: float = Field(default=2.5, ge=1.0, le=6.0)
    method: str = Field(default="pso", pattern="^(pso|ga|de)$")
    seed: int = Field(default=0, ge=0, le=2**31)
    name: str = Field(default="", max_length=200)


class DesignUpload(_Body):
    controller: dict[str, Any]
    name: str = Field(default="", max_length=200)


def design_summary(d: Design) -> dict[str, Any]:
    """A stored design as the page shows it: gains, where they come from, their figures."""
    import json

    spec = json.loads(d.spec)
    prov = spec.get("provenance", {})
    fig = prov.get("figures", {})
    joints = {}
    for j, js in spec["joints"].items():
        f = fig.get("joints", {}).get(j, {})
        joints[j] = {
            "gains": js["gains"], "rates": js.get("rates", {}),
            "pole_radius": f.get("pole_radius"), "gain_margin_db": f.get("gain_margin_db"),
            "phase_margin_deg": f.get("phase_margin_deg"),
        }  # fmt: skip
    rates = fig.get("rates", {})
    return {
        "id": d.id, "patient_id": d.patient_id, "created_at": d.created_at,
        "name": d.name or spec.get("name", ""), "law": spec["law"], "rate_hz": spec["rate_hz"],
        "models_digest": d.models_digest, "joints": joints,
        "provenance": {
            "method": prov.get("method"), "seed": prov.get("seed"), "date": prov.get("date"),
            "imrac_version": prov.get("imrac_version"), "objective": prov.get("objective"),
            "adaptation_c": rates.get("chosen_c"),
            "adaptation_helps": rates.get("adaptation_helps"),
            "body": prov.get("body"),
        },
    }  # fmt: skip


class SessionIn(_Body):
    patient_id: int = Field(ge=1, le=2**63 - 1)
    controller: str = Field(
        default="imrac-zn", pattern="^(imrac|imrac-zn|imrac-paper|mrac|pd|pid)$"
    )
    speed_class: str = Field(default="Free", max_length=20)
    stride_s: float = Field(default=2.5, ge=1.0, le=6.0)
    amplitude_pct: float = Field(default=50.0, ge=0.0, le=100.0)
    duration_s: float | None = Field(default=10.0, gt=0, le=3600)
    strides: int | None = Field(default=None, ge=1, le=2000)
    # The name of a device configured on the server (``imrac serve --device NAME=SPEC``),
    # never a device specification: the page must not make the server open a path or a host.
    device: str = Field(default="virtual", pattern=DEVICE_NAME)
    family: str = Field(default="amiri2023", pattern="^amiri20(19|23)$")
    design_id: int | None = Field(default=None, ge=1, le=2**31)


def check_devices(devices: Mapping[str, str]) -> dict[str, str]:
    """The server's devices ``{name: spec}``, checked: names of 1-40 letters, digits, ``_.-``
    and specifications :func:`~imrac.hw.parse_device_spec` accepts (``ValueError`` naming the
    one that is not)."""
    from ..hw import DeviceSpecError, parse_device_spec

    if not devices:
        raise ValueError("no device configured")
    out = {}
    for name, spec in devices.items():
        if not isinstance(name, str) or re.fullmatch(DEVICE_NAME, name) is None:
            raise ValueError(f"device name {name!r}: 1-40 letters, digits, '_', '.', '-'")
        try:
            parse_device_spec(spec)
        except DeviceSpecError as exc:
            raise ValueError(str(exc)) from None
        out[name] = spec
    return out


def create_app(
    db: str = "imrac.db",
    *,
    rate_hz: float = 1000.0,
    devices: Mapping[str, str] | None = None,
    secure_cookies: bool = False,
) -> FastAPI:
    """The ASGI application over the store ``db`` (SQLite path or database URL).

    ``devices`` maps the names the page may choose to device specifications (default: one
    simulated exoskeleton, ``{"virtual": "virtual"}``); the page never names a port or host.
    ``secure_cookies`` marks the session cookie ``Secure`` on every login, not only on those
    that arrive over HTTPS (behind a proxy that terminates TLS but is not trusted with
    forwarded headers).
    """
    device_specs = check_devices(DEFAULT_DEVICES if devices is None else devices)
    engine: Engine = engine_for(db)
    make_session = sessionmaker(engine, expire_on_commit=False)

    @contextlib.asynccontextmanager
    async def lifespan(_app: FastAPI) -> AsyncIterator[None]:
        yield
        jobs.close()
        # Close the pooled connections (PostgreSQL drivers complain about leaked ones).
        engine.dispose()

    app = FastAPI(title="imrac", version="0.1.0", lifespan=lifespan,
                  description="Clinician and patient interface of imrac")  # fmt: skip
    # Outermost, outside Starlette's own error middleware: a 500 carries the headers too.
    build_stack = app.build_middleware_stack
    app.build_middleware_stack = lambda: SecurityHeaders(build_stack())  # type: ignore[method-assign]
    throttle = LoginThrottle()
    app.state.login_throttle = throttle  # the tests move its clock

    @app.exception_handler(RequestValidationError)
    async def invalid_request(_request: Request, exc: RequestValidationError) -> JSONResponse:
        # FastAPI's own answer echoes the input back, and a NaN or Infinity in it cannot be
        # written as JSON (a 500): say what is wrong and where, without the value.
        errors = [{"loc": [str(x) for x in e.get("loc", ())], "msg": str(e.get("msg", "")),
                   "type": str(e.get("type", ""))} for e in exc.errors()]  # fmt: skip
        return JSONResponse(status_code=422, content={"detail": errors})

    live: dict[str, LiveSession | None] = {"current": None}
    jobs = Jobs()
    lock = threading.Lock()
    static = Path(str(resources.files("imrac.web") / "static"))

    def dbs() -> Iterator[Session]:
        with make_session() as s:
            yield s

    DB = Annotated[Session, Depends(dbs)]

    # Logins the store confirmed: token -> (when, account, CSRF token, expiry); read by the
    # e-stop alone (ESTOP_TRUST_S).  Plain dict operations: atomic under the GIL.
    confirmed: dict[str, tuple[float, User, str, float]] = {}

    def logged_in(s: Session, token: str | None) -> tuple[User, WebSession]:
        """The account of a session cookie (401 if none, expired or unknown)."""
        if not token:
            raise HTTPException(401, "not logged in")
        ws = s.get(WebSession, token)
        if ws is None or ws.expires_at < time.time():
            confirmed.pop(token, None)
            raise HTTPException(401, "session expired: log in again")
        user = s.get(User, ws.user_id)
        if user is None:
            confirmed.pop(token, None)
            raise HTTPException(401, "unknown account")
        confirm(user, ws)
        return user, ws

    def confirm(user: User, ws: WebSession) -> None:
        now = time.monotonic()
        if ws.token not in confirmed:  # a new entry: forget those no request has confirmed
            # list() copies in one step: another request's thread may add an entry meanwhile.
            for k, v in list(confirmed.items()):
                if now - v[0] >= ESTOP_TRUST_S:
                    confirmed.pop(k, None)
        confirmed[ws.token] = (now, user, ws.csrf, ws.expires_at)

    def checked_csrf(ws: WebSession | str, token: str | None) -> None:
        expected = ws if isinstance(ws, str) else ws.csrf
        if not token or not secrets.compare_digest(token, expected):
            raise HTTPException(403, "missing or wrong CSRF token")

    def estop_user(token: str | None, csrf_token: str | None) -> User:
        """Who presses the e-stop: a login confirmed within ``ESTOP_TRUST_S``, else the
        store asked (on the event loop: the lookups block it for under a millisecond)."""
        hit = confirmed.get(token) if token else None
        if (hit is not None and time.monotonic() - hit[0] < ESTOP_TRUST_S
                and hit[3] >= time.time()):  # fmt: skip
            checked_csrf(hit[2], csrf_token)
            return hit[1]
        with make_session() as s:
            user, ws = logged_in(s, token)
            checked_csrf(ws, csrf_token)
        return user

    def current_user(
        s: DB, imrac_session: Annotated[str | None, Cookie()] = None
    ) -> tuple[User, WebSession]:
        return logged_in(s, imrac_session)

    Auth = Annotated[tuple[User, WebSession], Depends(current_user)]

    def csrf(auth: Auth, x_csrf_token: Annotated[str | None, Header()] = None) -> User:
        checked_csrf(auth[1], x_csrf_token)
        return auth[0]

    Mutating = Annotated[User, Depends(csrf)]

    def physio(user: User) -> User:
        if user.role != "physiotherapist":
            raise HTTPException(403, "physiotherapists only")
        return user

    def visible_patient(s: Session, user: User, patient_id: int) -> Patient:
        if user.role == "patient" and user.patient_id != patient_id:
            raise HTTPException(403, "patients see only their own record")
        p = s.get(Patient, patient_id)
        if p is None:
            raise HTTPException(404, f"no patient {patient_id}")
        return p

    # ------------------------------------------------------------------ pages

    @app.get("/", response_class=HTMLResponse, include_in_schema=False)
    def index() -> FileResponse:
        return FileResponse(static / "index.html")

    @app.get("/static/{name}", include_in_schema=False)
    def static_file(name: str) -> FileResponse:
        path = static / name
        if "/" in name or not path.is_file():
            raise HTTPException(404, "not found")
        return FileResponse(path)

    # ------------------------------------------------------------------- auth

    @app.post("/api/login")
    def login(body: LoginIn, request: Request, response: Response, s: DB) -> Any:
        # The client address is the connection's, or what a proxy trusted by `imrac serve
        # --trusted-proxy` forwarded (uvicorn rewrites it; nothing here reads the headers).
        addr = address_key(request.client.host if request.client else "?")
        user = s.scalar(select(User).where(User.username == body.username))
        wait, pending = throttle.begin(s, addr, user)
        if wait:
            return JSONResponse(
                status_code=429, headers={"Retry-After": str(wait)},
                content={"detail": f"too many failed logins: try again in {wait} s"},
            )  # fmt: skip
        if not throttle.verify(user, body.password) or user is None:
            raise HTTPException(401, "wrong user name or password")  # counted by begin
        throttle.succeeded(s, addr, user, pending)
        ws = WebSession(
            token=secrets.token_urlsafe(32), user_id=user.id, csrf=secrets.token_urlsafe(32),
            expires_at=time.time() + SESSION_TTL_S,
        )  # fmt: skip
        s.add(ws)
        s.commit()
        confirm(user, ws)
        # Secure over HTTPS: the scheme is the connection's, or a trusted proxy's
        # X-Forwarded-Proto (uvicorn's proxy headers, only with --trusted-proxy).
        secure = secure_cookies or request.url.scheme == "https"
        response.set_cookie(COOKIE, ws.token, httponly=True, samesite="strict", secure=secure,
                            max_age=SESSION_TTL_S, path="/")  # fmt: skip
        return {"username": user.username, "role": user.role, "patient_id": user.patient_id,
                "csrf": ws.csrf}  # fmt: skip

    @app.post("/api/logout")
    def logout(user: Mutating, auth: Auth, request: Request, response: Response, s: DB
               ) -> dict[str, str]:  # fmt: skip
        s.execute(delete(WebSession).where(WebSession.token == auth[1].token))
        s.commit()
        confirmed.pop(auth[1].token, None)
        response.delete_cookie(COOKIE, path="/", httponly=True, samesite="strict",
                               secure=secure_cookies or request.url.scheme == "https")  # fmt: skip
        return {"status": "logged out"}

    @app.get("/api/me")
    def me(auth: Auth) -> dict[str, Any]:
        user, ws = auth
        return {"username": user.username, "role": user.role, "patient_id": user.patient_id,
                "csrf": ws.csrf}  # fmt: skip

    # --------------------------------------------------------------- patients

    def patient_view(p: Patient, user: User) -> dict[str, Any]:
        out = p.to_dict()
        if user.role == "patient":
            out.pop("notes")  # the clinical notes are the physiotherapists'
        return out

    def unique_record_number(s: Session, number: str, patient_id: int | None) -> None:
        other = s.scalar(select(Patient).where(Patient.record_number == number))
        if other is not None and other.id != patient_id:
            raise HTTPException(409, f"record number {number} is patient {other.id}'s")

    def patient_fields(body: PatientIn) -> dict[str, Any]:
        return {**body.model_dump(), "date_of_birth": body.date_of_birth.isoformat()}

    @app.get("/api/patients")
    def patients(auth: Auth, s: DB, archived: bool = False) -> list[dict[str, Any]]:
        user = auth[0]
        if user.role == "patient":
            if user.patient_id is None:
                return []
            return [patient_view(visible_patient(s, user, user.patient_id), user)]
        q = select(Patient).order_by(Patient.id)
        if not archived:
            q = q.where(Patient.archived.is_(False))
        return [p.to_dict() for p in s.scalars(q)]

    @app.post("/api/patients", status_code=201)
    def create_patient(body: PatientIn, user: Mutating, s: DB) -> dict[str, Any]:
        physio(user)
        _check_rom(body)
        unique_record_number(s, body.record_number, None)
        p = Patient(**patient_fields(body))
        s.add(p)
        s.commit()
        return p.to_dict()

    @app.get("/api/patients/{patient_id}")
    def get_patient(patient_id: Id, auth: Auth, s: DB) -> dict[str, Any]:
        return patient_view(visible_patient(s, auth[0], patient_id), auth[0])

    @app.put("/api/patients/{patient_id}")
    def edit_patient(patient_id: Id, body: PatientIn, user: Mutating, s: DB) -> dict[str, Any]:
        physio(user)
        _check_rom(body)
        p = visible_patient(s, user, patient_id)
        unique_record_number(s, body.record_number, p.id)
        for k, v in patient_fields(body).items():
            setattr(p, k, v)
        s.commit()
        return p.to_dict()

    def set_archived(patient_id: int, user: User, s: Session, on: bool) -> dict[str, Any]:
        physio(user)
        p = visible_patient(s, user, patient_id)
        cur = live["current"]
        if on and cur is not None and cur.running and cur.patient_id == p.id:
            raise HTTPException(409, "this patient's session is running: stop it first")
        p.archived = on
        s.commit()
        return p.to_dict()

    @app.post("/api/patients/{patient_id}/archive")
    def archive_patient(patient_id: Id, user: Mutating, s: DB) -> dict[str, Any]:
        """Hide a patient from the list (nothing is deleted: :func:`restore_patient` undoes)."""
        return set_archived(patient_id, user, s, True)

    @app.post("/api/patients/{patient_id}/restore")
    def restore_patient(patient_id: Id, user: Mutating, s: DB) -> dict[str, Any]:
        """Undo an archive."""
        return set_archived(patient_id, user, s, False)

    # ---------------------------------------------------------------- designs

    @app.get("/api/patients/{patient_id}/designs")
    def designs(patient_id: Id, auth: Auth, s: DB) -> list[dict[str, Any]]:
        visible_patient(s, auth[0], patient_id)
        q = select(Design).where(Design.patient_id == patient_id).order_by(Design.id)
        out: list[dict[str, Any]] = []
        for d in s.scalars(q):
            row = design_summary(d)
            row["compared"] = compare_designs(row, out[-1]) if out else None
            out.append(row)
        return out

    @app.get("/api/designs/{design_id}/file")
    def design_file(design_id: Id, auth: Auth, s: DB) -> Response:
        d = s.get(Design, design_id)
        if d is None:
            raise HTTPException(404, f"no design {design_id}")
        visible_patient(s, auth[0], d.patient_id)
        return Response(d.spec, media_type="application/json", headers={
            "Content-Disposition": f'attachment; filename="controller-{d.id}.json"'})  # fmt: skip

    def store_design(s: Session, patient_id: int, spec: Any, name: str) -> dict[str, Any]:
        d = Design(patient_id=patient_id, created_at=time.time(), name=name,
                   spec=spec.to_json(), models_digest=spec.digest)  # fmt: skip
        s.add(d)
        s.commit()
        return design_summary(d)

    @app.post("/api/patients/{patient_id}/designs/upload", status_code=201)
    def upload_design(patient_id: Id, body: DesignUpload, user: Mutating, s: DB
                      ) -> dict[str, Any]:  # fmt: skip
        physio(user)
        visible_patient(s, user, patient_id)
        from ..experiments import ControllerSpec, SpecError

        try:
            spec = ControllerSpec.from_dict(body.controller)
        except SpecError as exc:
            raise HTTPException(422, f"controller file: {exc}") from None
        return store_design(s, patient_id, spec, body.name)

    @app.post("/api/patients/{patient_id}/designs", status_code=202)
    def start_design(patient_id: Id, body: DesignIn, user: Mutating, s: DB) -> dict[str, Any]:
        """Design IMRAC for this patient (a background job with progress): the family's
        exoskeleton on this patient's body (:func:`patient_models`), at the session's walk."""
        physio(user)
        p = visible_patient(s, user, patient_id)
        from .. import __version__
        from ..experiments import DesignSettings, GaitExperiment, design_settings

        models, body_record = patient_models(p, body.family)
        cfg = GaitExperiment(family=body.family, dt=1.0 / rate_hz, stride_s=body.stride_s,
                             amplitude=body.amplitude_pct / 100.0, models=models)  # fmt: skip
        settings: DesignSettings = dataclasses.replace(
            design_settings(cfg), method=body.method, seed=body.seed
        )

        def stored(spec: Any) -> dict[str, Any]:
            with make_session() as s2:
                return store_design(s2, patient_id, spec, body.name)

        job_id = jobs.start("design", {**body.model_dump(), "patient_id": patient_id}, None,
                            design_job, (models, settings, __version__, body_record),
                            on_done=stored)  # fmt: skip
        return {"job_id": job_id, "status": "running"}

    # --------------------------------------------------------------- sessions

    from ._live import serve_with_standby

    # While served, a warm session process waits for the next session (docs/web.md, start-up).
    serve_with_standby(app)

    @app.get("/api/devices")
    def list_devices(auth: Auth) -> list[dict[str, Any]]:
        """The devices configured on the server, by name (their specifications stay on it)."""
        physio(auth[0])
        from ..hw import parse_device_spec

        kinds = {n: parse_device_spec(spec)[0] for n, spec in device_specs.items()}
        return [{"name": n, "kind": k, "simulated": k == "virtual"} for n, k in kinds.items()]

    @app.post("/api/sessions", status_code=201)
    def start_session(body: SessionIn, user: Mutating, s: DB) -> dict[str, Any]:
        physio(user)
        p = visible_patient(s, user, body.patient_id)
        if p.archived:
            raise HTTPException(409, "this patient is archived")
        with lock:
            cur = live["current"]
            if cur is not None and cur.running:
                what = "starting" if cur.session_id < 0 else f"session {cur.session_id}"
                raise HTTPException(
                    409, f"a session is {cur.state} ({what}, patient {cur.patient_id}): "
                    "stop it first",
                )  # fmt: skip
            # Current from the moment the start is taken, before its settings are checked
            # (a design may take a moment): a stop or e-stop from then on reaches this
            # session, never the previous one, and a second start is refused.
            ls = LiveSession(p.id)
            previous, live["current"] = cur, ls
        try:
            settings = _checked_settings(body, p, s)
        except BaseException:
            # Refused before anything moved: the previous session is the live view again.
            ls.abandon()
            with lock:
                if live["current"] is ls:
                    live["current"] = previous
            raise
        try:
            ls.start(settings, db)
        except RuntimeError as exc:
            raise HTTPException(422, f"the session could not start: {exc}") from None
        return {"session_id": ls.session_id, "status": ls.state,
                "startup_s": ls.startup_s, "standby": ls.standby}  # fmt: skip

    def _checked_settings(body: SessionIn, p: Patient, s: Session) -> dict[str, Any]:
        design = None
        if body.design_id is not None:
            d = s.get(Design, body.design_id)
            if d is None or d.patient_id != p.id:
                raise HTTPException(422, f"no design {body.design_id} for patient {p.id}")
            if body.controller not in ("imrac", "pd"):
                raise HTTPException(422, "a design is the controller of imrac (or pd: fixed)")
            import json

            design = json.loads(d.spec)
        if body.device not in device_specs:
            raise HTTPException(422, f"unknown device {body.device!r}; this server has: "
                                + ", ".join(device_specs))  # fmt: skip
        settings = _session_settings(body, p, rate_hz, design)  # refused before anything
        settings["device_name"], settings["device"] = body.device, device_specs[body.device]
        return settings

    def _live_or_404() -> LiveSession:
        cur = live["current"]
        if cur is None:
            raise HTTPException(404, "no session has run")
        return cur

    def _controls(user: User) -> LiveSession:
        """The live session, if ``user`` may control it: a physiotherapist any, a patient
        only their own."""
        cur = _live_or_404()
        if user.role == "patient" and user.patient_id != cur.patient_id:
            raise HTTPException(403, "not your session")
        return cur

    @app.post("/api/sessions/live/estop")
    async def emergency_stop(
        imrac_session: Annotated[str | None, Cookie()] = None,
        x_csrf_token: Annotated[str | None, Header()] = None,
    ) -> dict[str, Any]:
        # Physiotherapists may stop any session and patients their own, in every state
        # (a session still starting included); only physiotherapists may start one.
        # On the event loop itself, with no dependency: each of the other endpoints'
        # dependencies and handlers is a trip through the thread pool, which beside
        # `stress-ng --cpu 2` cost the e-stop 8-20 ms of its 51 ms budget
        # (docs/performance.md, "The e-stop's path").
        user = estop_user(imrac_session, x_csrf_token)
        cur = _controls(user)
        cur.emergency_stop(by=f"{user.role} {user.username!r}")
        at = (
            None if cur.loop_t0_monotonic is None or cur.estop_requested_t is None
            else cur.estop_requested_t - cur.loop_t0_monotonic
        )  # fmt: skip
        return {"session_id": cur.session_id, "status": "emergency stop", "state": cur.state,
                "requested_at_s": at, "requested_epoch": cur.estop_requested_epoch,
                "by": cur.estop_by}  # fmt: skip

    @app.post("/api/sessions/live/stop")
    def stop_session(user: Mutating) -> dict[str, Any]:
        cur = _controls(user)
        cur.stop()
        return {"session_id": cur.session_id, "status": "stopping", "state": cur.state}

    def _pause(user: User, on: bool) -> dict[str, Any]:
        cur = _controls(user)
        if cur.state not in ("running", "paused"):
            raise HTTPException(409, f"the session is {cur.state}")
        (cur.paused.set if on else cur.paused.clear)()
        return {"session_id": cur.session_id, "status": cur.state, "state": cur.state}

    @app.post("/api/sessions/live/pause")
    def pause_session(user: Mutating) -> dict[str, Any]:
        return _pause(user, True)

    @app.post("/api/sessions/live/resume")
    def resume_session(user: Mutating) -> dict[str, Any]:
        return _pause(user, False)

    def _visible_live(user: User) -> LiveSession | None:
        """The live session if ``user`` may see it (a patient: their own only)."""
        cur = live["current"]
        if cur is None or (user.role == "patient" and user.patient_id != cur.patient_id):
            return None
        return cur

    def _live_message(cur: LiveSession | None, since: int, user: User) -> dict[str, Any]:
        """The one view of the live session that the poll and the stream both give: its state,
        the feed's samples after ``since`` and, once it has ended, its summary."""
        patient = user.role == "patient"
        if cur is None:
            return {"session_id": None, "patient_id": None, "running": False, "state": "idle",
                    "outcome": None, "final_state": None, "t_s": None, "faults": [],
                    "error": None, "samples": [], "summary": None, "estop": None}  # fmt: skip
        rep = cur.report or {}
        faults = list(rep.get("faults", []))
        error = cur.error
        state, outcome = cur.state, cur.outcome
        if state == "ended" and cur.summary is None and cur.session_id > 0:
            with contextlib.suppress(StoreError):
                found = list_sessions(db, session_id=cur.session_id)
                cur.summary = summarize(found[0]) if found else None
        summary = cur.summary
        if patient:
            plain = PLAIN_OUTCOME.get(outcome or "", "")
            faults = [{"t_s": f.get("t_s"), "cause": plain} for f in faults][:1]
            error = PLAIN_OUTCOME["error"] if error else None
            if summary is not None:
                summary = {**summary, "faults": faults, "status": plain}
        return {
            "session_id": cur.session_id, "patient_id": cur.patient_id, "running": cur.running,
            "state": state, "outcome": outcome, "final_state": rep.get("final_state"),
            "t_s": cur.last_t_s, "faults": faults, "error": error,
            "samples": cur.since(since), "summary": summary, "estop": cur.estop_info(),
        }  # fmt: skip

    @app.get("/api/sessions/live")
    def live_state(
        auth: Auth, since: Annotated[int, Query(ge=0, le=2**63 - 1)] = 0
    ) -> dict[str, Any]:
        cur = _live_or_404()
        user = auth[0]
        if user.role == "patient" and user.patient_id != cur.patient_id:
            raise HTTPException(403, "not your session")
        return _live_message(cur, since, user)

    @app.get("/api/sessions/live/stream")
    def live_stream(
        auth: Auth,
        since: Annotated[int, Query(ge=0, le=2**63 - 1)] = 0,
        after: Annotated[str | None, Query(pattern=r"^[0-9]{0,19}:[0-9]{1,19}$")] = None,
        last_event_id: Annotated[str | None, Header(max_length=60)] = None,
    ) -> StreamingResponse:
        """The live view as server-sent events: one stream per page, whatever session is live
        (``idle`` when none, or another patient's).  Each message's id is
        ``SESSION:SEQ``, the cursor: a reconnecting browser sends it back (``Last-Event-ID``,
        or ``after`` for a new stream the page opens itself) and the stream resumes after
        it, so no sample is sent twice or skipped.  A message comes with each new feed entry
        (one every 40 ms of wall time), on a change of state, or once a second.  A stream
        ends after :data:`STREAM_S`, so a server shutting down never waits on it; its last
        event, ``renew`` (data: the cursor), tells the page to open the next one at once
        (a browser that ignores it reconnects by itself, after ``retry``)."""
        user = auth[0]
        resume_sid, resume_seq = None, since
        for cursor in (after, last_event_id):  # the browser's own reconnection wins
            if cursor:
                sid_s, _, seq_s = cursor.partition(":")
                with contextlib.suppress(ValueError):
                    resume_sid, resume_seq = int(sid_s), max(0, int(seq_s))

        def events() -> Iterator[str]:
            import json

            yield "retry: 200\n\n"
            end = time.monotonic() + STREAM_S
            shown: Any = _PENDING
            seq, sent_at, last_sig = 0, 0.0, None
            while time.monotonic() < end:
                cur = _visible_live(user)
                if cur is not shown:
                    shown = cur
                    resumes = cur is not None and (resume_sid is None or resume_sid
                                                   == cur.session_id)  # fmt: skip
                    seq = resume_seq if resumes else 0
                msg = _live_message(cur, seq, user)
                sig = (msg["session_id"], msg["state"], len(msg["faults"]),
                       msg["summary"] is not None, msg["estop"] is not None)  # fmt: skip
                now = time.monotonic()
                if msg["samples"] or sig != last_sig or now - sent_at >= 1.0:
                    if msg["samples"]:
                        seq = msg["samples"][-1]["seq"]
                    sid = msg["session_id"] if msg["session_id"] is not None else ""
                    yield f"id: {sid}:{seq}\ndata: {json.dumps(msg)}\n\n"
                    sent_at, last_sig = now, sig
                # Wake for the next feed entry (sent as it comes: ~25 a second), a change of
                # state (checked 5 times a second) or the heartbeat.
                if cur is None or not cur.running:
                    time.sleep(0.2)
                else:
                    cur.wait_news(seq, 0.2)
            # Waiting out `retry` and reconnecting cost the live view ~270 ms every STREAM_S
            # beside `stress-ng --cpu 2` (benchmarks/bench_live_view.py); the page opens the
            # next stream on this instead.
            sid = "" if shown is None or shown is _PENDING else shown.session_id
            yield f"event: renew\ndata: {json.dumps({'after': f'{sid}:{seq}'})}\n\n"

        return StreamingResponse(events(), media_type="text/event-stream",
                                 headers={"Cache-Control": "no-store"})  # fmt: skip

    # ----------------------------------------------------------------- tuning

    @app.post("/api/tune", status_code=202)
    def start_tuning(body: TuneIn, user: Mutating) -> dict[str, Any]:
        physio(user)
        from ..plants import PRESETS

        if body.plant not in PRESETS:
            raise HTTPException(422, f"unknown plant {body.plant!r}; known: {', '.join(PRESETS)}")
        settings = body.model_dump()
        return {"job_id": jobs.start("tune", settings, None, tune_job, (settings,)),
                "status": "running"}  # fmt: skip

    @app.post("/api/campaign", status_code=202)
    def start_campaign(body: CampaignIn, user: Mutating) -> dict[str, Any]:
        physio(user)
        from ..campaign import CampaignSpec

        spec = CampaignSpec(family=body.family, n_plants=body.n_plants, perturb=body.perturb,
                            duration_s=body.duration_s, seed=body.seed, target=body.target,
                            chunk=max(10, body.n_plants // 10))  # fmt: skip

        job_id = jobs.start("campaign", body.model_dump(), spec.n_chunks, campaign_job, (spec,))
        return {"job_id": job_id, "status": "running"}

    @app.get("/api/jobs/{job_id}")
    def job_state(job_id: Id, auth: Auth) -> dict[str, Any]:
        physio(auth[0])
        job = jobs.get(job_id)
        if job is None:
            raise HTTPException(404, f"no job {job_id}")
        return job

    @app.get("/api/sessions")
    def sessions(
        auth: Auth, patient_id: Annotated[int | None, Query(ge=1, le=2**63 - 1)] = None
    ) -> list[dict[str, Any]]:
        """The recorded sessions (a patient's own only), each as :func:`summarize` gives it."""
        user = auth[0]
        patient = user.role == "patient"
        if patient:
            if user.patient_id is None:  # an account not linked to a record sees nothing
                return []
            patient_id = user.patient_id
        return [summarize(r, for_patient=patient)
                for r in list_sessions(db, patient_id=patient_id)]  # fmt: skip

    @app.get("/api/sessions/{session_id}/summary")
    def session_summary(session_id: Id, auth: Auth) -> dict[str, Any]:
        user = auth[0]
        return summarize(_own_session(user, session_id), for_patient=user.role == "patient")

    def _own_session(user: User, session_id: int) -> dict[str, Any]:
        """The store's row of session ``session_id`` if ``user`` may see it (404, 403)."""
        rows = list_sessions(db, session_id=session_id)
        if not rows:
            raise HTTPException(404, f"no session {session_id}")
        if user.role == "patient" and rows[0].get("patient_id") != user.patient_id:
            raise HTTPException(403, "patients see only their own sessions")
        return rows[0]

    @app.get("/api/sessions/{session_id}/samples")
    def session_samples(
        session_id: Id, auth: Auth, every: Annotated[int, Query(ge=1, le=10**6)] = 20
    ) -> dict[str, Any]:
        _own_session(auth[0], session_id)
        data = load_session(db, session_id)
        return {"columns": data["columns"], "rows": data["rows"][::every],
                "events": data["events"]}  # fmt: skip

    @app.get("/api/sessions/{session_id}/export.{fmt}")
    def session_export(session_id: Id, fmt: str, auth: Auth) -> StreamingResponse:
        """The session's samples as CSV or Parquet, streamed from a file with no name (it
        is gone when the answer is sent, or the server stops: nothing is left behind)."""
        if fmt not in ("csv", "parquet"):
            raise HTTPException(404, "export as .csv or .parquet")
        _own_session(auth[0], session_id)
        import tempfile

        fh = tempfile.TemporaryFile()
        try:
            write_session(db, session_id, fh, fmt)
            fh.seek(0)
        except BaseException:
            fh.close()
            raise

        def chunks() -> Iterator[bytes]:
            with fh:
                while block := fh.read(1 << 16):
                    yield block

        media = "text/csv" if fmt == "csv" else "application/vnd.apache.parquet"
        name = f"session-{session_id}.{fmt}"
        return StreamingResponse(chunks(), media_type=media, headers={
            "Content-Disposition": f'attachment; filename="{name}"'})  # fmt: skip

    return app


def patient_models(p: Patient, family: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """The family's exoskeleton on this patient's body (:func:`imrac.plants.body_models` of
    :func:`imrac.plants.wearer_links`), and the record of the body it was made for."""
    from ..plants import body_models, preset_family, wearer_links

    fam = preset_family(family)
    links = wearer_links(p.body_mass_kg, p.thigh_length_m, p.shank_length_m)
    record = {"patient_id": p.id, "body_mass_kg": p.body_mass_kg, "family": family,
              "thigh_length_m": p.thigh_length_m, "shank_length_m": p.shank_length_m}  # fmt: skip
    return body_models(fam["hip"], fam["knee"], links), record


def compare_designs(new: dict[str, Any], old: dict[str, Any]) -> dict[str, Any]:
    """How design ``new`` differs from the one before it (``old``), as the page shows it:
    each gain's relative change and the change of pole radius and margins, per joint."""

    def rel(a: Any, b: Any) -> float | None:
        if a is None or b is None or b == 0:
            return None
        return round((float(a) - float(b)) / abs(float(b)), 4)

    def diff(a: Any, b: Any) -> float | None:
        return None if a is None or b is None else round(float(a) - float(b), 6)

    joints = {}
    for j, nj in new["joints"].items():
        oj = old["joints"].get(j, {})
        joints[j] = {
            "gains": {g: rel(v, oj.get("gains", {}).get(g)) for g, v in nj["gains"].items()},
            "pole_radius": diff(nj.get("pole_radius"), oj.get("pole_radius")),
            "gain_margin_db": diff(nj.get("gain_margin_db"), oj.get("gain_margin_db")),
            "phase_margin_deg": diff(nj.get("phase_margin_deg"), oj.get("phase_margin_deg")),
        }  # fmt: skip
    return {"previous_id": old["id"], "same_law": new["law"] == old["law"], "joints": joints}


def _check_rom(body: PatientIn) -> None:
    today = datetime.date.today()
    if not datetime.date(1900, 1, 1) <= body.date_of_birth <= today:
        raise HTTPException(422, f"date of birth: between 1900-01-01 and {today.isoformat()}")
    if body.hip_min_deg >= body.hip_max_deg or body.knee_min_deg >= body.knee_max_deg:
        raise HTTPException(422, "range of motion: the lower limit must be below the upper")


def _session_settings(body: SessionIn, p: Patient, rate_hz: float,
                      design: dict[str, Any] | None = None) -> dict[str, Any]:  # fmt: skip
    """The settings of a session, validated against the patient's range of motion (an
    HTTP 422 if refused: nothing moves); ``design`` is a stored controller file's content
    for imrac/pd."""
    from ..experiments import ExperimentError, SpecError
    from ..trajectories import TrajectoryError
    from ._live import build_plan

    duration = body.duration_s if body.strides is None else body.strides * body.stride_s
    if duration is None or not math.isfinite(duration) or duration <= 0:
        raise HTTPException(422, "give a duration or a number of strides")
    settings = {
        **body.model_dump(), "duration_s": duration, "rate_hz": rate_hz, "patient_id": p.id,
        "hip_deg": [p.hip_min_deg, p.hip_max_deg], "knee_deg": [p.knee_min_deg, p.knee_max_deg],
    }  # fmt: skip
    if design is not None:
        settings["controller_spec"] = design
        made_for = (design.get("provenance") or {}).get("body")
        if made_for is not None:
            # Made for this patient's body: the models in use are that body's, as the record
            # gives it now (a record edited since, e.g. a new body mass, needs a new design).
            from ..experiments import models_digest

            models, _record = patient_models(p, body.family)
            if models_digest(models) != design.get("models_digest"):
                raise HTTPException(422, "this design was made for the patient's body as it "
                                    "was recorded then; the record has changed since: design "
                                    "again")  # fmt: skip
            settings["models"] = {j: [m.b, m.a1, m.a2, m.a3, m.a4] for j, m in models.items()}
    elif body.controller in ("imrac", "pd"):
        # The designed IMRAC for the family's models at this rate and amplitude, from the
        # design cache (designed once, here, not in the loop process): the loop process gets
        # the controller file's content, so it starts as fast as for any other controller.
        from ..experiments import GaitExperiment, design_settings
        from ..store import cached_design

        cfg = GaitExperiment(family=body.family, dt=1.0 / rate_hz, stride_s=body.stride_s,
                             amplitude=body.amplitude_pct / 100.0)  # fmt: skip
        spec = cached_design(cfg.joint_models(), design_settings(cfg))
        settings["controller_spec"] = spec.to_dict()
    try:
        build_plan(settings)
    except TrajectoryError as exc:
        # Refused before anything moves: the walk would leave this patient's range of motion.
        raise HTTPException(422, f"refused: {exc}") from None
    except (ExperimentError, SpecError) as exc:
        raise HTTPException(422, str(exc)) from None
    return settings
