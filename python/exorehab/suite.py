"""The benchmark suite: every controller on every task over a population of
virtual patients (``exorehab bench SUITE --out DIR``).

A suite file (TOML, validated like experiment files) names a seeded subject
population (sex, stature, body mass, spasticity grade, tremor, drawn from
distributions) and entries: a robot, its scenario, tasks (experiment-file
task specs; ``held_out = true`` marks the tasks no document used) and
controllers (built-ins by name, or a user's Python controller as
``python = "module:Class"``). Runs are independent; they execute in a
process pool (``workers``), each with a seed derived from its own key — so
results do not depend on the number of workers or the order of completion.
Every finished run is appended to ``DIR/results.csv`` at once, so an
interrupted bench resumes with the missing runs only. A run that fails
(an exception, a non-finite state) is recorded as ``failed = 1`` with its
reason in ``DIR/failures.csv``, never dropped; torque saturation time and
joint-limit violations are metrics of every run.
"""

from __future__ import annotations

import csv
import hashlib
import importlib
import math
import os
import pathlib
from concurrent.futures import ProcessPoolExecutor, as_completed
from types import SimpleNamespace
from typing import NamedTuple

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from exorehab import controllers, experiments, robots, subjects
from exorehab.scenario import Scenario, load_toml
from exorehab.simulation import simulate

__all__ = ["Suite", "load", "population", "plan", "run", "leaderboard", "tables", "summary", "ranking_metric"]

COLUMNS = ["suite", "robot", "task", "subject", "scenario", "controller", "joint", "metric", "value"]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Population(_Strict):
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


class Entry(_Strict):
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
        robots.by_name(self.robot)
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
        for c in self.controllers:
            if not c.python:
                controllers.by_name(c.name, **c.params)
            c.build_mode()
            unknown = set(c.tasks or []) - set(names)
            if unknown:
                raise ValueError(
                    f"{self.robot}: controller {c.key!r}: unknown tasks {sorted(unknown)}; the entry has {names}"
                )
        return self


class Suite(_Strict):
    name: str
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


def _seed(suite: Suite, key: tuple) -> int:
    """A run's seed from its own key: independent of workers and order."""
    h = hashlib.sha256(repr((suite.seed, *key)).encode()).digest()
    return int.from_bytes(h[:8], "little") & ((1 << 63) - 1)


def _quick_task(spec: SuiteTask) -> SuiteTask:
    if spec.cartesian:
        return spec.model_copy(update={"waypoints_offset_m": (spec.waypoints_offset_m or [])[:1]})
    return spec.model_copy(update={"duration": min(spec.duration or 0.0, 2.0)})


def _quick_tasks(entry: Entry) -> list[SuiteTask]:
    """The first document task and the first held-out one, plus, for a
    controller that runs neither, its first task: every controller still runs."""
    docs = [t for t in entry.tasks if not t.held_out][:1]
    held = [t for t in entry.tasks if t.held_out][:1]
    chosen = docs + held
    for c in entry.controllers:
        if not any(entry.runs_of(t, c) for t in chosen):
            chosen.append(next(t for t in entry.tasks if entry.runs_of(t, c)))
    return [_quick_task(t) for t in entry.tasks if t in chosen]


def plan(suite: Suite, quick: bool = False) -> list[dict]:
    """Every run of the suite (a reduced one with ``quick``: two subjects,
    the first document task and the first held-out task of each robot, 2 s or
    one waypoint — still every robot and every controller)."""
    people = population(suite.population, suite.seed)
    if quick:
        people = people[:2]
    runs = []
    for entry in suite.entries:
        for task in _quick_tasks(entry) if quick else entry.tasks:
            for scenario in entry.scenarios_of(task):
                for subject in people:
                    for c in entry.controllers:
                        if entry.runs_of(task, c):
                            runs.append(make_run(suite, entry, task, subject, c, scenario))
    return runs


def make_run(
    suite: Suite, entry: Entry, task: SuiteTask, subject, c: SuiteController, scenario="default", tag=None
) -> dict:
    """One run's description (plain data for a worker), its seed from its key.

    ``scenario``: one of the entry's scenario names. ``tag`` replaces it in
    the key (tuning keys its runs "tune", so its seeds differ from the bench's)."""
    scenarios = entry.named_scenarios
    if scenario not in scenarios:
        raise ValueError(f"{entry.robot}: no scenario {scenario!r}; the entry has {sorted(scenarios)}")
    key = (entry.robot, task.name, subject.name, tag or scenario, c.key)
    return {
        "key": key,
        "seed": _seed(suite, key),
        "robot": entry.robot,
        "scenario": scenarios[scenario],
        "task": task.model_dump(),
        "subject": subject,
        "controller": c.model_dump(),
    }


def _metrics(robot, spec, task, trial) -> list[tuple[str, str, float]]:
    # The experiment files' metric rows (per-joint MAE/RMSE, norms, chattering, Cartesian errors).
    exp = SimpleNamespace(measure="sensor", metrics=["mae_deg", "rmse_deg"])
    rows = experiments.trial_metrics(exp, spec, task, trial, robot)
    lim = np.asarray(robot.effort_limit)
    saturated = np.any(np.abs(trial.command) >= lim - 1e-9, axis=1)
    rows.append(("all", "saturation_time_s", float(saturated.mean() * trial.t[-1])))
    outside = np.any((trial.q < np.asarray(robot.lower) - 1e-3) | (trial.q > np.asarray(robot.upper) + 1e-3), axis=1)
    rows.append(("all", "limit_violation_s", float(outside.mean() * trial.t[-1])))
    return rows


LOST_JOINT_RAD = 0.5  # ≈ 30°
LOST_HANDLE_M = 0.10


def _lost(spec: SuiteTask, trial) -> bool:
    """An unstable run: it ends lost. On a Cartesian path, the handle more
    than LOST_HANDLE_M from its reference — there the redundant arm's joints
    may rightly drift in the null space (a visual law's wrist does); on
    other tasks, some joint more than LOST_JOINT_RAD off. Both thresholds
    ASSUMED: well beyond any tracking error of a working law here."""
    if spec.cartesian:
        return bool(np.linalg.norm(trial.x_des[-1, :3] - trial.x[-1]) > LOST_HANDLE_M)
    return bool(np.abs(trial.q_des[-1] - trial.q[-1]).max() > LOST_JOINT_RAD)


def execute(run: dict) -> tuple[tuple, list[tuple[str, str, float]], str]:
    """One run (in a worker): (key, metric rows, failure reason or "")."""
    robot = robots.by_name(run["robot"])
    spec = SuiteTask(**run["task"])
    c = SuiteController(**run["controller"])
    try:
        task = spec.build(robot)
        scenario = experiments.trial_scenario(run["scenario"], spec, robot, task)
        cspec, ctask, active_args = experiments.controller_trial(robot, spec, c, task)
        trial = simulate(
            robot, c.build(), ctask, subject=run["subject"], scenario=scenario, seed=run["seed"], **active_args
        )
        if not (np.all(np.isfinite(trial.q)) and np.all(np.isfinite(trial.tau))):
            raise FloatingPointError("non-finite state")
        rows = _metrics(robot, cspec, ctask, trial)
        unstable = float(_lost(cspec, trial))
        return run["key"], [*rows, ("all", "unstable", unstable), ("all", "failed", 0.0)], ""
    except Exception as e:  # recorded, never dropped
        return run["key"], [("all", "failed", 1.0)], f"{type(e).__name__}: {e}"


def _done(out: pathlib.Path) -> set[tuple]:
    path = out / "runs.csv"
    if not path.exists():
        return set()
    with open(path, newline="") as f:
        return {tuple(r) for r in csv.reader(f) if len(r) == 5}


def run(suite: Suite, out, workers: int | None = None, quick: bool = False, progress=None, client=None) -> dict:
    """Run the suite into ``out`` (resuming), then write the leaderboard.

    ``workers``: processes (default: all cores; 1 runs in this process);
    ``client``: a ``dask.distributed.Client`` to run on a cluster instead."""
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    runs = plan(suite, quick)
    done = _done(out)
    todo = [r for r in runs if r["key"] not in done]
    results_path, runs_path, failures_path = out / "results.csv", out / "runs.csv", out / "failures.csv"
    # Rows of a run that was cut off between writing its rows and recording
    # it as done are dropped: the run is redone.
    for p, width in ((results_path, 6), (failures_path, 5)):
        if p.exists():
            with open(p, newline="") as f:
                rows = list(csv.reader(f))
            first = 1 if width == 6 else 0
            kept = [rows[0]] + [r for r in rows[1:] if tuple(r[first : first + 5]) in done]
            with open(p, "w", newline="") as f:
                csv.writer(f).writerows(kept)
    for p, header in ((results_path, COLUMNS), (failures_path, [*COLUMNS[1:6], "reason"])):
        if not p.exists():
            with open(p, "w", newline="") as f:
                csv.writer(f).writerow(header)
    count = len(runs) - len(todo)

    def record(key, rows, reason):
        nonlocal count
        robot, task, subject, scenario, ctl = key
        with open(results_path, "a", newline="") as f:
            w = csv.writer(f)
            for joint, metric, value in rows:
                w.writerow([suite.name, robot, task, subject, scenario, ctl, joint, metric, repr(float(value))])
        if reason:
            with open(failures_path, "a", newline="") as f:
                csv.writer(f).writerow([*key, reason])
        with open(runs_path, "a", newline="") as f:  # last: a run counts as done once its rows are written
            csv.writer(f).writerow(key)
        count += 1
        if progress:
            progress(count, len(runs), " ".join(key[:3] + key[4:]))

    workers = workers or os.cpu_count() or 1
    if client is not None:
        futures = client.map(execute, todo, pure=False)
        from dask.distributed import as_completed as dask_completed

        for fut in dask_completed(futures):
            record(*fut.result())
    elif workers == 1 or len(todo) <= 1:
        for r in todo:
            record(*execute(r))
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            for fut in as_completed([pool.submit(execute, r) for r in todo]):
                record(*fut.result())
    _sort_results(results_path)
    board = leaderboard(suite, results_path)
    (out / "leaderboard.md").write_text(board)
    html_report(suite, results_path, out / "report.html")
    return {"runs": len(runs), "ran": len(todo), "out": str(out)}


RANKED_BY = {
    "rms_error": ("‖e‖_RMS", "rad"),
    "rms_cartesian_error_m": ("‖e_x‖_RMS", "m"),
    "intention_error_m": ("intention error", "m"),
}


def ranking_metric(spec: experiments.TaskSpec) -> str:
    """The tracking error a task ranks controllers by (and tuning minimises):
    the handle's distance to the patient's intended path for an active task,
    the handle's true Cartesian error for a Cartesian path (so joint-space and
    visual laws are judged alike), the joint error norm otherwise."""
    if spec.patient is not None:
        return "intention_error_m"
    return "rms_cartesian_error_m" if spec.cartesian else "rms_error"


def _task_specs(suite: Suite) -> dict[tuple[str, str], SuiteTask]:
    return {(e.robot, t.name): t for e in suite.entries for t in e.tasks}


def _read(results_path) -> dict[tuple, dict[str, dict[str, list[float]]]]:
    """(robot, scenario, task) → controller → metric → values over the runs
    (the "all" rows, and chattering over the task's joints)."""
    by: dict[tuple, dict[str, dict[str, list[float]]]] = {}
    with open(results_path, newline="") as f:
        for r in csv.DictReader(f):
            if r["joint"] != "all" and r["metric"] != "chattering":
                continue
            cell = by.setdefault((r["robot"], r["scenario"], r["task"]), {}).setdefault(r["controller"], {})
            cell.setdefault(r["metric"], []).append(float(r["value"]))
    return by


def _title(robot: str, scenario: str, task: str, spec: SuiteTask | None) -> str:
    where = f" ({scenario})" if scenario != "default" else ""
    return f"{robot}{where} — {task}" + (" (held out)" if spec is not None and spec.held_out else "")


def html_report(suite: Suite, results_path, path) -> None:
    """report.html: the leaderboard tables and, per robot, scenario and task,
    the distribution of the ranked tracking error and of ‖τ‖_RMS over the
    population per controller (box plots, images embedded)."""
    import base64
    import html
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    specs = _task_specs(suite)
    parts = [
        "<!doctype html><meta charset='utf-8'><title>exorehab benchmark</title>",
        "<style>body{font-family:sans-serif;max-width:1100px;margin:auto}table{border-collapse:collapse}"
        "td,th{border:1px solid #ccc;padding:2px 6px;font-size:13px}</style>",
        f"<h1>Benchmark: {html.escape(suite.name)}</h1>",
        f"<p>Seed {suite.seed}; population of {suite.population.size}. Controllers are ranked by the median "
        "tracking error over the population: the joint error norm for joint-space tasks, the handle's true "
        "Cartesian error for Cartesian paths, the distance to the patient's intended path for active tasks. "
        "Failed runs, unstable ones (ending more than 0.5 rad off on a joint, or 10 cm off on a Cartesian path) and "
        "runs that left a joint's range are "
        "counted in the last column, never dropped.</p>",
    ]
    for (robot, scenario, task), ctls in sorted(_read(results_path).items()):
        spec = specs.get((robot, task))
        ranked = ranking_metric(spec) if spec is not None else "rms_error"
        label, unit = RANKED_BY[ranked]
        fig, axes = plt.subplots(1, 2, figsize=(11, 3.2))
        for ax, (metric, ylabel) in zip(
            axes, ((ranked, f"{label} ({unit})"), ("rms_torque", "‖τ‖_RMS (N·m)")), strict=True
        ):
            data = {k: v[metric] for k, v in ctls.items() if v.get(metric)}
            names = sorted(data, key=lambda k: np.median(data[k]))
            ax.boxplot([data[k] for k in names], tick_labels=names)
            ax.set_ylabel(ylabel)
            ax.tick_params(axis="x", rotation=30, labelsize=8)
            ax.grid(alpha=0.3)
        title = _title(robot, scenario, task, spec)
        fig.suptitle(title)
        fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=80)
        plt.close(fig)
        img = base64.b64encode(buf.getvalue()).decode()
        parts.append(f"<h2>{html.escape(title)}</h2><img src='data:image/png;base64,{img}'>")
    parts.append("<h2>Leaderboard</h2>")

    def cells(row, tag):
        return "".join(f"<{tag}>{html.escape(c)}</{tag}>" for c in row)

    found = tables(suite, results_path)
    for t in [*summary(found), *found]:
        rows_html = "".join(f"<tr>{cells(r, 'td')}</tr>" for r in t.rows)
        parts.append(f"<h3>{html.escape(t.title)}</h3><table><tr>{cells(t.header, 'th')}</tr>{rows_html}</table>")

    pathlib.Path(path).write_text("\n".join(parts))


def _sort_results(path: pathlib.Path) -> None:
    """Rewrite results.csv in a canonical order (the same file whatever the workers)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    body.sort(key=lambda r: tuple(r[:8]))
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(body)


class Table(NamedTuple):
    robot: str
    title: str
    header: list[str]
    rows: list[list[str]]


def tables(suite: Suite, results_path) -> list[Table]:
    """The leaderboard's tables: per robot, scenario and task, a title, the
    header and the rows of controllers ranked by median tracking error over
    the population (failed runs last)."""
    specs = _task_specs(suite)

    def med(c, m):
        v = c.get(m, [])
        return float(np.median(v)) if v else math.nan

    tables = []
    for (robot, scenario, task), ctls in sorted(_read(results_path).items()):
        spec = specs.get((robot, task))
        ranked = ranking_metric(spec) if spec is not None else "rms_error"
        label, unit = RANKED_BY[ranked]
        order = sorted(ctls.items(), key=lambda kv: (math.isnan(med(kv[1], ranked)), med(kv[1], ranked)))
        body = []
        for rank, (name, c) in enumerate(order, 1):
            e = c.get(ranked, [])
            p95 = float(np.percentile(e, 95)) if e else math.nan
            runs = len(c.get("failed", []))
            failed, unstable = int(sum(c.get("failed", []))), int(sum(c.get("unstable", [])))
            limit = sum(1 for v in c.get("limit_violation_s", []) if v > 0)
            body.append(
                [
                    str(rank),
                    name,
                    f"{med(c, ranked):.4g}",
                    f"{p95:.4g}",
                    f"{med(c, 'rms_torque'):.4g}",
                    f"{med(c, 'chattering'):.4g}",
                    f"{med(c, 'saturation_time_s'):.3g}",
                    f"{failed} / {unstable} / {limit} / {runs}",
                ]
            )
        header = [
            "rank",
            "controller",
            f"{label} median ({unit})",
            "p95",
            "‖τ‖_RMS median (N·m)",
            "chattering median",
            "saturation (s)",
            "failed / unstable / limit hits / runs",
        ]
        tables.append(Table(robot, _title(robot, scenario, task, spec), header, body))
    return tables


def summary(tables_: list[Table]) -> list[Table]:
    """Per robot, controllers by their mean rank over the robot's tables
    (scenario × task), with how many tables each ran and won."""
    out = []
    for robot in dict.fromkeys(t.robot for t in tables_):
        ranks: dict[str, list[int]] = {}
        for t in tables_:
            if t.robot == robot:
                for row in t.rows:
                    ranks.setdefault(row[1], []).append(int(row[0]))
        order = sorted(ranks.items(), key=lambda kv: (np.mean(kv[1]), kv[0]))
        rows = [[name, f"{np.mean(r):.2f}", str(r.count(1)), str(len(r))] for name, r in order]
        out.append(Table(robot, f"{robot}: overall", ["controller", "mean rank", "wins", "tables"], rows))
    return out


def leaderboard(suite: Suite, results_path) -> str:
    """Per robot, scenario and task, controllers ranked by median tracking
    error over the population, after a per-robot summary (Markdown)."""
    lines = [f"# Leaderboard: {suite.name}", "", f"Seed {suite.seed}; population of {suite.population.size}.", ""]
    found = tables(suite, results_path)
    for t in [*summary(found), *found]:
        lines += [f"## {t.title}", "", "| " + " | ".join(t.header) + " |", "|" + "---|" * len(t.header)]
        lines += ["| " + " | ".join(row) + " |" for row in t.rows]
        lines.append("")
    return "\n".join(lines)
