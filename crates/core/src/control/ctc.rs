//! Computed-torque control on the nominal model:
//! `τ = M(q)(q̈_d + K_d ė + K_p e) + C(q, q̇)q̇ + G(q)`, e = q_d − q,
//! evaluated as one RNEA with the commanded acceleration (same value as
//! M·v + C q̇ + G, half the cost of CRBA + nonlinear effects).

use super::params::{Bounds, BuildContext, ParamDefault, ParamSpec, Params, Shape};
use super::registry::ControllerSpec;
use super::{check_gains, ControlContext, ControlInput, Controller, Needs};
use crate::error::Result;
use crate::multibody::data::Data;
use crate::multibody::dynamics::rnea;
use crate::multibody::model::Model;

/// Registry entry.
pub const SPEC: ControllerSpec = ControllerSpec {
    name: "CTC",
    file: file!(),
    source: "baseline: computed torque on the nominal model",
    summary: "τ = M(q)(q̈_d + K_d ė + K_p e) + C(q, q̇)q̇ + G(q)",
    params: &[
        ParamSpec {
            default: ParamDefault::Rule {
                rule: "ω_n² (critically damped at the default bandwidth ω_n)",
                of: kp_default,
            },
            search: Some((10.0, 4000.0)),
            meaning: "position gain K_p",
            ..ParamSpec::new("kp", "1/s²", Shape::PerJoint, 0.0, Bounds::at_least(0.0))
        },
        ParamSpec {
            default: ParamDefault::Rule { rule: "2ω_n", of: kd_default },
            search: Some((2.0, 150.0)),
            meaning: "velocity gain K_d",
            ..ParamSpec::new("kd", "1/s", Shape::PerJoint, 0.0, Bounds::at_least(0.0))
        },
    ],
    needs: Needs::JOINTS,
    build,
};

fn kp_default(c: &BuildContext<'_>) -> Result<Vec<f64>> {
    let wn = c.bandwidth();
    Ok(vec![wn * wn; c.model.dof()])
}

fn kd_default(c: &BuildContext<'_>) -> Result<Vec<f64>> {
    Ok(vec![2.0 * c.bandwidth(); c.model.dof()])
}

fn build(p: &Params, _: &BuildContext<'_>) -> Result<Box<dyn Controller>> {
    Ok(Box::new(Ctc::new(p.vector("kp")?, p.vector("kd")?)))
}

/// Computed-torque control (module docs).
pub struct Ctc {
    /// K_p per joint (1/s²).
    pub kp: Vec<f64>,
    /// K_d per joint (1/s).
    pub kd: Vec<f64>,
    v: Vec<f64>,
}

impl Ctc {
    /// Per-joint gains (1/s², 1/s).
    pub fn new(kp: Vec<f64>, kd: Vec<f64>) -> Ctc {
        Ctc { kp, kd, v: Vec::new() }
    }
}

impl Controller for Ctc {
    fn name(&self) -> &str {
        SPEC.name
    }

    fn configure(&mut self, ctx: &ControlContext<'_>) -> Result<()> {
        let n = ctx.model.dof();
        check_gains("kp", &self.kp, n)?;
        check_gains("kd", &self.kd, n)?;
        self.v = vec![0.0; n];
        Ok(())
    }

    fn reset(&mut self) {}

    fn step(&mut self, x: &ControlInput<'_>, model: &Model, data: &mut Data, out: &mut [f64]) -> Result<()> {
        for i in 0..model.dof() {
            self.v[i] = x.qdd_des[i] + self.kd[i] * (x.qd_des[i] - x.qd[i]) + self.kp[i] * (x.q_des[i] - x.q[i]);
        }
        let tau = rnea(model, data, x.q, x.qd, &self.v, &[])?;
        out.copy_from_slice(tau.as_slice());
        Ok(())
    }
}
