//! Coriolis matrix C(q, q̇) built from the Christoffel symbols of M,
//! `C_ij = Σ_k ½(∂M_ij/∂q_k + ∂M_ik/∂q_j − ∂M_jk/∂q_i)·q̇_k`, so that
//! `Ṁ = C + Cᵀ` (Ṁ − 2C skew-symmetric) and `C·q̇` is the Coriolis/centrifugal
//! torque. This is the matrix Pinocchio's `computeCoriolisMatrix` returns.
//!
//! Computed without differentiating M, in O(n·depth), from the body-level
//! factorisation of Echeandia & Wensing ("Numerical methods to compute the
//! Coriolis matrix and Christoffel symbols for rigid-body systems", J. Comput.
//! Nonlinear Dynam. 2021): with world-frame quantities,
//! `C = Σ_k J_kᵀ (I_k J̇_k + B_k J_k)`, `B_k = ½[(v_k×*)I_k − I_k(v_k×) + (I_k v_k)×̄]`,
//! where `(f×̄)v = v×*f`. Splitting the sum over subtrees gives, with composite
//! `Iᶜ_i = Σ_{k∈sub(i)} I_k` and `Bᶜ_i` alike,
//! - `C_ij = S_i·(Iᶜ_i Ṡ_j + Bᶜ_i S_j)` for j an ancestor of i or i itself,
//! - `C_ij = S_i·(Iᶜ_j Ṡ_j + Bᶜ_j S_j)` for i a strict ancestor of j,
//! - 0 otherwise.

//!
//! B is never formed as a 6×6 matrix: with the world inertia written as
//! `I = [[m·1, −[h]×], [[h]×, I_o]]` (h = m·c) and the twist v = (v, ω), the
//! blocks of (v×*)I − I(v×) + (Iv)×̄ collapse (using `[h]×[ω]× − [ω]×[h]× = [h×ω]×`) to
//! `B = [[0, [a]×], [0, D]]`, `a = h×ω − m·v`,
//! `D = ½([ω]×I_o − I_o[ω]× − [v]×[h]× − [h]×[v]× − [I_oω + h×v]×)`,
//! so a body costs one 3-vector and one 3×3 matrix, and composites are sums.

use nalgebra::{DMatrix, Matrix3, Vector3, Vector6};

use crate::error::{check_vector, Result};
use crate::multibody::data::{check_workspace, Data};
use crate::multibody::kinematics::world_motion_unchecked;
use crate::multibody::model::Model;
use crate::multibody::spatial::{skew, Motion};

/// B·s for a composite (a, D).
#[inline]
fn b_times(a: &Vector3<f64>, d: &Matrix3<f64>, s: &Motion) -> Vector6<f64> {
    let lin = a.cross(&s.ang);
    let ang = d * s.ang;
    Vector6::new(lin.x, lin.y, lin.z, ang.x, ang.y, ang.z)
}

/// Bᵀ·s for a composite (a, D).
#[inline]
fn bt_times(a: &Vector3<f64>, d: &Matrix3<f64>, s: &Motion) -> Vector6<f64> {
    let ang = d.transpose() * s.ang - a.cross(&s.lin);
    Vector6::new(0.0, 0.0, 0.0, ang.x, ang.y, ang.z)
}

/// Coriolis matrix C(q, q̇), n×n.
pub fn coriolis_matrix<'d>(model: &Model, data: &'d mut Data, q: &[f64], qd: &[f64]) -> Result<&'d DMatrix<f64>> {
    let n = model.dof();
    check_workspace(model, data)?;
    check_vector("q", q, n)?;
    check_vector("qd", qd, n)?;
    world_motion_unchecked(model, data, q, Some(qd));
    for i in 0..n {
        let oi = model.joints[i].body.transformed(&data.o_m_i[i]);
        let v = data.o_v[i];
        let w = skew(&v.ang);
        let vs = skew(&v.lin);
        let hs = skew(&oi.h);
        let f_ang = oi.i_o * v.ang + oi.h.cross(&v.lin);
        data.ic[i] = oi;
        data.b_a[i] = oi.h.cross(&v.ang) - v.lin * oi.mass;
        data.b_d[i] = (w * oi.i_o - oi.i_o * w - vs * hs - hs * vs - skew(&f_ang)) * 0.5;
    }
    for i in (0..n).rev() {
        if let Some(p) = model.joints[i].parent {
            let (ic, ba, bd) = (data.ic[i], data.b_a[i], data.b_d[i]);
            data.ic[p] = data.ic[p].add(&ic);
            data.b_a[p] += ba;
            data.b_d[p] += bd;
        }
    }
    data.c.fill(0.0);
    for i in 0..n {
        let s_i = data.o_s[i];
        let (ic, ba, bd) = (data.ic[i], data.b_a[i], data.b_d[i]);
        // Row contributions for j ∈ support(i): (Iᶜ S_i)·Ṡ_j + (Bᶜᵀ S_i)·S_j.
        let a = ic.mul_motion(&s_i).to_vector();
        let b = bt_times(&ba, &bd, &s_i);
        // Column contributions for strict ancestors k of i: S_k·(Iᶜ Ṡ_i + Bᶜ S_i).
        let f = ic.mul_motion(&data.o_ds[i]).to_vector() + b_times(&ba, &bd, &s_i);
        for &j in &model.joints[i].support {
            let (sj, dsj) = (data.o_s[j].to_vector(), data.o_ds[j].to_vector());
            data.c[(i, j)] = a.dot(&dsj) + b.dot(&sj);
            if j != i {
                data.c[(j, i)] = sj.dot(&f);
            }
        }
    }
    Ok(&data.c)
}
