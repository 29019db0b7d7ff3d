//! The reusable workspace of a [`Model`]: every buffer an algorithm needs,
//! sized once, so that no algorithm allocates after `Data::new`.

use nalgebra::{DMatrix, DVector, Matrix3, Matrix6, Matrix6xX, Vector3, Vector6};

use crate::multibody::model::Model;
use crate::multibody::spatial::{Force, Inertia, Motion, SE3};

#[derive(Clone, Debug)]
pub struct Data {
    /// Joint placements in the parent joint frame at the current q.
    pub li_m_i: Vec<SE3>,
    /// Joint placements in the base (world) frame.
    pub o_m_i: Vec<SE3>,
    /// Body velocities, accelerations and forces in joint frames.
    pub v: Vec<Motion>,
    pub a: Vec<Motion>,
    pub f: Vec<Force>,
    /// World-frame joint motion subspaces S_i, their time derivatives and body twists.
    pub o_s: Vec<Motion>,
    pub o_ds: Vec<Motion>,
    pub o_v: Vec<Motion>,
    /// Composite rigid-body inertias (joint frames for CRBA, world frame for C).
    pub ic: Vec<Inertia>,
    /// Composite Coriolis factors B = [[0, [a]×], [0, D]] (world frame), see `coriolis.rs`.
    pub b_a: Vec<Vector3<f64>>,
    pub b_d: Vec<Matrix3<f64>>,
    /// Articulated-body inertias and bias forces (ABA).
    pub ia: Vec<Matrix6<f64>>,
    pub pa: Vec<Vector6<f64>>,
    pub u: Vec<Vector6<f64>>,
    pub d: Vec<f64>,
    pub uu: Vec<f64>,
    /// External forces per joint body, joint frame.
    pub fext: Vec<Force>,
    pub tau: DVector<f64>,
    pub qdd: DVector<f64>,
    pub g: DVector<f64>,
    pub m: DMatrix<f64>,
    pub c: DMatrix<f64>,
    /// Frame Jacobian and its time derivative, 6×n, `[linear; angular]`, world-aligned.
    pub j: Matrix6xX<f64>,
    pub dj: Matrix6xX<f64>,
    /// Joint-torque regressor, n × 10n.
    pub y: DMatrix<f64>,
    /// Velocity argument of the regressor evaluations inside `slotine_li_regressor`.
    pub qd_sl: Vec<f64>,
}

impl Data {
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
