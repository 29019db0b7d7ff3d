//! Zero command: the robot is passive (for free-motion and transparency checks).

use super::params::{BuildContext, Params};
use super::registry::ControllerSpec;
use super::{ControlContext, ControlInput, Controller, Needs};
use crate::error::Result;
use crate::multibody::data::Data;
use crate::multibody::model::Model;

/// Registry entry.
pub const SPEC: ControllerSpec = ControllerSpec {
    name: "ZeroTorque",
    file: file!(),
    source: "baseline: no command",
    summary: "τ = 0: the robot is passive",
    params: &[],
    needs: Needs::JOINTS,
    build,
};

fn build(_: &Params, _: &BuildContext<'_>) -> Result<Box<dyn Controller>> {
    Ok(Box::new(ZeroTorque))
}

/// The law of the module docs.
#[derive(Default)]
pub struct ZeroTorque;

impl Controller for ZeroTorque {
    fn name(&self) -> &str {
        SPEC.name
    }

    fn configure(&mut self, _ctx: &ControlContext<'_>) -> Result<()> {
        Ok(())
    }

    fn reset(&mut self) {}

    fn step(&mut self, _x: &ControlInput<'_>, _model: &Model, _data: &mut Data, out: &mut [f64]) -> Result<()> {
        out.fill(0.0);
        Ok(())
    }
}
