"""Gain tuning: ``exorehab tune``.

- ``study``: Optuna on a training population of virtual patients, scored on
  a disjoint test population (the leaderboard's ranking metric).
- ``nominal``: Optuna on the nominal model alone (no subject, no
  perturbation), as document 000 optimised its baseline offline.
- ``experiment``: the documents' one tuning rule, every controller an
  experiment file compares tuned the same way (``--experiment FILE``).

All search the space each controller declares in the registry
(``exorehab.controllers.search_space``).
"""

from exorehab.tune import experiment, nominal
from exorehab.tune.study import (
    FAILED,
    SPACES,
    baseline_from,
    evaluate,
    rescore,
    score_study,
    scores,
    split,
    tune,
    write,
)

__all__ = [
    "FAILED",
    "SPACES",
    "baseline_from",
    "evaluate",
    "experiment",
    "nominal",
    "rescore",
    "score_study",
    "scores",
    "split",
    "tune",
    "write",
]
