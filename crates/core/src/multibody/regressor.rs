//! Joint-torque regressor: τ = Y(q, q̇, q̈)·π, π the ten inertial parameters of
//! every moving body in Pinocchio's order (`Model::inertial_parameters`).
//! Gravity is included, reflected rotor inertia (armature) is not (it is not
//! a link parameter), matching Pinocchio's `computeJointTorqueRegressor`.
//!
//! A body's spatial force `f = I a + v ×* (I v)` is linear in its ten
//! parameters; its 6×10 block A(v, a) is written out column by column below,
//! moved once to world axes, and then `Y[j, block i] = S_jᵀ·A_i` for every
//! joint j supporting body i (S_j in world axes too), so no force travels
//! the chain joint by joint.
//!
//! `slotine_li_regressor` builds the regressor of the Slotine–Li adaptive law,
//! `Y_SL·π = M(q)q̈_r + C(q, q̇)q̇_r + G(q)`, from two evaluations of this one.

use nalgebra::{DMatrix, Vector3};

use crate::error::{check_vector, Error, Result};
use crate::multibody::data::{check_workspace, Data};
use crate::multibody::dynamics::{axis_motion, rnea_forward};
use crate::multibody::kinematics::forward_kinematics_unchecked;
use crate::multibody::model::Model;
use crate::multibody::spatial::{Force, Motion};

/// Columns of A(v, a) for the parameters `[m, hx, hy, hz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]`.
#[inline]
fn parameter_forces(v: &Motion, a: &Motion) -> [Force; 10] {
    let (vl, w) = (v.lin, v.ang);
    let (al, alpha) = (a.lin, a.ang);
    let mut out = [Force::zero(); 10];
    // Mass: f = (a + ω × v, 0).
    out[0] = Force { lin: al + w.cross(&vl), ang: Vector3::zeros() };
    // First moment h = e_k: I a = (−e×α, e×a), I v = (−e×ω, e×v), plus v ×* (I v).
    for k in 0..3 {
        let e = Vector3::ith(k, 1.0);
        let (pl, pa) = (-e.cross(&w), e.cross(&vl));
        out[1 + k] = Force { lin: -e.cross(&alpha) + w.cross(&pl), ang: e.cross(&al) + w.cross(&pa) + vl.cross(&pl) };
    }
    // Rotational inertia about the origin, symmetric basis E: f = (0, Eα + ω × Eω).
    let sym = |r: usize, c: usize, x: &Vector3<f64>| -> Vector3<f64> {
        let mut y = Vector3::zeros();
        y[r] += x[c];
        if r != c {
            y[c] += x[r];
        }
        y
    };
    for (k, (r, c)) in [(0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2)].into_iter().enumerate() {
        out[4 + k] = Force { lin: Vector3::zeros(), ang: sym(r, c, &alpha) + w.cross(&sym(r, c, &w)) };
    }
    out
}

/// Joint-torque regressor Y(q, q̇, q̈), n × 10n, into `data.y`:
/// `Y·π = M(q)q̈ + C(q, q̇)q̇ + G(q)` without armature, π from
/// [`Model::inertial_parameters`].
pub fn joint_torque_regressor<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
) -> Result<&'d DMatrix<f64>> {
    let n = model.dof();
    check_workspace(model, data)?;
    check_vector("q", q, n)?;
    check_vector("qd", qd, n)?;
    check_vector("qdd", qdd, n)?;
    forward_kinematics_unchecked(model, data, q);
    rnea_forward(model, data, qd, Some(qdd));
    data.y.fill(0.0);
    for j in 0..n {
        data.o_s[j] = data.o_m_i[j].act_motion(&axis_motion(&model.joints[j].axis));
    }
    for i in 0..n {
        let omi = data.o_m_i[i];
        let world = parameter_forces(&data.v[i], &data.a[i]).map(|f| omi.act_force(&f));
        for &j in &model.joints[i].support {
            let s = data.o_s[j];
            for (k, f) in world.iter().enumerate() {
                data.y[(j, 10 * i + k)] = s.dot(f);
            }
        }
    }
    Ok(&data.y)
}

/// Slotine–Li regressor into `out` (n × 10n, the shape of `data.y`):
/// `Y_SL·π = M(q)q̈_r + C(q, q̇)q̇_r + G(q)` for every π, C the Christoffel
/// Coriolis matrix of `coriolis.rs` (the one that makes Ṁ − 2C skew, which
/// the adaptive law's Lyapunov argument needs).
///
/// With Christoffel symbols, h(a, b) = C(q, a)b is symmetric bilinear and
/// Y(q, v, a)π = M a + h(v, v) + G. Polarisation, h(q̇, q̇_r) = ¼(h₊ − h₋)
/// with h± = h(q̇ ± q̇_r, q̇ ± q̇_r), and h(cv, cv) = c²h(v, v) give
/// `Y_SL = 2·Y(q, (q̇ + q̇_r)/√8, q̈_r) − Y(q, (q̇ − q̇_r)/2, q̈_r)`:
/// 2(M q̈_r + ⅛h₊ + G) − (M q̈_r + ¼h₋ + G) = M q̈_r + ¼(h₊ − h₋) + G,
/// so M q̈_r and G appear exactly once, in two evaluations instead of the
/// five of the direct form Y(q, 0, q̈_r) + ½[Y(q̇ + q̇_r) − Y(q̇) − Y(q̇_r) + Y(0)]
/// (velocity-only terms at q̈ = 0).
/// Like `joint_torque_regressor`, armature is not included.
pub fn slotine_li_regressor(
    model: &Model,
    data: &mut Data,
    q: &[f64],
    qd: &[f64],
    qd_r: &[f64],
    qdd_r: &[f64],
    out: &mut DMatrix<f64>,
) -> Result<()> {
    let n = model.dof();
    if out.nrows() != n || out.ncols() != 10 * n {
        return Err(Error::argument(
            "out",
            format!("expected shape ({n}, {}), got ({}, {})", 10 * n, out.nrows(), out.ncols()),
        ));
    }
    slotine_li_forces(model, data, q, qd, qd_r, qdd_r)?;
    out.fill(0.0);
    for i in 0..n {
        for &j in &model.joints[i].support {
            let s = data.o_s[j];
            for (k, f) in data.sl_f[i].iter().enumerate() {
                out[(j, 10 * i + k)] = s.dot(f);
            }
        }
    }
    Ok(())
}

/// The two products a Slotine–Li adaptive law takes from its regressor,
/// without forming it: `torque += Y_SL·π` and `grad = Y_SLᵀ·s` (the
/// adaptation's direction, [`descend_parameters`]), Y_SL as in
/// [`slotine_li_regressor`] (same passes, same parameter forces).
///
/// Y_SL[j, block i] = S_jᵀ·A_i for every joint j supporting body i, so
/// (Y_SL·π)_j = S_j · Σ_{i in j's subtree} A_i π_i, the bodies' forces summed
/// leaves to root, and (Y_SLᵀ·s)_i = A_iᵀ · Σ_{j supporting i} s_j S_j, a
/// twist summed root to leaves: O(n) where the regressor's projection is
/// O(n²), and no n × 10n matrix (issue 19: the regressor and its two
/// products were 9 % of the default suite's time). Equal to the products of
/// the regressor to rounding (crates/core/tests/properties.rs).
#[allow(clippy::too_many_arguments)]
pub fn slotine_li_products(
    model: &Model,
    data: &mut Data,
    q: &[f64],
    qd: &[f64],
    qd_r: &[f64],
    qdd_r: &[f64],
    pi: &[f64],
    s: &[f64],
    torque: &mut [f64],
    grad: &mut [f64],
) -> Result<()> {
    let n = model.dof();
    check_vector("pi", pi, 10 * n)?;
    check_vector("s", s, n)?;
    for (name, len, expected) in [("torque", torque.len(), n), ("grad", grad.len(), 10 * n)] {
        if len != expected {
            return Err(Error::argument(name, format!("expected {expected} values, got {len}")));
        }
    }
    slotine_li_forces(model, data, q, qd, qd_r, qdd_r)?;
    for i in 0..n {
        let mut f = Force::zero();
        for (k, a) in data.sl_f[i].iter().enumerate() {
            let p = pi[10 * i + k];
            f = Force { lin: f.lin + a.lin * p, ang: f.ang + a.ang * p };
        }
        data.f[i] = f;
    }
    for i in (0..n).rev() {
        let f = data.f[i];
        torque[i] += data.o_s[i].dot(&f);
        if let Some(p) = model.joints[i].parent {
            data.f[p] = data.f[p].add(&f);
        }
    }
    for i in 0..n {
        let w = model.joints[i].parent.map_or(Motion::zero(), |p| data.sl_w[p]).add(&data.o_s[i].scale(s[i]));
        data.sl_w[i] = w;
        for (k, a) in data.sl_f[i].iter().enumerate() {
            grad[10 * i + k] = w.dot(a);
        }
    }
    Ok(())
}

/// The Slotine–Li regressor's per-body parameter forces in world axes,
/// combined over its two evaluations, into `data.sl_f`; the world joint axes
/// into `data.o_s`.
fn slotine_li_forces(model: &Model, data: &mut Data, q: &[f64], qd: &[f64], qd_r: &[f64], qdd_r: &[f64]) -> Result<()> {
    let n = model.dof();
    check_workspace(model, data)?;
    check_vector("q", q, n)?;
    check_vector("qd", qd, n)?;
    check_vector("qd_r", qd_r, n)?;
    check_vector("qdd_r", qdd_r, n)?;
    // (sign of q̇_r, velocity scale, weight) of the two evaluations.
    const PASSES: [(f64, f64, f64); 2] = [(1.0, std::f64::consts::SQRT_2 / 4.0, 2.0), (-1.0, 0.5, -1.0)];
    // Both evaluations share q: one forward kinematics and one set of world
    // axes S_j. Their per-body parameter forces are combined (weights 2, −1)
    // before any projection onto the supporting axes, so that runs once. The
    // velocity buffer lives in `data`: moved out for the passes (no
    // allocation) and always put back.
    forward_kinematics_unchecked(model, data, q);
    for j in 0..n {
        data.o_s[j] = data.o_m_i[j].act_motion(&axis_motion(&model.joints[j].axis));
    }
    let mut v = std::mem::take(&mut data.qd_sl);
    let mut result = Ok(());
    for (pass, (sign, scale, weight)) in PASSES.into_iter().enumerate() {
        v.clear();
        v.extend(qd.iter().zip(qd_r).map(|(a, b)| scale * (a + sign * b)));
        if let Err(e) = check_vector(if pass == 0 { "(qd + qd_r)/√8" } else { "(qd - qd_r)/2" }, &v, n) {
            result = Err(e);
            break;
        }
        rnea_forward(model, data, &v, Some(qdd_r));
        for i in 0..n {
            let omi = data.o_m_i[i];
            let forces = parameter_forces(&data.v[i], &data.a[i]);
            for (k, f) in forces.iter().enumerate() {
                let w = omi.act_force(f);
                let w = Force { lin: w.lin * weight, ang: w.ang * weight };
                data.sl_f[i][k] = if pass == 0 { w } else { data.sl_f[i][k].add(&w) };
            }
        }
    }
    data.qd_sl = v;
    result
}

/// π̂ ← π̂ − rate·grad (an explicit Euler step of π̂̇ = −ΓY_SLᵀs, Γ = γ·I,
/// rate = γ·dt, grad from [`slotine_li_products`]), masses kept ≥ 0 when
/// `project_mass` (the Euclidean projection onto {m ≥ 0}, each body's first
/// parameter, which never moves π̂ away from a physical π).
pub fn descend_parameters(grad: &[f64], rate: f64, project_mass: bool, pi: &mut [f64]) {
    for (p, g) in pi.iter_mut().zip(grad) {
        *p -= rate * g;
    }
    if project_mass {
        for m in pi.iter_mut().step_by(10) {
            *m = m.max(0.0);
        }
    }
}
