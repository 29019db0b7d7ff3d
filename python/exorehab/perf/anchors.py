"""The anchors in one run: the same robot's dynamics calls and the same
open-loop trial timed with exorehab, Pinocchio (its Python binding, the test
dependency) and MuJoCo (pip ``mujoco``), side by side.

Per call, through Python for all three (each call returns or fills an
array) and exorehab's compiled loop beside them: forward kinematics
(``mj_kinematics``), inverse dynamics (``mj_inverse``) and forward dynamics
(``mj_forward``, which also runs MuJoCo's collision, actuation and sensor
stages: the model has no contacts, so they are little). MuJoCo reads the
robot's exported MJCF (``Robot.to_mjcf``, the oracle of tests/test_mujoco.py:
the same mass matrix and bias forces to 1e-9), not the URDF, whose MuJoCo
import drops the armature and the joint limits' effort.

Per trial: the robot without a subject, driven open loop by the nominal
inverse dynamics of a sinusoid (``OpenLoop``) for ``seconds`` at 2 kHz with
RK4 at the control rate, no friction, ideal sensors: exorehab's compiled
trial (sensing, the law's inverse dynamics, logging, the plant); MuJoCo's C
loop (``mujoco.rollout``, RK4 at the same step) on exorehab's torque
sequence; and a Python loop of Pinocchio's ``aba`` doing RK4 on the same
torques. MuJoCo's and Pinocchio's loops integrate only (no law, no sensors,
no log), so they are a lower bound of what the same trial would cost there.

Run: ``exorehab perf anchors``. Printed numbers only; nothing is asserted on timing.
"""

from __future__ import annotations

import math
import time
import timeit

import numpy as np

import exorehab as ex
from exorehab import _core
from exorehab.perf import calls

CONTROL_RATE_HZ = 2000.0
#: The plant reduced to the rigid robot MuJoCo and Pinocchio integrate: no
#: friction, end stops, actuator lag or extra drive inertia, ideal sensors.
SCENARIO = {
    "plant_rate_hz": CONTROL_RATE_HZ,
    "plant_integrator": "rk4",  # what MuJoCo's and the Python loop's RK4 do
    "sensors": "ideal",
    "friction": False,
    "end_stops": False,
    "drive_inertia": False,
    "actuator_lag_s": 0.0,
}
#: The states are compared over the first AGREE_S seconds: open loop, every
#: rounding difference grows without bound afterwards.
AGREE_S = 0.5
CALLS = ("fk", "rnea", "aba")


def _states(robot, seed: int = 0):
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(robot.lower), np.asarray(robot.upper)
    return lo + rng.random(robot.dof) * (hi - lo), rng.normal(0.0, 1.0, robot.dof), rng.normal(0.0, 1.0, robot.dof)


def _best_us(fn, number: int = 3000, repeat: int = 5) -> float:
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def per_call(robot) -> list[dict]:
    """µs per call of each of CALLS: exorehab compiled and through Python, Pinocchio and MuJoCo through Python."""
    import mujoco
    import pinocchio as pin

    q, v, a = _states(robot)
    native = dict(_core.native_timings(robot, 200000))
    pm = pin.buildModelFromXML(robot.to_urdf())
    pm.armature = np.asarray(robot.armature, dtype=float)  # Pinocchio's URDF parser has no rotor inertia
    pd = pm.createData()
    mm = mujoco.MjModel.from_xml_string(robot.to_mjcf())
    md = mujoco.MjData(mm)
    md.qpos[:], md.qvel[:], md.qacc[:] = q, v, a
    tau = robot.inverse_dynamics(q, v, a)
    md.ctrl[:] = 0.0
    md.qfrc_applied[:] = tau
    ours = {
        "fk": lambda: robot.fk(q),
        "rnea": lambda: robot.inverse_dynamics(q, v, a),
        "aba": lambda: robot.forward_dynamics(q, v, tau),
    }
    pino = {
        "fk": lambda: pin.framesForwardKinematics(pm, pd, q),
        "rnea": lambda: pin.rnea(pm, pd, q, v, a),
        "aba": lambda: pin.aba(pm, pd, q, v, tau),
    }
    muj = {
        "fk": lambda: mujoco.mj_kinematics(mm, md),
        "rnea": lambda: mujoco.mj_inverse(mm, md),
        "aba": lambda: mujoco.mj_forward(mm, md),
    }
    rows = []
    for name in CALLS:
        rows.append(
            {
                "call": name,
                "exorehab_native_us": native[name] / 1000.0,
                "exorehab_python_us": _best_us(ours[name]),
                "pinocchio_python_us": _best_us(pino[name]),
                "mujoco_python_us": _best_us(muj[name]),
            }
        )
    return rows


def per_trial(robot, seconds: float = 10.0, repeats: int = 3) -> dict:
    """ms per open-loop trial: exorehab's compiled trial, MuJoCo's rollout and a Python + Pinocchio RK4 loop."""
    import mujoco
    import mujoco.rollout
    import pinocchio as pin

    amp = {"shoulder_ie": 0.3, "elbow_fe": 0.4, "forearm_ps": 0.3}  # exorehab perf trial's sinusoid
    task = ex.tasks.Sinusoid(robot, amplitude_rad=amp, frequency_hz=0.5, duration_s=seconds)

    def ours():
        return ex.simulate(robot, ex.controllers.OpenLoop(), task, scenario=SCENARIO, seed=0)

    best, trial = math.inf, ours()  # the first run warms up; the best of the next `repeats` counts
    for _ in range(repeats):
        start = time.perf_counter()
        trial = ours()
        best = min(best, time.perf_counter() - start)
    steps = len(trial.t) - 1
    dt = 1.0 / CONTROL_RATE_HZ
    # The torque the plant held over [t_k, t_k+1] is logged with sample k + 1 (the command
    # computed from the measurement at t_k; the first sample holds the start's).
    tau = np.ascontiguousarray(trial.tau[1 : steps + 1])
    q0, v0 = np.asarray(trial.q[0]), np.asarray(trial.qd[0])

    mm = mujoco.MjModel.from_xml_string(robot.to_mjcf(dt))
    # The export carries the drives' viscous and Coulomb friction (damping, frictionloss): off, as in SCENARIO.
    mm.dof_damping[:] = 0.0
    mm.dof_frictionloss[:] = 0.0
    md = mujoco.MjData(mm)
    md.qpos[:], md.qvel[:] = q0, v0
    state0 = np.zeros(mujoco.mj_stateSize(mm, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(mm, md, state0, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    mj_best, (states, _) = math.inf, mujoco.rollout.rollout(mm, md, state0, tau[None, :, :])
    for _ in range(repeats):
        start = time.perf_counter()
        states, _ = mujoco.rollout.rollout(mm, md, state0, tau[None, :, :])
        mj_best = min(mj_best, time.perf_counter() - start)
    nq = mm.nq
    mj_q = states[0, :, 1 : 1 + nq]  # FULLPHYSICS: time, qpos, qvel, ...

    pm = pin.buildModelFromXML(robot.to_urdf())
    pm.armature = np.asarray(robot.armature, dtype=float)  # Pinocchio's URDF parser has no rotor inertia
    pd = pm.createData()

    def pin_loop(n_steps):
        q, v = q0.copy(), v0.copy()
        out = np.empty((n_steps, len(q)))
        for k in range(n_steps):

            def f(q_, v_, u=tau[k]):
                return pin.aba(pm, pd, q_, v_, u).copy()  # aba returns its data's buffer

            a1 = f(q, v)
            q2, v2 = q + 0.5 * dt * v, v + 0.5 * dt * a1
            a2 = f(q2, v2)
            q3, v3 = q + 0.5 * dt * v2, v + 0.5 * dt * a2
            a3 = f(q3, v3)
            q4, v4 = q + dt * v3, v + dt * a3
            a4 = f(q4, v4)
            q = q + dt / 6.0 * (v + 2 * v2 + 2 * v3 + v4)
            v = v + dt / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
            out[k] = q
        return out

    pin_steps = min(steps, 4000)  # a Python loop: timed on the first 2 s, scaled to the trial
    pin_best, pin_q = math.inf, pin_loop(min(pin_steps, 10))
    for _ in range(repeats):
        start = time.perf_counter()
        pin_q = pin_loop(pin_steps)
        pin_best = min(pin_best, time.perf_counter() - start)
    pin_total = pin_best * steps / pin_steps
    ours_q = np.asarray(trial.q[1 : steps + 1])
    k = int(AGREE_S * CONTROL_RATE_HZ)
    return {
        "steps": steps,
        "exorehab_ms": best * 1e3,
        "mujoco_rollout_ms": mj_best * 1e3,
        "pinocchio_python_ms": pin_total * 1e3,
        "pinocchio_steps_timed": pin_steps,
        # The three integrate one model from one state under one torque sequence: how far apart they end.
        "mujoco_max_dq": float(np.abs(mj_q[:k] - ours_q[:k]).max()),
        "pinocchio_max_dq": float(np.abs(pin_q[:k] - ours_q[:k]).max()),
        "machine": calls.machine(),
    }
