"""Running a suite: the plan of runs, each with a seed from its own key; a
process pool (or a Dask cluster); results appended as runs finish, resumed
after an interruption, sorted canonically at the end.
"""

from __future__ import annotations

import csv
import hashlib
import os
import pathlib
from concurrent.futures import ProcessPoolExecutor, as_completed

import numpy as np

from exorehab import experiments, metrics, robots
from exorehab.bench.leaderboard import html_report, leaderboard
from exorehab.bench.spec import Entry, Suite, SuiteController, SuiteTask, population
from exorehab.simulation import simulate

# ``measured_on``: what the row is computed on (``metrics.measured_on``; a
# suite's tracking error is on the measured angle, as the documents report).
COLUMNS = ["suite", "robot", "task", "subject", "scenario", "controller", "joint", "metric", "value", "measured_on"]


def _seed(suite: Suite, key: tuple) -> int:
    """A run's seed from its own key: independent of workers and order."""
    h = hashlib.sha256(repr((suite.seed, *key)).encode()).digest()
    return int.from_bytes(h[:8], "little") & ((1 << 63) - 1)


def _quick_task(spec: SuiteTask) -> SuiteTask:
    if spec.cartesian:
        return spec.model_copy(update={"waypoints_offset_m": (spec.waypoints_offset_m or [])[:1]})
    return spec.model_copy(update={"duration_s": min(spec.duration_s or 0.0, 2.0)})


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
        rows = metrics.run_metrics(robot, cspec, ctask, trial)
        unstable = float(metrics.lost(cspec, trial))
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
                on = metrics.measured_on(metric, metrics.SUITE_MEASURE)
                w.writerow([suite.name, robot, task, subject, scenario, ctl, joint, metric, repr(float(value)), on])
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
