//! PID per joint, `τ = K_p e + K_i ∫e + K_d ė_f`, e = q_d − q, with the
//! derivative of the error low-passed (first order, `derivative_cutoff_hz`)
//! and anti-windup by conditional integration: the integrator holds while
//! the output is saturated at the joint's effort limit in the direction the
//! error would push it further.

use super::params::{Bounds, BuildContext, ParamDefault, ParamSpec, Params, Shape};
use super::registry::ControllerSpec;
use super::{check_gains, pd_gravity, ControlContext, ControlInput, Controller, Needs};
use crate::error::{Error, Result};
use crate::filters::{sat, FirstOrder};
use crate::multibody::data::Data;
use crate::multibody::model::Model;

/// Registry entry.
pub const SPEC: ControllerSpec = ControllerSpec {
    name: "PID",
    file: file!(),
    source: "baseline: PID per joint (documents 001 and 002's conventional)",
    summary: "τ = K_p e + K_i ∫e + K_d ė_f, filtered derivative, conditional-integration anti-windup",
    params: &[
        ParamSpec {
            default: ParamDefault::Rule { rule: "PDGravity's: M0_ii(q0)·ω_n²", of: pd_gravity::kp_default },
            search: Some((5.0, 2000.0)),
            meaning: "proportional gain K_p",
            ..ParamSpec::new("kp", "N·m/rad", Shape::PerJoint, 0.0, Bounds::at_least(0.0))
        },
        ParamSpec {
            default: ParamDefault::Rule { rule: "K_p(default)·ω_n/10", of: ki_default },
            search: Some((0.1, 5000.0)),
            meaning: "integral gain K_i",
            ..ParamSpec::new("ki", "N·m/(rad·s)", Shape::PerJoint, 0.0, Bounds::at_least(0.0))
        },
        ParamSpec {
            default: ParamDefault::Rule { rule: "PDGravity's: 2·M0_ii(q0)·ω_n", of: pd_gravity::kd_default },
            search: Some((0.5, 100.0)),
            meaning: "derivative gain K_d",
            ..ParamSpec::new("kd", "N·m·s/rad", Shape::PerJoint, 0.0, Bounds::at_least(0.0))
        },
        ParamSpec {
            default: ParamDefault::Rule { rule: "control rate / 10", of: cutoff_default },
            meaning: "first-order low-pass of the error's derivative (∞ = none)",
            ..ParamSpec::new("derivative_cutoff_hz", "Hz", Shape::Scalar, 0.0, Bounds::above_or_infinite(0.0))
        },
    ],
    needs: Needs::JOINTS,
    build,
};

fn ki_default(c: &BuildContext<'_>) -> Result<Vec<f64>> {
    let wn = c.bandwidth();
    Ok(pd_gravity::kp_default(c)?.iter().map(|k| k * wn / 10.0).collect())
}

fn cutoff_default(c: &BuildContext<'_>) -> Result<Vec<f64>> {
    Ok(vec![c.control_rate_hz / 10.0])
}

fn build(p: &Params, _: &BuildContext<'_>) -> Result<Box<dyn Controller>> {
    Ok(Box::new(Pid::new(PidGains {
        kp: p.vector("kp")?,
        ki: p.vector("ki")?,
        kd: p.vector("kd")?,
        derivative_cutoff_hz: p.scalar("derivative_cutoff_hz")?,
    })))
}

/// PID gains (see [`SPEC`] for units and meaning).
#[derive(Clone, Debug, PartialEq)]
pub struct PidGains {
    /// K_p per joint.
    pub kp: Vec<f64>,
    /// K_i per joint.
    pub ki: Vec<f64>,
    /// K_d per joint.
    pub kd: Vec<f64>,
    /// Derivative low-pass cutoff (Hz).
    pub derivative_cutoff_hz: f64,
}

/// PID per joint (module docs).
pub struct Pid {
    /// Its gains.
    pub gains: PidGains,
    integral: Vec<f64>,
    last_error: Vec<f64>,
    filters: Vec<FirstOrder>,
    started: bool,
}

impl Pid {
    /// PID with these gains.
    pub fn new(gains: PidGains) -> Pid {
        Pid { gains, integral: Vec::new(), last_error: Vec::new(), filters: Vec::new(), started: false }
    }
}

impl Controller for Pid {
    fn name(&self) -> &str {
        SPEC.name
    }

    fn configure(&mut self, ctx: &ControlContext<'_>) -> Result<()> {
        let n = ctx.model.dof();
        let g = &self.gains;
        check_gains("kp", &g.kp, n)?;
        check_gains("ki", &g.ki, n)?;
        check_gains("kd", &g.kd, n)?;
        if g.derivative_cutoff_hz.is_nan() || g.derivative_cutoff_hz <= 0.0 {
            return Err(Error::argument("derivative_cutoff_hz", format!("{} must be > 0", g.derivative_cutoff_hz)));
        }
        self.integral = vec![0.0; n];
        self.last_error = vec![0.0; n];
        self.filters = (0..n).map(|_| FirstOrder::new(g.derivative_cutoff_hz, ctx.dt)).collect();
        Ok(())
    }

    fn reset(&mut self) {
        self.integral.fill(0.0);
        self.last_error.fill(0.0);
        self.started = false;
    }

    fn step(&mut self, x: &ControlInput<'_>, model: &Model, _data: &mut Data, out: &mut [f64]) -> Result<()> {
        let g = &self.gains;
        for (i, j) in model.joints.iter().enumerate() {
            let e = x.q_des[i] - x.q[i];
            let raw = if self.started { (e - self.last_error[i]) / x.dt } else { x.qd_des[i] - x.qd[i] };
            if !self.started {
                self.filters[i].reset(raw);
            }
            let de = self.filters[i].step(raw);
            self.last_error[i] = e;
            let unclamped = g.kp[i] * e + g.ki[i] * (self.integral[i] + e * x.dt) + g.kd[i] * de;
            let lim = j.limits.effort;
            let saturated = unclamped.abs() > lim && unclamped.signum() == e.signum();
            if !saturated {
                self.integral[i] += e * x.dt;
            }
            out[i] = sat(g.kp[i] * e + g.ki[i] * self.integral[i] + g.kd[i] * de, -lim, lim);
        }
        self.started = true;
        Ok(())
    }

    fn log_names(&self) -> Vec<String> {
        (0..self.integral.len()).map(|i| format!("integral_{i}")).collect()
    }

    fn log(&self, out: &mut [f64]) {
        out.copy_from_slice(&self.integral);
    }
}
