"""Experiment files (TOML) and their runner: ``exorehab run FILE --out DIR``.

An experiment names a robot, subjects, a scenario, tasks, controllers with
gains (and where the gains come from), metrics and the published values to
compare with. The runner simulates every (task, subject, controller) with
the same plant and seed for every controller, and writes

- ``DIR/metrics.csv``: tidy, ``experiment,task,subject,controller,joint,metric,value``;
- ``DIR/report.md``: every published cell beside ours, and each claimed
  ranking checked cell by cell;
- ``DIR/*.png``: reference vs actual, tracking error, phase plane s–ṡ,
  control input — the kinds of figures the document shows.
"""

from exorehab.experiments.run import controller_trial, impulse_wrench, rejudge, run, trial_scenario
from exorehab.experiments.spec import (
    Claim,
    ControllerSpec,
    Experiment,
    ImpulseSpec,
    PathSpread,
    PatientSpec,
    Published,
    SubjectSpec,
    TaskSpec,
    Variant,
    load,
    sample_around,
    subject_by_ref,
    with_subjects,
)

__all__ = [
    "Claim",
    "ControllerSpec",
    "Experiment",
    "ImpulseSpec",
    "PathSpread",
    "PatientSpec",
    "Published",
    "TaskSpec",
    "Variant",
    "controller_trial",
    "impulse_wrench",
    "load",
    "rejudge",
    "run",
    "SubjectSpec",
    "sample_around",
    "subject_by_ref",
    "with_subjects",
    "trial_scenario",
]
