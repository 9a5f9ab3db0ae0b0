"""``imrac serve`` and ``imrac user add`` (CLI adapters of :mod:`imrac.web`)."""

from __future__ import annotations

import argparse
import getpass
import ipaddress
import sys
from typing import Any

__all__ = ["WebUsageError", "add_web_parsers"]

MIN_PASSWORD = 10


class WebUsageError(Exception):
    """Bad input for the web commands (one line, exit 2)."""


def _db_arg(db: str) -> str:
    if db.startswith("sqlite:///"):
        return db
    if "://" in db and not db.startswith(("postgresql", "postgres")):
        raise WebUsageError(f"--db must be sqlite:///PATH or postgresql://..., got {db!r}")
    return db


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
    import uvicorn

    from .web import create_app

    app = create_app(db)
    uvicorn.run(app, host=args.host, port=args.port, log_level="warning")
    return 0


def _read_password(args: argparse.Namespace) -> str:
    if args.password_stdin or not sys.stdin.isatty():
        pw = sys.stdin.readline().rstrip("\n")
    else:
        pw = getpass.getpass("password: ")
        if getpass.getpass("again: ") != pw:
            raise WebUsageError("the passwords differ")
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
    engine = engine_for(db)
    with Session(engine) as s:
        if s.scalar(select(User).where(User.username == args.name)) is not None:
            raise WebUsageError(f"user {args.name!r} exists already")
        if args.patient_id is not None and s.get(Patient, args.patient_id) is None:
            raise WebUsageError(f"no patient {args.patient_id}")
        s.add(User(username=args.name, password_hash=hash_password(pw), role=args.role,
                   patient_id=args.patient_id))  # fmt: skip
        s.commit()
    engine.dispose()
    print(f"added {args.role} {args.name!r}")
    return 0


def add_web_parsers(sub: Any) -> None:
    """Register ``serve`` and ``user``."""
    s = sub.add_parser("serve", help="the clinician and patient web interface")
    s.add_argument("--host", default="127.0.0.1", help="bind address (default loopback)")
    s.add_argument("--port", type=int, default=8000)
    s.add_argument("--db", default="sqlite:///imrac.db", help="sqlite:///PATH or postgresql://...")
    s.set_defaults(func=_cmd_serve)

    u = sub.add_parser("user", help="manage web accounts")
    us = u.add_subparsers(dest="user_command", required=True, parser_class=type(u))
    a = us.add_parser(
        "add", help="add an account (password from a prompt or stdin)", allow_abbrev=False
    )
    a.add_argument("name")
    a.add_argument("--role", required=True, choices=["physiotherapist", "patient"])
    a.add_argument("--patient-id", type=int, help="the patient record of a patient account")
    a.add_argument("--db", default="sqlite:///imrac.db")
    a.add_argument("--password-stdin", action="store_true", help="read the password from stdin")
    a.set_defaults(func=_cmd_user_add)
