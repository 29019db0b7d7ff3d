"""Speed of what users call from their own tools: the stepped simulation and
the Gymnasium environments (steps per second), and a long trial's data out
(DataFrame, Parquet save and load). Printed by ``exorehab perf gym`` and
``exorehab perf data``; never asserted."""

from __future__ import annotations

import pathlib
import tempfile
import time

import numpy as np

import exorehab as ex


def simulator_steps(robot_name: str, seconds: float) -> dict:
    """Raw ``Simulator.step`` (the command a NumPy policy computes: the nominal
    gravity at the measured posture) and ``Simulator.controller`` steps per
    second, over ``seconds`` of wall time each."""
    robot = ex.robots.by_name(robot_name)
    out: dict[str, float | str] = {"robot": robot_name}
    sim = ex.Simulator(robot, subject=None, scenario={"calibration": "calibrated"}, seed=0)
    obs = sim.reset()
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        obs = sim.step(robot.gravity(obs["q"]))
        steps += 1
    out["python_policy_steps_s"] = steps / (time.perf_counter() - start)
    obs = sim.reset()
    law = sim.controller(ex.controllers.CTC())
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        obs = sim.step(law.step(obs))
        steps += 1
    out["builtin_law_steps_s"] = steps / (time.perf_counter() - start)
    out["control_rate_hz"] = 1.0 / sim.dt
    return out


def env_steps(env_id: str, robot_name: str, seconds: float) -> dict:
    """Gymnasium ``env.step`` per second with random actions (resets included)."""
    import gymnasium

    import exorehab.gym  # noqa: F401

    env = gymnasium.make(env_id, robot=robot_name, subject="population", episode_s=5.0)
    env.reset(seed=0)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        steps += 1
        if terminated or truncated:
            env.reset()
    wall = time.perf_counter() - start
    frame_skip = getattr(env.unwrapped, "frame_skip", 1)
    return {"env": env_id, "robot": robot_name, "env_steps_s": steps / wall, "frame_skip": frame_skip}


def data_out(duration_s: float = 60.0) -> dict:
    """A ``duration_s`` ETS-MARSE trial at 2 kHz: to_dataframe (wide, long), save, load."""
    robot = ex.robots.ets_marse()
    task = ex.tasks.Sinusoid(robot, amplitude_rad={"elbow_fe": 0.3}, frequency_hz=0.5, duration_s=duration_s)
    trial = ex.simulate(robot, ex.controllers.CTC(), task, seed=0)
    out: dict[str, float] = {"samples": float(len(trial.t))}

    def timed(name, f):
        start = time.perf_counter()
        value = f()
        out[name] = time.perf_counter() - start
        return value

    timed("to_dataframe_s", trial.to_dataframe)
    timed("to_dataframe_long_s", lambda: trial.to_dataframe("long"))
    with tempfile.TemporaryDirectory() as tmp:
        path = pathlib.Path(tmp) / "trial.parquet"
        timed("save_s", lambda: trial.save(path))
        out["file_mb"] = path.stat().st_size / 1e6
        back = timed("load_s", lambda: ex.load_trial(path))
        assert np.array_equal(back.q, trial.q)
    return out
