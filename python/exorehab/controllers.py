"""Controllers. The core controllers run compiled inside the trial loop;
any object with a ``step(t, q, qd, q_des, qd_des, qdd_des, extras)`` method
(returning n joint torques) also works, slower, for prototyping — with the
same semantics: it sees measured q and estimated q̇ only, and ``extras``
holds ``dt``, ``wrench`` (F/T, or None), ``camera`` and ``x_des``. If it has
``reset(robot)``, that is called first with the *nominal* robot.

Gains default to a critically damped error response at
ω_n = 2π·min(8 Hz, control rate / 25) (scaled by the nominal M_ii at the
start posture for PD + gravity).
"""

from __future__ import annotations

import numpy as np

__all__ = ["CTC", "PDGravity", "ZeroTorque"]


class _Core:
    kind = ""

    def __init__(self, kp=None, kd=None):
        self.kp = None if kp is None else np.atleast_1d(np.asarray(kp, dtype=float))
        self.kd = None if kd is None else np.atleast_1d(np.asarray(kd, dtype=float))

    def spec(self, robot) -> dict:
        def gains(g, name):
            if g is None:
                return None
            g = np.broadcast_to(g, (robot.dof,)) if g.size == 1 else g
            if g.shape != (robot.dof,) or not np.all(np.isfinite(g)) or np.any(g < 0):
                raise ValueError(f"{name}: expected a scalar or {robot.dof} finite gains ≥ 0, got {g.tolist()}")
            return [float(x) for x in g]

        return {"kind": self.kind, "kp": gains(self.kp, "kp"), "kd": gains(self.kd, "kd")}

    def __repr__(self):
        return f"{type(self).__name__}(kp={self.kp}, kd={self.kd})"


class CTC(_Core):
    """Computed torque on the nominal model: τ = M(q)(q̈_d + K_d ė + K_p e) + C q̇ + G."""

    kind = "ctc"


class PDGravity(_Core):
    """PD + gravity compensation on the nominal model: τ = K_p e + K_d ė + G(q)."""

    kind = "pd_gravity"


class ZeroTorque(_Core):
    """Commands nothing: the robot is passive."""

    kind = "zero"

    def __init__(self):
        super().__init__()
