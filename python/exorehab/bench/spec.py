"""The suite-file schema: a seeded patient population and entries (a robot,
its named scenarios, tasks and controllers), validated strictly.
"""

from __future__ import annotations

import importlib

import numpy as np
from pydantic import Field, model_validator

from exorehab import controllers, experiments, robots, subjects
from exorehab.scenario import Scenario
from exorehab.schema import SafeName, Strict, load_toml


class Population(Strict):
    """Subjects drawn from distributions (ASSUMED defaults: adult statures by
    sex, mean ± sd, truncated to 1.45–2.05 m; body mass from a uniform BMI;
    Modified Ashworth grade and tremor by probability)."""

    size: int = Field(default=12, ge=1, le=10_000)
    female_fraction: float = Field(default=0.5, ge=0, le=1)
    stature_f: tuple[float, float] = (1.63, 0.07)
    stature_m: tuple[float, float] = (1.77, 0.07)
    bmi: tuple[float, float] = (19.0, 30.0)
    spasticity: dict[str, float] = {"0": 0.5, "1": 0.2, "1+": 0.15, "2": 0.1, "3": 0.05}
    tremor_fraction: float = Field(default=0.2, ge=0, le=1)

    @model_validator(mode="after")
    def _check(self):
        if abs(sum(self.spasticity.values()) - 1.0) > 1e-9 or any(p < 0 for p in self.spasticity.values()):
            raise ValueError(f"population.spasticity: probabilities {self.spasticity} must be ≥ 0 and sum to 1")
        unknown = set(self.spasticity) - set(subjects.ASHWORTH)
        if unknown:
            raise ValueError(
                f"population.spasticity: unknown grades {sorted(unknown)}; known {sorted(subjects.ASHWORTH)}"
            )
        if not 0 < self.bmi[0] <= self.bmi[1]:
            raise ValueError(f"population.bmi: {self.bmi} must be an increasing pair > 0")
        return self


class SuiteController(experiments.ControllerSpec):
    """A built-in controller by name, or a Python one: ``python = "module:Class"``
    (constructed with ``params``; it must be importable in the worker processes).
    ``tasks``: the entry's tasks it runs (default: all) — document 002's
    visual laws need a Cartesian task, for instance."""

    name: str = ""
    python: str | None = None
    tasks: list[str] | None = None

    @model_validator(mode="after")
    def _named(self):
        if not self.name and not self.python:
            raise ValueError("a controller needs a name (built-in) or python = 'module:Class'")
        return self

    @property
    def key(self) -> str:
        return self.label or (self.python.rsplit(":", 1)[-1] if self.python else self.name)

    def build(self):
        if self.python:
            module, _, cls = self.python.partition(":")
            if not module or not cls:
                raise ValueError(f"controller {self.key}: python = {self.python!r} must be 'module:Class'")
            return getattr(importlib.import_module(module), cls)(**self.params)
        return controllers.by_name(self.name, **self.params)


class SuiteTask(experiments.TaskSpec):
    """An experiment-file task; ``held_out`` marks tasks no document used,
    ``scenarios`` the entry's scenarios it runs in (default: all)."""

    held_out: bool = False
    scenarios: list[str] | None = None


class Entry(Strict):
    """A robot with its scenarios, tasks and controllers.

    ``scenario`` alone: one scenario, named ``default``. With ``scenarios``
    (name → scenario fields), each named one is ``scenario`` updated with its
    own fields — e.g. the same perturbation with and without a camera."""

    robot: str
    scenario: dict = {}
    scenarios: dict[str, dict] = {}
    tasks: list[SuiteTask] = Field(min_length=1)
    controllers: list[SuiteController] = Field(min_length=1)

    @property
    def named_scenarios(self) -> dict[str, dict]:
        if not self.scenarios:
            return {"default": dict(self.scenario)}
        return {name: {**self.scenario, **fields} for name, fields in self.scenarios.items()}

    def runs_of(self, task: SuiteTask, c: SuiteController) -> bool:
        return c.tasks is None or task.name in c.tasks

    def scenarios_of(self, task: SuiteTask) -> list[str]:
        """The names of the scenarios ``task`` runs in."""
        return [n for n in self.named_scenarios if task.scenarios is None or n in task.scenarios]

    @model_validator(mode="after")
    def _check(self):
        for name, scen in self.named_scenarios.items():
            try:
                Scenario.load(scen)
            except ValueError as e:
                raise ValueError(f"{self.robot}: scenario {name!r}: {e}") from None
        keys = [c.key for c in self.controllers]
        if len(set(keys)) != len(keys):
            raise ValueError(f"{self.robot}: controller keys {keys} must be unique (use label)")
        names = [t.name for t in self.tasks]
        if len(set(names)) != len(names):
            raise ValueError(f"{self.robot}: task names {names} must be unique")
        for t in self.tasks:
            unknown = set(t.scenarios or []) - set(self.named_scenarios)
            if unknown:
                raise ValueError(
                    f"{self.robot}: task {t.name!r}: unknown scenarios {sorted(unknown)}; "
                    f"the entry has {sorted(self.named_scenarios)}"
                )
        robot = robots.by_name(self.robot)
        for i, t in enumerate(self.tasks):
            try:  # its {joint: value} tables name joints of this robot, its numbers make a task
                t.build(robot)
            except ValueError as e:
                raise ValueError(f"{self.robot}: tasks[{i}] ({t.name}): {e}") from None
        for c in self.controllers:
            if not c.python:
                try:  # per-joint gains name this robot's joints
                    controllers.by_name(c.name, **c.params).spec(robot)
                except ValueError as e:
                    raise ValueError(f"{self.robot}: controller {c.key!r}: {e}") from None
            c.build_mode()
            unknown = set(c.tasks or []) - set(names)
            if unknown:
                raise ValueError(
                    f"{self.robot}: controller {c.key!r}: unknown tasks {sorted(unknown)}; the entry has {names}"
                )
        return self


class Suite(Strict):
    name: SafeName
    seed: int = Field(default=0, ge=0)
    population: Population = Population()
    entries: list[Entry] = Field(min_length=1)

    @model_validator(mode="after")
    def _one_entry_per_robot(self):
        # A run is keyed by (robot, task, subject, scenario, controller): one
        # entry per robot keeps the keys unique (scenarios vary within it).
        robots_ = [e.robot for e in self.entries]
        if len(set(robots_)) != len(robots_):
            raise ValueError(f"entries: robots {robots_} must be unique (name several scenarios in one entry)")
        return self

    def entry(self, robot: str) -> Entry:
        for e in self.entries:
            if e.robot == robot:
                return e
        raise ValueError(f"robot {robot!r} is not in the suite; it has {[e.robot for e in self.entries]}")


def load(path) -> Suite:
    """A suite file, validated (errors name the file and the field)."""
    return load_toml(Suite, path, "suite")


def population(pop: Population, seed: int) -> list[subjects.Subject]:
    """The suite's subjects, the same for a seed on every machine."""
    rng = np.random.default_rng(seed)
    grades, probs = zip(*sorted(pop.spasticity.items()), strict=True)
    out = []
    for i in range(pop.size):
        female = rng.random() < pop.female_fraction
        mean, sd = pop.stature_f if female else pop.stature_m
        h = float(np.clip(rng.normal(mean, sd), 1.45, 2.05))
        mass = float(rng.uniform(*pop.bmi) * h * h)
        grade = str(rng.choice(grades, p=probs))
        tremor = None
        if rng.random() < pop.tremor_fraction:
            tremor = subjects.Tremor(frequency=float(rng.uniform(4.0, 8.0)), amplitude=float(rng.uniform(0.1, 0.5)))
        out.append(
            subjects.Subject(
                "F" if female else "M",
                round(h, 3),
                round(mass, 1),
                name=f"P{i:03d}",
                spasticity=None if grade == "0" else grade,
                tremor=tremor,
            )
        )
    return out
