"""Live sessions: the console's side of the real-time runtime.

A session runs in the runtime (``exorehab.runtime.Session``: the compiled
loop on its own thread, the supervisor, the MCAP recorder). The console
never sits in that loop; it talks to it three ways:

- commands (e-stop, pause, resume, stop, reset) go straight to the loop's
  atomics: an e-stop the server receives takes effect at the loop's next
  cycle (one control period, 0.5 ms at 2 kHz);
- the loop's telemetry (its Foxglove WebSocket server on a loopback port,
  100 Hz) is read by one relay per session, which adds what the pages need
  (the hand's position, repetitions, a score) and fans it out to every
  viewer at up to 50 Hz. A viewer's queue is bounded and drops its oldest
  frames, so a slow browser never holds up the relay, and the runtime sees
  one client whatever the number of viewers;
- a watcher polls the loop's status, turns its end into the session's
  status, computes the metrics from the recording and stores them.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import pathlib
import secrets
import struct
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from exorehab.console.exercises import SCORE_TOLERANCE_CM, SCORE_TOLERANCE_DEG

#: Frames sent to viewers per second (the runtime streams 100 Hz).
VIEW_RATE_HZ = 50.0
#: A viewer's queue: this many frames (2 s), the oldest dropped beyond.
VIEWER_QUEUE = 100
#: How long a device has to answer before a start is given up (s).
START_TIMEOUT_S = 3.0


@dataclass
class Live:
    """One running session, as the console sees it."""

    id: int
    runtime: Any  # exorehab.runtime.Session
    robot: Any
    hello: dict
    kind: str
    period_s: float
    repetitions: int
    status: str = "starting"
    viewers: set = field(default_factory=set)
    last: dict | None = None
    done: asyncio.Event = field(default_factory=asyncio.Event)
    estop_at: float | None = None
    #: Relay counters for the score: cycles scored, cycles within tolerance, time run unpaused.
    scored: int = 0
    good: int = 0
    active_s: float = 0.0
    last_t: float | None = None
    relay_task: asyncio.Task | None = None
    watch_task: asyncio.Task | None = None
    #: Times (s, perf_counter) from the server receiving an e-stop to the loop's flag being set.
    estop_latency_s: list = field(default_factory=list)
    #: Users who may see the session (fixed at its start): the e-stop's fast path.
    allowed: set = field(default_factory=set)
    #: The loop's cycle count when each e-stop reached it.
    estop_cycles: list = field(default_factory=list)
    #: The therapist asked for the stop (else a stop is the session's planned end).
    stop_requested: bool = False
    #: The e-stop capability of the pages showing this session to someone signed in: sent with an
    #: e-stop (X-Estop-Key), it stops the session with no sign-in and no database in the way, so a
    #: page watched past the sign-in's idle timeout, or after signing in again, can always e-stop.
    #: It can do nothing else.
    estop_key: str = field(default_factory=lambda: secrets.token_urlsafe(32))

    def broadcast(self, msg: dict) -> None:
        text = json.dumps(msg, allow_nan=False, default=float)
        for q in list(self.viewers):
            if q.full():
                with contextlib.suppress(asyncio.QueueEmpty):
                    q.get_nowait()
            q.put_nowait(text)


def _finite(v):
    return [x if math.isfinite(x) else None for x in v]


class Manager:
    """Every live session of this server, by session id."""

    def __init__(self):
        self.sessions: dict[int, Live] = {}
        self.lock = threading.Lock()

    def get(self, sid: int) -> Live | None:
        return self.sessions.get(sid)

    async def start(self, live: Live, on_end) -> None:
        """Start the loop and wait until it runs (or fails to: an error, nothing left running)."""
        await asyncio.to_thread(live.runtime.start)
        deadline = time.monotonic() + START_TIMEOUT_S
        while True:
            st = live.runtime.status()
            if st["cycle"] > 0:
                break
            if st["done"] or time.monotonic() > deadline:
                live.runtime.quit()
                try:
                    await asyncio.to_thread(live.runtime.wait)
                except ValueError as e:
                    raise ValueError(f"device {live.hello['device']}: {e}") from None
                raise ValueError(f"device {live.hello['device']}: did not answer within {START_TIMEOUT_S:g} s")
            await asyncio.sleep(0.02)
        live.status = "running"
        self.sessions[live.id] = live
        live.relay_task = asyncio.create_task(self._relay(live))
        live.watch_task = asyncio.create_task(self._watch(live, on_end))

    # Commands: straight to the loop's atomics.
    def estop(self, live: Live, received: float) -> None:
        # The loop's cycle count just before the flag is set: the safe state's transition cycle minus
        # it is how many cycles the e-stop took in the loop (docs/console.md, "Measurements").
        cycle = live.runtime.status()["cycle"]
        live.runtime.estop()
        live.estop_latency_s.append(time.perf_counter() - received)
        live.estop_cycles.append(cycle)
        live.estop_at = time.monotonic()

    async def _relay(self, live: Live) -> None:
        """Read the runtime's telemetry and fan it out (module docs)."""
        import websockets
        from websockets.typing import Subprotocol

        port = live.runtime.live_port
        url = f"ws://127.0.0.1:{port}"
        every = 1.0 / VIEW_RATE_HZ
        next_sent = 0.0
        while not live.done.is_set():
            try:
                protocols = [Subprotocol("foxglove.sdk.v1"), Subprotocol("foxglove.websocket.v1")]
                async with websockets.connect(url, subprotocols=protocols, max_size=None) as ws:
                    cycle_sub = None
                    async for m in ws:
                        if isinstance(m, str):
                            d = json.loads(m)
                            if d.get("op") == "advertise":
                                for c in d["channels"]:
                                    if c["topic"] == "/exorehab/cycle" and cycle_sub is None:
                                        cycle_sub = 1
                                        await ws.send(
                                            json.dumps(
                                                {"op": "subscribe", "subscriptions": [{"id": 1, "channelId": c["id"]}]}
                                            )
                                        )
                            continue
                        if m[0] != 1:
                            continue
                        (sub,) = struct.unpack_from("<I", m, 1)
                        if sub != cycle_sub:
                            continue
                        c = json.loads(m[13:])
                        self._account(live, c)
                        now = time.monotonic()
                        safe_now = c["mode"] == "safe" and live.estop_at is not None
                        if now >= next_sent or safe_now or (live.last and live.last["mode"] != c["mode"]):
                            next_sent = now + every
                            live.last = self._frame(live, c)
                            live.broadcast(live.last)
                        if live.done.is_set():
                            return
            except (OSError, websockets.exceptions.WebSocketException):
                if live.done.is_set() or live.runtime.status()["done"]:
                    return
                await asyncio.sleep(0.1)

    def _account(self, live: Live, c: dict) -> None:
        t = c["t"]
        if live.last_t is not None and not c.get("paused") and c["mode"] in ("ramp_in", "running"):
            live.active_s += max(0.0, t - live.last_t)
        live.last_t = t
        if c["mode"] == "running" and not c.get("paused"):
            live.scored += 1
            q, qd = np.asarray(c["q_meas"]), np.asarray(c["q_des"])
            if live.kind in ("cartesian", "active"):
                e = np.linalg.norm(live.robot.fk(q)[:3, 3] - live.robot.fk(qd)[:3, 3]) * 100
                live.good += int(e <= SCORE_TOLERANCE_CM)
            else:
                live.good += int(np.rad2deg(np.abs(q - qd)).max() <= SCORE_TOLERANCE_DEG)

    def _frame(self, live: Live, c: dict) -> dict:
        q, qd = c["q_meas"], c["q_des"]
        hand = live.robot.fk(np.asarray(q))[:3, 3].tolist()
        target = live.robot.fk(np.asarray(qd))[:3, 3].tolist()
        err = float(np.rad2deg(np.abs(np.asarray(qd) - np.asarray(q))).max())
        reps = min(live.repetitions, int(live.active_s / live.period_s + 1e-6)) if live.period_s > 0 else 0
        return {
            "type": "cycle",
            "t": c["t"],
            "q": _finite(q),
            "q_des": _finite(qd),
            "tau": _finite(c["tau"]),
            "wrench": None if c.get("wrench") is None else _finite(c["wrench"]),
            "hand": hand,
            "hand_des": target,
            "mode": c["mode"],
            "fault": c.get("fault"),
            "paused": bool(c.get("paused")),
            "reps_done": reps,
            "score": round(100.0 * live.good / live.scored, 1) if live.scored else 100.0,
            "error_deg": round(err, 2),
        }

    async def _watch(self, live: Live, on_end) -> None:
        """Follow the loop's status; at its end, store the outcome (on_end) and tell the viewers."""
        prev = None
        while True:
            st = live.runtime.status()
            status = self.status_of(st, live)
            if status != prev:
                live.status = status
                prev = status
                live.broadcast({"type": "state", "status": status, "mode": st["mode"], "fault": None, "message": None})
            if st["done"]:
                break
            if live.stop_requested and st["mode"] == "stopped":
                # The therapist's stop has ramped the torque out: the session ends here, not at its planned end.
                live.runtime.quit()
            await asyncio.sleep(0.05)
        try:
            outcome = await asyncio.to_thread(live.runtime.wait)
            error = None
        except ValueError as e:
            outcome, error = None, str(e)
        live.done.set()
        final = await on_end(live, outcome, error)
        live.status = final["status"]
        live.broadcast({"type": "state", "status": final["status"], "mode": final.get("mode"),
                        "fault": final.get("fault"), "message": final.get("message")})  # fmt: skip
        live.broadcast({"type": "end", "status": final["status"], "report_url": f"/sessions/{live.id}/report"})
        if live.relay_task is not None:
            live.relay_task.cancel()
        self.sessions.pop(live.id, None)

    @staticmethod
    def status_of(st: dict, live: Live) -> str:
        if st["done"]:
            return "stopping"
        if st["mode"] == "safe":
            return "estopped" if live.estop_at is not None else "fault"
        if st["mode"] in ("ramp_out", "stopped"):
            return "stopping"
        return "paused" if st.get("paused") else "running"

    async def shutdown(self) -> None:
        """The server is going down: every session stops safely (e-stop: the hold), its recording closed."""
        for live in list(self.sessions.values()):
            live.runtime.estop()
            await asyncio.sleep(0.02)
            live.runtime.quit()
        for live in list(self.sessions.values()):
            if live.watch_task is not None:
                with contextlib.suppress(Exception):
                    await asyncio.wait_for(live.watch_task, 10)


def recording_path(data_dir: pathlib.Path, sid: int) -> pathlib.Path:
    return data_dir / "recordings" / f"session-{sid:06d}.mcap"
