//! Zero command: the robot is passive (for free-motion and transparency checks).

use super::{ControlInput, Controller};
use crate::error::Result;
use crate::multibody::data::Data;
use crate::multibody::model::Model;

#[derive(Default)]
pub struct ZeroTorque;

impl Controller for ZeroTorque {
    fn name(&self) -> &str {
        "ZeroTorque"
    }

    fn reset(&mut self, _model: &Model) -> Result<()> {
        Ok(())
    }

    fn step(&mut self, _x: &ControlInput<'_>, _model: &Model, _data: &mut Data, out: &mut [f64]) -> Result<()> {
        out.fill(0.0);
        Ok(())
    }
}
