"""The console's database: one declarative model per clinical record, the
engine (SQLite in a data directory by default, PostgreSQL by URL) and the
migrations that build it (``migrations/``, Alembic: the schema is changed
only by a migration, never by ``create_all``).

The audit log is append-only below the application: the migration adds
triggers that refuse UPDATE and DELETE on it, so not even a bug in the app
(or a user with the database file and the sqlite3 shell, short of dropping
the triggers) rewrites history silently.
"""

from __future__ import annotations

import datetime as dt
import enum
import pathlib

from sqlalchemy import JSON, Boolean, DateTime, Enum, ForeignKey, Integer, String, Text, create_engine, event
from sqlalchemy.engine import Engine
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column

#: The SQLite file in a data directory.
SQLITE_NAME = "console.sqlite"


def utcnow() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


class Base(DeclarativeBase):
    pass


class Role(enum.StrEnum):
    """HELIOS's profiles (document 002): an administrator manages accounts and
    the patient database and reads the audit log; an engineer prepares
    sessions for the patients assigned to them; a therapist sees their own
    (or shared) patients, prescribes and runs sessions."""

    admin = "admin"
    engineer = "engineer"
    therapist = "therapist"


class User(Base):
    __tablename__ = "users"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    username: Mapped[str] = mapped_column(String(64), unique=True, nullable=False)
    #: An argon2id hash (accounts.hash_password); the password itself is never stored.
    password_hash: Mapped[str] = mapped_column(String(255), nullable=False)
    role: Mapped[Role] = mapped_column(Enum(Role, name="role"), nullable=False)
    disabled: Mapped[bool] = mapped_column(Boolean, default=False, nullable=False)
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow, nullable=False)


class Patient(Base):
    """A patient, pseudonymous: no name, an id the clinic assigns."""

    __tablename__ = "patients"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    pseudonym: Mapped[str] = mapped_column(String(64), unique=True, nullable=False)
    birth_year: Mapped[int] = mapped_column(Integer, nullable=False)
    sex: Mapped[str] = mapped_column(String(8), nullable=False)
    height_m: Mapped[float] = mapped_column(nullable=False)
    mass_kg: Mapped[float] = mapped_column(nullable=False)
    side: Mapped[str] = mapped_column(String(8), nullable=False)
    diagnosis: Mapped[str] = mapped_column(Text, default="", nullable=False)
    #: Modified Ashworth grade per joint name ("0", "1", "1+", "2", "3", "4").
    ashworth: Mapped[dict] = mapped_column(JSON, default=dict, nullable=False)
    #: Range of motion per joint name: [lower, upper] (rad), entered or measured.
    range_of_motion: Mapped[dict] = mapped_column(JSON, default=dict, nullable=False)
    notes: Mapped[str] = mapped_column(Text, default="", nullable=False)
    #: The therapist whose patient it is.
    owner_id: Mapped[int] = mapped_column(ForeignKey("users.id"), nullable=False)
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow, nullable=False)


class PatientAccess(Base):
    """A patient shared with another therapist, or assigned to an engineer."""

    __tablename__ = "patient_access"

    patient_id: Mapped[int] = mapped_column(ForeignKey("patients.id", ondelete="CASCADE"), primary_key=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"), primary_key=True)


class AuditEntry(Base):
    """One clinical or administrative action: who, when, what, on what.
    Append-only (the migration's triggers refuse UPDATE and DELETE)."""

    __tablename__ = "audit_log"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow, nullable=False)
    #: None for an action of the command line (init-admin).
    user_id: Mapped[int | None] = mapped_column(ForeignKey("users.id"), nullable=True)
    action: Mapped[str] = mapped_column(String(64), nullable=False)
    target: Mapped[str] = mapped_column(String(128), default="", nullable=False)
    detail: Mapped[dict] = mapped_column(JSON, default=dict, nullable=False)


def database_url(data_dir=None, url: str | None = None) -> str:
    """The database: ``url`` as given (postgresql://…), else the SQLite file
    in ``data_dir`` (made if need be)."""
    if url:
        return url
    if data_dir is None or not str(data_dir).strip():
        raise ValueError("data-dir: an empty path; name a folder (e.g. ~/exorehab-console) or give --database-url")
    from exorehab.schema import output_dir

    return f"sqlite:///{output_dir(pathlib.Path(data_dir).expanduser(), 'data directory') / SQLITE_NAME}"


def engine_for(url: str) -> Engine:
    """An engine on ``url``; SQLite gets WAL (readers never block the writer),
    enforced foreign keys and a busy timeout (two processes may share a file)."""
    engine = create_engine(url, future=True)
    if engine.dialect.name == "sqlite":

        @event.listens_for(engine, "connect")
        def _pragmas(conn, _record):
            cur = conn.cursor()
            cur.execute("PRAGMA journal_mode=WAL")
            cur.execute("PRAGMA foreign_keys=ON")
            cur.execute("PRAGMA busy_timeout=30000")
            cur.close()

    return engine


def _alembic_config(url: str):
    from alembic.config import Config

    cfg = Config()
    cfg.set_main_option("script_location", str(pathlib.Path(__file__).parent / "migrations"))
    cfg.set_main_option("sqlalchemy.url", url.replace("%", "%%"))
    return cfg


def upgrade(url: str, revision: str = "head") -> None:
    """Migrate the database at ``url`` up to ``revision`` (from empty, or from any older schema)."""
    from alembic import command

    try:
        command.upgrade(_alembic_config(url), revision)
    except Exception as e:  # a file that is no database, a server that does not answer, a broken schema
        raise ValueError(f"database {_safe(url)}: cannot be opened or migrated: {type(e).__name__}: {e}") from e


def downgrade(url: str, revision: str = "base") -> None:
    """Migrate the database at ``url`` down to ``revision``."""
    from alembic import command

    command.downgrade(_alembic_config(url), revision)


def _safe(url: str) -> str:
    """The URL without its password, for messages and logs."""
    from sqlalchemy.engine import make_url

    return make_url(url).render_as_string(hide_password=True)
