"""The console's data layer on both of its backends, SQLite and PostgreSQL
(a fresh database per test, tests/console_services.py): migrations from
empty, down to nothing and up again; a user and a patient stored and read
back exactly; the audit log append-only below the application."""

import pathlib

import pytest
import sqlalchemy as sa
from console_services import require_postgres_url
from sqlalchemy.orm import Session

from exorehab.console import accounts, db, patients

TABLES = {"users", "patients", "patient_access", "audit_log"}
PASSWORD = "correct horse battery staple"


def backend(url: str) -> str:
    return sa.engine.make_url(url).get_backend_name()


def triggers(engine) -> set[str]:
    """The audit log's triggers, as the database lists them."""
    with engine.connect() as c:
        if engine.dialect.name == "sqlite":
            q = "SELECT name FROM sqlite_master WHERE type = 'trigger' AND tbl_name = 'audit_log'"
        else:
            q = "SELECT tgname FROM pg_trigger WHERE tgrelid = 'audit_log'::regclass AND NOT tgisinternal"
        return set(c.execute(sa.text(q)).scalars())


def postgres_leftovers(engine) -> dict:
    """What a PostgreSQL downgrade must remove besides the tables: enum types (role) and functions (the triggers')."""
    with engine.connect() as c:
        return {
            "types": c.execute(sa.text("SELECT typname FROM pg_type WHERE typtype = 'e'")).scalars().all(),
            "functions": c.execute(sa.text("SELECT proname FROM pg_proc WHERE pronamespace = 'public'::regnamespace"))
            .scalars()
            .all(),
        }


def head_revision() -> str:
    from alembic.script import ScriptDirectory

    return ScriptDirectory(str(pathlib.Path(db.__file__).parent / "migrations")).get_current_head()


def test_migrations_upgrade_from_empty_downgrade_to_nothing_and_upgrade_again(database_url):
    engine = db.engine_for(database_url)
    assert set(sa.inspect(engine).get_table_names()) == set()  # the fixture's database is empty
    for step in ("up", "down", "up"):
        (db.upgrade if step == "up" else db.downgrade)(database_url)
        names = set(sa.inspect(engine).get_table_names())
        if step == "up":
            assert TABLES <= names, names
            assert triggers(engine), "the audit log has no trigger"
            insp = sa.inspect(engine)
            for table in db.Base.metadata.sorted_tables:  # the migrated schema is the models'
                assert {c["name"] for c in insp.get_columns(table.name)} == {c.name for c in table.columns}
        else:
            assert names == {"alembic_version"}, names
            if engine.dialect.name == "postgresql":
                assert postgres_leftovers(engine) == {"types": [], "functions": []}
        engine.dispose()  # the next step sees the schema afresh
    with engine.connect() as c:
        assert c.execute(sa.text("SELECT version_num FROM alembic_version")).scalars().all() == [head_revision()]
    engine.dispose()


def columns_of(record: patients.PatientRecord) -> dict:
    """The record's fields that are columns of the patients table, as JSON gives them back (a range: a list)."""
    columns = {c.name for c in db.Patient.__table__.columns}
    return {k: v for k, v in record.model_dump(mode="json").items() if k in columns}


def _stored(engine):
    """An administrator, a therapist and an engineer (create_user, so audited), a
    patient of the therapist with every field filled, assigned to the engineer."""
    record = patients.PatientRecord(
        pseudonym="P-042.a",
        birth_year=1958,
        sex="M",
        height_m=1.785,
        mass_kg=82.25,
        side="left",
        diagnosis="AVC ischémique sylvien gauche — hémiparésie droite",
        ashworth={"elbow_fe": "1+", "wrist_fe": "2", "shoulder_vertical_fe": "0"},
        range_of_motion={"elbow_fe": (0.1, 1.9), "wrist_fe": (-0.5, 0.75)},
        notes='line 1\nline 2 "quoted" \\ backslash, tab\there',
    )
    with Session(engine) as s, s.begin():
        admin = accounts.create_user(s, "chief", PASSWORD, db.Role.admin)
        ther = accounts.create_user(s, "ther.a", PASSWORD, db.Role.therapist, by=admin.id)
        eng = accounts.create_user(s, "eng-1", PASSWORD, db.Role.engineer, by=admin.id)
        p = db.Patient(**columns_of(record), owner_id=ther.id)
        s.add(p)
        s.flush()
        s.add(db.PatientAccess(patient_id=p.id, user_id=eng.id))
        s.add(db.AuditEntry(user_id=ther.id, action="patient.create", target=f"patient:{p.id}", detail={"n": 1}))
        ids = {"chief": admin.id, "ther.a": ther.id, "eng-1": eng.id, "patient": p.id}
        created = {u.username: u.created_at for u in (admin, ther, eng)} | {"patient": p.created_at}
    return record, ids, created


def test_a_user_and_a_patient_round_trip_exactly(database_url):
    db.upgrade(database_url)
    engine = db.engine_for(database_url)
    record, ids, _ = _stored(engine)
    engine.dispose()
    engine = db.engine_for(database_url)  # a new engine: nothing comes from a cache
    with Session(engine) as s:
        users = {u.username: u for u in s.scalars(sa.select(db.User))}
        assert {n: (u.id, u.role, u.disabled) for n, u in users.items()} == {
            "chief": (ids["chief"], db.Role.admin, False),
            "ther.a": (ids["ther.a"], db.Role.therapist, False),
            "eng-1": (ids["eng-1"], db.Role.engineer, False),
        }
        for u in users.values():
            assert isinstance(u.role, db.Role)
            assert u.password_hash.startswith("$argon2id$") and accounts.verify_password(u.password_hash, PASSWORD)
            assert not accounts.verify_password(u.password_hash, PASSWORD.upper())
        (p,) = s.scalars(sa.select(db.Patient)).all()
        stored = {
            c.name: getattr(p, c.name) for c in db.Patient.__table__.columns if c.name not in ("id", "created_at")
        }
        assert stored == {**columns_of(record), "owner_id": ids["ther.a"]}
        assert type(p.height_m) is float and type(p.birth_year) is int
        # The record the form gave is the record read back: same subject for the simulator.
        again = patients.PatientRecord(**{k: v for k, v in stored.items() if k != "owner_id"})
        assert again == record
        assert [(a.patient_id, a.user_id) for a in s.scalars(sa.select(db.PatientAccess))] == [
            (ids["patient"], ids["eng-1"])
        ]
        audit = [(e.user_id, e.action, e.target, e.detail) for e in s.scalars(sa.select(db.AuditEntry).order_by("id"))]
        assert audit == [
            (None, "user.create", f"user:{ids['chief']}", {"role": "admin"}),
            (ids["chief"], "user.create", f"user:{ids['ther.a']}", {"role": "therapist"}),
            (ids["chief"], "user.create", f"user:{ids['eng-1']}", {"role": "engineer"}),
            (ids["ther.a"], "patient.create", f"patient:{ids['patient']}", {"n": 1}),
        ]

        def seen(name):
            return [q.pseudonym for q in s.scalars(patients.visible(s.get(db.User, ids[name])))]

        assert seen("chief") == seen("ther.a") == seen("eng-1") == ["P-042.a"]
    # The database itself refuses a second account of the same name, and on
    # PostgreSQL (its enum type) a role that is none of HELIOS's. (SQLite takes
    # any text there: SQLAlchemy 2 makes no CHECK constraint for an Enum.)
    refused = [
        "INSERT INTO users (username, password_hash, role, disabled, created_at) "
        "VALUES ('chief', 'x', 'admin', false, CURRENT_TIMESTAMP)"
    ]
    if engine.dialect.name == "postgresql":
        refused.append("UPDATE users SET role = 'superuser' WHERE username = 'chief'")
    for sql in refused:
        with pytest.raises(sa.exc.DBAPIError), engine.begin() as c:
            c.execute(sa.text(sql))
    engine.dispose()


def test_timestamps_round_trip_as_the_same_aware_instant(database_url):
    db.upgrade(database_url)
    engine = db.engine_for(database_url)
    _, ids, created = _stored(engine)
    with Session(engine) as s:
        back = {u.username: u.created_at for u in s.scalars(sa.select(db.User))}
        back["patient"] = s.get(db.Patient, ids["patient"]).created_at
        entry = s.scalars(sa.select(db.AuditEntry)).first()
        for name, value in back.items():
            assert value.tzinfo is not None and value.utcoffset() is not None, (name, value)
            assert value == created[name], name  # the same instant, to the microsecond
        assert entry.at <= db.utcnow()  # comparable with the app's clock
    engine.dispose()


REFUSED = {
    "update": "UPDATE audit_log SET action = 'nothing'",
    "delete": "DELETE FROM audit_log WHERE action = 'user.create'",
    # No WHERE: SQLite's truncate optimisation, which the triggers must disable.
    "delete all": "DELETE FROM audit_log",
}


@pytest.mark.parametrize("change", list(REFUSED))
def test_the_audit_log_refuses_update_and_delete_below_the_app(database_url, change):
    db.upgrade(database_url)
    engine = db.engine_for(database_url)
    _stored(engine)
    with pytest.raises(sa.exc.DBAPIError, match="audit_log is append-only"), engine.begin() as c:
        c.execute(sa.text(REFUSED[change]))
    # Nor through the ORM.
    with pytest.raises(sa.exc.DBAPIError, match="audit_log is append-only"), Session(engine) as s, s.begin():
        entry = s.scalars(sa.select(db.AuditEntry)).first()
        if change == "update":
            entry.action = "nothing"
        else:
            s.delete(entry)
    with Session(engine) as s:
        assert [e.action for e in s.scalars(sa.select(db.AuditEntry).order_by("id"))] == ["user.create"] * 3 + [
            "patient.create"
        ]
    engine.dispose()


def test_the_audit_logs_refusal_is_an_integrity_error_on_every_backend(database_url):
    db.upgrade(database_url)
    engine = db.engine_for(database_url)
    _stored(engine)
    for sql in REFUSED.values():
        with pytest.raises(sa.exc.IntegrityError, match="append-only"), engine.begin() as c:
            c.execute(sa.text(sql))
    engine.dispose()


def test_the_audit_log_cannot_be_emptied_at_once(database_url):
    """PostgreSQL's TRUNCATE fires no row trigger; SQLite has no TRUNCATE (its
    DELETE without WHERE, refused above, is the same thing)."""
    db.upgrade(database_url)
    engine = db.engine_for(database_url)
    _stored(engine)
    sql = "TRUNCATE audit_log" if backend(database_url) == "postgresql" else "DELETE FROM audit_log"
    try:
        with engine.begin() as c:
            c.execute(sa.text(sql))
    except sa.exc.DBAPIError as e:
        assert "append-only" in str(e)
    with engine.connect() as c:
        assert c.execute(sa.text("SELECT count(*) FROM audit_log")).scalar() == 4
    engine.dispose()


def test_a_server_that_refuses_the_password_stops_with_a_clear_message_without_it():
    url = sa.engine.make_url(require_postgres_url()).set(password="not-the-password")
    raw = url.render_as_string(hide_password=False)
    with pytest.raises(ValueError, match=r"cannot be opened or migrated: OperationalError") as e:
        db.upgrade(raw)
    assert "not-the-password" not in str(e.value) and "***" in str(e.value)


def test_the_database_fixture_gives_an_empty_database_each_time(database_url):
    """Each test its own database: nothing left from another test (they all made 'chief')."""
    engine = db.engine_for(database_url)
    assert sa.inspect(engine).get_table_names() == []
    if backend(database_url) == "postgresql":
        with engine.connect() as c:
            assert c.execute(sa.text("SELECT current_database()")).scalar().startswith("test_")
    engine.dispose()
