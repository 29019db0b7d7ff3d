"""Running a suite: the plan of runs, each with a seed from its own key;
worker processes (or a Dask cluster); every run recorded in the folder's
store as it finishes (one transaction each), resumed after an interruption,
exported in a canonical order at the end (``bench.store``).
"""

from __future__ import annotations

import hashlib
import os
import pathlib

import numpy as np

from exorehab import experiments, metrics, robots, schema
from exorehab.bench import pool, store
from exorehab.bench.leaderboard import html_report, leaderboard
from exorehab.bench.spec import Entry, Suite, SuiteController, SuiteTask, population
from exorehab.bench.store import COLUMNS
from exorehab.scenario import Scenario
from exorehab.simulation import simulate

__all__ = ["COLUMNS", "DEFAULT_TIMEOUT_S", "execute", "make_run", "plan", "run"]

#: Per-run time limit (s) of the local workers: about 140 times the default
#: suite's slowest run on this 2-core machine (AVSMC on the 15 s camera path,
#: 3.2 s; a Python PD controller on that path, 4.2 s), so it stops a run that
#: is stuck (a controller that never returns), not a slow one on a slower machine.
DEFAULT_TIMEOUT_S = 600.0

FAILED_ROWS = [("all", "failed", 1.0)]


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
    # The scenario with its calibration applied: the values the plant runs with are in the
    # run's description, so a new calibration file changes the folder's configuration hash
    # and the results of the old one are never taken for current.
    resolved = Scenario.load(scenarios[scenario]).resolved(entry.robot).model_dump(exclude_unset=True)
    return {
        "key": key,
        "seed": _seed(suite, key),
        "robot": entry.robot,
        "scenario": resolved,
        "task": task.model_dump(),
        "subject": subject,
        "controller": c.model_dump(),
    }


def trial_file(key) -> str:
    """A run's trial file name: robot, scenario, task, subject, controller."""
    robot, task, subject, scenario, controller = key
    name = "_".join((robot, scenario, task, subject, controller))
    return "".join(ch if ch.isalnum() or ch in "-_." else "-" for ch in name) + ".parquet"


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
        if run.get("save_to"):
            # Written to a temporary file and renamed: a killed worker leaves no partial file, and a
            # run done again (resumed, retried) replaces its file with the same trial.
            trial.save(run["save_to"])
        rows = metrics.run_metrics(robot, cspec, ctask, trial)
        unstable = float(trial.unstable)  # simulate judged it: metrics.instability, with the robot
        return run["key"], [*rows, ("all", "unstable", unstable), ("all", "failed", 0.0)], ""
    except Exception as e:  # recorded, never dropped
        return run["key"], list(FAILED_ROWS), f"{type(e).__name__}: {e}"


def run(
    suite: Suite,
    out,
    workers: int | None = None,
    quick: bool = False,
    progress=None,
    client=None,
    *,
    timeout: float | None = DEFAULT_TIMEOUT_S,
    retry_failed: bool = False,
    fresh: bool = False,
    save_trials: bool = False,
) -> dict:
    """Run the suite into ``out`` (resuming), then export the results and write the leaderboard.

    ``save_trials``: every run run now also writes its time series,
    ``out/trials/ROBOT_SCENARIO_TASK_SUBJECT_CONTROLLER.parquet`` (``ex.load_trial``);
    runs resumed from the store keep whatever they wrote when they ran.

    ``workers``: processes (default: all cores; each run executes in a
    worker process, also with 1); ``client``: a ``dask.distributed.Client``
    to run on a cluster instead. ``timeout``: seconds a run may take in a
    local worker before it is killed and recorded as failed (None: no limit).
    ``retry_failed``: run again the runs recorded as failed. ``fresh``:
    discard the results already in ``out`` (a store of ours only).

    The folder must be new, empty, or a store of this suite configuration:
    anything else — someone else's files, another configuration, another
    bench writing there — is refused (``store.BenchError``) before any work.
    Returns the counts: runs planned, ``ran`` now, ``failed`` in all,
    ``retried``, and ``repaired`` (runs found incomplete in the store and redone)."""
    if out is None or (isinstance(out, str) and not out.strip()):
        raise ValueError("out: an empty path; name a folder (e.g. out/bench)")
    out = pathlib.Path(out)
    if timeout is not None and not timeout > 0:
        raise ValueError(f"timeout: {timeout} must be > 0 seconds (None: no limit)")
    store.check_not_foreign(out)
    runs = plan(suite, quick)
    config = store.configuration(suite, runs, quick)
    schema.output_dir(out, "bench output folder")  # made, and tried by writing in it, before any run
    lock = store.Lock(out)
    try:
        st = store.open_store(out, config, fresh)
        try:
            if save_trials:
                (out / "trials").mkdir(exist_ok=True)
                runs = [{**r, "save_to": str(out / "trials" / trial_file(r["key"]))} for r in runs]
            return _run(suite, st, runs, workers, progress, client, timeout, retry_failed)
        finally:
            st.close()
    finally:
        lock.close()


def _run(suite, st: store.Store, runs, workers, progress, client, timeout, retry_failed) -> dict:
    out = st.out
    repaired = st.repair({r["key"] for r in runs})
    status = st.statuses()
    failed_before = {k for k, (s, _) in status.items() if s == "failed"}
    todo = [r for r in runs if r["key"] not in status or (retry_failed and r["key"] in failed_before)]
    count = len(runs) - len(todo)

    def record(key, rows, reason):
        nonlocal count
        st.record(tuple(key), rows, reason)
        count += 1
        if progress:
            progress(count, len(runs), " ".join(key[:3] + key[4:]))

    workers = workers or os.cpu_count() or 1
    if client is not None:
        from dask.distributed import as_completed as dask_completed

        futures = client.map(execute, todo, pure=False)
        keys = {f.key: r["key"] for f, r in zip(futures, todo, strict=True)}
        for fut in dask_completed(futures):
            try:
                result = fut.result()
            except Exception as e:  # a lost worker (KilledWorker) or the like: the run's failure
                record(keys[fut.key], FAILED_ROWS, f"{type(e).__name__}: {e}")
            else:
                record(*result)
    elif todo:
        pool.run_all(
            execute,
            todo,
            min(workers, len(todo)),
            timeout,
            on_result=lambda res: record(*res),
            on_failure=lambda r, reason: record(r["key"], FAILED_ROWS, reason),
        )
    paths = st.export()
    store.write_atomic(out / "leaderboard.md", leaderboard(suite, paths["results.csv"]))
    html_report(suite, paths["results.csv"], out / "report.html")
    failed = sum(1 for s, _ in st.statuses().values() if s == "failed")
    return {
        "runs": len(runs),
        "ran": len(todo),
        "out": str(out),
        "failed": failed,
        "retried": len([r for r in todo if r["key"] in failed_before]),
        "repaired": len(repaired),
    }
