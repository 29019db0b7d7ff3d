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

from sqlalchemy import (
    JSON,
    Boolean,
    DateTime,
    Enum,
    ForeignKey,
    Integer,
    String,
    Text,
    TypeDecorator,
    create_engine,
    event,
)
from sqlalchemy.engine import Engine
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column

#: The SQLite file in a data directory.
SQLITE_NAME = "console.sqlite"


def utcnow() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


class UTCDateTime(TypeDecorator):
    """A timezone-aware UTC time on every backend: SQLite keeps no zone and
    reads back naive times, which then cannot be compared with aware ones."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value, dialect):
        if value is not None and value.tzinfo is None:
            raise ValueError(f"{value!r}: a naive time; the console stores UTC times only")
        return None if value is None else value.astimezone(dt.UTC)

    def process_result_value(self, value, dialect):
        return None if value is None else value.replace(tzinfo=dt.UTC) if value.tzinfo is None else value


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
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow, nullable=False)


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
    #: The clinic's robot whose joints the per-joint fields name.
    robot: Mapped[str] = mapped_column(String(32), default="ets_marse", nullable=False)
    #: The therapist whose patient it is.
    owner_id: Mapped[int] = mapped_column(ForeignKey("users.id"), nullable=False)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow, nullable=False)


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
    at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow, nullable=False)
    #: None for an action of the command line (init-admin).
    user_id: Mapped[int | None] = mapped_column(ForeignKey("users.id"), nullable=True)
    action: Mapped[str] = mapped_column(String(64), nullable=False)
    target: Mapped[str] = mapped_column(String(128), default="", nullable=False)
    detail: Mapped[dict] = mapped_column(JSON, default=dict, nullable=False)


class LoginSession(Base):
    """A signed-in browser: the cookie carries a random token whose SHA-256
    is stored (a stolen database holds no usable token), with the CSRF token
    every state-changing request must echo and the time of its last use
    (idle timeout)."""

    __tablename__ = "login_sessions"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    token_hash: Mapped[str] = mapped_column(String(64), unique=True, nullable=False)
    csrf: Mapped[str] = mapped_column(String(64), nullable=False)
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"), nullable=False, index=True)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow, nullable=False)
    last_seen: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow, nullable=False)


class Prescription(Base):
    """An exercise of the library (``exercises.LIBRARY``) with its parameters,
    checked against the patient's range of motion and the robot's limits."""

    __tablename__ = "prescriptions"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    patient_id: Mapped[int] = mapped_column(ForeignKey("patients.id", ondelete="CASCADE"), nullable=False, index=True)
    exercise: Mapped[str] = mapped_column(String(64), nullable=False)
    params: Mapped[dict] = mapped_column(JSON, default=dict, nullable=False)
    created_by: Mapped[int] = mapped_column(ForeignKey("users.id"), nullable=False)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow, nullable=False)
    active: Mapped[bool] = mapped_column(Boolean, default=True, nullable=False)


class SessionStatus(enum.StrEnum):
    """A therapy session's life: prepared → starting → running ⇄ paused →
    completed (its course run), stopped (by the therapist), estopped, failed
    (the device or the loop), or interrupted (the server went down mid-session;
    the recording up to then is kept)."""

    prepared = "prepared"
    starting = "starting"
    running = "running"
    paused = "paused"
    completed = "completed"
    stopped = "stopped"
    estopped = "estopped"
    failed = "failed"
    interrupted = "interrupted"


#: The statuses of a session whose loop may be running.
LIVE_STATUSES = (SessionStatus.starting, SessionStatus.running, SessionStatus.paused)


class TherapySession(Base):
    """One session on the robot: what was run (exercise, parameters,
    controller, device, limits), by whom, how it ended, its recording (the
    runtime's MCAP file, under the data directory) and its metrics."""

    __tablename__ = "therapy_sessions"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    patient_id: Mapped[int] = mapped_column(ForeignKey("patients.id", ondelete="CASCADE"), nullable=False, index=True)
    prescription_id: Mapped[int | None] = mapped_column(
        ForeignKey("prescriptions.id", ondelete="SET NULL"), nullable=True
    )
    exercise: Mapped[str] = mapped_column(String(64), nullable=False)
    params: Mapped[dict] = mapped_column(JSON, default=dict, nullable=False)
    controller: Mapped[str] = mapped_column(String(64), nullable=False)
    gains: Mapped[dict] = mapped_column(JSON, default=dict, nullable=False)
    device: Mapped[str] = mapped_column(String(128), nullable=False)
    limits: Mapped[dict] = mapped_column(JSON, default=dict, nullable=False)
    status: Mapped[SessionStatus] = mapped_column(
        Enum(SessionStatus, name="session_status"), default=SessionStatus.prepared, nullable=False, index=True
    )
    prepared_by: Mapped[int] = mapped_column(ForeignKey("users.id"), nullable=False)
    started_by: Mapped[int | None] = mapped_column(ForeignKey("users.id"), nullable=True)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow, nullable=False)
    started_at: Mapped[dt.datetime | None] = mapped_column(UTCDateTime(), nullable=True)
    ended_at: Mapped[dt.datetime | None] = mapped_column(UTCDateTime(), nullable=True)
    #: The MCAP file, relative to the data directory's recordings/.
    recording: Mapped[str | None] = mapped_column(String(255), nullable=True)
    fault: Mapped[str | None] = mapped_column(String(64), nullable=True)
    message: Mapped[str] = mapped_column(Text, default="", nullable=False)
    metrics: Mapped[dict] = mapped_column(JSON, default=dict, nullable=False)
    #: The patient's screen's key: with it, a second device (no account) shows this session's scene and nothing else.
    view_key: Mapped[str | None] = mapped_column(String(64), nullable=True)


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
