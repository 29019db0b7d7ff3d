"""The console's benchmarks (docs/performance.md; printed, never asserted):

- ``viewers``: one session at the robot's rate (ETS-MARSE: 2 kHz) on the
  simulated device, watched by N live pages — the loop's wake-up jitter,
  cycle time and deadline misses with no viewer and with N. Viewers are
  headless Chromium pages of the live page (the real front end: WebGL arm,
  plots), or bare WebSocket clients (``--clients ws``), which isolates the
  server's own cost from the browsers' rendering on the same machine.
- ``api``: page and API latency (p50, p99) on a database holding 10,000
  patients and 100,000 sessions, over HTTP on loopback.
"""

from __future__ import annotations

import asyncio
import datetime as dt
import json
import pathlib
import random
import statistics
import tempfile
import threading
import time

import numpy as np

PASSWORD = "bench-password-1"


def _clinic(data_dir: pathlib.Path):
    from sqlalchemy.orm import Session

    from exorehab.console import accounts, db
    from exorehab.console.app import Config, create_app

    app = create_app(Config(data_dir=data_dir))
    with Session(app.state.console.engine) as s:
        uid = accounts.create_user(s, "bench", PASSWORD, db.Role.admin).id
        s.commit()
    return app, uid


def _login(base: str):
    import httpx

    c = httpx.Client(base_url=base, timeout=60)
    r = c.post("/api/login", json={"username": "bench", "password": PASSWORD})
    r.raise_for_status()
    c.headers["X-CSRF-Token"] = r.json()["csrf"]
    return c


def _session(c, seconds: float) -> int:
    """A prepared elbow-flexion session lasting about ``seconds``."""
    p = {"pseudonym": f"B-{random.randrange(10**9)}", "birth_year": 1960, "sex": "male", "height_m": 1.75,
         "mass_kg": 80.0}  # fmt: skip
    pid = c.post("/api/patients", json=p).json()["id"]
    span, speed = 40.0, 20.0  # deg, deg/s peak: one repetition = π·span/speed s
    reps = max(1, round(seconds / (np.pi * span / speed)))
    presc = c.post(f"/api/patients/{pid}/prescriptions", json={"exercise": "elbow_flexion", "params": {
        "low_deg": 40, "high_deg": 40 + span, "speed_deg_s": speed, "repetitions": reps}}).json()  # fmt: skip
    return c.post(f"/api/patients/{pid}/sessions", json={"prescription_id": presc["id"]}).json()["id"]


def _ws_viewers(base: str, cookie: str, sid: int, n: int, stop: threading.Event, counts: list) -> threading.Thread:
    import websockets

    async def one(i):
        url = base.replace("http", "ws") + f"/api/sessions/{sid}/live"
        async with websockets.connect(url, additional_headers={"Cookie": cookie}, max_size=None) as ws:
            async for _ in ws:
                counts[i] += 1
                if stop.is_set():
                    return

    def run():
        async def all_():
            await asyncio.gather(*(one(i) for i in range(n)), return_exceptions=True)

        asyncio.run(all_())

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


def _serving(app):
    from exorehab.console.server import serving

    return serving(app)


def _run_watched(app, base: str, seconds: float, n: int, clients: str) -> dict:
    from exorehab.console.db import TherapySession

    c = _login(base)
    sid = _session(c, seconds)
    cookie = "; ".join(f"{k}={v}" for k, v in c.cookies.items())
    stop = threading.Event()
    counts = [0] * n
    pages, browser, pw, thread = [], None, None, None
    c.post(f"/api/sessions/{sid}/start").raise_for_status()
    if n and clients == "ws":
        thread = _ws_viewers(base, cookie, sid, n, stop, counts)
    if n and clients == "browser":
        from playwright.sync_api import sync_playwright

        pw = sync_playwright().start()
        browser = pw.chromium.launch(executable_path="/usr/bin/chromium", args=_CHROMIUM_ARGS)
        ctx = browser.new_context(viewport={"width": 1000, "height": 700})
        ctx.add_cookies([{"name": k, "value": v, "url": base} for k, v in c.cookies.items()])
        for _ in range(n):
            p = ctx.new_page()
            p.goto(f"{base}/sessions/{sid}", wait_until="domcontentloaded")
            pages.append(p)
    while c.get(f"/api/sessions/{sid}").json()["status"] in ("starting", "running", "paused"):
        time.sleep(0.2)
    frames = [int(p.evaluate("Number(document.body.dataset.armFrames || 0)")) for p in pages] if pages else counts
    stop.set()
    if browser is not None and pw is not None:
        browser.close()
        pw.stop()
    if thread is not None:
        thread.join(5)
    with app.state.console.db() as s:
        m = s.get(TherapySession, sid).metrics
    return {
        "viewers": n,
        "clients": clients if n else "-",
        "cycles": m.get("cycles"),
        "jitter_p99_us": m.get("wake_jitter_p99_us"),
        "jitter_max_us": m.get("wake_jitter_max_us"),
        "cycle_p99_us": m.get("cycle_p99_us"),
        "misses": m.get("deadline_misses"),
        "frames_per_viewer": (statistics.median(frames) if frames else 0),
        "fifo": m.get("fifo"),
    }


_CHROMIUM_ARGS = [
    "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
    "--disable-sync", "--no-first-run", "--disable-quic", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
    "--disable-dev-shm-usage",
]  # fmt: skip


def watched(seconds: float = 20.0, n: int = 20, clients: str = "browser") -> list[dict]:
    """The loop's timing with no viewer, then with ``n`` viewers (module docs)."""
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        app, _ = _clinic(pathlib.Path(tmp))
        with _serving(app) as base:
            for k in (0, n):
                out.append(_run_watched(app, base, seconds, k, clients))
    return out


def _fill(app, uid: int, patients: int, sessions: int) -> list[int]:
    """Bulk rows: ``patients`` patients owned by user ``uid``, ``sessions`` sessions spread over them."""
    from sqlalchemy import insert

    from exorehab.console.db import Patient, SessionStatus, TherapySession

    now = dt.datetime.now(dt.UTC)
    rng = random.Random(0)
    with app.state.console.engine.begin() as c:
        c.execute(insert(Patient), [
            {"pseudonym": f"P-{i:06d}", "birth_year": 1940 + i % 60, "sex": "female" if i % 2 else "male",
             "height_m": 1.6 + (i % 30) / 100, "mass_kg": 60.0 + i % 40, "side": "right", "diagnosis": "stroke",
             "ashworth": {}, "range_of_motion": {}, "notes": "", "robot": "ets_marse", "owner_id": uid,
             "created_at": now} for i in range(patients)])  # fmt: skip
        pids = [r[0] for r in c.exec_driver_sql("SELECT id FROM patients ORDER BY id")]
        batch = 20000
        for start in range(0, sessions, batch):
            c.execute(insert(TherapySession), [
                {"patient_id": pids[rng.randrange(len(pids))], "exercise": "elbow_flexion",
                 "params": {"low_deg": 40, "high_deg": 80, "speed_deg_s": 20, "repetitions": 5},
                 "controller": "BITDE-R", "gains": {}, "device": "sim", "limits": {},
                 "status": SessionStatus.completed, "prepared_by": uid, "started_by": uid,
                 "created_at": now - dt.timedelta(minutes=k), "started_at": now - dt.timedelta(minutes=k),
                 "ended_at": now - dt.timedelta(minutes=k - 1), "recording": None, "fault": None, "message": "done",
                 "metrics": {"repetitions_done": 5, "error_rms_all_deg": 0.5, "range_deg": {"elbow_fe": [40, 80]}}}
                for k in range(start, min(sessions, start + batch))])  # fmt: skip
    return pids


def api(patients: int = 10_000, sessions: int = 100_000, requests: int = 200) -> tuple[list[dict], float]:
    """p50/p99 latency of the main pages and API calls (module docs); also the time to fill the database."""
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        app, uid = _clinic(pathlib.Path(tmp))
        t0 = time.perf_counter()
        pids = _fill(app, uid, patients, sessions)
        fill_s = time.perf_counter() - t0
        rng = random.Random(1)
        with _serving(app) as base:
            c = _login(base)
            cases = [
                ("page: patients list", lambda: "/"),
                ("page: a patient (its sessions, progress)", lambda: f"/patients/{rng.choice(pids)}"),
                ("page: patients search", lambda: f"/?q=P-00{rng.randrange(10)}"),
                ("api: GET /api/patients (50)", lambda: "/api/patients?limit=50"),
                ("api: GET /api/patients/{id}", lambda: f"/api/patients/{rng.choice(pids)}"),
                ("api: GET /api/patients/{id}/sessions", lambda: f"/api/patients/{rng.choice(pids)}/sessions"),
            ]
            for name, url in cases:
                c.get(url()).raise_for_status()  # warm
                times = []
                for _ in range(requests):
                    t = time.perf_counter()
                    r = c.get(url())
                    times.append((time.perf_counter() - t) * 1e3)
                    r.raise_for_status()
                out.append({"case": name, "p50_ms": float(np.percentile(times, 50)),
                            "p99_ms": float(np.percentile(times, 99)), "n": requests})  # fmt: skip
    return out, fill_s


def to_json(rows) -> str:
    return json.dumps(rows, indent=2)
