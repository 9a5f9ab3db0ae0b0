"""Logins: password hashes, the throttling of failed logins, the response's security headers.

Failed logins are limited per client address and per account, independently (docs/web.md,
"Security"):

- an **address** gets :data:`ADDR_FREE` failures per :data:`WINDOW_S`; then each further try
  waits a back-off that doubles from :data:`ADDR_BASE_S` up to :data:`ADDR_MAX_S`, counted from
  its last failure.  Failures with a user name that is no account count here only.
- an **account** gets :data:`ACCOUNT_FREE` failures per window, where one address counts at most
  :data:`ACCOUNT_SHARE` of them, then a back-off doubling from :data:`ACCOUNT_BASE_S` up to
  :data:`ACCOUNT_MAX_S`.  So an attacker with one address can never slow down another
  address's login to that account, and many addresses slow it down by at most
  :data:`ACCOUNT_MAX_S` at a time.

Unknown user names cost one argon2 verification too (against a hash of a random password), so
the answer's timing does not tell which names are accounts.
"""

from __future__ import annotations

import ipaddress
import math
import secrets
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError
from sqlalchemy import delete, func, select
from sqlalchemy.orm import Session

from ._models import LoginAttempt, User

__all__ = ["hash_password"]

WINDOW_S = 3600.0
ADDR_FREE = 5
ADDR_BASE_S = 60.0
ADDR_MAX_S = 3600.0
ACCOUNT_FREE = 10
ACCOUNT_SHARE = 3
ACCOUNT_BASE_S = 1.0
ACCOUNT_MAX_S = 30.0

# The page is one HTML file, one script and one style sheet from this server: nothing inline
# runs, nothing from elsewhere loads, and no other site may frame it (clickjacking the
# emergency stop or a start).
CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
    "connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'self'; "
    "object-src 'none'"
)
_HEADERS = [
    (b"content-security-policy", CSP.encode()),
    (b"x-frame-options", b"DENY"),
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"no-referrer"),
]

_hasher = PasswordHasher()


def hash_password(password: str) -> str:
    """argon2id hash of ``password``.

    Examples
    --------
    >>> hash_password("a-long-password").startswith("$argon2id$")
    True
    """
    return _hasher.hash(password)


def backoff(n: int, free: int, base_s: float, max_s: float) -> float:
    """The wait after ``n`` failures of which ``free`` cost nothing: ``base_s`` doubled for
    each failure beyond them, at most ``max_s``.

    Examples
    --------
    >>> [backoff(n, 5, 60.0, 3600.0) for n in (4, 5, 6, 7, 20)]
    [0.0, 60.0, 120.0, 240.0, 3600.0]
    """
    if n < free:
        return 0.0
    # The exponent is capped before the power: n may be large, the float must stay finite.
    return min(base_s * 2.0 ** min(n - free, 64), max_s)


def address_key(host: str) -> str:
    """The throttling key of a client address: IPv6 by its /64 (one subscriber's network: a
    host picks any address in it), IPv4 as it is.

    Examples
    --------
    >>> address_key("192.0.2.7")
    'ip:192.0.2.7'
    >>> address_key("2001:db8:1:2:aaaa::1")
    'ip:2001:db8:1:2::/64'
    """
    try:
        ip = ipaddress.ip_address(host)
    except ValueError:
        return f"ip:{host[:200]}"  # a test client's name, a Unix socket
    if isinstance(ip, ipaddress.IPv6Address):
        if ip.ipv4_mapped is not None:  # an IPv4 client of a dual-stack socket
            return f"ip:{ip.ipv4_mapped}"
        return f"ip:{ipaddress.ip_network(f'{ip}/64', strict=False)}"
    return f"ip:{ip}"


@dataclass
class LoginThrottle:
    """Failed-login bookkeeping in the ``login_attempts`` table.

    Rows are ``ip:ADDRESS`` (every failure) and ``acct:USER_ID@ADDRESS`` (a failure against an
    account); a user name that is no account is never stored (it may be a password typed in
    the wrong field).  ``clock`` is the wall clock (tests move it).

    An attempt counts as a failure from the moment it is let through (:meth:`begin`) until its
    password proved right (:meth:`succeeded`): otherwise a burst of simultaneous tries, all let
    through before the first one's 0.2 s verification failed, would get past the limits.
    """

    clock: Callable[[], float] = time.time
    dummy_hash: str = field(default_factory=lambda: _hasher.hash(secrets.token_urlsafe(16)))
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False, compare=False)

    def begin(self, s: Session, addr: str, user: User | None) -> tuple[int, list[LoginAttempt]]:
        """Let one attempt of ``addr`` at ``user`` through, or not: ``(seconds to wait, [])``
        if not, else ``(0, the rows counting it as a failure meanwhile)``, committed."""
        # One check-and-count at a time in this server (its worker threads run logins in
        # parallel); the verification that follows runs outside the lock.
        with self._lock:
            self.purge(s)
            wait = self.retry_after(s, addr, user)
            rows = [] if wait else self.failed(s, addr, user)
            s.commit()
        return wait, rows

    def purge(self, s: Session) -> None:
        """Forget failures older than the window (no limit looks further back)."""
        s.execute(delete(LoginAttempt).where(LoginAttempt.at < self.clock() - WINDOW_S))

    def retry_after(self, s: Session, addr: str, user: User | None) -> int:
        """Seconds before ``addr`` may try to log in to ``user`` (0: now)."""
        now = self.clock()
        since = now - WINDOW_S
        n, last = s.execute(
            select(func.count(), func.max(LoginAttempt.at))
            .where(LoginAttempt.key == addr, LoginAttempt.at > since)
        ).one()  # fmt: skip
        wait = 0.0
        if n:
            wait = last + backoff(n, ADDR_FREE, ADDR_BASE_S, ADDR_MAX_S) - now
        if user is not None:
            rows = s.execute(
                select(func.count(), func.max(LoginAttempt.at))
                .where(LoginAttempt.key.startswith(f"acct:{user.id}@", autoescape=True),
                       LoginAttempt.at > since)
                .group_by(LoginAttempt.key)
            ).all()  # fmt: skip
            if rows:
                counted = sum(min(c, ACCOUNT_SHARE) for c, _ in rows)
                latest = max(at for _, at in rows)
                delay = backoff(counted, ACCOUNT_FREE, ACCOUNT_BASE_S, ACCOUNT_MAX_S)
                wait = max(wait, latest + delay - now)
        return math.ceil(wait) if wait > 0 else 0

    def verify(self, user: User | None, password: str) -> bool:
        """Whether ``password`` is ``user``'s: one argon2 verification either way."""
        stored = user.password_hash if user is not None else self.dummy_hash
        try:
            ok: bool = _hasher.verify(stored, password)
        except (VerificationError, InvalidHashError):
            ok = False
        return ok and user is not None

    def failed(self, s: Session, addr: str, user: User | None) -> list[LoginAttempt]:
        """Count a failure of ``addr`` (and against ``user``, an account): the rows added."""
        at = self.clock()
        rows = [LoginAttempt(key=addr, at=at)]
        if user is not None:
            rows.append(LoginAttempt(key=f"acct:{user.id}@{addr}", at=at))
        s.add_all(rows)
        return rows

    def succeeded(self, s: Session, addr: str, user: User, pending: list[LoginAttempt]) -> None:
        """The attempt ``pending`` (from :meth:`begin`) was right: it is no failure, and this
        address's earlier failures against ``user`` are forgotten.  Never the address's own
        count: an attacker who owns an account would reset it by logging in between guesses."""
        for row in pending:
            s.delete(row)
        s.execute(delete(LoginAttempt).where(LoginAttempt.key == f"acct:{user.id}@{addr}"))


class SecurityHeaders:
    """ASGI middleware: the security headers on every HTTP response, and ``Cache-Control:
    no-store`` on the API's (records of patients are not for a shared browser's cache).

    A pure ASGI middleware rather than Starlette's ``BaseHTTPMiddleware``: it leaves the
    live feed's server-sent events streaming as they are.
    """

    def __init__(self, app: Any) -> None:
        self.app = app

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        api = str(scope.get("path", "")).startswith("/api/")

        async def with_headers(message: Any) -> None:
            if message["type"] == "http.response.start":
                headers = [(k, v) for k, v in message.get("headers", [])
                           if k.lower() not in _NAMES]  # fmt: skip
                headers += _HEADERS
                if api:
                    headers = [(k, v) for k, v in headers if k.lower() != b"cache-control"]
                    headers.append((b"cache-control", b"no-store"))
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, with_headers)


_NAMES = {k for k, _ in _HEADERS}
