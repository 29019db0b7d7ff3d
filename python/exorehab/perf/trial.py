"""Whole-trial benchmark: one compiled exorehab trial against the same trial
written as a plain Python + Pinocchio loop.

The trial: ETS-MARSE worn by subject 1 of document 002 ch. 5, computed-torque
control at 2 kHz tracking a 0.5 Hz sinusoid on shoulder_ie, elbow_fe and
forearm_ps, realistic sensors, plant integrated by one RK4 step per control
period (``plant_rate_hz`` = control rate, ``plant_integrator = "rk4"``). The reference loop reproduces it
with numpy and Pinocchio only: Hall-sensor quantisation, differentiated and
low-passed velocity, CTC on the nominal model (CRBA + nonlinear effects),
torque saturation, first-order torque lag, joint friction, RK4 with ABA on
the truth model (robot + subject inertias taken from ``exorehab.plant_model``).

It leaves out what the compiled trial also does every step and the reference
does not: the subject's passive joint stiffness and damping, the end stops
(inactive inside the joint range), the F/T sensor and end-effector logging.
Its Coulomb smoothing is tanh(q̇/1e-3) on every joint, where the compiled
plant's is ε = max(F_c·τ_f/M_ii, 1e-3) per joint (τ_f = 1 ms on
ETS-MARSE, docs/simulation.md). With friction off and a subject without passive
torques the two trials agree to rounding over 0.2 s (asserted in
tests/test_perf_trial.py). In the full trial the two differ by the
subject's passive stiffness and damping, which the loop leaves out, and by
the friction smoothing; ``exorehab perf trial`` prints both error norms (its
figures, with the date and machine, are in docs/performance.md, which quotes
the command's output rather than this docstring).

The *floor* is the dynamics calls one control step must make
(:data:`FLOOR_CALLS`), compiled and timed in the same run on the trial's own
states: the trial does them and more, so exorehab / floor ≥ 1.

Run: ``exorehab perf trial`` or ``python -m exorehab.perf.trial``.
Printed numbers only; nothing here is asserted on timing.
"""

from __future__ import annotations

import math
import time

import numpy as np

import exorehab as ex
from exorehab import _core
from exorehab.perf import calls as benchmarks

ROBOT = "ets_marse"
AMPLITUDE = {"shoulder_ie": 0.3, "elbow_fe": 0.4, "forearm_ps": 0.3}
FREQUENCY_HZ = 0.5
CONTROL_RATE_HZ = 2000.0
# Control 2 kHz (robot default), realistic sensors (default); RK4 at the control rate, which the
# reference loop reproduces (not the robot's default plant: docs/performance.md "Plant rate").
SCENARIO = {"plant_rate_hz": CONTROL_RATE_HZ, "plant_integrator": "rk4"}
OMEGA = 2.0 * math.pi * 8.0  # CTC bandwidth (rad/s), exorehab's default at 2 kHz
VELOCITY_CUTOFF_HZ = 20.0  # ETS-MARSE velocity low-pass (the core default, crates/core/src/world/scenario.rs)
TORQUE_LAG_S = 0.5e-3  # ETS-MARSE current-loop lag
FRICTION_EPS = 1e-3  # rad/s, tanh smoothing of Coulomb friction

KEYS = (
    "steps",
    "exorehab_ms",
    "exorehab_us_per_step",
    "reference_ms",
    "reference_us_per_step",
    "speedup",
    "floor_us_per_step",
    "floor_ratio",
    "exorehab_rms_error",
    "reference_rms_error",
    "machine",
)


def _setup(duration: float):
    robot = ex.robots.ets_marse()
    subject = ex.subjects.brahmi2019(5, 1)
    task = ex.tasks.Sinusoid(robot, amplitude_rad=AMPLITUDE, frequency_hz=FREQUENCY_HZ, duration_s=duration)
    return robot, subject, task


def exorehab_trial(robot, subject, task, seed: int = 0) -> ex.Trial:
    """The compiled trial (our side)."""
    return ex.simulate(robot, ex.controllers.CTC(), task, subject=subject, scenario=SCENARIO, seed=seed)


def pinocchio_models(truth):
    """Pinocchio models of the nominal URDF and of the truth plant (inertias and armature from ``truth``)."""
    import pinocchio as pin

    urdf = _core.builtin_urdf(ROBOT)
    nominal = pin.buildModelFromXML(urdf)
    plant = pin.buildModelFromXML(urdf)
    # Pinocchio does not read the URDF's <exorehab> drive extension: the
    # nominal rotor inertia (armature) is set from exorehab's model.
    nominal.armature = np.asarray(ex.robots.by_name(ROBOT).armature, dtype=float)
    params = np.asarray(truth.inertial_parameters).reshape(-1, 10)
    if len(params) != plant.njoints - 1:
        raise ValueError(f"{len(params)} bodies in the truth model, {plant.njoints - 1} joints in Pinocchio's")
    for i, p in enumerate(params):
        # Same order as Pinocchio's toDynamicParameters: m, m·c, Ixx, Ixy, Iyy, Ixz, Iyz, Izz.
        plant.inertias[i + 1] = pin.Inertia.FromDynamicParameters(p)
    # Rotor + unmodelled drive inertia (crates/core/src/world/scenario.rs): the plant's armature.
    plant.armature = np.asarray(truth.armature, dtype=float)
    return nominal, plant


def model_mismatch(plant, truth, states: int = 20, seed: int = 0) -> float:
    """Largest |Pinocchio − exorehab| of M(q) and RNEA over random states, relative to max(1, scale)."""
    import pinocchio as pin

    data = plant.createData()
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(states):
        q, v, a = rng.uniform(-1.0, 1.0, (3, plant.nv))
        m = pin.crba(plant, data, q)
        m = np.triu(m) + np.triu(m, 1).T
        for ours, theirs in (
            (truth.mass_matrix(q), m),
            (truth.inverse_dynamics(q, v, a), pin.rnea(plant, data, q, v, a)),
        ):
            scale = max(1.0, float(np.max(np.abs(ours))))
            worst = max(worst, float(np.max(np.abs(ours - theirs))) / scale)
    return worst


def reference_trial(robot, nominal, plant, duration: float, friction: bool = True) -> dict:
    """The same trial as a plain Python loop over Pinocchio calls.

    ``robot`` gives the reference offset, gear ratios, effort limits and
    friction; ``nominal`` is the controller's Pinocchio model and ``plant``
    the truth one; ``friction=False`` drops the joint friction (to compare
    with an exorehab trial under ``friction = false``). Returns t, q, q_des,
    q_meas, tau ((N, n) arrays, sampled at the control rate as in
    ``exorehab.Trial``).
    """
    import pinocchio as pin

    n = robot.dof
    dt = 1.0 / CONTROL_RATE_HZ
    steps = int(duration * CONTROL_RATE_HZ + 1e-9) + 1
    dn, dp = nominal.createData(), plant.createData()

    offset = np.asarray(ex.robots.home(robot), dtype=float)
    amp = np.array(ex.tasks.per_joint(robot, AMPLITUDE, "amplitude"))
    w = 2.0 * math.pi * FREQUENCY_HZ
    step = 2.0 * math.pi / (72.0 * np.asarray(robot.gear_ratio))
    alpha = 1.0 - math.exp(-2.0 * math.pi * VELOCITY_CUTOFF_HZ * dt)
    kp, kd = OMEGA**2, 2.0 * OMEGA
    limit = np.asarray(robot.effort_limit)
    fc, fv = np.asarray(robot.coulomb), np.asarray(robot.viscous)
    if not friction:
        fc, fv = np.zeros(n), np.zeros(n)
    decay_half, decay_full = math.exp(-0.5 * dt / TORQUE_LAG_S), math.exp(-dt / TORQUE_LAG_S)
    h = 0.5 * dt

    def accel(q, v, tau):
        return pin.aba(plant, dp, q, v, tau - (fc * np.tanh(v / FRICTION_EPS) + fv * v))

    t_log = np.arange(steps) * dt
    q_log, q_des_log, q_meas_log, tau_log = (np.empty((steps, n)) for _ in range(4))

    q = offset.copy()  # q_d(0) with phase 0
    v = amp * w  # q̇_d(0)
    qm_last = np.zeros(n)
    qdm = np.zeros(n)
    act = np.zeros(n)
    for k in range(steps):
        t = k * dt
        s, c = np.sin(w * t), np.cos(w * t)
        q_d = offset + amp * s
        qd_d = amp * w * c
        qdd_d = -amp * w * w * s

        # Sensors: Hall-state quantisation, backward difference + first-order low-pass
        # (the drive has been running: the filter starts at the true velocity).
        qm = np.round(q / step) * step
        qdm = v.copy() if k == 0 else qdm + alpha * ((qm - qm_last) / dt - qdm)
        qm_last = qm

        # Computed torque on the nominal model.
        acc = qdd_d + kd * (qd_d - qdm) + kp * (q_d - qm)
        m = pin.crba(nominal, dn, qm)
        m = np.triu(m) + np.triu(m, 1).T
        cmd = np.clip(m @ acc + pin.nonLinearEffects(nominal, dn, qm, qdm), -limit, limit)
        if k == 0:
            act = cmd.copy()  # the actuators start at the first command

        q_log[k], q_des_log[k], q_meas_log[k], tau_log[k] = q, q_d, qm, act
        if k + 1 == steps:
            break

        # Plant: one RK4 step, command held, lag integrated exactly at the stage times.
        tau_half = cmd + (act - cmd) * decay_half
        tau_full = cmd + (act - cmd) * decay_full
        a1 = accel(q, v, act)
        v2 = v + h * a1
        a2 = accel(q + h * v, v2, tau_half)
        v3 = v + h * a2
        a3 = accel(q + h * v2, v3, tau_half)
        v4 = v + dt * a3
        a4 = accel(q + dt * v3, v4, tau_full)
        q = q + dt / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4)
        v = v + dt / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        act = tau_full
    return {"t": t_log, "q": q_log, "q_des": q_des_log, "q_meas": q_meas_log, "tau": tau_log}


#: The dynamics calls one control step of this trial must make: RK4's four
#: forward dynamics of the truth model (plant rate = control rate), CTC's
#: inverse dynamics of the nominal model, and two forward kinematics (the
#: F/T sensor's frame and the logged end effector).
FLOOR_CALLS = {"aba": 4, "rnea": 1, "fk": 2}


def floor_us_per_step(robot, truth, trial, repeats: int = 3) -> float:
    """The floor (µs per control step): :data:`FLOOR_CALLS`, compiled, on the
    trial's own states (q, q̇, τ of every step), timed in the same run. The
    trial makes these calls and everything else too, so the trial's time per
    step divided by this is ≥ 1 by construction (up to timer noise)."""
    ns = _core.floor_timing(
        truth,
        robot,
        np.ascontiguousarray(trial.q).ravel().tolist(),
        np.ascontiguousarray(trial.qd).ravel().tolist(),
        np.ascontiguousarray(trial.tau).ravel().tolist(),
        FLOOR_CALLS["aba"],
        FLOOR_CALLS["fk"],
        repeats,
    )
    return ns / 1000.0


def rms_error_norm(q_des, q) -> float:
    """‖e‖_RMS = sqrt(mean over samples of ‖q_d − q‖²)."""
    e = np.asarray(q_des) - np.asarray(q)
    return float(np.sqrt(np.mean(np.sum(e * e, axis=1))))


def _best(fn, repeats: int):
    best, out = math.inf, None
    for _ in range(max(1, int(repeats))):
        start = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - start)
    return best, out


def run(duration: float = 10.0, seed: int = 0, repeats: int = 3) -> dict:
    """Time both trials (best of ``repeats``) and compare them with the compiled floor."""
    robot, subject, task = _setup(duration)
    truth = ex.plant_model(robot, subject, SCENARIO, seed)
    nominal, plant = pinocchio_models(truth)
    mismatch = model_mismatch(plant, truth)
    if mismatch > 1e-9:
        raise RuntimeError(f"Pinocchio's truth model differs from exorehab's by {mismatch:.3e}")

    ours_s, trial = _best(lambda: exorehab_trial(robot, subject, task, seed), repeats)
    ref_s, ref = _best(lambda: reference_trial(robot, nominal, plant, duration), repeats)
    steps = len(trial.t)
    if len(ref["t"]) != steps:
        raise RuntimeError(f"the reference ran {len(ref['t'])} steps, exorehab {steps}")
    floor = floor_us_per_step(robot, truth, trial, repeats)
    ours_us = ours_s / steps * 1e6
    return {
        "steps": steps,
        "exorehab_ms": ours_s * 1e3,
        "exorehab_us_per_step": ours_us,
        "reference_ms": ref_s * 1e3,
        "reference_us_per_step": ref_s / steps * 1e6,
        "speedup": ref_s / ours_s,
        "floor_us_per_step": floor,
        "floor_ratio": ours_us / floor,
        "exorehab_rms_error": float(trial.metrics()["rms_error"]),
        "reference_rms_error": rms_error_norm(ref["q_des"], ref["q"]),
        "machine": benchmarks.machine(),
    }


def format_rows(res: dict) -> list[tuple[str, str, str, str]]:
    """(trial, wall clock ms, µs per step, ‖e‖_RMS) rows of the table."""
    return [
        (
            "exorehab (compiled)",
            f"{res['exorehab_ms']:.1f}",
            f"{res['exorehab_us_per_step']:.2f}",
            f"{res['exorehab_rms_error']:.5f}",
        ),
        (
            "Python + Pinocchio",
            f"{res['reference_ms']:.1f}",
            f"{res['reference_us_per_step']:.2f}",
            f"{res['reference_rms_error']:.5f}",
        ),
        ("floor: 4 ABA + RNEA + 2 FK on its states", "", f"{res['floor_us_per_step']:.2f}", ""),
    ]


def main(duration: float = 10.0, seed: int = 0, repeats: int = 3) -> dict:
    res = run(duration=duration, seed=seed, repeats=repeats)
    print(f"ETS-MARSE CTC trial, {duration:g} s at 2 kHz ({res['steps']} control steps), best of {repeats}")
    header = ("trial", "wall clock (ms)", "µs / step", "‖e‖_RMS (rad)")
    rows = format_rows(res)
    widths = [max(len(r[i]) for r in (header, *rows)) for i in range(4)]
    line = "  ".join(f"{{:<{widths[0]}}}" if i == 0 else f"{{:>{widths[i]}}}" for i in range(4))
    print(line.format(*header))
    for row in rows:
        print(line.format(*row))
    print(f"speed-up (reference / exorehab): {res['speedup']:.1f}×")
    print(f"exorehab / floor: {res['floor_ratio']:.2f}")
    print(f"machine: {res['machine']}")
    return res


if __name__ == "__main__":
    main()
