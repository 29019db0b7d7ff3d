//! The reusable workspace of a [`Model`]: every buffer an algorithm needs,
//! sized once, so that no algorithm allocates after `Data::new`.

use nalgebra::{DMatrix, DVector, Matrix3, Matrix6, Matrix6xX, Vector3, Vector6};

use crate::multibody::model::Model;
use crate::multibody::spatial::{Force, Inertia, Motion, SE3};

/// Buffers of every algorithm for one [`Model`], indexed by joint. Results
/// (`tau`, `qdd`, `g`, `m`, `c`, `j`, `dj`, `y`) are valid after the call that
/// fills them; the other fields are intermediates.
#[derive(Clone, Debug)]
pub struct Data {
    /// Joint placements in the parent joint frame at the current q.
    pub li_m_i: Vec<SE3>,
    /// Joint placements in the base (world) frame.
    pub o_m_i: Vec<SE3>,
    /// Body twists in joint frames (RNEA, kinetic energy).
    pub v: Vec<Motion>,
    /// Body spatial accelerations, gravity included: joint frames in RNEA, world frame in ABA.
    pub a: Vec<Motion>,
    /// Body spatial forces in joint frames (RNEA).
    pub f: Vec<Force>,
    /// World-frame joint motion subspaces S_i (unit twist of joint i).
    pub o_s: Vec<Motion>,
    /// Their time derivatives `Ṡ_i = v_i × S_i`, world frame.
    pub o_ds: Vec<Motion>,
    /// World-frame body twists v_i.
    pub o_v: Vec<Motion>,
    /// Composite rigid-body inertias (joint frames for CRBA, world frame for C).
    pub ic: Vec<Inertia>,
    /// Vector `a` of the composite Coriolis factors `B = [[0, [a]×], [0, D]]` (world frame), see `coriolis.rs`.
    pub b_a: Vec<Vector3<f64>>,
    /// Block `D` of the composite Coriolis factors B (world frame).
    pub b_d: Vec<Matrix3<f64>>,
    /// Articulated-body inertias, world frame (ABA).
    pub ia: Vec<Matrix6<f64>>,
    /// Articulated-body bias forces `[linear; angular]`, world frame (ABA).
    pub pa: Vec<Vector6<f64>>,
    /// `U_i = IA_i·S_i` (ABA).
    pub u: Vec<Vector6<f64>>,
    /// `D_i = S_iᵀ·U_i` plus armature, kg·m² (ABA).
    pub d: Vec<f64>,
    /// `u_i = τ_i − S_iᵀ·pA_i`, N·m (ABA).
    pub uu: Vec<f64>,
    /// External forces per joint body, joint frame.
    pub fext: Vec<Force>,
    /// Joint torques from `rnea` or `nonlinear_effects`, N·m.
    pub tau: DVector<f64>,
    /// Joint accelerations from `aba`, rad/s².
    pub qdd: DVector<f64>,
    /// Generalized gravity G(q) from `gravity`, N·m.
    pub g: DVector<f64>,
    /// Joint-space mass matrix M(q) from `crba`, n×n.
    pub m: DMatrix<f64>,
    /// Coriolis matrix C(q, q̇) from `coriolis_matrix`, n×n.
    pub c: DMatrix<f64>,
    /// Frame Jacobian, 6×n, `[linear; angular]`, world-aligned.
    pub j: Matrix6xX<f64>,
    /// Time derivative J̇ of the frame Jacobian, 6×n, same convention as `j`.
    pub dj: Matrix6xX<f64>,
    /// Joint-torque regressor, n × 10n.
    pub y: DMatrix<f64>,
    /// Velocity argument of the regressor evaluations inside `slotine_li_regressor`.
    pub qd_sl: Vec<f64>,
    /// Per body, its ten parameter forces (world axes) combined over those evaluations.
    pub sl_f: Vec<[Force; 10]>,
    /// Per body, Σ s_j S_j over its supporting joints (`slotine_li_products`).
    pub sl_w: Vec<Motion>,
}

impl Data {
    /// A workspace sized for `model` (the only allocation).
    pub fn new(model: &Model) -> Data {
        let n = model.dof();
        Data {
            li_m_i: vec![SE3::identity(); n],
            o_m_i: vec![SE3::identity(); n],
            v: vec![Motion::zero(); n],
            a: vec![Motion::zero(); n],
            f: vec![Force::zero(); n],
            o_s: vec![Motion::zero(); n],
            o_ds: vec![Motion::zero(); n],
            o_v: vec![Motion::zero(); n],
            ic: vec![Inertia::zero(); n],
            b_a: vec![Vector3::zeros(); n],
            b_d: vec![Matrix3::zeros(); n],
            ia: vec![Matrix6::zeros(); n],
            pa: vec![Vector6::zeros(); n],
            u: vec![Vector6::zeros(); n],
            d: vec![0.0; n],
            uu: vec![0.0; n],
            fext: vec![Force::zero(); n],
            tau: DVector::zeros(n),
            qdd: DVector::zeros(n),
            g: DVector::zeros(n),
            m: DMatrix::zeros(n, n),
            c: DMatrix::zeros(n, n),
            j: Matrix6xX::zeros(n),
            dj: Matrix6xX::zeros(n),
            y: DMatrix::zeros(n, 10 * n),
            qd_sl: vec![0.0; n],
            sl_f: vec![[Force::zero(); 10]; n],
            sl_w: vec![Motion::zero(); n],
        }
    }
}

/// A workspace made for another model would index out of bounds: refuse it.
#[inline]
pub(crate) fn check_workspace(model: &Model, data: &Data) -> crate::error::Result<()> {
    let n = model.dof();
    if data.v.len() != n || data.y.ncols() != 10 * n {
        return Err(crate::error::Error::argument(
            "data",
            format!("workspace was created for a model with {} joints, this model has {n}", data.v.len()),
        ));
    }
    Ok(())
}
