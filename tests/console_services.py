"""The services the console's tests need: a fresh, empty database per test
(SQLite and PostgreSQL) and a headless Chromium driven by Playwright.

tests/conftest.py loads this module as a pytest plugin, so every test may
take its fixtures (``database_url``, ``browser``, ``page``) as arguments,
with no import (importing a fixture by name would make ruff report each test
that takes it as a redefinition, F811); the helpers are imported::

    from console_services import chromium_path, require_postgres_url

PostgreSQL: ``EXOREHAB_TEST_POSTGRES_URL`` names a server whose user may
create databases (``tools/pg_test_server.sh start`` makes one and prints the
line to export; .ci/run does it). Without it the PostgreSQL cases are skipped,
unless ``CI`` or ``EXOREHAB_REQUIRE_POSTGRES=1`` is set: then they fail, so
CI never passes by skipping them.

Chromium: Debian's (``/usr/bin/chromium``, apt-get install chromium), never
a browser Playwright downloads. Without it the browser tests are skipped,
unless ``EXOREHAB_REQUIRE_BROWSER=1`` is set (.ci/run sets it): then they fail.
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import pathlib
import secrets
from collections.abc import Iterator
from typing import NoReturn

import pytest

#: The server the PostgreSQL cases run on: postgresql+psycopg://USER:PASS@HOST:PORT/DB.
POSTGRES_ENV = "EXOREHAB_TEST_POSTGRES_URL"
#: Debian's Chromium (package chromium).
CHROMIUM = pathlib.Path("/usr/bin/chromium")
#: Chromium's switches for a headless run in a container, as root, with no GPU
#: and no network but the console's own: no sandbox (root), software WebGL,
#: no background calls home (updates, sync, QUIC), /tmp instead of a small /dev/shm.
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-dev-shm-usage",
]


def _flag(name: str) -> bool:
    return os.environ.get(name, "").strip().lower() not in ("", "0", "false", "no")


def postgres_url() -> str | None:
    """The test server's URL (``EXOREHAB_TEST_POSTGRES_URL``), or None."""
    return os.environ.get(POSTGRES_ENV, "").strip() or None


def postgres_required() -> bool:
    """True on CI (``CI`` set) or with ``EXOREHAB_REQUIRE_POSTGRES=1``: a missing server fails the tests."""
    return _flag("CI") or _flag("EXOREHAB_REQUIRE_POSTGRES")


def chromium_path() -> str | None:
    """Debian's Chromium, if installed."""
    return str(CHROMIUM) if CHROMIUM.exists() and os.access(CHROMIUM, os.X_OK) else None


def browser_required() -> bool:
    """True with ``EXOREHAB_REQUIRE_BROWSER=1``: a missing Chromium fails the tests."""
    return _flag("EXOREHAB_REQUIRE_BROWSER")


def _missing(what: str, required: bool, why: str) -> NoReturn:
    if required:
        pytest.fail(f"{what}: {why}", pytrace=False)
    pytest.skip(f"{what}: {why}")


def require_postgres_url() -> str:
    """The test server's URL; else the test is skipped (failed on CI)."""
    url = postgres_url()
    if url is None:
        _missing(
            "PostgreSQL",
            postgres_required(),
            f'{POSTGRES_ENV} is not set (start a server: eval "$(tools/pg_test_server.sh start)")',
        )
    if importlib.util.find_spec("psycopg") is None:
        _missing("PostgreSQL", postgres_required(), "the psycopg driver is not installed (pyproject.toml)")
    return url


@contextlib.contextmanager
def fresh_postgres_database(server_url: str) -> Iterator[str]:
    """A new, empty database on the server of ``server_url`` (CREATE DATABASE
    test_<random>, connecting to the URL's own database); yields its URL
    (password included) and drops it after, closing whatever connections a
    test left open on it (DROP DATABASE … WITH (FORCE), PostgreSQL 13+)."""
    import sqlalchemy as sa

    server = sa.engine.make_url(server_url)
    name = f"test_{secrets.token_hex(6)}"
    admin = sa.create_engine(server, isolation_level="AUTOCOMMIT", poolclass=sa.pool.NullPool)
    try:
        with admin.connect() as c:
            c.execute(sa.text(f'CREATE DATABASE "{name}"'))
    except sa.exc.DBAPIError as e:  # no server, a wrong password, no right to create a database
        admin.dispose()
        safe = server.render_as_string(hide_password=True)
        raise RuntimeError(f"{POSTGRES_ENV}={safe}: cannot create a test database: {e.orig or e}") from e
    try:
        yield server.set(database=name).render_as_string(hide_password=False)
    finally:
        with admin.connect() as c:
            c.execute(sa.text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        admin.dispose()


@pytest.fixture(params=["sqlite", "postgresql"])
def database_url(request, tmp_path) -> Iterator[str]:
    """A fresh, empty database for this test, once on each backend: an
    SQLite file under tmp_path, and a new PostgreSQL database (dropped after)."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'console.sqlite'}"
        return
    server = require_postgres_url()
    try:
        ctx = fresh_postgres_database(server)
        url = ctx.__enter__()
    except RuntimeError as e:
        pytest.fail(str(e), pytrace=False)  # a server named but not answering is a failure, always
    try:
        yield url
    finally:
        ctx.__exit__(None, None, None)


@pytest.fixture(scope="module")
def browser():
    """Debian's Chromium, headless, through Playwright's sync API (one per
    test module; make a context per test: ``browser.new_context()``). Module
    scope, not session: Playwright's sync API keeps an event loop running in
    the main thread while it is started, and a later test's ``asyncio.run``
    refuses to start under it."""
    path = chromium_path()
    if path is None:
        _missing("Chromium", browser_required(), f"{CHROMIUM} is missing (apt-get install chromium)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError as e:
        _missing("Chromium", browser_required(), f"the playwright package is missing ({e})")
    p = sync_playwright().start()
    try:
        b = p.chromium.launch(executable_path=path, headless=True, args=CHROMIUM_ARGS)
    except Exception:
        p.stop()
        raise
    try:
        yield b
    finally:
        b.close()
        p.stop()


@pytest.fixture
def page(browser):
    """A page in a fresh browser context (no cookies nor storage from another test)."""
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    try:
        yield context.new_page()
    finally:
        context.close()


# The console app ---------------------------------------------------------------------------------------------------

#: Passwords of the test clinic's accounts (never a default of the app: these are made by the test).
PASSWORDS = {"admin": "admin-pass-1", "ana": "ana-pass-12", "ben": "ben-pass-12", "eva": "eva-pass-12"}
ROLES = {"admin": "admin", "ana": "therapist", "ben": "therapist", "eva": "engineer"}

PATIENT = {
    "pseudonym": "P-100",
    "birth_year": 1960,
    "sex": "male",
    "height_m": 1.75,
    "mass_kg": 80.0,
    "side": "right",
    "diagnosis": "stroke",
    "ashworth": {"elbow_fe": "1+"},
    "range_of_motion": {"elbow_fe": [0.3, 1.9]},
    "notes": "",
}


class Clinic:
    """A console app on a fresh database, with four accounts: an administrator,
    two therapists (ana, ben) and an engineer (eva)."""

    def __init__(self, data_dir: pathlib.Path, url: str | None):
        from sqlalchemy.orm import Session

        from exorehab.console import accounts, db
        from exorehab.console.app import Config, create_app

        self.data_dir = data_dir
        self.app = create_app(Config(data_dir=data_dir, database_url=url))
        self.console = self.app.state.console
        with Session(self.console.engine) as s:
            self.ids = {}
            for name, pw in PASSWORDS.items():
                self.ids[name] = accounts.create_user(s, name, pw, db.Role(ROLES[name])).id
            s.commit()

    def client(self, who: str | None = None):
        """A TestClient, signed in as ``who`` (its CSRF token in ``.csrf`` and sent on every request)."""
        from fastapi.testclient import TestClient

        c = TestClient(self.app, base_url="http://testserver")
        c.csrf = None
        if who is not None:
            r = c.post("/api/login", json={"username": who, "password": PASSWORDS[who]})
            assert r.status_code == 200, r.text
            c.csrf = r.json()["csrf"]
            c.headers["X-CSRF-Token"] = c.csrf
        return c


@pytest.fixture
def clinic(tmp_path, database_url) -> Iterator[Clinic]:
    """The console on a fresh database of each backend (``database_url``)."""
    c = Clinic(tmp_path / "data", database_url)
    try:
        yield c
    finally:
        c.console.engine.dispose()


@pytest.fixture
def sqlite_clinic(tmp_path) -> Iterator[Clinic]:
    """The console on a fresh SQLite database (tests that do not depend on the backend)."""
    c = Clinic(tmp_path / "data", None)
    try:
        yield c
    finally:
        c.console.engine.dispose()


def serving(app):
    """``app`` served by uvicorn on a free loopback port in a thread (``exorehab.console.server.serving``)."""
    from exorehab.console.server import serving as serve_in_thread

    return serve_in_thread(app)
