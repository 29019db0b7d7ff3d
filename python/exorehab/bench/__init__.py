"""The benchmark suite: every controller on every task over a population of
virtual patients (``exorehab bench SUITE --out DIR``).

A suite file (TOML, validated like experiment files) names a seeded subject
population (sex, stature, body mass, spasticity grade, tremor, drawn from
distributions) and entries: a robot, its scenario, tasks (experiment-file
task specs; ``held_out = true`` marks the tasks no document used) and
controllers (built-ins by name, or a user's Python controller as
``python = "module:Class"``). Runs are independent; they execute in a
process pool (``workers``), each with a seed derived from its own key — so
results do not depend on the number of workers or the order of completion.
Every finished run is appended to ``DIR/results.csv`` at once, so an
interrupted bench resumes with the missing runs only. A run that fails
(an exception, a non-finite state) is recorded as ``failed = 1`` with its
reason in ``DIR/failures.csv``, never dropped; torque saturation time and
joint-limit violations are metrics of every run.
"""

from exorehab.bench.leaderboard import RANKED_BY, Table, html_report, leaderboard, ranking_metric, summary, tables
from exorehab.bench.run import COLUMNS, execute, make_run, plan, run
from exorehab.bench.spec import Entry, Population, Suite, SuiteController, SuiteTask, load, population

__all__ = [
    "COLUMNS",
    "Entry",
    "Population",
    "RANKED_BY",
    "Suite",
    "SuiteController",
    "SuiteTask",
    "Table",
    "execute",
    "html_report",
    "leaderboard",
    "load",
    "make_run",
    "plan",
    "population",
    "ranking_metric",
    "run",
    "summary",
    "tables",
]
