"""Accounts: argon2id password hashes (argon2-cffi's defaults, RFC 9106's
second recommended option), users created with a role, every creation in the
audit log. There is no default account and no default password: the first
administrator is made by ``exorehab console init-admin``."""

from __future__ import annotations

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError
from sqlalchemy import select
from sqlalchemy.orm import Session

from exorehab.console.db import AuditEntry, Role, User

_HASHER = PasswordHasher()

#: Shortest password accepted (NIST SP 800-63B's minimum for a chosen secret).
MIN_PASSWORD_LENGTH = 8
#: Longest: argon2 takes any length, but a megabyte "password" is an attack on the server's time.
MAX_PASSWORD_LENGTH = 256


def check_password(password: str) -> str:
    """The password, if acceptable; else an error saying why (never the password itself)."""
    if not isinstance(password, str):
        raise ValueError("password: must be text")
    if len(password) < MIN_PASSWORD_LENGTH:
        raise ValueError(f"password: at least {MIN_PASSWORD_LENGTH} characters, got {len(password)}")
    if len(password) > MAX_PASSWORD_LENGTH:
        raise ValueError(f"password: at most {MAX_PASSWORD_LENGTH} characters, got {len(password)}")
    if password != password.strip():
        raise ValueError("password: must not begin or end with spaces (a pasted newline, most often)")
    return password


def hash_password(password: str) -> str:
    return _HASHER.hash(check_password(password))


def verify_password(password_hash: str, password: str) -> bool:
    try:
        return _HASHER.verify(password_hash, password)
    except (VerificationError, InvalidHashError):
        return False


def check_username(username: str) -> str:
    if not isinstance(username, str) or not username.strip():
        raise ValueError("username: must not be empty")
    if len(username) > 64 or not all(c.isalnum() or c in "._-" for c in username):
        raise ValueError(f"username: {username!r} must be 1–64 letters, digits, '.', '_' or '-'")
    return username


def create_user(db: Session, username: str, password: str, role: Role, by: int | None = None) -> User:
    """A new account, recorded in the audit log (``by``: who made it; None = the command line)."""
    check_username(username)
    if db.scalar(select(User).where(User.username == username)) is not None:
        raise ValueError(f"username: {username!r} is taken")
    user = User(username=username, password_hash=hash_password(password), role=Role(role))
    db.add(user)
    db.flush()
    db.add(AuditEntry(user_id=by, action="user.create", target=f"user:{user.id}", detail={"role": user.role.value}))
    return user
