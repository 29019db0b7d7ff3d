//! Adaptive visual sliding-mode control with TDE (AVSMC), document 002 ch. 6,
//! eqs. (6.6)–(6.27), with (AVSMC-R, k4 > 0) or without (k4 = 0) the
//! recursive TDR term:
//!
//! - (6.6)–(6.8), (6.12): ẋ̂ = Q(η1, η2)γ̂, z = φγ from the camera (`visual.rs`);
//! - (6.9)–(6.11): e_x = x − x_d, ê̇_x = ẋ̂ − ẋ_d, ẋ_r = ẋ_d − βe_x,
//!   ẍ_r = ẍ_d − βê̇_x (the measured ė_x of (6.11) is not available: no
//!   sensor gives ẋ, so its estimate stands in, as in (6.34));
//! - (6.13): Ŝ_x = ẋ̂ − ẋ_r; (6.15)–(6.17): η̇_r = Ĵ⁺ẋ_r,
//!   η̈_r = (d/dt Ĵ⁺)ẋ_r + Ĵ⁺ẍ_r, S = η2 − η̇_r;
//! - (6.23): U = −Ĵᵀ(k1e_x + k2ê̇_x + k3Ŝ_x) − f − Ĥ + η̈_r − ε̂ (errata:
//!   "f̂ᵀ(η1, γ̂k)" is Ĵᵀ), Ĥ by TDE (6.24), ε̂(t) = ε̂(t − td) + k4·S
//!   (6.25, sign in `tde.rs`), τ = M0·U (6.27);
//! - (6.22): kinematic adaptation (sign of the prediction term in `visual.rs`).
//!
//! Our additions, because x ∈ R³ leaves the 7-joint arm four redundant
//! directions that (6.23) does not act on (its analysis assumes them away,
//! Assumption 6.2): a null-space PD to the joint reference,
//! (I − Ĵ⁺Ĵ)(−k_np(η1 − η_d) − k_nd(η2 − η̇_d)), k_np = 25 s⁻², k_nd = 10 s⁻¹.
//! Without a camera the nominal forward kinematics stands in for it.
//! The x ∈ R³ gains are the first three of the thesis's 6×6 diagonals.

use nalgebra::Vector3;

use super::tde::{TdrEstimator, TimeDelayEstimator, Velocity};
use super::visual::{cartesian_errors, measured_position, CartesianErrors, KinematicRegressor};
use super::{check_gains, ControlInput, Controller};
use crate::error::{Error, Result};
use crate::multibody::data::Data;
use crate::multibody::dynamics::rnea;
use crate::multibody::model::Model;

/// Gains of (6.22)–(6.25) and the filter of (6.6).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AvsmcGains {
    pub k1: f64,
    pub k2: f64,
    pub k3: f64,
    pub kf: f64,
    pub beta: f64,
    /// Λ of (6.6), rad/s (not given in the thesis: 20 rad/s, ASSUMED).
    pub filter: f64,
    pub k_null_p: f64,
    pub k_null_d: f64,
}

impl AvsmcGains {
    /// § 6.4.1: k1 = 20, k2 = 70, k3 = 18, k_f = 0.01, β = 10.
    pub fn thesis() -> AvsmcGains {
        AvsmcGains { k1: 20.0, k2: 70.0, k3: 18.0, kf: 0.01, beta: 10.0, filter: 20.0, k_null_p: 25.0, k_null_d: 10.0 }
    }
}

pub struct Avsmc {
    pub gains: AvsmcGains,
    tde: TimeDelayEstimator,
    tdr: TdrEstimator,
    kin: Option<KinematicRegressor>,
    s: Vec<f64>,
    a: Vec<f64>,
    posture: Vec<f64>,
    e_x: Vector3<f64>,
    /// Camera reading minus x_d at the first sample (see `step`).
    start_offset: Option<Vector3<f64>>,
}

impl Avsmc {
    /// `k4`: the recursive term's gain per joint (0 = without it).
    pub fn new(gains: AvsmcGains, k4: Vec<f64>, velocity: Velocity, smoothing_hz: f64) -> Avsmc {
        Avsmc {
            gains,
            tde: TimeDelayEstimator::new(velocity, smoothing_hz),
            tdr: TdrEstimator::new(k4),
            kin: None,
            s: Vec::new(),
            a: Vec::new(),
            posture: Vec::new(),
            e_x: Vector3::zeros(),
            start_offset: None,
        }
    }

    pub fn kinematics(&self) -> Option<&KinematicRegressor> {
        self.kin.as_ref()
    }

    fn recursive(&self) -> bool {
        self.tdr.k.iter().any(|k| *k > 0.0)
    }
}

impl Controller for Avsmc {
    fn name(&self) -> &str {
        if self.recursive() {
            "AVSMC-R"
        } else {
            "AVSMC"
        }
    }

    fn reset(&mut self, model: &Model) -> Result<()> {
        let n = model.dof();
        let g = &self.gains;
        for (name, v) in [
            ("k1", g.k1),
            ("k2", g.k2),
            ("k3", g.k3),
            ("beta", g.beta),
            ("k_null_p", g.k_null_p),
            ("k_null_d", g.k_null_d),
        ] {
            check_gains(name, &[v], 1)?;
        }
        for (name, v) in [("kf", g.kf), ("filter", g.filter)] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(Error::argument(name, format!("{v} must be finite and > 0")));
            }
        }
        self.tdr.reset("k4", n)?;
        self.tde.reset(n)?;
        let mut kin = KinematicRegressor::new(model, model.end_effector)?;
        kin.reset();
        self.kin = Some(kin);
        self.start_offset = None;
        self.s = vec![0.0; n];
        self.a = vec![0.0; n];
        self.posture = vec![0.0; n];
        Ok(())
    }

    fn step(&mut self, x: &ControlInput<'_>, model: &Model, data: &mut Data, out: &mut [f64]) -> Result<()> {
        let n = model.dof();
        let g = self.gains;
        let (pos, xd) = measured_position(model, data, x, "AVSMC")?;
        self.tde.estimate(model, data, x.qd, x.dt)?;
        let kin = self.kin.as_mut().ok_or_else(|| Error::argument("controller", "AVSMC used before reset"))?;
        kin.update(model, data, x.q, x.qd, &pos, g.filter, x.dt)?;
        let CartesianErrors { e_x, v_d, a_d } = cartesian_errors(pos, &xd, &mut self.start_offset);
        let de_x = kin.xhat_dot - v_d;
        let v_r = v_d - e_x * g.beta;
        let a_r = a_d - de_x * g.beta;
        let s_x = kin.xhat_dot - v_r;
        let cart = e_x * g.k1 + de_x * g.k2 + s_x * g.k3;
        for i in 0..n {
            let qd_r = kin.pinv_mul(i, &v_r);
            let qdd_r = kin.pinv_dot_mul(i, &v_r) + kin.pinv_mul(i, &a_r);
            self.s[i] = x.qd[i] - qd_r;
            self.a[i] = -kin.jt(n, i, &cart) - self.tde.value()[i] + qdd_r;
            self.posture[i] = -g.k_null_p * (x.q[i] - x.q_des[i]) - g.k_null_d * (x.qd[i] - x.qd_des[i]);
        }
        for i in 0..n {
            self.a[i] += kin.null_mul(n, i, &self.posture);
        }
        let eps = self.tdr.update(&self.s);
        for i in 0..n {
            self.a[i] -= eps[i];
        }
        let tau = rnea(model, data, x.q, x.qd, &self.a, &[])?;
        out.copy_from_slice(tau.as_slice());
        self.tde.record(model, x.q, out);
        kin.adapt(g.kf, g.k2, g.k1 + g.beta * g.k2, &e_x, x.dt);
        self.e_x = e_x;
        Ok(())
    }

    fn log_names(&self) -> Vec<String> {
        let mut v: Vec<String> = ["e_x", "e_y", "e_z", "prediction_error", "theta_drift"].map(String::from).to_vec();
        v.extend((0..self.s.len()).map(|i| format!("S_{i}")));
        v
    }

    fn log(&self, out: &mut [f64]) {
        out[..3].copy_from_slice(self.e_x.as_slice());
        if let Some(k) = &self.kin {
            out[3] = k.prediction_error();
            out[4] = k.theta.iter().zip(&k.theta0).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt();
        }
        out[5..5 + self.s.len()].copy_from_slice(&self.s);
    }
}
