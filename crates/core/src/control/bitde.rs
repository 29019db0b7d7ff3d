//! Integral backstepping with time-delay estimation and the recursive TDR
//! estimator (BITDE-R), document 002 ch. 5, eqs. (5.11)–(5.28), with the
//! missing (5.26)–(5.27) restored per errata 002:
//!
//! - (5.11)–(5.14): e = η1 − η_d, e1 = e + Γ∫e, e2 = η2 − ξ,
//!   ξ = η̇_d − Γe − k1e1, so ξ̇ = η̈_d − Γė − k1ė1 with ė1 = ė + Γe (5.15);
//! - (5.25): Ĥ(t) = H(t − td) (`tde.rs`);
//! - (5.26): ε̂(t) = ε̂(t − td) + k3·e2(t) (sign: `tde.rs`);
//! - (5.27)–(5.28): U = −k2e2 − e1 − f − Ĥ − ε̂ + ξ̇, τ = M0·U.
//!
//! Since f = −M0⁻¹(C0q̇ + G0), τ = M0(U + f) + C0q̇ + G0 is one nominal
//! RNEA with the acceleration U + f = −k2e2 − e1 − Ĥ − ε̂ + ξ̇.
//!
//! The same file gives the thesis's comparisons: BITDE (Kali et al. 2016,
//! Table 5.5's "conventional") is this law with k3 = 0; ABTDE (ch. 4,
//! eqs. 4.6–4.19, `abtde.rs`) is it with Γ = 0 (no integral term). Γ is not
//! in Table 5.4; the default Γ = 2 s⁻¹ (a slow integral next to k1 = 15 s⁻¹,
//! so e1 ≈ e over a move) is our choice, written in the experiment files.
//! The integral ∫e is clamped to ±0.5 rad·s against wind-up while a joint
//! sits on an end stop.

use super::tde::{TdrEstimator, TimeDelayEstimator, Velocity};
use super::{check_gains, ControlInput, Controller};
use crate::error::Result;
use crate::multibody::data::Data;
use crate::multibody::dynamics::rnea;
use crate::multibody::model::Model;

const INTEGRAL_LIMIT: f64 = 0.5;

pub struct BacksteppingTde {
    pub k1: Vec<f64>,
    pub k2: Vec<f64>,
    /// Γ of eq. (5.12), per joint (0 = no integral term: ch. 4).
    pub gamma: Vec<f64>,
    name: &'static str,
    tde: TimeDelayEstimator,
    tdr: TdrEstimator,
    integral: Vec<f64>,
    e2: Vec<f64>,
    a: Vec<f64>,
}

impl BacksteppingTde {
    /// `k3` = 0 disables the TDR estimator; `velocity` is how the
    /// velocity is measured, `smoothing_hz` the optional TDE
    /// low-pass (∞ = none).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        name: &'static str,
        k1: Vec<f64>,
        k2: Vec<f64>,
        k3: Vec<f64>,
        gamma: Vec<f64>,
        velocity: Velocity,
        smoothing_hz: f64,
    ) -> BacksteppingTde {
        BacksteppingTde {
            k1,
            k2,
            gamma,
            name,
            tde: TimeDelayEstimator::new(velocity, smoothing_hz),
            tdr: TdrEstimator::new(k3),
            integral: Vec::new(),
            e2: Vec::new(),
            a: Vec::new(),
        }
    }

    /// BITDE-R with the thesis's gains (Table 5.4: k1 = 15, k2 = 55.5, k3 = 0.01).
    pub fn bitde_r(n: usize, velocity: Velocity) -> BacksteppingTde {
        BacksteppingTde::new(
            "BITDE-R",
            vec![15.0; n],
            vec![55.5; n],
            vec![0.01; n],
            vec![2.0; n],
            velocity,
            f64::INFINITY,
        )
    }

    pub fn tdr(&self) -> &[f64] {
        self.tdr.value()
    }
}

impl Controller for BacksteppingTde {
    fn name(&self) -> &str {
        self.name
    }

    fn reset(&mut self, model: &Model) -> Result<()> {
        let n = model.dof();
        check_gains("k1", &self.k1, n)?;
        check_gains("k2", &self.k2, n)?;
        check_gains("gamma", &self.gamma, n)?;
        self.tdr.reset("k3", n)?;
        self.tde.reset(n)?;
        self.integral = vec![0.0; n];
        self.e2 = vec![0.0; n];
        self.a = vec![0.0; n];
        Ok(())
    }

    fn step(&mut self, x: &ControlInput<'_>, model: &Model, data: &mut Data, out: &mut [f64]) -> Result<()> {
        let n = model.dof();
        let h = self.tde.estimate(model, data, x.qd, x.dt)?;
        for i in 0..n {
            let e = x.q[i] - x.q_des[i];
            let de = x.qd[i] - x.qd_des[i];
            let g = self.gamma[i];
            let e1 = e + g * self.integral[i];
            let xi = x.qd_des[i] - g * e - self.k1[i] * e1;
            let dxi = x.qdd_des[i] - g * de - self.k1[i] * (de + g * e);
            self.e2[i] = x.qd[i] - xi;
            self.a[i] = -self.k2[i] * self.e2[i] - e1 - h[i] + dxi;
            self.integral[i] = (self.integral[i] + e * x.dt).clamp(-INTEGRAL_LIMIT, INTEGRAL_LIMIT);
        }
        let eps = self.tdr.update(&self.e2);
        for i in 0..n {
            self.a[i] -= eps[i];
        }
        let tau = rnea(model, data, x.q, x.qd, &self.a, &[])?;
        out.copy_from_slice(tau.as_slice());
        self.tde.record(model, x.q, out);
        Ok(())
    }

    fn log_names(&self) -> Vec<String> {
        let n = self.e2.len();
        let mut v = vec!["H_hat_norm".to_string(), "eps_hat_norm".to_string()];
        v.extend((0..n).map(|i| format!("e2_{i}")));
        v.extend((0..n).map(|i| format!("H_hat_{i}")));
        v.extend((0..n).map(|i| format!("eps_hat_{i}")));
        v
    }

    fn log(&self, out: &mut [f64]) {
        let n = self.e2.len();
        let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        out[0] = norm(self.tde.value());
        out[1] = norm(self.tdr.value());
        out[2..2 + n].copy_from_slice(&self.e2);
        out[2 + n..2 + 2 * n].copy_from_slice(self.tde.value());
        out[2 + 2 * n..2 + 3 * n].copy_from_slice(self.tdr.value());
    }
}
