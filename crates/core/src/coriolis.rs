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

use nalgebra::{DMatrix, Matrix6};

use crate::data::Data;
use crate::error::{check_vector, Result};
use crate::kinematics::world_motion_unchecked;
use crate::model::Model;
use crate::spatial::force_cross_matrix;

/// Coriolis matrix C(q, q̇), n×n.
pub fn coriolis_matrix<'d>(model: &Model, data: &'d mut Data, q: &[f64], qd: &[f64]) -> Result<&'d DMatrix<f64>> {
    let n = model.dof();
    check_vector("q", q, n)?;
    check_vector("qd", qd, n)?;
    world_motion_unchecked(model, data, q, Some(qd));
    for i in 0..n {
        let oi = model.joints[i].body.transformed(&data.o_m_i[i]);
        let v = data.o_v[i];
        let im = oi.matrix();
        let vx = v.cross_matrix();
        let h = oi.mul_motion(&v);
        data.ic[i] = oi;
        data.bc[i] = (-(vx.transpose() * im) - im * vx + force_cross_matrix(&h)) * 0.5;
    }
    for i in (0..n).rev() {
        if let Some(p) = model.joints[i].parent {
            let (ic, bc) = (data.ic[i], data.bc[i]);
            data.ic[p] = data.ic[p].add(&ic);
            data.bc[p] += bc;
        }
    }
    data.c.fill(0.0);
    for i in 0..n {
        let s_i = data.o_s[i].to_vector();
        let ic: Matrix6<f64> = data.ic[i].matrix();
        // Row contributions for j ∈ support(i): a·Ṡ_j + b·S_j.
        let a = ic * s_i;
        let b = data.bc[i].transpose() * s_i;
        // Column contributions for strict ancestors of i: S_k·F_i.
        let f = ic * data.o_ds[i].to_vector() + data.bc[i] * s_i;
        for &j in &model.joints[i].support {
            data.c[(i, j)] = a.dot(&data.o_ds[j].to_vector()) + b.dot(&data.o_s[j].to_vector());
            if j != i {
                data.c[(j, i)] = data.o_s[j].to_vector().dot(&f);
            }
        }
    }
    Ok(&data.c)
}
