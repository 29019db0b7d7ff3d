"""Gain tuning that generalises: Optuna on a training population, judged on a
disjoint test population (``exorehab tune CONTROLLER --robot R --task T``).

The search space of each controller is a few scalar gains (a per-joint gain
is tuned as one value broadcast to every joint — a handful of dimensions is
what a few dozen trials can search), log-uniform over the ranges below
(ASSUMED: an order of magnitude or more around the documents' and the
library's defaults). The objective is the mean ‖e‖_RMS (rad) over the
training patients; a run that fails or ends unstable costs 10 rad. The
study's sampler (TPE) is seeded, so a study is reproducible from its seed.
The tuned gains are written as a controller entry (TOML) that experiment
and suite files can paste, with the training and test scores of the tuned
and of the default gains in its provenance.
"""

from __future__ import annotations

import math
import pathlib

import numpy as np

from exorehab import controllers
from exorehab import suite as S

__all__ = ["SPACES", "tune", "evaluate"]

# Scalar gains per controller (experiment-file names): (low, high), log-uniform.
SPACES: dict[str, dict[str, tuple[float, float]]] = {
    "CTC": {"kp": (10.0, 4000.0), "kd": (2.0, 150.0)},
    "PDGravity": {"kp": (5.0, 3000.0), "kd": (0.5, 100.0)},
    "PID": {"kp": (5.0, 2000.0), "ki": (0.1, 5000.0), "kd": (0.5, 100.0)},
    "SMCExp": {"lambda": (1.0, 60.0), "q": (1.0, 60.0), "k": (0.1, 50.0), "phi": (0.005, 1.0)},
    "OBSMC": {"c": (0.5, 30.0), "lambda": (0.5, 30.0), "k": (1.0, 100.0), "phi": (0.01, 2.0)},
    "NABSMC": {"c": (0.5, 30.0), "lambda": (0.5, 30.0), "k": (1.0, 100.0), "eta": (0.1, 50.0), "f": (1.0, 1000.0)},
    "FSMC": {"lambda": (1.0, 30.0), "kr": (1.0, 100.0), "s_scale": (0.05, 5.0)},
    "AFSMC": {"lambda": (1.0, 30.0), "kr": (1.0, 100.0), "s_scale": (0.05, 5.0), "e_scale": (0.01, 1.0)},
    "BFO": {"k1": (2.0, 40.0), "k2": (10.0, 300.0)},
    "AGSOSMC-TDE": {"lambda": (5.0, 80.0), "phi": (2.0, 40.0), "beta": (0.5, 20.0)},
    "ABTDE": {"k1": (2.0, 40.0), "k2": (5.0, 300.0), "k3": (0.001, 0.5)},
    "BITDE-R": {"k1": (2.0, 40.0), "k2": (5.0, 200.0), "k3": (0.001, 0.1)},
    "BITDE": {"k1": (2.0, 40.0), "k2": (5.0, 200.0)},
    "SlotineLi": {"lambda": (2.0, 40.0), "gamma": (0.001, 0.2)},
}

FAILED = 10.0


def _entry_and_task(suite: S.Suite, robot: str, task: str):
    for e in suite.entries:
        if e.robot == robot:
            for t in e.tasks:
                if t.name == task:
                    return e, t
            raise ValueError(f"task {task!r} is not in the suite's {robot} entry; it has {[t.name for t in e.tasks]}")
    raise ValueError(f"robot {robot!r} is not in the suite; it has {[e.robot for e in suite.entries]}")


def evaluate(suite: S.Suite, robot: str, task: str, name: str, params: dict, people, seed: int) -> float:
    """Mean ‖e‖_RMS over ``people`` (failed or unstable runs cost FAILED rad each)."""
    entry, spec = _entry_and_task(suite, robot, task)
    c = S.SuiteController(name=name, params=params)
    scores = []
    for person in people:
        run = S.make_run(suite, entry, spec, person, c, scenario="tune")
        run["seed"] ^= seed
        _, rows, reason = S.execute(run)
        values = {m: v for j, m, v in rows if j == "all"}
        bad = reason or values.get("unstable", 0.0) > 0 or not math.isfinite(values.get("rms_error", math.nan))
        scores.append(FAILED if bad else values["rms_error"])
    return float(np.mean(scores))


def tune(
    suite: S.Suite,
    name: str,
    robot: str,
    task: str,
    trials: int = 30,
    seed: int = 0,
    train: int = 4,
    test: int = 8,
    progress=None,
    baseline: dict | None = None,
) -> dict:
    """Tune controller ``name`` on ``train`` patients; score tuned and baseline gains on ``test`` others.

    ``baseline``: the gains to compare with (default: the library's defaults,
    i.e. the thesis's for document 002; pass an experiment file's gains for
    the controllers whose published gains are not the defaults)."""
    import optuna

    if name not in SPACES:
        raise ValueError(f"no search space for controller {name!r}; tunable: {sorted(SPACES)}")
    controllers.by_name(name)  # an unknown name fails here, before any simulation
    people = S.population(suite.population.model_copy(update={"size": train + test}), suite.seed + 7919 * (seed + 1))
    train_people, test_people = people[:train], people[train:]
    space = SPACES[name]
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="minimize", sampler=optuna.samplers.TPESampler(seed=seed))

    def objective(trial):
        params = {k: trial.suggest_float(k, lo, hi, log=True) for k, (lo, hi) in space.items()}
        score = evaluate(suite, robot, task, name, params, train_people, seed)
        if progress:
            progress(trial.number + 1, trials, score)
        return score

    study.optimize(objective, n_trials=trials)
    best = {k: float(f"{v:.5g}") for k, v in study.best_params.items()}
    result = {
        "controller": name,
        "robot": robot,
        "task": task,
        "seed": seed,
        "trials": trials,
        "params": best,
        "best_trial": float(study.best_value),
        "train_tuned": evaluate(suite, robot, task, name, best, train_people, seed),
        "train_default": evaluate(suite, robot, task, name, baseline or {}, train_people, seed),
        "test_tuned": evaluate(suite, robot, task, name, best, test_people, seed),
        "test_default": evaluate(suite, robot, task, name, baseline or {}, test_people, seed),
        "baseline": dict(baseline or {}),
        "train_subjects": [p.name for p in train_people],
        "test_subjects": [p.name for p in test_people],
    }
    return result


def write(result: dict, path) -> pathlib.Path:
    """The tuned gains as a controller entry for experiment and suite files."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    params = ", ".join(f'"{k}" = {v!r}' for k, v in result["params"].items())
    r = result
    text = (
        f"# Tuned by `exorehab tune {r['controller']} --robot {r['robot']} --task {r['task']} "
        f"--trials {r['trials']} --seed {r['seed']}`\n"
        "[[controllers]]\n"
        f'name = "{r["controller"]}"\n'
        f'label = "{r["controller"]}-tuned"\n'
        f"params = {{ {params} }}\n"
        f'provenance = "Optuna TPE, seed {r["seed"]}, {r["trials"]} trials on {len(r["train_subjects"])} training '
        f"patients; mean RMS error (rad) on {len(r['test_subjects'])} disjoint test patients: tuned "
        f"{r['test_tuned']:.4g}, {'baseline' if r.get('baseline') else 'defaults'} {r['test_default']:.4g} "
        f"(training: {r['train_tuned']:.4g} vs "
        f'{r["train_default"]:.4g})"\n'
    )
    if r.get("baseline"):
        base = ", ".join(f"{k} = {v!r}" for k, v in r["baseline"].items())
        text = text.replace(
            "[[controllers]]", f"# Baseline gains (compared on the test patients): {base}\n[[controllers]]", 1
        )
    path.write_text(text)
    return path


def baseline_from(path, name: str) -> dict:
    """The gains of controller ``name`` in an experiment or suite file (its first entry of that name)."""
    import tomllib

    data = tomllib.loads(pathlib.Path(path).read_text())
    entries = list(data.get("controllers", []))
    for e in data.get("entries", []):
        entries += e.get("controllers", [])
    for c in entries:
        if c.get("name") == name and not c.get("label", "").endswith("-tuned"):
            return dict(c.get("params", {}))
    raise ValueError(f"{path}: no controller named {name!r}")
