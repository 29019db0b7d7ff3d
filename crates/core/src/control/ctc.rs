//! Computed-torque control on the nominal model:
//! `τ = M(q)(q̈_d + K_d ė + K_p e) + C(q, q̇)q̇ + G(q)`, e = q_d − q,
//! evaluated as one RNEA with the commanded acceleration (same value as
//! M·v + C q̇ + G, half the cost of CRBA + nonlinear effects).

use super::{check_gains, ControlInput, Controller};
use crate::error::Result;
use crate::multibody::data::Data;
use crate::multibody::dynamics::rnea;
use crate::multibody::model::Model;

pub struct ComputedTorque {
    pub kp: Vec<f64>,
    pub kd: Vec<f64>,
    v: Vec<f64>,
}

impl ComputedTorque {
    /// Per-joint gains (1/s², 1/s).
    pub fn new(kp: Vec<f64>, kd: Vec<f64>) -> ComputedTorque {
        ComputedTorque { kp, kd, v: Vec::new() }
    }

    /// Critically damped error dynamics at natural frequency `wn` (rad/s).
    pub fn with_bandwidth(n: usize, wn: f64) -> ComputedTorque {
        ComputedTorque::new(vec![wn * wn; n], vec![2.0 * wn; n])
    }
}

impl Controller for ComputedTorque {
    fn name(&self) -> &str {
        "CTC"
    }

    fn reset(&mut self, model: &Model) -> Result<()> {
        check_gains("kp", &self.kp, model.dof())?;
        check_gains("kd", &self.kd, model.dof())?;
        self.v = vec![0.0; model.dof()];
        Ok(())
    }

    fn step(&mut self, x: &ControlInput<'_>, model: &Model, data: &mut Data, out: &mut [f64]) -> Result<()> {
        for i in 0..model.dof() {
            self.v[i] = x.qdd_des[i] + self.kd[i] * (x.qd_des[i] - x.qd[i]) + self.kp[i] * (x.q_des[i] - x.q[i]);
        }
        let tau = rnea(model, data, x.q, x.qd, &self.v, &[])?;
        out.copy_from_slice(tau.as_slice());
        Ok(())
    }
}
