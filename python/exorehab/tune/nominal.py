"""Tuning on the nominal model (``exorehab tune NAME --nominal EXPERIMENT``).

Document 000's baseline is an "optimal" backstepping SMC whose gains were
optimised offline (errata 000): what a designer can simulate before a person
wears the robot. This study does that for any controller with a search
space: Optuna's seeded TPE sampler over the controller's declared space
(the registry's, as ``exorehab tune``), on the robot alone as built — its
springs, cables, sensors and actuator limits — with no subject and no
perturbation, minimising ‖e‖_RMS (rad, measured angle) + 0.002·mean|Δτ|
(N·m per sample, penalising chattering) over the experiment's first task.
A run that fails costs ``FAILED``. The study is reproducible from its seed.
"""

from __future__ import annotations

import pathlib

import numpy as np

from exorehab import controllers, metrics, robots
from exorehab.simulation import simulate
from exorehab.tune.study import _toml

__all__ = ["objective", "optimise", "write", "FAILED"]

FAILED = 1e3  # an unstable or failed trial: far above any working law's objective


def objective(exp, name: str, params: dict, duration: float | None = None) -> float:
    """The nominal-model objective of controller ``name`` with ``params`` on
    the experiment's first task (optionally shortened to ``duration`` s)."""
    robot = robots.by_name(exp.robot)
    spec = exp.tasks[0]
    if duration is not None:
        spec = spec.model_copy(update={"duration_s": duration})
    task = spec.build(robot)
    scen = {**exp.scenario, "perturbation": 0.0}
    try:
        trial = simulate(robot, controllers.by_name(name, **params), task, scenario=scen, seed=exp.seed)
    except ValueError:
        return FAILED
    e = trial.q_des - trial.q_meas
    return float(metrics.rms_error_norm(e) + 0.002 * np.mean(np.abs(np.diff(trial.tau, axis=0))))


def optimise(exp, name: str, trials: int = 60, seed: int = 0, duration: float | None = None, progress=None) -> dict:
    """The study: best gains (4 significant digits), objective, trials and seed."""
    import optuna

    space = controllers.search_space(name)
    if not space:
        raise ValueError(f"controller {name!r} declares no search space")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="minimize", sampler=optuna.samplers.TPESampler(seed=seed))

    def run(tr):
        p = {k: tr.suggest_float(k, lo, hi, log=True) for k, (lo, hi) in space.items()}
        value = objective(exp, name, p, duration)
        if progress:
            progress(tr.number + 1, trials, value)
        return value

    study.optimize(run, n_trials=trials)
    best = {k: float(f"{v:.4g}") for k, v in study.best_params.items()}
    return {
        "controller": name,
        "robot": exp.robot,
        "experiment": exp.name,
        "task": exp.tasks[0].name,
        "params": best,
        "objective": float(study.best_value),
        "trials": trials,
        "seed": seed,
    }


def write(result: dict, path) -> pathlib.Path:
    """The tuned gains as a controller entry (``from = FILE`` in experiment and suite files)."""
    r = result
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    params = ", ".join(f'"{k}" = {_toml(v)}' for k, v in r["params"].items())
    text = (
        f"# Tuned by `exorehab tune {r['controller']} --nominal <{r['experiment']}> --trials {r['trials']} "
        f"--seed {r['seed']}`\n"
        "[[controllers]]\n"
        f'name = "{r["controller"]}"\n'
        f'label = "{r["controller"]}-nominal"\n'
        f"params = {{ {params} }}\n"
        f'provenance = "Optuna TPE, seed {r["seed"]}, {r["trials"]} trials on the nominal {r["robot"]} '
        f'(no subject, no perturbation), task {r["task"]} of {r["experiment"]}: objective {r["objective"]:.4g}"\n'
        "\n[tuning]\n" + "".join(f"{k} = {_toml(v)}\n" for k, v in r.items() if k != "params")
    )
    path.write_text(text)
    return path
