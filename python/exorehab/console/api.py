"""The JSON API (/api): everything the pages do, for scripts. Same cookie
session, same CSRF rule (the ``X-CSRF-Token`` header), same authorization
(``service.py``). Errors: ``{"detail": "..."}``, and for refused fields
``{"detail": ..., "fields": {field: reason}}`` with status 422."""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import json
import time
from typing import Any

from fastapi import APIRouter, Body, Depends, Request, Response, WebSocket, WebSocketDisconnect
from sqlalchemy.orm import Session

from exorehab import robots
from exorehab.console import auth, exercises, service
from exorehab.console.db import LoginSession, TherapySession, User

router = APIRouter(prefix="/api")


@dataclasses.dataclass
class Ctx:
    db: Session
    user: User
    login: LoginSession


def signed_in(request: Request):
    console = request.app.state.console
    db = console.db()
    try:
        token = request.cookies.get(auth.COOKIE)
        row, user = auth.session_for(db, token)
        console.logins.remember(token, row)
        yield Ctx(db, user, row)
    finally:
        db.close()


def changing(request: Request, ctx: Ctx = Depends(signed_in)) -> Ctx:
    """A state-changing request: the CSRF header must match the session's token."""
    auth.check_csrf(ctx.login, request.headers.get("x-csrf-token"))
    return ctx


def client_ip(request: Request) -> str:
    return request.client.host if request.client else "unknown"


def set_cookie(response: Response, token: str, secure: bool) -> None:
    response.set_cookie(auth.COOKIE, token, httponly=True, samesite="strict", secure=secure, path="/",
                        max_age=auth.MAX_AGE_S)  # fmt: skip


# Signing in -------------------------------------------------------------------------------------------------------


@router.post("/login", summary="Sign in; returns the CSRF token to send as X-CSRF-Token")
def api_login(request: Request, response: Response, body: dict = Body(..., examples=[{"username": "ana",
              "password": "…"}])):  # fmt: skip
    if request.headers.get("content-type", "").split(";")[0].strip() != "application/json":
        raise auth.AuthError(403, "sign in with a JSON body (Content-Type: application/json)")
    username, password = body.get("username"), body.get("password")
    if not isinstance(username, str) or not isinstance(password, str):
        raise service.Invalid({"username": "username and password must be text"})
    console = request.app.state.console
    with console.db() as db:
        token, row, user = auth.login(db, username, password, client_ip(request))
        set_cookie(response, token, console.cfg.secure_cookies)
        return {"user": service.user_json(user), "csrf": row.csrf}


@router.post("/logout")
def api_logout(request: Request, response: Response, ctx: Ctx = Depends(changing)):
    auth.logout(ctx.db, request.cookies.get(auth.COOKIE))
    request.app.state.console.logins.forget(request.cookies.get(auth.COOKIE))
    response.delete_cookie(auth.COOKIE, path="/")
    return {"signed_out": True}


@router.get("/me")
def me(ctx: Ctx = Depends(signed_in)):
    return {"user": service.user_json(ctx.user), "csrf": ctx.login.csrf}


# Patients ---------------------------------------------------------------------------------------------------------


@router.get("/patients")
def patients(offset: int = 0, limit: int = 50, q: str = "", ctx: Ctx = Depends(signed_in)):
    rows, total = service.list_patients(ctx.db, ctx.user, max(0, offset), min(max(1, limit), 500), q)
    return {"total": total, "patients": [service.patient_json(p) for p in rows]}


@router.post("/patients", status_code=201)
def create_patient(body: dict[str, Any] = Body(...), ctx: Ctx = Depends(changing)):
    return service.patient_json(service.create_patient(ctx.db, ctx.user, body))


@router.get("/patients/{pid}")
def get_patient(pid: int, ctx: Ctx = Depends(signed_in)):
    p = service.patient(ctx.db, ctx.user, pid)
    service.audit(ctx.db, ctx.user, "patient.view", f"patient:{pid}")
    ctx.db.commit()
    return service.patient_json(p)


@router.patch("/patients/{pid}")
def edit_patient(pid: int, body: dict[str, Any] = Body(...), ctx: Ctx = Depends(changing)):
    return service.patient_json(service.update_patient(ctx.db, ctx.user, pid, body))


@router.delete("/patients/{pid}")
def delete_patient(pid: int, request: Request, ctx: Ctx = Depends(changing)):
    return service.delete_patient(ctx.db, ctx.user, pid, request.app.state.console.data_dir)


@router.get("/patients/{pid}/export")
def export_patient(pid: int, format: str = "json", ctx: Ctx = Depends(signed_in)):
    data, media = service.export_patient(ctx.db, ctx.user, pid, format)
    p = service.patient(ctx.db, ctx.user, pid)
    disposition = f'attachment; filename="patient-{p.pseudonym}.{format}"'
    return Response(data, media_type=media, headers={"Content-Disposition": disposition})


@router.post("/patients/{pid}/access")
def share(pid: int, body: dict = Body(...), ctx: Ctx = Depends(changing)):
    return service.user_json(service.share_patient(ctx.db, ctx.user, pid, str(body.get("username", ""))))


@router.get("/patients/{pid}/sessions")
def patient_sessions(pid: int, ctx: Ctx = Depends(signed_in)):
    service.patient(ctx.db, ctx.user, pid)
    return {"sessions": [service.session_json(s) for s in service.p_sessions(ctx.db, pid)]}


@router.get("/patients/{pid}/prescriptions")
def prescriptions(pid: int, ctx: Ctx = Depends(signed_in)):
    from sqlalchemy import select

    from exorehab.console.db import Prescription

    service.patient(ctx.db, ctx.user, pid)
    rows = ctx.db.scalars(select(Prescription).where(Prescription.patient_id == pid))
    return {"prescriptions": [service.prescription_json(r) for r in rows]}


@router.post("/patients/{pid}/prescriptions", status_code=201)
def prescribe(pid: int, body: dict = Body(...), ctx: Ctx = Depends(changing)):
    r = service.prescribe(ctx.db, ctx.user, pid, str(body.get("exercise", "")), dict(body.get("params") or {}))
    return service.prescription_json(r)


@router.post("/patients/{pid}/sessions", status_code=201, summary="Prepare a session (device, controller, gains)")
def prepare(pid: int, body: dict = Body(...), ctx: Ctx = Depends(changing)):
    return service.session_json(service.prepare(ctx.db, ctx.user, pid, body))


# The exercise library ---------------------------------------------------------------------------------------------


@router.get("/exercises")
def library(robot: str = "ets_marse"):
    r = robots.by_name(robot)
    return {
        "exercises": [
            {
                "name": e.name,
                "title": e.title,
                "kind": e.kind,
                "description": e.description,
                "params": [dataclasses.asdict(p) for p in e.params],
            }
            for e in exercises.LIBRARY.values()
            if e.available_for(r)
        ]
    }


@router.get("/robots/{name}/urdf")
def urdf(name: str):
    from exorehab._core import builtin_urdf

    try:
        return Response(builtin_urdf(name), media_type="application/xml")
    except ValueError as e:
        raise auth.AuthError(404, str(e)) from None


# Sessions ---------------------------------------------------------------------------------------------------------


@router.get("/sessions/{sid}")
def get_session(sid: int, request: Request, ctx: Ctx = Depends(signed_in)):
    ts, _ = service.therapy_session(ctx.db, ctx.user, sid)
    out = service.session_json(ts)
    lv = request.app.state.console.live.get(sid)
    if lv is not None:
        out["live"] = {"status": lv.status, "runtime": lv.runtime.status(), "last": lv.last}
    return out


@router.post("/sessions/{sid}/start")
async def start(sid: int, request: Request, ctx: Ctx = Depends(changing)):
    ts, p = service.therapy_session(ctx.db, ctx.user, sid)
    await request.app.state.console.start(ctx.db, ctx.user, ts, p)
    return service.session_json(ts)


@router.post("/sessions/{sid}/estop", summary="E-stop a running session (any signed-in user)")
async def estop(sid: int, request: Request):
    """The e-stop: passed to the loop before routing by ``app.EstopFirst`` for
    a user recognised in memory who may see the session; here the full check
    and the audit entry. Anyone else takes the full check first (404 for a
    session they may not see), then the e-stop."""
    received = request.scope.get("exorehab.received", time.perf_counter())
    console = request.app.state.console
    token, csrf = request.cookies.get(auth.COOKIE), request.headers.get("x-csrf-token")
    lv = console.live.get(sid)
    sent = bool(request.scope.get("exorehab.estop_sent"))  # by app.EstopFirst, before routing
    if request.scope.get("exorehab.estop_by_key"):
        # By the page's e-stop key (the sign-in may have timed out): the stop is done; the
        # audit names the user when the sign-in still holds, else the key.
        with console.db() as db:
            user = None
            with contextlib.suppress(auth.AuthError):
                _, user = auth.session_for(db, token)
            service.audit(db, user, "session.estop", f"session:{sid}", by="estop key")
            db.commit()
        return {"session": sid, "command": "estop", "status": lv.status if lv else "ended",
                "server_us": round(lv.estop_latency_s[-1] * 1e6, 1) if lv else None}  # fmt: skip
    with console.db() as db:
        row, user = auth.session_for(db, token)
        console.logins.remember(token, row)
        auth.check_csrf(row, csrf)
        ts, _ = service.therapy_session(db, user, sid)  # 404 for a session one may not see
        if sent:
            service.audit(db, user, "session.estop", f"session:{ts.id}")
            db.commit()
            return {"session": sid, "command": "estop", "status": lv.status,
                    "server_us": round(lv.estop_latency_s[-1] * 1e6, 1)}  # fmt: skip
        return console.command(db, user, ts, "estop", received)


def _command(what: str):
    async def handler(sid: int, request: Request, ctx: Ctx = Depends(changing)):
        ts, _ = service.therapy_session(ctx.db, ctx.user, sid)
        console = request.app.state.console
        if what == "reset":
            # The loop answers within a few cycles; waited for off the event loop, so that
            # nothing (an e-stop above all) waits behind it.
            await console.reset(ts)
        return console.command(ctx.db, ctx.user, ts, what, time.perf_counter())

    handler.__name__ = f"session_{what}"
    return handler


for _what in ("pause", "resume", "stop", "reset"):
    router.add_api_route(f"/sessions/{{sid}}/{_what}", _command(_what), methods=["POST"], name=f"session_{_what}",
                         summary=f"{_what.capitalize()} a running session")  # fmt: skip


@router.websocket("/sessions/{sid}/live")
async def live_stream(ws: WebSocket, sid: int):
    """The live stream of one session (JSON frames: hello, cycle, state, end; docs/console.md)."""
    console = ws.app.state.console
    origin = ws.headers.get("origin")
    host = ws.headers.get("host")
    if origin is not None and origin.split("://", 1)[-1] != host:
        await ws.close(code=4403, reason="cross-origin")
        return
    key = ws.query_params.get("key", "")
    signed_in = False
    with console.db() as db:
        try:
            ts = db.get(TherapySession, sid)
            if not (ts is not None and auth.same_secret(key, ts.view_key)):
                _, user = auth.session_for(db, ws.cookies.get(auth.COOKIE))
                ts, _ = service.therapy_session(db, user, sid)
                signed_in = True
        except auth.AuthError as e:
            await ws.close(code=4401 if e.status == 401 else 4404, reason=e.message)
            return
        status, report_url = ts.status.value, f"/sessions/{sid}/report"
    await ws.accept()
    lv = console.live.get(sid)
    if lv is None:
        await ws.send_text(json.dumps({"type": "hello", "session": sid, "status": status}))
        await ws.send_text(json.dumps({"type": "end", "status": status, "report_url": report_url}))
        await ws.close()
        return
    from exorehab.console.live import VIEWER_QUEUE

    q: asyncio.Queue = asyncio.Queue(VIEWER_QUEUE)
    lv.viewers.add(q)
    try:
        # The e-stop capability goes to those signed in who may see the session, never to a patient's screen.
        extra = {"estop_key": lv.estop_key} if signed_in else {}
        await ws.send_text(json.dumps(lv.hello | {"status": lv.status} | extra))
        if lv.last is not None:
            await ws.send_text(json.dumps(lv.last))
        while True:
            text = await q.get()
            await ws.send_text(text)
            if '"type": "end"' in text:
                break
        await ws.close()
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        lv.viewers.discard(q)
        with contextlib.suppress(Exception):
            await ws.close()


# Administration ---------------------------------------------------------------------------------------------------


@router.get("/users")
def users(ctx: Ctx = Depends(signed_in)):
    from sqlalchemy import select

    auth.require(ctx.user, *[r for r in auth.Role if r.value == "admin"])
    return {"users": [service.user_json(u) for u in ctx.db.scalars(select(User).order_by(User.username))]}


@router.post("/users", status_code=201)
def add_user(body: dict = Body(...), ctx: Ctx = Depends(changing)):
    u = service.add_user(ctx.db, ctx.user, str(body.get("username", "")), str(body.get("password", "")),
                         str(body.get("role", "")))  # fmt: skip
    return service.user_json(u)


@router.post("/users/{uid}/disable")
def disable(uid: int, ctx: Ctx = Depends(changing)):
    return service.user_json(service.set_disabled(ctx.db, ctx.user, uid, True))


@router.post("/users/{uid}/enable")
def enable(uid: int, ctx: Ctx = Depends(changing)):
    return service.user_json(service.set_disabled(ctx.db, ctx.user, uid, False))


@router.post("/users/{uid}/password")
def password(uid: int, body: dict = Body(...), ctx: Ctx = Depends(changing)):
    return service.user_json(service.reset_password(ctx.db, ctx.user, uid, str(body.get("password", ""))))


@router.get("/audit")
def audit(offset: int = 0, limit: int = 100, ctx: Ctx = Depends(signed_in)):
    rows = service.audit_log(ctx.db, ctx.user, max(0, offset), min(max(1, limit), 1000))
    return {"entries": [service.audit_json(a) for a in rows]}
