"""Experiment files (TOML) and their runner: ``exorehab run FILE --out DIR``.

An experiment names a robot, subjects, a scenario, tasks, controllers with
gains (and where the gains come from), metrics and the published values to
compare with. The runner simulates every (task, subject, controller) with
the same plant and seed for every controller, and writes

- ``DIR/metrics.csv``: tidy, ``experiment,task,subject,controller,joint,metric,value``;
- ``DIR/report.md``: every published cell beside ours, and each claimed
  ranking checked cell by cell;
- ``DIR/*.png``: reference vs actual, tracking error, phase plane s–ṡ,
  control input — the kinds of figures the document shows.
"""

from __future__ import annotations

import csv
import math
import pathlib
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from exorehab import active, controllers, metrics, robots, subjects, tasks
from exorehab.scenario import AddedMass, Scenario, load_toml
from exorehab.simulation import Trial, simulate

__all__ = ["Experiment", "load", "run"]

TRACKING = ("mae_deg", "maxe_deg", "prmse_pct", "rmse_deg")
STEP = ("rise_time", "settling_time", "overshoot_pct", "impulse_deviation_pct", "disturbance_recovery_time")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


def _radians(d):
    """Degrees → radians for a scalar, a {joint: value} dict or None."""
    if d is None:
        return None
    if isinstance(d, dict):
        return {k: math.radians(v) for k, v in d.items()}
    return math.radians(d)


class ImpulseSpec(_Strict):
    """≈ `force_n` N at the end effector at `time` for `duration` s, directed so
    that it pushes joint `against` opposite to its step (document 000, protocol C)."""

    time: float = Field(ge=0)
    duration: float = Field(default=0.1, gt=0)
    force_n: float = Field(gt=0)
    against: str


class PatientSpec(_Strict):
    """A virtual patient pushing the handle along an intended path (offsets, m,
    from the start posture's hand; back to the start at the end)."""

    preset: Literal["healthy", "weak"] = "healthy"
    path_offset_m: list[tuple[float, float, float]] = Field(min_length=1)
    speed_m_s: float = Field(default=0.08, gt=0)
    hold: float = Field(default=0.5, ge=0)
    delay_s: float | None = Field(default=None, ge=0, le=1)
    max_force_n: float | None = Field(default=None, ge=0)
    precision_m: float | None = Field(default=None, ge=0)
    stop_time: float | None = Field(default=None, ge=0)
    repeat: int = Field(default=1, ge=1, le=100, description="times the path is gone round")

    def build(self, robot):
        x0 = robot.fk(robots.home(robot))[:3, 3]
        loop = [list(x0 + np.asarray(o)) for o in self.path_offset_m] + [list(x0)]
        kw = {
            k: v
            for k, v in {
                "speed": self.speed_m_s,
                "hold": self.hold,
                "delay": self.delay_s,
                "max_force": self.max_force_n,
                "precision": self.precision_m,
                "stop_time": self.stop_time,
            }.items()
            if v is not None
        }
        make = active.VirtualPatient.weak if self.preset == "weak" else active.VirtualPatient.healthy
        return make(loop * self.repeat, **kw)


class TaskSpec(_Strict):
    name: str
    kind: Literal["Sinusoid", "PiecewiseSinusoid", "Step", "ConstantSpeed", "CartesianWaypoints"]
    duration: float | None = Field(default=None, gt=0, description="s; Cartesian tasks last as long as their path")
    amplitude_deg: dict[str, float] | float | None = None
    frequency: dict[str, float] | float | None = None
    phase: dict[str, float] | float = 0.0
    offset_deg: dict[str, float] | None = None
    segments: list[tuple[float, dict[str, float], dict[str, float] | float]] | None = None
    blend: float = 0.25
    target_deg: dict[str, float] | None = None
    time: float = 2.0
    rise: float = 0.0
    impulse: ImpulseSpec | None = None
    # ConstantSpeed: back and forth between low and high at speed (deg/s).
    speed_deg: dict[str, float] | None = None
    low_deg: dict[str, float] | None = None
    high_deg: dict[str, float] | None = None
    accel: float = Field(default=4.0, gt=0)
    # CartesianWaypoints: targets as offsets (m, base axes) from the start
    # posture's end-effector position, then back to the start.
    waypoints_offset_m: list[tuple[float, float, float]] | None = None
    speed_m_s: float = Field(default=0.1, gt=0)
    hold: float = Field(default=0.5, ge=0)
    ik: Literal["dls", "pinv", "hik", "pik"] = "pinv"
    swivel_deg: float = 0.0
    # Active tasks: somebody pushing (the reference then comes from the
    # controller's mode; the task holds the start posture for `duration`).
    patient: PatientSpec | None = None
    joints: list[str] = Field(min_length=1, description="joints the task moves (metrics are reported for them)")

    @model_validator(mode="after")
    def _fields_of_kind(self):
        need = {"ConstantSpeed": ("speed_deg", "duration"), "CartesianWaypoints": ("waypoints_offset_m",)}.get(
            self.kind, ("duration",)
        )
        missing = [f for f in need if getattr(self, f) is None]
        if missing:
            raise ValueError(f"task {self.name!r} of kind {self.kind}: missing {missing}")
        return self

    @property
    def cartesian(self) -> bool:
        return self.kind == "CartesianWaypoints"

    def build(self, robot):
        rad = _radians
        offset = (
            tasks.per_joint(robot, rad(self.offset_deg), "offset_deg", default=robots.home(robot))
            if self.offset_deg
            else None
        )
        if self.kind == "Sinusoid":
            return tasks.Sinusoid(robot, rad(self.amplitude_deg), self.frequency, self.phase, offset, self.duration)
        if self.kind == "PiecewiseSinusoid":
            segs = [(t0, rad(a), f) for t0, a, f in self.segments or []]
            return tasks.PiecewiseSinusoid(robot, segs, self.phase, offset, self.blend, self.duration)
        if self.kind == "Step":
            return tasks.Step(robot, rad(self.target_deg), self.time, offset, self.rise, self.duration)
        home = robots.home(robot)
        if self.kind == "ConstantSpeed":
            low = tasks.per_joint(robot, rad(self.low_deg), "low_deg", default=home) if self.low_deg else None
            high = tasks.per_joint(robot, rad(self.high_deg), "high_deg", default=home) if self.high_deg else None
            return tasks.ConstantSpeed(robot, rad(self.speed_deg), low, high, self.accel, self.duration)
        if self.kind == "CartesianWaypoints":
            x0 = robot.fk(home)[:3, 3]
            pts = [list(x0 + np.asarray(o)) for o in self.waypoints_offset_m or []]
            return tasks.CartesianWaypoints(
                robot, pts, self.speed_m_s, hold=self.hold, ik=self.ik, swivel=math.radians(self.swivel_deg)
            )
        raise ValueError(f"task {self.name}: kind {self.kind} is not supported in experiment files yet")


class ControllerSpec(_Strict):
    name: str
    label: str | None = None
    params: dict = {}
    provenance: str = ""
    # Cartesian tasks: the IK that turns the path into this controller's
    # joint reference, overriding the task's (document 002 Table 2.3 compares
    # PB-HIK with B-PIK: the same controller behind two IKs).
    task_ik: Literal["dls", "pinv", "hik", "pik"] | None = None
    # Active mode: {kind = "compliance", kf = …} or {kind = "intention", damping = …, gain = …}.
    mode: dict | None = None

    def build_mode(self):
        if self.mode is None:
            return None
        m = dict(self.mode)
        kind = m.pop("kind", None)
        cls = {"compliance": active.Compliance, "intention": active.Intention}.get(kind)
        if cls is None:
            raise ValueError(f"controller {self.key}: mode kind {kind!r} must be 'compliance' or 'intention'")
        try:
            made = cls(**m)
            made.spec()
        except TypeError as e:
            raise ValueError(f"controller {self.key}: mode {self.mode}: {e}") from None
        return made

    @property
    def key(self) -> str:
        return self.label or self.name


class Published(_Strict):
    task: str
    subject: str
    controller: str
    joint: str
    metric: str
    value: float


class Claim(_Strict):
    """`better` beats `worse` (lower values) on `metrics` for every subject and task joint."""

    better: str
    worse: str
    metrics: list[str]
    tasks: list[str] | None = None


class Variant(_Strict):
    """A plant variant run for every task (document 001's added masses)."""

    name: str
    added_masses: list[dict] = []


class PathSpread(_Strict):
    """End-effector paths by the document's own FK (pam4: shoulder Z-Y-X +
    elbow with lengths l1, l2) across the variants: ``path_spread_m`` = mean
    over time of the largest distance between any two variants' paths (m);
    ``path_error_m`` (per variant) = mean distance to the desired path."""

    l1: float = Field(gt=0)
    l2: float = Field(gt=0)


class Experiment(_Strict):
    name: str
    document: str
    title: str
    robot: str
    subjects: list[str] = Field(min_length=1)
    seed: int = Field(default=0, ge=0)
    repetitions: int = Field(
        default=1,
        ge=1,
        le=100,
        description="trials per (task, subject, controller), seeds seed, seed+1, …; metrics are their mean",
    )
    measure: Literal["sensor", "true"] = "sensor"
    scenario: dict = {}
    tasks: list[TaskSpec] = Field(min_length=1)
    controllers: list[ControllerSpec] = Field(min_length=1)
    metrics: list[str] = list(TRACKING)
    published: list[Published] = []
    claims: list[Claim] = []
    notes: str = ""
    variants: list[Variant] = []
    path_spread: PathSpread | None = None

    @model_validator(mode="after")
    def _check(self):
        robots.by_name(self.robot)  # unknown robot → ValueError naming it
        Scenario.load(self.scenario)
        names = {t.name for t in self.tasks}
        keys = {c.key for c in self.controllers}
        for c in self.controllers:
            controllers.by_name(c.name, **c.params)
            c.build_mode()
        for p in self.published:
            if p.task not in names or p.controller not in keys:
                raise ValueError(
                    f"published value for task {p.task!r} / controller {p.controller!r}: no such task or controller"
                )
        for cl in self.claims:
            if cl.better not in keys or cl.worse not in keys:
                raise ValueError(f"claim {cl.better} > {cl.worse}: no such controller")
        return self


def load(path) -> Experiment:
    """An experiment file, validated (errors name the file and the field)."""
    return load_toml(Experiment, path, "experiment")


def subject_by_ref(ref: str) -> subjects.Subject | None:
    """ "wu2019:S1", "brahmi2019:5:1", "chen2020", or "none" (the robot alone)."""
    if ref == "none":
        return None
    parts = ref.split(":")
    if parts[0] == "wu2019" and len(parts) == 2:
        return subjects.wu2019(parts[1])
    if parts[0] == "brahmi2019" and len(parts) == 3:
        return subjects.brahmi2019(parts[1], parts[2])
    if parts[0] == "chen2020" and len(parts) == 1:
        return subjects.chen2020()
    raise ValueError(f"subject {ref!r}: expected 'wu2019:S1', 'brahmi2019:CHAPTER:ID', 'chen2020' or 'none'")


def impulse_wrench(robot, q, spec: ImpulseSpec, step_sign: float) -> list[float]:
    """A force at the end effector pushing joint `against` opposite to its step:
    along −sign(step)·J_lin[:, joint] (the direction that torques the joint most)."""
    j = robot.joint_names.index(spec.against)
    col = robot.jacobian(q)[:3, j]
    if np.linalg.norm(col) < 1e-9:
        raise ValueError(f"impulse against {spec.against}: the end effector does not move with that joint")
    f = -step_sign * spec.force_n * col / np.linalg.norm(col)
    return [float(f[0]), float(f[1]), float(f[2]), 0.0, 0.0, 0.0]


def trial_scenario(scenario: dict, spec: TaskSpec, robot, task) -> Scenario:
    """The scenario of one trial: ``scenario`` plus the task's impulse, if any."""
    scen = dict(scenario)
    if spec.impulse is not None:
        j = robot.joint_names.index(spec.impulse.against)
        q_after = task.sample(robot, [spec.impulse.time])["q"][0]
        step = task.target[j] - task.initial[j] if hasattr(task, "target") else 1.0
        w = impulse_wrench(robot, q_after, spec.impulse, math.copysign(1.0, step))
        scen["disturbances"] = list(scen.get("disturbances", [])) + [
            {"kind": "impulse", "time": spec.impulse.time, "duration": spec.impulse.duration, "wrench": w}
        ]
    return Scenario.load(scen)


def controller_trial(robot, spec: TaskSpec, cs: ControllerSpec, task=None) -> tuple[TaskSpec, object, dict]:
    """What controller ``cs`` runs on task ``spec``: the task spec as it runs
    it (its own IK for a Cartesian path, ``task_ik``), that task (``task`` is
    reused when unchanged), and the keywords ``mode`` and ``patient`` of
    :func:`simulate`. Experiment files and suites both run trials this way."""
    cspec = spec.model_copy(update={"ik": cs.task_ik}) if cs.task_ik and spec.cartesian else spec
    ctask = task if task is not None and cspec is spec else cspec.build(robot)
    patient = cspec.patient.build(robot) if cspec.patient is not None else None
    return cspec, ctask, {"mode": cs.build_mode(), "patient": patient}


def trial_metrics(exp: Experiment, spec: TaskSpec, task, trial: Trial, robot=None) -> list[tuple[str, str, float]]:
    """(joint, metric, value) rows for one trial."""
    y = trial.q_meas if exp.measure == "sensor" else trial.q
    rows = []
    idx = {n: i for i, n in enumerate(trial.joint_names)}
    for joint in spec.joints:
        i = idx[joint]
        if spec.kind == "Step":
            sm = metrics.step_metrics(
                trial.t,
                y[:, i],
                spec.time,
                task.initial[i],
                task.target[i],
                spec.impulse.time if spec.impulse else None,
            )
            rows += [(joint, k, float(sm[k])) for k in STEP if k in exp.metrics]
        else:
            for name in exp.metrics:
                if name in TRACKING:
                    rows.append((joint, name, float(getattr(metrics, name)(trial.q_des[:, i], y[:, i]))))
    e = trial.q_des - y
    rows.append(("all", "rms_error", metrics.rms_error_norm(e)))
    rows.append(("all", "rms_torque", metrics.rms_torque_norm(trial.tau)))
    if spec.cartesian:
        # End-effector error: the true position, and what the camera saw when one is fitted.
        ex_true = trial.x_des[:, :3] - trial.x
        rows.append(("all", "rms_cartesian_error_m", metrics.rms_error_norm(ex_true)))
        for axis, col in zip("xyz", ex_true.T, strict=True):  # document 002 Table 2.3's e_x, e_y, e_z
            rows.append(("all", f"rms_e{axis}_cm", 100.0 * float(metrics.rms(col))))
        if spec.ik in ("hik", "pik") and robot is not None:
            # Pose tasks (the start orientation held): Table 2.3's α, β, γ as
            # roll/pitch/yaw of R_desᵀR of the true handle, and the IK's own
            # error, FK(q_d) against the desired pose (ik_*).
            r_des = robot.fk(trial.q_des[0])[:3, :3]
            for prefix, q in (("rms", trial.q), ("ik", trial.q_des)):
                pos, rot = pose_errors(robot, q, trial.x_des[:, :3], r_des)
                if prefix == "ik":
                    for axis, col in zip("xyz", pos.T, strict=True):
                        rows.append(("all", f"ik_e{axis}_cm", 100.0 * float(metrics.rms(col))))
                for name, col in zip(("alpha", "beta", "gamma"), rot.T, strict=True):
                    rows.append(("all", f"{prefix}_e{name}_deg", float(np.degrees(metrics.rms(col)))))
        if trial.camera is not None:
            # What the camera-based controllers track: the path relative to where the camera saw the start.
            seen = (trial.camera - trial.camera[0]) - (trial.x_des[:, :3] - trial.x_des[0, :3])
            rows.append(("all", "rms_camera_error_m", metrics.rms_error_norm(seen)))
    for joint in spec.joints:
        i = idx[joint]
        rows.append((joint, "chattering", float(metrics.chattering_index(trial.tau[:, i]))))
    if trial.patient_force is not None:
        # Active tasks: how well the robot followed the patient's intention,
        # how much the patient felt, and the work the patient did.
        rows.append(("all", "intention_error_m", metrics.rms_error_norm(trial.intended - trial.x)))
        rows.append(("all", "interaction_force_rms_n", metrics.rms_error_norm(trial.patient_force)))
        v = np.gradient(trial.x, trial.t, axis=0)
        power = np.sum(trial.patient_force * v, axis=1)
        rows.append(("all", "patient_work_j", float(np.sum(np.abs(power)) * (trial.t[1] - trial.t[0]))))
    return rows


def pose_errors(robot, q, x_des, r_des, stride: int = 10):
    """Position (m) and roll/pitch/yaw (rad) errors of FK(q) against (x_des, r_des)
    at every ``stride``-th sample: two (N, 3) arrays."""
    pos, rot = [], []
    for qk, xk in zip(q[::stride], x_des[::stride], strict=True):
        t = robot.fk(qk)
        r = r_des.T @ t[:3, :3]
        pos.append(t[:3, 3] - xk)
        rot.append([np.arctan2(r[2, 1], r[2, 2]), -np.arcsin(np.clip(r[2, 0], -1, 1)), np.arctan2(r[1, 0], r[0, 0])])
    return np.asarray(pos), np.asarray(rot)


def pam4_hand(q, l1: float, l2: float) -> np.ndarray:
    """Document 001's end-effector position (eqs. 2–4): R1 = R_wN Rz(θ1)Ry(θ2)Rx(θ3),
    elbow at R1·(l1, 0, 0), hand at elbow + R1 Ry(θ4)·(l2, 0, 0); (N, 3) for (N, 4) angles."""

    def rz(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])

    def ry(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])

    def rx(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])

    r_wn = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])
    out = []
    for t1, t2, t3, t4 in np.atleast_2d(q):
        r1 = r_wn @ rz(t1) @ ry(t2) @ rx(t3)
        out.append(r1 @ [l1, 0, 0] + r1 @ ry(t4) @ [l2, 0, 0])
    return np.array(out)


def path_spread(paths: list[np.ndarray]) -> float:
    """Mean over time of the largest distance between any two paths (m)."""
    p = np.stack(paths)  # (variants, N, 3)
    d = np.linalg.norm(p[:, None, :, :] - p[None, :, :, :], axis=-1)  # (v, v, N)
    return float(d.max(axis=(0, 1)).mean())


def _path_figure(path, exp, spec, subject, paths):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(paths), figsize=(5.5 * len(paths), 5), squeeze=False)
    for ax, (ctl, by_variant) in zip(axes[0], paths.items(), strict=True):
        for name, p in by_variant.items():
            ax.plot(p[:, 0], p[:, 2], lw=1, label=name)
        ax.set_title(f"{ctl}: spread {path_spread(list(by_variant.values())) * 1000:.1f} mm")
        ax.set_xlabel("x (m, forward)")
        ax.set_ylabel("z (m, up)")
        ax.axis("equal")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{exp.name} — end-effector paths, task {spec.name}, subject {subject}")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def _figure(path, exp, spec, subject, results):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    joints = spec.joints
    fig, axes = plt.subplots(4, len(joints), figsize=(5.5 * len(joints), 11), squeeze=False)
    for col, joint in enumerate(joints):
        for key, trial in results.items():
            i = trial.joint_names.index(joint)
            y = trial.q_meas if exp.measure == "sensor" else trial.q
            if key == next(iter(results)):
                axes[0, col].plot(trial.t, np.degrees(trial.q_des[:, i]), "k--", lw=1, label="reference")
            axes[0, col].plot(trial.t, np.degrees(y[:, i]), lw=1, label=key)
            axes[1, col].plot(trial.t, np.degrees(trial.q_des[:, i] - y[:, i]), lw=1, label=key)
            s = trial.log.get(f"s_{i}")
            if s is not None:
                axes[2, col].plot(s, np.gradient(s, trial.t), lw=0.6, label=key)
            axes[3, col].plot(trial.t, trial.tau[:, i], lw=0.8, label=key)
        axes[0, col].set_title(f"{joint}")
        axes[0, col].set_ylabel("angle (deg)")
        axes[1, col].set_ylabel("error (deg)")
        axes[2, col].set_xlabel("s")
        axes[2, col].set_ylabel("ds/dt")
        axes[3, col].set_ylabel("torque (N·m)")
        axes[3, col].set_xlabel("time (s)")
        for a in axes[:, col]:
            a.grid(alpha=0.3)
        axes[0, col].legend(fontsize=8)
    fig.suptitle(f"{exp.name} — task {spec.name}, subject {subject}")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def run(exp: Experiment, out, quick: bool = False, progress=None) -> dict:
    """Run every trial; write metrics.csv, report.md and figures into `out`."""
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    robot = robots.by_name(exp.robot)
    subject_refs = exp.subjects[:1] if quick else exp.subjects
    rows = []
    plan = [(t, s) for t in exp.tasks for s in subject_refs]
    total = len(plan) * len(exp.controllers)
    done = 0
    for spec, sref in plan:
        if spec.cartesian:
            if quick:  # start → A → start
                spec = spec.model_copy(update={"waypoints_offset_m": (spec.waypoints_offset_m or [])[:1]})
        else:
            duration = min(spec.duration or 0.0, 2.0) if quick else spec.duration
            if quick and spec.kind == "Step" and spec.impulse is not None:
                spec = spec.model_copy(update={"time": 0.5, "impulse": spec.impulse.model_copy(update={"time": 1.5})})
            spec = spec.model_copy(update={"duration": duration})
        task = spec.build(robot)
        base = trial_scenario(exp.scenario, spec, robot, task)
        subject = subject_by_ref(sref)
        sid = sref.split(":")[-1]
        variants = exp.variants or [Variant(name="")]
        paths: dict[str, dict[str, np.ndarray]] = {}
        for var in variants:
            scen = base.model_copy(
                update={"added_masses": [*base.added_masses, *map(AddedMass.model_validate, var.added_masses)]}
            )
            tname = f"{spec.name}:{var.name}" if var.name else spec.name
            results = {}
            for cs in exp.controllers:
                ctl = controllers.by_name(cs.name, **cs.params)
                reps = 1 if quick else exp.repetitions
                cspec, ctask, active_args = controller_trial(robot, spec, cs, task)
                per_rep = []
                for rep in range(reps):
                    trial = simulate(
                        robot, ctl, ctask, subject=subject, scenario=scen, seed=exp.seed + rep, **active_args
                    )
                    per_rep.append(trial_metrics(exp, cspec, ctask, trial, robot))
                results[cs.key] = trial  # the last repetition is the one drawn
                for k, (joint, metric, _) in enumerate(per_rep[0]):
                    value = float(np.mean([r[k][2] for r in per_rep]))
                    rows.append((exp.name, tname, sid, cs.key, joint, metric, value))
                if exp.path_spread is not None:
                    hand = pam4_hand(trial.q, exp.path_spread.l1, exp.path_spread.l2)
                    desired = pam4_hand(trial.q_des, exp.path_spread.l1, exp.path_spread.l2)
                    paths.setdefault(cs.key, {})[var.name] = hand
                    rows.append(
                        (
                            exp.name,
                            tname,
                            sid,
                            cs.key,
                            "all",
                            "path_error_m",
                            float(np.linalg.norm(hand - desired, axis=1).mean()),
                        )
                    )
                done += 1
                if progress:
                    progress(done, total * len(variants), f"{tname} {sid} {cs.key}")
            _figure(out / f"{exp.name}_{tname.replace(':', '_')}_{sid}.png", exp, spec, sid, results)
        if exp.path_spread is not None:
            for ctl_key, by_variant in paths.items():
                rows.append(
                    (exp.name, spec.name, sid, ctl_key, "all", "path_spread_m", path_spread(list(by_variant.values())))
                )
            _path_figure(out / f"{exp.name}_{spec.name}_{sid}_paths.png", exp, spec, sid, paths)
    with open(out / "metrics.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["experiment", "task", "subject", "controller", "joint", "metric", "value"])
        w.writerows(rows)
    report = _report(exp, rows, quick)
    (out / "report.md").write_text(report["text"])
    return {"rows": rows, "claims": report["claims"], "out": str(out)}


_MEASURE = {"sensor": "measured (sensor) angle, as the document reports", "true": "true joint angle"}


def _report(exp: Experiment, rows, quick: bool) -> dict:
    ours = {(r[1], r[2], r[3], r[4], r[5]): r[6] for r in rows}
    lines = [
        f"# {exp.name}: {exp.title}",
        "",
        f"Document {exp.document}; robot `{exp.robot}`; metrics on the {_MEASURE[exp.measure]}; seed {exp.seed}"
        + (
            f", mean of {exp.repetitions} repetitions (seeds {exp.seed}…{exp.seed + exp.repetitions - 1})."
            if exp.repetitions > 1 and not quick
            else "."
        ),
    ]
    if quick:
        lines += ["", "**Quick run** (one subject, 2 s): numbers are not comparable with the document."]
    if exp.notes:
        lines += ["", exp.notes.strip()]
    lines += ["", "## Controllers", ""]
    for c in exp.controllers:
        lines.append(f"- **{c.key}** (`{c.name}`): `{c.params}`" + (f" — {c.provenance}" if c.provenance else ""))
    lines += [
        "",
        "## Published cells beside ours",
        "",
        "| task | subject | controller | joint | metric | document | ours |",
        "|---|---|---|---|---|---|---|",
    ]
    for p in exp.published:
        v = ours.get((p.task, p.subject, p.controller, p.joint, p.metric))
        lines.append(
            f"| {p.task} | {p.subject} | {p.controller} | {p.joint} | {p.metric} | {p.value:g} | "
            + ("—" if v is None else f"{v:.3g}")
            + " |"
        )
    claims = []
    lines += ["", "## Rankings", ""]
    for cl in exp.claims:
        held, total, failures = 0, 0, []
        for (task, subj, ctl, joint, metric), v in ours.items():
            if ctl != cl.better or metric not in cl.metrics or (cl.tasks and task not in cl.tasks):
                continue
            w = ours.get((task, subj, cl.worse, joint, metric))
            if w is None or not (math.isfinite(v) or math.isfinite(w)):
                continue
            total += 1
            ok = (v < w) if math.isfinite(v) and math.isfinite(w) else math.isfinite(v)
            held += ok
            if not ok:
                failures.append(f"{task}/{subj}/{joint}/{metric}: {cl.better} {v:.3g} vs {cl.worse} {w:.3g}")
        claims.append({"better": cl.better, "worse": cl.worse, "held": held, "total": total, "failures": failures})
        verdict = "holds" if total and held == total else ("does not hold" if total else "not evaluated")
        lines.append(
            f"- {cl.better} better than {cl.worse} on {', '.join(cl.metrics)}: **{verdict}** ({held}/{total} cells)"
        )
        lines += [f"  - fails: {f}" for f in failures]
    return {"text": "\n".join(lines) + "\n", "claims": claims}
