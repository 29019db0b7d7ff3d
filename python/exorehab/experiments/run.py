"""The experiment runner: every (task, subject, controller) with the same plant
and seed for every controller; metrics.csv, report.md and figures.
"""

from __future__ import annotations

import csv
import math
from typing import Any

import numpy as np

from exorehab import _core, controllers, metrics, robots
from exorehab.experiments.figures import figure, path_figure
from exorehab.experiments.report import VERDICT_COLUMNS, report
from exorehab.experiments.spec import ControllerSpec, Experiment, ImpulseSpec, TaskSpec, Variant
from exorehab.scenario import AddedMass, Scenario
from exorehab.schema import output_dir
from exorehab.simulation import simulate


def impulse_wrench(robot, q, spec: ImpulseSpec, step_sign: float) -> list[float]:
    """A force at the end effector pushing joint `against` opposite to its step:
    along −sign(step)·J_lin[:, joint] (the direction that torques the joint most)."""
    j = robot.joint_names.index(spec.against)
    col = robot.jacobian(q, spec.frame)[:3, j]
    if np.linalg.norm(col) < 1e-9:
        raise ValueError(f"impulse against {spec.against}: frame {spec.frame or 'end effector'} does not move with it")
    f = -step_sign * spec.force_n * col / np.linalg.norm(col)
    return [float(f[0]), float(f[1]), float(f[2]), 0.0, 0.0, 0.0]


def trial_scenario(scenario: dict, spec: TaskSpec, robot, task) -> Scenario:
    """The scenario of one trial: ``scenario`` plus the task's impulse, if any."""
    scen = dict(scenario)
    if spec.impulse is not None:
        j = robot.joint_names.index(spec.impulse.against)
        q_after = task.sample(robot, [spec.impulse.time_s])["q"][0]
        step = task.target_rad[j] - task.initial_rad[j] if hasattr(task, "target_rad") else 1.0
        w = impulse_wrench(robot, q_after, spec.impulse, math.copysign(1.0, step))
        scen["disturbances"] = list(scen.get("disturbances", [])) + [
            {
                "kind": "impulse",
                "time": spec.impulse.time_s,
                "duration": spec.impulse.duration_s,
                "wrench": w,
                "frame": spec.impulse.frame,
            }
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


#: Columns of failures.csv: one row per trial that did not finish.
FAILURE_COLUMNS = ["experiment", "task", "subject", "controller", "reason"]
METRIC_COLUMNS = ["experiment", "task", "subject", "controller", "joint", "metric", "value", "measured_on"]
#: Columns of samples.csv: every repetition's value (metrics.csv has their mean).
SAMPLE_COLUMNS = ["experiment", "task", "subject", "controller", "joint", "metric", "seed", "value"]

# What a trial that fails raises: the core's refusals and its "unstable trial"
# (ValueError), arithmetic trouble in the metrics. Anything else is a bug
# and is raised — after metrics.csv and failures.csv are written.
TRIAL_FAILURES = (ValueError, ArithmeticError)


def _as_run(spec: TaskSpec, quick: bool) -> TaskSpec:
    """The task as the runner runs it (``quick``: start → A → start, or at most 2 s)."""
    if spec.cartesian:
        if quick:  # start → A → start
            spec = spec.model_copy(update={"waypoints_offset_m": (spec.waypoints_offset_m or [])[:1]})
        return spec
    duration = min(spec.duration_s or 0.0, 2.0) if quick else spec.duration_s
    if quick and spec.kind == "Step" and spec.impulse is not None:
        quick_impulse = spec.impulse.model_copy(update={"time_s": 1.5})
        spec = spec.model_copy(update={"time_s": 0.5, "impulse": quick_impulse})
    return spec.model_copy(update={"duration_s": duration})


def _preflight(exp: Experiment, robot, specs: list[TaskSpec]) -> None:
    """Every task's reference built for every controller (its own IK), with
    the experiment's control rate: a task the robot cannot follow (out of
    the joint range, unreachable, a singular path) is an error naming the
    task before the first trial, not a failure of every trial."""
    scen = Scenario.load(exp.scenario)
    rate = scen.control_rate_hz or _core.robot_defaults(robot)["control_rate_hz"]
    for spec in specs:
        task = spec.build(robot)
        for cs in exp.controllers:
            try:
                ctask: Any = controller_trial(robot, spec, cs, task)[1]
                ctask.sample(robot, [0.0], 1.0 / rate)
            except ValueError as e:
                raise ValueError(f"task {spec.name!r} (controller {cs.key}): {e}") from e


class Result(dict):
    """What ``run`` returns (a dict: rows, claims, failures, trials, out), shown
    compactly: a line in a terminal, the claims' verdicts in a notebook."""

    def __repr__(self) -> str:
        verdicts = ", ".join(f"{c['better']} < {c['worse']}: {c['verdict']}" for c in self.get("claims", []))
        failed = f", {len(self['failures'])} failed trials" if self.get("failures") else ""
        return f"<experiment result in {self.get('out')}: {len(self.get('rows', []))} rows{failed}; {verdicts}>"

    def _repr_html_(self) -> str:
        import html

        def ratio(c):
            lo, hi = c["ci"]
            return "—" if math.isnan(c["ratio"]) else f"{c['ratio']:.3g} [{lo:.3g}, {hi:.3g}]"

        rows = "".join(
            f"<tr><td>{html.escape(c['better'])} &lt; {html.escape(c['worse'])}</td>"
            f"<td>{html.escape(', '.join(c['metrics']))}</td><td><b>{html.escape(c['verdict'])}</b></td>"
            f"<td>{ratio(c)}</td><td>{c['subjects']}</td></tr>"
            for c in self.get("claims", [])
        )
        return (
            f"<p>{html.escape(str(self.get('out')))}: {len(self.get('rows', []))} metric rows, "
            f"{len(self.get('failures', []))} failed trials</p><table><tr><th>claim</th><th>metrics</th>"
            f"<th>verdict</th><th>ratio [95 % interval]</th><th>subjects</th></tr>{rows}</table>"
        )


def run(exp: Experiment, out, quick: bool = False, progress=None, save_trials: bool = False) -> Result:
    """Run every trial; write metrics.csv, report.md and figures into `out`
    (with ``save_trials``, every repetition's time series too:
    ``out/trials/TASK_SUBJECT_CONTROLLER_seedS.parquet``, ``ex.load_trial`` reads them).

    ``out`` is made and tried for writing, and every task's reference is
    built, before the first trial. A trial that fails (an unstable plant, a
    refusal by the core) is recorded in failures.csv (task, subject,
    controller, reason) and the others go on: metrics.csv holds every trial
    that finished, report.md lists the failures, and the result's
    ``failures`` has them, ``trials`` the number run (the command line then
    exits with status 1)."""
    out = output_dir(out, "output folder")
    if save_trials:
        (out / "trials").mkdir(exist_ok=True)
    robot = robots.by_name(exp.robot)
    people = exp.all_subjects(quick)
    specs = [_as_run(t, quick) for t in exp.tasks]
    _preflight(exp, robot, specs)
    rows: list[tuple] = []
    samples: list[tuple] = []
    failures: list[tuple] = []
    plan = [(t, p) for t in specs for p in people]
    total = len(plan) * len(exp.controllers)
    done = 0
    try:
        for spec, (sid, subject, own) in plan:
            task = spec.build(robot)
            base = trial_scenario(exp.scenario, spec, robot, task)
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
                    try:
                        cspec, ctask, active_args = controller_trial(robot, spec, cs, task)
                        per_rep = []
                        for rep in range(reps):
                            trial = simulate(
                                robot, ctl, ctask, subject=subject, scenario=scen, seed=exp.seed + rep, **active_args
                            )
                            if not (np.all(np.isfinite(trial.q)) and np.all(np.isfinite(trial.tau))):
                                raise FloatingPointError(f"repetition {rep}: the state or the torque is not finite")
                            if save_trials:
                                stem = f"{tname}_{sid}_{cs.key}_seed{exp.seed + rep}".replace(":", "_")
                                trial.save(out / "trials" / f"{stem}.parquet")
                            per_rep.append(metrics.trial_metrics(exp, cspec, ctask, trial, robot))
                    except TRIAL_FAILURES as e:
                        failures.append((exp.name, tname, sid, cs.key, f"{type(e).__name__}: {e}"))
                    else:
                        results[cs.key] = trial  # the last repetition is the one drawn
                        for k, (joint, metric, _) in enumerate(per_rep[0]):
                            value = float(np.mean([r[k][2] for r in per_rep]))
                            rows.append((exp.name, tname, sid, cs.key, joint, metric, value))
                            for rep, r in enumerate(per_rep):
                                samples.append((exp.name, tname, sid, cs.key, joint, metric, exp.seed + rep, r[k][2]))
                        if exp.path_spread is not None:
                            hand = metrics.pam4_hand(trial.q, exp.path_spread.l1, exp.path_spread.l2)
                            desired = metrics.pam4_hand(trial.q_des, exp.path_spread.l1, exp.path_spread.l2)
                            paths.setdefault(cs.key, {})[var.name] = hand
                            error = float(np.linalg.norm(hand - desired, axis=1).mean())
                            rows.append((exp.name, tname, sid, cs.key, "all", "path_error_m", error))
                            samples.append(
                                (exp.name, tname, sid, cs.key, "all", "path_error_m", exp.seed + reps - 1, error)
                            )
                    done += 1
                    if progress:
                        progress(done, total * len(variants), f"{tname} {sid} {cs.key}")
                if results and own:  # figures of the file's subjects; the sample drawn around them is in the numbers
                    figure(out / f"{exp.name}_{tname.replace(':', '_')}_{sid}.png", exp, spec, sid, results)
            if exp.path_spread is not None:
                # The spread across the variants: only for a controller that finished on every one.
                complete = {k: v for k, v in paths.items() if len(v) == len(variants)}
                for ctl_key, by_variant in complete.items():
                    spread = metrics.path_spread(list(by_variant.values()))
                    rows.append((exp.name, spec.name, sid, ctl_key, "all", "path_spread_m", spread))
                    last = exp.seed + (1 if quick else exp.repetitions) - 1  # the paths are the last repetition's
                    samples.append((exp.name, spec.name, sid, ctl_key, "all", "path_spread_m", last, spread))
                if complete and own:
                    path_figure(out / f"{exp.name}_{spec.name}_{sid}_paths.png", exp, spec, sid, complete)
    finally:  # what finished is kept, whatever stopped the run
        with open(out / "metrics.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(METRIC_COLUMNS)
            w.writerows([*r, metrics.measured_on(r[5], exp.measure)] for r in rows)
        with open(out / "samples.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(SAMPLE_COLUMNS)
            w.writerows(samples)
        with open(out / "failures.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(FAILURE_COLUMNS)
            w.writerows(failures)
    rendered = report(exp, rows, samples, people, quick, failures)
    (out / "report.md").write_text(rendered["text"])
    with open(out / "verdicts.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(VERDICT_COLUMNS)
        w.writerows([exp.name, *v] for v in rendered["verdicts"])
    trials = total * max(1, len(exp.variants))
    return Result(rows=rows, claims=rendered["claims"], failures=failures, trials=trials, out=str(out))


def rejudge(exp: Experiment, out, quick: bool = False) -> Result:
    """report.md and verdicts.csv again from a finished run's metrics.csv,
    samples.csv and failures.csv in ``out`` (no trial is run): for a change
    in how claims are judged. The result is :func:`run`'s, without ``trials``."""
    import pathlib

    out = pathlib.Path(out)

    def table(name):
        with open(out / name, newline="") as f:
            return list(csv.reader(f))[1:]

    rows = [(*r[:6], float(r[6])) for r in table("metrics.csv")]
    samples = [(*r[:6], int(r[6]), float(r[7])) for r in table("samples.csv")]
    failures = [tuple(r) for r in table("failures.csv")]
    rendered = report(exp, rows, samples, exp.all_subjects(quick), quick, failures)
    (out / "report.md").write_text(rendered["text"])
    with open(out / "verdicts.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(VERDICT_COLUMNS)
        w.writerows([exp.name, *v] for v in rendered["verdicts"])
    return Result(rows=rows, claims=rendered["claims"], failures=failures, out=str(out))
