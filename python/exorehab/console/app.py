"""The console's web application: FastAPI, one app for the pages
(``pages.py``, Jinja2) and the JSON API (``api.py``, under /api, its OpenAPI
schema at /api/openapi.json), both on ``service.py`` and the live sessions
(``live.py``).

``create_app(Config(...))`` migrates the database first (a database that
cannot be opened or migrated stops here, with the reason), marks the
sessions a previous server left running as interrupted (their recordings
kept, their metrics computed from what was recorded), and serves.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import pathlib
import re
import time

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse, RedirectResponse
from fastapi.staticfiles import StaticFiles
from fastapi.templating import Jinja2Templates
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from exorehab import controllers, robots
from exorehab.console import auth, db, exercises, live, report, service
from exorehab.console.db import LIVE_STATUSES, SessionStatus, TherapySession, utcnow

HERE = pathlib.Path(__file__).parent
STATIC = HERE / "static"


@dataclasses.dataclass
class Config:
    """Where the console keeps its data: ``data_dir`` holds the recordings
    (and the SQLite database unless ``database_url`` names another)."""

    data_dir: pathlib.Path
    database_url: str | None = None
    #: Cookies marked Secure (set when served behind HTTPS).
    secure_cookies: bool = False
    #: Run the sessions' loops under SCHED_FIFO (the runtime falls back to the default scheduler,
    #: with a warning in the session's metrics, where the system refuses it); memory is not locked.
    realtime: bool = True


class Console:
    """The app's state: the database, the live sessions, the data directory."""

    def __init__(self, cfg: Config):
        from exorehab.schema import output_dir

        self.data_dir = output_dir(pathlib.Path(cfg.data_dir).expanduser(), "data directory")
        (self.data_dir / "recordings").mkdir(exist_ok=True)
        self.url = db.database_url(self.data_dir, cfg.database_url)
        db.upgrade(self.url)
        self.engine = db.engine_for(self.url)
        self.Db = sessionmaker(self.engine, expire_on_commit=False)
        self.cfg = cfg
        self.live = live.Manager()
        self.logins = auth.Logins()
        self.recovered = self.recover()

    def db(self) -> Session:
        return self.Db()

    # Sessions' ends ---------------------------------------------------------------------------------------------

    def recover(self) -> list[int]:
        """Sessions a previous server left running: interrupted, recording kept, metrics from it."""
        ids = []
        with self.db() as s:
            for ts in s.scalars(select(TherapySession).where(TherapySession.status.in_(LIVE_STATUSES))):
                ts.metrics = self.metrics_of(ts)
                ts.status = SessionStatus.interrupted
                ts.ended_at = ts.ended_at or utcnow()
                ts.message = "the console stopped during this session; the recording up to then is kept"
                service.audit(s, None, "session.interrupted", f"session:{ts.id}")
                ids.append(ts.id)
            s.commit()
        return ids

    def recording(self, ts: TherapySession) -> pathlib.Path | None:
        return None if not ts.recording else self.data_dir / "recordings" / ts.recording

    def metrics_of(self, ts: TherapySession) -> dict:
        from exorehab import log as exlog

        path = self.recording(ts)
        if path is None or not path.exists():
            return {}
        try:
            rec = exlog.read(path)
        except ValueError as e:
            return {"problems": [str(e)]}
        ex = exercises.LIBRARY.get(ts.exercise)
        try:
            _, plan = exercises.plan(ts.exercise, ts.params, robots.by_name(rec.robot), None)
            period, reps = plan.period_s, plan.repetitions
        except ValueError:
            period, reps = 0.0, 0
        return report.metrics(rec, robots.by_name(rec.robot), period, reps, ex.kind if ex else "joint")

    async def on_end(self, lv: live.Live, outcome: dict | None, error: str | None) -> dict:
        """The loop ended: the session's status from how, its metrics, the audit entry."""
        with self.db() as s:
            ts = s.get(TherapySession, lv.id)
            if ts is None:  # deleted meanwhile
                return {"status": "failed", "message": "the session was deleted"}
            ts.metrics = await asyncio.to_thread(self.metrics_of, ts)
            if error is not None:
                status, msg, fault = SessionStatus.failed, error, None
            else:
                assert outcome is not None  # the loop's outcome, when wait() did not raise
                fault = outcome.get("fault")
                if fault == "Estop":
                    status, msg = SessionStatus.estopped, "e-stopped: the supervisor held the arm (safe state)"
                elif fault:
                    status, msg = SessionStatus.failed, f"the supervisor stopped the session: {fault}"
                elif lv.stop_requested:
                    status, msg = SessionStatus.stopped, "stopped by the therapist"
                else:
                    status, msg = SessionStatus.completed, "completed"
                if outcome.get("record", {}).get("dropped"):
                    msg += f"; {outcome['record']['dropped']} records dropped (disk too slow)"
            ts.status, ts.message, ts.fault, ts.ended_at = status, msg, fault, utcnow()
            if lv.estop_latency_s:
                ts.metrics = ts.metrics | {"estop_server_us": [round(x * 1e6, 1) for x in lv.estop_latency_s]}
                safe = [t[0] for t in (outcome or {}).get("transitions", []) if t[4] == "Estop"]
                if safe:
                    # Cycles from the server's receipt to the supervisor's safe state (1 = the next cycle).
                    ts.metrics = ts.metrics | {"estop_cycles_after_receipt": int(safe[0] - lv.estop_cycles[0])}
            if outcome is not None:
                ts.metrics = ts.metrics | {
                    "deadline_misses": outcome.get("misses"),
                    "cycle_p99_us": outcome.get("cycle_p99_us"),
                    "cycle_max_us": outcome.get("cycle_max_us"),
                    "wake_jitter_p99_us": outcome.get("wake_jitter_p99_us"),
                    "wake_jitter_max_us": outcome.get("wake_jitter_max_us"),
                    "fifo": outcome.get("fifo"),
                    "warnings": outcome.get("warnings", []),
                    "transitions": [list(t) for t in outcome.get("transitions", [])],
                }
            service.audit(s, None, "session.end", f"session:{ts.id}", status=status.value, fault=fault)
            s.commit()
            return {"status": status.value, "message": msg, "fault": fault, "mode": outcome and outcome.get("mode")}

    # Starting -------------------------------------------------------------------------------------------------------

    async def start(self, s: Session, user, ts: TherapySession, patient) -> None:
        """Start a prepared session on its device; on any failure nothing is left running and it stays prepared."""
        from exorehab import runtime

        if ts.status != SessionStatus.prepared:
            raise service.Invalid({"session": f"session {ts.id} is {ts.status.value}; only a prepared one starts"})
        # A real device is driven by one session at a time; simulated devices are independent.
        if ts.device != "sim" and any(lv.hello["device"] == ts.device for lv in self.live.sessions.values()):
            raise service.Invalid({"device": f"{ts.device} is running another session"})
        robot = robots.by_name(patient.robot)
        _, plan = exercises.plan(ts.exercise, ts.params, robot, patient.range_of_motion)
        ex = exercises.LIBRARY[ts.exercise]
        name = f"session-{ts.id:06d}.mcap"
        path = self.data_dir / "recordings" / name
        sim = ts.device == "sim"
        from exorehab.console.patients import PatientRecord

        subject = PatientRecord.model_validate(service._record(patient)).subject() if sim else None

        def build():
            return runtime.Session(
                robot,
                controllers.by_name(ts.controller, **ts.gains),
                plan.task,
                device=ts.device,
                seconds=plan.seconds,
                seed=ts.id,
                limits=ts.limits,
                record=path,
                live="127.0.0.1:0",
                fifo=self.cfg.realtime,
                # Locking this large process took 50 ms, past a UDP device's watchdog; the loop's
                # own buffers are touched before its first cycle instead.
                lock_memory=False,
                task_name=ts.exercise,
                mode=plan.mode,
                # After a fault the arm is held and the session waits for the therapist's reset or stop.
                safe_wait_s=runtime.MAX_PAUSE_S,
                subject=subject,
                patient=plan.patient if sim else None,
            )

        try:
            rt = await asyncio.to_thread(build)
        except ValueError as e:
            raise service.Invalid({"session": str(e)}) from None
        hello = {
            "type": "hello",
            "session": ts.id,
            "robot": robot.name,
            "urdf_url": f"/api/robots/{robot.name}/urdf",
            "joint_names": list(robot.joint_names),
            "plot_joint": plan.joint or _most_moved(robot, plan.task),
            "lower": ts.limits["lower"],
            "upper": ts.limits["upper"],
            "exercise": {"name": ex.name, "title": ex.title, "kind": ex.kind},
            "path": plan.path,
            "repetitions": plan.repetitions,
            "seconds": plan.seconds,
            "device": ts.device,
            "status": "starting",
        }
        lv = live.Live(ts.id, rt, robot, hello, ex.kind, plan.period_s, plan.repetitions)
        lv.allowed = service.who_sees(s, patient)
        ts.status, ts.started_at, ts.started_by, ts.recording = SessionStatus.starting, utcnow(), user.id, name
        service.audit(s, user, "session.start", f"session:{ts.id}", device=ts.device, exercise=ts.exercise)
        s.commit()
        try:
            await self.live.start(lv, self.on_end)
        except ValueError as e:
            ts.status, ts.started_at, ts.recording, ts.message = SessionStatus.prepared, None, None, str(e)
            service.audit(s, user, "session.start_failed", f"session:{ts.id}", reason=str(e))
            s.commit()
            with contextlib.suppress(OSError):
                path.unlink()
            raise service.Invalid({"device": str(e)}) from None
        ts.status = SessionStatus.running
        s.commit()

    async def reset(self, ts: TherapySession) -> None:
        """Ask the loop to clear the session's fault; a refusal (its cause persists, an
        e-stop came with it) is an error naming the reason."""
        lv = self.live.get(ts.id)
        if lv is None:
            raise service.Invalid({"session": f"session {ts.id} is not running ({ts.status.value})"})
        try:
            await asyncio.to_thread(lv.runtime.reset_fault)
        except RuntimeError as e:
            raise service.Invalid({"reset": str(e)}) from None

    def command(self, s: Session, user, ts: TherapySession, what: str, received: float) -> dict:
        """E-stop, pause, resume, stop or reset a running session."""
        lv = self.live.get(ts.id)
        if lv is None:
            raise service.Invalid({"session": f"session {ts.id} is not running ({ts.status.value})"})
        if what == "estop":
            self.live.estop(lv, received)  # first, before any bookkeeping
        elif what == "pause":
            lv.runtime.pause()
        elif what == "resume":
            lv.runtime.resume()
        elif what == "stop":
            lv.stop_requested = True
            if lv.runtime.status()["mode"] == "safe":
                # After an e-stop or a fault: the arm is held; ending the session is the therapist's call.
                lv.runtime.quit()
            else:
                lv.runtime.stop()
        elif what == "reset":
            lv.estop_at = None  # the reset itself was done (and accepted) by `reset`
        else:
            raise service.Invalid({"command": f"{what!r}: estop, pause, resume, stop or reset"})
        action = {"estop": "session.estop", "pause": "session.pause", "resume": "session.resume",
                  "stop": "session.stop", "reset": "session.reset_fault"}[what]  # fmt: skip
        service.audit(s, user, action, f"session:{ts.id}")
        if what in ("pause", "resume"):
            ts.status = SessionStatus.paused if what == "pause" else SessionStatus.running
        s.commit()
        out = {"session": ts.id, "command": what, "status": lv.status}
        if what == "estop":
            out["server_us"] = round(lv.estop_latency_s[-1] * 1e6, 1)
        return out


_ESTOP_PATH = re.compile(r"^/api/sessions/(\d+)/estop$")


class EstopFirst:
    """The outermost layer (pure ASGI): every request is stamped with the time
    the server received it, and an e-stop of a running session by a user
    recognised in memory (``auth.Logins``: a sign-in and CSRF token checked in
    the last 30 s, of a user who may see the session) is passed to the loop
    here, before routing, body parsing or any database work. The request
    then goes on to its route, which does the full check and the audit entry
    (``api.estop``)."""

    def __init__(self, app, console: Console):
        self.app = app
        self.console = console

    async def __call__(self, scope, receive, send):
        if scope["type"] == "http":
            received = time.perf_counter()
            scope["exorehab.received"] = received
            if scope["method"] == "POST" and (m := _ESTOP_PATH.match(scope["path"])):
                self._fast(scope, int(m.group(1)), received)
        await self.app(scope, receive, send)

    def _fast(self, scope, sid: int, received: float) -> None:
        lv = self.console.live.get(sid)
        if lv is None:
            return
        token = csrf = key = None
        for k, v in scope["headers"]:
            if k == b"cookie":
                for part in v.decode("latin-1").split(";"):
                    name, _, value = part.strip().partition("=")
                    if name == auth.COOKIE:
                        token = value
            elif k == b"x-csrf-token":
                csrf = v.decode("latin-1")
            elif k == b"x-estop-key":
                key = v.decode("latin-1")
        if key is not None and auth.same_secret(key, lv.estop_key):
            # The page's e-stop capability: no sign-in, no database, at once.
            self.console.live.estop(lv, received)
            scope["exorehab.estop_sent"] = True
            scope["exorehab.estop_by_key"] = True
            return
        uid = self.console.logins.fast_check(token, csrf)
        if uid is not None and uid in lv.allowed:
            self.console.live.estop(lv, received)
            scope["exorehab.estop_sent"] = True


def create_app(cfg: Config) -> FastAPI:
    console = Console(cfg)

    @contextlib.asynccontextmanager
    async def lifespan(app):
        yield
        await console.live.shutdown()
        console.engine.dispose()

    app = FastAPI(
        title="exorehab console",
        version=_version(),
        description="The therapist console's JSON API: the same operations, authentication and authorization as "
        "its pages (docs/console.md). Sign in with POST /api/login; send the returned csrf token as X-CSRF-Token "
        "on every POST, PUT, PATCH and DELETE.",
        openapi_url="/api/openapi.json",
        docs_url="/api/docs",
        redoc_url=None,
        lifespan=lifespan,
    )
    app.state.console = console

    app.add_middleware(EstopFirst, console=console)

    app.state.templates = Jinja2Templates(directory=str(HERE / "templates"))
    app.state.started = time.time()
    app.mount("/static", StaticFiles(directory=str(STATIC), check_dir=False), name="static")

    @app.exception_handler(auth.AuthError)
    async def _auth_error(request: Request, e: auth.AuthError):
        if request.url.path.startswith("/api"):
            headers = {"Retry-After": str(e.retry_after)} if e.retry_after else None
            return JSONResponse({"detail": e.message}, status_code=e.status, headers=headers)
        if e.status == 401:
            return RedirectResponse(f"/login?next={request.url.path}&why={e.message}", status_code=303)
        return request.app.state.templates.TemplateResponse(
            request, "error.html", {"status": e.status, "message": e.message, "user": None}, status_code=e.status
        )

    @app.exception_handler(service.Invalid)
    async def _invalid(request: Request, e: service.Invalid):
        return JSONResponse({"detail": str(e), "fields": e.fields}, status_code=422)

    from exorehab.console import api, pages

    app.include_router(api.router)
    app.include_router(pages.router)
    return app


def _most_moved(robot, task) -> str:
    """The joint a task moves most (the live plot shows it first)."""
    import numpy as np

    s = task.sample(robot, np.linspace(0.0, task.duration_s, 200))
    return robot.joint_names[int(np.argmax(np.ptp(s["q"], axis=0)))]


def _version() -> str:
    from exorehab import __version__

    return __version__
