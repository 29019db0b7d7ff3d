"""Step a simulation yourself: ``ex.Simulator``.

The batch trial (``ex.simulate``) runs a controller for a whole task in
compiled code. A ``Simulator`` runs the same trial one control sample at a
time with the command *you* give (a Python controller, a policy, a
Gymnasium environment, ``exorehab.gym``): the same compiled per-sample loop
(sense, reference; then your command through the loop's actuate and limit
stages, where a law's would go) against the same simulated robot — plant,
sensors, subject, virtual patient. Nothing is simulated twice::

    sim = ex.Simulator(robot, subject=ex.subjects.brahmi2019(5, 1), scenario={"perturbation": 0.05}, seed=0)
    obs = sim.reset()                       # or reset(q0=...), reset(task=...)
    ctl = sim.controller(ex.controllers.CTC())
    for _ in range(1000):
        obs = sim.step(ctl.step(obs))      # a built-in law, step by step
    obs["q"], obs["q_true"], obs["tau"]     # what the law saw, what the arm did, the torque applied

Observations are dicts of NumPy arrays: what a controller sees (``t``, ``q``
measured, ``qd`` estimated, ``wrench``, ``cuff``, ``camera`` where fitted),
the reference (``q_des``, ``qd_des``, ``qdd_des``, ``x_des`` on a Cartesian
task) and the truth (``q_true``, ``qd_true``, ``tau`` applied over the last
period, hand position ``x``, ``patient_force``). The same seed gives the
same steps bit for bit: a built-in controller stepped here commands exactly
what it commands in ``ex.simulate`` with the same arguments (tested).
"""

from __future__ import annotations

import numpy as np

from exorehab import _core, controllers, tasks
from exorehab.scenario import Scenario
from exorehab.schema import check_seed
from exorehab.simulation import check_scenario_for, check_trial_args

__all__ = ["Simulator", "ControllerStep"]

#: How long a reset without a task holds the start posture (s): the reference
#: of the stepped simulation; steps past it keep holding.
HOLD_S = 60.0


class ControllerStep:
    """A built-in controller built for one ``Simulator`` and stepped by hand
    (``Simulator.controller``): ``step(obs, reference=None)`` gives its joint
    torques (N·m) for an observation and advances its state one sample;
    ``reference`` (a dict with ``q_des``, ``qd_des``, ``qdd_des``) replaces the
    observation's."""

    def __init__(self, core):
        self._core = core

    @property
    def name(self) -> str:
        return self._core.name

    def step(self, obs: dict, reference: dict | None = None) -> np.ndarray:
        if reference is not None:
            unknown = set(reference) - {"q_des", "qd_des", "qdd_des", "x_des"}
            if unknown:
                raise ValueError(f"reference: unknown fields {sorted(unknown)} (q_des, qd_des, qdd_des, x_des)")
            obs = {**obs, **reference}
        return self._core.step(obs)


class Simulator:
    """A simulation stepped one control sample at a time (module docs).

    ``robot`` (the nominal model a controller gets), ``subject`` wearing it,
    ``scenario`` (as ``ex.simulate``'s), ``seed``, and optionally a virtual
    ``patient`` pushing the handle. ``reset`` starts it; ``step`` advances it.
    """

    def __init__(self, robot, subject=None, scenario=None, seed: int = 0, patient=None):
        check_trial_args(robot, None, subject, None, patient, need_task=False)
        self.robot = robot
        self.subject = subject
        self.scenario = Scenario.load(scenario)
        check_scenario_for(robot, self.scenario)
        self.seed = check_seed(seed)
        self.patient = patient
        self._core: _core.Simulator | None = None

    def reset(self, q0=None, task=None, seed: int | None = None) -> dict:
        """Start again: holding ``q0`` (default the robot's home posture) for
        a reference, or following ``task`` (an ``ex.tasks`` object; its start
        posture is the robot's), with a new ``seed`` if given. Returns the
        first observation."""
        if task is not None and q0 is not None:
            raise ValueError("reset: give q0 (a posture to hold) or task (a reference to follow), not both")
        if task is None:
            task = tasks.Sinusoid(self.robot, 0.0, 0.0, offset_rad=q0, duration_s=HOLD_S)
        check_trial_args(self.robot, task)
        if seed is not None:
            self.seed = check_seed(seed)
        self._core = core = _core.Simulator(
            self.robot,
            task.spec(self.robot),
            None if self.subject is None else self.subject.spec(),
            self.scenario.spec(self.robot.name),
            self.seed,
            None if self.patient is None else self.patient.spec(),
        )
        return core.observation()

    def _started(self) -> _core.Simulator:
        if self._core is None:
            raise ValueError("Simulator: call reset() first")
        return self._core

    def step(self, command) -> dict:
        """Apply ``command`` (joint torques, N·m, (n,)) over one control period
        — converted for the actuators and clamped to their limits as a law's
        command is — and return the next observation."""
        core = self._started()
        core.step(command)
        return core.observation()

    def observation(self) -> dict:
        """The current observation (the one ``step`` last returned)."""
        return self._started().observation()

    @property
    def dt(self) -> float:
        """The control period, s."""
        return self._started().dt

    @property
    def t(self) -> float:
        """Simulated time, s."""
        core = self._started()
        return core.samples * core.dt

    def controller(self, controller) -> ControllerStep:
        """A built-in controller (``ex.controllers.X(...)``) built for this
        simulation as a trial builds it, to be stepped by hand."""
        if not isinstance(controller, controllers.Controller):
            raise ValueError(
                f"controller: expected a built-in controller (ex.controllers.…), got {type(controller).__name__}; "
                "a Python controller is called directly"
            )
        return ControllerStep(self._started().controller(controller.spec(self.robot)))
