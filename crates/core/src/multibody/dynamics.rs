//! Inverse dynamics (RNEA), mass matrix (CRBA), gravity and forward dynamics
//! (ABA) over a [`Model`] and its [`Data`], all in joint frames
//! (Featherstone, *Rigid Body Dynamics Algorithms*, 2008, ch. 5–7), in the
//! convention `M(q)q̈ + C(q,q̇)q̇ + G(q) = τ + Σ Jᵀ·w_ext`.
//!
//! Reflected rotor inertia (`Drive::armature`) is added on M's diagonal, as
//! Pinocchio's `model.armature` is.

use nalgebra::{DMatrix, DVector, Vector3};

use crate::error::{check_vector, Error, Result};
use crate::multibody::data::{check_workspace, Data};
use crate::multibody::kinematics::{
    check_wrenches, forward_kinematics_unchecked, load_wrenches, world_motion_unchecked, ExternalWrench,
};
use crate::multibody::model::Model;
use crate::multibody::spatial::Motion;

#[inline]
pub(crate) fn axis_motion(axis: &Vector3<f64>) -> Motion {
    Motion { lin: Vector3::zeros(), ang: *axis }
}

/// Base acceleration that stands in for gravity (a fictitious upward acceleration).
#[inline]
pub(crate) fn base_acceleration(model: &Model) -> Motion {
    Motion { lin: -model.gravity, ang: Vector3::zeros() }
}

/// RNEA forward pass: velocities, accelerations (with gravity) and body forces.
#[inline]
pub(crate) fn rnea_forward(model: &Model, data: &mut Data, qd: &[f64], qdd: Option<&[f64]>) {
    let a0 = base_acceleration(model);
    for i in 0..model.dof() {
        let j = &model.joints[i];
        let li = data.li_m_i[i];
        let s = axis_motion(&j.axis);
        let (vp, ap) = match j.parent {
            Some(p) => (data.v[p], data.a[p]),
            None => (Motion::zero(), a0),
        };
        let vj = s.scale(qd[i]);
        let v = li.act_inv_motion(&vp).add(&vj);
        let mut a = li.act_inv_motion(&ap).add(&v.cross_motion(&vj));
        if let Some(qdd) = qdd {
            a = a.add(&s.scale(qdd[i]));
        }
        data.v[i] = v;
        data.a[i] = a;
        let h = j.body.mul_motion(&v);
        data.f[i] = j.body.mul_motion(&a).add(&v.cross_force(&h));
    }
}

/// Inverse dynamics τ = M(q)q̈ + C(q,q̇)q̇ + G(q) − Σ Jᵀ·w_ext.
pub fn rnea<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
    ext: &[ExternalWrench],
) -> Result<&'d DVector<f64>> {
    let n = model.dof();
    check_workspace(model, data)?;
    check_vector("q", q, n)?;
    check_vector("qd", qd, n)?;
    check_vector("qdd", qdd, n)?;
    check_wrenches(model, ext)?;
    forward_kinematics_unchecked(model, data, q);
    rnea_forward(model, data, qd, Some(qdd));
    if !ext.is_empty() {
        load_wrenches(model, data, ext);
        for i in 0..n {
            data.f[i] = data.f[i].sub(&data.fext[i]);
        }
    }
    rnea_backward(model, data, Some(qdd));
    Ok(&data.tau)
}

#[inline]
fn rnea_backward(model: &Model, data: &mut Data, qdd: Option<&[f64]>) {
    for i in (0..model.dof()).rev() {
        let j = &model.joints[i];
        let rotor = qdd.map_or(0.0, |qdd| j.drive.armature * qdd[i]);
        data.tau[i] = axis_motion(&j.axis).dot(&data.f[i]) + rotor;
        if let Some(p) = j.parent {
            let fp = data.li_m_i[i].act_force(&data.f[i]);
            data.f[p] = data.f[p].add(&fp);
        }
    }
}

/// Generalized gravity G(q).
pub fn gravity<'d>(model: &Model, data: &'d mut Data, q: &[f64]) -> Result<&'d DVector<f64>> {
    let n = model.dof();
    check_workspace(model, data)?;
    check_vector("q", q, n)?;
    forward_kinematics_unchecked(model, data, q);
    let a0 = base_acceleration(model);
    for i in 0..n {
        let j = &model.joints[i];
        let ap = j.parent.map_or(a0, |p| data.a[p]);
        let a = data.li_m_i[i].act_inv_motion(&ap);
        data.a[i] = a;
        data.f[i] = j.body.mul_motion(&a);
    }
    for i in (0..n).rev() {
        let j = &model.joints[i];
        data.g[i] = axis_motion(&j.axis).dot(&data.f[i]);
        if let Some(p) = j.parent {
            let fp = data.li_m_i[i].act_force(&data.f[i]);
            data.f[p] = data.f[p].add(&fp);
        }
    }
    Ok(&data.g)
}

/// Nonlinear effects C(q,q̇)q̇ + G(q) (RNEA with q̈ = 0), into `data.tau`.
pub fn nonlinear_effects<'d>(model: &Model, data: &'d mut Data, q: &[f64], qd: &[f64]) -> Result<&'d DVector<f64>> {
    let n = model.dof();
    check_workspace(model, data)?;
    check_vector("q", q, n)?;
    check_vector("qd", qd, n)?;
    forward_kinematics_unchecked(model, data, q);
    rnea_forward(model, data, qd, None);
    rnea_backward(model, data, None);
    Ok(&data.tau)
}

/// Joint-space mass matrix M(q), symmetric, both triangles filled (CRBA).
pub fn crba<'d>(model: &Model, data: &'d mut Data, q: &[f64]) -> Result<&'d DMatrix<f64>> {
    let n = model.dof();
    check_workspace(model, data)?;
    check_vector("q", q, n)?;
    forward_kinematics_unchecked(model, data, q);
    for i in 0..n {
        data.ic[i] = model.joints[i].body;
    }
    for i in (0..n).rev() {
        let j = &model.joints[i];
        if let Some(p) = j.parent {
            let t = data.ic[i].transformed(&data.li_m_i[i]);
            data.ic[p] = data.ic[p].add(&t);
        }
    }
    for i in 0..n {
        let j = &model.joints[i];
        let s = axis_motion(&j.axis);
        let mut f = data.ic[i].mul_motion(&s);
        data.m[(i, i)] = s.dot(&f) + j.drive.armature;
        let mut k = i;
        while let Some(p) = model.joints[k].parent {
            f = data.li_m_i[k].act_force(&f);
            k = p;
            let mij = axis_motion(&model.joints[k].axis).dot(&f);
            data.m[(k, i)] = mij;
            data.m[(i, k)] = mij;
        }
    }
    Ok(&data.m)
}

/// Forward dynamics q̈ = M⁻¹(τ − C q̇ − G + Σ Jᵀ·w_ext), articulated-body
/// algorithm in the world frame (as Pinocchio 3 does): articulated inertias
/// then add up the tree without any frame change, which halves the cost of
/// the joint-frame version.
pub fn aba<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &[f64],
    qd: &[f64],
    tau: &[f64],
    ext: &[ExternalWrench],
) -> Result<&'d DVector<f64>> {
    aba_with_diagonal(model, data, q, qd, tau, ext, None)
}

/// [`aba`] of the mass matrix plus `diagonal` (kg·m² per joint, as an
/// armature): what a linearly implicit step of joint-local stiffness k and
/// damping b adds (h·b + h²·k, `Plant::step`), so that they need no small step.
pub fn aba_with_diagonal<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &[f64],
    qd: &[f64],
    tau: &[f64],
    ext: &[ExternalWrench],
    diagonal: Option<&[f64]>,
) -> Result<&'d DVector<f64>> {
    let n = model.dof();
    if let Some(extra) = diagonal {
        check_vector("diagonal", extra, n)?;
    }
    check_workspace(model, data)?;
    check_vector("q", q, n)?;
    check_vector("qd", qd, n)?;
    check_vector("tau", tau, n)?;
    check_wrenches(model, ext)?;
    world_motion_unchecked(model, data, q, Some(qd));
    if !ext.is_empty() {
        load_wrenches(model, data, ext);
    }
    // Pass 1: world inertias, bias forces and velocity-product accelerations c_i = Ṡ_i q̇_i (in data.a).
    for i in 0..n {
        let oi = model.joints[i].body.transformed(&data.o_m_i[i]);
        let v = data.o_v[i];
        let mut pa = v.cross_force(&oi.mul_motion(&v));
        if !ext.is_empty() {
            pa = pa.sub(&data.o_m_i[i].act_force(&data.fext[i]));
        }
        data.ia[i] = oi.matrix();
        data.pa[i] = pa.to_vector();
        data.a[i] = data.o_ds[i].scale(qd[i]);
    }
    // Pass 2: articulated inertias, leaves to root.
    for i in (0..n).rev() {
        let s = data.o_s[i].to_vector();
        let u = data.ia[i] * s;
        let d = s.dot(&u) + model.joints[i].drive.armature + diagonal.map_or(0.0, |x| x[i]);
        // Singular when the joint moves (numerically) no inertia: d is then
        // round-off next to the articulated inertia's own scale.
        let scale = data.ia[i].diagonal().amax();
        if !(d > 1e-13 * scale && d.is_finite()) {
            return Err(Error::Numerical(format!(
                "forward dynamics: the mass matrix is singular (joint '{}' moves no inertia about its axis at this state)",
                model.joints[i].name
            )));
        }
        let uu = tau[i] - s.dot(&data.pa[i]);
        data.u[i] = u;
        data.d[i] = d;
        data.uu[i] = uu;
        if let Some(p) = model.joints[i].parent {
            let ia = data.ia[i] - u * (u.transpose() / d);
            let pa = data.pa[i] + ia * data.a[i].to_vector() + u * (uu / d);
            data.ia[p] += ia;
            data.pa[p] += pa;
        }
    }
    // Pass 3: accelerations, root to leaves.
    let a0 = base_acceleration(model);
    for i in 0..n {
        let ap = model.joints[i].parent.map_or(a0, |p| data.a[p]);
        let a = ap.add(&data.a[i]);
        let qdd = (data.uu[i] - data.u[i].dot(&a.to_vector())) / data.d[i];
        data.qdd[i] = qdd;
        data.a[i] = a.add(&data.o_s[i].scale(qdd));
    }
    Ok(&data.qdd)
}

/// Kinetic energy ½ q̇ᵀ M(q) q̇ (J), from the body twists (armature included).
pub fn kinetic_energy(model: &Model, data: &mut Data, q: &[f64], qd: &[f64]) -> Result<f64> {
    check_workspace(model, data)?;
    check_vector("q", q, model.dof())?;
    check_vector("qd", qd, model.dof())?;
    forward_kinematics_unchecked(model, data, q);
    let mut e = 0.0;
    for i in 0..model.dof() {
        let j = &model.joints[i];
        let vj = axis_motion(&j.axis).scale(qd[i]);
        let v = match j.parent {
            Some(p) => data.li_m_i[i].act_inv_motion(&data.v[p]).add(&vj),
            None => vj,
        };
        data.v[i] = v;
        e += 0.5 * (v.dot(&j.body.mul_motion(&v)) + j.drive.armature * qd[i] * qd[i]);
    }
    Ok(e)
}

/// Gravitational potential energy −Σ m_i g·c_i (J), zero at the base origin.
pub fn potential_energy(model: &Model, data: &mut Data, q: &[f64]) -> Result<f64> {
    check_workspace(model, data)?;
    check_vector("q", q, model.dof())?;
    forward_kinematics_unchecked(model, data, q);
    let mut e = 0.0;
    for i in 0..model.dof() {
        let b = &model.joints[i].body;
        let x = &data.o_m_i[i];
        // World first moment of the body: R h + m p.
        let h = x.rot * b.h + x.trans * b.mass;
        e -= model.gravity.dot(&h);
    }
    Ok(e)
}
