"""Per-call timing of the dynamics algorithms: Rust native, through Python,
and Pinocchio's Python binding on the same URDF in the same run.

Run: ``exorehab perf calls`` (documented in docs/performance.md).
"""

from __future__ import annotations

import platform
import timeit
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from exorehab import _core, robots

ALGORITHMS = ("fk", "jacobian", "jacobian_dot", "rnea", "crba", "coriolis", "gravity", "nle", "aba", "regressor")


@dataclass
class Row:
    algorithm: str
    native_ns: float
    python_ns: float
    pinocchio_ns: float | None


def _per_call_ns(fn: Callable[[], object], repeat: int = 5, number: int = 2000) -> float:
    """Best of `repeat` means over `number` calls (the least disturbed run)."""
    return min(timeit.repeat(fn, repeat=repeat, number=number)) / number * 1e9


def _ours(robot, q, v, a) -> dict[str, Callable[[], object]]:
    return {
        "fk": lambda: robot.fk(q),
        "jacobian": lambda: robot.jacobian(q),
        "jacobian_dot": lambda: robot.jacobian_dot(q, v),
        "rnea": lambda: robot.inverse_dynamics(q, v, a),
        "crba": lambda: robot.mass_matrix(q),
        "coriolis": lambda: robot.coriolis_matrix(q, v),
        "gravity": lambda: robot.gravity(q),
        "nle": lambda: robot.nonlinear_effects(q, v),
        "aba": lambda: robot.forward_dynamics(q, v, a),
        "regressor": lambda: robot.regressor(q, v, a),
    }


def _pinocchio(urdf_text: str, frame: str, q, v, a) -> dict[str, Callable[[], object]] | None:
    try:
        import pinocchio as pin
    except ImportError:
        return None
    model = pin.buildModelFromXML(urdf_text)
    data = model.createData()
    fid = model.getFrameId(frame, pin.BODY)
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def fk():
        pin.framesForwardKinematics(model, data, q)
        return data.oMf[fid].homogeneous

    def jdot():
        pin.computeJointJacobiansTimeVariation(model, data, q, v)
        return pin.getFrameJacobianTimeVariation(model, data, fid, lwa)

    return {
        "fk": fk,
        "jacobian": lambda: pin.computeFrameJacobian(model, data, q, fid, lwa),
        "jacobian_dot": jdot,
        "rnea": lambda: pin.rnea(model, data, q, v, a),
        "crba": lambda: pin.crba(model, data, q),
        "coriolis": lambda: pin.computeCoriolisMatrix(model, data, q, v),
        "gravity": lambda: pin.computeGeneralizedGravity(model, data, q),
        "nle": lambda: pin.nonLinearEffects(model, data, q, v),
        "aba": lambda: pin.aba(model, data, q, v, a),
        "regressor": lambda: pin.computeJointTorqueRegressor(model, data, q, v, a),
    }


def run(robot_name: str = "ets_marse", quick: bool = False) -> list[Row]:
    robot = robots.by_name(robot_name)
    rng = np.random.default_rng(0)
    n = robot.dof
    q, v, a = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    native = dict(_core.native_timings(robot, 2000 if quick else 200000))
    ours = _ours(robot, q, v, a)
    theirs = _pinocchio(_core.builtin_urdf(robot_name), robot.end_effector, q, v, a)
    number = 200 if quick else 5000
    rows = []
    for name in ALGORITHMS:
        py = _per_call_ns(ours[name], number=number)
        pn = _per_call_ns(theirs[name], number=number) if theirs else None
        rows.append(Row(name, native[name], py, pn))
    return rows


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    import os

    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"
