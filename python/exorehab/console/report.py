"""After a session: its metrics from the recording (the runtime's MCAP file),
the report's figures, its PDF, and a patient's progress across sessions.

The metrics are computed from what was recorded, never from what was asked
for, so a session cut short (e-stop, fault, a server that went down) reports
what happened up to its end. Tracking is judged while the supervisor ran the
controller (mode ``running``, not paused): the ramps and the safe state are
the supervisor's, not the exercise's.
"""

from __future__ import annotations

import io
import math

import numpy as np

from exorehab.console.exercises import SCORE_TOLERANCE_CM, SCORE_TOLERANCE_DEG

#: A joint that moved less than this (deg) is not reported as a range reached.
MOVED_DEG = 2.0


def metrics(log, robot, period_s: float, repetitions: int, kind: str) -> dict:
    """What a session did (module docs), from ``ex.log.read(path)``."""
    t = np.asarray(log.t)
    out: dict = {"cycles": int(len(t)), "complete": bool(log.complete), "problems": list(log.problems)}
    if len(t) == 0:
        return out | {"duration_s": 0.0, "active_s": 0.0, "repetitions_done": 0, "faults": []}
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    running = (log.mode == "running") & ~log.paused
    out["duration_s"] = float(t[-1] - t[0] + dt)
    out["paused_s"] = float(log.paused.sum() * dt)
    out["active_s"] = float((~log.paused).sum() * dt)
    # Repetitions count the time the robot followed the exercise's reference: unpaused, ramping in or
    # running (the reference's clock runs from the first cycle; the safe state and the ramp out do not follow it).
    followed = np.isin(log.mode, ["ramp_in", "running"]) & ~log.paused
    out["followed_s"] = float(followed.sum() * dt)
    q, qd = np.rad2deg(log.q_meas), np.rad2deg(log.q_des)
    names = list(log.joint_names)
    lo, hi = q.min(axis=0), q.max(axis=0)
    out["range_deg"] = {j: [float(lo[i]), float(hi[i])] for i, j in enumerate(names) if hi[i] - lo[i] >= MOVED_DEG}
    e = np.abs(qd - q)[running] if running.any() else np.zeros((0, len(names)))
    if len(e):
        out["error_rms_deg"] = {j: float(np.sqrt(np.mean(e[:, i] ** 2))) for i, j in enumerate(names)}
        out["error_max_deg"] = float(e.max())
        out["error_rms_all_deg"] = float(np.sqrt(np.mean(e**2)))
    # The hand: its path error (cm) from the recorded angles, every 10th cycle.
    k = np.flatnonzero(running)[::10]
    if len(k):
        hand = np.array([robot.fk(log.q_meas[i])[:3, 3] for i in k])
        target = np.array([robot.fk(log.q_des[i])[:3, 3] for i in k])
        he = np.linalg.norm(hand - target, axis=1) * 100
        out["hand_error_rms_cm"] = float(np.sqrt(np.mean(he**2)))
        out["hand_error_max_cm"] = float(he.max())
        out["score"] = float(
            100 * np.mean(he <= SCORE_TOLERANCE_CM)
            if kind in ("cartesian", "active")
            else 100 * np.mean(e.max(axis=1) <= SCORE_TOLERANCE_DEG)
        )
    if log.wrench is not None:
        w = np.asarray(log.wrench)
        ok = np.all(np.isfinite(w), axis=1)
        f = np.linalg.norm(w[ok, :3], axis=1)
        if len(f):
            out["force_mean_n"] = float(f.mean())
            out["force_max_n"] = float(f.max())
            # The patient's effort: the impulse of the force at the handle (N·s).
            out["effort_ns"] = float(f.sum() * dt)
    done = (out["followed_s"] + dt) / period_s if period_s > 0 else 0.0  # + dt: the last cycle's own period
    out["repetitions_done"] = int(min(repetitions, math.floor(done + 1e-9)))
    out["repetitions"] = int(repetitions)
    out["faults"] = [
        {"t": float(tr["t"]), "to": tr["to"], "cause": tr["cause"]}
        for tr in log.transitions
        if tr.get("cause") and tr["cause"] not in ("Stop", None)
    ]
    out["final_mode"] = str(log.mode[-1])
    return out


def _figure(log, moved: list[int]):
    # matplotlib's Figure API, never pyplot's global state: safe in the server's
    # threads and in a notebook, whose backend it leaves alone.
    from matplotlib.figure import Figure

    rows = 2 + (log.wrench is not None)
    fig = Figure(figsize=(8.0, 2.4 * rows), layout="constrained")
    ax = fig.subplots(rows, 1, sharex=True)
    t = log.t
    for i in moved:
        (line,) = ax[0].plot(t, np.rad2deg(log.q_meas[:, i]), lw=1.2, label=log.joint_names[i])
        ax[0].plot(t, np.rad2deg(log.q_des[:, i]), lw=0.8, ls="--", color=line.get_color())
    ax[0].set_ylabel("angle (deg)\n— measured, -- reference")
    ax[0].legend(fontsize=7, loc="upper right")
    err = np.rad2deg(np.abs(log.q_des - log.q_meas)).max(axis=1)
    ax[1].plot(t, err, lw=1.0, color="tab:red")
    ax[1].set_ylabel("largest joint\nerror (deg)")
    if log.wrench is not None:
        ax[2].plot(t, np.linalg.norm(np.asarray(log.wrench)[:, :3], axis=1), lw=1.0, color="tab:purple")
        ax[2].set_ylabel("force at the\nhandle (N)")
    for a in ax:
        a.grid(alpha=0.3)
        for tr in log.transitions:
            if tr.get("cause"):
                a.axvline(tr["t"], color="k", lw=0.6, ls=":")
    ax[-1].set_xlabel("time (s)")
    return fig


def moved_joints(log) -> list[int]:
    q = np.rad2deg(log.q_meas)
    span = q.max(axis=0) - q.min(axis=0) if len(q) else np.zeros(len(log.joint_names))
    return [i for i in range(len(span)) if span[i] >= MOVED_DEG] or [int(np.argmax(span))]


def plot_png(log) -> bytes:
    """The report's figure: angles against references, error, force."""
    fig = _figure(log, moved_joints(log))
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return buf.getvalue()


def pdf(title: str, lines: list[tuple[str, str]], log) -> bytes:
    """A printable report: a page of facts, then the figure."""
    from matplotlib.backends.backend_pdf import PdfPages
    from matplotlib.figure import Figure

    buf = io.BytesIO()
    with PdfPages(buf, metadata={"Title": title, "Creator": "exorehab console"}) as doc:
        fig = Figure(figsize=(8.27, 11.69))
        fig.text(0.08, 0.95, title, fontsize=15, weight="bold")
        y = 0.91
        for k, v in lines:
            fig.text(0.08, y, k, fontsize=9, weight="bold")
            fig.text(0.38, y, v, fontsize=9, wrap=True)
            y -= 0.022
        doc.savefig(fig)
        if log is not None and len(log.t):
            doc.savefig(_figure(log, moved_joints(log)))
    return buf.getvalue()


def progress_png(points: list[dict]) -> bytes:
    """A patient's progress: the range reached per joint and the tracking error, session after session."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 5.0), layout="constrained")
    ax = fig.subplots(2, 1, sharex=True)
    joints = sorted({j for p in points for j in p["metrics"].get("range_deg", {})})
    x = [p["at"] for p in points]
    for j in joints:
        span = [np.diff(p["metrics"]["range_deg"][j])[0] if j in p["metrics"].get("range_deg", {}) else np.nan
                for p in points]  # fmt: skip
        ax[0].plot(x, span, marker="o", label=j)
    ax[0].set_ylabel("range reached (deg)\njoint exercises, measured")
    if joints:
        ax[0].legend(fontsize=7)
    ax[1].plot(x, [p["metrics"].get("error_rms_all_deg", np.nan) for p in points], marker="o", color="tab:red")
    ax[1].set_ylabel("RMS tracking\nerror (deg)")
    for a in ax:
        a.grid(alpha=0.3)
    fig.autofmt_xdate()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return buf.getvalue()
