"""The console's pages (Jinja2, server-rendered; autoescaped, so every text a
user entered is shown as text). Forms post here with their ``csrf_token``
field; a refused field is shown next to itself. Every operation is
``service.py``'s, as the API's."""

from __future__ import annotations

import json
import secrets
from urllib.parse import quote

from fastapi import APIRouter, Depends, Request, Response
from fastapi.responses import HTMLResponse, RedirectResponse
from sqlalchemy import select

from exorehab import controllers, robots
from exorehab.console import auth, exercises, service
from exorehab.console.api import Ctx, client_ip, set_cookie, signed_in
from exorehab.console.db import Prescription, Role, SessionStatus, TherapySession, User

router = APIRouter(include_in_schema=False)

SEXES = ("female", "male")
SIDES = ("right", "left")


#: The pages' signed-in context: the API's (a 401 becomes a redirect to the sign-in page in app.py).
page_ctx = signed_in


async def form_of(request: Request, ctx: Ctx) -> dict:
    """The posted form, its CSRF field checked."""
    form = await request.form()
    given = form.get("csrf_token")
    auth.check_csrf(ctx.login, given if isinstance(given, str) else None)
    return {k: v for k, v in form.items() if k != "csrf_token"}


def render(request: Request, name: str, ctx: Ctx | None, status: int = 200, **values) -> HTMLResponse:
    t = request.app.state.templates
    base = {"user": ctx.user if ctx else None, "csrf": ctx.login.csrf if ctx else "", "Role": Role}
    return t.TemplateResponse(request, name, base | values, status_code=status)


def back(url: str) -> RedirectResponse:
    return RedirectResponse(url, status_code=303)


# Signing in -------------------------------------------------------------------------------------------------------


@router.get("/login")
def login_page(request: Request, next: str = "/", why: str = ""):
    token = secrets.token_urlsafe(32)
    r = render(request, "login.html", None, login_csrf=token, next=_local(next), why=why, error=None)
    r.set_cookie(auth.LOGIN_COOKIE, token, httponly=True, samesite="strict", path="/login", max_age=3600)
    return r


def _local(url: str) -> str:
    # Only a path of this site: never an open redirect.
    return url if url.startswith("/") and not url.startswith("//") else "/"


@router.post("/login")
async def login_post(request: Request):
    form = await request.form()
    given, cookie = form.get("login_csrf"), request.cookies.get(auth.LOGIN_COOKIE)
    nxt = _local(str(form.get("next") or "/"))
    if not auth.same_secret(str(given) if given else None, cookie):
        raise auth.AuthError(403, "the sign-in form expired or was not ours: reload it and try again")
    console = request.app.state.console
    with console.db() as db:
        try:
            token, row, user = auth.login(db, str(form.get("username", "")), str(form.get("password", "")),
                                          client_ip(request))  # fmt: skip
        except auth.AuthError as e:
            fresh = secrets.token_urlsafe(32)
            page = render(request, "login.html", None, status=e.status, login_csrf=fresh, next=nxt, why="",
                          error=e.message)  # fmt: skip
            page.set_cookie(auth.LOGIN_COOKIE, fresh, httponly=True, samesite="strict", path="/login", max_age=3600)
            return page
    r = back(nxt)
    set_cookie(r, token, console.cfg.secure_cookies)
    r.delete_cookie(auth.LOGIN_COOKIE, path="/login")
    return r


@router.post("/logout")
async def logout(request: Request, ctx: Ctx = Depends(page_ctx)):
    await form_of(request, ctx)
    auth.logout(ctx.db, request.cookies.get(auth.COOKIE))
    request.app.state.console.logins.forget(request.cookies.get(auth.COOKIE))
    r = back("/login?why=signed out")
    r.delete_cookie(auth.COOKIE, path="/")
    return r


# Patients ---------------------------------------------------------------------------------------------------------


@router.get("/")
def home(request: Request, q: str = "", page: int = 1, ctx: Ctx = Depends(page_ctx)):
    per = 50
    rows, total = service.list_patients(ctx.db, ctx.user, (max(1, page) - 1) * per, per, q)
    return render(request, "patients.html", ctx, patients=rows, total=total, q=q, page=max(1, page),
                  pages=max(1, -(-total // per)))  # fmt: skip


def _patient_form_values(form: dict, robot) -> dict:
    """A patient from the form's fields: per-joint fields are ``ashworth.JOINT``,
    ``rom_lo.JOINT`` and ``rom_hi.JOINT`` (deg)."""
    import math

    data: dict = {k: form.get(k, "") for k in ("pseudonym", "sex", "side", "diagnosis", "notes", "robot")}
    rom, bad = {}, {}
    for k, kind in (("birth_year", int), ("height_m", float), ("mass_kg", float)):
        raw = str(form.get(k, "")).strip()
        try:
            data[k] = kind(raw)
        except ValueError:
            bad[k] = f"{k}: {raw!r} is not a {'whole ' if kind is int else ''}number" if raw else f"{k}: required"
    data["ashworth"] = {j: form[f"ashworth.{j}"] for j in robot.joint_names if form.get(f"ashworth.{j}")}
    for j in robot.joint_names:
        lo, hi = form.get(f"rom_lo.{j}", ""), form.get(f"rom_hi.{j}", "")
        if lo == "" and hi == "":
            continue
        try:
            rom[j] = [math.radians(float(lo)), math.radians(float(hi))]
        except ValueError:
            bad[f"range_of_motion.{j}"] = f"[{lo!r}, {hi!r}]: both ends, in degrees"
    data["range_of_motion"] = rom
    if bad:
        raise service.Invalid(bad)
    return data


def _joint_rows(robot, p=None) -> list[dict]:
    import math

    rows = []
    for i, j in enumerate(robot.joint_names):
        rom = (p.range_of_motion if p else {}).get(j)
        rows.append({
            "name": j,
            "robot_lo": math.degrees(robot.lower[i]),
            "robot_hi": math.degrees(robot.upper[i]),
            "lo": "" if rom is None else f"{math.degrees(rom[0]):.1f}",
            "hi": "" if rom is None else f"{math.degrees(rom[1]):.1f}",
            "ashworth": (p.ashworth if p else {}).get(j, ""),
        })  # fmt: skip
    return rows


def _form_page(request, ctx, p, values, errors, status=200):
    from exorehab import subjects

    robot = robots.by_name((values or {}).get("robot") or (p.robot if p else "ets_marse"))
    return render(request, "patient_form.html", ctx, status=status, patient=p, values=values or {},
                  errors=errors or {}, joints=_joint_rows(robot, p), grades=sorted(subjects.ASHWORTH),
                  sexes=SEXES, sides=SIDES, robots=("ets_marse", "nuaa7", "pam4"))  # fmt: skip


@router.get("/patients/new")
def new_patient(request: Request, ctx: Ctx = Depends(page_ctx)):
    auth.require(ctx.user, Role.admin, Role.therapist)
    return _form_page(request, ctx, None, {"sex": "female", "side": "right", "robot": "ets_marse"}, {})


@router.post("/patients/new")
async def new_patient_post(request: Request, ctx: Ctx = Depends(page_ctx)):
    form = await form_of(request, ctx)
    try:
        robot = robots.by_name(str(form.get("robot") or "ets_marse"))
        p = service.create_patient(ctx.db, ctx.user, _patient_form_values(form, robot))
    except (service.Invalid, ValueError) as e:
        fields = e.fields if isinstance(e, service.Invalid) else {"robot": str(e)}
        return _form_page(request, ctx, None, form, fields, status=422)
    return back(f"/patients/{p.id}")


@router.get("/patients/{pid}")
def patient_page(request: Request, pid: int, ctx: Ctx = Depends(page_ctx)):
    p = service.patient(ctx.db, ctx.user, pid)
    service.audit(ctx.db, ctx.user, "patient.view", f"patient:{pid}")
    ctx.db.commit()
    return _patient_page(request, ctx, p)


def _patient_page(request, ctx, p, status=200, **extra):
    robot = robots.by_name(p.robot)
    presc = list(ctx.db.scalars(select(Prescription).where(Prescription.patient_id == p.id)
                                .order_by(Prescription.created_at.desc())))  # fmt: skip
    sessions = service.p_sessions(ctx.db, p.id)
    lib = [e for e in exercises.LIBRARY.values() if e.available_for(robot)]
    chosen = extra.pop("exercise", None) or lib[0].name
    others = ctx.db.scalars(select(User).where(User.role != Role.admin, User.id != p.owner_id,
                                               User.disabled.is_(False)).order_by(User.username))  # fmt: skip
    measured = [s for s in sessions if s.exercise == "measure_range" and s.metrics.get("range_deg")]
    return render(request, "patient.html", ctx, status=status, patient=p, joints=_joint_rows(robot, p),
                  prescriptions=presc, sessions=sessions, library=lib, chosen=chosen,
                  controllers=controllers.names(), others=list(others), measured=measured[:1],
                  LIBRARY=exercises.LIBRARY, **({"errors": {}, "values": {}, "prep_errors": {}, "prep_values": {}}
                                                | extra))  # fmt: skip


@router.get("/patients/{pid}/edit")
def edit_patient(request: Request, pid: int, ctx: Ctx = Depends(page_ctx)):
    p = service.patient(ctx.db, ctx.user, pid)
    values = service._record(p)
    return _form_page(request, ctx, p, values, {})


@router.post("/patients/{pid}/edit")
async def edit_patient_post(request: Request, pid: int, ctx: Ctx = Depends(page_ctx)):
    form = await form_of(request, ctx)
    p = service.patient(ctx.db, ctx.user, pid)
    try:
        data = _patient_form_values(form, robots.by_name(p.robot))
        data["robot"] = p.robot
        service.update_patient(ctx.db, ctx.user, pid, data)
    except service.Invalid as e:
        return _form_page(request, ctx, p, form, e.fields, status=422)
    return back(f"/patients/{pid}")


@router.post("/patients/{pid}/range/accept")
async def accept_range(request: Request, pid: int, ctx: Ctx = Depends(page_ctx)):
    """Take a measured range (a 'measure range' session's extremes) as the patient's range of motion."""
    import math

    form = await form_of(request, ctx)
    p = service.patient(ctx.db, ctx.user, pid)
    ts = ctx.db.get(TherapySession, int(form.get("session_id", 0) or 0))
    if ts is None or ts.patient_id != p.id or not ts.metrics.get("range_deg"):
        raise service.Invalid({"session_id": "no measured range in that session"})
    rom = dict(p.range_of_motion)
    for j, (lo, hi) in ts.metrics["range_deg"].items():
        rom[j] = [math.radians(lo), math.radians(hi)]
    service.update_patient(ctx.db, ctx.user, pid, {"range_of_motion": rom})
    return back(f"/patients/{pid}")


@router.post("/patients/{pid}/delete")
async def delete_patient(request: Request, pid: int, ctx: Ctx = Depends(page_ctx)):
    form = await form_of(request, ctx)
    p = service.patient(ctx.db, ctx.user, pid)
    if form.get("confirm") != p.pseudonym:
        return _patient_page(request, ctx, p, status=422,
                             errors={"confirm": f"type the patient's id, {p.pseudonym}, to delete"})  # fmt: skip
    service.delete_patient(ctx.db, ctx.user, pid, request.app.state.console.data_dir)
    return back("/")


@router.get("/patients/{pid}/export.{fmt}")
def export(pid: int, fmt: str, ctx: Ctx = Depends(page_ctx)):
    data, media = service.export_patient(ctx.db, ctx.user, pid, fmt)
    p = service.patient(ctx.db, ctx.user, pid)
    return Response(data, media_type=media,
                    headers={"Content-Disposition": f'attachment; filename="patient-{p.pseudonym}.{fmt}"'})  # fmt: skip


@router.post("/patients/{pid}/share")
async def share(request: Request, pid: int, ctx: Ctx = Depends(page_ctx)):
    form = await form_of(request, ctx)
    try:
        service.share_patient(ctx.db, ctx.user, pid, str(form.get("username", "")))
    except service.Invalid as e:
        return _patient_page(request, ctx, service.patient(ctx.db, ctx.user, pid), status=422, errors=e.fields)
    return back(f"/patients/{pid}")


@router.post("/patients/{pid}/prescribe")
async def prescribe(request: Request, pid: int, ctx: Ctx = Depends(page_ctx)):
    form = await form_of(request, ctx)
    name = str(form.pop("exercise", ""))
    params = {k.removeprefix("param."): v for k, v in form.items() if k.startswith("param.")}
    ex = exercises.LIBRARY.get(name)
    if ex is not None:
        params = {k: v for k, v in params.items() if k in {p.name for p in ex.params}}
    try:
        service.prescribe(ctx.db, ctx.user, pid, name, params)
    except service.Invalid as e:
        p = service.patient(ctx.db, ctx.user, pid)
        return _patient_page(request, ctx, p, status=422, errors=e.fields, values=params, exercise=name)
    return back(f"/patients/{pid}#prescriptions")


@router.post("/patients/{pid}/sessions")
async def prepare(request: Request, pid: int, ctx: Ctx = Depends(page_ctx)):
    form = await form_of(request, ctx)
    try:
        ts = service.prepare(ctx.db, ctx.user, pid, form)
    except service.Invalid as e:
        p = service.patient(ctx.db, ctx.user, pid)
        return _patient_page(request, ctx, p, status=422, prep_errors=e.fields, prep_values=form)
    return back(f"/sessions/{ts.id}")


@router.get("/patients/{pid}/progress.png")
def progress_png(pid: int, ctx: Ctx = Depends(page_ctx)):
    from exorehab.console import report

    service.patient(ctx.db, ctx.user, pid)
    done = [s for s in reversed(service.p_sessions(ctx.db, pid)) if s.metrics.get("range_deg")]
    pts = []
    for s in done:
        # The range reached counts for the joint an exercise moves (or every joint, measuring the range):
        # a path's small excursions of the elbow are not the elbow's range.
        ex = exercises.LIBRARY.get(s.exercise)
        ranges = s.metrics["range_deg"]
        if ex is not None and ex.kind == "joint":
            ranges = {j: r for j, r in ranges.items() if j == ex.joint}
        elif ex is None or ex.kind != "measure":
            ranges = {}
        pts.append({"at": s.started_at or s.created_at, "metrics": s.metrics | {"range_deg": ranges}})
    return Response(report.progress_png(pts), media_type="image/png", headers={"Cache-Control": "no-store"})


# Sessions ---------------------------------------------------------------------------------------------------------


@router.get("/sessions/{sid}")
def session_page(request: Request, sid: int, ctx: Ctx = Depends(page_ctx)):
    ts, p = service.therapy_session(ctx.db, ctx.user, sid)
    return render(request, "session.html", ctx, s=ts, patient=p, ex=exercises.LIBRARY.get(ts.exercise),
                  live=request.app.state.console.live.get(sid), error=None)  # fmt: skip


@router.post("/sessions/{sid}/start")
async def start(request: Request, sid: int, ctx: Ctx = Depends(page_ctx)):
    await form_of(request, ctx)
    ts, p = service.therapy_session(ctx.db, ctx.user, sid)
    try:
        await request.app.state.console.start(ctx.db, ctx.user, ts, p)
    except service.Invalid as e:
        return render(request, "session.html", ctx, status=422, s=ts, patient=p,
                      ex=exercises.LIBRARY.get(ts.exercise), live=None, error=str(e))  # fmt: skip
    return back(f"/sessions/{sid}")


@router.get("/sessions/{sid}/patient-view")
def patient_view(request: Request, sid: int, key: str = ""):
    """The patient's screen: for a signed-in user who may see the session, or
    for anyone with the session's view key (a screen in front of the patient,
    no account on it; it shows the exercise's scene and nothing else)."""
    console = request.app.state.console
    with console.db() as db:
        ts = db.get(TherapySession, sid)
        if not (ts is not None and auth.same_secret(key, ts.view_key)):
            row, user = auth.session_for(db, request.cookies.get(auth.COOKIE))
            ts, _ = service.therapy_session(db, user, sid)
        ws = f"/api/sessions/{sid}/live" + (f"?key={quote(key)}" if key else "")
        return request.app.state.templates.TemplateResponse(request, "patient_view.html", {"s": ts, "ws": ws})


def _report_lines(ts: TherapySession, p) -> list[tuple[str, str]]:
    m = ts.metrics or {}
    ex = exercises.LIBRARY.get(ts.exercise)
    lines = [
        ("Patient", p.pseudonym),
        ("Exercise", ex.title if ex else ts.exercise),
        ("Parameters", ", ".join(f"{k} = {v}" for k, v in ts.params.items())),
        ("Controller", f"{ts.controller} {json.dumps(ts.gains) if ts.gains else '(defaults)'}"),
        ("Device", ts.device),
        ("Status", ts.status.value if ts.message in ("", ts.status.value) else f"{ts.status.value}: {ts.message}"),
        ("Started", ts.started_at.strftime("%Y-%m-%d %H:%M:%S UTC") if ts.started_at else "not started"),
        ("Duration", f"{m.get('duration_s', 0):.1f} s ({m.get('paused_s', 0):.1f} s paused)"),
        ("Repetitions", f"{m.get('repetitions_done', 0)} of {m.get('repetitions', 0)}"),
    ]
    if "error_rms_all_deg" in m:
        lines.append(("Tracking error (running)",
                      f"RMS {m['error_rms_all_deg']:.2f}°, max {m.get('error_max_deg', 0):.2f}°"))  # fmt: skip
    if "hand_error_rms_cm" in m:
        lines.append(("Hand error", f"RMS {m['hand_error_rms_cm']:.2f} cm, max {m['hand_error_max_cm']:.2f} cm"))
    if "score" in m:
        lines.append(("Score", f"{m['score']:.0f} / 100"))
    if "force_mean_n" in m:
        lines.append(("Interaction force", f"mean {m['force_mean_n']:.1f} N, max {m['force_max_n']:.1f} N; "
                      f"effort {m['effort_ns']:.0f} N·s"))  # fmt: skip
    for j, (lo, hi) in (m.get("range_deg") or {}).items():
        lines.append((f"Range {j}", f"{lo:.1f}° to {hi:.1f}° ({hi - lo:.1f}°)"))
    for f in m.get("faults", []):
        lines.append(("Fault", f"{f['cause']} at {f['t']:.2f} s → {f['to']}"))
    if m.get("problems"):
        lines.append(("Recording", "; ".join(m["problems"])))
    return lines


@router.get("/sessions/{sid}/report")
def report_page(request: Request, sid: int, ctx: Ctx = Depends(page_ctx)):
    ts, p = service.therapy_session(ctx.db, ctx.user, sid)
    return render(request, "report.html", ctx, s=ts, patient=p, lines=_report_lines(ts, p),
                  has_recording=bool(ts.recording))  # fmt: skip


def _recording(request, ts):
    from exorehab import log as exlog

    path = request.app.state.console.recording(ts)
    if path is None or not path.exists():
        raise auth.AuthError(404, f"session {ts.id}: no recording")
    return path, exlog.read(path)


@router.get("/sessions/{sid}/plot.png")
def plot(request: Request, sid: int, ctx: Ctx = Depends(page_ctx)):
    from exorehab.console import report

    ts, _ = service.therapy_session(ctx.db, ctx.user, sid)
    path, rec = _recording(request, ts)
    cached = path.with_suffix(".png")
    if ts.status in (SessionStatus.running, SessionStatus.paused, SessionStatus.starting) or not cached.exists():
        data = report.plot_png(rec)
        if ts.status not in (SessionStatus.running, SessionStatus.paused, SessionStatus.starting):
            tmp = cached.with_suffix(".png.tmp")
            tmp.write_bytes(data)
            tmp.replace(cached)
        return Response(data, media_type="image/png")
    return Response(cached.read_bytes(), media_type="image/png")


@router.get("/sessions/{sid}/report.pdf")
def report_pdf(request: Request, sid: int, ctx: Ctx = Depends(page_ctx)):
    from exorehab.console import report

    ts, p = service.therapy_session(ctx.db, ctx.user, sid)
    rec = None
    if ts.recording:
        try:
            rec = _recording(request, ts)[1]
        except auth.AuthError:
            rec = None
    data = report.pdf(f"Session {ts.id} — {p.pseudonym}", _report_lines(ts, p), rec)
    service.audit(ctx.db, ctx.user, "session.report_pdf", f"session:{sid}")
    ctx.db.commit()
    return Response(data, media_type="application/pdf",
                    headers={"Content-Disposition": f'inline; filename="session-{sid}.pdf"'})  # fmt: skip


@router.get("/sessions/{sid}/recording.mcap")
def recording(request: Request, sid: int, ctx: Ctx = Depends(page_ctx)):
    ts, _ = service.therapy_session(ctx.db, ctx.user, sid)
    path = request.app.state.console.recording(ts)
    if path is None or not path.exists():
        raise auth.AuthError(404, f"session {sid}: no recording")
    service.audit(ctx.db, ctx.user, "session.download", f"session:{sid}")
    ctx.db.commit()
    return Response(path.read_bytes(), media_type="application/octet-stream",
                    headers={"Content-Disposition": f'attachment; filename="{path.name}"'})  # fmt: skip


# Administration ---------------------------------------------------------------------------------------------------


@router.get("/admin/users")
def users_page(request: Request, ctx: Ctx = Depends(page_ctx)):
    auth.require(ctx.user, Role.admin)
    return render(request, "users.html", ctx, users=ctx.db.scalars(select(User).order_by(User.username)).all(),
                  errors={}, values={})  # fmt: skip


@router.post("/admin/users")
async def users_post(request: Request, ctx: Ctx = Depends(page_ctx)):
    form = await form_of(request, ctx)
    auth.require(ctx.user, Role.admin)
    action = form.get("action")
    try:
        if action == "create":
            service.add_user(ctx.db, ctx.user, str(form.get("username", "")), str(form.get("password", "")),
                             str(form.get("role", "")))  # fmt: skip
        elif action in ("disable", "enable"):
            service.set_disabled(ctx.db, ctx.user, int(form.get("user_id", 0)), action == "disable")
        elif action == "password":
            service.reset_password(ctx.db, ctx.user, int(form.get("user_id", 0)), str(form.get("password", "")))
        else:
            raise service.Invalid({"action": f"{action!r}: create, disable, enable or password"})
    except service.Invalid as e:
        return render(request, "users.html", ctx, status=422, errors=e.fields, values=form,
                      users=ctx.db.scalars(select(User).order_by(User.username)).all())  # fmt: skip
    return back("/admin/users")


@router.get("/admin/audit")
def audit_page(request: Request, page: int = 1, ctx: Ctx = Depends(page_ctx)):
    rows = service.audit_log(ctx.db, ctx.user, (max(1, page) - 1) * 100, 100)
    names = {u.id: u.username for u in ctx.db.scalars(select(User))}
    return render(request, "audit.html", ctx, entries=rows, names=names, page=max(1, page))
