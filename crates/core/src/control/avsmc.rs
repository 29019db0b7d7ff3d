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

use super::params::{Bounds, BuildContext, ParamSpec, Params, Shape};
use super::registry::ControllerSpec;
use super::tde::{velocity_of, TdrEstimator, TimeDelayEstimator, Velocity, TDE_SMOOTHING_HZ, VELOCITY_FILTER_HZ};
use super::visual::{cartesian_errors, measured_position, CartesianErrors, KinematicRegressor};
use super::{check_gains, ControlContext, ControlInput, Controller, Interfaces, Needs};
use crate::error::{Error, Result};
use crate::multibody::data::Data;
use crate::multibody::dynamics::rnea;
use crate::multibody::model::Model;

const fn scalar(
    name: &'static str,
    unit: &'static str,
    default: f64,
    meaning: &'static str,
    equation: &'static str,
) -> ParamSpec {
    ParamSpec { meaning, equation, ..ParamSpec::new(name, unit, Shape::Scalar, default, Bounds::at_least(0.0)) }
}
const K1: ParamSpec =
    ParamSpec { search: Some((5.0, 60.0)), ..scalar("k1", "1/s", 20.0, "Cartesian error gain k1", "(6.13), § 6.4.1") };
const K2: ParamSpec =
    ParamSpec { search: Some((20.0, 200.0)), ..scalar("k2", "1/s", 70.0, "sliding gain k2", "(6.23), § 6.4.1") };
const K3: ParamSpec =
    ParamSpec { search: Some((2.0, 50.0)), ..scalar("k3", "", 18.0, "switching gain k3", "(6.23), § 6.4.1") };
const KF: ParamSpec = ParamSpec {
    search: Some((10.0, 5000.0)),
    bounds: Bounds::above(0.0),
    ..scalar("kf", "", 0.01, "kinematic adaptation gain k_f", "(6.22), § 6.4.1")
};
const BETA: ParamSpec = scalar("beta", "", 10.0, "dynamic adaptation constant β", "(6.24), § 6.4.1");
const FILTER: ParamSpec = ParamSpec {
    bounds: Bounds::above(0.0),
    ..scalar("filter", "rad/s", 20.0, "Λ of the filtered regressor (not in the thesis: ASSUMED)", "(6.6)")
};
const K_NULL_P: ParamSpec = scalar("k_null_p", "1/s²", 25.0, "null-space posture stiffness (ours)", "");
const K_NULL_D: ParamSpec = scalar("k_null_d", "1/s", 10.0, "null-space posture damping (ours)", "");

/// Needs a Cartesian path; sees the hand through the camera when one is fitted, else by the nominal FK.
const NEEDS: Needs = Needs {
    required: Interfaces { wrench: false, cuff: false, camera: false, cartesian_reference: true },
    optional: Interfaces { wrench: false, cuff: false, camera: true, cartesian_reference: false },
};

/// Registry entry: AVSMC-R.
pub const AVSMC_R: ControllerSpec = ControllerSpec {
    name: "AVSMC-R",
    file: file!(),
    source: "document 002 ch. 6, eqs. (6.6)–(6.27)",
    summary: "adaptive visual sliding-mode control with TDE and the recursive TDR term",
    params: &[
        K1,
        K2,
        K3,
        ParamSpec {
            search: Some((0.001, 0.1)),
            meaning: "recursive term's gain k4",
            equation: "(6.25), § 6.4.1",
            ..ParamSpec::new("k4", "", Shape::PerJoint, 0.5, Bounds::at_least(0.0))
        },
        KF,
        BETA,
        FILTER,
        K_NULL_P,
        K_NULL_D,
        VELOCITY_FILTER_HZ,
        TDE_SMOOTHING_HZ,
    ],
    needs: NEEDS,
    build: build_avsmc_r,
};

/// Registry entry: AVSMC (Table 6.4's "without").
pub const AVSMC: ControllerSpec = ControllerSpec {
    name: "AVSMC",
    file: file!(),
    source: "document 002 ch. 6, Table 6.4's \"without\"",
    summary: "AVSMC-R without the recursive term (k4 = 0)",
    params: &[K1, K2, K3, KF, BETA, FILTER, K_NULL_P, K_NULL_D, VELOCITY_FILTER_HZ, TDE_SMOOTHING_HZ],
    needs: NEEDS,
    build: build_avsmc,
};

fn gains(p: &Params) -> Result<AvsmcGains> {
    Ok(AvsmcGains {
        k1: p.scalar("k1")?,
        k2: p.scalar("k2")?,
        k3: p.scalar("k3")?,
        kf: p.scalar("kf")?,
        beta: p.scalar("beta")?,
        filter: p.scalar("filter")?,
        k_null_p: p.scalar("k_null_p")?,
        k_null_d: p.scalar("k_null_d")?,
    })
}

fn build_avsmc_r(p: &Params, ctx: &BuildContext<'_>) -> Result<Box<dyn Controller>> {
    let (v, s) = (velocity_of(p, ctx)?, p.scalar(TDE_SMOOTHING_HZ.name)?);
    Ok(Box::new(Avsmc::avsmc_r(gains(p)?, p.vector("k4")?, v, s)))
}

fn build_avsmc(p: &Params, ctx: &BuildContext<'_>) -> Result<Box<dyn Controller>> {
    let (v, s) = (velocity_of(p, ctx)?, p.scalar(TDE_SMOOTHING_HZ.name)?);
    Ok(Box::new(Avsmc::avsmc(gains(p)?, ctx.model.dof(), v, s)))
}

/// Gains of (6.22)–(6.25) and the filter of (6.6) (see [`AVSMC_R`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AvsmcGains {
    /// k1.
    pub k1: f64,
    /// k2.
    pub k2: f64,
    /// k3.
    pub k3: f64,
    /// k_f.
    pub kf: f64,
    /// β.
    pub beta: f64,
    /// Λ of (6.6), rad/s (not given in the thesis: 20 rad/s, ASSUMED).
    pub filter: f64,
    /// Null-space posture stiffness.
    pub k_null_p: f64,
    /// Null-space posture damping.
    pub k_null_d: f64,
}

impl AvsmcGains {
    /// § 6.4.1: k1 = 20, k2 = 70, k3 = 18, k_f = 0.01, β = 10.
    pub fn thesis() -> AvsmcGains {
        AvsmcGains { k1: 20.0, k2: 70.0, k3: 18.0, kf: 0.01, beta: 10.0, filter: 20.0, k_null_p: 25.0, k_null_d: 10.0 }
    }
}

/// AVSMC-R / AVSMC (module docs).
pub struct Avsmc {
    /// Its gains.
    pub gains: AvsmcGains,
    name: &'static str,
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
    /// AVSMC-R; `k4`: the recursive term's gain per joint.
    pub fn avsmc_r(gains: AvsmcGains, k4: Vec<f64>, velocity: Velocity, smoothing_hz: f64) -> Avsmc {
        Avsmc::new(AVSMC_R.name, gains, k4, velocity, smoothing_hz)
    }

    /// AVSMC: the law without the recursive term, for `n` joints.
    // Named after the law it builds, beside its sibling laws' constructors.
    #[allow(clippy::self_named_constructors)]
    pub fn avsmc(gains: AvsmcGains, n: usize, velocity: Velocity, smoothing_hz: f64) -> Avsmc {
        Avsmc::new(AVSMC.name, gains, vec![0.0; n], velocity, smoothing_hz)
    }

    fn new(name: &'static str, gains: AvsmcGains, k4: Vec<f64>, velocity: Velocity, smoothing_hz: f64) -> Avsmc {
        Avsmc {
            gains,
            name,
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

    /// The adaptive kinematic regressor (`visual.rs`), once configured.
    pub fn kinematics(&self) -> Option<&KinematicRegressor> {
        self.kin.as_ref()
    }
}

impl Controller for Avsmc {
    fn name(&self) -> &str {
        self.name
    }

    fn needs(&self) -> Needs {
        NEEDS
    }

    fn configure(&mut self, ctx: &ControlContext<'_>) -> Result<()> {
        let (model, n) = (ctx.model, ctx.model.dof());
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
        self.tdr.configure("k4", n)?;
        self.tde.configure(n)?;
        self.kin = Some(KinematicRegressor::new(model, model.end_effector)?);
        self.s = vec![0.0; n];
        self.a = vec![0.0; n];
        self.posture = vec![0.0; n];
        Ok(())
    }

    fn reset(&mut self) {
        self.tdr.clear();
        self.tde.clear();
        if let Some(kin) = &mut self.kin {
            kin.reset();
        }
        self.start_offset = None;
        self.e_x = Vector3::zeros();
        for v in [&mut self.s, &mut self.a, &mut self.posture] {
            v.fill(0.0);
        }
    }

    fn step(&mut self, x: &ControlInput<'_>, model: &Model, data: &mut Data, out: &mut [f64]) -> Result<()> {
        let n = model.dof();
        let g = self.gains;
        let (pos, xd) = measured_position(model, data, x, "AVSMC")?;
        self.tde.estimate(model, data, x.qd, x.dt)?;
        let kin = self.kin.as_mut().ok_or_else(|| Error::argument("controller", "AVSMC used before configure"))?;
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
