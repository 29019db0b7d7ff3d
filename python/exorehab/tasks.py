"""Rehabilitation tasks (reference generators).

Every task gives q_d, q̇_d, q̈_d (exact derivatives of each other) for all
joints; the compiled core samples it during a trial. Parameters accept a
scalar (every joint), a per-joint sequence, or a ``{joint_name: value}`` dict
(other joints 0, or the offset for positions). Angles in radians, times in
seconds. A task that would leave the robot's joint range is rejected before
the trial starts, naming the joint, the time and the value.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Mapping, Sequence

import numpy as np

from exorehab import _core
from exorehab.robots import home

__all__ = ["Sinusoid", "PiecewiseSinusoid", "Step", "MinJerk", "ConstantSpeed", "CartesianWaypoints", "per_joint"]


def per_joint(robot, value, name: str, default: float | np.ndarray = 0.0) -> list[float]:
    """Broadcast a scalar, sequence or {joint: value} dict to one float per joint."""
    n = robot.dof
    base = np.broadcast_to(np.asarray(default, dtype=float), (n,)).copy()
    if value is None:
        out = base
    elif isinstance(value, Mapping):
        out = base
        for joint, v in value.items():
            if joint not in robot.joint_names:
                raise ValueError(f"{name}: unknown joint {joint!r}; joints of {robot.name}: {robot.joint_names}")
            out[robot.joint_names.index(joint)] = float(v)
    elif np.isscalar(value):
        out = np.full(n, float(value))  # type: ignore[arg-type]  # np.isscalar: a number
    else:
        arr = np.asarray(value, dtype=float)
        if arr.shape != (n,):
            raise ValueError(f"{name}: expected a scalar, {n} values or a {{joint: value}} dict, got shape {arr.shape}")
        out = arr
    if not np.all(np.isfinite(out)):
        raise ValueError(f"{name}: values must be finite, got {out.tolist()}")
    return [float(x) for x in out]


def _duration(d) -> float:
    d = float(d)
    if not (math.isfinite(d) and d > 0):
        raise ValueError(f"duration: {d} s must be finite and > 0")
    return d


# The defaults every task takes, in the Python API and in experiment and suite
# files alike (experiments.spec.TaskSpec reads them from here).
#: Cartesian paths: peak speed of each segment (m/s), the IK that turns the path
#: into the joint reference (document 002 eq. 5.1), the pause at each waypoint (s).
CARTESIAN_SPEED_M_S = 0.1
CARTESIAN_IK = "pinv"
HOLD_S = 0.5
#: Step: the time of the step (s). Piecewise sinusoid: the blend at each switch (s).
#: Constant speed: the acceleration at the turns (rad/s²).
STEP_TIME_S = 2.0
BLEND_S = 0.25
TURN_ACCEL = 4.0


class _Task(abc.ABC):
    @abc.abstractmethod
    def spec(self, robot) -> dict:
        """Plain data for the compiled core."""

    def sample(self, robot, t, control_dt: float = 1e-3) -> dict:
        """q, qd, qdd (each (len(t), n)) at times t, from the compiled generator."""
        return _core.sample_task(robot, self.spec(robot), [float(x) for x in np.atleast_1d(t)], control_dt)


class Sinusoid(_Task):
    """q_d = offset + A·sin(2πf t + φ); joints with zero amplitude hold their offset.

    ``offset=None`` is the robot's home posture (``exorehab.robots.home``).
    """

    def __init__(self, robot, amplitude, frequency, phase=0.0, offset=None, duration=10.0):
        self.robot_name = robot.name
        self.amplitude = per_joint(robot, amplitude, "amplitude")
        self.frequency = per_joint(robot, frequency, "frequency")
        self.phase = per_joint(robot, phase, "phase")
        self.offset = per_joint(robot, offset, "offset", default=home(robot))
        self.duration = _duration(duration)

    def spec(self, robot) -> dict:
        return {
            "kind": "sinusoid",
            "amplitude": self.amplitude,
            "frequency": self.frequency,
            "phase": self.phase,
            "offset": self.offset,
            "duration": self.duration,
        }


class PiecewiseSinusoid(_Task):
    """Amplitude/frequency switch at segment starts (document 000 protocol B).

    ``segments``: list of ``(start_s, amplitude, frequency)``, the first
    starting at 0. The phase is carried across each switch (errata 000) and
    amplitude and frequency blend over ``blend`` seconds with a minimum-jerk
    profile, keeping q_d, q̇_d and q̈_d continuous.
    """

    def __init__(self, robot, segments: Sequence, phase=0.0, offset=None, blend=BLEND_S, duration=None):
        if not segments:
            raise ValueError("segments: at least one (start, amplitude, frequency) segment is needed")
        self.segments: list[dict] = []
        last = -math.inf
        for k, seg in enumerate(segments):
            start, amp, freq = seg
            start = float(start)
            if k == 0 and start != 0.0:
                raise ValueError(f"segments: the first segment must start at 0, not {start}")
            if start <= last:
                raise ValueError(f"segments: segment {k} starts at {start} s, not after the previous one")
            last = start
            self.segments.append(
                {
                    "start": start,
                    "amplitude": per_joint(robot, amp, "amplitude"),
                    "frequency": per_joint(robot, freq, "frequency"),
                }
            )
        gaps = [b["start"] - a["start"] for a, b in zip(self.segments, self.segments[1:], strict=False)]
        if blend < 0 or (gaps and blend > min(gaps)):
            raise ValueError(f"blend: {blend} s must be ≥ 0 and not longer than the shortest segment")
        self.phase = per_joint(robot, phase, "phase")
        self.offset = per_joint(robot, offset, "offset", default=home(robot))
        self.blend = float(blend)
        self.duration = _duration(duration if duration is not None else last + 2.0)

    def spec(self, robot) -> dict:
        return {
            "kind": "piecewise_sinusoid",
            "segments": self.segments,
            "phase": self.phase,
            "offset": self.offset,
            "blend": self.blend,
            "duration": self.duration,
        }


class Step(_Task):
    """From ``initial`` (default home) to ``target`` at ``time``; ``rise`` > 0 smooths
    the transition into a minimum-jerk move of that length (0: ideal step, q̇_d = q̈_d = 0)."""

    def __init__(self, robot, target, time=STEP_TIME_S, initial=None, rise=0.0, duration=12.0):
        self.initial = per_joint(robot, initial, "initial", default=home(robot))
        self.target = per_joint(robot, target, "target", default=np.asarray(self.initial))
        self.time, self.rise = float(time), float(rise)
        if self.rise < 0:
            raise ValueError(f"rise: {rise} s must be ≥ 0")
        self.duration = _duration(duration)

    def spec(self, robot) -> dict:
        return {
            "kind": "step",
            "initial": self.initial,
            "target": self.target,
            "time": self.time,
            "rise": self.rise,
            "duration": self.duration,
        }


class MinJerk(_Task):
    """Minimum-jerk point-to-point from ``start`` (default home) to ``goal`` over [t0, t0 + move_time]."""

    def __init__(self, robot, goal, move_time=2.0, start=None, t0=0.0, duration=None):
        self.start = per_joint(robot, start, "start", default=home(robot))
        self.goal = per_joint(robot, goal, "goal", default=np.asarray(self.start))
        if not move_time > 0:
            raise ValueError(f"move_time: {move_time} s must be > 0")
        self.t0, self.move_time = float(t0), float(move_time)
        self.duration = _duration(duration if duration is not None else t0 + move_time + 1.0)

    def spec(self, robot) -> dict:
        return {
            "kind": "min_jerk",
            "start": self.start,
            "goal": self.goal,
            "t0": self.t0,
            "move_time": self.move_time,
            "duration": self.duration,
        }


class ConstantSpeed(_Task):
    """Back and forth between ``low`` and ``high`` at ``speed`` rad/s (e.g. 48°/s,
    document 002 ch. 4), trapezoidal velocity with ``accel`` rad/s² at the turns;
    joints with speed 0 hold ``low`` (default home)."""

    def __init__(self, robot, speed, low=None, high=None, accel=TURN_ACCEL, duration=10.0):
        self.low = per_joint(robot, low, "low", default=home(robot))
        self.high = per_joint(robot, high, "high", default=np.asarray(self.low))
        self.speed = per_joint(robot, speed, "speed")
        if accel <= 0:
            raise ValueError(f"accel: {accel} rad/s² must be > 0")
        self.accel = float(accel)
        self.duration = _duration(duration)

    def spec(self, robot) -> dict:
        return {
            "kind": "constant_speed",
            "low": self.low,
            "high": self.high,
            "speed": self.speed,
            "accel": self.accel,
            "duration": self.duration,
        }


class CartesianWaypoints(_Task):
    """Straight segments through ``waypoints`` (m, base frame) and back to the
    start if ``close=True`` (start → A → B → C → start), each a minimum-jerk
    move peaking at ``speed`` m/s, with ``hold`` s at each waypoint. The joint
    reference (position task, null-space pull to the start posture, sampled
    at the control rate) comes from ``ik="dls"``: first-order damped least
    squares resolved rate, or ``ik="pinv"``: document 002 eq. (5.1),
    θ̇_d = J⁺ẋ_d, θ̈_d = J⁺(ẍ_d − J̇θ̇_d), integrated so q_d, q̇_d, q̈_d are
    consistent, refused if the path nears a singularity; or a pose task
    holding the start's orientation, solved at every sample by ``ik="hik"``:
    document 002's human-like IK with the elbow at ``swivel`` (rad, 0 = the
    lowest elbow), or ``ik="pik"``: pseudo-inverse point-to-point IK (B-PIK)
    (crates/core/src/trajectory.rs)."""

    def __init__(
        self,
        robot,
        waypoints,
        speed=CARTESIAN_SPEED_M_S,
        start=None,
        frame=None,
        close=True,
        hold=HOLD_S,
        ik=CARTESIAN_IK,
        swivel=0.0,
    ):
        if ik not in ("dls", "pinv", "hik", "pik"):
            raise ValueError(f"ik: {ik!r} must be 'dls', 'pinv', 'hik' or 'pik'")
        if not np.isfinite(swivel):
            raise ValueError(f"swivel: {swivel} must be finite (rad)")
        self.ik, self.swivel = ik, float(swivel)
        pts = np.asarray(waypoints, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0 or not np.all(np.isfinite(pts)):
            raise ValueError(f"waypoints: expected a finite (k, 3) array of positions, got shape {pts.shape}")
        if not speed > 0:
            raise ValueError(f"speed: {speed} m/s must be > 0")
        self.q0 = per_joint(robot, start, "start", default=home(robot))
        if close:
            start_pos = robot.fk(self.q0, frame)[:3, 3]
            pts = np.vstack([pts, start_pos])
        self.waypoints = pts.tolist()
        self.speed, self.frame, self.hold = float(speed), frame, float(hold)

    def spec(self, robot) -> dict:
        return {
            "kind": "cartesian",
            "q0": self.q0,
            "waypoints": self.waypoints,
            "speed": self.speed,
            "frame": self.frame,
            "hold": self.hold,
            "ik": self.ik,
            "swivel": self.swivel,
        }
