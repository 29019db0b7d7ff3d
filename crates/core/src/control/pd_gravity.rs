//! PD with gravity compensation on the nominal model:
//! `τ = K_p (q_d − q) + K_d (q̇_d − q̇) + G(q)`.

use super::{check_gains, ControlInput, Controller};
use crate::error::Result;
use crate::multibody::data::Data;
use crate::multibody::dynamics::{crba, gravity};
use crate::multibody::model::Model;

pub struct PdGravity {
    pub kp: Vec<f64>,
    pub kd: Vec<f64>,
}

impl PdGravity {
    /// Per-joint gains (N·m/rad, N·m·s/rad).
    pub fn new(kp: Vec<f64>, kd: Vec<f64>) -> PdGravity {
        PdGravity { kp, kd }
    }

    /// Gains giving each joint, alone, a critically damped response at `wn`
    /// (rad/s) with its nominal inertia M_ii(q).
    pub fn with_bandwidth(model: &Model, q: &[f64], wn: f64) -> Result<PdGravity> {
        let mut d = Data::new(model);
        let m = crba(model, &mut d, q)?;
        let diag: Vec<f64> = (0..model.dof()).map(|i| m[(i, i)]).collect();
        Ok(PdGravity::new(diag.iter().map(|m| m * wn * wn).collect(), diag.iter().map(|m| 2.0 * m * wn).collect()))
    }
}

impl Controller for PdGravity {
    fn name(&self) -> &str {
        "PDGravity"
    }

    fn reset(&mut self, model: &Model) -> Result<()> {
        check_gains("kp", &self.kp, model.dof())?;
        check_gains("kd", &self.kd, model.dof())
    }

    fn step(&mut self, x: &ControlInput<'_>, model: &Model, data: &mut Data, out: &mut [f64]) -> Result<()> {
        let g = gravity(model, data, x.q)?;
        for i in 0..model.dof() {
            out[i] = self.kp[i] * (x.q_des[i] - x.q[i]) + self.kd[i] * (x.qd_des[i] - x.qd[i]) + g[i];
        }
        Ok(())
    }
}
