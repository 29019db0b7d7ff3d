# Generated from the controller registry by tools/make_controller_docs.py; do not edit.
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

PerJoint = float | Sequence[float] | Mapping[str, float] | np.ndarray
SPECS: dict[str, dict[str, Any]]

def python_name(name: str) -> str: ...
def names() -> list[str]: ...
def search_space(name: str) -> dict[str, tuple[float, float]]: ...
def by_name(name: str, **params: Any) -> Controller: ...

class Controller:
    name: str
    params: dict[str, Any]
    def __init__(self, **params: Any) -> None: ...
    def spec(self, robot: Any) -> dict[str, Any]: ...

class CTC(Controller):
    """CTC: τ = M(q)(q̈_d + K_d ė + K_p e) + C(q, q̇)q̇ + G(q).

    Source: baseline: computed torque on the nominal model.

    Parameters:
        kp [1/s²] (per joint, default ω_n² (critically damped at the default bandwidth ω_n), in [0, ∞)): position gain K_p
        kd [1/s] (per joint, default 2ω_n, in [0, ∞)): velocity gain K_d
    """

    def __init__(self, *, kp: PerJoint | None = None, kd: PerJoint | None = None) -> None: ...

class PDGravity(Controller):
    """PDGravity: τ = K_p e + K_d ė + G(q).

    Source: baseline: PD with nominal gravity compensation.

    Parameters:
        kp [N·m/rad] (per joint, default M0_ii(q0)·ω_n² (each joint alone critically damped), in [0, ∞)): position gain K_p
        kd [N·m·s/rad] (per joint, default 2·M0_ii(q0)·ω_n, in [0, ∞)): velocity gain K_d
    """

    def __init__(self, *, kp: PerJoint | None = None, kd: PerJoint | None = None) -> None: ...

class PID(Controller):
    """PID: τ = K_p e + K_i ∫e + K_d ė_f, filtered derivative, conditional-integration anti-windup.

    Source: baseline: PID per joint (documents 001 and 002's conventional).

    Parameters:
        kp [N·m/rad] (per joint, default PDGravity's: M0_ii(q0)·ω_n², in [0, ∞)): proportional gain K_p
        ki [N·m/(rad·s)] (per joint, default K_p(default)·ω_n/10, in [0, ∞)): integral gain K_i
        kd [N·m·s/rad] (per joint, default PDGravity's: 2·M0_ii(q0)·ω_n, in [0, ∞)): derivative gain K_d
        derivative_cutoff_hz [Hz] (scalar, default control rate / 10, in (0, ∞]): first-order low-pass of the error's derivative (∞ = none)
    """

    def __init__(self, *, kp: PerJoint | None = None, ki: PerJoint | None = None, kd: PerJoint | None = None, derivative_cutoff_hz: float | None = None) -> None: ...

class SMCExp(Controller):
    """SMCExp: s = ė + Λe, ṡ = −Q s − K sat(s/φ) on the nominal model.

    Source: baseline: Rahman et al. 2013 (cited by documents 000 and 002).

    Parameters:
        lambda_ [1/s] (per joint, default ω_n, in [0, ∞)): sliding-surface slope Λ
        q [1/s] (per joint, default ω_n, in [0, ∞)): proportional reaching rate Q
        k [rad/s²] (per joint, default ω_n/2, in [0, ∞)): switching gain K
        phi [rad/s] (scalar, default 0.05, in (0, ∞)): boundary layer φ of sat(s/φ)
    """

    def __init__(self, *, lambda_: PerJoint | None = None, q: PerJoint | None = None, k: PerJoint | None = None, phi: float | None = None) -> None: ...

class ZeroTorque(Controller):
    """ZeroTorque: τ = 0: the robot is passive.

    Source: baseline: no command.
    """

    def __init__(self) -> None: ...

class OpenLoop(Controller):
    """OpenLoop: τ = M(q_d)q̈_d + C(q_d, q̇_d)q̇_d + G(q_d), no feedback.

    Source: baseline: document 001's mass-variation comparison.
    """

    def __init__(self) -> None: ...

class Transparent(Controller):
    """Transparent: τ = G0(q) + F̂(q̇): nominal gravity and friction, no position feedback.

    Source: document 002 ch. 3 scenario 3 (free motion).
    """

    def __init__(self) -> None: ...

class NABSMC(Controller):
    """NABSMC: neural adaptive backstepping SMC: backstepping SMC with an RBF-network uncertainty observer.

    Source: document 000, eqs. (3)–(28).
    Uses when available: wrench, cuff.

    Parameters:
        c [1/s] (per joint, default 5, in [0, ∞)): backstepping gain C (with λ, the sliding slope λ + C) — (11)
        lambda_ [1/s] (per joint, default 5, in [0, ∞)): sliding-surface gain λ — (12)
        k [rad/s²] (per joint, default 2, in [0, ∞)): hitting gain K — (14)
        phi [rad/s] (scalar, default 0.05, in (0, ∞)): boundary layer φ of sat — (15)
        rho (scalar, default 0.2, in [0, 1)): dead-zone compensation ρ of sat — (15)
        eta (scalar, default 5, in (0, ∞)): adaptation rate η of the observer's offset ε̂ — (26)
        f (scalar, default 10, in (0, ∞)): adaptation rate f of the RBF weights (F = f·I) — (27)
        nodes (count, default 9, in [1, 1000]): RBF hidden nodes — (19)–(20)
        gravity (flag, default false, in [0, 1]): add the nominal gravity G (eq. 1 has none: the robot's springs balance it)
        friction (flag, default on, unless the velocity is a raw difference (encoder noise would make it chatter), in [0, 1]): add the nominal friction compensation τ_f — (1)
        per_joint_basis (flag, default true, in [0, 1]): one RBF layer per joint on its own [θ_i, θ̇_i, e1_i, ė1_i] (else one layer on the whole ξ, as printed) — (19)–(20)
    """

    def __init__(self, *, c: PerJoint | None = None, lambda_: PerJoint | None = None, k: PerJoint | None = None, phi: float | None = None, rho: float | None = None, eta: float | None = None, f: float | None = None, nodes: int | None = None, gravity: bool | None = None, friction: bool | None = None, per_joint_basis: bool | None = None) -> None: ...

class OBSMC(Controller):
    """OBSMC: the NABSMC law without the neural observer, U = U_eq + U_hit.

    Source: document 000's baseline (ref. [36]), errata 000.
    Uses when available: wrench, cuff.

    Parameters:
        c [1/s] (per joint, default 5, in [0, ∞)): backstepping gain C (with λ, the sliding slope λ + C) — (11)
        lambda_ [1/s] (per joint, default 5, in [0, ∞)): sliding-surface gain λ — (12)
        k [rad/s²] (per joint, default 2, in [0, ∞)): hitting gain K — (14)
        phi [rad/s] (scalar, default 0.05, in (0, ∞)): boundary layer φ of sat — (15)
        rho (scalar, default 0.2, in [0, 1)): dead-zone compensation ρ of sat — (15)
        gravity (flag, default false, in [0, 1]): add the nominal gravity G (eq. 1 has none: the robot's springs balance it)
        friction (flag, default on, unless the velocity is a raw difference (encoder noise would make it chatter), in [0, 1]): add the nominal friction compensation τ_f — (1)
    """

    def __init__(self, *, c: PerJoint | None = None, lambda_: PerJoint | None = None, k: PerJoint | None = None, phi: float | None = None, rho: float | None = None, gravity: bool | None = None, friction: bool | None = None) -> None: ...

class FSMC(Controller):
    """FSMC: fuzzy sliding-mode control: equivalent control plus K_r·FSMC(s, ṡ).

    Source: document 001, eqs. (33)–(36), Table 1.

    Parameters:
        lambda_ [1/s] (per joint, default ω_n, in [0, ∞)): sliding-surface slope Λ — (33)
        kr [N·m] (per joint, default 5, in [0, ∞)): reaching gain K_r (AFSMC: its upper bound k_max) — (35)
        s_scale [rad/s] (scalar, default 0.5, in (0, ∞)): normalising scale of s for the fuzzy input — Table 1
        sd_scale [rad/s²] (scalar, default 5, in (0, ∞)): normalising scale of ṡ for the fuzzy input — Table 1
    """

    def __init__(self, *, lambda_: PerJoint | None = None, kr: PerJoint | None = None, s_scale: float | None = None, sd_scale: float | None = None) -> None: ...

class AFSMC(Controller):
    """AFSMC: FSMC with adaptive fuzzy reaching gains k_r(i) = k_max(i)·|FIS₂(θ̃/e_scale, θ̃̇/ed_scale)|.

    Source: document 001, eqs. (33)–(36), Tables 1–2.

    Parameters:
        lambda_ [1/s] (per joint, default ω_n, in [0, ∞)): sliding-surface slope Λ — (33)
        kr [N·m] (per joint, default 5, in [0, ∞)): reaching gain K_r (AFSMC: its upper bound k_max) — (35)
        s_scale [rad/s] (scalar, default 0.5, in (0, ∞)): normalising scale of s for the fuzzy input — Table 1
        sd_scale [rad/s²] (scalar, default 5, in (0, ∞)): normalising scale of ṡ for the fuzzy input — Table 1
        e_scale [rad] (scalar, default 0.1, in (0, ∞)): normalising scale of θ̃ for the gain's fuzzy system — Table 2
        ed_scale [rad/s] (scalar, default 0.5, in (0, ∞)): normalising scale of θ̃̇ for the gain's fuzzy system — Table 2
    """

    def __init__(self, *, lambda_: PerJoint | None = None, kr: PerJoint | None = None, s_scale: float | None = None, sd_scale: float | None = None, e_scale: float | None = None, ed_scale: float | None = None) -> None: ...

class BFO(Controller):
    """BFO: backstepping with a force observer f̂ of the wrench at the handle.

    Source: document 002 ch. 2, eqs. (2.36)–(2.48).
    Uses when available: wrench.

    Parameters:
        k1 [1/s] (per joint, default α × the thesis's [18, 16, 18, 18, 18, 18, 18] on ETS-MARSE, else 18α, in [0, ∞)): position error gain k1 — (2.37), § 2.4
        k2 [N·m·s/rad] (per joint, default α × the thesis's [80, 80, 64, 62, 80, 80, 80] on ETS-MARSE, else 2·M0_ii(q0)·ω_n, in [0, ∞)): velocity error gain k2 — (2.47), § 2.4
        k3 (6 values, default 0.5, in (0, ∞)): observer gain k3 (diagonal: force then moment axes; k3⁻¹ is used) — (2.48), § 2.4
        friction (flag, default on, unless the velocity is a raw difference (encoder noise would make it chatter), in [0, 1]): add the nominal drive friction F(θ̇) — (2.34)
    """

    def __init__(self, *, k1: PerJoint | None = None, k2: PerJoint | None = None, k3: float | Sequence[float] | None = None, friction: bool | None = None) -> None: ...

class AGSOSMC_TDE(Controller):
    """AGSOSMC-TDE: adaptive-gain second-order SMC with time-delay estimation.

    Source: document 002 ch. 3, eqs. (3.8)–(3.22).

    Parameters:
        lambda_ [1/s] (per joint, default 42.2, in [0, ∞)): sliding-surface slope Λ — (3.8), Table 3.4
        phi [1/s] (per joint, default 15.7, in [0, ∞)): second-order surface gain φ — (3.12), Table 3.4
        beta (per joint, default 2.82, in [0.01, ∞)): adaptation constant β of the switching gain — (3.18), Table 3.4
        k0 [rad/s³] (per joint, default 0.01, in [0, ∞)): initial switching gain K̂(0) — Table 3.4
        boundary [rad/s²] (scalar, default 0.5, in [0, ∞)): ε of the smooth sign and of the adaptation dead zone (0 = the printed law; the exact sign makes K̂ grow on its own chattering at 2 kHz)
        velocity_filter_hz [Hz] (scalar, default unset, in (0, ∞]): velocity filter the TDE pairs its commands with (unset: the trial's own velocity measurement)
        tde_smoothing_hz [Hz] (scalar, default 5, in (0, ∞]): first-order low-pass of both TDE terms (∞ = none)
    """

    def __init__(self, *, lambda_: PerJoint | None = None, phi: PerJoint | None = None, beta: PerJoint | None = None, k0: PerJoint | None = None, boundary: float | None = None, velocity_filter_hz: float | None = None, tde_smoothing_hz: float | None = None) -> None: ...

class SOSMC(Controller):
    """SOSMC: AGSOSMC-TDE with the switching gain fixed at k0.

    Source: document 002 ch. 3 scenario 1 (constant-gain comparison).

    Parameters:
        lambda_ [1/s] (per joint, default 42.2, in [0, ∞)): sliding-surface slope Λ — (3.8), Table 3.4
        phi [1/s] (per joint, default 15.7, in [0, ∞)): second-order surface gain φ — (3.12), Table 3.4
        k0 [rad/s³] (per joint, default 5, in [0, ∞)): constant switching gain K (not in the thesis)
        boundary [rad/s²] (scalar, default 0.5, in [0, ∞)): ε of the smooth sign and of the adaptation dead zone (0 = the printed law; the exact sign makes K̂ grow on its own chattering at 2 kHz)
        velocity_filter_hz [Hz] (scalar, default unset, in (0, ∞]): velocity filter the TDE pairs its commands with (unset: the trial's own velocity measurement)
        tde_smoothing_hz [Hz] (scalar, default 5, in (0, ∞]): first-order low-pass of both TDE terms (∞ = none)
    """

    def __init__(self, *, lambda_: PerJoint | None = None, phi: PerJoint | None = None, k0: PerJoint | None = None, boundary: float | None = None, velocity_filter_hz: float | None = None, tde_smoothing_hz: float | None = None) -> None: ...

class ABTDE(Controller):
    """ABTDE: adaptive backstepping with TDE and the TDR estimator: BITDE-R without the integral term (Γ = 0).

    Source: document 002 ch. 4, eqs. (4.6)–(4.19).

    Parameters:
        k1 [1/s] (per joint, default 15, in [0, ∞)): position error gain k1 — (4.7), Table 4.4
        k2 [1/s] (per joint, default 150, in [0, ∞)): velocity error gain k2 — (4.17), Table 4.4
        k3 [1/s] (per joint, default 0.12, in [0, ∞)): TDR estimator gain k3 — (4.18), Table 4.4
        velocity_filter_hz [Hz] (scalar, default unset, in (0, ∞]): velocity filter the TDE pairs its commands with (unset: the trial's own velocity measurement)
        tde_smoothing_hz [Hz] (scalar, default 5, in (0, ∞]): first-order low-pass of both TDE terms (∞ = none)
    """

    def __init__(self, *, k1: PerJoint | None = None, k2: PerJoint | None = None, k3: PerJoint | None = None, velocity_filter_hz: float | None = None, tde_smoothing_hz: float | None = None) -> None: ...

class BITDE_R(Controller):
    """BITDE-R: integral backstepping with time-delay estimation and the recursive TDR estimator.

    Source: document 002 ch. 5, eqs. (5.11)–(5.28).

    Parameters:
        k1 [1/s] (per joint, default 15, in [0, ∞)): position error gain k1 — (5.12), Table 5.4
        k2 [1/s] (per joint, default 55.5, in [0, ∞)): velocity error gain k2 — (5.27), Table 5.4
        k3 [1/s] (per joint, default 0.01, in [0, ∞)): TDR estimator gain k3 — (5.26), Table 5.4
        gamma [1/s] (per joint, default 2, in [0, ∞)): integral gain Γ (not in Table 5.4: ours, a slow integral next to k1) — (5.12)
        velocity_filter_hz [Hz] (scalar, default unset, in (0, ∞]): velocity filter the TDE pairs its commands with (unset: the trial's own velocity measurement)
        tde_smoothing_hz [Hz] (scalar, default 5, in (0, ∞]): first-order low-pass of both TDE terms (∞ = none)
    """

    def __init__(self, *, k1: PerJoint | None = None, k2: PerJoint | None = None, k3: PerJoint | None = None, gamma: PerJoint | None = None, velocity_filter_hz: float | None = None, tde_smoothing_hz: float | None = None) -> None: ...

class BITDE(Controller):
    """BITDE: BITDE-R without the TDR estimator (k3 = 0).

    Source: document 002 ch. 5's conventional (Kali et al. 2016).

    Parameters:
        k1 [1/s] (per joint, default 15, in [0, ∞)): position error gain k1 — (5.12), Table 5.4
        k2 [1/s] (per joint, default 55.5, in [0, ∞)): velocity error gain k2 — (5.27), Table 5.4
        gamma [1/s] (per joint, default 2, in [0, ∞)): integral gain Γ (not in Table 5.4: ours, a slow integral next to k1) — (5.12)
        velocity_filter_hz [Hz] (scalar, default unset, in (0, ∞]): velocity filter the TDE pairs its commands with (unset: the trial's own velocity measurement)
        tde_smoothing_hz [Hz] (scalar, default 5, in (0, ∞]): first-order low-pass of both TDE terms (∞ = none)
    """

    def __init__(self, *, k1: PerJoint | None = None, k2: PerJoint | None = None, gamma: PerJoint | None = None, velocity_filter_hz: float | None = None, tde_smoothing_hz: float | None = None) -> None: ...

class AVSMC_R(Controller):
    """AVSMC-R: adaptive visual sliding-mode control with TDE and the recursive TDR term.

    Source: document 002 ch. 6, eqs. (6.6)–(6.27).
    Requires: cartesian_reference.
    Uses when available: camera.

    Parameters:
        k1 [1/s] (scalar, default 20, in [0, ∞)): Cartesian error gain k1 — (6.13), § 6.4.1
        k2 [1/s] (scalar, default 70, in [0, ∞)): sliding gain k2 — (6.23), § 6.4.1
        k3 (scalar, default 18, in [0, ∞)): switching gain k3 — (6.23), § 6.4.1
        k4 (per joint, default 0.5, in [0, ∞)): recursive term's gain k4 — (6.25), § 6.4.1
        kf (scalar, default 0.01, in (0, ∞)): kinematic adaptation gain k_f — (6.22), § 6.4.1
        beta (scalar, default 10, in [0, ∞)): dynamic adaptation constant β — (6.24), § 6.4.1
        filter [rad/s] (scalar, default 20, in (0, ∞)): Λ of the filtered regressor (not in the thesis: ASSUMED) — (6.6)
        k_null_p [1/s²] (scalar, default 25, in [0, ∞)): null-space posture stiffness (ours)
        k_null_d [1/s] (scalar, default 10, in [0, ∞)): null-space posture damping (ours)
        velocity_filter_hz [Hz] (scalar, default unset, in (0, ∞]): velocity filter the TDE pairs its commands with (unset: the trial's own velocity measurement)
        tde_smoothing_hz [Hz] (scalar, default 5, in (0, ∞]): first-order low-pass of both TDE terms (∞ = none)
    """

    def __init__(self, *, k1: float | None = None, k2: float | None = None, k3: float | None = None, k4: PerJoint | None = None, kf: float | None = None, beta: float | None = None, filter: float | None = None, k_null_p: float | None = None, k_null_d: float | None = None, velocity_filter_hz: float | None = None, tde_smoothing_hz: float | None = None) -> None: ...

class AVSMC(Controller):
    """AVSMC: AVSMC-R without the recursive term (k4 = 0).

    Source: document 002 ch. 6, Table 6.4's "without".
    Requires: cartesian_reference.
    Uses when available: camera.

    Parameters:
        k1 [1/s] (scalar, default 20, in [0, ∞)): Cartesian error gain k1 — (6.13), § 6.4.1
        k2 [1/s] (scalar, default 70, in [0, ∞)): sliding gain k2 — (6.23), § 6.4.1
        k3 (scalar, default 18, in [0, ∞)): switching gain k3 — (6.23), § 6.4.1
        kf (scalar, default 0.01, in (0, ∞)): kinematic adaptation gain k_f — (6.22), § 6.4.1
        beta (scalar, default 10, in [0, ∞)): dynamic adaptation constant β — (6.24), § 6.4.1
        filter [rad/s] (scalar, default 20, in (0, ∞)): Λ of the filtered regressor (not in the thesis: ASSUMED) — (6.6)
        k_null_p [1/s²] (scalar, default 25, in [0, ∞)): null-space posture stiffness (ours)
        k_null_d [1/s] (scalar, default 10, in [0, ∞)): null-space posture damping (ours)
        velocity_filter_hz [Hz] (scalar, default unset, in (0, ∞]): velocity filter the TDE pairs its commands with (unset: the trial's own velocity measurement)
        tde_smoothing_hz [Hz] (scalar, default 5, in (0, ∞]): first-order low-pass of both TDE terms (∞ = none)
    """

    def __init__(self, *, k1: float | None = None, k2: float | None = None, k3: float | None = None, kf: float | None = None, beta: float | None = None, filter: float | None = None, k_null_p: float | None = None, k_null_d: float | None = None, velocity_filter_hz: float | None = None, tde_smoothing_hz: float | None = None) -> None: ...

class SlotineLi(Controller):
    """SlotineLi: adaptive control on the joint-torque regressor, τ = Y π̂ − K_D s, π̂̇ = −Γ Yᵀ s.

    Source: document 002 ch. 4's conventional (stand-in for Khan et al. 2016): Slotine & Li 1987.

    Parameters:
        lambda_ [1/s] (per joint, default 15, in [0, ∞)): sliding-surface slope Λ (ABTDE's k1)
        kd [N·m·s/rad] (per joint, default 150α·M0_ii(q0) (ABTDE's k2 in torque units), in [0, ∞)): sliding gain K_D
        gamma (scalar, default 0.05, in [0, ∞)): adaptation rate γ (Γ = γ·I; 0 freezes π̂ at the nominal parameters)
        project_mass (flag, default true, in [0, 1]): keep every body's mass estimate ≥ 0
    """

    def __init__(self, *, lambda_: PerJoint | None = None, kd: PerJoint | None = None, gamma: float | None = None, project_mass: bool | None = None) -> None: ...

class AdaptiveJacobian(Controller):
    """AdaptiveJacobian: adaptive Jacobian tracking with kinematic and dynamic parameter adaptation.

    Source: document 002 ch. 6's conventional: Cheah et al. 2006 (docs/controllers.md: how it differs).
    Requires: cartesian_reference.
    Uses when available: camera.

    Parameters:
        kp_x [N/m] (scalar, default 400, in [0, ∞)): Cartesian stiffness K_p
        kv_x [N·s/m] (scalar, default 40, in [0, ∞)): Cartesian damping K_v
        alpha [1/s] (scalar, default 10, in [0, ∞)): reference-velocity gain α
        kf (scalar, default 0.01, in (0, ∞)): kinematic adaptation constant 1/L_k
        gamma_d (scalar, default 0.05, in [0, ∞)): dynamic adaptation constant L_d
        filter [rad/s] (scalar, default 20, in (0, ∞)): filter Λ of the kinematic regressor
        k [N·m·s/rad] (per joint, default 20α·M0_ii(q0), in [0, ∞)): joint sliding gain K
    """

    def __init__(self, *, kp_x: float | None = None, kv_x: float | None = None, alpha: float | None = None, kf: float | None = None, gamma_d: float | None = None, filter: float | None = None, k: PerJoint | None = None) -> None: ...
