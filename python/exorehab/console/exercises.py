"""The exercise library: the project's tasks and active modes as exercises a
therapist prescribes, each parameter declared once (name, type, default,
bounds, unit, meaning) — the forms, the API's checks and the docs table
(docs/console.md) come from these declarations.

An exercise's parameters are checked against the patient's range of motion
and the robot's limits, and every refusal names the field and the reason,
so the form shows it next to the field. What an exercise runs is built here
too: the task (its start posture and motion), the active mode, and, for the
simulated device, the virtual patient who pushes (active modes) or the
therapist's hand that moves the arm (measuring the range).

Kinds: ``joint`` (a passive joint exercise: the robot moves one joint
between two angles), ``cartesian`` (a passive path of the hand: reach to
eat, the triangle), ``active`` (the patient moves, the robot follows the
force: document 002's compliance and intention modes), ``measure`` (the
robot compliant, the therapist moves the arm, the extremes become the
proposed range).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from exorehab import active, controllers, robots, tasks

#: Kept between a motion and the patient's range (deg): the supervisor's soft
#: zone (Limits::soft_zone_rad, 5°) starts at the range's ends, so an exercise
#: that stays this far inside never drives into it.
RANGE_MARGIN_DEG = 5.0
#: The fastest passive joint motion prescribed (deg/s, peak). ASSUMED: slow
#: passive mobilisation; the robot's own joint velocity limit also applies.
MAX_JOINT_SPEED_DEG_S = 60.0
#: The fastest hand speed of a passive path (cm/s, peak); ASSUMED, about
#: twice document 002's 10 cm/s default.
MAX_HAND_SPEED_CM_S = 20.0
#: Scoring tolerance: a cycle scores when the joint error is within this (deg) …
SCORE_TOLERANCE_DEG = 5.0
#: … or, on a path, the hand within this of its target (cm).
SCORE_TOLERANCE_CM = 3.0
#: The largest compliance gain a session uses (m/N): 100 % assistance. The
#: largest of the sweep in docs/experiments.md that follows the patient stably.
MAX_COMPLIANCE_KF = 0.002
#: The intention mode's gain at 100 % assistance (m/N), active.Intention's default.
MAX_INTENTION_GAIN = 0.005


@dataclasses.dataclass(frozen=True)
class Param:
    """One parameter of an exercise, declared once."""

    name: str
    kind: str  # "float", "int" or "choice"
    default: Any
    description: str
    unit: str = ""
    low: float | None = None
    high: float | None = None
    choices: tuple = ()

    def parse(self, raw) -> Any:
        """The value from a form or JSON, or a ValueError saying why not (the field's name is added by the caller)."""
        if raw is None or (isinstance(raw, str) and not raw.strip()):
            return self.default
        if self.kind == "choice":
            if raw not in self.choices:
                raise ValueError(f"{raw!r} must be one of {', '.join(map(str, self.choices))}")
            return raw
        if isinstance(raw, bool):
            raise ValueError(f"{raw!r} is not a number")
        try:
            v = float(raw)
        except (TypeError, ValueError):
            raise ValueError(f"{raw!r} is not a number") from None
        if not math.isfinite(v):
            raise ValueError(f"{raw!r} is not a finite number")
        if self.kind == "int":
            if v != int(v):
                raise ValueError(f"{raw!r} must be a whole number")
            v = int(v)
        if self.low is not None and v < self.low:
            raise ValueError(f"{v:g} {self.unit} is below the least allowed, {self.low:g} {self.unit}".strip())
        if self.high is not None and v > self.high:
            raise ValueError(f"{v:g} {self.unit} is above the most allowed, {self.high:g} {self.unit}".strip())
        return v


class ExerciseError(ValueError):
    """Parameters refused: ``fields`` maps each field to its reason."""

    def __init__(self, fields: dict[str, str]):
        self.fields = fields
        super().__init__("; ".join(f"{k}: {v}" for k, v in fields.items()))


@dataclasses.dataclass
class Plan:
    """What a session of an exercise runs."""

    task: Any
    mode: Any = None
    patient: Any = None
    controller: str = "BITDE-R"
    seconds: float = 10.0
    repetitions: int = 1
    #: One repetition's length (s), for counting repetitions done.
    period_s: float = 10.0
    #: The hand's path to show (m, the robot's root frame), or None.
    path: list | None = None
    #: The joint a joint exercise moves.
    joint: str | None = None


@dataclasses.dataclass(frozen=True)
class Exercise:
    name: str
    title: str
    kind: str
    description: str
    params: tuple[Param, ...]
    plan: Callable[..., Plan]
    #: The robot joint a joint exercise moves.
    joint: str | None = None

    def available_for(self, robot) -> bool:
        return self.joint is None or self.joint in robot.joint_names


def patient_range(robot, rom: dict | None) -> tuple[np.ndarray, np.ndarray]:
    """The patient's range per joint (rad): as recorded, else the robot's."""
    lo, hi = np.array(robot.lower, float), np.array(robot.upper, float)
    for j, (a, b) in (rom or {}).items():
        if j in robot.joint_names:
            i = robot.joint_names.index(j)
            lo[i], hi[i] = max(lo[i], a), min(hi[i], b)
    return lo, hi


def start_posture(robot, rom: dict | None) -> np.ndarray:
    """The robot's home posture moved inside the patient's range by twice the
    margin (the middle of a range narrower than that): every exercise starts
    clear of the supervisor's soft zones."""
    lo, hi = patient_range(robot, rom)
    m = math.radians(2 * RANGE_MARGIN_DEG)
    q = np.array(robots.home(robot), float)
    for i in range(robot.dof):
        q[i] = (lo[i] + hi[i]) / 2 if hi[i] - lo[i] <= 2 * m else min(max(q[i], lo[i] + m), hi[i] - m)
    return q


def _common_controller() -> Param:
    return Param(
        "controller",
        "choice",
        "BITDE-R",
        "the control law (its gains are the engineer's, on the session form)",
        choices=tuple(n for n in controllers.names() if n not in ("ZeroTorque", "OpenLoop", "Transparent")),
    )


def _joint_plan(joint: str):
    def plan(robot, rom, p) -> Plan:
        i = robot.joint_names.index(joint)
        lo, hi = patient_range(robot, rom)
        m = math.radians(RANGE_MARGIN_DEG)
        low, high = math.radians(p["low_deg"]), math.radians(p["high_deg"])
        errors = {}
        if not low < high:
            errors["high_deg"] = f"{p['high_deg']:g}° must be above the low end, {p['low_deg']:g}°"
        if low < lo[i] + m - 1e-9:
            errors["low_deg"] = (
                f"{p['low_deg']:g}° is outside the patient's range of {joint} "
                f"({math.degrees(lo[i]):.0f}°–{math.degrees(hi[i]):.0f}°, kept {RANGE_MARGIN_DEG:g}° inside)"
            )
        if high > hi[i] - m + 1e-9:
            errors["high_deg"] = (
                f"{p['high_deg']:g}° is outside the patient's range of {joint} "
                f"({math.degrees(lo[i]):.0f}°–{math.degrees(hi[i]):.0f}°, kept {RANGE_MARGIN_DEG:g}° inside)"
            )
        vmax = math.degrees(robot.velocity_limit[i])
        if p["speed_deg_s"] > vmax:
            errors["speed_deg_s"] = f"{p['speed_deg_s']:g}°/s is above the robot's {joint} limit, {vmax:.0f}°/s"
        if errors:
            raise ExerciseError(errors)
        q0 = start_posture(robot, rom)
        # From the low end at rest (a passive exercise starts still: no velocity step at the
        # first cycle): the middle − half the span · cos(2πft), i.e. a sine of phase −π/2,
        # peaking at the speed asked for.
        amp = (high - low) / 2
        f = math.radians(p["speed_deg_s"]) / (2 * math.pi * amp)
        period = 1.0 / f
        seconds = p["repetitions"] * period
        q0[i] = (low + high) / 2
        task = tasks.Sinusoid(robot, amplitude_rad={joint: amp}, frequency_hz=f, phase_rad={joint: -math.pi / 2},
                              offset_rad=q0, duration_s=seconds)  # fmt: skip
        return Plan(task, controller=p["controller"], seconds=seconds, repetitions=p["repetitions"],
                    period_s=period, joint=joint)  # fmt: skip

    return plan


def _joint_exercise(name: str, title: str, joint: str, low: float, high: float, what: str) -> Exercise:
    return Exercise(
        name,
        title,
        "joint",
        f"Passive: the robot moves {what} between two angles, the other joints held.",
        (
            Param("low_deg", "float", low, "the motion's low end (inside the patient's range)", "deg", -180, 180),
            Param("high_deg", "float", high, "the motion's high end (inside the patient's range)", "deg", -180, 180),
            Param("speed_deg_s", "float", 20.0, "peak joint speed", "deg/s", 1.0, MAX_JOINT_SPEED_DEG_S),
            Param("repetitions", "int", 5, "back-and-forth motions", "", 1, 200),
            _common_controller(),
        ),
        _joint_plan(joint),
        joint=joint,
    )


def _path_waypoints(robot, q0, which: str, size_cm: float) -> list:
    if which == "triangle":
        return active.triangle(robot, q0, size=size_cm / 100)
    return active.reach_to_eat(robot, q0)


def _check_path_in_range(robot, rom, task, errors_field: str) -> None:
    """The joint motion of a Cartesian path must stay inside the patient's range (with the margin)."""
    lo, hi = patient_range(robot, rom)
    m = math.radians(RANGE_MARGIN_DEG)
    s = task.sample(robot, np.linspace(0.0, task.duration_s, 400))
    qmin, qmax = s["q"].min(axis=0), s["q"].max(axis=0)
    for i, j in enumerate(robot.joint_names):
        if qmin[i] < lo[i] + m - 1e-6 or qmax[i] > hi[i] - m + 1e-6:
            raise ExerciseError(
                {
                    errors_field: f"the path needs {j} from {math.degrees(qmin[i]):.0f}° to "
                    f"{math.degrees(qmax[i]):.0f}°, outside the patient's range "
                    f"{math.degrees(lo[i]):.0f}°–{math.degrees(hi[i]):.0f}° (kept {RANGE_MARGIN_DEG:g}° inside)"
                }
            )


def _cartesian_plan(which: str):
    def plan(robot, rom, p) -> Plan:
        q0 = start_posture(robot, rom)
        pts = _path_waypoints(robot, q0, which, p.get("size_cm", 12.0))
        loop = pts * int(p["repetitions"])
        try:
            task = tasks.CartesianWaypoints(robot, loop, speed_m_s=p["speed_cm_s"] / 100, start_rad=q0, close=False)
        except ValueError as e:
            raise ExerciseError({"speed_cm_s": str(e)}) from None
        _check_path_in_range(robot, rom, task, "size_cm" if which == "triangle" else "speed_cm_s")
        x0 = robot.fk(q0)[:3, 3].tolist()
        return Plan(task, controller=p["controller"], seconds=task.duration_s, repetitions=int(p["repetitions"]),
                    period_s=task.duration_s / p["repetitions"], path=[x0, *pts])  # fmt: skip

    return plan


def _active_plan(kind: str):
    def plan(robot, rom, p) -> Plan:
        q0 = start_posture(robot, rom)
        pts = _path_waypoints(robot, q0, "triangle", p["size_cm"])
        share = p["assistance_pct"] / 100
        mode = (
            active.Compliance(kf=MAX_COMPLIANCE_KF * share)
            if kind == "compliance"
            else active.Intention(gain=MAX_INTENTION_GAIN * share)
        )
        loop = pts * int(p["repetitions"])
        # The path shown on screen, timed as a passive one at the patient's pace.
        shown = tasks.CartesianWaypoints(robot, loop, speed_m_s=p["speed_cm_s"] / 100, start_rad=q0, close=False)
        hold = tasks.Sinusoid(robot, amplitude_rad=0.0, frequency_hz=0.0, offset_rad=q0, duration_s=shown.duration_s)
        # In simulation, the virtual patient tries to follow the path shown (document 002's active scenarios).
        who = active.VirtualPatient.weak if p["patient_strength"] == "weak" else active.VirtualPatient.healthy
        vp = who(loop, speed=p["speed_cm_s"] / 100)
        x0 = robot.fk(q0)[:3, 3].tolist()
        return Plan(hold, mode=mode, patient=vp, controller=p["controller"], seconds=shown.duration_s,
                    repetitions=int(p["repetitions"]), period_s=shown.duration_s / p["repetitions"],
                    path=[x0, *pts])  # fmt: skip

    return plan


def _measure_plan(robot, rom, p) -> Plan:
    """The compliance mode at its largest stable gain: the robot follows the
    hand that pushes it and, released, holds the arm against gravity (a
    zero-torque robot would drop it: the thesis's free-motion scenario
    compensates the robot's weight only, not the patient's arm). In
    simulation the therapist's hand is a virtual patient sweeping the arm
    through reaches in three directions (forward, across and up, up), back
    to the start after each: directions a 10 cm sweep follows stably (the
    ETS-MARSE's human-like IK drifts towards the shoulder's stops on wider
    sweeps across and upward)."""
    q0 = start_posture(robot, {})
    x0 = robot.fk(q0)[:3, 3]
    r = p["sweep_cm"] / 100
    home = list(map(float, x0))
    sweep = [w for d in [(1, 0, 0), (0, -1, 0.5), (0, 0, 1)] for w in (list(map(float, x0 + np.array(d) * r)), home)]
    hold = tasks.Sinusoid(robot, amplitude_rad=0.0, frequency_hz=0.0, offset_rad=q0, duration_s=p["duration_s"])
    hand = active.VirtualPatient.healthy(sweep, speed=0.08)
    return Plan(hold, mode=active.Compliance(kf=MAX_COMPLIANCE_KF), patient=hand, controller="BITDE-R",
                seconds=p["duration_s"], repetitions=1, period_s=p["duration_s"])  # fmt: skip


def _active_exercise(name: str, title: str, kind: str, source: str) -> Exercise:
    return Exercise(
        name,
        title,
        "active",
        f"Active: the patient moves the handle along the triangle shown on screen; the robot follows the force "
        f"({source}). Assistance scales the mode's gain (100 % = the largest stable one).",
        (
            Param("assistance_pct", "float", 100.0, "how readily the robot follows the force", "%", 5, 100),
            Param("size_cm", "float", 10.0, "the triangle's size", "cm", 4, 20),
            Param("speed_cm_s", "float", 6.0, "the pace shown (the virtual patient's speed)", "cm/s", 1, 15),
            Param("repetitions", "int", 2, "triangles", "", 1, 50),
            Param(
                "patient_strength",
                "choice",
                "healthy",
                "simulated device only: the virtual patient's push",
                choices=("healthy", "weak"),
            ),  # fmt: skip
            _common_controller(),
        ),
        _active_plan(kind),
    )


LIBRARY: dict[str, Exercise] = {
    e.name: e
    for e in (
        _joint_exercise("elbow_flexion", "Elbow flexion/extension", "elbow_fe", 60.0, 100.0, "the elbow"),
        _joint_exercise("forearm_ps", "Forearm pronation/supination", "forearm_ps", -30.0, 30.0, "the forearm"),
        _joint_exercise(
            "shoulder_flexion",
            "Shoulder flexion/extension",
            "shoulder_vertical_fe",
            20.0,
            50.0,
            "the shoulder (vertical plane)",
        ),  # fmt: skip
        _joint_exercise("wrist_flexion", "Wrist flexion/extension", "wrist_fe", -20.0, 20.0, "the wrist"),
        Exercise(
            "reach_to_eat",
            "Reach to eat",
            "cartesian",
            "Passive: the hand is carried to a cup, to the mouth, back to the cup and home (document 002).",
            (
                Param("speed_cm_s", "float", 8.0, "peak hand speed", "cm/s", 1, MAX_HAND_SPEED_CM_S),
                Param("repetitions", "int", 2, "times through the path", "", 1, 50),
                _common_controller(),
            ),
            _cartesian_plan("reach_to_eat"),
        ),
        Exercise(
            "triangle",
            "Triangle",
            "cartesian",
            "Passive: the hand is carried around a triangle in the frontal plane (document 002 ch. 5).",
            (
                Param("size_cm", "float", 12.0, "the triangle's size", "cm", 4, 20),
                Param("speed_cm_s", "float", 8.0, "peak hand speed", "cm/s", 1, MAX_HAND_SPEED_CM_S),
                Param("repetitions", "int", 2, "triangles", "", 1, 50),
                _common_controller(),
            ),
            _cartesian_plan("triangle"),
        ),
        _active_exercise("active_compliance", "Active: compliance", "compliance", "document 002 ch. 3"),
        _active_exercise("active_intention", "Active: intention", "intention", "document 002 ch. 5"),
        Exercise(
            "measure_range",
            "Measure range of motion",
            "measure",
            "The robot follows the hand that moves it (the compliance mode at its largest stable gain) and holds "
            "the arm when released; the therapist moves the arm to its extremes; the extremes reached become the "
            "proposed range of motion.",
            (
                Param("duration_s", "float", 30.0, "time to move the arm through its range", "s", 5, 600),
                Param("sweep_cm", "float", 10.0, "simulated device only: the virtual therapist's reach", "cm", 2, 12),
            ),
            _measure_plan,
        ),
    )
}


def get(name: str) -> Exercise:
    if name not in LIBRARY:
        raise ExerciseError({"exercise": f"{name!r} is not in the library: {', '.join(LIBRARY)}"})
    return LIBRARY[name]


def parse(exercise: Exercise, raw: dict) -> dict:
    """The parameters from a form or JSON, every field checked; unknown fields are refused."""
    errors, out = {}, {}
    known = {p.name for p in exercise.params}
    for k in raw:
        if k not in known:
            errors[k] = f"not a parameter of {exercise.title} (known: {', '.join(sorted(known))})"
    for p in exercise.params:
        try:
            out[p.name] = p.parse(raw.get(p.name))
        except ValueError as e:
            errors[p.name] = str(e)
    if errors:
        raise ExerciseError(errors)
    return out


def plan(name: str, raw: dict, robot, rom: dict | None) -> tuple[dict, Plan]:
    """Check ``raw`` for exercise ``name`` on ``robot`` and the patient's range ``rom``; the parameters and the plan."""
    ex = get(name)
    if not ex.available_for(robot):
        raise ExerciseError({"exercise": f"{ex.title} needs the joint {ex.joint}, which {robot.name} does not have"})
    params = parse(ex, raw)
    try:
        return params, ex.plan(robot, rom, params)
    except ExerciseError:
        raise
    except ValueError as e:  # a task the library built but the core refused: say so on the form
        raise ExerciseError({"exercise": str(e)}) from None
