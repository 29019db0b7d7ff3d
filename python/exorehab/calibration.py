"""Calibration of a robot's plant against ONE baseline's published cells
(``exorehab calibrate ROBOT``).

No document gives the plant parameters a simulation needs beyond its
equations (actuator lag, friction, sensor noise and quantisation, filters,
cable stiffness and backlash, spring balance): the robot defaults ASSUME
them (docs/simulation.md). A calibration replaces the assumption by a fit:

- **What is fitted**: the parameters in :data:`SPACES` for the robot, each
  over a range a plausible hardware could have (the reasons are beside the
  ranges); everything the document does give stays as given.
- **Against what**: the published cells of one controller per document —
  the *baseline*, never the proposed controller — named by the ``[calibration]``
  table of the experiment files on that robot (``baseline``, the ``metrics``
  that enter and, for those left out, why). Every other cell of every file
  is then a prediction.
- **Objective**: the mean over those cells of log(ours / document)², i.e.
  the mean squared log-ratio: a factor of 2 too high or too low costs the
  same. A cell that comes out non-finite costs log(10)², a failed trial the
  same for all its cells. The optimiser minimises it plus the one tuning
  rule's torque-limit term (``tune.experiment.saturation_cost``, averaged
  over the baseline's trials): a plant on which the baseline holds its
  torques at the limits matches the document's errors by bang-bang control,
  which the documents' baselines did not run (document 002's BITDE reports
  ‖τ‖_RMS ≈ 3.4 N·m against limits of 15–53 N·m). Without it, ETS-MARSE's
  fit chose compliant drives on which BITDE at the thesis's gains sat at
  a limit on 48 % of the samples.
- **Optimiser**: Optuna's TPE, seeded (``--seed``), ``--trials`` evaluations,
  the baseline at the gains its document published where the file's
  ``[calibration] baseline_params`` gives them (then the fit does not move
  with the one rule's tuning), else at the gains its file gives; the file's
  own (published) subjects, the file's seed, full-length tasks.
- **Result**: ``models/ROBOT.calibration.toml``: the fitted values as a
  partial scenario, the fit's provenance (command, date, machine, objective
  before and after) and its residuals per cell. A scenario with
  ``calibration = "calibrated"`` takes them (``Scenario.resolved``); the
  documents' experiments and the default suite do, and ``"as_published"``
  keeps the robot's ASSUMED defaults.
"""

from __future__ import annotations

import datetime
import math
import pathlib
import platform

import numpy as np
from pydantic import Field

from exorehab import resources
from exorehab.scenario import Scenario
from exorehab.schema import SafeName, Strict, load_toml

__all__ = ["SPACES", "Calibration", "load", "path_of", "objective", "calibrate", "write", "stiffest_plant"]

MODELS = resources.path("models")
FAILED_LOG = math.log(10.0)  # a cell that is not finite: as if a factor of 10 off

# (low, high, log-scale) per calibrated parameter; the dotted names are
# `Scenario` fields ("plant.x": a `PlantParameters` field).
SPACES: dict[str, dict[str, tuple[float, float, bool]]] = {
    # NUAA-7 (document 000): AC servos behind Bowden cables, potentiometers.
    "nuaa7": {
        "actuator_lag_s": (0.001, 0.02, True),  # servo torque loop: 1–20 ms (ASSUMED 5 ms)
        "position_noise_rad": (0.0002, 0.005, True),  # potentiometer + ADC noise: 0.01–0.3° (ASSUMED 0.05°)
        "plant.cable_stiffness_nm_rad": (500.0, 20000.0, True),  # Bowden cable at the joint (ASSUMED 2000)
        "plant.cable_backlash_rad": (0.0, 0.035, False),  # 0–2° (ASSUMED 0.5°)
        "plant.gravity_spring_fraction": (0.5, 1.0, False),  # "passive spring gravity balance" (ASSUMED 0.8)
        "plant.friction_scale": (0.25, 4.0, True),  # joint friction (ASSUMED from the URDF)
    },
    # PAM-4 (document 001): pneumatic muscles on cables, proportional valves.
    "pam4": {
        "actuator_lag_s": (0.02, 0.3, True),  # valve + 20 mm muscle pressure lag (ASSUMED 80 ms)
        "position_noise_rad": (0.0002, 0.005, True),  # potentiometer noise (ASSUMED 0.05°)
        "plant.muscle_cable_friction": (0.0, 0.2, False),  # cable on pulleys (ASSUMED 5 %)
        "plant.velocity_cutoff_hz": (5.0, 50.0, True),  # differentiator low-pass (ASSUMED 20 Hz)
        "plant.friction_scale": (0.25, 4.0, True),
    },
    # ETS-MARSE (document 002): brushless motors, harmonic drives, Hall sensors.
    "ets_marse": {
        "actuator_lag_s": (0.0002, 0.01, True),  # current loop + I/O latency (ASSUMED 0.5 ms)
        # Count flicker on the Hall-sensor angle (ASSUMED none): at most about half a count (a count is
        # 2π/(72·120) = 0.73 mrad on joints 1, 2). More is not a count-based sensor, and the safety
        # supervisor's jump check (velocity limit × 4 periods, 4.5 mrad on joint 2) would trip on it.
        "position_noise_rad": (1e-5, 5e-4, True),
        "plant.quantization_scale": (0.5, 4.0, True),  # Hall states per turn (ASSUMED 12 pole pairs × 6)
        "plant.velocity_cutoff_hz": (5.0, 50.0, True),  # differentiator low-pass (ASSUMED 20 Hz)
        "plant.friction_scale": (0.25, 4.0, True),  # harmonic-drive friction (ASSUMED from the URDF)
        "plant.drive_inertia_scale": (0.5, 2.0, True),  # wave generators (ASSUMED from a catalogue)
        # The harmonic drives' compliance and lost motion, which the thesis's rigid model lacks and the real
        # robot has: 0.3–3× the CSF catalogue's K2 (7.1e3 / 4.7e3 N·m/rad), lost motion 0.05–1.5 mrad (the
        # catalogue's < 1 arcmin is 0.29 mrad new; wear and the flexspline's hysteresis add to it).
        "plant.harmonic_drive_stiffness_scale": (0.3, 3.0, True),
        "plant.harmonic_drive_lost_motion_rad": (5e-5, 1.5e-3, True),
    },
}


#: The calibrated plant parameters that stiffen the plant's springs (the
#: Bowden cables, the compliant harmonic drives: a higher stiffness, less lost
#: motion, a lighter motor side) and the bound of their range that does.
STIFFENING = {
    "plant.cable_stiffness_nm_rad": "high",
    "plant.harmonic_drive_stiffness_scale": "high",
    "plant.harmonic_drive_lost_motion_rad": "low",
    "plant.drive_inertia_scale": "low",
}


def stiffest_plant(robot: str) -> dict[str, float]:
    """The plant parameters (``Scenario.plant`` fields) of the stiffest plant
    the robot's calibration space admits (:data:`STIFFENING`'s bounds of
    :data:`SPACES`); empty for a robot without such parameters. A plant
    scheme the study picks must survive it (exorehab.perf.convergence)."""
    out = {}
    for name, (lo, hi, _) in SPACES.get(robot, {}).items():
        if name in STIFFENING:
            out[name.removeprefix("plant.")] = hi if STIFFENING[name] == "high" else lo
    return out


class Residual(Strict):
    experiment: str
    task: str
    subject: str
    joint: str
    metric: str
    document: float
    as_published: float
    calibrated: float


class Fit(Strict):
    baseline: dict[str, str] = Field(description="experiment → the controller whose cells were fitted")
    command: str
    date: str
    machine: str
    seed: int
    trials: int
    objective: str
    as_published_objective: float
    calibrated_objective: float
    as_published_saturation_cost: float | None = Field(
        default=None, description="the baseline's mean torque-limit term (tune.experiment.saturation_cost)"
    )
    calibrated_saturation_cost: float | None = None
    excluded: dict[str, str] = {}
    residuals: list[Residual] = []


class Calibration(Strict):
    """A calibration file: the robot, the fitted values (a partial scenario) and the fit."""

    robot: SafeName
    scenario: Scenario
    fit: Fit


def path_of(robot: str) -> pathlib.Path:
    return MODELS / f"{robot}.calibration.toml"


_CACHE: dict[str, tuple[float, Calibration]] = {}


def load(robot: str) -> Calibration:
    """The robot's calibration file (read again when it changes on disk)."""
    path = path_of(robot)
    if not path.is_file():
        raise ValueError(
            f"calibration = 'calibrated': robot {robot!r} has no calibration file ({path}); "
            f"make one with `exorehab calibrate {robot}` or use calibration = 'as_published'"
        )
    mtime = path.stat().st_mtime
    hit = _CACHE.get(robot)
    if hit is None or hit[0] != mtime:
        cal = load_toml(Calibration, path, "calibration")
        if cal.robot != robot:
            raise ValueError(f"{path}: robot {cal.robot!r}, expected {robot!r}")
        _CACHE[robot] = hit = (mtime, cal)
    return hit[1]


def _scenario_with(values: dict[str, float]) -> dict:
    out: dict = {}
    for k, v in values.items():
        if k.startswith("plant."):
            out.setdefault("plant", {})[k.removeprefix("plant.")] = v
        else:
            out[k] = v
    return out


def _experiments_of(robot: str, folder: pathlib.Path):
    from exorehab import experiments

    out = []
    for path in sorted(folder.glob("*.toml")):
        exp = experiments.load(path)
        if exp.robot == robot and exp.calibration is not None:
            out.append((path, exp))
    if not out:
        raise ValueError(f"no experiment file in {folder} has a [calibration] table for robot {robot!r}")
    return out


def cells(exp, scenario: dict, saturation: list[float] | None = None) -> list[tuple[tuple, float, float]]:
    """((task, subject, joint, metric), document, ours) of the baseline's
    published cells in ``exp`` with the plant ``scenario`` merged into the
    file's (full-length tasks, the file's subjects and seed); each trial's
    torque-limit cost (``tune.experiment.saturation_cost``) is appended to
    ``saturation`` when it is given."""
    from exorehab import controllers, metrics, robots
    from exorehab.experiments.run import TRIAL_FAILURES, controller_trial, trial_scenario
    from exorehab.simulation import simulate
    from exorehab.tune.experiment import FAILED, saturation_cost

    cal = exp.calibration
    wanted = [p for p in exp.published if cal.fitted(p)]
    robot = robots.by_name(exp.robot)
    (cs,) = [c for c in exp.controllers if c.key == cal.baseline]
    people = dict(exp.own_subjects())
    base = {**exp.scenario, **scenario, "calibration": "as_published"}
    if "plant" in exp.scenario or "plant" in scenario:
        base["plant"] = {**exp.scenario.get("plant", {}), **scenario.get("plant", {})}
    ours: dict[tuple, float] = {}
    for spec in exp.tasks:
        if not any(p.task == spec.name for p in wanted):
            continue
        task = spec.build(robot)
        scen = trial_scenario(base, spec, robot, task)
        for sid in sorted({p.subject for p in wanted if p.task == spec.name}):
            try:
                cspec, ctask, active = controller_trial(robot, spec, cs, task)
                trial = simulate(
                    robot,
                    controllers.by_name(cs.name, **{**cs.params, **cal.baseline_params}),
                    ctask,
                    subject=people[sid],
                    scenario=scen,
                    seed=exp.seed,
                    **active,
                )
                for joint, metric, v in metrics.trial_metrics(exp, cspec, ctask, trial, robot):
                    ours[(spec.name, sid, joint, metric)] = v
                if saturation is not None:
                    saturation.append(saturation_cost(trial, robot))
            except TRIAL_FAILURES:
                if saturation is not None:
                    saturation.append(FAILED)
    return [
        ((p.task, p.subject, p.joint, p.metric), p.value, ours.get((p.task, p.subject, p.joint, p.metric), math.nan))
        for p in wanted
    ]


def objective(found: list[tuple[tuple, float, float]]) -> float:
    """Mean squared log-ratio ours / document; a non-finite or non-positive cell costs log(10)²."""
    logs = [
        math.log(ours / doc) if math.isfinite(ours) and ours > 0 and doc > 0 else FAILED_LOG for _, doc, ours in found
    ]
    return float(np.mean(np.square(logs)))


def calibrate(robot: str, trials: int = 40, seed: int = 0, folder=None, progress=None) -> dict:
    """Fit the robot's :data:`SPACES` entry; the result as :func:`write` takes it."""
    import optuna

    if robot not in SPACES:
        raise ValueError(f"robot {robot!r}: no calibration space; calibrated robots: {sorted(SPACES)}")
    files = _experiments_of(robot, pathlib.Path(folder) if folder else MODELS.parent / "experiments")
    space = SPACES[robot]
    from exorehab import controllers

    for path, exp in files:  # the baseline's published gains are checked before any trial runs
        (cs,) = [c for c in exp.controllers if c.key == exp.calibration.baseline]
        try:
            controllers.by_name(cs.name, **{**cs.params, **exp.calibration.baseline_params})
        except (TypeError, ValueError) as e:
            raise ValueError(f"{path}: [calibration] baseline_params: {e}") from None

    def evaluate(values: dict) -> tuple[float, list, float]:
        shares: list[float] = []
        found = [(path, c) for path, exp in files for c in cells(exp, _scenario_with(values), shares)]
        return objective([c for _, c in found]), found, float(np.mean(shares)) if shares else 0.0

    start, start_cells, start_sat = evaluate({})
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="minimize", sampler=optuna.samplers.TPESampler(seed=seed))

    def run(tr):
        values = {k: tr.suggest_float(k, lo, hi, log=log) for k, (lo, hi, log) in space.items()}
        fit, _, sat = evaluate(values)
        value = fit + sat
        if progress:
            progress(tr.number + 1, trials, value)
        return value

    study.optimize(run, n_trials=trials)
    best = {k: float(f"{v:.4g}") for k, v in study.best_params.items()}
    end, end_cells, end_sat = evaluate(best)
    residuals = [
        Residual(
            experiment=files[[p for p, _ in files].index(path)][1].name,
            task=key[0],
            subject=key[1],
            joint=key[2],
            metric=key[3],
            document=doc,
            as_published=before[2],
            calibrated=ours,
        )
        for (path, (key, doc, ours)), (_, before) in zip(end_cells, start_cells, strict=True)
    ]
    fit = Fit(
        baseline={exp.name: exp.calibration.baseline for _, exp in files},
        command=f"exorehab calibrate {robot} --trials {trials} --seed {seed}",
        date=datetime.date.today().isoformat(),
        machine=f"{platform.node() or 'unknown'} ({platform.machine()}, {platform.system()})",
        seed=seed,
        trials=trials,
        objective="mean over the baseline's published cells of log(ours / document)^2; minimised plus the "
        "baseline's mean torque-limit term (saturation_cost)",
        as_published_objective=start,
        calibrated_objective=end,
        as_published_saturation_cost=start_sat,
        calibrated_saturation_cost=end_sat,
        excluded={exp.name: exp.calibration.excluded for _, exp in files if exp.calibration.excluded},
        residuals=residuals,
    )
    return {"robot": robot, "values": best, "fit": fit}


def _toml(v) -> str:
    from exorehab.tune.study import _toml as value

    return value(v)


def write(result: dict, path=None) -> pathlib.Path:
    """The calibration file, written atomically (a temporary file renamed over it)."""
    robot, values, fit = result["robot"], result["values"], result["fit"]
    path = pathlib.Path(path) if path else path_of(robot)
    scen = _scenario_with(values)
    lines = [
        f"# Calibration of {robot}'s plant, generated by `{fit.command}` on {fit.date}, {fit.machine}.",
        "# Fitted against one baseline's published cells per experiment file (see [fit]); every other",
        "# cell of the documents is a prediction. See exorehab/calibration.py and docs/experiments.md.",
        f'robot = "{robot}"',
        "",
        "[scenario]",
    ]
    lines += [f"{k} = {_toml(v)}" for k, v in scen.items() if k != "plant"]
    lines += ["", "[scenario.plant]"] + [f"{k} = {_toml(v)}" for k, v in scen.get("plant", {}).items()]
    lines += ["", "[fit]"]
    for k in ("command", "date", "machine", "seed", "trials", "objective"):
        lines.append(f"{k} = {_toml(getattr(fit, k))}")
    lines.append(f"as_published_objective = {fit.as_published_objective!r}")
    lines.append(f"calibrated_objective = {fit.calibrated_objective!r}")
    for k in ("as_published_saturation_cost", "calibrated_saturation_cost"):
        if getattr(fit, k) is not None:
            lines.append(f"{k} = {getattr(fit, k)!r}")
    lines.append(f"baseline = {_toml(fit.baseline)}")
    if fit.excluded:
        lines.append(f"excluded = {_toml(fit.excluded)}")
    for r in fit.residuals:
        lines += ["", "[[fit.residuals]]"] + [f"{k} = {_toml(v)}" for k, v in r.model_dump().items()]
    tmp = path.with_suffix(".toml.tmp")
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(path)
    load_toml(Calibration, path, "calibration")  # what was written reads back
    return path
