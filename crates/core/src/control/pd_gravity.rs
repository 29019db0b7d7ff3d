//! PD with gravity compensation on the nominal model:
//! `τ = K_p (q_d − q) + K_d (q̇_d − q̇) + G(q)`.

use super::params::{Bounds, BuildContext, ParamDefault, ParamSpec, Params, Shape};
use super::registry::ControllerSpec;
use super::{check_gains, ControlContext, ControlInput, Controller, Needs};
use crate::error::Result;
use crate::multibody::data::Data;
use crate::multibody::dynamics::gravity;
use crate::multibody::model::Model;

/// Registry entry.
pub const SPEC: ControllerSpec = ControllerSpec {
    name: "PDGravity",
    file: file!(),
    source: "baseline: PD with nominal gravity compensation",
    summary: "τ = K_p e + K_d ė + G(q)",
    params: &[
        ParamSpec {
            default: ParamDefault::Rule {
                rule: "M0_ii(q0)·ω_n² (each joint alone critically damped)", of: kp_default
            },
            search: Some((5.0, 3000.0)),
            meaning: "position gain K_p",
            ..ParamSpec::new("kp", "N·m/rad", Shape::PerJoint, 0.0, Bounds::at_least(0.0))
        },
        ParamSpec {
            default: ParamDefault::Rule { rule: "2·M0_ii(q0)·ω_n", of: kd_default },
            search: Some((0.5, 100.0)),
            meaning: "velocity gain K_d",
            ..ParamSpec::new("kd", "N·m·s/rad", Shape::PerJoint, 0.0, Bounds::at_least(0.0))
        },
    ],
    needs: Needs::JOINTS,
    build,
};

/// M0_ii(q0)·ω_n²: each joint alone critically damped at ω_n with its nominal inertia.
pub fn kp_default(c: &BuildContext<'_>) -> Result<Vec<f64>> {
    let wn = c.bandwidth();
    Ok(c.inertia_diagonal()?.iter().map(|m| m * wn * wn).collect())
}

/// 2·M0_ii(q0)·ω_n.
pub fn kd_default(c: &BuildContext<'_>) -> Result<Vec<f64>> {
    let wn = c.bandwidth();
    Ok(c.inertia_diagonal()?.iter().map(|m| 2.0 * m * wn).collect())
}

fn build(p: &Params, _: &BuildContext<'_>) -> Result<Box<dyn Controller>> {
    Ok(Box::new(PdGravity::new(p.vector("kp")?, p.vector("kd")?)))
}

/// PD + gravity (module docs).
pub struct PdGravity {
    /// K_p per joint (N·m/rad).
    pub kp: Vec<f64>,
    /// K_d per joint (N·m·s/rad).
    pub kd: Vec<f64>,
}

impl PdGravity {
    /// Per-joint gains (N·m/rad, N·m·s/rad).
    pub fn new(kp: Vec<f64>, kd: Vec<f64>) -> PdGravity {
        PdGravity { kp, kd }
    }
}

impl Controller for PdGravity {
    fn name(&self) -> &str {
        SPEC.name
    }

    fn configure(&mut self, ctx: &ControlContext<'_>) -> Result<()> {
        check_gains("kp", &self.kp, ctx.model.dof())?;
        check_gains("kd", &self.kd, ctx.model.dof())
    }

    fn reset(&mut self) {}

    fn step(&mut self, x: &ControlInput<'_>, model: &Model, data: &mut Data, out: &mut [f64]) -> Result<()> {
        let g = gravity(model, data, x.q)?;
        for i in 0..model.dof() {
            out[i] = self.kp[i] * (x.q_des[i] - x.q[i]) + self.kd[i] * (x.qd_des[i] - x.qd[i]) + g[i];
        }
        Ok(())
    }
}
