//! Transparency (free motion, document 002 ch. 3 scenario 3): the robot
//! should not be felt. τ = G0(q) + F̂(q̇): the nominal gravity and the drives'
//! nominal friction (smoothed sign, ε = 0.02 rad/s), no position feedback —
//! what is left for the wearer is the robot's inertia and the model's errors
//! (the interaction-force RMS of a trial measures how much is felt). An
//! admittance mode (`active::Mode::Intention`) hides the inertia as well.

use super::{ControlInput, Controller};
use crate::error::Result;
use crate::filters::smooth_sign;
use crate::multibody::data::Data;
use crate::multibody::dynamics::gravity;
use crate::multibody::model::Model;

pub struct Transparent;

impl Controller for Transparent {
    fn name(&self) -> &str {
        "Transparent"
    }

    fn reset(&mut self, _model: &Model) -> Result<()> {
        Ok(())
    }

    fn step(&mut self, x: &ControlInput<'_>, model: &Model, data: &mut Data, out: &mut [f64]) -> Result<()> {
        let g = gravity(model, data, x.q)?;
        for (i, j) in model.joints.iter().enumerate() {
            let f = &j.drive.friction;
            out[i] = g[i] + f.coulomb * smooth_sign(x.qd[i], 0.02) + f.viscous * x.qd[i];
        }
        Ok(())
    }
}
