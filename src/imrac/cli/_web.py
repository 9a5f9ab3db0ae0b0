"""``imrac serve`` and ``imrac user add|list|remove|passwd|link`` (CLI adapters of
:mod:`imrac.web`)."""

from __future__ import annotations

import argparse
import contextlib
import getpass
import ipaddress
import os
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

if TYPE_CHECKING:
    from sqlalchemy.orm import Session

    from ..web import User

from ._common import UsageError, existing_db, record_id, shown

__all__ = ["add_web_parsers"]

MIN_PASSWORD = 10
MAX_PASSWORD = 1024


T = TypeVar("T")


def _db_arg(db: str) -> str:
    """``--db`` checked before anything is opened: a URL of a kind the store serves, and for
    SQLite a file that is a database or can become one (a binary or text file is not)."""
    shown = repr(db) if len(db) <= 120 else repr(db[:117] + "...")
    if "://" in db and not db.startswith(("sqlite:///", "postgresql", "postgres")):
        raise UsageError(f"--db must be sqlite:///PATH or postgresql://..., got {shown}")
    if "://" in db and not db.startswith("sqlite:///"):
        return db
    path = db[len("sqlite:///") :] if db.startswith("sqlite:///") else db
    if not path:
        raise UsageError("--db needs a database file, got ''")
    from .._outputs import OutputError, check_output_file

    try:
        check_output_file(path, "--db")
    except OutputError as exc:
        raise UsageError(str(exc)) from None
    p = Path(path)
    if p.is_file() and p.stat().st_size > 0:
        with p.open("rb") as fh:
            if fh.read(16) != b"SQLite format 3\x00":
                raise UsageError(f"--db {shown} is not an SQLite database")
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


def _store_error(db: str, exc: Exception) -> UsageError:
    from ..store import StoreError

    if isinstance(exc, StoreError):
        return UsageError(str(exc))
    first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    if first.startswith("(") and ") " in first:
        first = first.split(") ", 1)[1]
    return UsageError(f"cannot use database {db[:120]!r}: {first[:200]}")


def _devices_arg(given: list[str] | None) -> dict[str, str]:
    """``--device NAME=SPEC`` (repeatable) checked: the page chooses among these names only.
    A serial port must be a character device that exists (a file is not a port)."""
    import stat

    from ..hw import parse_device_spec
    from ..web import DEFAULT_DEVICES, check_devices

    if not given:
        return dict(DEFAULT_DEVICES)
    devices: dict[str, str] = {}
    for item in given:
        name, eq, spec = item.partition("=")
        if not eq or not name or not spec:
            raise UsageError(f"--device must be NAME=SPEC (e.g. left=serial:/dev/ttyACM0), "
                                f"got {item[:120]!r}")  # fmt: skip
        if name in devices:
            raise UsageError(f"--device {name!r} is given twice")
        devices[name] = spec
    try:
        devices = check_devices(devices)
    except ValueError as exc:
        raise UsageError(f"--device: {exc}") from None
    for name, spec in devices.items():
        kind, opts = parse_device_spec(spec)
        if kind == "serial":
            port = str(opts["port"])
            try:
                is_char = stat.S_ISCHR(os.stat(port).st_mode)
            except OSError as exc:
                raise UsageError(f"--device {name}: {port}: {exc.strerror}") from None
            if not is_char:
                raise UsageError(f"--device {name}: {port} is not a serial port "
                                    "(not a character device)")  # fmt: skip
    return devices


def _cmd_serve(args: argparse.Namespace) -> int:
    db = _db_arg(args.db)
    try:
        ip = ipaddress.ip_address(args.host)
    except ValueError:
        if args.host != "localhost":
            raise UsageError(
                f"--host must be an IP address or localhost, got {args.host!r}"
            ) from None
        ip = ipaddress.ip_address("127.0.0.1")
    if not ip.is_loopback:
        print(f"imrac serve: listening on {args.host}: reachable from the network", file=sys.stderr)
    if not 0 < args.port < 65536:
        raise UsageError(f"--port must be 1..65535, got {args.port}")
    proxies = [_proxy_arg(p) for p in args.trusted_proxy]
    tls = _tls_args(args.ssl_certfile, args.ssl_keyfile)
    devices = _devices_arg(args.device)
    import uvicorn

    from ..web import create_app

    try:
        with _created_on_error(db):
            # Served over TLS every login is HTTPS: the cookie is Secure (uvicorn's scheme says
            # so too; this does not depend on it).
            app = create_app(db, devices=devices,
                             secure_cookies=args.secure_cookies or tls is not None)  # fmt: skip
    except Exception as exc:  # an unreachable server, a locked or corrupt file
        raise _store_error(db, exc) from None
    # uvicorn by default believes X-Forwarded-For and X-Forwarded-Proto from 127.0.0.1 (or
    # $FORWARDED_ALLOW_IPS): any local process, or a client that reaches the server through a
    # local tunnel, would pick its own address for the login throttle.  Forwarded headers
    # count only from the proxies named here.  A live stream ends by itself within seconds
    # (the page reconnects): shutting down never waits long for one.
    uvicorn.run(app, host=args.host, port=args.port, log_level="warning",
                proxy_headers=bool(proxies), forwarded_allow_ips=proxies or None,
                timeout_graceful_shutdown=5, ssl_certfile=tls and tls[0],
                ssl_keyfile=tls and tls[1])  # fmt: skip
    return 0


def _tls_args(certfile: str | None, keyfile: str | None) -> tuple[str, str] | None:
    """``--ssl-certfile`` and ``--ssl-keyfile``, together or not at all, loaded once here so a
    wrong file is one line now rather than a traceback from uvicorn."""
    if certfile is None and keyfile is None:
        return None
    if certfile is None or keyfile is None:
        raise UsageError("--ssl-certfile and --ssl-keyfile go together")
    import ssl

    for flag, path in (("--ssl-certfile", certfile), ("--ssl-keyfile", keyfile)):
        if not Path(path).is_file():
            raise UsageError(f"{flag} {shown(path)} is not a file")
    ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
    try:
        # An encrypted key is refused, never prompted for: the server runs unattended.
        ctx.load_cert_chain(certfile, keyfile, password=lambda: b"")
    except (ssl.SSLError, OSError) as exc:
        why = str(getattr(exc, "reason", None) or exc.strerror or exc)[:120]
        raise UsageError(f"--ssl-certfile/--ssl-keyfile: cannot load them ({why})") from None
    return certfile, keyfile


def _proxy_arg(text: str) -> str:
    """``--trusted-proxy``: an IP address or network (never ``*``: every client a proxy)."""
    try:
        if "/" in text:
            return str(ipaddress.ip_network(text))
        return str(ipaddress.ip_address(text))
    except ValueError:
        shown = repr(text) if len(text) <= 60 else repr(text[:57] + "...")
        raise UsageError(
            f"--trusted-proxy must be an IP address or network (e.g. 10.0.0.0/8), got {shown}"
        ) from None


def _read_password(args: argparse.Namespace) -> str:
    if args.password_stdin or not sys.stdin.isatty():
        try:
            pw = sys.stdin.readline().rstrip("\n")
        except UnicodeDecodeError:
            raise UsageError("the password is not valid UTF-8 text") from None
    else:
        pw = getpass.getpass("password: ")
        if getpass.getpass("again: ") != pw:
            raise UsageError("the passwords differ")
    if any("\udc80" <= c <= "\udcff" for c in pw):  # stdin decodes bad bytes as surrogates
        raise UsageError("the password is not valid UTF-8 text")
    if len(pw) < MIN_PASSWORD:
        raise UsageError(f"the password must have at least {MIN_PASSWORD} characters")
    return pw


def _checked_password(args: argparse.Namespace) -> str:
    """The new password (a prompt or stdin), within the rules of every account."""
    pw = _read_password(args)
    if len(pw) > MAX_PASSWORD or not pw.isprintable():
        raise UsageError(f"the password must be {MIN_PASSWORD}-{MAX_PASSWORD} printable characters")
    return pw


def _cmd_user_add(args: argparse.Namespace) -> int:
    from sqlalchemy import select
    from sqlalchemy.orm import Session

    from ..store import engine_for
    from ..web import Patient, User, hash_password

    db = _db_arg(args.db)
    if args.role == "patient" and args.patient_id is None:
        raise UsageError("a patient account needs --patient-id (their record)")
    if args.role == "physiotherapist" and args.patient_id is not None:
        raise UsageError("--patient-id is for patient accounts")
    if not args.name or len(args.name) > 100 or not args.name.isprintable():
        raise UsageError("the user name must be 1-100 printable characters")
    pw = _checked_password(args)
    try:
        with _created_on_error(db):
            engine = engine_for(db)
            try:
                with Session(engine) as s:
                    if s.scalar(select(User).where(User.username == args.name)) is not None:
                        raise UsageError(f"user {args.name!r} exists already")
                    if args.patient_id is not None and s.get(Patient, args.patient_id) is None:
                        raise UsageError(f"no patient {args.patient_id}")
                    s.add(User(username=args.name, password_hash=hash_password(pw),
                               role=args.role, patient_id=args.patient_id))  # fmt: skip
                    s.commit()
            finally:
                engine.dispose()
    except UsageError:
        raise
    except Exception as exc:  # StoreError, an unreachable server, a full disk
        raise _store_error(db, exc) from None
    print(f"added {args.role} {args.name!r}")
    return 0


def _db_of_accounts(db: str) -> str:
    """``--db`` of a command that changes or reads accounts: the database must exist already
    (only ``user add`` creates one; a typo must not leave an empty clinic behind)."""
    return existing_db(_db_arg(db), " (`imrac user add` makes one)")


def _with_store(db: str, fn: Callable[[Session], T]) -> T:
    """``fn`` on a session of the store ``db``; a store's failure becomes one line."""
    from sqlalchemy.orm import Session

    from ..store import engine_for
    from ..web import User  # noqa: F401  (importing the web package defines the account tables)

    try:
        engine = engine_for(db)
        try:
            with Session(engine) as s:
                return fn(s)
        finally:
            engine.dispose()
    except UsageError:
        raise
    except Exception as exc:  # StoreError, an unreachable server, a locked file
        raise _store_error(db, exc) from None


def _user(s: Session, name: str) -> User:
    from sqlalchemy import select

    from ..web import User

    user = s.scalar(select(User).where(User.username == name))
    if user is None:
        raise UsageError(f"no user {shown(name)}")
    return user


def _end_web_sessions(s: Session, user: User) -> int:
    """Log ``user`` out everywhere; how many logins that ended."""
    from sqlalchemy import delete, func, select

    from ..web import WebSession

    n = s.scalar(select(func.count()).select_from(WebSession)
                 .where(WebSession.user_id == user.id))  # fmt: skip
    s.execute(delete(WebSession).where(WebSession.user_id == user.id))
    return int(n or 0)


def _cmd_user_list(args: argparse.Namespace) -> int:
    import json

    from sqlalchemy import select

    from ..web import User

    db = _db_of_accounts(args.db)

    def rows(s: Session) -> list[dict[str, Any]]:
        # Never the hashes: a listing is for reading over a shoulder.
        return [{"username": u.username, "role": u.role, "patient_id": u.patient_id}
                for u in s.scalars(select(User).order_by(User.username))]  # fmt: skip

    users = _with_store(db, rows)
    if args.json:
        print(json.dumps(users, indent=2))
        return 0
    width = max([4, *(len(u["username"]) for u in users)])
    print(f"{'user':<{width}}  {'role':<15}  patient")
    for u in users:
        pid = "" if u["patient_id"] is None else str(u["patient_id"])
        print(f"{u['username']:<{width}}  {u['role']:<15}  {pid}".rstrip())
    return 0


def _cmd_user_remove(args: argparse.Namespace) -> int:
    from sqlalchemy import delete, func, select

    from ..web import LoginAttempt, User

    db = _db_of_accounts(args.db)

    def remove(s: Session) -> str:
        user = _user(s, args.name)
        if user.role == "physiotherapist":
            physios = s.scalar(select(func.count()).select_from(User)
                               .where(User.role == "physiotherapist"))  # fmt: skip
            if physios == 1:
                raise UsageError(
                    f"{shown(args.name)} is the last physiotherapist: add another one first"
                )
        ended = _end_web_sessions(s, user)
        # Its failed logins too: a later account may get the same id (SQLite reuses the
        # highest), and must not inherit a back-off.
        mine = LoginAttempt.key.startswith(f"acct:{user.id}@", autoescape=True)
        s.execute(delete(LoginAttempt).where(mine))
        role = user.role
        s.delete(user)
        s.commit()
        return f"removed {role} {args.name!r} ({ended} web session(s) ended)"

    print(_with_store(db, remove))
    return 0


def _cmd_user_passwd(args: argparse.Namespace) -> int:
    from ..web import hash_password

    db = _db_of_accounts(args.db)
    _with_store(db, lambda s: _user(s, args.name))  # before asking for a password
    pw = _checked_password(args)
    hashed = hash_password(pw)

    def change(s: Session) -> int:
        user = _user(s, args.name)
        user.password_hash = hashed
        # Whoever is logged in with the old password is logged out: a changed password is
        # often a leaked one.
        ended = _end_web_sessions(s, user)
        s.commit()
        return ended

    ended = _with_store(db, change)
    print(f"changed the password of {args.name!r} ({ended} web session(s) ended)")
    return 0


def _cmd_user_link(args: argparse.Namespace) -> int:
    from ..web import Patient

    db = _db_of_accounts(args.db)

    def link(s: Session) -> int:
        user = _user(s, args.name)
        if user.role != "patient":
            raise UsageError(f"{shown(args.name)} is a {user.role}: only patient accounts "
                                "are linked")  # fmt: skip
        if s.get(Patient, args.patient_id) is None:
            raise UsageError(f"no patient {args.patient_id}")
        user.patient_id = args.patient_id
        # An open page shows the old record: its login ends, the next one sees the new record.
        ended = _end_web_sessions(s, user)
        s.commit()
        return ended

    ended = _with_store(db, link)
    print(f"linked {args.name!r} to patient {args.patient_id} ({ended} web session(s) ended)")
    return 0


def add_web_parsers(sub: Any) -> None:
    """Register ``serve`` and ``user`` (``add``, ``list``, ``remove``, ``passwd``, ``link``)."""
    s = sub.add_parser("serve", help="the clinician and patient web interface")
    s.add_argument("--host", default="127.0.0.1", help="bind address (default loopback)")
    s.add_argument("--port", type=int, default=8000)
    s.add_argument("--db", default="sqlite:///imrac.db", help="sqlite:///PATH or postgresql://...")
    s.add_argument("--trusted-proxy", action="append", default=[], metavar="IP",
                   help="a reverse proxy (IP address or network) whose X-Forwarded-For and "
                   "X-Forwarded-Proto are believed; repeatable; default none")  # fmt: skip
    s.add_argument("--secure-cookies", action="store_true",
                   help="mark the session cookie Secure on every login (behind a TLS proxy "
                   "not trusted with forwarded headers); over HTTPS it always is")  # fmt: skip
    s.add_argument("--ssl-certfile", metavar="PEM",
                   help="serve HTTPS with this certificate (chain), PEM; with --ssl-keyfile; the "
                   "cookie is then Secure")  # fmt: skip
    s.add_argument("--ssl-keyfile", metavar="PEM", help="the certificate's private key, PEM "
                   "(not encrypted)")  # fmt: skip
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

    ls = us.add_parser("list", help="the accounts: name, role, linked patient (never hashes)",
                       allow_abbrev=False)  # fmt: skip
    ls.add_argument("--db", default="sqlite:///imrac.db")
    ls.add_argument("--json", action="store_true", help="as JSON")
    ls.set_defaults(func=_cmd_user_list)

    rm = us.add_parser("remove", help="remove an account and end its web sessions "
                       "(never the last physiotherapist)", allow_abbrev=False)  # fmt: skip
    rm.add_argument("name")
    rm.add_argument("--db", default="sqlite:///imrac.db")
    rm.set_defaults(func=_cmd_user_remove)

    pw = us.add_parser("passwd", help="set an account's password (a prompt or stdin) and end "
                       "its web sessions", allow_abbrev=False)  # fmt: skip
    pw.add_argument("name")
    pw.add_argument("--db", default="sqlite:///imrac.db")
    pw.add_argument("--password-stdin", action="store_true", help="read the password from stdin")
    pw.set_defaults(func=_cmd_user_passwd)

    ln = us.add_parser("link", help="link a patient account to a patient record (any time; "
                       "ends its web sessions)", allow_abbrev=False)  # fmt: skip
    ln.add_argument("name")
    ln.add_argument("--patient-id", required=True, type=record_id("--patient-id"),
                    help="the patient record")  # fmt: skip
    ln.add_argument("--db", default="sqlite:///imrac.db")
    ln.set_defaults(func=_cmd_user_link)
