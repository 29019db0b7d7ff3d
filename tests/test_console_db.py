"""The console's data layer (issue 16, first part): migrations from empty,
down and up again; the first administrator from the command line, its
password hashed with argon2id and found nowhere in the database files; the
audit log append-only below the application; bad input refused in one line."""

import subprocess
import sys

import pytest
import sqlalchemy as sa
from sqlalchemy.orm import Session

from exorehab.console import accounts, db

TABLES = {"users", "patients", "patient_access", "audit_log"}
PASSWORD = "correct horse battery staple"


def _cli(*args, check=True):
    p = subprocess.run([sys.executable, "-m", "exorehab", "console", *args], capture_output=True, text=True)
    if check:
        assert p.returncode == 0, p.stderr
    return p


def test_migrations_upgrade_from_empty_downgrade_and_upgrade_again(tmp_path):
    url = db.database_url(tmp_path)
    for step in ("up", "down", "up"):
        (db.upgrade if step == "up" else db.downgrade)(url)
        names = set(sa.inspect(db.engine_for(url)).get_table_names())
        assert (TABLES <= names) == (step == "up"), (step, names)
    # The migrated schema is the models' schema: every model column exists.
    insp = sa.inspect(db.engine_for(url))
    for table in db.Base.metadata.sorted_tables:
        cols = {c["name"] for c in insp.get_columns(table.name)}
        assert {c.name for c in table.columns} == cols, table.name


def test_init_admin_creates_one_argon2_account_and_never_stores_the_password(tmp_path):
    pw = tmp_path / "pw.txt"
    pw.write_text(PASSWORD + "\n")
    data = tmp_path / "data"
    out = _cli("init-admin", "--username", "chief", "--data-dir", str(data), "--password-file", str(pw))
    assert "administrator 'chief' created" in out.stdout and PASSWORD not in out.stdout + out.stderr
    engine = db.engine_for(db.database_url(data))
    with Session(engine) as s:
        (user,) = s.scalars(sa.select(db.User)).all()
        assert user.role == db.Role.admin and not user.disabled
        assert user.password_hash.startswith("$argon2id$")
        assert accounts.verify_password(user.password_hash, PASSWORD)
        assert not accounts.verify_password(user.password_hash, PASSWORD + "!")
        (entry,) = s.scalars(sa.select(db.AuditEntry)).all()
        assert (entry.action, entry.target, entry.user_id) == ("user.create", f"user:{user.id}", None)
    engine.dispose()
    for f in data.iterdir():  # the database and its WAL: no clear password anywhere
        assert PASSWORD.encode() not in f.read_bytes(), f
    again = _cli("init-admin", "--username", "chief", "--data-dir", str(data), "--password-file", str(pw), check=False)
    assert again.returncode == 2 and "username: 'chief' is taken" in again.stderr


@pytest.mark.parametrize(
    ("username", "password", "message"),
    [
        ("chief", "short", "password: at least 8 characters"),
        ("chief", " padded password ", "must not begin or end with spaces"),
        ("bad name!", PASSWORD, "username: 'bad name!' must be"),
        ("", PASSWORD, "username: must not be empty"),
    ],
)
def test_init_admin_refuses_bad_input_in_one_line_before_any_work(tmp_path, username, password, message):
    pw = tmp_path / "pw.txt"
    pw.write_text(password + "\n")
    data = tmp_path / "data"
    p = _cli("init-admin", "--username", username, "--data-dir", str(data), "--password-file", str(pw), check=False)
    assert p.returncode == 2 and message in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert not (data / db.SQLITE_NAME).exists()  # refused before the database was made


def test_the_audit_log_refuses_update_and_delete_below_the_app(tmp_path):
    url = db.database_url(tmp_path)
    db.upgrade(url)
    engine = db.engine_for(url)
    with Session(engine) as s, s.begin():
        accounts.create_user(s, "ther", PASSWORD, db.Role.therapist)
    for sql in ("UPDATE audit_log SET action = 'nothing'", "DELETE FROM audit_log"):
        with pytest.raises(sa.exc.IntegrityError, match="append-only"), engine.begin() as c:
            c.execute(sa.text(sql))
    with Session(engine) as s:
        assert [e.action for e in s.scalars(sa.select(db.AuditEntry))] == ["user.create"]
    engine.dispose()


def test_a_file_that_is_no_database_stops_with_a_clear_message(tmp_path):
    (tmp_path / db.SQLITE_NAME).write_bytes(b"this is not a database" * 100)
    with pytest.raises(ValueError, match=r"cannot be opened or migrated"):
        db.upgrade(db.database_url(tmp_path))
    with pytest.raises(ValueError, match="data-dir: an empty path"):
        db.database_url("")


# --------------------------------------------------------------------------
# Patients: the record's checks and who sees whom
# --------------------------------------------------------------------------

from exorehab.console import patients  # noqa: E402

GOOD = {"pseudonym": "P-001", "birth_year": 1961, "sex": "F", "height_m": 1.64, "mass_kg": 61.0}


def test_a_patient_record_makes_the_simulators_subject():
    rec = patients.PatientRecord(**GOOD, ashworth={"elbow_fe": "1+", "wrist_fe": "0"})
    s = rec.subject()
    assert (s.sex, s.height_m, s.mass_kg, s.name) == ("F", 1.64, 61.0, "P-001")
    assert [sp.joint for sp in s._spastic] == ["elbow_fe"]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"birth_year": 1850}, "birth_year: 1850 must be between"),
        ({"height_m": 3.0}, "height_m"),
        ({"mass_kg": 5.0}, "mass_kg"),
        ({"sex": "X"}, "sex: 'X'"),
        ({"side": "up"}, "side: 'up'"),
        ({"pseudonym": "../x"}, "pseudonym"),
        ({"ashworth": {"knee": "1"}}, "ashworth: 'knee' is not a joint of ets_marse"),
        ({"ashworth": {"elbow_fe": "5"}}, "ashworth.elbow_fe: '5' must be one of"),
        ({"range_of_motion": {"elbow_fe": (1.0, 0.5)}}, "lower end must be below the upper"),
        ({"range_of_motion": {"elbow_fe": (-3.0, 1.0)}}, "outside the robot's range"),
    ],
)
def test_a_bad_patient_field_is_refused_naming_it(change, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        patients.PatientRecord(**{**GOOD, **change})


def test_a_therapist_sees_only_own_and_shared_patients_an_admin_all(tmp_path):
    url = db.database_url(tmp_path)
    db.upgrade(url)
    engine = db.engine_for(url)
    with Session(engine) as s, s.begin():
        admin = accounts.create_user(s, "admin", PASSWORD, db.Role.admin)
        a = accounts.create_user(s, "ther.a", PASSWORD, db.Role.therapist)
        b = accounts.create_user(s, "ther.b", PASSWORD, db.Role.therapist)
        eng = accounts.create_user(s, "eng", PASSWORD, db.Role.engineer)
        rec = patients.PatientRecord(**GOOD)
        fields = rec.model_dump(exclude={"robot"})
        pa = db.Patient(**{**fields, "pseudonym": "A1"}, owner_id=a.id)
        pb = db.Patient(**{**fields, "pseudonym": "B1"}, owner_id=b.id)
        s.add_all([pa, pb])
        s.flush()
        s.add(db.PatientAccess(patient_id=pb.id, user_id=eng.id))  # B1 assigned to the engineer
        ids = {u.username: u.id for u in (admin, a, b, eng)}
    with Session(engine) as s:

        def seen(name):
            return sorted(p.pseudonym for p in s.scalars(patients.visible(s.get(db.User, ids[name]))))

        assert seen("admin") == ["A1", "B1"]
        assert seen("ther.a") == ["A1"] and seen("ther.b") == ["B1"] and seen("eng") == ["B1"]
        s.get(db.User, ids["ther.b"]).disabled = True
        assert seen("ther.b") == []
    engine.dispose()
