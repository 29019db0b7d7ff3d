"""A demo clinic for a newcomer to look around: three accounts (one per
role), three patients, prescriptions, and a few sessions really run on the
simulated device (so their recordings, reports and progress are real).

Loaded once into its own data directory (``exorehab console --demo``), never
into a clinic's. The demo accounts' passwords are made at random when the
clinic is made and written to ``DEMO-ACCOUNTS.txt`` in that directory (and
printed): even a demo has no known password.
"""

from __future__ import annotations

import asyncio
import math
import secrets

from sqlalchemy import func, select

from exorehab.console import service
from exorehab.console.accounts import create_user
from exorehab.console.db import Patient, Role, TherapySession

PATIENTS = [
    {"pseudonym": "P-0001", "birth_year": 1958, "sex": "male", "height_m": 1.76, "mass_kg": 82.0, "side": "right",
     "diagnosis": "ischaemic stroke, left hemisphere, 4 months", "ashworth": {"elbow_fe": "1+", "wrist_fe": "1"},
     "range_of_motion": {"elbow_fe": [math.radians(20), math.radians(105)]}, "notes": "prefers morning sessions"},
    {"pseudonym": "P-0002", "birth_year": 1971, "sex": "female", "height_m": 1.63, "mass_kg": 61.0, "side": "right",
     "diagnosis": "haemorrhagic stroke, 7 weeks", "ashworth": {"elbow_fe": "2"},
     "range_of_motion": {"elbow_fe": [math.radians(35), math.radians(95)]}, "notes": ""},
    {"pseudonym": "P-0003", "birth_year": 1990, "sex": "female", "height_m": 1.70, "mass_kg": 66.0, "side": "right",
     "diagnosis": "brachial plexus injury, recovering", "ashworth": {}, "range_of_motion": {}, "notes": ""},
]  # fmt: skip


def load(console, say=print) -> dict[str, str]:
    """Make the demo clinic unless it is there; the accounts and their passwords."""
    path = console.data_dir / "DEMO-ACCOUNTS.txt"
    with console.db() as db:
        if db.scalar(select(func.count()).select_from(Patient)):
            lines = path.read_text().split("\n") if path.exists() else []
            return dict(line.split(" ", 1) for line in lines if line)
        accounts = {name: secrets.token_urlsafe(9) for name in ("admin", "therapist", "engineer")}
        users = {name: create_user(db, name, pw, Role(name)) for name, pw in accounts.items()}
        db.commit()
        ids = [service.create_patient(db, users["therapist"], dict(p)).id for p in PATIENTS]
        service.share_patient(db, users["therapist"], ids[0], "engineer")
        plans = [
            (ids[0], "elbow_flexion", {"low_deg": 40, "high_deg": 80, "speed_deg_s": 40, "repetitions": 2}),
            (ids[0], "elbow_flexion", {"low_deg": 35, "high_deg": 90, "speed_deg_s": 40, "repetitions": 2}),
            (ids[0], "triangle", {"speed_cm_s": 10, "repetitions": 1, "size_cm": 8}),
            (ids[1], "elbow_flexion", {"low_deg": 45, "high_deg": 80, "speed_deg_s": 30, "repetitions": 2}),
        ]
        sessions = []
        for pid, ex, params in plans:
            r = service.prescribe(db, users["therapist"], pid, ex, params)
            sessions.append(service.prepare(db, users["therapist"], pid, {"prescription_id": r.id}).id)
        tid = users["therapist"].id
    path.write_text("".join(f"{k} {v}\n" for k, v in accounts.items()))
    say(f"demo clinic: running {len(sessions)} sessions on the simulated device (about 10 s)…")
    asyncio.run(_run(console, sessions, tid))
    return accounts


async def _run(console, sessions: list[int], uid: int) -> None:
    from exorehab.console.db import User

    for sid in sessions:  # one at a time: one simulated device
        with console.db() as db:
            ts = db.get(TherapySession, sid)
            await console.start(db, db.get(User, uid), ts, db.get(Patient, ts.patient_id))
        lv = console.live.get(sid)
        if lv is not None and lv.watch_task is not None:
            await lv.watch_task
