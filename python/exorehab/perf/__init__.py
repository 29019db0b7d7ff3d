"""Speed measurements (``exorehab perf``): printed figures, never asserted.

- ``calls``: per-call time of every dynamics algorithm, Rust native, through
  Python, and Pinocchio's Python binding (``exorehab perf calls``);
- ``trial``: one whole compiled trial against the same loop in Python +
  Pinocchio (``exorehab perf trial``).

IK timings and the quick suite's runs per second: ``exorehab perf ik``,
``exorehab perf suite``.
"""

from exorehab.perf import calls, trial

__all__ = ["calls", "trial"]
