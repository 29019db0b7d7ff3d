//! Sliding-mode control with an exponential reaching law (Rahman et al.
//! 2013, cited by documents 000 and 002), on the nominal model:
//! e = q_d − q, s = ė + Λe, reaching law ṡ = −Q s − K sat(s/φ), hence
//! `τ = M(q)(q̈_d + Λė + Q s + K sat(s/φ)) + C(q, q̇)q̇ + G(q)`.
//! The boundary layer φ replaces sign(s) to limit chattering.

use super::{check_gains, ControlInput, Controller};
use crate::error::{Error, Result};
use crate::multibody::data::Data;
use crate::multibody::dynamics::rnea;
use crate::multibody::model::Model;

pub struct SmcExp {
    pub lambda: Vec<f64>,
    pub q: Vec<f64>,
    pub k: Vec<f64>,
    pub phi: f64,
    v: Vec<f64>,
    s: Vec<f64>,
}

impl SmcExp {
    pub fn new(lambda: Vec<f64>, q: Vec<f64>, k: Vec<f64>, phi: f64) -> SmcExp {
        SmcExp { lambda, q, k, phi, v: Vec::new(), s: Vec::new() }
    }
}

impl Controller for SmcExp {
    fn name(&self) -> &str {
        "SMCExp"
    }

    fn reset(&mut self, model: &Model) -> Result<()> {
        let n = model.dof();
        check_gains("lambda", &self.lambda, n)?;
        check_gains("q", &self.q, n)?;
        check_gains("k", &self.k, n)?;
        if self.phi.is_nan() || self.phi <= 0.0 {
            return Err(Error::argument("phi", format!("boundary layer {} must be > 0", self.phi)));
        }
        self.v = vec![0.0; n];
        self.s = vec![0.0; n];
        Ok(())
    }

    fn step(&mut self, x: &ControlInput<'_>, model: &Model, data: &mut Data, out: &mut [f64]) -> Result<()> {
        for i in 0..model.dof() {
            let (e, de) = (x.q_des[i] - x.q[i], x.qd_des[i] - x.qd[i]);
            let s = de + self.lambda[i] * e;
            self.s[i] = s;
            self.v[i] =
                x.qdd_des[i] + self.lambda[i] * de + self.q[i] * s + self.k[i] * (s / self.phi).clamp(-1.0, 1.0);
        }
        let tau = rnea(model, data, x.q, x.qd, &self.v, &[])?;
        out.copy_from_slice(tau.as_slice());
        Ok(())
    }

    fn log_names(&self) -> Vec<String> {
        (0..self.s.len()).map(|i| format!("s_{i}")).collect()
    }

    fn log(&self, out: &mut [f64]) {
        out.copy_from_slice(&self.s);
    }
}
