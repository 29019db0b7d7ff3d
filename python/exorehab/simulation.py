"""``exorehab.simulate``: one trial, run entirely in compiled code (unless
the controller is a Python object)."""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from exorehab import _core, controllers, metrics
from exorehab.scenario import Scenario
from exorehab.schema import check_seed
from exorehab.subjects import Subject

__all__ = ["Trial", "simulate", "plant_model"]


@dataclass(repr=False)
class Trial:
    """The record of one trial, sampled at the control rate (every
    ``record_every``-th control sample when ``simulate`` was asked to decimate).

    ``q``, ``qd``: true plant state; ``q_meas``, ``qd_meas``: what the
    controller saw; ``q_des``…: the reference; ``tau``: the joint torque the
    actuators actually applied (after saturation and lag); ``command``: the
    controller's raw output; ``x``: true end-effector position; ``wrench``:
    F/T reading (sensor axes); ``cuff``: the upper-arm cuff's F/T reading
    (N, 6, its sensor axes) on a robot with one (NUAA-7), else None; ``x_des``: Cartesian reference [x, ẋ, ẍ] (N, 9)
    of a Cartesian task, else None; ``camera``: the camera's end-effector
    position (N, 3) when one is fitted, else None; ``patient_force``,
    ``intended``: a virtual patient's force at the handle (N, base axes) and
    the path it intends, (N, 3) each, else None; ``log``: the controller's
    internal signals by name.
    """

    robot: str
    joint_names: list[str]
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_meas: np.ndarray
    qd_meas: np.ndarray
    q_des: np.ndarray
    qd_des: np.ndarray
    qdd_des: np.ndarray
    tau: np.ndarray
    command: np.ndarray
    x: np.ndarray
    wrench: np.ndarray
    control_rate_hz: float
    plant_rate_hz: float
    x_des: np.ndarray | None = None
    camera: np.ndarray | None = None
    cuff: np.ndarray | None = None
    patient_force: np.ndarray | None = None
    intended: np.ndarray | None = None
    log: dict[str, np.ndarray] = field(default_factory=dict)
    record_every: int = 1
    #: Why the trial is unstable, "" if it is not: the benchmark's whole-trial
    #: rule (``metrics.instability``: non-finite values, peak error, a joint
    #: through its range, saturated while far off, lost or diverging at the end).
    instability: str = ""

    def to_dataframe(self, form: str = "wide"):
        """The trial as a pandas DataFrame, wide (a column per channel, indexed
        by t) or long (t, signal, channel, value, unit); see ``exorehab.trial_data``."""
        from exorehab import trial_data

        return trial_data.to_dataframe(self, form)  # type: ignore[arg-type]

    def save(self, path, robot=None):
        """Write the trial to ``.parquet`` (``ex.load_trial`` reads it back, bit for bit) or
        ``.mcap`` (a session recording's topics, for Foxglove and ``ex.log.read``)."""
        from exorehab import trial_data

        return trial_data.save(self, path, robot)

    def __repr__(self) -> str:
        n, dof = self.q.shape
        duration = float(self.t[-1] - self.t[0]) if n > 1 else 0.0
        rate = self.control_rate_hz / self.record_every
        extra = [k for k in ("cuff", "x_des", "camera", "patient_force") if getattr(self, k) is not None]
        state = f", unstable: {self.instability}" if self.instability else ""
        return (
            f"Trial(robot={self.robot!r}, {dof} joints, {n} samples over {duration:.3g} s at {rate:.0f} Hz, "
            f"rms error {metrics.rms_error_norm(self.q_des - self.q):.3g} rad"
            + (f", with {', '.join(extra)}" if extra else "")
            + f"{state})"
        )

    def _repr_html_(self) -> str:
        import html

        summary = self.metrics()
        rows = "".join(
            f"<tr><td>{html.escape(j)}</td><td>{mae:.3g}</td><td>{maxe:.3g}</td></tr>"
            for j, mae, maxe in zip(self.joint_names, summary["mae_deg"], summary["maxe_deg"], strict=True)
        )
        return (
            f"<p><b>{html.escape(repr(self))}</b></p>"
            "<table><tr><th>joint</th><th>MAE (°)</th><th>MAXE (°)</th></tr>" + rows + "</table>"
        )

    @property
    def unstable(self) -> bool:
        """Whether the trial went unstable (``instability`` says why)."""
        return bool(self.instability)

    @property
    def error(self) -> np.ndarray:
        """q_des − q (true), rad."""
        return self.q_des - self.q

    def metrics(self, measure: str = "true") -> dict:
        """Tracking metrics per joint (mae_deg, maxe_deg, prmse_pct, rmse) and
        norms over joints (rms_error, rms_torque), plus peak torque and chattering.

        ``measure`` says which angle the tracking error is taken on: "true"
        (the plant's, what the patient's arm did) or "sensor" (the measured
        angle, what the controller saw and what the documents, the experiment
        files and the leaderboard report). Torques are the applied ones."""
        if measure not in ("true", "sensor"):
            raise ValueError(f"measure: {measure!r} must be 'true' or 'sensor'")
        q = self.q if measure == "true" else self.q_meas
        return {**metrics.tracking_summary(self.q_des, q, self.tau, self.joint_names), "measure": measure}


def simulate(
    robot,
    controller,
    task,
    subject: Subject | None = None,
    scenario=None,
    seed: int = 0,
    mode=None,
    patient=None,
    record_every: int = 1,
) -> Trial:
    """Run ``controller`` on ``robot`` (the nominal model the controller gets)
    following ``task``, with ``subject`` wearing it, under ``scenario``.
    ``mode`` (``ex.active.Compliance`` / ``Intention``) makes the reference
    follow the force at the handle (the task then gives the start posture and
    the duration); ``patient`` (``ex.active.VirtualPatient``) pushes the handle.

    The same seed gives a bit-identical trial; noise, perturbations and the
    tremor phase all derive from it.

    ``record_every``: keep every k-th control sample in the record (the
    controller still runs at every step) — for long trials, whose full record
    would not fit: a log larger than 4 GiB is refused before it is allocated,
    with the smallest ``record_every`` that fits. Metrics are then computed on
    the kept samples (a chattering spectrum only up to their Nyquist rate).
    Ctrl-C stops a compiled trial within a few thousand steps.
    """
    if isinstance(record_every, bool) or not isinstance(record_every, (int, np.integer)) or record_every < 1:
        raise ValueError(f"record_every: {record_every!r} must be an integer ≥ 1")
    seed = check_seed(seed)
    check_trial_args(robot, task, subject, mode, patient)
    scen = Scenario.load(scenario)
    check_scenario_for(robot, scen)
    ctl = controller.spec(robot) if isinstance(controller, controllers.Controller) else controller
    out = _core.simulate(
        robot,
        ctl,
        task.spec(robot),
        None if subject is None else subject.spec(),
        scen.spec(robot.name),
        seed,
        None if mode is None else mode.spec(),
        None if patient is None else patient.spec(),
        int(record_every),
    )
    names = list(out.pop("log_names"))
    log_rows = out.pop("log")
    trial = Trial(
        robot=robot.name,
        joint_names=robot.joint_names,
        log={k: log_rows[:, i] for i, k in enumerate(names)},
        record_every=int(record_every),
        **out,
    )
    trial.instability = metrics.instability(SimpleNamespace(cartesian=trial.x_des is not None), trial, robot)
    return trial


def plant_model(robot, subject: Subject | None = None, scenario=None, seed: int = 0):
    """The truth model a trial would simulate (robot + subject + payloads, perturbed)."""
    seed = check_seed(seed)
    check_trial_args(robot, None, subject, need_task=False)
    scen = Scenario.load(scenario)
    check_scenario_for(robot, scen)
    return _core.truth_model(robot, None if subject is None else subject.spec(), scen.spec(robot.name), seed)


def check_scenario_for(robot, scen: Scenario) -> None:
    """The scenario's added masses hang on frames of ``robot`` (the core's error named the frame, not the field)."""
    for k, m in enumerate(scen.added_masses):
        if m.link not in robot.frame_names:
            raise ValueError(f"added_masses[{k}].link: {m.link!r} is not a frame of {robot.name}: {robot.frame_names}")


def check_trial_args(robot, task, subject=None, mode=None, patient=None, need_task: bool = True) -> None:
    """The objects of a trial are what they should be, each error naming the
    argument (issue 15, item 17: ``task=None`` failed as "'NoneType' object
    has no attribute 'spec'"). ``need_task=False``: no task to check."""
    from exorehab import active, tasks

    if not isinstance(robot, _core.Robot):
        raise ValueError(f"robot: expected an exorehab Robot (ex.robots.…), got {type(robot).__name__}")
    if need_task and not isinstance(task, tasks._Task):
        raise ValueError(f"task: expected an exorehab task (ex.tasks.Sinusoid, …), got {type(task).__name__}")
    if subject is not None and not isinstance(subject, Subject):
        raise ValueError(f"subject: expected an ex.Subject or None, got {type(subject).__name__}")
    if subject is not None:
        joints = list(robot.joint_names)
        named = [("spasticity: joint", s.joint) for s in subject._spastic]
        named += [("tremor: joints", j) for j in (subject.tremor.joints if subject.tremor else ())]
        for field, j in named:
            if j not in joints:
                raise ValueError(f"subject {subject.name!r}: {field}: {j!r} is not a joint of {robot.name}: {joints}")
        if subject.voluntary is not None and len(subject.voluntary.target) != robot.dof:
            raise ValueError(
                f"subject {subject.name!r}: voluntary: target has {len(subject.voluntary.target)} angles; "
                f"{robot.name} has {robot.dof} joints"
            )
    if mode is not None and not isinstance(mode, (active.Compliance, active.Intention)):
        raise ValueError(f"mode: expected ex.active.Compliance, ex.active.Intention or None, got {type(mode).__name__}")
    if patient is not None and not isinstance(patient, active.VirtualPatient):
        raise ValueError(f"patient: expected an ex.active.VirtualPatient or None, got {type(patient).__name__}")
