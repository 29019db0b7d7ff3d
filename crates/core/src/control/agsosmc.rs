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

use super::params::{Bounds, BuildContext, ParamSpec, Params, Shape};
use super::registry::ControllerSpec;
use super::tde::{velocity_of, TimeDelayEstimator, Velocity, TDE_SMOOTHING_HZ, VELOCITY_FILTER_HZ};
use super::{check_gains, ControlContext, ControlInput, Controller, Needs};
use crate::error::{Error, Result};
use crate::filters::{sign, smooth_sign};
use crate::multibody::data::Data;
use crate::multibody::dynamics::rnea;
use crate::multibody::model::Model;

const LAMBDA: ParamSpec = ParamSpec {
    search: Some((5.0, 80.0)),
    meaning: "sliding-surface slope Λ",
    equation: "(3.8), Table 3.4",
    ..ParamSpec::new("lambda", "1/s", Shape::PerJoint, 42.2, Bounds::at_least(0.0))
};
const PHI: ParamSpec = ParamSpec {
    search: Some((2.0, 40.0)),
    meaning: "second-order surface gain φ",
    equation: "(3.12), Table 3.4",
    ..ParamSpec::new("phi", "1/s", Shape::PerJoint, 15.7, Bounds::at_least(0.0))
};
const BOUNDARY: ParamSpec = ParamSpec {
    meaning: "ε of the smooth sign and of the adaptation dead zone (0 = the printed law; the exact sign makes K̂ grow on its own chattering at 2 kHz)",
    ..ParamSpec::new("boundary", "rad/s²", Shape::Scalar, 0.5, Bounds::at_least(0.0))
};

/// Registry entry: AGSOSMC-TDE.
pub const AGSOSMC_TDE: ControllerSpec = ControllerSpec {
    name: "AGSOSMC-TDE",
    file: file!(),
    source: "document 002 ch. 3, eqs. (3.8)–(3.22)",
    summary: "adaptive-gain second-order SMC with time-delay estimation",
    params: &[
        LAMBDA,
        PHI,
        ParamSpec {
            search: Some((0.5, 20.0)),
            meaning: "adaptation constant β of the switching gain",
            equation: "(3.18), Table 3.4",
            // ≥ 0.01, 50× below the search range: K̂ grows by dt·|ρ|/β a step, so
            // β → 0 overflows the law's state within a few steps (β = 1e-30: 7 ms).
            ..ParamSpec::new("beta", "", Shape::PerJoint, 2.82, Bounds::at_least(0.01))
        },
        ParamSpec {
            meaning: "initial switching gain K̂(0)",
            equation: "Table 3.4",
            ..ParamSpec::new("k0", "rad/s³", Shape::PerJoint, 0.01, Bounds::at_least(0.0))
        },
        BOUNDARY,
        VELOCITY_FILTER_HZ,
        TDE_SMOOTHING_HZ,
    ],
    needs: Needs::JOINTS,
    build: build_agsosmc,
};

/// Registry entry: SOSMC (document 002 ch. 3 scenario 1's constant-gain law).
pub const SOSMC: ControllerSpec = ControllerSpec {
    name: "SOSMC",
    file: file!(),
    source: "document 002 ch. 3 scenario 1 (constant-gain comparison)",
    summary: "AGSOSMC-TDE with the switching gain fixed at k0",
    params: &[
        LAMBDA,
        PHI,
        ParamSpec {
            search: Some((0.001, 5.0)),
            meaning: "constant switching gain K (not in the thesis)",
            ..ParamSpec::new("k0", "rad/s³", Shape::PerJoint, 5.0, Bounds::at_least(0.0))
        },
        BOUNDARY,
        VELOCITY_FILTER_HZ,
        TDE_SMOOTHING_HZ,
    ],
    needs: Needs::JOINTS,
    build: build_sosmc,
};

fn build(p: &Params, ctx: &BuildContext<'_>, beta: Vec<f64>, adaptive: bool) -> Result<Box<dyn Controller>> {
    let gains = AgsosmcGains { lambda: p.vector("lambda")?, phi: p.vector("phi")?, beta, k0: p.vector("k0")? };
    let mut c = Agsosmc::new(gains, adaptive, velocity_of(p, ctx)?, p.scalar(TDE_SMOOTHING_HZ.name)?);
    c.boundary = p.scalar("boundary")?;
    Ok(Box::new(c))
}

fn build_agsosmc(p: &Params, ctx: &BuildContext<'_>) -> Result<Box<dyn Controller>> {
    build(p, ctx, p.vector("beta")?, true)
}

/// β is unused with a constant gain; it keeps AGSOSMC-TDE's default.
fn build_sosmc(p: &Params, ctx: &BuildContext<'_>) -> Result<Box<dyn Controller>> {
    build(p, ctx, vec![2.82; ctx.model.dof()], false)
}

/// AGSOSMC-TDE / SOSMC gains (see [`AGSOSMC_TDE`]).
#[derive(Clone, Debug, PartialEq)]
pub struct AgsosmcGains {
    /// Λ per joint.
    pub lambda: Vec<f64>,
    /// φ per joint.
    pub phi: Vec<f64>,
    /// β per joint.
    pub beta: Vec<f64>,
    /// Initial (AGSOSMC-TDE) or constant (SOSMC) switching gain per joint.
    pub k0: Vec<f64>,
}

/// Second-order SMC with TDE (module docs).
pub struct Agsosmc {
    /// Its gains.
    pub gains: AgsosmcGains,
    /// Whether K̂ adapts by (3.18) (AGSOSMC-TDE) or stays at `k0` (SOSMC).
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

impl Agsosmc {
    /// The law with these gains; `adaptive` = AGSOSMC-TDE, else SOSMC;
    /// `velocity` is how the velocity is measured, `smoothing_hz` the TDE low-pass.
    pub fn new(gains: AgsosmcGains, adaptive: bool, velocity: Velocity, smoothing_hz: f64) -> Agsosmc {
        Agsosmc {
            gains,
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

    /// The thesis's gains (Table 3.4): φ = 15.7, Λ = 42.2, β = 2.82, k̂(0) = 0.01.
    pub fn thesis(n: usize, velocity: Velocity) -> Agsosmc {
        let gains = AgsosmcGains { lambda: vec![42.2; n], phi: vec![15.7; n], beta: vec![2.82; n], k0: vec![0.01; n] };
        Agsosmc::new(gains, true, velocity, f64::INFINITY)
    }

    /// Current switching gains K̂.
    pub fn gains(&self) -> &[f64] {
        &self.k
    }
}

impl Controller for Agsosmc {
    fn name(&self) -> &str {
        if self.adaptive {
            AGSOSMC_TDE.name
        } else {
            SOSMC.name
        }
    }

    fn configure(&mut self, ctx: &ControlContext<'_>) -> Result<()> {
        let n = ctx.model.dof();
        check_gains("lambda", &self.gains.lambda, n)?;
        check_gains("phi", &self.gains.phi, n)?;
        check_gains("k0", &self.gains.k0, n)?;
        check_gains("beta", &self.gains.beta, n)?;
        if self.adaptive {
            if let Some(i) = self.gains.beta.iter().position(|b| *b <= 0.0) {
                return Err(Error::argument("beta", format!("adaptation constant {i} must be > 0")));
            }
        }
        if !(self.boundary >= 0.0 && self.boundary.is_finite()) {
            return Err(Error::argument("boundary", format!("{} must be finite and ≥ 0", self.boundary)));
        }
        self.tde.configure(n)?;
        self.k = self.gains.k0.clone();
        self.w = vec![0.0; n];
        self.s = vec![0.0; n];
        self.rho = vec![0.0; n];
        self.a = vec![0.0; n];
        Ok(())
    }

    fn reset(&mut self) {
        self.tde.clear();
        self.k.copy_from_slice(&self.gains.k0);
        for v in [&mut self.w, &mut self.s, &mut self.rho, &mut self.a] {
            v.fill(0.0);
        }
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
            let s = de + self.gains.lambda[i] * e;
            let ds = dde + self.gains.lambda[i] * de;
            let rho = ds + self.gains.phi[i] * s;
            self.s[i] = s;
            self.rho[i] = rho;
            self.a[i] = -h[i] + x.qdd_des[i] - self.gains.lambda[i] * de - self.gains.phi[i] * s - self.w[i];
            // ẇ = K̂ sign(ρ); (3.18) — both after the command, explicit Euler.
            let switch = if self.boundary > 0.0 { smooth_sign(rho, self.boundary) } else { sign(rho) };
            self.w[i] += self.k[i] * switch * x.dt;
            if self.adaptive && rho.abs() > self.boundary {
                self.k[i] += x.dt * (rho.abs() - v * self.k[i]) / self.gains.beta[i];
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
