"""The benchmark suite: every controller on every task over a population of
virtual patients (``exorehab bench SUITE --out DIR``).

A suite file (TOML, validated like experiment files) names a seeded subject
population (sex, stature, body mass, spasticity grade, tremor, drawn from
distributions) and entries: a robot, its scenario, tasks (experiment-file
task specs; ``held_out = true`` marks the tasks no document used) and
controllers (built-ins by name, or a user's Python controller as
``python = "module:Class"``). Runs are independent; they execute in worker
processes (``workers``), each with a seed derived from its own key — so
results do not depend on the number of workers or the order of completion.
Every finished run is committed to the folder's store (``DIR/bench.sqlite``,
one transaction per run), so an interrupted bench resumes with the missing
runs only; one bench writes a folder at a time, and a folder of another
suite configuration or of someone else is refused. A run that fails (an
exception, a non-finite state, a worker that died, a timeout) is recorded
as ``failed = 1`` with its reason, never dropped (``retry_failed`` runs it
again); torque saturation time, joint-limit violations and ``unstable``
(``metrics.instability``) are metrics of every run. ``DIR/results.csv``,
``failures.csv`` and ``results.parquet`` are exported from the store
atomically, in a canonical order.
"""

from exorehab.bench.leaderboard import RANKED_BY, Table, html_report, leaderboard, ranking_metric, summary, tables
from exorehab.bench.run import COLUMNS, DEFAULT_TIMEOUT_S, execute, make_run, plan, run
from exorehab.bench.spec import Entry, Population, Suite, SuiteController, SuiteTask, load, population
from exorehab.bench.store import BenchError

__all__ = [
    "BenchError",
    "COLUMNS",
    "DEFAULT_TIMEOUT_S",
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
