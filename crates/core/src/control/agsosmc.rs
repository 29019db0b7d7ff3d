//! Adaptive-gain second-order sliding-mode control with TDE (AGSOSMC-TDE),
//! document 002 ch. 3, eqs. (3.8)–(3.22), and its constant-gain comparison:
//!
//! - (3.8): S = ė + Λe, e = η1 − η_d (μ1 = S, μ2 = Ṡ, eq. 3.11);
//! - (3.12): ρ = μ2 + φμ1, with μ2 = ë + Λė from the measured acceleration
//!   η̇2(t − td) that the TDE already forms, through the TDE's low-pass (no
//!   extra differentiation; the raw difference of Hall-sensor velocities
//!   makes |ρ| noise, and (3.18) then grows K̂ on noise alone);
//! - (3.16)–(3.20): d/dt U = −ḟ − dĤ/dt + η⃛_d − Λë − φμ2 − K̂ sign(ρ),
//!   integrated once (the thesis's point: the switching acts on dU/dt, so U
//!   is continuous). With U(0) chosen so that the constants vanish,
//!   U = −f − Ĥ + η̈_d − Λė − φS − w, ẇ = K̂ sign(ρ);
//! - (3.17): Ĥ by TDE (`tde.rs`), integrated form of dĤ/dt;
//! - (3.18): k̂̇_ii = β⁻¹(|ρ_i| − v(t)k̂_ii), v(t) = 1/(1 + t²), k̂(0) = 0.01;
//! - (3.22): τ = M0·U = M0(U + f) + C0q̇ + G0, one nominal RNEA.
//!
//! sign: eq. (3.14) is a typo (errata 002). Sampled at 2 kHz, the exact
//! sign makes w, hence Ṡ and ρ, chatter with an amplitude proportional to
//! K̂ (the loop ρ → w → Ṡ → measured acceleration → ρ has a sample of
//! delay), and (3.18) then feeds on its own chattering: K̂ grows without
//! bound on a noise-free run (measured; `tests/document_002.rs`). So the
//! switching uses the smooth sign ρ/√(ρ² + ε²) with a boundary layer ε
//! (`boundary`, rad/s², default 0.5), and (3.18) stops adapting inside it
//! (|ρ| ≤ ε, the usual dead zone): with v(t) → 0 no leakage remains, and
//! a residual |ρ| of TDE error alone would otherwise grow K̂ linearly for
//! ever. ε = 0 gives the printed law. Explicit Euler at the control period.
//!
//! The constant-gain second-order SMC of the thesis's scenario 1 (Bartolini
//! et al. 2001, "constant switching gains") is the same law with K̂ fixed
//! (`adaptive = false`, `k0` = the constant gain), so the comparison isolates
//! the adaptive gain; the thesis does not give its value (experiment files).

use super::tde::{TimeDelayEstimator, Velocity};
use super::{check_gains, ControlInput, Controller};
use crate::error::{Error, Result};
use crate::filters::{sign, smooth_sign};
use crate::multibody::data::Data;
use crate::multibody::dynamics::rnea;
use crate::multibody::model::Model;

pub struct SecondOrderSmcTde {
    /// Λ of (3.8) and φ of (3.12), per joint (1/s).
    pub lambda: Vec<f64>,
    pub phi: Vec<f64>,
    /// β of (3.18) (s·rad⁻¹… per joint) and the initial / constant gain.
    pub beta: Vec<f64>,
    pub k0: Vec<f64>,
    pub adaptive: bool,
    /// Boundary layer ε of the switching and adaptation dead zone (rad/s²).
    pub boundary: f64,
    tde: TimeDelayEstimator,
    k: Vec<f64>,
    w: Vec<f64>,
    s: Vec<f64>,
    rho: Vec<f64>,
    a: Vec<f64>,
}

impl SecondOrderSmcTde {
    pub fn new(
        lambda: Vec<f64>,
        phi: Vec<f64>,
        beta: Vec<f64>,
        k0: Vec<f64>,
        adaptive: bool,
        velocity: Velocity,
        smoothing_hz: f64,
    ) -> SecondOrderSmcTde {
        SecondOrderSmcTde {
            lambda,
            phi,
            beta,
            k0,
            adaptive,
            boundary: 0.5,
            tde: TimeDelayEstimator::new(velocity, smoothing_hz),
            k: Vec::new(),
            w: Vec::new(),
            s: Vec::new(),
            rho: Vec::new(),
            a: Vec::new(),
        }
    }

    /// The thesis's gains (Table 3.3): φ = 15.7, Λ = 42.2, β = 2.82, k̂(0) = 0.01.
    pub fn thesis(n: usize, velocity: Velocity) -> SecondOrderSmcTde {
        SecondOrderSmcTde::new(
            vec![42.2; n],
            vec![15.7; n],
            vec![2.82; n],
            vec![0.01; n],
            true,
            velocity,
            f64::INFINITY,
        )
    }

    /// Current switching gains K̂.
    pub fn gains(&self) -> &[f64] {
        &self.k
    }
}

impl Controller for SecondOrderSmcTde {
    fn name(&self) -> &str {
        if self.adaptive {
            "AGSOSMC-TDE"
        } else {
            "SOSMC-TDE"
        }
    }

    fn reset(&mut self, model: &Model) -> Result<()> {
        let n = model.dof();
        check_gains("lambda", &self.lambda, n)?;
        check_gains("phi", &self.phi, n)?;
        check_gains("k0", &self.k0, n)?;
        check_gains("beta", &self.beta, n)?;
        if self.adaptive {
            if let Some(i) = self.beta.iter().position(|b| *b <= 0.0) {
                return Err(Error::argument("beta", format!("adaptation constant {i} must be > 0")));
            }
        }
        if !(self.boundary >= 0.0 && self.boundary.is_finite()) {
            return Err(Error::argument("boundary", format!("{} must be finite and ≥ 0", self.boundary)));
        }
        self.tde.reset(n)?;
        self.k = self.k0.clone();
        self.w = vec![0.0; n];
        self.s = vec![0.0; n];
        self.rho = vec![0.0; n];
        self.a = vec![0.0; n];
        Ok(())
    }

    fn step(&mut self, x: &ControlInput<'_>, model: &Model, data: &mut Data, out: &mut [f64]) -> Result<()> {
        let n = model.dof();
        self.tde.estimate(model, data, x.qd, x.dt)?;
        let (h, acc) = (self.tde.value(), self.tde.smoothed_acceleration());
        let v = 1.0 / (1.0 + x.t * x.t);
        for i in 0..n {
            let e = x.q[i] - x.q_des[i];
            let de = x.qd[i] - x.qd_des[i];
            // At the first sample there is no measured acceleration yet: ë = 0.
            let dde = if x.t > 0.0 { acc[i] - x.qdd_des[i] } else { 0.0 };
            let s = de + self.lambda[i] * e;
            let ds = dde + self.lambda[i] * de;
            let rho = ds + self.phi[i] * s;
            self.s[i] = s;
            self.rho[i] = rho;
            self.a[i] = -h[i] + x.qdd_des[i] - self.lambda[i] * de - self.phi[i] * s - self.w[i];
            // ẇ = K̂ sign(ρ); (3.18) — both after the command, explicit Euler.
            let switch = if self.boundary > 0.0 { smooth_sign(rho, self.boundary) } else { sign(rho) };
            self.w[i] += self.k[i] * switch * x.dt;
            if self.adaptive && rho.abs() > self.boundary {
                self.k[i] += x.dt * (rho.abs() - v * self.k[i]) / self.beta[i];
            }
        }
        let tau = rnea(model, data, x.q, x.qd, &self.a, &[])?;
        out.copy_from_slice(tau.as_slice());
        self.tde.record(model, x.q, out);
        Ok(())
    }

    fn log_names(&self) -> Vec<String> {
        let n = self.k.len();
        let mut v = Vec::new();
        v.extend((0..n).map(|i| format!("k_hat_{i}")));
        v.extend((0..n).map(|i| format!("S_{i}")));
        v.extend((0..n).map(|i| format!("rho_{i}")));
        v.extend((0..n).map(|i| format!("H_hat_{i}")));
        v
    }

    fn log(&self, out: &mut [f64]) {
        let n = self.k.len();
        out[..n].copy_from_slice(&self.k);
        out[n..2 * n].copy_from_slice(&self.s);
        out[2 * n..3 * n].copy_from_slice(&self.rho);
        out[3 * n..4 * n].copy_from_slice(self.tde.value());
    }
}
