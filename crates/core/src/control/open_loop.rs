//! Open loop: the nominal inverse dynamics along the reference,
//! τ = M(θ_d)θ̈_d + C(θ_d, θ̇_d)θ̇_d + G(θ_d), with no feedback (document 001's
//! mass-variation comparison).

use super::{ControlInput, Controller};
use crate::error::Result;
use crate::multibody::data::Data;
use crate::multibody::dynamics::rnea;
use crate::multibody::model::Model;

#[derive(Default)]
pub struct OpenLoop;

impl Controller for OpenLoop {
    fn name(&self) -> &str {
        "OpenLoop"
    }

    fn reset(&mut self, _model: &Model) -> Result<()> {
        Ok(())
    }

    fn step(&mut self, x: &ControlInput<'_>, model: &Model, data: &mut Data, out: &mut [f64]) -> Result<()> {
        let tau = rnea(model, data, x.q_des, x.qd_des, x.qdd_des, &[])?;
        out.copy_from_slice(tau.as_slice());
        Ok(())
    }
}
