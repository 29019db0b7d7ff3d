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
//! eqs. 4.6–4.19, [`ABTDE`]) is it with Γ = 0 (no integral term). Γ is not
//! in Table 5.4; the default Γ = 2 s⁻¹ (a slow integral next to k1 = 15 s⁻¹,
//! so e1 ≈ e over a move) is our choice, written in the experiment files.
//! The integral ∫e is clamped to ±0.5 rad·s against wind-up while a joint
//! sits on an end stop.

use super::params::{Bounds, BuildContext, ParamSpec, Params, Shape};
use super::registry::ControllerSpec;
use super::tde::{velocity_of, TdrEstimator, TimeDelayEstimator, Velocity, TDE_SMOOTHING_HZ, VELOCITY_FILTER_HZ};
use super::{check_gains, ControlContext, ControlInput, Controller, Needs};
use crate::error::Result;
use crate::multibody::data::Data;
use crate::multibody::dynamics::rnea;
use crate::multibody::model::Model;

const INTEGRAL_LIMIT: f64 = 0.5;

const K1: ParamSpec = ParamSpec {
    search: Some((2.0, 40.0)),
    meaning: "position error gain k1",
    equation: "(5.12), Table 5.4",
    ..ParamSpec::new("k1", "1/s", Shape::PerJoint, 15.0, Bounds::at_least(0.0))
};
const K2: ParamSpec = ParamSpec {
    search: Some((5.0, 200.0)),
    meaning: "velocity error gain k2",
    equation: "(5.27), Table 5.4",
    ..ParamSpec::new("k2", "1/s", Shape::PerJoint, 55.5, Bounds::at_least(0.0))
};
const GAMMA: ParamSpec = ParamSpec {
    meaning: "integral gain Γ (not in Table 5.4: ours, a slow integral next to k1)",
    equation: "(5.12)",
    ..ParamSpec::new("gamma", "1/s", Shape::PerJoint, 2.0, Bounds::at_least(0.0))
};

/// Registry entry: BITDE-R.
pub const BITDE_R: ControllerSpec = ControllerSpec {
    name: "BITDE-R",
    file: file!(),
    source: "document 002 ch. 5, eqs. (5.11)–(5.28)",
    summary: "integral backstepping with time-delay estimation and the recursive TDR estimator",
    params: &[
        K1,
        K2,
        ParamSpec {
            search: Some((0.001, 0.1)),
            meaning: "TDR estimator gain k3",
            equation: "(5.26), Table 5.4",
            ..ParamSpec::new("k3", "1/s", Shape::PerJoint, 0.01, Bounds::at_least(0.0))
        },
        GAMMA,
        VELOCITY_FILTER_HZ,
        TDE_SMOOTHING_HZ,
    ],
    needs: Needs::JOINTS,
    build: build_bitde_r,
};

/// Registry entry: BITDE (Kali et al. 2016, Table 5.5's conventional).
pub const BITDE: ControllerSpec = ControllerSpec {
    name: "BITDE",
    file: file!(),
    source: "document 002 ch. 5's conventional (Kali et al. 2016)",
    summary: "BITDE-R without the TDR estimator (k3 = 0)",
    params: &[K1, K2, GAMMA, VELOCITY_FILTER_HZ, TDE_SMOOTHING_HZ],
    needs: Needs::JOINTS,
    build: build_bitde,
};

/// Registry entry: ABTDE.
pub const ABTDE: ControllerSpec = ControllerSpec {
    name: "ABTDE",
    file: file!(),
    source: "document 002 ch. 4, eqs. (4.6)–(4.19)",
    summary: "adaptive backstepping with TDE and the TDR estimator: BITDE-R without the integral term (Γ = 0)",
    params: &[
        ParamSpec { equation: "(4.7), Table 4.4", ..K1 },
        ParamSpec {
            search: Some((5.0, 300.0)),
            meaning: "velocity error gain k2",
            equation: "(4.17), Table 4.4",
            ..ParamSpec::new("k2", "1/s", Shape::PerJoint, 150.0, Bounds::at_least(0.0))
        },
        ParamSpec {
            search: Some((0.001, 0.5)),
            meaning: "TDR estimator gain k3",
            equation: "(4.18), Table 4.4",
            ..ParamSpec::new("k3", "1/s", Shape::PerJoint, 0.12, Bounds::at_least(0.0))
        },
        VELOCITY_FILTER_HZ,
        TDE_SMOOTHING_HZ,
    ],
    needs: Needs::JOINTS,
    build: build_abtde,
};

fn smoothing(p: &Params) -> Result<f64> {
    p.scalar(TDE_SMOOTHING_HZ.name)
}

fn build_bitde_r(p: &Params, ctx: &BuildContext<'_>) -> Result<Box<dyn Controller>> {
    let g = BitdeGains { k1: p.vector("k1")?, k2: p.vector("k2")?, k3: p.vector("k3")?, gamma: p.vector("gamma")? };
    Ok(Box::new(Bitde::bitde_r(g, velocity_of(p, ctx)?, smoothing(p)?)))
}

fn build_bitde(p: &Params, ctx: &BuildContext<'_>) -> Result<Box<dyn Controller>> {
    let n = ctx.model.dof();
    let g = BitdeGains { k1: p.vector("k1")?, k2: p.vector("k2")?, k3: vec![0.0; n], gamma: p.vector("gamma")? };
    Ok(Box::new(Bitde::bitde(g, velocity_of(p, ctx)?, smoothing(p)?)))
}

fn build_abtde(p: &Params, ctx: &BuildContext<'_>) -> Result<Box<dyn Controller>> {
    let n = ctx.model.dof();
    let g = BitdeGains { k1: p.vector("k1")?, k2: p.vector("k2")?, k3: p.vector("k3")?, gamma: vec![0.0; n] };
    Ok(Box::new(Bitde::abtde(g, velocity_of(p, ctx)?, smoothing(p)?)))
}

/// BITDE-R / BITDE / ABTDE gains (see [`BITDE_R`]).
#[derive(Clone, Debug, PartialEq)]
pub struct BitdeGains {
    /// k1 per joint.
    pub k1: Vec<f64>,
    /// k2 per joint.
    pub k2: Vec<f64>,
    /// k3 per joint (0 = no TDR estimator).
    pub k3: Vec<f64>,
    /// Γ per joint (0 = no integral term).
    pub gamma: Vec<f64>,
}

/// The backstepping TDE law of chs. 4–5 (module docs).
pub struct Bitde {
    /// Position error gain k1 of (5.12), per joint (1/s).
    pub k1: Vec<f64>,
    /// Velocity error gain k2 of (5.27), per joint (1/s).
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

impl Bitde {
    /// BITDE-R; `velocity` is how the velocity is measured, `smoothing_hz`
    /// the TDE low-pass (∞ = none).
    pub fn bitde_r(gains: BitdeGains, velocity: Velocity, smoothing_hz: f64) -> Bitde {
        Bitde::new(BITDE_R.name, gains, velocity, smoothing_hz)
    }

    /// BITDE: the law with k3 = 0 (the gains' k3 is ignored).
    // Named after the law it builds, beside its sibling laws' constructors.
    #[allow(clippy::self_named_constructors)]
    pub fn bitde(gains: BitdeGains, velocity: Velocity, smoothing_hz: f64) -> Bitde {
        let k3 = vec![0.0; gains.k1.len()];
        Bitde::new(BITDE.name, BitdeGains { k3, ..gains }, velocity, smoothing_hz)
    }

    /// ABTDE: the law with Γ = 0 (the gains' Γ is ignored).
    pub fn abtde(gains: BitdeGains, velocity: Velocity, smoothing_hz: f64) -> Bitde {
        let gamma = vec![0.0; gains.k1.len()];
        Bitde::new(ABTDE.name, BitdeGains { gamma, ..gains }, velocity, smoothing_hz)
    }

    fn new(name: &'static str, gains: BitdeGains, velocity: Velocity, smoothing_hz: f64) -> Bitde {
        let BitdeGains { k1, k2, k3, gamma } = gains;
        Bitde {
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

    /// BITDE-R with the thesis's gains (Table 5.4: k1 = 15, k2 = 55.5, k3 = 0.01; Γ = 2) and no TDE low-pass.
    pub fn thesis(n: usize, velocity: Velocity) -> Bitde {
        let g = BitdeGains { k1: vec![15.0; n], k2: vec![55.5; n], k3: vec![0.01; n], gamma: vec![2.0; n] };
        Bitde::bitde_r(g, velocity, f64::INFINITY)
    }

    /// ε̂ of the TDR estimator.
    pub fn tdr(&self) -> &[f64] {
        self.tdr.value()
    }
}

impl Controller for Bitde {
    fn name(&self) -> &str {
        self.name
    }

    fn configure(&mut self, ctx: &ControlContext<'_>) -> Result<()> {
        let n = ctx.model.dof();
        check_gains("k1", &self.k1, n)?;
        check_gains("k2", &self.k2, n)?;
        check_gains("gamma", &self.gamma, n)?;
        self.tdr.configure("k3", n)?;
        self.tde.configure(n)?;
        self.integral = vec![0.0; n];
        self.e2 = vec![0.0; n];
        self.a = vec![0.0; n];
        Ok(())
    }

    fn reset(&mut self) {
        self.tdr.clear();
        self.tde.clear();
        self.integral.fill(0.0);
        self.e2.fill(0.0);
        self.a.fill(0.0);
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
