"""Fuzzers of the Python API and of the experiment and suite files (issue 15).

Each fuzzer is a Hypothesis strategy of *cases*: a call (``run``), the
field it puts an odd value in, and whether that value must be refused (an
oracle from the field's declared bounds: NaN, a string for a number, a
negative gain, an unknown key, ...). ``outcome(case)`` runs it and says:

- ``ok``: it succeeded, every number it returned is finite, and the value
  was not one that must be refused;
- ``clear``: it raised ValueError, TypeError (or, for a path, an OSError) naming the field (or one of
  the case's ``also`` words: a task's "leaves the range", a trial's
  "unstable trial", a file's name);
- ``unclear``: one of those not naming it;
- ``crash``: any other exception (an AttributeError, a numpy error, a Rust
  panic) — never allowed;
- ``silent``: it succeeded with NaN/inf output, or accepted a value that
  must be refused — a silently wrong result.

tests/test_fuzz.py asserts every case is ``ok`` or ``clear`` (small budgets);
tools/fuzz_report.py runs the same fuzzers with bigger ones and prints the counts.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import pathlib
import random
import re
import tempfile
import tomllib
from collections import Counter
from collections.abc import Callable

import numpy as np
from hypothesis import strategies as st

import exorehab as ex
from exorehab import bench, experiments
from exorehab import controllers as C

ROOT = pathlib.Path(__file__).resolve().parents[1]
ROBOTS = {name: ex.robots.by_name(name) for name in ex.BUILTIN_ROBOTS}
OUTCOMES = ("ok", "clear", "unclear", "crash", "silent")


@dataclasses.dataclass
class Case:
    """One call of a fuzzer: ``run()``, the field it perturbs, whether the value must be refused."""

    what: str
    field: str
    value: object
    run: Callable[[], object]
    must_refuse: bool = False
    also: tuple[str, ...] = ()
    needs: tuple[str, ...] = ()  # and one of these words, if any
    known: str | None = None  # a silent acceptance whose fix belongs elsewhere (see KNOWN_ELSEWHERE)


#: Unclear errors whose fix is known to lie elsewhere, by a pattern of the
#: message, with the reason. None today: AGSOSMC-TDE's β near 0 (its state
#: overflowed and the core named "argument 'qdd'") is now bounded by the
#: registry and a diverging law is named by the trial.
RUST_SIDE: dict = {}


def rust_side(detail: str) -> str | None:
    """The Rust-side reason of an unclear error, if it is a known one."""
    return next((why for pattern, why in RUST_SIDE.items() if pattern.search(detail)), None)


def known(case: Case, kind: str, detail: str) -> str | None:
    """Why a bad outcome is known and fixed elsewhere (the compiled core, the bench spec), or None."""
    if kind == "unclear":
        return rust_side(detail)
    if kind == "silent":
        return case.known
    return None


def finite(out) -> bool:
    """Every number in ``out`` (a Trial, an array, dicts and lists of them) is finite."""
    if out is None or isinstance(out, (str, bool, pathlib.Path)):
        return True
    if isinstance(out, ex.Trial):
        return all(finite(getattr(out, f.name)) for f in dataclasses.fields(out) if f.name != "log")
    if isinstance(out, dict):
        return all(finite(v) for v in out.values())
    if isinstance(out, (list, tuple)):
        return all(finite(v) for v in out)
    if isinstance(out, (int, float, np.number, np.ndarray)):
        arr = np.asarray(out)
        return not np.issubdtype(arr.dtype, np.number) or bool(np.all(np.isfinite(arr)))
    return True


def outcome(case: Case) -> tuple[str, str]:
    """(outcome, detail) of running ``case`` (module docs)."""
    try:
        out = case.run()
    except (ValueError, TypeError, OSError) as e:  # OSError: a path that is no file, named
        msg = str(e)
        named = any(n and n in msg for n in [case.field, *case.also]) and (
            not case.needs or any(n in msg for n in case.needs)
        )
        return ("clear" if named else "unclear"), f"{type(e).__name__}: {msg[:300]}"
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as e:  # a Rust panic is a BaseException
        return "crash", f"{type(e).__name__}: {str(e)[:300]}"
    if case.must_refuse:
        return "silent", f"accepted {case.value!r}"
    if not finite(out):
        return "silent", "non-finite output"
    return "ok", ""


class Tally:
    """Counts of outcomes per fuzzer, and a few examples of each bad one."""

    def __init__(self):
        self.counts: dict[str, Counter] = {}
        self.examples: dict[tuple[str, str], dict[tuple[str, str], str]] = {}

    def add(self, fuzzer: str, case: Case, result: tuple[str, str]) -> None:
        kind, detail = result
        self.counts.setdefault(fuzzer, Counter())[kind] += 1
        if kind not in ("ok", "clear"):
            seen = self.examples.setdefault((fuzzer, kind), {})
            if len(seen) < 8 and (case.what, case.field) not in seen:  # one example per call and field
                seen[(case.what, case.field)] = f"{case.what} {case.field}={case.value!r}: {detail}"


# --------------------------------------------------------------------------
# Odd values
# --------------------------------------------------------------------------

NAN, INF = math.nan, math.inf
SPECIAL_FLOATS = [0.0, -0.0, -1.0, 1e-300, 5e-324, -5e-324, 1e300, -1e300, NAN, INF, -INF, 1e6, -1e6]
ODD_OBJECTS = [None, "", "high", "nan", "1e3", "inf", True, False, complex(1, 2), b"1", object(), [], {}, (), [[1.0]]]


def odd_scalar():
    """Numbers of every size and kind, and things that are not numbers."""
    return st.one_of(
        st.floats(-1e4, 1e4),
        st.sampled_from(SPECIAL_FLOATS),
        st.integers(-(10**20), 10**20),
        st.sampled_from([2**63, 2**64, -(2**63), np.float64(NAN), np.float32(2.5), np.int64(-3), np.uint64(7)]),
        st.sampled_from(ODD_OBJECTS),
        st.text(max_size=6),
    )


def odd_vector(n: int, joints: list[str]):
    """A per-joint value: scalars, sequences of every length, {joint: value} dicts with odd keys and values."""
    return st.one_of(
        odd_scalar(),
        st.lists(st.one_of(st.floats(-10, 10), st.sampled_from(SPECIAL_FLOATS)), min_size=0, max_size=n + 2),
        st.lists(odd_scalar(), min_size=n, max_size=n),
        st.dictionaries(
            st.sampled_from([*joints, "nope", ""]), st.one_of(st.floats(-10, 10), odd_scalar()), max_size=3
        ),
        st.builds(lambda v: np.full((n, 1), v), st.floats(-1, 1)),
    )


def is_number(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def not_a_number(v) -> bool:
    """Must be refused wherever a number is expected (None is "the default" and is not here)."""
    return v is not None and not is_number(v) and not isinstance(v, (bool, np.bool_, list, tuple, dict, np.ndarray))


# --------------------------------------------------------------------------
# 1. Controller parameters
# --------------------------------------------------------------------------

# Controllers a joint-space task can run (the others require a Cartesian reference).
JOINT_SPACE = [n for n, s in C.SPECS.items() if not s["requires"]]


def _in_bounds(v: float, bounds) -> bool:
    lo, hi, lo_closed, hi_closed = bounds
    if math.isnan(v):
        return False
    return (v > lo or (lo_closed and v == lo)) and (v < hi or (hi_closed and v == hi))


def _param_must_refuse(p: dict, v, robot) -> bool:
    """The oracle: values every controller must refuse for parameter ``p``."""
    if v is None:
        return False  # the default
    if p["shape"] == "flag":
        return not isinstance(v, (bool, np.bool_))
    if isinstance(v, (bool, np.bool_)):
        return True  # a flag where a number goes
    if isinstance(v, dict):
        if p["shape"] not in ("per_joint", "fixed"):
            return True
        if any(k not in robot.joint_names for k in v) and p["shape"] == "per_joint":
            return True
        vals = list(v.values())
    elif isinstance(v, (list, tuple, np.ndarray)):
        vals = list(np.asarray(v, dtype=object).ravel()) if not isinstance(v, np.ndarray) else list(v.ravel())
        if isinstance(v, np.ndarray) and v.ndim > 1 and p["shape"] == "per_joint":
            return True
        if p["shape"] == "per_joint" and len(vals) != robot.dof:
            return True
        if p["shape"] == "fixed" and len(vals) not in (1, p["length"]):
            return True
        if p["shape"] in ("scalar", "count") and len(vals) != 1:
            return True
    else:
        vals = [v]
    if any(not is_number(x) for x in vals):  # text, None, flags, nested lists among the numbers
        return True
    if p["shape"] == "count" and any(float(x) != int(x) for x in vals if math.isfinite(float(x))):
        return True
    return any(not _in_bounds(float(x), p["bounds"]) for x in vals)


def _short_task(robot):
    q = ex.robots.home(robot)
    j = robot.joint_names.index("elbow_fe")
    amp = {"elbow_fe": 0.1}
    return ex.tasks.Sinusoid(robot, amp, 0.5, offset_rad={"elbow_fe": float(q[j]) or 0.8}, duration_s=0.03)


@st.composite
def controller_cases(draw):
    """A registered controller with one parameter odd (the others defaults), made, specified for a
    robot and run for 30 ms on it."""
    name = draw(st.sampled_from(JOINT_SPACE[:]))
    spec = C.SPECS[name]
    robot_name = draw(st.sampled_from(sorted(ROBOTS)))
    robot = ROBOTS[robot_name]
    if not spec["params"]:
        key, value, p = draw(st.sampled_from(["bogus", "kp"])), draw(odd_scalar()), None
    else:
        p = draw(st.sampled_from(spec["params"]))
        key = C.python_name(p["name"])
        value = draw(odd_vector(robot.dof, robot.joint_names) if p["shape"] != "flag" else odd_scalar())
    task = _short_task(robot)

    def run():
        ctl = C.by_name(name, **{p["name"] if p else key: value})
        ctl.spec(robot)
        return ex.simulate(robot, ctl, task)

    refuse = (value is not None) if p is None else _param_must_refuse(p, value, robot)
    field = key if p is None else p["name"]
    return Case(f"{name} on {robot_name}", field, value, run, refuse, also=("unstable trial", "leaves the range"))


# --------------------------------------------------------------------------
# 2. Task arguments
# --------------------------------------------------------------------------


def _task_defaults(robot) -> dict[str, tuple[type, dict]]:
    x0 = robot.fk(ex.robots.home(robot))[:3, 3]
    return {
        "Sinusoid": (
            ex.tasks.Sinusoid,
            {"amplitude_rad": {"elbow_fe": 0.1}, "frequency_hz": 0.5, "phase_rad": 0.0, "duration_s": 1.0},
        ),
        "PiecewiseSinusoid": (
            ex.tasks.PiecewiseSinusoid,
            {"segments": [(0.0, {"elbow_fe": 0.1}, 0.5), (1.0, {"elbow_fe": 0.05}, 1.0)], "blend_s": 0.25},
        ),
        "Step": (ex.tasks.Step, {"target_rad": {"elbow_fe": 1.2}, "time_s": 0.5, "rise_s": 0.2, "duration_s": 1.0}),
        "MinJerk": (ex.tasks.MinJerk, {"goal_rad": {"elbow_fe": 1.2}, "move_time_s": 0.5, "t0_s": 0.1}),
        "ConstantSpeed": (
            ex.tasks.ConstantSpeed,
            {
                "speed_rad_s": {"elbow_fe": 0.5},
                "low_rad": {"elbow_fe": 1.0},
                "high_rad": {"elbow_fe": 1.4},
                "accel_rad_s2": 4.0,
                "duration_s": 1.0,
            },
        ),
        "CartesianWaypoints": (
            ex.tasks.CartesianWaypoints,
            {
                "waypoints": [list(x0 + [0.0, 0.0, 0.02])],
                "speed_m_s": 0.1,
                "hold_s": 0.1,
                "ik": "dls" if robot.name != "ets_marse" else "pinv",
                "swivel_rad": 0.0,
                "close": True,
            },
        ),
    }


TIME_ARGS = {"duration_s", "time_s", "rise_s", "move_time_s", "t0_s", "blend_s", "hold_s"}
POSITIVE_ARGS = {"duration_s", "move_time_s", "accel_rad_s2", "speed_m_s"}


def _task_must_refuse(arg: str, v) -> bool:
    if arg == "close":
        return not isinstance(v, (bool, np.bool_))
    if arg == "ik":
        return v not in ("dls", "pinv", "hik", "pik")
    if arg in ("segments", "waypoints"):
        return v is None or isinstance(v, (int, float, str, bytes))
    if v is None:  # a per-joint value's None is its default (0, or the home posture)
        return arg in (TIME_ARGS | POSITIVE_ARGS) - {"duration_s"}
    if not_a_number(v):
        return True
    if is_number(v):
        f = float(v)
        if not math.isfinite(f):
            return True
        if arg in POSITIVE_ARGS and f <= 0:
            return True
        if arg in TIME_ARGS and f < 0:
            return True
    return False


@st.composite
def task_cases(draw):
    """A task with one argument odd, built for a robot and sampled (its whole reference is built)."""
    robot_name = draw(st.sampled_from(sorted(ROBOTS)))
    robot = ROBOTS[robot_name]
    kind = draw(st.sampled_from(sorted(_task_defaults(robot))))
    cls, kwargs = _task_defaults(robot)[kind]
    arg = draw(st.sampled_from(sorted({*kwargs, *({"offset_rad"} if kind in ("Sinusoid",) else set())})))
    value = draw(odd_vector(robot.dof, robot.joint_names) if arg.endswith("_rad") else odd_scalar())
    if arg in ("segments", "waypoints") and draw(st.booleans()):
        value = draw(st.lists(st.one_of(st.tuples(odd_scalar(), odd_scalar(), odd_scalar()), odd_scalar()), max_size=3))
    dt = 1.0 / ex._core.robot_defaults(robot)["control_rate_hz"]

    def run():
        task = cls(robot, **{**kwargs, arg: value})
        out = task.sample(robot, [0.0, 0.01, 0.3, 0.6], dt)
        return {k: out[k] for k in ("q", "qd", "qdd", *(("x",) if kind == "CartesianWaypoints" else ()))}

    return Case(
        f"{kind} on {robot_name}",
        arg,
        value,
        run,
        _task_must_refuse(arg, value),
        also=("leaves the range", "unreachable", "singularity", "segments", "waypoints"),
    )


# --------------------------------------------------------------------------
# 3. Subjects: Subject, Spasticity, Tremor, Voluntary
# --------------------------------------------------------------------------

S = ex.subjects
# field -> (low, high) of the valid interval, both ends included (the module's bounds).
SUBJECT_BOUNDS = {
    "height_m": (1.0, 2.5),
    "mass_kg": (20.0, 250.0),
    "stiffness": (0.0, S.PASSIVE_STIFFNESS_MAX),
    "damping": (0.0, S.PASSIVE_DAMPING_MAX),
    "upper_arm_m": (0.03, 0.6),
    "forearm_m": (0.03, 0.6),
    "hand_m": (0.03, 0.6),
}
SPASTIC_BOUNDS = {"gain": (0.0, S.SPASTIC_GAIN_MAX), "threshold": (0.0, S.SPASTIC_THRESHOLD_MAX)}
TREMOR_BOUNDS = {"frequency": (0.5, 30.0), "amplitude": (0.0, 10.0)}
VOLUNTARY_BOUNDS = {
    "start": (0.0, INF),
    "move_time": (0.0, S.MOVE_TIME_MAX_S),
    "stiffness": (0.0, S.VOLUNTARY_STIFFNESS_MAX),
    "damping": (0.0, S.VOLUNTARY_DAMPING_MAX),
}


def _outside(v, interval, open_low=False) -> bool:
    if not is_number(v):
        return True
    f, (lo, hi) = float(v), interval
    return not math.isfinite(f) or f < lo or f > hi or (open_low and f == lo)


@st.composite
def subject_cases(draw):
    """A subject with one odd field — its own, or its spasticity's, tremor's or voluntary push's — made
    and worn for 30 ms."""
    robot_name = draw(st.sampled_from(sorted(ROBOTS)))
    robot = ROBOTS[robot_name]
    part = draw(st.sampled_from(["subject", "spasticity", "tremor", "voluntary"]))
    kwargs: dict = {"sex": "F", "height_m": 1.65, "mass_kg": 60.0}
    value = draw(odd_scalar())
    if part == "subject":
        field = draw(st.sampled_from([*SUBJECT_BOUNDS, "sex", "side", "name", "spasticity", "tremor", "voluntary"]))
        if field == "spasticity":
            value = draw(st.one_of(st.sampled_from(["0", "1", "1+", "2", "3", "4", "5", "x"]), odd_scalar()))
        kwargs[field] = value
        if field in SUBJECT_BOUNDS:
            refuse = (
                value is not None
                and _outside(value, SUBJECT_BOUNDS[field])
                or (value is None and field in ("height_m", "mass_kg", "stiffness", "damping"))
            )
        elif field == "sex":
            refuse = not (isinstance(value, str) and value[:1].upper() in ("F", "M"))
        elif field == "side":
            refuse = value not in ("right", "left")
        elif field == "name":
            refuse = not isinstance(value, str)
        elif field == "spasticity":
            empty = isinstance(value, (list, tuple)) and len(value) == 0  # no spasticity, said as a list
            refuse = value is not None and not empty and not (isinstance(value, str) and value in S.ASHWORTH)
        else:
            refuse = value is not None

        def make():
            return S.Subject(**kwargs)

    else:
        cls, bounds = {
            "spasticity": (S.Spasticity, SPASTIC_BOUNDS),
            "tremor": (S.Tremor, TREMOR_BOUNDS),
            "voluntary": (S.Voluntary, VOLUNTARY_BOUNDS),
        }[part]
        extra = {"voluntary": ["target"], "spasticity": ["joint", "stretch_direction"], "tremor": ["joints"]}[part]
        field = draw(st.sampled_from([*bounds, *extra]))
        base: dict = {"target": tuple(ex.robots.home(robot))} if part == "voluntary" else {}
        if field in ("joint", "joints", "target"):
            value = draw(st.one_of(odd_scalar(), odd_vector(robot.dof, robot.joint_names)))
        base[field] = value
        if field in bounds:
            refuse = _outside(value, bounds[field], open_low=(part, field) == ("voluntary", "move_time"))
        elif field == "stretch_direction":
            refuse = not (is_number(value) and value in (-1, 1))
        elif field == "joint":
            refuse = not (isinstance(value, str) and value)
        else:
            refuse = False  # joint names and targets: judged by the robot (a clear error or a run)

        def make():
            return S.Subject("F", 1.65, 60.0, **{part: cls(**base)})

    task = _short_task(robot)

    def run():
        return ex.simulate(robot, ex.controllers.PDGravity(), task, subject=make())

    return Case(f"{part} on {robot_name}", field, value, run, refuse, also=("unstable trial", "leaves the range"))


# --------------------------------------------------------------------------
# 4. Scenario fields
# --------------------------------------------------------------------------

SCENARIO_FIELDS = {
    name: f
    for name, f in ex.Scenario.model_fields.items()
    if name not in ("added_masses", "disturbances", "locked_joints", "return_spring")
}
DISTURBANCE = {"kind": "impulse", "time": 0.01, "duration": 0.01, "wrench": [1.0, 0, 0, 0, 0, 0]}


@st.composite
def scenario_cases(draw):
    """A scenario with one odd field (or an odd disturbance, added mass or locked joint), loaded and
    run for 30 ms."""
    robot_name = draw(st.sampled_from(sorted(ROBOTS)))
    robot = ROBOTS[robot_name]
    kind = draw(st.sampled_from(["field", "disturbance", "added_mass", "locked", "unknown"]))
    value = draw(odd_scalar())
    scen: dict
    if kind == "field":
        field = draw(st.sampled_from(sorted(SCENARIO_FIELDS)))
        scen = {field: value}
        ann = str(SCENARIO_FIELDS[field].annotation)
        numeric = "float" in ann
        refuse = (numeric and (not_a_number(value) or (is_number(value) and not math.isfinite(float(value))))) or (
            "bool" in ann and "float" not in ann and isinstance(value, (complex, object)) and not_a_number(value)
        )
    elif kind == "disturbance":
        field = draw(st.sampled_from(["time", "duration", "wrench", "frame", "kind"]))
        scen = {"disturbances": [{**DISTURBANCE, field: value}]}
        refuse = field in ("time", "duration") and (
            not_a_number(value) or (is_number(value) and (not math.isfinite(float(value)) or float(value) < 0))
        )
    elif kind == "added_mass":
        field = draw(st.sampled_from(["link", "mass_kg", "position"]))
        mass = {"link": robot.frame_names[-1], "mass_kg": 0.5, "position": [0.0, 0.0, 0.0], field: value}
        scen = {"added_masses": [mass]}
        refuse = field == "mass_kg" and (not is_number(value) or not 0 <= float(value) <= 50)
    elif kind == "locked":
        field = "locked_joints"
        value = draw(st.one_of(odd_scalar(), st.lists(st.sampled_from([*robot.joint_names, "nope", ""]), max_size=3)))
        scen = {"locked_joints": value}
        refuse = isinstance(value, list) and any(j not in robot.joint_names for j in value)
    else:
        field = draw(st.sampled_from(["colour", "payload", "sensor"]))
        scen = {field: value}
        refuse = True
    task = _short_task(robot)

    def run():
        return ex.simulate(robot, ex.controllers.PDGravity(), task, scenario=ex.Scenario.load(scen))

    return Case(f"scenario ({kind}) on {robot_name}", field, value, run, refuse, also=("unstable trial",))


# --------------------------------------------------------------------------
# 5. simulate's arguments
# --------------------------------------------------------------------------


class _NoStep:
    pass


class _BadStep:
    def step(self, *args):
        return "torque"


class _NanStep:
    def step(self, t, q, qd, q_des, qd_des, qdd_des, extras):
        return [math.nan] * len(q)


@st.composite
def simulate_cases(draw):
    """``simulate`` with one argument odd: a wrong object, another robot's task, a bad seed, a Python
    controller that returns nonsense."""
    robot_name = draw(st.sampled_from(sorted(ROBOTS)))
    robot = ROBOTS[robot_name]
    other = ROBOTS[draw(st.sampled_from(sorted(ROBOTS)))]
    args = {
        "robot": robot,
        "controller": ex.controllers.CTC(),
        "task": _short_task(robot),
        "subject": None,
        "scenario": None,
        "seed": 0,
        "mode": None,
        "patient": None,
    }
    field = draw(st.sampled_from(sorted(args)))
    candidates = [
        odd_scalar(),
        st.sampled_from([other, _short_task(other), ex.controllers.PDGravity(), _NoStep(), _BadStep(), _NanStep()]),
        st.sampled_from([ex.subjects.wu2019("S1"), ex.active.Compliance(), ex.active.Intention(), {}]),
    ]
    value = draw(st.one_of(*candidates))
    allowed = {
        "robot": lambda v: v is robot,
        "controller": lambda v: isinstance(v, ex.controllers.Controller),
        "task": lambda v: isinstance(v, ex.tasks._Task) and v.robot_name == robot.name,
        "subject": lambda v: v is None or isinstance(v, ex.Subject),
        "scenario": lambda v: v is None or v == {},
        "seed": lambda v: isinstance(v, (int, np.integer)) and not isinstance(v, bool) and 0 <= int(v) < 2**64,
        "mode": lambda v: v is None or isinstance(v, (ex.active.Compliance, ex.active.Intention)),
        "patient": lambda v: v is None,
    }
    # The Python controllers: the core decides (a torque that is no number is refused naming it).
    refuse = not allowed[field](value) and not (field == "controller" and isinstance(value, _BadStep | _NanStep))
    if field == "robot" and isinstance(value, ex.Robot) and value.name == robot.name:
        refuse = False

    def run():
        return ex.simulate(**{**args, field: value})

    also = ("built for robot", "unstable trial", "controller", "torque", "step", "mode", "needs", "joint")
    return Case(f"simulate on {robot_name}", field, value, run, refuse, also=also)


API_FUZZERS = {
    "controller params": controller_cases,
    "task args": task_cases,
    "subject fields": subject_cases,
    "scenario fields": scenario_cases,
    "simulate args": simulate_cases,
}


# --------------------------------------------------------------------------
# 6. Experiment and suite files: a grammar-based TOML mutator
# --------------------------------------------------------------------------

FILES = sorted((ROOT / "experiments").glob("*.toml")) + [ROOT / "suites" / "default.toml"]


def toml_value(v) -> str:
    """``v`` as a TOML value (inline tables and arrays; NaN and infinities as TOML spells them)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        out = "".join(
            c if c not in '"\\' and (0x20 <= ord(c) < 0x7F or ord(c) > 0x9F) else f"\\u{ord(c):04x}" for c in v
        )
        return f'"{out}"'
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{toml_key(k)} = {toml_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return toml_value(str(v))  # dates and times


def toml_key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else toml_value(k)


def to_toml(doc: dict) -> str:
    """A TOML document of ``doc``: every top-level key on its own line, nested values inline."""
    return "".join(f"{toml_key(k)} = {toml_value(v)}\n" for k, v in doc.items())


def _paths(node, prefix=()):
    """Every (path, value) in the document tree, tables and arrays included."""
    yield prefix, node
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, (*prefix, i))


def _set(doc, path, value):
    node = doc
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value


def _delete(doc, path):
    node = doc
    for p in path[:-1]:
        node = node[p]
    del node[path[-1]]


TOML_ODD = [
    0,
    -1,
    -(2**63),
    2**63 - 1,
    1.5,
    -0.0,
    1e308,
    -1e-308,
    NAN,
    INF,
    -INF,
    "",
    " ",
    "../../x",
    "a/b",
    "x" * 300,
    "\u0000",
    "nan",
    "high",
    True,
    False,
    [],
    [1, "a"],
    [[]],
    {},
    {"bogus": 1},
]


def _key_of(path) -> str:
    keys = [p for p in path if isinstance(p, str)]
    return keys[-1] if keys else ""


def mutate(doc: dict, rng: random.Random) -> tuple[dict, str, object, tuple | None]:
    """One structural mutation of ``doc`` (in place): (doc, the key it touched, the new value, the path
    of what must be refused or None). Unknown keys, NaN and infinities in numbers (but an ``end``
    time), text in numbers and unsafe names must be refused."""
    paths = [p for p, _ in _paths(doc) if p]
    path = rng.choice(paths)
    node = doc
    for p in path:
        node = node[p]
    op = rng.choice(["value", "value", "value", "delete", "unknown key", "rename", "duplicate", "empty"])
    key = _key_of(path)
    if op == "value":
        new = copy.deepcopy(rng.choice(TOML_ODD))  # never share (and mutate) the module's values
        _set(doc, path, new)
        numeric = isinstance(node, (int, float)) and not isinstance(node, bool)
        in_free_dict = any(p in ("params", "mode") for p in path)  # the controller's own checks
        bad_number = numeric and isinstance(new, float) and not math.isfinite(new) and key != "end"
        bad_string = numeric and isinstance(new, str) and not in_free_dict
        bad_name = key in ("name", "label") and isinstance(node, str) and new in ("", " ", "../../x", "a/b", "\u0000")
        return doc, key, new, path if bad_number or bad_string or bad_name else None
    if op == "delete":
        _delete(doc, path)
        return doc, key, "<deleted>", None
    if op == "unknown key":
        tables = [p for p, v in _paths(doc) if isinstance(v, dict)]
        target = rng.choice(tables)
        holder = doc
        for p in target:
            holder = holder[p]
        holder["bogus_key"] = rng.choice([1, "x", 1.5, [1], {}])
        # Every table is strict: the schemas forbid extra keys, a controller's params and mode its own.
        return doc, "bogus_key", holder["bogus_key"], (*target, "bogus_key")
    if op == "rename":
        if isinstance(path[-1], str):
            parent = doc
            for p in path[:-1]:
                parent = parent[p]
            parent[path[-1] + "x"] = parent.pop(path[-1])
            return doc, path[-1] + "x", node, (*path[:-1], path[-1] + "x")
        return doc, key, node, None
    if op == "duplicate":
        lists = [p for p, v in _paths(doc) if isinstance(v, list) and v]
        if lists:
            target = rng.choice(lists)
            holder = doc
            for p in target:
                holder = holder[p]
            holder.append(copy.deepcopy(holder[0]))
            return doc, _key_of(target), "<duplicated>", None
        return doc, key, node, None
    _set(doc, path, type(node)() if isinstance(node, (list, dict, str)) else 0)
    return doc, key, "<emptied>", None


def text_mutate(text: str, rng: random.Random) -> str:
    """A textual mutation: truncation, a random byte, a BOM, a line duplicated or replaced, CRLF."""
    op = rng.choice(["truncate", "byte", "bom", "dup line", "garbage line", "crlf", "nul"])
    lines = text.splitlines(keepends=True)
    if op == "truncate":
        return text[: rng.randrange(len(text))]
    if op == "byte":
        k = rng.randrange(len(text))
        return text[:k] + chr(rng.randrange(1, 0x3000)) + text[k:]
    if op == "bom":
        return "\ufeff" + text
    if op == "dup line" and lines:
        k = rng.randrange(len(lines))
        return "".join(lines[: k + 1] + lines[k:])
    if op == "garbage line" and lines:
        k = rng.randrange(len(lines))
        lines[k] = rng.choice(["= 1\n", "[[\n", "x = \n", 'name = "a" "b"\n', "[tasks]\n", "a.b.c = 1\n"])
        return "".join(lines)
    if op == "crlf":
        return text.replace("\n", "\r\n")
    return text.replace("\n", "\n\x00", 1)


def _numbers(node):
    """The numbers of a loaded file, but an ``end`` time (which may be inf: "until the trial ends")."""
    if isinstance(node, dict):
        return {k: _numbers(v) for k, v in node.items() if k != "end"}
    if isinstance(node, (list, tuple)):
        return [_numbers(v) for v in node]
    return node


def _loader(path: pathlib.Path):
    return bench.load if path.parent.name == "suites" else experiments.load


_WORK = None


def _work_dir() -> pathlib.Path:
    """A folder laid out like the repository (experiments/, suites/, a link to tuned/) so a mutated
    file's ``from = "../tuned/…"`` still resolves."""
    global _WORK
    if _WORK is None:
        import atexit
        import shutil

        _WORK = pathlib.Path(tempfile.mkdtemp(prefix="exorehab-fuzz-"))
        atexit.register(shutil.rmtree, _WORK, ignore_errors=True)
        for d in ("experiments", "suites"):
            (_WORK / d).mkdir()
        (_WORK / "tuned").symlink_to(ROOT / "tuned")
    return _WORK


@st.composite
def file_cases(draw):
    """An experiment or suite file with 1–3 structural mutations, or a textual one, loaded (validated only)."""
    source = draw(st.sampled_from(FILES))
    rng = random.Random(draw(st.integers(0, 2**32)))
    text = source.read_text()
    target = _work_dir() / source.parent.name / f"mutated_{source.name}"
    if draw(st.integers(0, 3)) == 0:
        mutated = text_mutate(text, rng)
        raw = mutated.encode("utf-8", "surrogatepass")
        value, refuse, done, known_why = "<text>", False, [], None
    else:
        doc = tomllib.loads(text)
        done = []
        for _ in range(draw(st.integers(1, 3))):
            doc, key, new, bad = mutate(doc, rng)
            done.append((key, new, bad, [p for p in bad or () if isinstance(p, str)][-2:]))
        # What must be refused is still in the file (a later mutation may have deleted or replaced it).
        present = dict(_paths(doc))
        value = [(k, v) for k, v, _, _ in done]
        bad_paths = [bad for _, v, bad, _ in done if bad is not None and bad in present and present[bad] is v]
        refuse = bool(bad_paths)
        known_why = None
        raw = to_toml(doc).encode()
    load = _loader(source)

    def run():
        target.write_bytes(raw)
        return _numbers(load(target).model_dump())

    # The file is always named; and the key, when one bad value was put in (a TOML error names line and column).
    needs = tuple(k for k in done[0][3] if k) if len(done) == 1 and refuse else ()
    return Case(f"{source.name}", str(target), value, run, refuse, needs=needs, known=known_why)
