"""Gain tuning that generalises: Optuna on a training population, judged on a
disjoint test population (``exorehab tune CONTROLLER --robot R --task T``).

The search space of each controller is a few scalar gains (a per-joint gain
is tuned as one value broadcast to every joint — a handful of dimensions is
what a few dozen trials can search), log-uniform over the ranges each
controller declares (ASSUMED: an order of magnitude or more around the
documents' and the library's defaults; the visual laws' kf is searched too —
the thesis's value drives the estimate singular with a 30 Hz camera,
experiments/brahmi2019_table6_4.toml). The objective is the leaderboard's ranking metric
(``suite.ranking_metric``: ‖e‖_RMS in rad for a joint-space task, the
handle's true Cartesian error in m for a Cartesian path), averaged over the
training patients; a run that fails or ends unstable costs 10. The
study's sampler (TPE) is seeded, so a study is reproducible from its seed.
The tuned gains are written as a controller entry (TOML) that experiment
and suite files can paste, with the training and test scores of the tuned
and of the default gains in its provenance.
"""

from __future__ import annotations

import math
import pathlib

import numpy as np

from exorehab import bench as S
from exorehab import controllers, subjects

__all__ = ["SPACES", "tune", "evaluate", "scores", "split", "score_study", "rescore"]

# Each controller's search space, from its registry declaration (the
# `search` of each parameter, crates/core/src/control): {name: {param: (low, high)}}.
SPACES: dict[str, dict[str, tuple[float, float]]] = {
    name: space for name in controllers.names() if (space := controllers.search_space(name))
}

FAILED = 10.0


def _entry_and_task(suite: S.Suite, robot: str, task: str):
    entry = suite.entry(robot)
    for t in entry.tasks:
        if t.name == task:
            return entry, t
    raise ValueError(f"task {task!r} is not in the suite's {robot} entry; it has {[t.name for t in entry.tasks]}")


def _scenario_of(entry: S.Entry, spec: S.SuiteTask, scenario: str | None) -> str:
    """The named scenario to tune in: the one given, else the task's first."""
    allowed = entry.scenarios_of(spec)
    if scenario is None:
        return allowed[0]
    if scenario not in allowed:
        raise ValueError(f"task {spec.name!r} does not run in scenario {scenario!r}; it runs in {allowed}")
    return scenario


def scores(
    suite: S.Suite, robot: str, task: str, name: str, params: dict, people, seed: int, scenario: str | None = None
) -> list[float]:
    """Per person, the tracking error — the leaderboard's ranking metric for
    the task (``suite.ranking_metric``) — or FAILED for a failed or unstable run."""
    entry, spec = _entry_and_task(suite, robot, task)
    scenario = _scenario_of(entry, spec, scenario)
    # Tuning runs are keyed "tune" (seeds apart from the bench's); "tune:NAME" in a named scenario.
    tag = "tune" if scenario == "default" else f"tune:{scenario}"
    ranked = S.ranking_metric(spec)
    c = S.SuiteController(name=name, params=params)
    out = []
    for person in people:
        run = S.make_run(suite, entry, spec, person, c, scenario=scenario, tag=tag)
        run["seed"] ^= seed
        _, rows, reason = S.execute(run)
        values = {m: v for j, m, v in rows if j == "all"}
        bad = reason or values.get("unstable", 0.0) > 0 or not math.isfinite(values.get(ranked, math.nan))
        out.append(FAILED if bad else values[ranked])
    return out


def evaluate(
    suite: S.Suite, robot: str, task: str, name: str, params: dict, people, seed: int, scenario: str | None = None
) -> float:
    """Mean of :func:`scores` over ``people``."""
    return float(np.mean(scores(suite, robot, task, name, params, people, seed, scenario)))


def split(people: list, train: int) -> tuple[list, list]:
    """A stratified split: people ordered by impairment (spasticity grade,
    then tremor amplitude), the training ones evenly spaced along that order
    — so a few training patients still span mild to severe, and the test
    patients are the others, from the same distribution."""

    def severity(p):
        grade = subjects.ASHWORTH[p.spasticity][0] if p.spasticity else 0.0
        return (grade, p.tremor.amplitude if p.tremor else 0.0, p.name)

    ordered = sorted(people, key=severity)
    n = len(ordered)
    picks = {min(n - 1, int((i + 0.5) * n / train)) for i in range(train)}
    return [p for i, p in enumerate(ordered) if i in picks], [p for i, p in enumerate(ordered) if i not in picks]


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
    scenario: str | None = None,
) -> dict:
    """Tune controller ``name`` on ``train`` patients; score tuned and baseline gains on ``test`` others.

    ``baseline``: the gains to compare with (default: the library's defaults,
    i.e. the thesis's for document 002; pass an experiment file's gains for
    the controllers whose published gains are not the defaults).
    ``scenario``: one of the robot entry's named scenarios (default: the
    task's first)."""
    import optuna

    if name not in SPACES:
        raise ValueError(f"no search space for controller {name!r}; tunable: {sorted(SPACES)}")
    controllers.by_name(name)  # an unknown name fails here, before any simulation
    entry, spec = _entry_and_task(suite, robot, task)
    scenario = _scenario_of(entry, spec, scenario)
    train_people, test_people = split(_people(suite, train + test, seed), train)
    space = SPACES[name]
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="minimize", sampler=optuna.samplers.TPESampler(seed=seed))

    # Gains outside the search space stay at the baseline's values.
    held = {k: v for k, v in (baseline or {}).items() if k not in space}

    def objective(trial):
        params = {**held, **{k: trial.suggest_float(k, lo, hi, log=True) for k, (lo, hi) in space.items()}}
        score = evaluate(suite, robot, task, name, params, train_people, seed, scenario)
        if progress:
            progress(trial.number + 1, trials + 4, score)
        return score

    study.optimize(objective, n_trials=trials)
    best = {**held, **{k: float(f"{v:.5g}") for k, v in study.best_params.items()}}
    result = {
        "controller": name,
        "robot": robot,
        "task": task,
        "scenario": scenario,
        "metric": S.ranking_metric(spec),
        "seed": seed,
        "trials": trials,
        "params": best,
        "best_trial": float(study.best_value),
        "baseline": dict(baseline or {}),
        "train_subjects": [p.name for p in train_people],
        "test_subjects": [p.name for p in test_people],
    }
    # The last four steps of the progress: tuned and baseline gains on the training and test patients.
    step = (lambda k, score: progress(trials + k, trials + 4, score)) if progress else None
    return result | score_study(suite, result, step)


def score_study(suite: S.Suite, study: dict, progress=None) -> dict:
    """The tuned and the baseline gains of ``study`` scored per patient on
    its training and test patients: ``{part}_scores_{tuned|default}`` (lists),
    their means ``{part}_{tuned|default}`` and failure counts. ``progress(k,
    mean)`` is called after each of the four groups."""
    people = {
        p.name: p for p in _people(suite, len(study["train_subjects"]) + len(study["test_subjects"]), study["seed"])
    }
    out: dict[str, object] = {}
    groups = [(part, which) for part in ("train", "test") for which in ("tuned", "default")]
    for k, (part, which) in enumerate(groups, 1):
        gains = study["params"] if which == "tuned" else study.get("baseline") or {}
        group = [people[n] for n in study[f"{part}_subjects"]]
        got = scores(
            suite, study["robot"], study["task"], study["controller"], gains, group, study["seed"], study["scenario"]
        )
        out[f"{part}_scores_{which}"] = got
        out[f"{part}_{which}"] = float(np.mean(got))
        out[f"{part}_failed_{which}"] = sum(v == FAILED for v in got)
        if progress:
            progress(k, out[f"{part}_{which}"])
    return out


def rescore(suite: S.Suite, path) -> dict:
    """Score a tuned-gains file again (with this build): its gains and its
    baseline on its own training and test patients; rewrites the file and
    returns the study. Same build, same scores: a study is reproducible."""
    from exorehab.schema import read_toml

    data = read_toml(path, "tuned-gains")
    if not isinstance(data.get("tuning"), dict) or not data.get("controllers"):
        raise ValueError(f"{path}: not a tuned-gains file (no [tuning] table or [[controllers]] entry)")
    study = dict(data["tuning"])
    study["params"] = dict(data["controllers"][0]["params"])
    if "baseline" not in study:
        source = study.get("baseline_source", "library defaults")
        study["baseline"] = {} if source == "library defaults" else baseline_from(source, study["controller"])
    study |= score_study(suite, study)
    write(study, path)
    return study


def _people(suite: S.Suite, size: int, seed: int) -> list:
    """A study's patients: the suite's distributions, drawn with the study's seed."""
    return S.population(suite.population.model_copy(update={"size": size}), suite.seed + 7919 * (seed + 1))


def score_text(scores) -> str:
    """The mean of the runs that did not fail, and how many failed: a failure
    costs FAILED in the objective, but FAILED is no tracking error."""
    ok = [s for s in scores if s != FAILED]
    failed = len(scores) - len(ok)
    if not ok:
        return f"failed on all {len(scores)}"
    mean = f"{float(np.mean(ok)):.4g}"
    return mean if not failed else f"{mean} ({failed} of {len(scores)} failed)"


def provenance(r: dict, unit: str) -> str:
    """A tuned entry's provenance line: the study and its test and training scores."""
    compared = "baseline" if r.get("baseline") else "defaults"
    return (
        f"Optuna TPE, seed {r['seed']}, {r['trials']} trials on {len(r['train_subjects'])} training patients; "
        f"mean {r.get('metric', 'rms_error')} ({unit}) on {len(r['test_subjects'])} disjoint test patients: "
        f"tuned {score_text(r['test_scores_tuned'])}, {compared} {score_text(r['test_scores_default'])} "
        f"(training: {score_text(r['train_scores_tuned'])} vs {score_text(r['train_scores_default'])})"
    )


def write(result: dict, path) -> pathlib.Path:
    """The tuned gains as a controller entry for experiment and suite files."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    params = ", ".join(f'"{k}" = {_toml(v)}' for k, v in result["params"].items())
    r = result
    scenario = f"--scenario {r['scenario']} " if r.get("scenario", "default") != "default" else ""
    unit = "m" if r.get("metric", "rms_error").endswith("_m") else "rad"
    text = (
        f"# Tuned by `exorehab tune {r['controller']} --robot {r['robot']} --task {r['task']} "
        f"{scenario}--trials {r['trials']} --seed {r['seed']} --train {len(r['train_subjects'])} "
        f"--test {len(r['test_subjects'])}`\n"
        "[[controllers]]\n"
        f'name = "{r["controller"]}"\n'
        f'label = "{r["controller"]}-tuned"\n'
        f"params = {{ {params} }}\n"
        f'provenance = "{provenance(r, unit)}"\n'
    )
    if r.get("baseline"):
        base = ", ".join(f"{k} = {_toml(v)}" for k, v in r["baseline"].items())
        text = text.replace(
            "[[controllers]]", f"# Baseline gains (compared on the test patients): {base}\n[[controllers]]", 1
        )
    # The study, machine-readable (tools/make_tuned_readme.py tabulates it).
    study = {k: r[k] for k in STUDY_FIELDS if k in r}
    text += "\n[tuning]\n" + "".join(f"{k} = {_toml(v)}\n" for k, v in study.items())
    path.write_text(text)
    return path


STUDY_FIELDS = (
    "controller",
    "robot",
    "task",
    "scenario",
    "metric",
    "seed",
    "trials",
    "train_subjects",
    "test_subjects",
    "train_tuned",
    "train_default",
    "test_tuned",
    "test_default",
    "train_failed_tuned",
    "train_failed_default",
    "test_failed_tuned",
    "test_failed_default",
    "train_scores_tuned",
    "train_scores_default",
    "test_scores_tuned",
    "test_scores_default",
    "baseline",
    "baseline_source",
)


def _toml(v) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, dict):
        return "{ " + ", ".join(f'"{k}" = {_toml(x)}' for k, x in v.items()) + " }"
    return repr(v)


def baseline_from(path, name: str) -> dict:
    """The gains of controller ``name`` in an experiment or suite file (its first entry of that name)."""
    from exorehab.schema import _included, read_toml

    path = pathlib.Path(path)
    data = read_toml(path, "experiment or suite")
    entries = list(data.get("controllers", []))
    for e in data.get("entries", []):
        entries += e.get("controllers", [])
    for c in (_included(c, path) for c in entries):  # an entry `from = "tuned file"` is that file's
        if c.get("name") == name and not c.get("label", "").endswith("-tuned"):
            return dict(c.get("params", {}))
    raise ValueError(f"{path}: no controller named {name!r}")
