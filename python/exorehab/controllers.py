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

__all__ = [
    "CTC",
    "PDGravity",
    "ZeroTorque",
    "PID",
    "SMCExp",
    "NABSMC",
    "OBSMC",
    "FSMC",
    "AFSMC",
    "OpenLoop",
    "Transparent",
    "BITDER",
    "BITDE",
    "ABTDE",
    "AGSOSMC",
    "SOSMC",
    "BFO",
    "AVSMCR",
    "AVSMC",
    "SlotineLi",
    "AdaptiveJacobian",
    "by_name",
]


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
                # A cutoff may be inf (no filter); every other scalar must be finite.
                if isinstance(v, float) and (math.isnan(v) or (math.isinf(v) and not name.endswith("_hz"))):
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


class Transparent(_Core):
    """Free motion: τ = G0(q) + nominal friction, no position feedback (the robot should not be felt)."""

    kind = "transparent"


class OpenLoop(_Core):
    """Nominal inverse dynamics along the reference, no feedback."""

    kind = "open_loop"


# Document 002 (ETS-MARSE thesis). The TDE controllers match the drive's
# velocity filter (velocity_filter_hz, default: the robot's sensor model) and
# accept an optional extra TDE low-pass tde_smoothing_hz (default none).
_TDE = ("velocity_filter_hz", "tde_smoothing_hz")


class BITDER(_Core):
    """Integral backstepping + TDE + recursive TDR estimator, document 002 ch. 5,
    eqs. (5.11)–(5.28) (crates/core/src/control/bitde.rs). Defaults: Table 5.4
    (k1 = 15, k2 = 55.5, k3 = 0.01); gamma (Γ, not in the thesis) = 2."""

    kind, per_joint, scalars = "bitde_r", ("k1", "k2", "k3", "gamma"), _TDE

    def __init__(self, k1=None, k2=None, k3=None, gamma=None, velocity_filter_hz=None, tde_smoothing_hz=None):
        super().__init__(
            k1=k1, k2=k2, k3=k3, gamma=gamma, velocity_filter_hz=velocity_filter_hz, tde_smoothing_hz=tde_smoothing_hz
        )


class BITDE(_Core):
    """BITDE-R without the TDR estimator (Kali et al. 2016; Table 5.5's conventional)."""

    kind, per_joint, scalars = "bitde", ("k1", "k2", "gamma"), _TDE

    def __init__(self, k1=None, k2=None, gamma=None, velocity_filter_hz=None, tde_smoothing_hz=None):
        super().__init__(
            k1=k1, k2=k2, gamma=gamma, velocity_filter_hz=velocity_filter_hz, tde_smoothing_hz=tde_smoothing_hz
        )


class ABTDE(_Core):
    """Adaptive backstepping + TDE + TDR estimator, document 002 ch. 4, eqs. (4.6)–(4.19)
    (BITDE-R without the integral term). Defaults: Table 4.4 (k1 = 15, k2 = 150, k3 = 0.12)."""

    kind, per_joint, scalars = "abtde", ("k1", "k2", "k3"), _TDE

    def __init__(self, k1=None, k2=None, k3=None, velocity_filter_hz=None, tde_smoothing_hz=None):
        super().__init__(k1=k1, k2=k2, k3=k3, velocity_filter_hz=velocity_filter_hz, tde_smoothing_hz=tde_smoothing_hz)


class AGSOSMC(_Core):
    """Adaptive-gain second-order SMC + TDE, document 002 ch. 3, eqs. (3.8)–(3.22)
    (crates/core/src/control/agsosmc.rs). Defaults: Table 3.3 (Λ = 42.2, φ = 15.7,
    β = 2.82, initial gain k0 = 0.01); boundary (ε of the smooth sign and of the
    adaptation dead zone, ours: the exact sign makes K̂ grow on its own chattering
    at 2 kHz) = 0.5 rad/s², 0 = the printed law."""

    kind, per_joint, scalars = "agsosmc", ("lambda", "phi", "beta", "k0"), ("boundary", *_TDE)

    def __init__(
        self,
        lam=None,
        phi=None,
        beta=None,
        k0=None,
        boundary=None,
        velocity_filter_hz=None,
        tde_smoothing_hz=None,
        **kw,
    ):
        super().__init__(
            phi=phi,
            beta=beta,
            k0=k0,
            boundary=boundary,
            velocity_filter_hz=velocity_filter_hz,
            tde_smoothing_hz=tde_smoothing_hz,
            lam=lam,
            **kw,
        )


class SOSMC(_Core):
    """The constant-gain second-order SMC of document 002 ch. 3 scenario 1: AGSOSMC with
    the switching gain fixed at k0 (the thesis does not give it; default 5)."""

    kind, per_joint, scalars = "sosmc", ("lambda", "phi", "k0"), ("boundary", *_TDE)

    def __init__(
        self, lam=None, phi=None, k0=None, boundary=None, velocity_filter_hz=None, tde_smoothing_hz=None, **kw
    ):
        super().__init__(
            phi=phi,
            k0=k0,
            boundary=boundary,
            velocity_filter_hz=velocity_filter_hz,
            tde_smoothing_hz=tde_smoothing_hz,
            lam=lam,
            **kw,
        )


class BFO(_Core):
    """Backstepping with a force observer, document 002 ch. 2, eqs. (2.36)–(2.48)
    (crates/core/src/control/bfo.rs). Defaults: the thesis's k1, k2 (§ 2.4) and
    k3 = 0.5 (a scalar or six values: force then moment axes)."""

    kind, per_joint, scalars = "bfo", ("k1", "k2"), ("k3", "friction")

    def __init__(self, k1=None, k2=None, k3=None, friction=None):
        super().__init__(k1=k1, k2=k2, k3=k3, friction=friction)

    def spec(self, robot) -> dict:
        k3 = self.params.get("k3")
        rest = type(self)(**{k: v for k, v in self.params.items() if k != "k3"})
        out = _Core.spec(rest, robot)
        if k3 is not None:
            v = np.broadcast_to(np.asarray(k3, dtype=float), (6,)).tolist()
            if not all(math.isfinite(x) and x > 0 for x in v):
                raise ValueError(f"k3: observer gains must be finite and > 0, got {v}")
            out["k3"] = v
        return out


_AVSMC = ("k1", "k2", "k3", "kf", "beta", "filter", "k_null_p", "k_null_d", *_TDE)


class AVSMCR(_Core):
    """Adaptive visual sliding-mode control + TDE with the recursive term, document 002
    ch. 6, eqs. (6.6)–(6.27) (crates/core/src/control/avsmc.rs). Cartesian tasks only;
    uses the camera (scenario camera = true) or the nominal FK. Defaults § 6.4.1:
    k1 = 20, k2 = 70, k3 = 18, kf = 0.01, k4 = 0.5 (per joint), beta = 10; filter
    (Λ of eq. 6.6) = 20 rad/s and the null-space PD k_null_p = 25, k_null_d = 10 are ours."""

    kind, per_joint, scalars = "avsmc_r", ("k4",), _AVSMC

    def __init__(self, **params):
        super().__init__(**params)


class AVSMC(_Core):
    """AVSMC-R without the recursive TDR term (k4 = 0; Table 6.4's "without")."""

    kind, per_joint, scalars = "avsmc", (), _AVSMC

    def __init__(self, **params):
        super().__init__(**params)


class SlotineLi(_Core):
    """Slotine–Li adaptive control on the joint-torque regressor (document 002 ch. 4's
    conventional, stand-in for Khan et al. 2016; crates/core/src/control/slotine_li.rs).
    Defaults: lambda = 15 (ABTDE's k1), kd = 150·M0_ii(q0) (ABTDE's k2 in torque units),
    gamma = 0.05; project_mass keeps mass estimates ≥ 0."""

    kind, per_joint, scalars = "slotine_li", ("lambda", "kd"), ("gamma", "project_mass")

    def __init__(self, lam=None, kd=None, gamma=None, project_mass=None, **kw):
        super().__init__(kd=kd, gamma=gamma, project_mass=project_mass, lam=lam, **kw)


class AdaptiveJacobian(_Core):
    """Adaptive Jacobian tracking with dynamic-parameter adaptation, after Cheah et al.
    2006 (document 002 ch. 6's conventional; crates/core/src/control/cheah.rs).
    Defaults: kp_x = 400 N/m, kv_x = 40 N·s/m (Cartesian K_p, K_v), alpha = 10, k = 20·M0_ii(q0), kf = 0.01,
    gamma_d = 0.05, filter = 20 rad/s."""

    kind, per_joint, scalars = "adaptive_jacobian", ("k",), ("kp_x", "kv_x", "alpha", "kf", "gamma_d", "filter")

    def __init__(self, **params):
        super().__init__(**params)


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
    "Transparent": Transparent,
    "BITDE-R": BITDER,
    "BITDE": BITDE,
    "ABTDE": ABTDE,
    "AGSOSMC-TDE": AGSOSMC,
    "SOSMC": SOSMC,
    "BFO": BFO,
    "AVSMC-R": AVSMCR,
    "AVSMC": AVSMC,
    "SlotineLi": SlotineLi,
    "AdaptiveJacobian": AdaptiveJacobian,
}


def by_name(name: str, **params):
    """A controller from its experiment-file name and parameters."""
    if name not in _BY_NAME:
        raise ValueError(f"controller: unknown name {name!r}; known: {sorted(_BY_NAME)}")
    return _BY_NAME[name](**params)
