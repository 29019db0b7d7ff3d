"""The experiment-file schema: robot, subjects, scenario, tasks, controllers
(with where their gains come from), metrics, published values and claims.
Validated strictly (``exorehab.schema``); errors name the file and the field.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

import numpy as np
from pydantic import Field, ValidationError, model_validator

from exorehab import active, controllers, robots, subjects, tasks
from exorehab.metrics import ROW_METRICS, STEP, TRACKING
from exorehab.scenario import AddedMass, Scenario
from exorehab.schema import MAX_SEED, SafeName, Strict, describe, load_toml
from exorehab.subjects import Subject


def _radians(d):
    """Degrees → radians for a scalar, a {joint: value} dict or None."""
    if d is None:
        return None
    if isinstance(d, dict):
        return {k: math.radians(v) for k, v in d.items()}
    return math.radians(d)


class ImpulseSpec(Strict):
    """≈ `force_n` N at the end effector at `time` for `duration` s, directed so
    that it pushes joint `against` opposite to its step (document 000, protocol C)."""

    time_s: float = Field(ge=0)
    duration_s: float = Field(default=0.1, gt=0)
    force_n: float = Field(gt=0)
    against: str
    frame: str | None = Field(
        default=None,
        description="the frame the push acts at (default the end effector, where the F/T sensor measures it; "
        "a link's frame: the robot's structure, which no sensor of the controller measures)",
    )

    @model_validator(mode="before")
    @classmethod
    def _renamed(cls, data):
        return _refuse_renamed(data, RENAMED_IMPULSE, "impulse")


# Field renames of the unit-suffix migration: an old spelling is refused with
# the new one named (tools/migrate_files.py rewrites old files).
RENAMED = {
    "duration": "duration_s",
    "frequency": "frequency_hz",
    "phase": "phase_rad",
    "blend": "blend_s",
    "time": "time_s",
    "rise": "rise_s",
    "accel": "accel_rad_s2",
    "hold": "hold_s",
    "speed_deg": "speed_deg_s",
}
RENAMED_IMPULSE = {"time": "time_s", "duration": "duration_s"}
RENAMED_PATIENT = {"hold": "hold_s", "stop_time": "stop_time_s"}


def _refuse_renamed(data, renamed: dict[str, str], what: str):
    if isinstance(data, dict):
        old = [k for k in data if k in renamed]
        if old:
            new = ", ".join(f"{k!r} is now {renamed[k]!r}" for k in old)
            raise ValueError(f"{what}: {new} (unit suffixes; python tools/migrate_files.py FILE rewrites a file)")
    return data


class PatientSpec(Strict):
    """A virtual patient pushing the handle along an intended path (offsets, m,
    from the start posture's hand; back to the start at the end)."""

    preset: Literal["healthy", "weak"] = "healthy"
    path_offset_m: list[tuple[float, float, float]] = Field(min_length=1)
    speed_m_s: float = Field(default=0.08, gt=0)
    hold_s: float = Field(default=0.5, ge=0)
    delay_s: float | None = Field(default=None, ge=0, le=1)
    max_force_n: float | None = Field(default=None, ge=0)
    precision_m: float | None = Field(default=None, ge=0)
    stop_time_s: float | None = Field(default=None, ge=0)
    repeat: int = Field(default=1, ge=1, le=100, description="times the path is gone round")

    @model_validator(mode="before")
    @classmethod
    def _renamed(cls, data):
        return _refuse_renamed(data, RENAMED_PATIENT, "patient")

    def build(self, robot):
        x0 = robot.fk(robots.home(robot))[:3, 3]
        loop = [list(x0 + np.asarray(o)) for o in self.path_offset_m] + [list(x0)]
        kw = {
            k: v
            for k, v in {
                "speed": self.speed_m_s,
                "hold": self.hold_s,
                "delay": self.delay_s,
                "max_force": self.max_force_n,
                "precision": self.precision_m,
                "stop_time": self.stop_time_s,
            }.items()
            if v is not None
        }
        make = active.VirtualPatient.weak if self.preset == "weak" else active.VirtualPatient.healthy
        return make(loop * self.repeat, **kw)


class TaskSpec(Strict):
    name: SafeName
    kind: Literal["Sinusoid", "PiecewiseSinusoid", "Step", "ConstantSpeed", "CartesianWaypoints"]
    duration_s: float | None = Field(
        default=None, gt=0, le=tasks.MAX_DURATION_S, description="Cartesian tasks last as long as their path"
    )
    amplitude_deg: dict[str, float] | float | None = None
    frequency_hz: dict[str, float] | float | None = None
    phase_rad: dict[str, float] | float = 0.0
    offset_deg: dict[str, float] | None = None
    # PiecewiseSinusoid: (start s, amplitude deg, frequency Hz) per segment.
    segments: list[tuple[float, dict[str, float], dict[str, float] | float]] | None = None
    blend_s: float = tasks.BLEND_S
    target_deg: dict[str, float] | None = None
    time_s: float = tasks.STEP_TIME_S
    rise_s: float = 0.0
    impulse: ImpulseSpec | None = None
    # ConstantSpeed: back and forth between low and high at speed.
    speed_deg_s: dict[str, float] | None = None
    low_deg: dict[str, float] | None = None
    high_deg: dict[str, float] | None = None
    accel_rad_s2: float = Field(default=tasks.TURN_ACCEL, gt=0)
    # CartesianWaypoints: targets as offsets (m, base axes) from the start
    # posture's end-effector position, then back to the start.
    waypoints_offset_m: list[tuple[float, float, float]] | None = None
    speed_m_s: float = Field(default=tasks.CARTESIAN_SPEED_M_S, gt=0)
    hold_s: float = Field(default=tasks.HOLD_S, ge=0)
    ik: Literal["dls", "pinv", "hik", "pik"] = tasks.CARTESIAN_IK  # type: ignore[assignment]
    swivel_deg: float = 0.0
    # Active tasks: somebody pushing (the reference then comes from the
    # controller's mode; the task holds the start posture for `duration_s`).
    patient: PatientSpec | None = None
    joints: list[str] = Field(min_length=1, description="joints the task moves (metrics are reported for them)")

    @model_validator(mode="before")
    @classmethod
    def _renamed(cls, data):
        name = data.get("name", "?") if isinstance(data, dict) else "?"
        return _refuse_renamed(data, RENAMED, f"task {name!r}")

    @model_validator(mode="after")
    def _fields_of_kind(self):
        need = {"ConstantSpeed": ("speed_deg_s", "duration_s"), "CartesianWaypoints": ("waypoints_offset_m",)}.get(
            self.kind, ("duration_s",)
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
            return tasks.Sinusoid(
                robot, rad(self.amplitude_deg), self.frequency_hz, self.phase_rad, offset, self.duration_s
            )
        if self.kind == "PiecewiseSinusoid":
            segs = [(t0, rad(a), f) for t0, a, f in self.segments or []]
            return tasks.PiecewiseSinusoid(robot, segs, self.phase_rad, offset, self.blend_s, self.duration_s)
        if self.kind == "Step":
            return tasks.Step(robot, rad(self.target_deg), self.time_s, offset, self.rise_s, self.duration_s)
        home = robots.home(robot)
        if self.kind == "ConstantSpeed":
            low = tasks.per_joint(robot, rad(self.low_deg), "low_deg", default=home) if self.low_deg else None
            high = tasks.per_joint(robot, rad(self.high_deg), "high_deg", default=home) if self.high_deg else None
            return tasks.ConstantSpeed(robot, rad(self.speed_deg_s), low, high, self.accel_rad_s2, self.duration_s)
        # CartesianWaypoints, the last kind `kind` allows.
        x0 = robot.fk(home)[:3, 3]
        pts = [list(x0 + np.asarray(o)) for o in self.waypoints_offset_m or []]
        return tasks.CartesianWaypoints(
            robot, pts, self.speed_m_s, hold_s=self.hold_s, ik=self.ik, swivel_rad=math.radians(self.swivel_deg)
        )


class ControllerSpec(Strict):
    name: SafeName
    label: SafeName | None = None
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
        cls = (
            {"compliance": active.Compliance, "intention": active.Intention}.get(kind)
            if isinstance(kind, str)
            else None
        )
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


class Published(Strict):
    task: str
    subject: str
    controller: str
    joint: str
    metric: str
    value: float


class Claim(Strict):
    """`better` beats `worse` (lower values) on `metrics` for every subject and task joint."""

    better: str
    worse: str
    metrics: list[str]
    tasks: list[str] | None = None


class Variant(Strict):
    """A plant variant run for every task (document 001's added masses)."""

    name: Literal[""] | SafeName  # "": the plant as it is (the runner's default variant)
    added_masses: list[dict] = []


class PathSpread(Strict):
    """End-effector paths by the document's own FK (pam4: shoulder Z-Y-X +
    elbow with lengths l1, l2) across the variants: ``path_spread_m`` = mean
    over time of the largest distance between any two variants' paths (m);
    ``path_error_m`` (per variant) = mean distance to the desired path."""

    l1: float = Field(gt=0)
    l2: float = Field(gt=0)


class TremorSpec(Strict):
    """A subject's tremor (``ex.subjects.Tremor``)."""

    frequency_hz: float = 6.0
    amplitude_nm: float = 0.3
    joints: list[str] = ["elbow_fe"]


class SubjectSpec(Strict):
    """A subject written in the file, checked as ``ex.Subject`` checks it
    (the same bounds, the same messages, with ``subjects[i]`` in front)."""

    name: SafeName
    sex: str
    height_m: float
    mass_kg: float
    side: str = "right"
    upper_arm_m: float | None = None
    forearm_m: float | None = None
    hand_m: float | None = None
    stiffness: float = 1.0
    damping: float = 0.1
    spasticity: str | None = Field(default=None, description="a Modified Ashworth grade: 0, 1, 1+, 2, 3, 4")
    tremor: TremorSpec | None = None

    def build(self) -> subjects.Subject:
        t = self.tremor
        return subjects.Subject(
            **self.model_dump(exclude={"tremor"}),
            tremor=None if t is None else subjects.Tremor(t.frequency_hz, t.amplitude_nm, tuple(t.joints)),
        )

    @model_validator(mode="after")
    def _valid(self):
        self.build()  # ValueError naming the field
        return self


class Statistics(Strict):
    """How claims are judged (``exorehab.experiments.stats``): over the
    file's subjects plus ``population`` more drawn around them, each run
    ``repetitions`` times (seeds)."""

    population: int = Field(
        default=4,
        ge=0,
        le=1000,
        description="healthy subjects drawn by the population generator (statures by sex, BMI 19–30) and added "
        "to the file's subjects for the verdicts; the published cells are compared on the file's own",
    )


class CalibrationTarget(Strict):
    """This file's share of its robot's plant calibration (``exorehab.calibration``):
    the ``baseline``'s published cells on ``metrics`` are fitted; the cells on
    other metrics, and every other controller's, are predictions."""

    baseline: str
    metrics: list[str] = Field(min_length=1)
    exclude: list[str] = Field(default=[], description="'joint:metric' cells of the baseline left out of the fit")
    excluded: str = Field(default="", description="which published cells of the baseline are left out, and why")
    baseline_params: dict[str, float | list[float]] = Field(
        default={},
        description="the baseline's gains as its document publishes them, for the fit: the cells were produced at "
        "these, so the plant is fitted at them and does not move with the one rule's tuning (empty: the file's gains)",
    )

    def fitted(self, p) -> bool:
        """Whether published value ``p`` enters the fit."""
        return (
            p.controller == self.baseline and p.metric in self.metrics and f"{p.joint}:{p.metric}" not in self.exclude
        )


class Experiment(Strict):
    name: SafeName
    document: str
    title: str
    robot: str
    subjects: list[str | SubjectSpec] = Field(
        min_length=1, description="the documents' by reference ('wu2019:S1', …) or written in the file"
    )
    statistics: Statistics = Statistics()

    @model_validator(mode="before")
    @classmethod
    def _subject_entries(cls, data):
        # A reference (a string) or a table, told apart by type: an error names the table's
        # field, not both alternatives of the union.
        v = data.get("subjects") if isinstance(data, dict) else None
        if not isinstance(v, list):
            return data
        out = []
        for i, x in enumerate(v):
            if isinstance(x, dict):
                try:
                    x = SubjectSpec.model_validate(x)
                except ValidationError as e:
                    raise ValueError(f"subjects[{i}]: {describe(e)}") from None
            out.append(x)
        return {**data, "subjects": out}

    seed: int = Field(default=0, ge=0, le=MAX_SEED, description="the core's seeds are unsigned 64-bit")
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
    calibration: CalibrationTarget | None = None

    @model_validator(mode="after")
    def _check(self):
        # Everything a trial would find wrong, found before the first one
        # (issue 15, item 9): names, subjects, joints, metrics.
        robot = robots.by_name(self.robot)  # unknown robot → ValueError naming it
        if self.seed + self.repetitions - 1 > MAX_SEED:  # repetition k runs with seed + k
            raise ValueError(f"seed: {self.seed} + {self.repetitions} repetitions passes the largest seed, 2**64 - 1")
        try:
            Scenario.load(self.scenario)
        except ValidationError as e:
            raise ValueError(f"scenario: {describe(e)}") from None
        for i, ref in enumerate(self.subjects):
            if isinstance(ref, str):
                try:
                    subject_by_ref(ref)
                except ValueError as e:
                    raise ValueError(f"subjects[{i}]: {e}") from None
        sids = [sid for sid, _ in self.own_subjects()]
        twice = sorted({s for s in sids if sids.count(s) > 1})
        if twice:
            raise ValueError(f"subjects: ids {twice} twice (they key metrics.csv)")
        joints = list(robot.joint_names)
        for i, t in enumerate(self.tasks):
            if t.impulse and t.impulse.frame is not None and t.impulse.frame not in robot.frame_names:
                raise ValueError(f"task {t.name!r}: impulse frame {t.impulse.frame!r} is not a frame of {self.robot}")
            for j in [*t.joints, *([t.impulse.against] if t.impulse else [])]:
                if j not in joints:
                    raise ValueError(f"task {t.name!r}: unknown joint {j!r}; joints of {self.robot}: {joints}")
            try:  # its {joint: value} tables name joints of this robot, its numbers make a task
                t.build(robot)
            except ValueError as e:
                raise ValueError(f"tasks[{i}] ({t.name}): {e}") from None
        names = [t.name for t in self.tasks]
        keys = [c.key for c in self.controllers]
        for what, seen in (("task", names), ("controller", keys), ("variant", [v.name for v in self.variants])):
            twice = sorted({n for n in seen if seen.count(n) > 1})
            if twice:
                raise ValueError(f"{what} names must be unique (they key metrics.csv and figures): {twice} twice")
        for i, c in enumerate(self.controllers):
            try:
                controllers.by_name(c.name, **c.params).spec(robot)  # per-joint gains name this robot's joints
                c.build_mode()
            except ValueError as e:
                raise ValueError(f"controllers[{i}] ({c.key}): {e}") from None
        for v in self.variants:
            for k, m in enumerate(v.added_masses):
                try:
                    AddedMass.model_validate(m)
                except ValidationError as e:
                    raise ValueError(f"variant {v.name!r}: added_masses[{k}]: {describe(e)}") from None
        per_joint = set(TRACKING) | set(STEP)
        unknown = [m for m in self.metrics if m not in per_joint]
        if unknown:
            raise ValueError(f"metrics: unknown {unknown}; the per-joint metrics are {[*TRACKING, *STEP]}")
        # Step tasks give the step metrics, the others the tracking ones: a metric asked for
        # that no task gives would be silently missing from metrics.csv.
        kinds = {t.kind == "Step" for t in self.tasks}
        unused = [
            m for m in self.metrics if (m in STEP and True not in kinds) or (m in TRACKING and False not in kinds)
        ]
        if unused and "metrics" in self.model_fields_set:
            raise ValueError(
                f"metrics: no task gives {unused} (step metrics come from Step tasks, tracking metrics from the others)"
            )
        for p in self.published:
            if p.task not in names or p.controller not in keys:
                raise ValueError(
                    f"published value for task {p.task!r} / controller {p.controller!r}: no such task or controller"
                )
            if p.metric not in ROW_METRICS:
                raise ValueError(f"published value for task {p.task!r}: unknown metric {p.metric!r}")
            if p.joint != "all" and p.joint not in joints:
                raise ValueError(f"published value for task {p.task!r}: unknown joint {p.joint!r}")
        if (cal := self.calibration) is not None:
            if cal.baseline not in keys:
                raise ValueError(f"calibration.baseline: {cal.baseline!r} is not a controller of the file: {keys}")
            if not any(p.controller == cal.baseline and p.metric in cal.metrics for p in self.published):
                raise ValueError(
                    f"calibration: no published value of {cal.baseline!r} on {cal.metrics} to calibrate against"
                )
        for cl in self.claims:
            if cl.better not in keys or cl.worse not in keys:
                raise ValueError(f"claim {cl.better} > {cl.worse}: no such controller")
            bad = [m for m in cl.metrics if m not in ROW_METRICS]
            if bad:
                raise ValueError(f"claim {cl.better} > {cl.worse}: unknown metrics {bad}; known: {sorted(ROW_METRICS)}")
            missing = [t for t in cl.tasks or [] if t not in names]
            if missing:
                raise ValueError(f"claim {cl.better} > {cl.worse}: no such tasks {missing}")
        return self

    def own_subjects(self) -> list[tuple[str, Subject | None]]:
        """The file's subjects as (id, subject): the id is what metrics.csv and
        published values call them ('S1' for 'wu2019:S1', an inline subject's name)."""
        out = []
        for ref in self.subjects:
            if isinstance(ref, str):
                out.append((ref.split(":")[-1], subject_by_ref(ref)))
            else:
                out.append((ref.name, ref.build()))
        return out

    def all_subjects(self, quick: bool = False) -> list[tuple[str, Subject | None, bool]]:
        """(id, subject, own) for every subject the runner runs: the file's
        (own = True), then the sample drawn around them for the verdicts.
        ``quick``: the first of each."""
        own = self.own_subjects()
        drawn = sample_around([s for _, s in own], self.statistics.population, self.seed)
        if quick:
            own, drawn = own[:1], drawn[:1]
        return [(sid, s, True) for sid, s in own] + [(s.name, s, False) for s in drawn]


def with_subjects(exp: Experiment, which: str, seed: int | None = None) -> Experiment:
    """``exp`` run on other subjects: ``which`` = "population:N" (N new
    healthy subjects drawn around the file's, as :func:`sample_around` draws
    them) or "file" (the file's own); ``seed`` replaces the file's seed (the
    draw's and the trials')."""
    seed = exp.seed if seed is None else seed
    if not 0 <= seed <= MAX_SEED:
        raise ValueError(f"--seed: {seed} must be in [0, 2**64 - 1]")
    if which == "file":
        return exp.model_copy(update={"seed": seed})
    kind, _, count = which.partition(":")
    if kind != "population" or not count.isdigit() or not 1 <= int(count) <= 1000:
        raise ValueError(f"--subjects: {which!r} must be 'file' or 'population:N' with N in 1…1000")
    drawn = sample_around([s for _, s in exp.own_subjects()], int(count), seed)
    specs = [SubjectSpec(name=p.name, sex=p.sex, height_m=p.height_m, mass_kg=p.mass_kg, side=p.side) for p in drawn]
    # The published cells belong to the document's subjects: none of these.
    return exp.model_copy(update={"subjects": specs, "statistics": Statistics(population=0), "seed": seed})


def sample_around(people: list, n: int, seed: int) -> list[subjects.Subject]:
    """``n`` healthy subjects from the population generator, with the share of
    women of ``people`` (half if none has a sex, e.g. the robot alone), ids
    N000, N001, …; the same for a seed on every machine."""
    from exorehab.bench.spec import Population, population

    if n == 0:
        return []
    known = [p for p in people if p is not None]
    female = sum(p.sex == "F" for p in known) / len(known) if known else 0.5
    pop = Population(size=n, female_fraction=female, spasticity={"0": 1.0}, tremor_fraction=0.0)
    drawn = population(pop, seed)
    return [dataclasses.replace(p, name=f"N{i:03d}") for i, p in enumerate(drawn)]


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
