//! Adaptive Jacobian tracking with dynamic-parameter adaptation, after
//! Cheah, Liu & Slotine 2006 ("Adaptive Jacobian tracking control of robots
//! with uncertainties in kinematic, dynamic and actuator models", IEEE TAC
//! 51(6)) — document 002 ch. 6's "conventional" controller:
//!
//! - e_x = x − x_d (camera), ê̇_x = ẋ̂ − ẋ_d with ẋ̂ = Q(q, q̇)θ̂_k;
//! - ẋ_r = ẋ_d − αe_x, q̇_r = Ĵ⁺ẋ_r, q̈_r = (d/dt Ĵ⁺)ẋ_r + Ĵ⁺(ẍ_d − αê̇_x),
//!   s = q̇ − q̇_r;
//! - τ = −Ĵᵀ(K_v ê̇_x + K_p e_x) − K s + Y_SL(q, q̇, q̇_r, q̈_r)θ̂_d;
//! - θ̂̇_d = −L_d Y_SLᵀ s (joint-torque regressor in Slotine–Li form,
//!   `regressor::slotine_li_regressor`), θ̂_d(0) = nominal, masses ≥ 0;
//! - θ̂̇_k = −L_k φᵀK_v(φθ̂_k − z) + L_k Qᵀ(K_p + αK_v)e_x (`visual.rs`).
//!
//! How it differs from the paper: the paper writes the task in image space
//! with an image Jacobian; here the camera's calibration error is folded
//! into the same linear kinematic parameters as AVSMC's (`visual.rs`), x ∈ R³,
//! and the actuator-model adaptation of the paper is left out (ETS-MARSE's
//! current-controlled drives have a known torque constant). The same
//! kinematic regressor, filter and pseudo-inverse as AVSMC keep the
//! comparison about the control law. K s also damps the null space.

use nalgebra::Vector3;

use super::params::{Bounds, BuildContext, ParamDefault, ParamSpec, Params, Shape};
use super::registry::ControllerSpec;
use super::visual::{cartesian_errors, measured_position, CartesianErrors, KinematicRegressor};
use super::{check_gains, ControlContext, ControlInput, Controller, Interfaces, Needs};
use crate::error::{Error, Result};
use crate::multibody::data::Data;
use crate::multibody::model::Model;
use crate::multibody::regressor::{descend_parameters, slotine_li_products};

const fn scalar(name: &'static str, unit: &'static str, default: f64, meaning: &'static str) -> ParamSpec {
    ParamSpec { meaning, ..ParamSpec::new(name, unit, Shape::Scalar, default, Bounds::at_least(0.0)) }
}

/// Needs a Cartesian path; sees the hand through the camera when one is fitted.
const NEEDS: Needs = Needs {
    required: Interfaces { wrench: false, cuff: false, camera: false, cartesian_reference: true },
    optional: Interfaces { wrench: false, cuff: false, camera: true, cartesian_reference: false },
};

/// Registry entry.
pub const SPEC: ControllerSpec = ControllerSpec {
    name: "AdaptiveJacobian",
    file: file!(),
    source: "document 002 ch. 6's conventional: Cheah et al. 2006 (docs/controllers.md: how it differs)",
    summary: "adaptive Jacobian tracking with kinematic and dynamic parameter adaptation",
    params: &[
        ParamSpec { search: Some((50.0, 3000.0)), ..scalar("kp_x", "N/m", 400.0, "Cartesian stiffness K_p") },
        ParamSpec { search: Some((5.0, 300.0)), ..scalar("kv_x", "N·s/m", 40.0, "Cartesian damping K_v") },
        ParamSpec { search: Some((1.0, 50.0)), ..scalar("alpha", "1/s", 10.0, "reference-velocity gain α") },
        ParamSpec {
            search: Some((10.0, 5000.0)),
            bounds: Bounds::above(0.0),
            ..scalar("kf", "", 0.01, "kinematic adaptation constant 1/L_k")
        },
        scalar("gamma_d", "", 0.05, "dynamic adaptation constant L_d"),
        ParamSpec {
            bounds: Bounds::above(0.0),
            ..scalar("filter", "rad/s", 20.0, "filter Λ of the kinematic regressor")
        },
        ParamSpec {
            default: ParamDefault::Rule { rule: "20α·M0_ii(q0)", of: k_default },
            meaning: "joint sliding gain K",
            ..ParamSpec::new("k", "N·m·s/rad", Shape::PerJoint, 0.0, Bounds::at_least(0.0))
        },
    ],
    needs: NEEDS,
    build,
};

fn k_default(c: &BuildContext<'_>) -> Result<Vec<f64>> {
    let a = c.time_scale(); // N·m·s/rad: one power of the time scale
    Ok(c.inertia_diagonal()?.iter().map(|mi| 20.0 * a * mi).collect())
}

fn build(p: &Params, _: &BuildContext<'_>) -> Result<Box<dyn Controller>> {
    let gains = AdaptiveJacobianGains {
        kp: p.scalar("kp_x")?,
        kv: p.scalar("kv_x")?,
        alpha: p.scalar("alpha")?,
        kf: p.scalar("kf")?,
        gamma_d: p.scalar("gamma_d")?,
        filter: p.scalar("filter")?,
    };
    Ok(Box::new(AdaptiveJacobian::new(gains, p.vector("k")?)))
}

/// Gains of the adaptive Jacobian law (see [`SPEC`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdaptiveJacobianGains {
    /// Cartesian stiffness K_p (N/m).
    pub kp: f64,
    /// Cartesian damping K_v (N·s/m).
    pub kv: f64,
    /// α (1/s).
    pub alpha: f64,
    /// Kinematic adaptation constant 1/L_k.
    pub kf: f64,
    /// Dynamic adaptation constant L_d.
    pub gamma_d: f64,
    /// Filter Λ of the kinematic regressor (rad/s).
    pub filter: f64,
}

/// Adaptive Jacobian tracking (module docs).
pub struct AdaptiveJacobian {
    /// Its gains.
    pub gains: AdaptiveJacobianGains,
    /// K, per joint, N·m·s/rad.
    pub k: Vec<f64>,
    kin: Option<KinematicRegressor>,
    pi0: Vec<f64>,
    pi: Vec<f64>,
    /// Y_SLᵀ·s of the last step (the adaptation's direction).
    grad: Vec<f64>,
    qd_r: Vec<f64>,
    qdd_r: Vec<f64>,
    s: Vec<f64>,
    e_x: Vector3<f64>,
    /// Camera reading minus x_d at the first sample (see `step`).
    start_offset: Option<Vector3<f64>>,
}

impl AdaptiveJacobian {
    /// The law with these gains and joint sliding gains `k`.
    pub fn new(gains: AdaptiveJacobianGains, k: Vec<f64>) -> AdaptiveJacobian {
        AdaptiveJacobian {
            gains,
            k,
            kin: None,
            pi0: Vec::new(),
            pi: Vec::new(),
            grad: Vec::new(),
            qd_r: Vec::new(),
            qdd_r: Vec::new(),
            s: Vec::new(),
            e_x: Vector3::zeros(),
            start_offset: None,
        }
    }
}

impl Controller for AdaptiveJacobian {
    fn name(&self) -> &str {
        SPEC.name
    }

    fn needs(&self) -> Needs {
        NEEDS
    }

    fn configure(&mut self, ctx: &ControlContext<'_>) -> Result<()> {
        let (model, n) = (ctx.model, ctx.model.dof());
        let g = &self.gains;
        check_gains("k", &self.k, n)?;
        for (name, v) in [("kp", g.kp), ("kv", g.kv), ("alpha", g.alpha), ("gamma_d", g.gamma_d)] {
            check_gains(name, &[v], 1)?;
        }
        for (name, v) in [("kf", g.kf), ("filter", g.filter)] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(Error::argument(name, format!("{v} must be finite and > 0")));
            }
        }
        self.kin = Some(KinematicRegressor::new(model, model.end_effector)?);
        self.pi0 = model.inertial_parameters();
        self.pi = self.pi0.clone();
        self.grad = vec![0.0; self.pi.len()];
        self.qd_r = vec![0.0; n];
        self.qdd_r = vec![0.0; n];
        self.s = vec![0.0; n];
        Ok(())
    }

    fn reset(&mut self) {
        if let Some(kin) = &mut self.kin {
            kin.reset();
        }
        self.start_offset = None;
        self.e_x = Vector3::zeros();
        self.pi.copy_from_slice(&self.pi0);
        for v in [&mut self.qd_r, &mut self.qdd_r, &mut self.s] {
            v.fill(0.0);
        }
    }

    fn step(&mut self, x: &ControlInput<'_>, model: &Model, data: &mut Data, out: &mut [f64]) -> Result<()> {
        let n = model.dof();
        let g = self.gains;
        let (pos, xd) = measured_position(model, data, x, "the adaptive Jacobian controller")?;
        let kin = self.kin.as_mut().ok_or_else(|| Error::argument("controller", "used before configure"))?;
        kin.update(model, data, x.q, x.qd, &pos, g.filter, x.dt)?;
        let CartesianErrors { e_x, v_d, a_d } = cartesian_errors(pos, &xd, &mut self.start_offset);
        let de_x = kin.xhat_dot - v_d;
        let v_r = v_d - e_x * g.alpha;
        let a_r = a_d - de_x * g.alpha;
        let cart = de_x * g.kv + e_x * g.kp;
        for i in 0..n {
            self.qd_r[i] = kin.pinv_mul(i, &v_r);
            self.qdd_r[i] = kin.pinv_dot_mul(i, &v_r) + kin.pinv_mul(i, &a_r);
            self.s[i] = x.qd[i] - self.qd_r[i];
            out[i] = -kin.jt(n, i, &cart) - self.k[i] * self.s[i];
        }
        // out += Y_SL·π̂_d and grad = Y_SLᵀ·s, both from π̂_d before the adaptation.
        slotine_li_products(model, data, x.q, x.qd, &self.qd_r, &self.qdd_r, &self.pi, &self.s, out, &mut self.grad)?;
        if g.gamma_d > 0.0 {
            descend_parameters(&self.grad, g.gamma_d * x.dt, true, &mut self.pi);
        }
        kin.adapt(g.kf, g.kv, g.kp + g.alpha * g.kv, &e_x, x.dt);
        self.e_x = e_x;
        Ok(())
    }

    fn log_names(&self) -> Vec<String> {
        let mut v: Vec<String> = ["e_x", "e_y", "e_z", "prediction_error"].map(String::from).to_vec();
        v.extend((0..self.s.len()).map(|i| format!("s_{i}")));
        v
    }

    fn log(&self, out: &mut [f64]) {
        out[..3].copy_from_slice(self.e_x.as_slice());
        if let Some(k) = &self.kin {
            out[3] = k.prediction_error();
        }
        out[4..4 + self.s.len()].copy_from_slice(&self.s);
    }
}
