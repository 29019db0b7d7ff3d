//! Open loop: the nominal inverse dynamics along the reference,
//! τ = M(θ_d)θ̈_d + C(θ_d, θ̇_d)θ̇_d + G(θ_d), with no feedback (document 001's
//! mass-variation comparison).

use super::params::{BuildContext, Params};
use super::registry::ControllerSpec;
use super::{ControlContext, ControlInput, Controller, Needs};
use crate::error::Result;
use crate::multibody::data::Data;
use crate::multibody::dynamics::rnea;
use crate::multibody::model::Model;

/// Registry entry.
pub const SPEC: ControllerSpec = ControllerSpec {
    name: "OpenLoop",
    file: file!(),
    source: "baseline: document 001's mass-variation comparison",
    summary: "τ = M(q_d)q̈_d + C(q_d, q̇_d)q̇_d + G(q_d), no feedback",
    params: &[],
    needs: Needs::JOINTS,
    build,
};

fn build(_: &Params, _: &BuildContext<'_>) -> Result<Box<dyn Controller>> {
    Ok(Box::new(OpenLoop))
}

/// The law of the module docs.
#[derive(Default)]
pub struct OpenLoop;

impl Controller for OpenLoop {
    fn name(&self) -> &str {
        SPEC.name
    }

    fn configure(&mut self, _ctx: &ControlContext<'_>) -> Result<()> {
        Ok(())
    }

    fn reset(&mut self) {}

    fn step(&mut self, x: &ControlInput<'_>, model: &Model, data: &mut Data, out: &mut [f64]) -> Result<()> {
        let tau = rnea(model, data, x.q_des, x.qd_des, x.qdd_des, &[])?;
        out.copy_from_slice(tau.as_slice());
        Ok(())
    }
}
