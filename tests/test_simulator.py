"""The stepped simulation (``ex.Simulator``) and the Gymnasium environments on
it: the same loop as the batch trial (a built-in law stepped by hand gives the
batch trial bit for bit), seeded episodes, Gymnasium's own checker, errors."""

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import exorehab as ex
import exorehab.gym  # noqa: F401  (registers the environments)

ETS = ex.robots.ets_marse()


@pytest.mark.parametrize("name", ["BITDE_R", "CTC", "NABSMC"])
def test_a_built_in_law_stepped_by_hand_is_the_batch_trial_bit_for_bit(name):
    robot = ex.robots.nuaa7() if name == "NABSMC" else ETS
    subject = ex.subjects.wu2019("S1") if name == "NABSMC" else ex.subjects.brahmi2019(5, 1)
    j = robot.joint_names[3]
    task = ex.tasks.Sinusoid(robot, amplitude_rad={j: 0.3}, frequency_hz=0.5, duration_s=0.5)
    ctl = getattr(ex.controllers, name)()
    scenario = {"perturbation": 0.05, "calibration": "calibrated"}
    trial = ex.simulate(robot, ctl, task, subject=subject, scenario=scenario, seed=4)
    sim = ex.Simulator(robot, subject=subject, scenario=scenario, seed=4)
    obs = sim.reset(task=task)
    law = sim.controller(ctl)
    seen, q, tau = [obs["q"]], [], []
    for _ in range(len(trial.t) - 1):
        obs = sim.step(law.step(obs))
        seen.append(obs["q"])
        q.append(obs["q_true"])
        tau.append(obs["tau"])
    assert np.array_equal(np.array(seen), trial.q_meas)  # what the law saw, every sample
    # The arm and the torque from the first period on (the trial's row 0 is the arm after the
    # compliant drives settled on the first command, which the first observation precedes).
    assert np.array_equal(np.array(q), trial.q[1:]) and np.array_equal(np.array(tau), trial.tau[:-1])
    if name == "NABSMC":
        assert obs["cuff"] is not None and obs["wrench"] is not None  # the sensors the law reads


def test_the_simulator_holds_a_posture_clamps_commands_and_refuses_bad_input():
    sim = ex.Simulator(ETS, seed=1)
    with pytest.raises(ValueError, match="reset"):
        sim.step(np.zeros(7))
    obs = sim.reset()
    assert np.allclose(obs["q_des"], ex.robots.home(ETS)) and obs["t"] == 0.0
    obs = sim.step(np.full(7, 1e6))  # far past the limits: the loop clamps as it does a law's command
    assert np.all(np.abs(obs["tau"]) <= np.asarray(ETS.effort_limit) + 1e-12)
    assert sim.t == pytest.approx(sim.dt)
    with pytest.raises(ValueError, match=r"command.*\(7,\)"):
        sim.step(np.zeros(3))
    with pytest.raises(ValueError, match="command.*finite"):
        sim.step(np.full(7, np.nan))
    with pytest.raises(ValueError, match="q0.*or task"):
        sim.reset(q0=np.zeros(7), task=ex.tasks.Sinusoid(ETS, 0.0, 0.0))
    with pytest.raises(ValueError, match="built-in controller"):
        sim.controller(object())
    with pytest.raises(ValueError, match="reference: unknown"):
        sim.controller(ex.controllers.CTC()).step(obs, {"q_ref": obs["q"]})


def test_the_same_seed_gives_the_same_steps_and_another_seed_other_noise():
    def run(seed):
        scenario = {"perturbation": 0.05, "calibration": "calibrated"}  # seeded inertias and angle noise
        sim = ex.Simulator(ETS, subject=ex.subjects.brahmi2019(5, 1), scenario=scenario, seed=seed)
        obs = sim.reset()
        out = [obs["q"]]
        for k in range(50):
            out.append(sim.step(np.sin(0.1 * k) * np.ones(7))["q"])
        return np.array(out)

    assert np.array_equal(run(2), run(2)) and not np.array_equal(run(2), run(3))


ENVS = ["exorehab/JointTracking-v0", "exorehab/Reach-v0"]


@pytest.mark.parametrize("env_id", ENVS)
@pytest.mark.parametrize("robot", ["ets_marse", "nuaa7", "pam4"])
def test_the_environments_pass_gymnasiums_checker(env_id, robot):
    env = gymnasium.make(env_id, robot=robot, subject="population", episode_s=0.2)
    with warnings.catch_warnings():
        # Physical units on purpose (N·m within the drives' limits), not the normalised box it recommends.
        warnings.filterwarnings("ignore", message=".*symmetric and normalized space")
        check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs) and info["subject"] == "P000"
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs) and np.isfinite(reward)


@pytest.mark.parametrize("env_id", ENVS)
def test_an_episode_is_seeded_and_a_holding_policy_beats_doing_nothing(env_id):
    def episode(seed, policy):
        env = gymnasium.make(env_id, robot="nuaa7", subject="population", episode_s=2.0)
        obs, info = env.reset(seed=seed)
        total, observations, done = 0.0, [obs], False
        robot = env.unwrapped.robot
        while not done:
            sim_obs = env.unwrapped._obs
            action = policy(robot, sim_obs)
            obs, r, terminated, truncated, info = env.step(action)
            total += r
            observations.append(obs)
            done = terminated or truncated
        return total, np.array(observations), info

    def nothing(robot, o):
        return np.zeros(robot.dof)

    def pd_gravity(robot, o):  # hold the reference (tracking) or the start posture (reaching)
        return 60.0 * (o["q_des"] - o["q"]) - 6.0 * o["qd"] + robot.gravity(o["q"])

    a, obs_a, _ = episode(5, pd_gravity)
    b, obs_b, _ = episode(5, pd_gravity)
    assert a == b and np.array_equal(obs_a, obs_b)
    assert not np.array_equal(obs_a[0], episode(6, pd_gravity)[1][0]) or env_id.endswith("Reach-v0")
    assert a > episode(5, nothing)[0]


def test_bad_environment_arguments_are_refused_naming_them():
    with pytest.raises(ValueError, match="episode_s"):
        gymnasium.make("exorehab/Reach-v0", episode_s=0)
    with pytest.raises(ValueError, match="subject"):
        gymnasium.make("exorehab/Reach-v0", subject="nobody")
    with pytest.raises(ValueError, match="frame_skip"):
        gymnasium.make("exorehab/Reach-v0", frame_skip=0)
    env = gymnasium.make("exorehab/Reach-v0", episode_s=0.1)
    with pytest.raises(ValueError, match="unknown options"):
        env.reset(seed=0, options={"colour": "red"})
