"""Active rehabilitation: modes that turn the wearer's force into the
reference, and a virtual patient who pushes (crates/core/src/reference/active.rs,
crates/core/src/world/patient.rs).

- ``Compliance(kf=0.002)``: document 002 ch. 3, x_d = x_a + k_f·F (F/T in
  base axes, eqs. 3.5–3.6), x_d → q_d by the human-like IK at the measured
  swivel angle (ETS-MARSE); ``kf`` (m/N) for forces and ``kf_moment``
  (rad/(N·m), default = kf) for moments. The thesis's k_f = 0.05 (units not
  given) read as m/N makes the patient–robot loop unstable: with a 300 N/m,
  150 ms patient its gain is k_f·K_p = 15; 0.002 m/N (gain 0.6) is the
  largest of 0.05, 0.01, 0.005, 0.002 that follows the patient (sweep in
  docs/experiments.md).
- ``Intention(damping=0.6, gain=0.005)``: document 002 ch. 5, η_d = η1 +
  g·Jᵀ(JJᵀ + λ²I)⁻¹F (eqs. 5.6–5.10; the thesis tried λ = 0.6 and 0.45;
  the gain g, m/N, is ours — eq. 5.7 needs one to turn newtons into metres).

Both filter the raw target by a critically damped second-order filter of
``bandwidth_hz`` (3 Hz, ASSUMED) into a consistent q_d, q̇_d, q̈_d. Use them
with any controller: ``ex.simulate(robot, ex.controllers.BITDE_R(), task,
mode=Intention(), patient=VirtualPatient.healthy(path))`` — the task gives
the start posture and the duration.

``VirtualPatient``: intends a Cartesian path (``waypoints`` from the start
posture's hand position, min-jerk segments at ``speed`` m/s, ``hold`` s at
each), sees the hand ``delay`` s late, pushes the handle with
F = sat_max_force(K_p(x_int + wander − x_seen) + K_d(ẋ_int − ẋ_seen)), and
stops at ``stop_time``. Presets: ``healthy`` (25 N, 150 ms, 5 mm) and
``weak`` (3 N: cannot carry a passive arm through the path alone).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from exorehab.schema import check_number

__all__ = ["Compliance", "Intention", "VirtualPatient", "triangle", "reach_to_eat"]


def _check(name, v, zero_ok=True):
    return check_number(name, v, 0.0, low_open=not zero_ok)


@dataclass(frozen=True)
class Compliance:
    kf: float = 0.002
    kf_moment: float | None = None
    bandwidth_hz: float = 3.0

    def spec(self) -> dict:
        kf = _check("kf", self.kf)
        km = kf if self.kf_moment is None else _check("kf_moment", self.kf_moment)
        return {
            "kind": "compliance",
            "kf_force": kf,
            "kf_moment": km,
            "bandwidth_hz": _check("bandwidth_hz", self.bandwidth_hz, False),
        }


@dataclass(frozen=True)
class Intention:
    damping: float = 0.6
    gain: float = 0.005
    bandwidth_hz: float = 3.0

    def spec(self) -> dict:
        return {
            "kind": "intention",
            "gain": _check("gain", self.gain),
            "damping": _check("damping", self.damping),
            "bandwidth_hz": _check("bandwidth_hz", self.bandwidth_hz, False),
        }


@dataclass(frozen=True)
class VirtualPatient:
    waypoints: tuple
    speed: float = 0.08
    hold: float = 0.5
    stiffness: float = 300.0
    damping: float = 30.0
    max_force: float = 25.0
    delay: float = 0.15
    precision: float = 0.005
    stop_time: float = math.inf

    @classmethod
    def healthy(cls, waypoints, **kw) -> VirtualPatient:
        return cls(tuple(map(tuple, waypoints)), **kw)

    @classmethod
    def weak(cls, waypoints, **kw) -> VirtualPatient:
        """Pushes at most 3 N: too little to carry a passive arm through the path alone."""
        return cls(tuple(map(tuple, waypoints)), **{"max_force": 3.0, **kw})

    def spec(self) -> dict:
        try:
            pts = np.asarray(self.waypoints, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(
                f"patient waypoints: expected a finite (k, 3) array of numbers, got {self.waypoints!r}"
            ) from None
        if pts.ndim != 2 or pts.shape[1] != 3 or not len(pts) or not np.all(np.isfinite(pts)):
            raise ValueError(f"patient waypoints: expected a finite (k, 3) array, got shape {pts.shape}")
        d = asdict(self)
        d["waypoints"] = pts.tolist()
        for k in ("speed", "stiffness", "damping", "max_force", "delay", "precision", "hold"):
            d[k] = _check(k, d[k], zero_ok=k not in ("speed",))
        d["stop_time"] = check_number("stop_time", self.stop_time, 0.0, allow_inf=True, unit="s (inf: never)")
        # The intended path is sampled in memory for its whole duration: bounded like a task's
        # (the segment from the start hand position, unknown here, adds a few seconds at most).
        from exorehab.tasks import MAX_DURATION_S

        lengths = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        path_s = float(np.sum(lengths / d["speed"] * 15.0 / 8.0) + d["hold"] * (len(pts) + 1))
        if not path_s <= MAX_DURATION_S:
            raise ValueError(
                f"speed, hold: the patient's path would last {path_s:.4g} s, more than {MAX_DURATION_S:g} s"
            )
        return d


def triangle(robot, q0=None, size: float = 0.12) -> list[list[float]]:
    """A triangle shown on a screen (document 002 ch. 5's active task): three
    corners in the frontal plane from the start hand position, and back."""
    from exorehab.robots import home

    x0 = robot.fk(home(robot) if q0 is None else q0)[:3, 3]
    corners = [(0.03, -size, 0.5 * size), (0.06, -0.5 * size, size), (0.0, 0.0, 0.0)]
    return [list(x0 + np.asarray(c)) for c in corners]


def reach_to_eat(robot, q0=None) -> list[list[float]]:
    """Reach forward to a cup, bring it to the mouth, put it back, return (ASSUMED offsets)."""
    from exorehab.robots import home

    x0 = robot.fk(home(robot) if q0 is None else q0)[:3, 3]
    offsets = [(0.10, -0.05, 0.05), (0.02, -0.15, 0.20), (0.10, -0.05, 0.05), (0.0, 0.0, 0.0)]
    return [list(x0 + np.asarray(o)) for o in offsets]
