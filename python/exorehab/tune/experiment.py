"""The one tuning rule of the documents' comparisons
(``exorehab tune KEY|all --experiment FILE``).

Every controller an experiment compares gets the same procedure and budget,
so that no baseline is weaker than its rival for want of tuning:

- **Space**: the controller's declared search space (the registry's, as
  ``exorehab tune``: a few scalar gains, log-uniform); gains outside it stay
  at the file's values (structure, e.g. NABSMC's node count).
- **Subjects**: ``train`` healthy subjects drawn around the file's own
  (``experiments.sample_around``, ids T000…, from a seed of their own): never
  the document's subjects nor the sample its verdicts are judged on.
- **Objective**: the mean over those subjects and the file's tasks (full
  length, the file's scenario, plant and seed) of the leaderboard's ranking
  metric — ‖e‖_RMS (rad) of the measured joint angles on a joint-space task,
  the handle's true Cartesian error (m) on a Cartesian path; a trial that
  fails (or gives no finite error) costs ``FAILED``, a poor one its error;
  plus ``SATURATION_PENALTY`` × the share of samples beyond
  ``MAX_SATURATED_SHARE`` on which a joint's applied torque sits at its limit
  (≥ 99 %, ``metrics.saturated_share``). Error alone chose gains that held
  ETS-MARSE's shoulder at its 53 N·m limits throughout: bang-bang control,
  which wins on error and which nobody would run on a patient. A working law
  touches its limits in transients (a step's first samples), not as its
  regime; the term is graded so the search is not blind where every
  candidate touches a limit.
- **Optimiser and budget**: Optuna's TPE, seeded, ``trials`` evaluations,
  the first of them the file's own gains (so no controller ends weaker than
  its source made it).

The result is a tuned-gains file (a controller entry and its ``[tuning]``
study) that experiment files take by reference (``from = "…"``).
"""

from __future__ import annotations

import math
import pathlib

import numpy as np

from exorehab import controllers, metrics, robots
from exorehab.tune.study import _toml

__all__ = ["FAILED", "MAX_SATURATED_SHARE", "SATURATION_PENALTY", "TRAIN_SEED", "objective", "tune", "write"]

FAILED = 10.0  # far above any working controller's error (rad or m)
MAX_SATURATED_SHARE = 0.05  # of a trial's samples, at a torque limit, before the objective pays for it
SATURATION_PENALTY = 10.0  # objective units per unit share beyond that: 5 % more costs 0.5, a failed trial's 1/20
TRAIN_SEED = 1_000_003  # the training subjects' draw: seed + this, apart from the verdicts' sample


def training_subjects(exp, n: int, seed: int) -> list:
    import dataclasses

    from exorehab.experiments.spec import sample_around

    drawn = sample_around([s for _, s in exp.own_subjects()], n, TRAIN_SEED + seed)
    return [dataclasses.replace(p, name=f"T{i:03d}") for i, p in enumerate(drawn)]


def _scalar(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and v > 0


def _metric(spec) -> str:
    return "rms_cartesian_error_m" if spec.cartesian else "rms_error"


def saturation_cost(trial, robot) -> float:
    """The objective's torque-limit term for one trial (see the module docs)."""
    share = metrics.saturated_share(trial.tau, robot.effort_limit)
    return SATURATION_PENALTY * max(0.0, share - MAX_SATURATED_SHARE)


def objective(exp, key: str, params: dict, people) -> list[float]:
    """Per (subject, task): the ranking metric of controller ``key`` with ``params``, or FAILED."""
    from exorehab.experiments.run import TRIAL_FAILURES, controller_trial, trial_scenario
    from exorehab.simulation import simulate

    robot = robots.by_name(exp.robot)
    (cs,) = [c for c in exp.controllers if c.key == key]
    cs = cs.model_copy(update={"params": params})
    out = []
    for spec in exp.tasks:
        task = spec.build(robot)
        scen = trial_scenario(exp.scenario, spec, robot, task)
        for person in people:
            try:
                cspec, ctask, active = controller_trial(robot, spec, cs, task)
                trial = simulate(
                    robot,
                    controllers.by_name(cs.name, **params),
                    ctask,
                    subject=person,
                    scenario=scen,
                    seed=exp.seed,
                    **active,
                )
                rows = {m: v for j, m, v in metrics.trial_metrics(exp, cspec, ctask, trial, robot) if j == "all"}
                value = float(rows[_metric(spec)]) + saturation_cost(trial, robot)
            except TRIAL_FAILURES:
                value = FAILED
            # The error itself, however large: a trial the leaderboard would call unstable or lost
            # still ranks by how far off it was (FAILED alone would leave the optimiser blind).
            out.append(min(value, FAILED) if math.isfinite(value) else FAILED)
    return out


def tune(exp, key: str, trials: int = 30, seed: int = 0, train: int = 3, progress=None) -> dict:
    """Tune controller ``key`` of ``exp`` by the rule above; the study as :func:`write` takes it."""
    import optuna

    keys = [c.key for c in exp.controllers]
    if key not in keys:
        raise ValueError(f"--experiment {exp.name}: no controller {key!r}; it has {keys}")
    (cs,) = [c for c in exp.controllers if c.key == key]
    space = controllers.search_space(cs.name)
    if not space:
        raise ValueError(f"controller {key!r} ({cs.name}) declares no search space: nothing to tune")
    people = training_subjects(exp, train, seed)
    held = {k: v for k, v in cs.params.items() if k not in space}
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="minimize", sampler=optuna.samplers.TPESampler(seed=seed))
    # The first trial is the file's own gains (clipped into the space): a study never leaves a
    # controller weaker than its source made it.
    start = {k: min(max(float(cs.params[k]), lo), hi) for k, (lo, hi) in space.items() if _scalar(cs.params.get(k))}
    if start:
        study.enqueue_trial(start)

    def run(tr):
        p = {**held, **{k: tr.suggest_float(k, lo, hi, log=True) for k, (lo, hi) in space.items()}}
        value = float(np.mean(objective(exp, key, p, people)))
        if progress:
            progress(tr.number + 1, trials + 1, value)
        return value

    study.optimize(run, n_trials=trials)
    best = {**held, **{k: float(f"{v:.5g}") for k, v in study.best_params.items()}}
    tuned = objective(exp, key, best, people)
    before = objective(exp, key, dict(cs.params), people)
    if progress:
        progress(trials + 1, trials + 1, float(np.mean(tuned)))
    return {
        "experiment": exp.name,
        "controller": cs.name,
        "key": key,
        "params": best,
        "previous": dict(cs.params),
        "seed": seed,
        "trials": trials,
        "metric": ", ".join(sorted({_metric(t) for t in exp.tasks})),
        "tasks": [t.name for t in exp.tasks],
        "train_subjects": [f"{p.name}: {p.sex} {p.height_m} m {p.mass_kg} kg" for p in people],
        "train_tuned": float(np.mean(tuned)),
        "train_previous": float(np.mean(before)),
        "failed_tuned": sum(v == FAILED for v in tuned),
        "failed_previous": sum(v == FAILED for v in before),
    }


def provenance(r: dict) -> str:
    unit = "m" if r["metric"].endswith("_m") else "rad"
    return (
        f"the one tuning rule (exorehab.tune.experiment): Optuna TPE, seed {r['seed']}, {r['trials']} trials over "
        f"{r['controller']}'s declared search space, on {len(r['train_subjects'])} training subjects drawn around "
        f"the document's (not the document's, not the verdicts' sample), the first trial the file's previous gains, "
        f"objective the mean {r['metric']} ({unit}) plus {SATURATION_PENALTY:g} × the share of samples beyond "
        f"{MAX_SATURATED_SHARE:.0%} at a torque limit "
        f"over task(s) {', '.join(r['tasks'])} of {r['experiment']}; every controller of the document tuned so. "
        f"Training objective {r['train_tuned']:.4g} tuned vs {r['train_previous']:.4g} with the file's previous gains"
        + (f" ({r['failed_previous']} failed)" if r["failed_previous"] else "")
    )


STUDY_FIELDS = (
    "experiment",
    "controller",
    "key",
    "seed",
    "trials",
    "metric",
    "tasks",
    "train_subjects",
    "train_tuned",
    "train_previous",
    "failed_tuned",
    "failed_previous",
    "previous",
)


def write(r: dict, path) -> pathlib.Path:
    """The tuned gains as a controller entry (``from = "…"`` in experiment files), written atomically."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    params = ", ".join(f'"{k}" = {_toml(v)}' for k, v in r["params"].items())
    label = f'label = "{r["key"]}"\n' if r["key"] != r["controller"] else ""
    text = (
        f"# Tuned by `exorehab tune {r['key']} --experiment experiments/{r['experiment']}.toml "
        f"--trials {r['trials']} --seed {r['seed']} --train {len(r['train_subjects'])}`\n"
        "[[controllers]]\n"
        f'name = "{r["controller"]}"\n{label}'
        f"params = {{ {params} }}\n"
        f"provenance = {_toml(provenance(r))}\n"
        "\n[tuning]\n" + "".join(f"{k} = {_toml(r[k])}\n" for k in STUDY_FIELDS)
    )
    tmp = path.with_suffix(".toml.tmp")
    tmp.write_text(text)
    tmp.replace(path)
    return path
