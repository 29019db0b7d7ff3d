"""Offline gain optimisation.

``optimise_obsmc``: document 000's baseline is an "optimal" backstepping SMC
whose gains were optimised offline (errata 000). We optimise C = λ, K and
the boundary layer φ with Optuna's seeded TPE sampler on the *nominal*
model — the robot alone as built (its springs, cables, sensors and actuator
limits) but with no subject and no perturbation: what a designer can
simulate before a person wears the robot — minimising
‖e‖_RMS (rad) + 0.002·mean|Δτ| (N·m per sample, penalising chattering),
over the experiment's first task. The study is reproducible from its seed.
"""

from __future__ import annotations

import numpy as np

from exorehab import controllers, metrics, robots
from exorehab.simulation import simulate

__all__ = ["optimise_obsmc", "OBSMC_SPACE"]

OBSMC_SPACE = {"c": (0.5, 30.0), "k": (0.1, 40.0), "phi": (0.01, 1.0)}


def obsmc_objective(exp, params: dict, duration: float | None = None) -> float:
    robot = robots.by_name(exp.robot)
    spec = exp.tasks[0]
    if duration is not None:
        spec = spec.model_copy(update={"duration": duration})
    task = spec.build(robot)
    scen = {**exp.scenario, "perturbation": 0.0}
    ctl = controllers.OBSMC(c=params["c"], lambda_=params["c"], k=params["k"], phi=params["phi"])
    try:
        trial = simulate(robot, ctl, task, scenario=scen, seed=exp.seed)
    except ValueError:
        return 1e3  # unstable
    e = trial.q_des - trial.q_meas
    return float(metrics.rms_error_norm(e) + 0.002 * np.mean(np.abs(np.diff(trial.tau, axis=0))))


def optimise_obsmc(exp, trials: int = 60, seed: int = 0, duration: float | None = None) -> dict:
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(seed=seed)
    study = optuna.create_study(direction="minimize", sampler=sampler)

    def objective(tr):
        p = {k: tr.suggest_float(k, lo, hi, log=True) for k, (lo, hi) in OBSMC_SPACE.items()}
        return obsmc_objective(exp, p, duration)

    study.optimize(objective, n_trials=trials)
    best = {k: round(v, 4) for k, v in study.best_params.items()}
    return {"params": best, "objective": study.best_value, "trials": trials, "seed": seed}
