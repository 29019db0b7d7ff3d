"""The three exoskeletons of the source documents.

Each constructor returns a fresh :class:`exorehab.Robot` (model + workspace).
The models are the URDF files in ``models/`` compiled into the extension;
their sources and assumed values are in ``exorehab.tables`` and in the files.
"""

from __future__ import annotations

import math

import numpy as np

from exorehab import tables
from exorehab._core import PamMuscle, Robot, pam4_muscles

__all__ = ["ets_marse", "ets_marse_dh", "nuaa7", "pam4", "pam4_muscles", "PamMuscle", "by_name", "home"]


def ets_marse() -> Robot:
    """ETS-MARSE, 7 DOF (document 002): Tables 2.1, 2.2, 4.3."""
    return Robot.builtin("ets_marse")


def nuaa7() -> Robot:
    """NUAA 7-DOF exoskeleton (document 000), parameters assumed for a 1.75 m wearer."""
    return Robot.builtin("nuaa7")


def pam4() -> Robot:
    """4-DOF cable-driven pneumatic-muscle exoskeleton (document 001); muscles: ``pam4_muscles()``."""
    return Robot.builtin("pam4")


def ets_marse_dh() -> Robot:
    """ETS-MARSE built from its modified-DH table (equals ``ets_marse()``)."""
    world = np.eye(4)
    world[:3, :3] = [[1, 0, 0], [0, -1, 0], [0, 0, -1]]  # frame 0 z points down (RotX(pi))
    tool = np.eye(4)
    tool[0, 3] = tables.ETS_MARSE_HANDLE
    return Robot.from_dh(
        tables.ets_marse_rows(), name="ets_marse", base="base", world=("world", world), tool=("handle", tool)
    )


def by_name(name: str) -> Robot:
    """A built-in robot by name: "ets_marse", "nuaa7" or "pam4"."""
    return Robot.builtin(name)


# The initial posture of every ETS-MARSE experiment: elbow at 90 deg, others 0 (002).
ETS_MARSE_HOME = np.array([0.0, 0.0, 0.0, math.pi / 2, 0.0, 0.0, 0.0])


def home(robot: Robot) -> np.ndarray:
    """The start posture of the robot's document: ETS-MARSE and NUAA-7 with the
    elbow at 90° and the other joints at 0 (002's initial posture; 000 gives
    none, the same is ASSUMED), PAM-4 with the arm hanging (001); any other
    robot: zeros clipped into its joint range."""
    q = np.zeros(robot.dof)
    if robot.name in ("ets_marse", "nuaa7") and "elbow_fe" in robot.joint_names:
        q[robot.joint_names.index("elbow_fe")] = math.pi / 2
    return np.clip(q, robot.lower, robot.upper)
