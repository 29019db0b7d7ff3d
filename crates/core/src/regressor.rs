//! Joint-torque regressor: τ = Y(q, q̇, q̈)·π, π the ten inertial parameters of
//! every moving body in Pinocchio's order (`Model::inertial_parameters`).
//! Gravity is included, reflected rotor inertia (armature) is not (it is not
//! a link parameter), matching Pinocchio's `computeJointTorqueRegressor`.
//!
//! A body's spatial force `f = I a + v ×* (I v)` is linear in its parameters,
//! so column k of its 6×10 block is the force of the unit parameter vector
//! e_k; the block then travels up the support chain like an RNEA force.

use nalgebra::DMatrix;

use crate::data::{check_workspace, Data};
use crate::dynamics::{axis_motion, rnea_forward};
use crate::error::{check_vector, Result};
use crate::kinematics::forward_kinematics_unchecked;
use crate::model::Model;
use crate::spatial::{Force, Inertia};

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
    for i in 0..n {
        let (v, a) = (data.v[i], data.a[i]);
        for k in 0..10 {
            let mut p = [0.0; 10];
            p[k] = 1.0;
            let unit = Inertia::from_parameters(&p);
            let h = unit.mul_motion(&v);
            let mut f: Force = unit.mul_motion(&a).add(&v.cross_force(&h));
            let mut j = i;
            loop {
                data.y[(j, 10 * i + k)] = axis_motion(&model.joints[j].axis).dot(&f);
                match model.joints[j].parent {
                    Some(p) => {
                        f = data.li_m_i[j].act_force(&f);
                        j = p;
                    }
                    None => break,
                }
            }
        }
    }
    Ok(&data.y)
}
