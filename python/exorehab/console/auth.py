"""Signing in: cookie sessions, CSRF tokens, throttling, idle timeout, roles.

- The cookie holds a random token (256 bits); the database holds its SHA-256
  only. HttpOnly (no script reads it), SameSite=Strict (no other site's page
  sends it), Secure when served over HTTPS.
- Every state-changing request (POST, PUT, PATCH, DELETE) must echo the
  session's CSRF token, in the ``X-CSRF-Token`` header (scripts, the live
  page) or the ``csrf_token`` form field (pages). The sign-in form itself is
  protected by a pre-session token in a SameSite=Strict cookie; the JSON
  sign-in needs ``application/json``, which no other site's form can send.
- Wrong passwords are throttled per user name and per client address:
  ``MAX_FAILURES`` in ``FAILURE_WINDOW_S``, counted from the audit log
  (``login.failed`` entries), so the count survives a restart and a failed
  attempt is on record.
- A session unused for ``IDLE_TIMEOUT_S`` ends; none lasts past ``MAX_AGE_S``.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import hmac
import secrets

from sqlalchemy import delete, func, select
from sqlalchemy.orm import Session

from exorehab.console.accounts import verify_password
from exorehab.console.db import AuditEntry, LoginSession, Role, User, utcnow

COOKIE = "exorehab_session"
LOGIN_COOKIE = "exorehab_login"
#: A signed-in browser left alone this long is signed out (s). ASSUMED: a
#: shared clinical workstation's usual screen-lock time.
IDLE_TIMEOUT_S = 15 * 60
#: No session lasts longer than a working day (s).
MAX_AGE_S = 12 * 3600
#: Failed sign-ins allowed per user name, and per client address, in the window.
MAX_FAILURES = 5
FAILURE_WINDOW_S = 15 * 60
#: The time a real check costs, spent for an unknown user name too (no timing oracle).
_DUMMY_HASH = None


class AuthError(Exception):
    """Not signed in, or not allowed: ``status`` 401, 403, 404 or 429."""

    def __init__(self, status: int, message: str, retry_after: int | None = None):
        super().__init__(message)
        self.status = status
        self.message = message
        self.retry_after = retry_after


def _hash(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def _aware(t: dt.datetime) -> dt.datetime:
    # SQLite returns naive datetimes for timezone-aware columns; every time here is UTC.
    return t if t.tzinfo else t.replace(tzinfo=dt.UTC)


def throttled(db: Session, username: str, ip: str) -> int | None:
    """Seconds to wait before another attempt, or None."""
    since = utcnow() - dt.timedelta(seconds=FAILURE_WINDOW_S)
    recent = select(func.count(), func.min(AuditEntry.at)).where(
        AuditEntry.action == "login.failed", AuditEntry.at >= since
    )
    for q in (
        recent.where(AuditEntry.target == f"username:{username[:64]}"),
        recent.where(AuditEntry.detail["ip"].as_string() == ip[:64]),
    ):
        n, first = db.execute(q).one()
        if n >= MAX_FAILURES:
            return max(1, int(FAILURE_WINDOW_S - (utcnow() - _aware(first)).total_seconds()))
    return None


def _failed(db: Session, username: str, ip: str, why: str) -> None:
    db.add(
        AuditEntry(
            user_id=None, action="login.failed", target=f"username:{username[:64]}", detail={"ip": ip[:64], "why": why}
        )
    )


def login(db: Session, username: str, password: str, ip: str) -> tuple[str, LoginSession, User]:
    """Check the password; a new session (cookie token, row, user) or an AuthError.
    The same answer for an unknown user, a wrong password and a disabled
    account, so a guess learns nothing but "no"."""
    global _DUMMY_HASH
    wait = throttled(db, username, ip)
    if wait is not None:
        raise AuthError(429, f"too many failed sign-ins; try again in {wait} s", retry_after=wait)
    user = db.scalar(select(User).where(User.username == username))
    if user is None:
        from exorehab.console.accounts import hash_password

        _DUMMY_HASH = _DUMMY_HASH or hash_password("not-a-password-at-all")
        verify_password(_DUMMY_HASH, password)
        ok, why = False, "unknown user"
    elif not verify_password(user.password_hash, password):
        ok, why = False, "wrong password"
    elif user.disabled:
        ok, why = False, "account disabled"
    else:
        ok, why = True, ""
    if not ok or user is None:
        _failed(db, username, ip, why)
        db.commit()
        raise AuthError(401, "wrong user name or password (or the account is disabled)")
    token = secrets.token_urlsafe(32)
    row = LoginSession(token_hash=_hash(token), csrf=secrets.token_urlsafe(32), user_id=user.id)
    db.add(row)
    db.add(AuditEntry(user_id=user.id, action="login", target=f"user:{user.id}", detail={"ip": ip[:64]}))
    db.commit()
    return token, row, user


def session_for(db: Session, token: str | None) -> tuple[LoginSession, User]:
    """The signed-in session of a cookie token (its last use refreshed), or AuthError(401)."""
    if not token:
        raise AuthError(401, "not signed in")
    row = db.scalar(select(LoginSession).where(LoginSession.token_hash == _hash(token)))
    if row is None:
        raise AuthError(401, "not signed in (or signed out)")
    now = utcnow()
    idle = (now - _aware(row.last_seen)).total_seconds()
    age = (now - _aware(row.created_at)).total_seconds()
    user = db.get(User, row.user_id)
    if idle > IDLE_TIMEOUT_S or age > MAX_AGE_S or user is None or user.disabled:
        db.delete(row)
        db.commit()
        raise AuthError(401, "signed out after a period of inactivity" if idle > IDLE_TIMEOUT_S else "signed out")
    # Written at most once a minute: every page load need not be a write.
    if idle > 60:
        row.last_seen = now
        db.commit()
    return row, user


def logout(db: Session, token: str | None) -> None:
    if token:
        row = db.scalar(select(LoginSession).where(LoginSession.token_hash == _hash(token)))
        if row is not None:
            db.add(AuditEntry(user_id=row.user_id, action="logout", target=f"user:{row.user_id}", detail={}))
            db.delete(row)
            db.commit()


def end_sessions_of(db: Session, user_id: int) -> None:
    """Sign a user out everywhere (disabled, or password reset)."""
    db.execute(delete(LoginSession).where(LoginSession.user_id == user_id))


def same_secret(a: str | None, b: str | None) -> bool:
    """Constant-time equality of two secrets given as text (any text: compare_digest refuses non-ASCII str)."""
    return bool(a) and bool(b) and hmac.compare_digest(str(a).encode(), str(b).encode())


def check_csrf(row: LoginSession, given: str | None) -> None:
    if not same_secret(given, row.csrf):
        raise AuthError(403, "missing or wrong CSRF token: reload the page and try again")


def require(user: User, *roles: Role) -> None:
    if user.role not in roles:
        raise AuthError(403, f"this needs the role {' or '.join(r.value for r in roles)}; you are {user.role.value}")


class Logins:
    """Sign-ins checked in the last ``TTL_S``, in memory: the e-stop's fast
    path (no database round trip before the loop is told). A session signed
    out, disabled or timed out leaves within ``TTL_S``; the e-stop's full
    check follows anyway."""

    TTL_S = 30.0

    def __init__(self):
        self._known: dict[str, tuple[str, float, int]] = {}

    def remember(self, token: str | None, row: LoginSession) -> None:
        import time

        if token:
            self._known[_hash(token)] = (row.csrf, time.monotonic() + self.TTL_S, row.user_id)

    def forget(self, token: str | None) -> None:
        if token:
            self._known.pop(_hash(token), None)

    def fast_check(self, token: str | None, csrf: str | None) -> int | None:
        """The user id of a recently checked sign-in with this CSRF token, or None."""
        import time

        if not token or not csrf:
            return None
        known = self._known.get(_hash(token))
        if known is None or known[1] <= time.monotonic() or not same_secret(known[0], csrf):
            return None
        return known[2]
