"""``imrac serve`` and ``imrac user add`` (CLI adapters of :mod:`imrac.web`)."""

from __future__ import annotations

import argparse
import contextlib
import getpass
import ipaddress
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from .cli_args import UsageError, record_id

__all__ = ["WebUsageError", "add_web_parsers"]

MIN_PASSWORD = 10
MAX_PASSWORD = 1024


WebUsageError = UsageError  # the one usage error of the CLI (imrac.cli_args)


def _db_arg(db: str) -> str:
    """``--db`` checked before anything is opened: a URL of a kind the store serves, and for
    SQLite a file that is a database or can become one (a binary or text file is not)."""
    shown = repr(db) if len(db) <= 120 else repr(db[:117] + "...")
    if "://" in db and not db.startswith(("sqlite:///", "postgresql", "postgres")):
        raise WebUsageError(f"--db must be sqlite:///PATH or postgresql://..., got {shown}")
    if "://" in db and not db.startswith("sqlite:///"):
        return db
    path = db[len("sqlite:///") :] if db.startswith("sqlite:///") else db
    if not path:
        raise WebUsageError("--db needs a database file, got ''")
    from ._outputs import OutputError, check_output_file

    try:
        check_output_file(path, "--db")
    except OutputError as exc:
        raise WebUsageError(str(exc)) from None
    p = Path(path)
    if p.is_file() and p.stat().st_size > 0:
        with p.open("rb") as fh:
            if fh.read(16) != b"SQLite format 3\x00":
                raise WebUsageError(f"--db {shown} is not an SQLite database")
    return db


@contextlib.contextmanager
def _created_on_error(db: str) -> Iterator[None]:
    """A database file this command creates is removed again if the command fails."""
    path = None
    if "://" not in db or db.startswith("sqlite:///"):
        path = db[len("sqlite:///") :] if db.startswith("sqlite:///") else db
        if os.path.exists(path):
            path = None
    try:
        yield
    except BaseException:
        if path is not None:
            for suffix in ("", "-wal", "-shm", "-journal"):
                with contextlib.suppress(OSError):
                    os.unlink(path + suffix)
        raise


def _store_error(db: str, exc: Exception) -> WebUsageError:
    from .store import StoreError

    if isinstance(exc, StoreError):
        return WebUsageError(str(exc))
    first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    if first.startswith("(") and ") " in first:
        first = first.split(") ", 1)[1]
    return WebUsageError(f"cannot use database {db[:120]!r}: {first[:200]}")


def _devices_arg(given: list[str] | None) -> dict[str, str]:
    """``--device NAME=SPEC`` (repeatable) checked: the page chooses among these names only.
    A serial port must be a character device that exists (a file is not a port)."""
    import stat

    from .hw.device import parse_device_spec
    from .web import DEFAULT_DEVICES, check_devices

    if not given:
        return dict(DEFAULT_DEVICES)
    devices: dict[str, str] = {}
    for item in given:
        name, eq, spec = item.partition("=")
        if not eq or not name or not spec:
            raise WebUsageError(f"--device must be NAME=SPEC (e.g. left=serial:/dev/ttyACM0), "
                                f"got {item[:120]!r}")  # fmt: skip
        if name in devices:
            raise WebUsageError(f"--device {name!r} is given twice")
        devices[name] = spec
    try:
        devices = check_devices(devices)
    except ValueError as exc:
        raise WebUsageError(f"--device: {exc}") from None
    for name, spec in devices.items():
        kind, opts = parse_device_spec(spec)
        if kind == "serial":
            port = str(opts["port"])
            try:
                is_char = stat.S_ISCHR(os.stat(port).st_mode)
            except OSError as exc:
                raise WebUsageError(f"--device {name}: {port}: {exc.strerror}") from None
            if not is_char:
                raise WebUsageError(f"--device {name}: {port} is not a serial port "
                                    "(not a character device)")  # fmt: skip
    return devices


def _cmd_serve(args: argparse.Namespace) -> int:
    db = _db_arg(args.db)
    try:
        ip = ipaddress.ip_address(args.host)
    except ValueError:
        if args.host != "localhost":
            raise WebUsageError(
                f"--host must be an IP address or localhost, got {args.host!r}"
            ) from None
        ip = ipaddress.ip_address("127.0.0.1")
    if not ip.is_loopback:
        print(f"imrac serve: listening on {args.host}: reachable from the network", file=sys.stderr)
    if not 0 < args.port < 65536:
        raise WebUsageError(f"--port must be 1..65535, got {args.port}")
    devices = _devices_arg(args.device)
    import uvicorn

    from .web import create_app

    try:
        with _created_on_error(db):
            app = create_app(db, devices=devices)
    except Exception as exc:  # an unreachable server, a locked or corrupt file
        raise _store_error(db, exc) from None
    from .web import prefer_cpu

    # Before other work of this machine where the system allows it (root): under load an
    # e-stop's request is handled first (docs/web.md, "E-stop timing").
    prefer_cpu()
    # A live stream ends by itself within seconds (the page reconnects): shutting down never
    # waits long for one.
    uvicorn.run(app, host=args.host, port=args.port, log_level="warning",
                timeout_graceful_shutdown=5)  # fmt: skip
    return 0


def _read_password(args: argparse.Namespace) -> str:
    if args.password_stdin or not sys.stdin.isatty():
        try:
            pw = sys.stdin.readline().rstrip("\n")
        except UnicodeDecodeError:
            raise WebUsageError("the password is not valid UTF-8 text") from None
    else:
        pw = getpass.getpass("password: ")
        if getpass.getpass("again: ") != pw:
            raise WebUsageError("the passwords differ")
    if any("\udc80" <= c <= "\udcff" for c in pw):  # stdin decodes bad bytes as surrogates
        raise WebUsageError("the password is not valid UTF-8 text")
    if len(pw) < MIN_PASSWORD:
        raise WebUsageError(f"the password must have at least {MIN_PASSWORD} characters")
    return pw


def _cmd_user_add(args: argparse.Namespace) -> int:
    from sqlalchemy import select
    from sqlalchemy.orm import Session

    from .store import engine_for
    from .web import hash_password
    from .web._models import Patient, User

    db = _db_arg(args.db)
    if args.role == "patient" and args.patient_id is None:
        raise WebUsageError("a patient account needs --patient-id (their record)")
    if args.role == "physiotherapist" and args.patient_id is not None:
        raise WebUsageError("--patient-id is for patient accounts")
    if not args.name or len(args.name) > 100 or not args.name.isprintable():
        raise WebUsageError("the user name must be 1-100 printable characters")
    pw = _read_password(args)
    if len(pw) > MAX_PASSWORD or not pw.isprintable():
        raise WebUsageError(
            f"the password must be {MIN_PASSWORD}-{MAX_PASSWORD} printable characters"
        )
    try:
        with _created_on_error(db):
            engine = engine_for(db)
            try:
                with Session(engine) as s:
                    if s.scalar(select(User).where(User.username == args.name)) is not None:
                        raise WebUsageError(f"user {args.name!r} exists already")
                    if args.patient_id is not None and s.get(Patient, args.patient_id) is None:
                        raise WebUsageError(f"no patient {args.patient_id}")
                    s.add(User(username=args.name, password_hash=hash_password(pw),
                               role=args.role, patient_id=args.patient_id))  # fmt: skip
                    s.commit()
            finally:
                engine.dispose()
    except WebUsageError:
        raise
    except Exception as exc:  # StoreError, an unreachable server, a full disk
        raise _store_error(db, exc) from None
    print(f"added {args.role} {args.name!r}")
    return 0


def add_web_parsers(sub: Any) -> None:
    """Register ``serve`` and ``user``."""
    s = sub.add_parser("serve", help="the clinician and patient web interface")
    s.add_argument("--host", default="127.0.0.1", help="bind address (default loopback)")
    s.add_argument("--port", type=int, default=8000)
    s.add_argument("--db", default="sqlite:///imrac.db", help="sqlite:///PATH or postgresql://...")
    s.add_argument("--device", action="append", metavar="NAME=SPEC",
                   help="a device the page may choose, by NAME (repeatable; SPEC as for "
                        "imrac run --device; default: virtual=virtual)")  # fmt: skip
    s.set_defaults(func=_cmd_serve)

    u = sub.add_parser("user", help="manage web accounts")
    us = u.add_subparsers(dest="user_command", required=True, parser_class=type(u))
    a = us.add_parser(
        "add", help="add an account (password from a prompt or stdin)", allow_abbrev=False
    )
    a.add_argument("name")
    a.add_argument("--role", required=True, choices=["physiotherapist", "patient"])
    a.add_argument("--patient-id", type=record_id("--patient-id"),
                   help="the patient record of a patient account")  # fmt: skip
    a.add_argument("--db", default="sqlite:///imrac.db")
    a.add_argument("--password-stdin", action="store_true", help="read the password from stdin")
    a.set_defaults(func=_cmd_user_add)
