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
import numbers
from collections.abc import Mapping, Sequence

import numpy as np

from exorehab import _core
from exorehab.robots import home
from exorehab.schema import check_number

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
            out[robot.joint_names.index(joint)] = _number(f"{name}[{joint!r}]", v)
    elif np.isscalar(value):
        out = np.full(n, _number(name, value))
    else:
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(
                f"{name}: expected a scalar, {n} numbers or a {{joint: value}} dict, got {value!r}"
            ) from None
        if arr.shape != (n,):
            raise ValueError(f"{name}: expected a scalar, {n} values or a {{joint: value}} dict, got shape {arr.shape}")
        out = arr
    if not np.all(np.isfinite(out)):
        raise ValueError(f"{name}: values must be finite, got {out.tolist()}")
    return [float(x) for x in out]


def _number(name: str, v) -> float:
    """A number (NaN and infinities are refused by the callers' finiteness checks), else an error naming ``name``."""
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (numbers.Real, np.number)) or isinstance(v, complex):
        raise ValueError(f"{name}: {v!r} must be a number")
    return float(v)


#: The longest task (s): a day, as the runtime's longest session — far beyond
#: the documents' longest trial (125 s). Memory is guarded by the core, which
#: refuses a record or a sampled reference over 4 GiB before allocating it
#: (``simulate(..., record_every=k)`` keeps a long trial's record small).
MAX_DURATION_S = 24 * 3600.0


#: The largest |frequency| (Hz) of a sinusoid: the fastest plant rate a
#: scenario allows (1 MHz); beyond it a sinusoid is not even sampled, and its
#: acceleration A·(2πf)² overflows near 1e150 Hz.
MAX_FREQUENCY_HZ = 1e6


def _frequencies(robot, value, name: str) -> list[float]:
    f = per_joint(robot, value, name)
    if max(abs(x) for x in f) > MAX_FREQUENCY_HZ:
        raise ValueError(f"{name}: {value!r} Hz; |frequency| must be at most {MAX_FREQUENCY_HZ:g} Hz")
    return f


#: The shortest smooth transition (s): a rise, blend or move shorter than
#: 1 ms (two samples at ETS-MARSE's 2 kHz) is a jump, and its minimum-jerk
#: derivatives (∝ 1/T³) overflow below ≈ 1e-100 s; 0 asks for the jump itself.
MIN_TRANSITION_S = 1e-3


def _transition(name: str, v, zero_ok: bool = True) -> float:
    t = check_number(name, v, 0.0, MAX_DURATION_S, unit="s")
    if t < MIN_TRANSITION_S and not (zero_ok and t == 0.0):
        raise ValueError(
            f"{name}: {v!r} s is shorter than {MIN_TRANSITION_S:g} s" + (" (0: a jump)" if zero_ok else "")
        )
    return t


def _duration(d, name: str = "duration_s") -> float:
    return check_number(name, d, 0.0, MAX_DURATION_S, low_open=True, unit="s")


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
#: ``ik="dls"``: the largest distance between the reference's hand, FK(q_d),
#: and the path before the path is refused as out of reach — checked by the
#: core at every sample as the reference is built (DLS_PATH_TOLERANCE_M in
#: crates/core/src/reference/trajectory.rs, where the reason is written).
DLS_REACH_TOL_M = _core.DLS_PATH_TOLERANCE_M
BLEND_S = 0.25
TURN_ACCEL = 4.0


class _Task(abc.ABC):
    robot_name: str
    joint_names: list[str]

    def _built_for(self, robot) -> None:
        """Remember the robot this task is for: its joint values are that robot's, in its order."""
        self.robot_name, self.joint_names = robot.name, list(robot.joint_names)

    def _check_robot(self, robot) -> None:
        """A task built for one robot is refused on another, even with as many joints (its
        values would drive the wrong joints)."""
        if robot.name != self.robot_name or list(robot.joint_names) != self.joint_names:
            raise ValueError(
                f"task {type(self).__name__}: built for robot '{self.robot_name}' (joints {self.joint_names}); "
                f"this robot is '{robot.name}' (joints {list(robot.joint_names)}); build the task for it"
            )

    @abc.abstractmethod
    def spec(self, robot) -> dict:
        """Plain data for the compiled core."""

    def peak_speed(self, robot, control_dt: float = 1e-3) -> list[float]:
        """Peak speed per joint (rad/s), as a session checks it against its speed limits."""
        return _core.task_peak_speed(robot, self.spec(robot), control_dt)

    def sample(self, robot, t, control_dt: float = 1e-3) -> dict:
        """q, qd, qdd (each (len(t), n)) at times t, from the compiled generator."""
        return _core.sample_task(robot, self.spec(robot), [float(x) for x in np.atleast_1d(t)], control_dt)


class Sinusoid(_Task):
    """q_d = offset + A·sin(2πf t + φ); joints with zero amplitude hold their offset.

    ``offset_rad=None`` is the robot's home posture (``exorehab.robots.home``).
    """

    def __init__(self, robot, amplitude_rad, frequency_hz, phase_rad=0.0, offset_rad=None, duration_s=10.0):
        self._built_for(robot)
        self.amplitude_rad = per_joint(robot, amplitude_rad, "amplitude_rad")
        self.frequency_hz = _frequencies(robot, frequency_hz, "frequency_hz")
        self.phase_rad = per_joint(robot, phase_rad, "phase_rad")
        self.offset_rad = per_joint(robot, offset_rad, "offset_rad", default=home(robot))
        self.duration_s = _duration(duration_s)

    def spec(self, robot) -> dict:
        self._check_robot(robot)
        return {
            "kind": "sinusoid",
            "amplitude": self.amplitude_rad,
            "frequency": self.frequency_hz,
            "phase": self.phase_rad,
            "offset": self.offset_rad,
            "duration": self.duration_s,
        }


class PiecewiseSinusoid(_Task):
    """Amplitude/frequency switch at segment starts (document 000 protocol B).

    ``segments``: list of ``(start_s, amplitude_rad, frequency_hz)``, the first
    starting at 0. The phase is carried across each switch (errata 000) and
    amplitude and frequency blend over ``blend_s`` seconds with a minimum-jerk
    profile, keeping q_d, q̇_d and q̈_d continuous.
    """

    def __init__(self, robot, segments: Sequence, phase_rad=0.0, offset_rad=None, blend_s=BLEND_S, duration_s=None):
        self._built_for(robot)
        if isinstance(segments, (str, bytes, Mapping)) or not isinstance(segments, Sequence) or not segments:
            raise ValueError(
                f"segments: {segments!r} must be a list of (start_s, amplitude_rad, frequency_hz), at least one"
            )
        self.segments: list[dict] = []
        last = -math.inf
        for k, seg in enumerate(segments):
            if isinstance(seg, (str, bytes, Mapping)) or not hasattr(seg, "__len__") or len(seg) != 3:
                raise ValueError(f"segments[{k}]: {seg!r} must be (start_s, amplitude_rad, frequency_hz)")
            start, amp, freq = seg
            start = check_number(f"segments[{k}] start_s", start, 0.0, unit="s")
            if k == 0 and start != 0.0:
                raise ValueError(f"segments: the first segment must start at 0, not {start}")
            if start <= last:
                raise ValueError(f"segments: segment {k} starts at {start} s, not after the previous one")
            last = start
            self.segments.append(
                {
                    "start": start,
                    "amplitude": per_joint(robot, amp, f"segments[{k}] amplitude_rad"),
                    "frequency": _frequencies(robot, freq, f"segments[{k}] frequency_hz"),
                }
            )
        gaps = [b["start"] - a["start"] for a, b in zip(self.segments, self.segments[1:], strict=False)]
        blend_s = _transition("blend_s", blend_s)
        if gaps and blend_s > min(gaps):
            raise ValueError(f"blend_s: {blend_s} s must be ≥ 0 and not longer than the shortest segment")
        self.phase_rad = per_joint(robot, phase_rad, "phase_rad")
        self.offset_rad = per_joint(robot, offset_rad, "offset_rad", default=home(robot))
        self.blend_s = float(blend_s)
        self.duration_s = (
            _duration(duration_s)
            if duration_s is not None
            else _duration(last + 2.0, "duration_s (last start_s + 2 s)")
        )

    def spec(self, robot) -> dict:
        self._check_robot(robot)
        return {
            "kind": "piecewise_sinusoid",
            "segments": self.segments,
            "phase": self.phase_rad,
            "offset": self.offset_rad,
            "blend": self.blend_s,
            "duration": self.duration_s,
        }


class Step(_Task):
    """From ``initial_rad`` (default home) to ``target_rad`` at ``time_s``; ``rise_s`` > 0
    smooths the transition into a minimum-jerk move of that length (0: ideal step, q̇_d = q̈_d = 0)."""

    def __init__(self, robot, target_rad, time_s=STEP_TIME_S, initial_rad=None, rise_s=0.0, duration_s=12.0):
        self._built_for(robot)
        self.initial_rad = per_joint(robot, initial_rad, "initial_rad", default=home(robot))
        self.target_rad = per_joint(robot, target_rad, "target_rad", default=np.asarray(self.initial_rad))
        self.time_s = check_number("time_s", time_s, 0.0, unit="s")
        self.rise_s = _transition("rise_s", rise_s)
        self.duration_s = _duration(duration_s)

    def spec(self, robot) -> dict:
        self._check_robot(robot)
        return {
            "kind": "step",
            "initial": self.initial_rad,
            "target": self.target_rad,
            "time": self.time_s,
            "rise": self.rise_s,
            "duration": self.duration_s,
        }


class MinJerk(_Task):
    """Minimum-jerk point-to-point from ``start_rad`` (default home) to ``goal_rad``
    over [t0_s, t0_s + move_time_s]."""

    def __init__(self, robot, goal_rad, move_time_s=2.0, start_rad=None, t0_s=0.0, duration_s=None):
        self._built_for(robot)
        self.start_rad = per_joint(robot, start_rad, "start_rad", default=home(robot))
        self.goal_rad = per_joint(robot, goal_rad, "goal_rad", default=np.asarray(self.start_rad))
        self.move_time_s = _transition("move_time_s", move_time_s, zero_ok=False)
        self.t0_s = check_number("t0_s", t0_s, 0.0, unit="s")
        self.duration_s = (
            _duration(duration_s)
            if duration_s is not None
            else _duration(self.t0_s + self.move_time_s + 1.0, "duration_s (t0_s + move_time_s + 1 s)")
        )

    def spec(self, robot) -> dict:
        self._check_robot(robot)
        return {
            "kind": "min_jerk",
            "start": self.start_rad,
            "goal": self.goal_rad,
            "t0": self.t0_s,
            "move_time": self.move_time_s,
            "duration": self.duration_s,
        }


class ConstantSpeed(_Task):
    """Back and forth between ``low_rad`` and ``high_rad`` at ``speed_rad_s`` (e.g.
    48°/s, document 002 ch. 4), trapezoidal velocity with ``accel_rad_s2`` at the
    turns; joints with speed 0 hold ``low_rad`` (default home)."""

    def __init__(self, robot, speed_rad_s, low_rad=None, high_rad=None, accel_rad_s2=TURN_ACCEL, duration_s=10.0):
        self._built_for(robot)
        self.low_rad = per_joint(robot, low_rad, "low_rad", default=home(robot))
        self.high_rad = per_joint(robot, high_rad, "high_rad", default=np.asarray(self.low_rad))
        self.speed_rad_s = per_joint(robot, speed_rad_s, "speed_rad_s")
        # At least 1e-3 rad/s² (500 s to reach 0.5 rad/s): below, the turns never end and speed/accel overflows.
        self.accel_rad_s2 = check_number("accel_rad_s2", accel_rad_s2, 1e-3, unit="rad/s²")
        self.duration_s = _duration(duration_s)

    def spec(self, robot) -> dict:
        self._check_robot(robot)
        return {
            "kind": "constant_speed",
            "low": self.low_rad,
            "high": self.high_rad,
            "speed": self.speed_rad_s,
            "accel": self.accel_rad_s2,
            "duration": self.duration_s,
        }


class CartesianWaypoints(_Task):
    """Straight segments through ``waypoints`` (m, base frame) and back to the
    start if ``close=True`` (start → A → B → C → start), each a minimum-jerk
    move peaking at ``speed_m_s``, with ``hold_s`` at each waypoint. The joint
    reference (position task, null-space pull to the start posture, sampled
    at the control rate) comes from ``ik="dls"``: first-order damped least
    squares resolved rate, or ``ik="pinv"``: document 002 eq. (5.1),
    θ̇_d = J⁺ẋ_d, θ̈_d = J⁺(ẍ_d − J̇θ̇_d), integrated so q_d, q̇_d, q̈_d are
    consistent, refused if the path nears a singularity; or a pose task
    holding the start's orientation, solved at every sample by ``ik="hik"``:
    document 002's human-like IK with the elbow at ``swivel_rad`` (0 = the
    lowest elbow), or ``ik="pik"``: pseudo-inverse point-to-point IK (B-PIK)
    (crates/core/src/reference/trajectory.rs)."""

    def __init__(
        self,
        robot,
        waypoints,
        speed_m_s=CARTESIAN_SPEED_M_S,
        start_rad=None,
        frame=None,
        close=True,
        hold_s=HOLD_S,
        ik=CARTESIAN_IK,
        swivel_rad=0.0,
    ):
        self._built_for(robot)
        if not isinstance(ik, str) or ik not in ("dls", "pinv", "hik", "pik"):
            raise ValueError(f"ik: {ik!r} must be 'dls', 'pinv', 'hik' or 'pik'")
        self.ik = ik
        self.swivel_rad = check_number("swivel_rad", swivel_rad, unit="rad")
        try:
            pts = np.asarray(waypoints, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"waypoints: expected a finite (k, 3) array of positions, got {waypoints!r}") from None
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0 or not np.all(np.isfinite(pts)):
            raise ValueError(f"waypoints: expected a finite (k, 3) array of positions, got shape {pts.shape}")
        self.speed_m_s = check_number("speed_m_s", speed_m_s, 0.0, low_open=True, unit="m/s")
        self.hold_s = check_number("hold_s", hold_s, 0.0, unit="s")
        if frame is not None and (not isinstance(frame, str) or frame not in robot.frame_names):
            raise ValueError(f"frame: {frame!r} is not a frame of {robot.name}: {robot.frame_names}")
        if not isinstance(close, (bool, np.bool_)):
            raise ValueError(f"close: {close!r} must be True or False")
        self.q0 = per_joint(robot, start_rad, "start_rad", default=home(robot))
        if close:
            start_pos = robot.fk(self.q0, frame)[:3, 3]
            pts = np.vstack([pts, start_pos])
        self.waypoints = pts.tolist()
        self.frame = frame
        # The path's duration, as the core times it (CartesianPath::new): each segment 15/8 · length / speed
        # (at least one control period) plus the hold, plus a last hold; bounded like every task's.
        points = np.vstack([robot.fk(self.q0, frame)[:3, 3], pts])
        lengths = np.linalg.norm(np.diff(points, axis=0), axis=1)
        self.duration_s = float(np.sum(lengths / self.speed_m_s * 15.0 / 8.0 + self.hold_s) + self.hold_s)
        if not self.duration_s <= MAX_DURATION_S:
            raise ValueError(
                f"waypoints, speed_m_s, hold_s: the path would last {self.duration_s:.4g} s, more than "
                f"{MAX_DURATION_S:g} s"
            )

    def spec(self, robot) -> dict:
        self._check_robot(robot)
        return {
            "kind": "cartesian",
            "q0": self.q0,
            "waypoints": self.waypoints,
            "speed": self.speed_m_s,
            "frame": self.frame,
            "hold": self.hold_s,
            "ik": self.ik,
            "swivel": self.swivel_rad,
        }
