"""Controllers, by the names used in experiment files.

The core controllers run compiled inside the trial loop; every parameter
has a default, so each is usable as ``ex.controllers.NABSMC()``. Any object
with a ``step(t, q, qd, q_des, qd_des, qdd_des, extras)`` method (returning
n joint torques) also works, slower, for prototyping, with the same
semantics: it sees measured q and estimated q̇ only; ``extras`` holds ``dt``,
``wrench`` (F/T, or None), ``camera`` and ``x_des``; ``reset(robot)`` is
called first with the *nominal* robot if defined.

Per-joint gains accept a scalar, a sequence or a ``{joint: value}`` dict.
Default gains of CTC / PD + gravity / PID / SMCExp: a critically damped error
response at ω_n = min(2π·8 Hz, 2π·rate/25, ω_filter/3).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["CTC", "PDGravity", "ZeroTorque", "PID", "SMCExp", "NABSMC", "OBSMC", "FSMC", "AFSMC", "OpenLoop", "by_name"]


class _Core:
    kind = ""
    per_joint: tuple[str, ...] = ()
    scalars: tuple[str, ...] = ()

    def __init__(self, **params):
        # `lam` is the Python spelling of λ; experiment files write "lambda".
        if "lam" in params:
            lam = params.pop("lam")
            params.setdefault("lambda", lam)
            if params["lambda"] is None:
                params["lambda"] = lam
        unknown = sorted(k for k in params if k not in self.per_joint + self.scalars)
        if unknown:
            raise ValueError(f"{type(self).__name__}: unknown parameters {unknown}")
        self.params = {k: v for k, v in params.items() if v is not None}

    def spec(self, robot) -> dict:
        from exorehab.tasks import per_joint

        out = {"kind": self.kind}
        for name, value in self.params.items():
            if name in self.per_joint:
                g = per_joint(robot, value, name)
                if any(x < 0 for x in g):
                    raise ValueError(f"{name}: gains must be ≥ 0, got {g}")
                out[name] = g
            elif name in self.scalars:
                v = value if isinstance(value, bool) else float(value)
                if isinstance(v, float) and not math.isfinite(v):
                    raise ValueError(f"{name}: {value} must be finite")
                out[name] = int(v) if name == "nodes" else v
            else:
                raise ValueError(f"{type(self).__name__}: unknown parameter {name!r}")
        return out

    def __repr__(self):
        args = ", ".join(
            f"{k}={np.round(v, 4).tolist() if isinstance(v, (list, np.ndarray)) else v}" for k, v in self.params.items()
        )
        return f"{type(self).__name__}({args})"


class CTC(_Core):
    """Computed torque on the nominal model: τ = M(q)(q̈_d + K_d ė + K_p e) + C q̇ + G."""

    kind, per_joint = "ctc", ("kp", "kd")

    def __init__(self, kp=None, kd=None):
        super().__init__(kp=kp, kd=kd)


class PDGravity(_Core):
    """PD + gravity compensation on the nominal model: τ = K_p e + K_d ė + G(q)."""

    kind, per_joint = "pd_gravity", ("kp", "kd")

    def __init__(self, kp=None, kd=None):
        super().__init__(kp=kp, kd=kd)


class ZeroTorque(_Core):
    """Commands nothing: the robot is passive."""

    kind = "zero"


class PID(_Core):
    """PID per joint with a filtered derivative and conditional-integration anti-windup."""

    kind, per_joint, scalars = "pid", ("kp", "ki", "kd"), ("derivative_cutoff_hz",)

    def __init__(self, kp=None, ki=None, kd=None, derivative_cutoff_hz=None):
        super().__init__(kp=kp, ki=ki, kd=kd, derivative_cutoff_hz=derivative_cutoff_hz)


class SMCExp(_Core):
    """SMC with exponential reaching law (Rahman et al. 2013): s = ė + Λe,
    τ = M(q̈_d + Λė + Q s + K sat(s/φ)) + C q̇ + G."""

    kind, per_joint, scalars = "smc_exp", ("lambda", "q", "k"), ("phi",)

    def __init__(self, lam=None, q=None, k=None, phi=None, **kw):
        super().__init__(lam=lam, q=q, k=k, phi=phi, **kw)


class NABSMC(_Core):
    """Neural adaptive backstepping SMC, document 000 eqs. (3)–(28) (see crates/core/src/control/nabsmc.rs).

    c, lam, k: per-joint gains C, λ, K; phi, rho: boundary layer and dead-zone
    compensation of sat (eq. 15); eta, f: adaptation rates η, F = f·I (eqs. 26, 27);
    nodes: RBFN hidden nodes; per_joint_basis: one RBF layer per joint on its own
    [θ_i, θ̇_i, e1_i, ė1_i] (default) or one shared layer on the whole ξ (eqs. 19–20 as
    printed); gravity: add the nominal G (eq. 1 has none: the robot's springs
    balance it); friction: nominal friction compensation τ_f.
    """

    kind = "nabsmc"
    per_joint = ("c", "lambda", "k")
    scalars = ("phi", "rho", "eta", "f", "nodes", "gravity", "friction", "per_joint_basis")

    def __init__(
        self,
        c=None,
        lam=None,
        k=None,
        phi=None,
        rho=None,
        eta=None,
        f=None,
        nodes=None,
        gravity=None,
        friction=None,
        per_joint_basis=None,
        **kw,
    ):
        super().__init__(
            c=c,
            k=k,
            phi=phi,
            rho=rho,
            eta=eta,
            f=f,
            nodes=nodes,
            gravity=gravity,
            friction=friction,
            per_joint_basis=per_joint_basis,
            lam=lam,
            **kw,
        )


class OBSMC(_Core):
    """Backstepping SMC without the observer (document 000's baseline, errata 000)."""

    kind = "obsmc"
    per_joint = ("c", "lambda", "k")
    scalars = ("phi", "rho", "gravity", "friction")

    def __init__(self, c=None, lam=None, k=None, phi=None, rho=None, gravity=None, friction=None, **kw):
        super().__init__(c=c, k=k, phi=phi, rho=rho, gravity=gravity, friction=friction, lam=lam, **kw)


class FSMC(_Core):
    """Fuzzy sliding-mode control, document 001 eqs. (33)–(36), Table 1.

    lam: Λ per joint; kr: reaching gains k_r (N·m); s_scale, sd_scale: the
    normalising scales of s (rad/s) and ṡ (rad/s²) for the fuzzy inputs.
    On pam4 the output goes through B⁻¹ (eq. 30) in the runner.
    """

    kind, per_joint, scalars = "fsmc", ("lambda", "kr"), ("s_scale", "sd_scale")

    def __init__(self, lam=None, kr=None, s_scale=None, sd_scale=None, **kw):
        super().__init__(kr=kr, s_scale=s_scale, sd_scale=sd_scale, lam=lam, **kw)


class AFSMC(_Core):
    """FSMC with adaptive fuzzy gains (document 001, Table 2): k_r(i) = kr(i)·|FIS₂(θ̃/e_scale, θ̃̇/ed_scale)|."""

    kind, per_joint, scalars = "afsmc", ("lambda", "kr"), ("s_scale", "sd_scale", "e_scale", "ed_scale")

    def __init__(self, lam=None, kr=None, s_scale=None, sd_scale=None, e_scale=None, ed_scale=None, **kw):
        super().__init__(
            kr=kr,
            s_scale=s_scale,
            sd_scale=sd_scale,
            e_scale=e_scale,
            ed_scale=ed_scale,
            lam=lam,
            **kw,
        )


class OpenLoop(_Core):
    """Nominal inverse dynamics along the reference, no feedback."""

    kind = "open_loop"


_BY_NAME = {
    "CTC": CTC,
    "PDGravity": PDGravity,
    "ZeroTorque": ZeroTorque,
    "PID": PID,
    "SMCExp": SMCExp,
    "NABSMC": NABSMC,
    "OBSMC": OBSMC,
    "FSMC": FSMC,
    "AFSMC": AFSMC,
    "OpenLoop": OpenLoop,
}


def by_name(name: str, **params):
    """A controller from its experiment-file name and parameters."""
    if name not in _BY_NAME:
        raise ValueError(f"controller: unknown name {name!r}; known: {sorted(_BY_NAME)}")
    return _BY_NAME[name](**params)
