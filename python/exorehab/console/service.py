"""What the console does, once: every operation the pages and the JSON API
offer, with its authorization check and its audit entry. The routes
(``api.py``, ``pages.py``) only parse requests and render answers.

Authorization, after HELIOS's profiles (document 002):

| action | admin | engineer | therapist |
|---|---|---|---|
| see a patient, its sessions, export it | all | assigned | own or shared |
| create a patient | yes | no | yes (own) |
| edit a patient, its range of motion | all | no | own or shared |
| delete a patient | all | no | own |
| share / assign a patient | all | no | own |
| prescribe | all | no | own or shared |
| prepare a session (device, controller, gains, limits) | all | assigned | own or shared |
| start, pause, resume, stop a session | all | assigned | own or shared |
| e-stop, reset a fault | anyone who can see the session |
| accounts, audit log | yes | no | no |

A patient one may not see does not exist for them: 404, never 403, so ids
cannot be probed.
"""

from __future__ import annotations

import csv
import io
import json
import math
import secrets

from sqlalchemy import delete, func, select
from sqlalchemy.orm import Session

from exorehab import controllers, robots
from exorehab.console import exercises
from exorehab.console.accounts import create_user, hash_password
from exorehab.console.auth import AuthError, end_sessions_of, require
from exorehab.console.db import (
    AuditEntry,
    LoginSession,
    Patient,
    PatientAccess,
    Prescription,
    Role,
    SessionStatus,
    TherapySession,
    User,
    utcnow,
)
from exorehab.console.patients import PatientRecord, visible


class Invalid(ValueError):
    """A request refused field by field: ``fields`` maps each field to its reason."""

    def __init__(self, fields: dict[str, str]):
        self.fields = fields
        super().__init__("; ".join(f"{k}: {v}" for k, v in fields.items()))


def audit(db: Session, user: User | None, action: str, target: str, **detail) -> None:
    db.add(AuditEntry(user_id=None if user is None else user.id, action=action, target=target, detail=detail))


# Patients ---------------------------------------------------------------------------------------------------------


def patient(db: Session, user: User, pid: int) -> Patient:
    """The patient ``pid`` if ``user`` may see it, else 404."""
    p = db.scalar(visible(user).where(Patient.id == pid))
    if p is None:
        raise AuthError(404, f"patient {pid}: no such patient")
    return p


def who_sees(db: Session, p: Patient) -> set[int]:
    """The ids of the enabled users who may see patient ``p`` (the visibility rule of ``patients.visible``)."""
    admins = db.scalars(select(User.id).where(User.role == Role.admin, User.disabled.is_(False)))
    shared = db.scalars(select(PatientAccess.user_id).where(PatientAccess.patient_id == p.id))
    return {*admins, p.owner_id, *shared}


def _may_edit(db: Session, user: User, p: Patient) -> None:
    if user.role == Role.engineer:
        raise AuthError(403, "engineers prepare sessions; editing a patient's record is the therapist's")


def _record(p: Patient) -> dict:
    return {
        "pseudonym": p.pseudonym,
        "birth_year": p.birth_year,
        "sex": p.sex,
        "height_m": p.height_m,
        "mass_kg": p.mass_kg,
        "side": p.side,
        "diagnosis": p.diagnosis,
        "ashworth": dict(p.ashworth),
        "range_of_motion": {k: list(v) for k, v in p.range_of_motion.items()},
        "notes": p.notes,
        "robot": p.robot,
    }


def patient_json(p: Patient) -> dict:
    return {"id": p.id, **_record(p), "owner_id": p.owner_id, "created_at": p.created_at.isoformat()}


def parse_patient(data: dict) -> PatientRecord:
    from pydantic import ValidationError

    try:
        return PatientRecord.model_validate(data)
    except ValidationError as e:
        fields = {}
        for err in e.errors():
            loc = ".".join(str(x) for x in err["loc"]) or _field_of(err["msg"])
            fields[loc] = err["msg"].removeprefix("Value error, ")
        raise Invalid(fields) from None


def _field_of(msg: str) -> str:
    # A model-level check names its field first ("birth_year: …").
    text = msg.removeprefix("Value error, ")
    head = text.split(":", 1)[0]
    return head if head and " " not in head else "record"


def list_patients(db: Session, user: User, offset: int = 0, limit: int = 50, q: str = "") -> tuple[list[Patient], int]:
    query = visible(user)
    if q:
        query = query.where(Patient.pseudonym.contains(q, autoescape=True))  # % and _ are text, not wildcards
    total = db.scalar(select(func.count()).select_from(query.subquery()))
    rows = db.scalars(query.order_by(Patient.pseudonym).offset(offset).limit(limit)).all()
    return list(rows), int(total or 0)


def create_patient(db: Session, user: User, data: dict) -> Patient:
    require(user, Role.admin, Role.therapist)
    rec = parse_patient(data)
    if db.scalar(select(Patient).where(Patient.pseudonym == rec.pseudonym)) is not None:
        raise Invalid({"pseudonym": f"{rec.pseudonym!r} is already a patient's id"})
    p = Patient(**rec.model_dump(), owner_id=user.id)
    p.range_of_motion = {k: list(v) for k, v in rec.range_of_motion.items()}
    db.add(p)
    db.flush()
    audit(db, user, "patient.create", f"patient:{p.id}", pseudonym=p.pseudonym)
    db.commit()
    return p


def update_patient(db: Session, user: User, pid: int, data: dict) -> Patient:
    p = patient(db, user, pid)
    _may_edit(db, user, p)
    merged = _record(p) | data
    rec = parse_patient(merged)
    clash = db.scalar(select(Patient).where(Patient.pseudonym == rec.pseudonym, Patient.id != p.id))
    if clash is not None:
        raise Invalid({"pseudonym": f"{rec.pseudonym!r} is already a patient's id"})
    before = _record(p)
    for k, v in rec.model_dump().items():
        setattr(p, k, v)
    p.range_of_motion = {k: list(v) for k, v in rec.range_of_motion.items()}
    changed = sorted(k for k, v in _record(p).items() if before[k] != v)
    audit(db, user, "patient.edit", f"patient:{p.id}", fields=changed)
    if "range_of_motion" in changed:
        audit(db, user, "limits.change", f"patient:{p.id}", range_of_motion=p.range_of_motion)
    db.commit()
    return p


def delete_patient(db: Session, user: User, pid: int, data_dir) -> dict:
    """Delete a patient with their data: record, prescriptions, sessions and recordings."""
    p = patient(db, user, pid)
    if not (user.role == Role.admin or p.owner_id == user.id):
        raise AuthError(403, "only the patient's own therapist or an administrator deletes a patient")
    files = [s.recording for s in db.scalars(select(TherapySession).where(TherapySession.patient_id == p.id))]
    if any(s.status in ("starting", "running", "paused") for s in p_sessions(db, p.id)):
        raise Invalid({"patient": "a session of this patient is running; stop it first"})
    pseudonym = p.pseudonym
    db.execute(delete(TherapySession).where(TherapySession.patient_id == p.id))
    db.execute(delete(Prescription).where(Prescription.patient_id == p.id))
    db.execute(delete(PatientAccess).where(PatientAccess.patient_id == p.id))
    db.delete(p)
    audit(db, user, "patient.delete", f"patient:{pid}", pseudonym=pseudonym, recordings=len([f for f in files if f]))
    db.commit()
    removed = 0
    for f in files:
        if f:
            path = data_dir / "recordings" / f
            for q in (path, path.with_suffix(".png")):
                if q.exists():
                    q.unlink()
                    removed += q.suffix == ".mcap"
    return {"deleted": pid, "recordings_removed": removed}


def p_sessions(db: Session, pid: int) -> list[TherapySession]:
    return list(
        db.scalars(
            select(TherapySession).where(TherapySession.patient_id == pid).order_by(TherapySession.created_at.desc())
        )
    )


def export_patient(db: Session, user: User, pid: int, fmt: str) -> tuple[bytes, str]:
    """One patient's data: the record, prescriptions, sessions with metrics (JSON), or one row per session (CSV)."""
    p = patient(db, user, pid)
    sessions = p_sessions(db, pid)
    prescriptions = list(db.scalars(select(Prescription).where(Prescription.patient_id == pid)))
    audit(db, user, "patient.export", f"patient:{pid}", format=fmt)
    db.commit()
    if fmt == "json":
        doc = {
            "patient": patient_json(p),
            "prescriptions": [prescription_json(r) for r in prescriptions],
            "sessions": [session_json(s) for s in sessions],
        }
        return json.dumps(doc, indent=2, default=str).encode(), "application/json"
    if fmt == "csv":
        buf = io.StringIO()
        w = csv.writer(buf)
        head = ["session", "created_at", "exercise", "status", "controller", "device", "duration_s",
                "repetitions_done", "error_rms_all_deg", "hand_error_rms_cm", "force_mean_n", "score"]  # fmt: skip
        w.writerow(["pseudonym", *head])
        for s in sessions:
            m = s.metrics or {}
            w.writerow([p.pseudonym, s.id, s.created_at.isoformat(), s.exercise, s.status.value, s.controller,
                        s.device, *(m.get(k, "") for k in head[6:])])  # fmt: skip
        return buf.getvalue().encode(), "text/csv"
    raise Invalid({"format": f"{fmt!r} must be json or csv"})


def share_patient(db: Session, user: User, pid: int, username: str) -> User:
    p = patient(db, user, pid)
    if not (user.role == Role.admin or p.owner_id == user.id):
        raise AuthError(403, "only the patient's own therapist or an administrator shares a patient")
    other = db.scalar(select(User).where(User.username == username))
    if other is None or other.role == Role.admin:
        raise Invalid({"username": f"{username!r} is no therapist or engineer"})
    if db.get(PatientAccess, (p.id, other.id)) is None and other.id != p.owner_id:
        db.add(PatientAccess(patient_id=p.id, user_id=other.id))
    audit(db, user, "patient.share", f"patient:{p.id}", with_user=other.id, role=other.role.value)
    db.commit()
    return other


# Prescriptions ----------------------------------------------------------------------------------------------------


def prescription_json(r: Prescription) -> dict:
    ex = exercises.LIBRARY.get(r.exercise)
    return {
        "id": r.id,
        "patient_id": r.patient_id,
        "exercise": r.exercise,
        "title": ex.title if ex else r.exercise,
        "params": r.params,
        "active": r.active,
        "created_at": r.created_at.isoformat(),
    }


def prescribe(db: Session, user: User, pid: int, exercise: str, params: dict) -> Prescription:
    p = patient(db, user, pid)
    if user.role == Role.engineer:
        raise AuthError(403, "prescribing is the therapist's")
    robot = robots.by_name(p.robot)
    try:
        clean, _ = exercises.plan(exercise, params, robot, p.range_of_motion)
    except exercises.ExerciseError as e:
        raise Invalid(e.fields) from None
    r = Prescription(patient_id=p.id, exercise=exercise, params=clean, created_by=user.id)
    db.add(r)
    db.flush()
    audit(db, user, "prescription.create", f"patient:{p.id}", prescription=r.id, exercise=exercise, params=clean)
    db.commit()
    return r


# Sessions ---------------------------------------------------------------------------------------------------------


def session_json(s: TherapySession) -> dict:
    return {
        "id": s.id,
        "patient_id": s.patient_id,
        "prescription_id": s.prescription_id,
        "exercise": s.exercise,
        "params": s.params,
        "controller": s.controller,
        "gains": s.gains,
        "device": s.device,
        "limits": s.limits,
        "status": s.status.value,
        "created_at": s.created_at.isoformat(),
        "started_at": s.started_at.isoformat() if s.started_at else None,
        "ended_at": s.ended_at.isoformat() if s.ended_at else None,
        "recording": s.recording,
        "fault": s.fault,
        "message": s.message,
        "metrics": s.metrics,
    }


def therapy_session(db: Session, user: User, sid: int) -> tuple[TherapySession, Patient]:
    s = db.get(TherapySession, sid)
    if s is None:
        raise AuthError(404, f"session {sid}: no such session")
    try:
        p = patient(db, user, s.patient_id)
    except AuthError:
        raise AuthError(404, f"session {sid}: no such session") from None
    return s, p


def check_device(device: str) -> str:
    if device == "sim":
        return device
    if not isinstance(device, str) or not device.startswith("udp://"):
        raise Invalid({"device": f"{device!r}: 'sim' (the simulated device) or udp://HOST:PORT"})
    host, _, port = device[6:].rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise Invalid({"device": f"{device!r}: udp://HOST:PORT with a port in 1–65535"})
    return device


def check_gains(controller: str, gains: dict) -> dict:
    if not isinstance(gains, dict):
        raise Invalid({"gains": 'a JSON object of the controller\'s parameters, e.g. {"k1": 15}'})
    try:
        controllers.by_name(controller, **gains)
    except ValueError as e:
        raise Invalid({"gains": str(e)}) from None
    return gains


def prepare(db: Session, user: User, pid: int, data: dict) -> TherapySession:
    """A session prepared from a prescription (or a library exercise): the
    device, the controller and its gains, and the limits (the patient's
    range, narrowed further if the engineer asks)."""
    p = patient(db, user, pid)
    robot = robots.by_name(p.robot)
    errors: dict[str, str] = {}
    presc = None
    # The engineer's customisation of the exercise: parameters over the prescription's (JSON text from a form).
    overrides = data.get("params") or {}
    if isinstance(overrides, str):
        try:
            overrides = json.loads(overrides) if overrides.strip() else {}
        except json.JSONDecodeError as e:
            raise Invalid({"params": f"not JSON: {e}"}) from None
    if not isinstance(overrides, dict):
        raise Invalid({"params": 'a JSON object of the exercise\'s parameters, e.g. {"repetitions": 3}'})
    if data.get("prescription_id") not in (None, ""):
        try:
            presc = db.get(Prescription, int(data["prescription_id"]))
        except (TypeError, ValueError):
            presc = None
        if presc is None or presc.patient_id != p.id:
            raise Invalid({"prescription_id": f"{data['prescription_id']!r}: no such prescription of this patient"})
        exercise, params = presc.exercise, dict(presc.params) | overrides
    else:
        exercise, params = data.get("exercise") or "", dict(overrides)
    plan = None
    try:
        params, plan = exercises.plan(exercise, params, robot, p.range_of_motion)
    except exercises.ExerciseError as e:
        errors |= e.fields
    device = data.get("device") or "sim"
    try:
        check_device(device)
    except Invalid as e:
        errors |= e.fields
    controller = data.get("controller") or (plan.controller if plan else "BITDE-R")
    if controller not in controllers.names():
        errors["controller"] = f"{controller!r} is not a controller: {', '.join(controllers.names())}"
    gains = data.get("gains") or {}
    if isinstance(gains, str):
        try:
            gains = json.loads(gains) if gains.strip() else {}
        except json.JSONDecodeError as e:
            errors["gains"] = f"not JSON: {e}"
            gains = {}
    if "controller" not in errors and "gains" not in errors:
        try:
            check_gains(controller, gains)
        except Invalid as e:
            errors |= e.fields
    limits = _limits(robot, p, data, errors, exercise)
    if errors:
        raise Invalid(errors)
    s = TherapySession(
        patient_id=p.id,
        prescription_id=presc.id if presc else None,
        exercise=exercise,
        params=params,
        controller=controller,
        gains=gains,
        device=device,
        limits=limits,
        status=SessionStatus.prepared,
        prepared_by=user.id,
        message="",
        metrics={},
        view_key=secrets.token_urlsafe(24),
    )
    db.add(s)
    db.flush()
    audit(db, user, "session.prepare", f"session:{s.id}", patient=p.id, exercise=exercise, device=device,
          controller=controller)  # fmt: skip
    audit(db, user, "limits.change", f"session:{s.id}", limits=limits)
    db.commit()
    return s


def _limits(robot, p: Patient, data: dict, errors: dict, exercise: str) -> dict:
    """The session's joint limits: the patient's range (the robot's where none
    is recorded; the robot's alone to measure the range), optionally
    narrowed by ``max_speed_deg_s`` and ``max_torque_pct``."""
    lo, hi = exercises.patient_range(robot, None if exercise == "measure_range" else p.range_of_motion)
    out = {"lower": [float(x) for x in lo], "upper": [float(x) for x in hi]}
    for key in ("max_speed_deg_s", "max_torque_pct"):
        raw = data.get(key)
        if raw in (None, ""):
            continue
        try:
            v = float(raw)
            if not (math.isfinite(v) and v > 0):
                raise ValueError
        except (TypeError, ValueError):
            errors[key] = f"{raw!r} must be a positive number"
            continue
        if key == "max_speed_deg_s":
            out["velocity"] = [min(math.radians(v), float(t)) for t in robot.velocity_limit]
        else:
            if v > 100:
                errors[key] = f"{v:g} % is above the robot's own torque limit (100 %)"
                continue
            out["torque"] = [float(e) * v / 100 for e in robot.effort_limit]
    return out


def mark(db: Session, s: TherapySession, status: SessionStatus, **fields) -> None:
    s.status = status
    for k, v in fields.items():
        setattr(s, k, v)
    db.commit()


# Accounts (administrators) ----------------------------------------------------------------------------------------


def user_json(u: User) -> dict:
    return {"id": u.id, "username": u.username, "role": u.role.value, "disabled": u.disabled,
            "created_at": u.created_at.isoformat()}  # fmt: skip


def add_user(db: Session, admin: User, username: str, password: str, role: str) -> User:
    require(admin, Role.admin)
    if role not in Role.__members__:
        raise Invalid({"role": f"{role!r} must be admin, engineer or therapist"})
    try:
        u = create_user(db, username, password, Role(role), by=admin.id)
    except ValueError as e:
        field = str(e).split(":", 1)[0]
        raise Invalid({field if field in ("username", "password") else "username": str(e)}) from None
    db.commit()
    return u


def _account(db: Session, admin: User, uid: int) -> User:
    """User ``uid``, for an administrator's action on it."""
    require(admin, Role.admin)
    u = db.get(User, uid)
    if u is None:
        raise AuthError(404, f"user {uid}: no such user")
    return u


def set_disabled(db: Session, admin: User, uid: int, disabled: bool) -> User:
    u = _account(db, admin, uid)
    if u.id == admin.id and disabled:
        raise Invalid({"user": "you cannot disable your own account"})
    u.disabled = disabled
    if disabled:
        end_sessions_of(db, u.id)
    audit(db, admin, "user.disable" if disabled else "user.enable", f"user:{u.id}")
    db.commit()
    return u


def reset_password(db: Session, admin: User, uid: int, password: str) -> User:
    u = _account(db, admin, uid)
    try:
        u.password_hash = hash_password(password)
    except ValueError as e:
        raise Invalid({"password": str(e)}) from None
    end_sessions_of(db, u.id)
    audit(db, admin, "user.password_reset", f"user:{u.id}")
    db.commit()
    return u


def audit_log(db: Session, admin: User, offset: int = 0, limit: int = 100) -> list[AuditEntry]:
    require(admin, Role.admin)
    return list(db.scalars(select(AuditEntry).order_by(AuditEntry.id.desc()).offset(offset).limit(limit)))


def audit_json(a: AuditEntry) -> dict:
    return {"id": a.id, "at": a.at.isoformat(), "user_id": a.user_id, "action": a.action, "target": a.target,
            "detail": a.detail}  # fmt: skip


def active_logins(db: Session) -> int:
    return int(db.scalar(select(func.count()).select_from(LoginSession)) or 0)


def now():
    return utcnow()
