//! Transparency (free motion, document 002 ch. 3 scenario 3): the robot
//! should not be felt. τ = G0(q) + F̂(q̇): the nominal gravity and the drives'
//! nominal friction (smoothed sign, ε = 0.02 rad/s), no position feedback —
//! what is left for the wearer is the robot's inertia and the model's errors
//! (the interaction-force RMS of a trial measures how much is felt). An
//! admittance mode (`active::Mode::Intention`) hides the inertia as well.

use super::params::{BuildContext, Params};
use super::registry::ControllerSpec;
use super::{ControlContext, ControlInput, Controller, Needs};
use crate::error::Result;
use crate::filters::smooth_sign;
use crate::multibody::data::Data;
use crate::multibody::dynamics::gravity;
use crate::multibody::model::Model;

/// Registry entry.
pub const SPEC: ControllerSpec = ControllerSpec {
    name: "Transparent",
    file: file!(),
    source: "document 002 ch. 3 scenario 3 (free motion)",
    summary: "τ = G0(q) + F̂(q̇): nominal gravity and friction, no position feedback",
    params: &[],
    needs: Needs::JOINTS,
    build,
};

fn build(_: &Params, _: &BuildContext<'_>) -> Result<Box<dyn Controller>> {
    Ok(Box::new(Transparent))
}

/// The law of the module docs.
pub struct Transparent;

impl Controller for Transparent {
    fn name(&self) -> &str {
        SPEC.name
    }

    fn configure(&mut self, _ctx: &ControlContext<'_>) -> Result<()> {
        Ok(())
    }

    fn reset(&mut self) {}

    fn step(&mut self, x: &ControlInput<'_>, model: &Model, data: &mut Data, out: &mut [f64]) -> Result<()> {
        let g = gravity(model, data, x.q)?;
        for (i, j) in model.joints.iter().enumerate() {
            let f = &j.drive.friction;
            out[i] = g[i] + f.coulomb * smooth_sign(x.qd[i], 0.02) + f.viscous * x.qd[i];
        }
        Ok(())
    }
}
