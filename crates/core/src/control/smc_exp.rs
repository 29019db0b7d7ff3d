//! Sliding-mode control with an exponential reaching law (Rahman et al.
//! 2013, cited by documents 000 and 002), on the nominal model:
//! e = q_d − q, s = ė + Λe, reaching law ṡ = −Q s − K sat(s/φ), hence
//! `τ = M(q)(q̈_d + Λė + Q s + K sat(s/φ)) + C(q, q̇)q̇ + G(q)`.
//! The boundary layer φ replaces sign(s) to limit chattering.

use super::params::{Bounds, BuildContext, ParamDefault, ParamSpec, Params, Shape};
use super::registry::ControllerSpec;
use super::{check_gains, ControlContext, ControlInput, Controller, Needs};
use crate::error::{Error, Result};
use crate::multibody::data::Data;
use crate::multibody::dynamics::rnea;
use crate::multibody::model::Model;

/// Registry entry.
pub const SPEC: ControllerSpec = ControllerSpec {
    name: "SMCExp",
    file: file!(),
    source: "baseline: Rahman et al. 2013 (cited by documents 000 and 002)",
    summary: "s = ė + Λe, ṡ = −Q s − K sat(s/φ) on the nominal model",
    params: &[
        ParamSpec {
            default: ParamDefault::Rule { rule: "ω_n", of: wn_default },
            search: Some((1.0, 60.0)),
            meaning: "sliding-surface slope Λ",
            ..ParamSpec::new("lambda", "1/s", Shape::PerJoint, 0.0, Bounds::at_least(0.0))
        },
        ParamSpec {
            default: ParamDefault::Rule { rule: "ω_n", of: wn_default },
            search: Some((1.0, 60.0)),
            meaning: "proportional reaching rate Q",
            ..ParamSpec::new("q", "1/s", Shape::PerJoint, 0.0, Bounds::at_least(0.0))
        },
        ParamSpec {
            default: ParamDefault::Rule { rule: "ω_n/2", of: half_wn_default },
            search: Some((0.1, 50.0)),
            meaning: "switching gain K",
            ..ParamSpec::new("k", "rad/s²", Shape::PerJoint, 0.0, Bounds::at_least(0.0))
        },
        ParamSpec {
            search: Some((0.005, 1.0)),
            meaning: "boundary layer φ of sat(s/φ)",
            ..ParamSpec::new("phi", "rad/s", Shape::Scalar, 0.05, Bounds::above(0.0))
        },
    ],
    needs: Needs::JOINTS,
    build,
};

fn wn_default(c: &BuildContext<'_>) -> Result<Vec<f64>> {
    Ok(vec![c.bandwidth(); c.model.dof()])
}

fn half_wn_default(c: &BuildContext<'_>) -> Result<Vec<f64>> {
    Ok(vec![0.5 * c.bandwidth(); c.model.dof()])
}

fn build(p: &Params, _: &BuildContext<'_>) -> Result<Box<dyn Controller>> {
    Ok(Box::new(SmcExp::new(SmcExpGains {
        lambda: p.vector("lambda")?,
        q: p.vector("q")?,
        k: p.vector("k")?,
        phi: p.scalar("phi")?,
    })))
}

/// SMCExp gains (see [`SPEC`]).
#[derive(Clone, Debug, PartialEq)]
pub struct SmcExpGains {
    /// Λ per joint.
    pub lambda: Vec<f64>,
    /// Q per joint.
    pub q: Vec<f64>,
    /// K per joint.
    pub k: Vec<f64>,
    /// Boundary layer φ.
    pub phi: f64,
}

/// SMC with an exponential reaching law (module docs).
pub struct SmcExp {
    /// Its gains.
    pub gains: SmcExpGains,
    v: Vec<f64>,
    s: Vec<f64>,
}

impl SmcExp {
    /// SMCExp with these gains.
    pub fn new(gains: SmcExpGains) -> SmcExp {
        SmcExp { gains, v: Vec::new(), s: Vec::new() }
    }
}

impl Controller for SmcExp {
    fn name(&self) -> &str {
        SPEC.name
    }

    fn configure(&mut self, ctx: &ControlContext<'_>) -> Result<()> {
        let n = ctx.model.dof();
        let g = &self.gains;
        check_gains("lambda", &g.lambda, n)?;
        check_gains("q", &g.q, n)?;
        check_gains("k", &g.k, n)?;
        if g.phi.is_nan() || g.phi <= 0.0 {
            return Err(Error::argument("phi", format!("boundary layer {} must be > 0", g.phi)));
        }
        self.v = vec![0.0; n];
        self.s = vec![0.0; n];
        Ok(())
    }

    fn reset(&mut self) {
        self.s.fill(0.0);
    }

    fn step(&mut self, x: &ControlInput<'_>, model: &Model, data: &mut Data, out: &mut [f64]) -> Result<()> {
        let g = &self.gains;
        for i in 0..model.dof() {
            let (e, de) = (x.q_des[i] - x.q[i], x.qd_des[i] - x.qd[i]);
            let s = de + g.lambda[i] * e;
            self.s[i] = s;
            self.v[i] = x.qdd_des[i] + g.lambda[i] * de + g.q[i] * s + g.k[i] * (s / g.phi).clamp(-1.0, 1.0);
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
