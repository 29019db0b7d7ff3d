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

use nalgebra::{DMatrix, Vector3};

use super::visual::{cartesian_errors, measured_position, CartesianErrors, KinematicRegressor};
use super::{check_gains, ControlInput, Controller};
use crate::error::{Error, Result};
use crate::multibody::data::Data;
use crate::multibody::model::Model;
use crate::multibody::regressor::{adapt_parameters, add_regressor_torque, slotine_li_regressor};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CheahGains {
    /// Cartesian stiffness K_p (N/m) and damping K_v (N·s/m), α (1/s).
    pub kp: f64,
    pub kv: f64,
    pub alpha: f64,
    /// Kinematic (1/L_k) and dynamic (L_d) adaptation constants.
    pub kf: f64,
    pub gamma_d: f64,
    /// Filter Λ of the kinematic regressor (rad/s).
    pub filter: f64,
}

pub struct AdaptiveJacobian {
    pub gains: CheahGains,
    /// K, per joint, N·m·s/rad.
    pub k: Vec<f64>,
    kin: Option<KinematicRegressor>,
    pi: Vec<f64>,
    y: DMatrix<f64>,
    qd_r: Vec<f64>,
    qdd_r: Vec<f64>,
    s: Vec<f64>,
    e_x: Vector3<f64>,
    /// Camera reading minus x_d at the first sample (see `step`).
    start_offset: Option<Vector3<f64>>,
}

impl AdaptiveJacobian {
    pub fn new(gains: CheahGains, k: Vec<f64>) -> AdaptiveJacobian {
        AdaptiveJacobian {
            gains,
            k,
            kin: None,
            pi: Vec::new(),
            y: DMatrix::zeros(0, 0),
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
        "AdaptiveJacobian"
    }

    fn reset(&mut self, model: &Model) -> Result<()> {
        let n = model.dof();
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
        let mut kin = KinematicRegressor::new(model, model.end_effector)?;
        kin.reset();
        self.kin = Some(kin);
        self.start_offset = None;
        self.pi = model.inertial_parameters();
        self.y = DMatrix::zeros(n, self.pi.len());
        self.qd_r = vec![0.0; n];
        self.qdd_r = vec![0.0; n];
        self.s = vec![0.0; n];
        Ok(())
    }

    fn step(&mut self, x: &ControlInput<'_>, model: &Model, data: &mut Data, out: &mut [f64]) -> Result<()> {
        let n = model.dof();
        let g = self.gains;
        let (pos, xd) = measured_position(model, data, x, "the adaptive Jacobian controller")?;
        let kin = self.kin.as_mut().ok_or_else(|| Error::argument("controller", "used before reset"))?;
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
        slotine_li_regressor(model, data, x.q, x.qd, &self.qd_r, &self.qdd_r, &mut self.y)?;
        add_regressor_torque(&self.y, &self.pi, out);
        if g.gamma_d > 0.0 {
            adapt_parameters(&self.y, &self.s, g.gamma_d * x.dt, true, &mut self.pi);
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
