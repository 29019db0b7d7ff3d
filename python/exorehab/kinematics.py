"""Inverse kinematics (crates/core/src/reference/ik.rs).

- ``hik(robot, pose, swivel=None, q_ref=None)``: document 002's human-like
  analytic IK for ETS-MARSE. The elbow sits on the circle of possible elbow
  positions around the shoulder–wrist axis at swivel angle ``swivel`` (rad);
  ``None`` is the thesis's reference, φ = 0: the elbow at its lowest, the
  posture of a relaxed arm (eqs. 2.4–2.10 project the base's vertical axis on
  the circle). Returns the branch inside the joint limits closest to
  ``q_ref`` (default: the start posture); raises ``Unreachable`` with the
  reason (out of reach, or every branch out of range).
- ``hik_branches(...)``: every analytic branch, limits not applied.
- ``pik(robot, pose, q0)``: pseudo-inverse IK with point-to-point stepping
  (the thesis's B-PIK).
- ``dls(J, x, damping)``: damped least squares Jᵀ(JJᵀ + λ²I)⁻¹x (eq. 5.10),
  e.g. a wrench mapped to a joint displacement (intention estimation).
- ``swivel_angle(robot, q)``: φ of a configuration.

Poses are 4×4 homogeneous transforms of the end-effector frame in the base
(world) frame, as ``robot.fk`` returns them.
"""

from __future__ import annotations

import numpy as np

from exorehab import _core
from exorehab._core import Unreachable

__all__ = ["hik", "hik_branches", "pik", "dls", "swivel_angle", "Unreachable"]


def _q_ref(robot, q_ref):
    from exorehab.robots import home

    return np.asarray(home(robot) if q_ref is None else q_ref, dtype=float)


def hik(robot, pose, swivel: float | None = None, q_ref=None, clamp: bool = False) -> np.ndarray:
    """Human-like IK: joint angles (rad) reaching ``pose`` at swivel angle ``swivel``.

    ``clamp=True`` is the thesis's fall-back (Fig. 2.6: "if the angle values
    are outside the joint angle limits, we will set them at the mechanical
    limit"): when every branch leaves the range, the least-violating one is
    returned clipped to the limits — it then no longer reaches ``pose``.
    An out-of-reach wrist is refused either way."""
    phi = 0.0 if swivel is None else float(swivel)
    try:
        return _core.hik(robot, pose, phi, _q_ref(robot, q_ref))
    except Unreachable:
        if not clamp:
            raise
        branches = _core.hik_branches(robot, pose, phi, _q_ref(robot, q_ref))  # raises if out of reach
        excess = np.maximum(robot.lower - branches, 0.0) + np.maximum(branches - robot.upper, 0.0)
        return np.clip(branches[np.argmin(excess.max(axis=1))], robot.lower, robot.upper)


def hik_branches(robot, pose, swivel: float | None = None, q_ref=None, within_limits: bool = False) -> np.ndarray:
    """Every analytic branch (rows); ``within_limits`` keeps the valid ones only."""
    b = _core.hik_branches(robot, pose, 0.0 if swivel is None else float(swivel), _q_ref(robot, q_ref))
    if within_limits:
        b = b[np.all((b >= robot.lower) & (b <= robot.upper), axis=1)]
    return b


def pik(robot, pose, q0, frame: str | None = None) -> np.ndarray:
    """Pseudo-inverse IK with point-to-point stepping from ``q0``."""
    return _core.pik(robot, pose, q0, frame)


def dls(J, x, damping: float) -> np.ndarray:
    """Damped least squares Jᵀ(JJᵀ + λ²I)⁻¹·x."""
    return _core.dls(J, x, float(damping))


def swivel_angle(robot, q) -> float:
    """Swivel angle (rad) of configuration ``q`` (0 = elbow at its lowest)."""
    return _core.swivel_angle(robot, q)
