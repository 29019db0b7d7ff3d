"""Gymnasium environments on the stepped simulation (``ex.Simulator``), for
assist-as-needed and reinforcement-learning research::

    import gymnasium
    import exorehab.gym  # registers the environments

    env = gymnasium.make("exorehab/JointTracking-v0", robot="ets_marse", subject="population")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

Both environments act on the robot's joints with torques in N·m (the
action space is the drives' effort limits; the loop clamps to them as it
does a law's command) and hold each action for ``frame_skip`` control
samples (default: the robot's control rate down to about 100 Hz). The
simulation under them is the benchmark's: the robot's calibrated plant by
default (``scenario``), a subject wearing it — the document's default
subject, a named one (``ex.Subject``), or ``"population"``: a new patient
per episode drawn from ``bench.Population`` (statures, masses, Ashworth
grades, tremor) by the reset's seed — and realistic sensors.

- ``exorehab/JointTracking-v0``: follow a sinusoid on the robot's exercise
  joints whose amplitude (0.1–0.4 rad) and frequency (0.2–0.6 Hz) are drawn
  at each reset. Observation (float32): measured q (rad), estimated q̇
  (rad/s), q_d (rad), q̇_d (rad/s). Reward per step: −(‖q_d − q‖² / (0.1 rad)²
  + 0.01·‖τ/τ_max‖²)·frame_skip·dt, on the arm's true angle.
- ``exorehab/Reach-v0``: bring the hand to a target drawn at each reset
  within 10 cm of the start. Observation (float32): measured q, estimated
  q̇, the hand position by forward kinematics of the measured q (m, base
  frame), the target (m). Reward per step: −(‖x − x*‖ / 0.05 m)² ·
  frame_skip·dt − 0.01·‖τ/τ_max‖²·frame_skip·dt on the true hand; ``info["success"]``
  when within 1 cm.

An episode is truncated at ``episode_s`` (10 s) and terminated when the
plant leaves the joint ranges by more than 0.2 rad (``info["reason"]``).
Observations are clipped into their spaces (finite physical bounds). The
same seed gives the same episode, bit for bit.
"""

from __future__ import annotations

import numpy as np

try:
    import gymnasium
    from gymnasium import spaces
except ImportError as e:  # an optional dependency: the gym extra
    raise ImportError("exorehab.gym needs gymnasium: pip install 'exorehab[gym]'") from e

import exorehab as ex
from exorehab import robots as R

__all__ = ["JointTrackingEnv", "ReachEnv", "EXERCISE_JOINTS"]

#: The joints the tracking environment exercises, per robot (the documents' tasks').
EXERCISE_JOINTS = {
    "ets_marse": ("shoulder_ie", "elbow_fe"),
    "nuaa7": ("shoulder_ie", "shoulder_fe"),
    "pam4": ("shoulder_aa", "elbow_fe"),
}
#: How far past a joint's range the plant may go before the episode ends (rad).
BEYOND_RANGE_RAD = 0.2
#: Velocity bound of the observation spaces (rad/s): far above any drive's limit.
MAX_SPEED = 50.0
TRACK_SCALE_RAD = 0.1
REACH_SCALE_M = 0.05
REACH_RADIUS_M = 0.10
SUCCESS_M = 0.01
EFFORT_WEIGHT = 0.01


def _default_subject(robot_name: str):
    return {"ets_marse": ex.subjects.brahmi2019(5, 1), "nuaa7": ex.subjects.wu2019("S1")}.get(
        robot_name, ex.subjects.chen2020()
    )


class _ExoEnv(gymnasium.Env):
    metadata = {"render_modes": []}

    def __init__(
        self,
        robot: str = "ets_marse",
        subject="default",
        scenario=None,
        population=None,
        episode_s: float = 10.0,
        frame_skip: int | None = None,
    ):
        self.robot = R.by_name(robot) if isinstance(robot, str) else robot
        if not (isinstance(episode_s, int | float) and 0 < episode_s <= 3600):
            raise ValueError(f"episode_s: {episode_s!r} must be a duration in (0, 3600] s")
        self.episode_s = float(episode_s)
        if subject == "default":
            subject = _default_subject(self.robot.name)
        if subject != "population" and subject is not None and not isinstance(subject, ex.Subject):
            raise ValueError(f"subject: expected 'default', 'population', an ex.Subject or None, got {subject!r}")
        self.subject = subject
        from exorehab.bench.spec import Population

        self.population = Population.model_validate(population or {})
        self.scenario = ex.Scenario.load({"calibration": "calibrated"} if scenario is None else scenario)
        rate = self.scenario.control_rate_hz or ex._core.robot_defaults(self.robot)["control_rate_hz"]
        if frame_skip is None:
            frame_skip = max(1, round(rate / 100.0))
        if not (isinstance(frame_skip, int) and frame_skip >= 1):
            raise ValueError(f"frame_skip: {frame_skip!r} must be an integer ≥ 1")
        self.frame_skip = frame_skip
        self.dt = 1.0 / rate
        self.steps = max(1, int(round(self.episode_s / (self.dt * frame_skip))))
        self.effort = np.asarray(self.robot.effort_limit, dtype=np.float64)
        self.action_space = spaces.Box(-self.effort.astype(np.float32), self.effort.astype(np.float32))
        self._sim = None
        self._obs = None
        self._k = 0

    # Subclasses: _low_high(), _task(rng) -> task or None, _observe(obs) -> array, _reward(obs, tau) -> float.

    def _subject_for(self, seed):
        if self.subject != "population":
            return self.subject
        from exorehab.bench.spec import population

        return population(self.population.model_copy(update={"size": 1}), seed)[0]

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        episode_seed = int(self.np_random.integers(0, 2**31 - 1))
        options = dict(options or {})
        subject = options.pop("subject", None) or self._subject_for(episode_seed)
        if options:
            raise ValueError(f"reset: unknown options {sorted(options)} (subject)")
        self._sim = ex.Simulator(self.robot, subject=subject, scenario=self.scenario, seed=episode_seed)
        self._begin(self.np_random)
        self._obs = self._sim.reset(task=self._task(self.robot))
        self._k = 0
        return self._observe(self._obs), {"subject": getattr(subject, "name", None), "seed": episode_seed}

    def step(self, action):
        if self._sim is None:
            raise ValueError("step before reset")
        tau = np.clip(np.asarray(action, dtype=np.float64), -self.effort, self.effort)
        reward = 0.0
        for _ in range(self.frame_skip):
            self._obs = self._sim.step(tau)
            reward += self._reward(self._obs, tau) * self.dt
        self._k += 1
        q = self._obs["q_true"]
        beyond = float(np.max(np.maximum(np.asarray(self.robot.lower) - q, q - np.asarray(self.robot.upper))))
        terminated = bool(beyond > BEYOND_RANGE_RAD or not np.all(np.isfinite(q)))
        info = self._info(self._obs)
        if terminated:
            info["reason"] = f"a joint {beyond:.3g} rad outside its range"
        truncated = self._k >= self.steps
        return self._observe(self._obs), float(reward), terminated, truncated, info

    def _effort(self, tau) -> float:
        return EFFORT_WEIGHT * float(np.sum((tau / self.effort) ** 2))

    def _info(self, obs) -> dict:
        return {"t": float(obs["t"])}

    def _box(self, low, high) -> spaces.Box:
        return spaces.Box(np.asarray(low, np.float32), np.asarray(high, np.float32))

    def _clip(self, x) -> np.ndarray:
        box = self.observation_space
        assert isinstance(box, spaces.Box)
        return np.clip(np.asarray(x, np.float32), box.low, box.high)


class JointTrackingEnv(_ExoEnv):
    """Follow a sinusoid drawn per episode on the robot's exercise joints (module docs)."""

    def __init__(self, robot: str = "ets_marse", **kw):
        super().__init__(robot, **kw)
        lo, hi = np.asarray(self.robot.lower), np.asarray(self.robot.upper)
        wide_lo, wide_hi = lo - 2 * BEYOND_RANGE_RAD, hi + 2 * BEYOND_RANGE_RAD
        v = np.full(self.robot.dof, MAX_SPEED)
        self.observation_space = self._box(
            np.concatenate([wide_lo, -v, wide_lo, -v]), np.concatenate([wide_hi, v, wide_hi, v])
        )
        names = EXERCISE_JOINTS.get(self.robot.name, tuple(self.robot.joint_names[:2]))
        self.joints = [j for j in names if j in self.robot.joint_names]

    def _begin(self, rng):
        self.amplitude = {j: float(rng.uniform(0.1, 0.4)) for j in self.joints}
        self.frequency = float(rng.uniform(0.2, 0.6))

    def _task(self, robot):
        # Centred where the whole swing fits the joint's range (PAM-4's hanging arm starts at a range end).
        home = R.home(robot)
        offset, amp = home.copy(), {}
        for j, a in self.amplitude.items():
            i = robot.joint_names.index(j)
            amp[j] = min(a, 0.45 * (robot.upper[i] - robot.lower[i]))
            offset[i] = float(np.clip(home[i], robot.lower[i] + amp[j], robot.upper[i] - amp[j]))
        return ex.tasks.Sinusoid(robot, amp, self.frequency, offset_rad=offset, duration_s=self.episode_s + 1.0)

    def _observe(self, obs):
        return self._clip(np.concatenate([obs["q"], obs["qd"], obs["q_des"], obs["qd_des"]]))

    def _reward(self, obs, tau):
        e = obs["q_des"] - obs["q_true"]
        return -(float(e @ e) / TRACK_SCALE_RAD**2 + self._effort(tau))

    def _info(self, obs):
        e = obs["q_des"] - obs["q_true"]
        return {"t": float(obs["t"]), "error_rad": float(np.sqrt(e @ e))}


class ReachEnv(_ExoEnv):
    """Bring the hand to a target drawn per episode within 10 cm of the start (module docs)."""

    def __init__(self, robot: str = "ets_marse", **kw):
        super().__init__(robot, **kw)
        lo, hi = np.asarray(self.robot.lower), np.asarray(self.robot.upper)
        v = np.full(self.robot.dof, MAX_SPEED)
        reach = 2.0  # m: every robot's workspace lies within 2 m of its base
        xyz = np.full(3, reach)
        self.observation_space = self._box(
            np.concatenate([lo - 2 * BEYOND_RANGE_RAD, -v, -xyz, -xyz]),
            np.concatenate([hi + 2 * BEYOND_RANGE_RAD, v, xyz, xyz]),
        )

    def _begin(self, rng):
        d = rng.normal(size=3)
        self.offset = d / np.linalg.norm(d) * REACH_RADIUS_M * float(rng.uniform(0.3, 1.0)) ** (1 / 3)

    def _task(self, robot):
        home = R.home(robot)
        self.target = robot.fk(home)[:3, 3] + self.offset
        return ex.tasks.Sinusoid(robot, 0.0, 0.0, offset_rad=home, duration_s=self.episode_s + 1.0)

    def _hand(self, q):
        return self.robot.fk(np.clip(q, self.robot.lower, self.robot.upper))[:3, 3]

    def _observe(self, obs):
        return self._clip(np.concatenate([obs["q"], obs["qd"], self._hand(obs["q"]), self.target]))

    def _reward(self, obs, tau):
        d = obs["x"] - self.target
        return -(float(d @ d) / REACH_SCALE_M**2 + self._effort(tau))

    def _info(self, obs):
        dist = float(np.linalg.norm(obs["x"] - self.target))
        return {"t": float(obs["t"]), "distance_m": dist, "success": dist < SUCCESS_M}


for _name, _cls in (("JointTracking-v0", JointTrackingEnv), ("Reach-v0", ReachEnv)):
    if f"exorehab/{_name}" not in gymnasium.envs.registry:
        gymnasium.register(f"exorehab/{_name}", entry_point=f"{__name__}:{_cls.__name__}")
