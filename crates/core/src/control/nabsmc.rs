//! Neural adaptive backstepping sliding-mode control (NABSMC), document 000
//! (Wu, Chen, Wu 2019), eqs. (3)–(28), in that paper's error convention
//! e1 = θ_d − θ (errata 000):
//!
//! - (3)–(6): e1 = θ_d − θ, ė1 = θ̇_d − θ̇, α1 = C e1, e2 = ė1 + α1;
//! - (10): s = λ e1 + e2 = (λ + C) e1 + ė1;
//! - (13): U_eq = M[(λ + C)ė1 + θ̈_d] + V θ̇ + τ_f − J1ᵀΓ1 − J2ᵀΓ2, Γ1 the
//!   upper-arm cuff's F/T and Γ2 the end effector's, each where fitted (the
//!   cuff reads the upper arm's weight, the handle the hand's and any push:
//!   `world::human::sensed_segments`);
//! - (14), (15): U_hit = M[e1 + K sat(s)], sat with dead-zone compensation in
//!   the odd form of errata 000: sign(s) outside |s| ≤ φ, ((1 − ρ)s + ρφ·sign(s))/φ inside;
//! - (19), (20), (22): U_dis = M[ε̂ + β̂], β̂_i = Σ_j W_ij φ_j(ξ), Gaussian φ_j on
//!   ξ = [θ, θ̇, e1, ė1];
//! - (26), (27): adaptation ε̂̇ = η s, Ẇ = s φ(ξ)ᵀ Fᵀ (F = f·I), integrated by
//!   explicit Euler at the control period after the command is computed.
//!
//! Eq. (1) has no gravity term: the exoskeleton has passive spring gravity
//! balance and the residue is part of the lumped uncertainty D_u that the
//! observer estimates. `gravity = true` adds the nominal G(θ) to U_eq (for
//! robots without springs and for the exact-model checks).
//!
//! RBFN details the paper does not give (errata 000): M nodes (default 9),
//! inputs normalised by (θ: π/2, θ̇: 2 rad/s, e1: 0.2 rad, ė1: 1 rad/s) so
//! every component is O(1), centres m_j = c_j·(1,…,1) with c_j evenly
//! spaced in [−1, 1], common width b = ½√(dim ξ) (so φ_j(0) = exp(−2c_j²) ∈
//! [0.14, 1]), W(0) = 0, ε̂(0) = 0. Two readings of eq. (19)–(20) are
//! implemented: `per_joint_basis = false` feeds the whole ξ ∈ R^{4n} to one
//! shared layer (the equations as printed); `true` (default) gives output i
//! its own layer on ξ_i = [θ_i, θ̇_i, e1_i, ė1_i] — the usual decentralised
//! form; with the shared layer, the shoulder rotation's estimate follows the
//! flexion joint's state and its tracking degrades (docs/experiments.md).
//!
//! OBSMC (the paper's baseline, ref. \[36\]) is this law without the observer
//! (U = U_eq + U_hit, errata 000), see [`OBSMC`] and [`Nabsmc::obsmc`].

use super::params::{Bounds, BuildContext, ParamDefault, ParamSpec, Params, Shape};
use super::registry::ControllerSpec;
use super::{
    add_friction_compensation, check_gains, wrench_in_base, ControlContext, ControlInput, Controller, Interfaces, Needs,
};
use crate::error::{Error, Result};
use crate::multibody::data::Data;
use crate::multibody::dynamics::{gravity, rnea};
use crate::multibody::kinematics::frame_jacobian;
use crate::multibody::model::{FrameId, Model};

const C: ParamSpec = ParamSpec {
    search: Some((0.5, 30.0)),
    meaning: "backstepping gain C (with λ, the sliding slope λ + C)",
    equation: "(11)",
    ..ParamSpec::new("c", "1/s", Shape::PerJoint, 5.0, Bounds::at_least(0.0))
};
const LAMBDA: ParamSpec = ParamSpec {
    search: Some((0.5, 30.0)),
    meaning: "sliding-surface gain λ",
    equation: "(12)",
    ..ParamSpec::new("lambda", "1/s", Shape::PerJoint, 5.0, Bounds::at_least(0.0))
};
const K: ParamSpec = ParamSpec {
    search: Some((1.0, 100.0)),
    meaning: "hitting gain K",
    equation: "(14)",
    ..ParamSpec::new("k", "rad/s²", Shape::PerJoint, 2.0, Bounds::at_least(0.0))
};
const PHI: ParamSpec = ParamSpec {
    meaning: "boundary layer φ of sat",
    equation: "(15)",
    ..ParamSpec::new("phi", "rad/s", Shape::Scalar, 0.05, Bounds::above(0.0))
};
const RHO: ParamSpec = ParamSpec {
    meaning: "dead-zone compensation ρ of sat",
    equation: "(15)",
    ..ParamSpec::new("rho", "", Shape::Scalar, 0.2, Bounds::half_open(0.0, 1.0))
};
const GRAVITY: ParamSpec = ParamSpec {
    meaning: "add the nominal gravity G (eq. 1 has none: the robot's springs balance it)",
    ..ParamSpec::new("gravity", "", Shape::Flag, 0.0, Bounds::within(0.0, 1.0))
};
const FRICTION: ParamSpec = ParamSpec {
    default: ParamDefault::Rule { rule: super::FRICTION_RULE, of: super::friction_default },
    meaning: "add the nominal friction compensation τ_f",
    equation: "(1)",
    ..ParamSpec::new("friction", "", Shape::Flag, 1.0, Bounds::within(0.0, 1.0))
};
/// Uses the F/T sensors when fitted (−J1ᵀΓ1 − J2ᵀΓ2 of eq. 13).
const NEEDS: Needs = Needs {
    required: Interfaces::JOINTS,
    optional: Interfaces { wrench: true, cuff: true, camera: false, cartesian_reference: false },
};

/// Registry entry: NABSMC.
pub const NABSMC: ControllerSpec = ControllerSpec {
    name: "NABSMC",
    file: file!(),
    source: "document 000, eqs. (3)–(28)",
    summary: "neural adaptive backstepping SMC: backstepping SMC with an RBF-network uncertainty observer",
    params: &[
        C,
        LAMBDA,
        K,
        PHI,
        RHO,
        ParamSpec {
            search: Some((0.1, 50.0)),
            meaning: "adaptation rate η of the observer's offset ε̂",
            equation: "(26)",
            ..ParamSpec::new("eta", "", Shape::Scalar, 5.0, Bounds::above(0.0))
        },
        ParamSpec {
            search: Some((1.0, 1000.0)),
            meaning: "adaptation rate f of the RBF weights (F = f·I)",
            equation: "(27)",
            ..ParamSpec::new("f", "", Shape::Scalar, 10.0, Bounds::above(0.0))
        },
        ParamSpec {
            meaning: "RBF hidden nodes",
            equation: "(19)–(20)",
            ..ParamSpec::new("nodes", "", Shape::Count, 9.0, Bounds::within(1.0, 1000.0))
        },
        GRAVITY,
        FRICTION,
        ParamSpec {
            meaning:
                "one RBF layer per joint on its own [θ_i, θ̇_i, e1_i, ė1_i] (else one layer on the whole ξ, as printed)",
            equation: "(19)–(20)",
            ..ParamSpec::new("per_joint_basis", "", Shape::Flag, 1.0, Bounds::within(0.0, 1.0))
        },
    ],
    needs: NEEDS,
    build: build_nabsmc,
};

/// Registry entry: OBSMC, document 000's baseline.
pub const OBSMC: ControllerSpec = ControllerSpec {
    name: "OBSMC",
    file: file!(),
    source: "document 000's baseline (ref. [36]), errata 000",
    summary: "the NABSMC law without the neural observer, U = U_eq + U_hit",
    params: &[C, LAMBDA, K, ParamSpec { search: Some((0.01, 2.0)), ..PHI }, RHO, GRAVITY, FRICTION],
    needs: NEEDS,
    build: build_obsmc,
};

/// NABSMC / OBSMC gains (see [`NABSMC`] for units and meaning).
#[derive(Clone, Debug, PartialEq)]
pub struct NabsmcGains {
    /// C per joint.
    pub c: Vec<f64>,
    /// λ per joint.
    pub lambda: Vec<f64>,
    /// K per joint.
    pub k: Vec<f64>,
    /// Boundary layer φ.
    pub phi: f64,
    /// Dead-zone compensation ρ.
    pub rho: f64,
    /// Adaptation rate η.
    pub eta: f64,
    /// Adaptation rate f.
    pub f: f64,
    /// RBF nodes.
    pub nodes: usize,
}

fn gains(p: &Params, eta: f64, f: f64, nodes: usize) -> Result<NabsmcGains> {
    Ok(NabsmcGains {
        c: p.vector("c")?,
        lambda: p.vector("lambda")?,
        k: p.vector("k")?,
        phi: p.scalar("phi")?,
        rho: p.scalar("rho")?,
        eta,
        f,
        nodes,
    })
}

fn options(mut c: Nabsmc, p: &Params, per_joint_basis: bool) -> Result<Box<dyn Controller>> {
    c.gravity = p.flag("gravity")?;
    c.friction = p.flag("friction")?;
    c.per_joint_basis = per_joint_basis;
    Ok(Box::new(c))
}

fn build_nabsmc(p: &Params, _: &BuildContext<'_>) -> Result<Box<dyn Controller>> {
    let g = gains(p, p.scalar("eta")?, p.scalar("f")?, p.count("nodes")?)?;
    options(Nabsmc::nabsmc(g), p, p.flag("per_joint_basis")?)
}

/// OBSMC has no observer; η, f and the nodes keep NABSMC's defaults (unused).
fn build_obsmc(p: &Params, _: &BuildContext<'_>) -> Result<Box<dyn Controller>> {
    options(Nabsmc::obsmc(gains(p, 5.0, 10.0, 9)?), p, true)
}

/// sat(s) with dead-zone compensation (eq. 15, odd form of errata 000).
#[inline]
pub fn sat_dead_zone(s: f64, phi: f64, rho: f64) -> f64 {
    if s.abs() > phi {
        s.signum()
    } else if s == 0.0 {
        0.0
    } else {
        ((1.0 - rho) * s + rho * phi * s.signum()) / phi
    }
}

/// A Gaussian radial-basis-function layer (eqs. 19–20) with normalised inputs.
#[derive(Clone, Debug, PartialEq)]
pub struct Rbfn {
    /// c_j of each node: node j is centred at m_j = c_j·(1,…,1) in the
    /// normalised input space.
    pub centres: Vec<f64>,
    /// Common width b of the Gaussians, in normalised units.
    pub width: f64,
    /// Normalising scale of each input component (that component's unit):
    /// the layer sees ξ_k / scale_k.
    pub scale: Vec<f64>,
}

impl Rbfn {
    /// `nodes` centres on the diagonal of the normalised input space of
    /// dimension `scale.len()`, evenly spaced in [−1, 1], width ½√(dim).
    pub fn diagonal(nodes: usize, scale: Vec<f64>) -> Rbfn {
        let centres =
            (0..nodes).map(|j| if nodes == 1 { 0.0 } else { -1.0 + 2.0 * j as f64 / (nodes - 1) as f64 }).collect();
        let width = 0.5 * (scale.len() as f64).sqrt();
        Rbfn { centres, width, scale }
    }

    /// φ_j(ξ) for every node into `out`.
    pub fn eval(&self, xi: &[f64], out: &mut [f64]) {
        for (j, c) in self.centres.iter().enumerate() {
            let d2: f64 = xi.iter().zip(&self.scale).map(|(x, s)| (x / s - c).powi(2)).sum();
            out[j] = (-d2 / (2.0 * self.width * self.width)).exp();
        }
    }

    /// ∂φ_j/∂ξ into `out` (length of ξ).
    pub fn gradient(&self, xi: &[f64], j: usize, out: &mut [f64]) {
        let mut phi = vec![0.0; self.centres.len()];
        self.eval(xi, &mut phi);
        let c = self.centres[j];
        for (k, (x, s)) in xi.iter().zip(&self.scale).enumerate() {
            out[k] = -phi[j] * (x / s - c) / (self.width * self.width * s);
        }
    }
}

/// The backstepping sliding-mode law, with (NABSMC) or without (OBSMC) the RBFN observer.
pub struct Nabsmc {
    /// Its gains.
    pub gains: NabsmcGains,
    /// Whether the RBFN observer U_dis is used (NABSMC) or not (OBSMC).
    pub observer: bool,
    /// Whether the nominal gravity G(θ) is added to U_eq (eq. 1 has none).
    pub gravity: bool,
    /// Whether the nominal friction compensation τ_f is added.
    pub friction: bool,
    /// One RBF layer per joint on its own ξ_i (true) or one shared layer on
    /// the whole ξ (false, the equations as printed).
    pub per_joint_basis: bool,
    name: &'static str,
    /// The frame the upper-arm cuff's reading is expressed in, where the robot has one.
    cuff_frame: Option<FrameId>,
    rbfn: Rbfn,
    w: Vec<f64>,
    eps: Vec<f64>,
    basis: Vec<f64>,
    xi: Vec<f64>,
    s: Vec<f64>,
    e1: Vec<f64>,
    a: Vec<f64>,
}

impl Nabsmc {
    /// NABSMC with these gains.
    // Named after the law it builds, beside its sibling laws' constructors.
    #[allow(clippy::self_named_constructors)]
    pub fn nabsmc(gains: NabsmcGains) -> Nabsmc {
        Nabsmc {
            gains,
            observer: true,
            gravity: false,
            friction: true,
            per_joint_basis: true,
            name: NABSMC.name,
            cuff_frame: None,
            rbfn: Rbfn::diagonal(1, vec![1.0]),
            w: Vec::new(),
            eps: Vec::new(),
            basis: Vec::new(),
            xi: Vec::new(),
            s: Vec::new(),
            e1: Vec::new(),
            a: Vec::new(),
        }
    }

    /// The same law without the neural observer: OBSMC.
    pub fn obsmc(gains: NabsmcGains) -> Nabsmc {
        Nabsmc { observer: false, name: OBSMC.name, ..Nabsmc::nabsmc(gains) }
    }

    /// V3 of eq. (24) when the model is exact and undisturbed (β = 0, so
    /// W* = 0 and ε_m = 0): ½|e1|² + ½|s|² + |ε̂|²/(2η) + tr(W Wᵀ)/(2f).
    pub fn lyapunov_exact(&self) -> f64 {
        let sq = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>();
        let mut v = 0.5 * sq(&self.e1) + 0.5 * sq(&self.s);
        if self.observer {
            v += sq(&self.eps) / (2.0 * self.gains.eta) + sq(&self.w) / (2.0 * self.gains.f);
        }
        v
    }

    /// The RBF weights W, row-major n × `nodes` (W_ij at index i·nodes + j).
    pub fn weights(&self) -> &[f64] {
        &self.w
    }

    /// Basis values feeding output i.
    fn basis_of(&self, i: usize) -> &[f64] {
        let m = self.gains.nodes;
        if self.per_joint_basis {
            &self.basis[i * m..(i + 1) * m]
        } else {
            &self.basis[..m]
        }
    }
}

impl Controller for Nabsmc {
    fn name(&self) -> &str {
        self.name
    }

    fn needs(&self) -> Needs {
        NEEDS
    }

    fn configure(&mut self, ctx: &ControlContext<'_>) -> Result<()> {
        let n = ctx.model.dof();
        check_gains("C", &self.gains.c, n)?;
        check_gains("lambda", &self.gains.lambda, n)?;
        check_gains("K", &self.gains.k, n)?;
        for (name, v) in [("phi", self.gains.phi), ("eta", self.gains.eta), ("F", self.gains.f)] {
            if v.is_nan() || v <= 0.0 || v.is_infinite() {
                return Err(Error::argument(name, format!("{v} must be finite and > 0")));
            }
        }
        if !(0.0..1.0).contains(&self.gains.rho) {
            return Err(Error::argument("rho", format!("dead-zone compensation {} must be in [0, 1)", self.gains.rho)));
        }
        if self.gains.nodes == 0 || self.gains.nodes > 1000 {
            return Err(Error::argument("nodes", format!("{} must be in 1..=1000", self.gains.nodes)));
        }
        let scales = [std::f64::consts::FRAC_PI_2, 2.0, 0.2, 1.0];
        let scale: Vec<f64> = if self.per_joint_basis {
            scales.to_vec()
        } else {
            scales.iter().flat_map(|s| std::iter::repeat_n(*s, n)).collect()
        };
        self.cuff_frame = match crate::world::human::upper_arm_cuff(&ctx.model.name) {
            Some(link) => Some(ctx.model.frame_id(link)?),
            None => None,
        };
        self.rbfn = Rbfn::diagonal(self.gains.nodes, scale);
        self.w = vec![0.0; n * self.gains.nodes];
        self.eps = vec![0.0; n];
        self.basis = vec![0.0; if self.per_joint_basis { n * self.gains.nodes } else { self.gains.nodes }];
        self.xi = vec![0.0; 4 * n];
        self.s = vec![0.0; n];
        self.e1 = vec![0.0; n];
        self.a = vec![0.0; n];
        Ok(())
    }

    fn reset(&mut self) {
        for v in [&mut self.w, &mut self.eps, &mut self.basis, &mut self.xi, &mut self.s, &mut self.e1, &mut self.a] {
            v.fill(0.0);
        }
    }

    fn step(&mut self, x: &ControlInput<'_>, model: &Model, data: &mut Data, out: &mut [f64]) -> Result<()> {
        let n = model.dof();
        let m = self.gains.nodes;
        for i in 0..n {
            let e1 = x.q_des[i] - x.q[i];
            let de1 = x.qd_des[i] - x.qd[i];
            let lc = self.gains.lambda[i] + self.gains.c[i];
            let s = lc * e1 + de1;
            self.e1[i] = e1;
            self.s[i] = s;
            self.xi[i] = x.q[i];
            self.xi[n + i] = x.qd[i];
            self.xi[2 * n + i] = e1;
            self.xi[3 * n + i] = de1;
            // (13)+(14): acceleration part of U_eq + U_hit.
            self.a[i] =
                lc * de1 + x.qdd_des[i] + e1 + self.gains.k[i] * sat_dead_zone(s, self.gains.phi, self.gains.rho);
        }
        if self.observer {
            if self.per_joint_basis {
                for i in 0..n {
                    let xi_i = [self.xi[i], self.xi[n + i], self.xi[2 * n + i], self.xi[3 * n + i]];
                    self.rbfn.eval(&xi_i, &mut self.basis[i * m..(i + 1) * m]);
                }
            } else {
                self.rbfn.eval(&self.xi, &mut self.basis);
            }
            for i in 0..n {
                let phi = self.basis_of(i);
                let beta: f64 = (0..m).map(|j| self.w[i * m + j] * phi[j]).sum();
                self.a[i] += self.eps[i] + beta; // (22)
            }
        }
        let tau = rnea(model, data, x.q, x.qd, &self.a, &[])?;
        out.copy_from_slice(tau.as_slice());
        if !self.gravity {
            let g = gravity(model, data, x.q)?;
            for i in 0..n {
                out[i] -= g[i];
            }
        }
        if self.friction {
            add_friction_compensation(model, x.qd, out);
        }
        // −J1ᵀΓ1 − J2ᵀΓ2 with Γ1, Γ2 the cuff's and the handle's wrench in base axes.
        let sensors = [(self.cuff_frame, x.cuff), (Some(model.end_effector), x.wrench)];
        for (frame, reading) in sensors {
            if let (Some(frame), Some(w)) = (frame, reading) {
                let g = wrench_in_base(model, data, x.q, frame, w)?;
                let j = frame_jacobian(model, data, x.q, frame)?;
                for i in 0..n {
                    out[i] -= (0..6).map(|r| j[(r, i)] * g[r]).sum::<f64>();
                }
            }
        }
        if self.observer {
            // (26), (27) by explicit Euler.
            for i in 0..n {
                self.eps[i] += self.gains.eta * self.s[i] * x.dt;
                let start = if self.per_joint_basis { i * m } else { 0 };
                for j in 0..m {
                    self.w[i * m + j] += x.dt * self.gains.f * self.s[i] * self.basis[start + j];
                }
            }
        }
        Ok(())
    }

    fn log_names(&self) -> Vec<String> {
        let n = self.s.len();
        let mut v = vec!["W_norm".to_string(), "eps_hat_norm".to_string(), "V3_exact".to_string()];
        v.extend((0..n).map(|i| format!("s_{i}")));
        v.extend((0..n).map(|i| format!("eps_hat_{i}")));
        v
    }

    fn log(&self, out: &mut [f64]) {
        let n = self.s.len();
        let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        out[0] = norm(&self.w);
        out[1] = norm(&self.eps);
        out[2] = self.lyapunov_exact();
        out[3..3 + n].copy_from_slice(&self.s);
        out[3 + n..3 + 2 * n].copy_from_slice(&self.eps);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sat_is_odd_bounded_and_continuous_at_the_boundary_layer() {
        let (phi, rho) = (0.1, 0.3);
        for k in 0..=400 {
            let s = -0.2 + k as f64 * 0.001;
            let v = sat_dead_zone(s, phi, rho);
            assert!((v + sat_dead_zone(-s, phi, rho)).abs() < 1e-15, "odd at {s}");
            assert!(v.abs() <= 1.0 + 1e-15);
        }
        for edge in [phi, -phi] {
            let (a, b) = (sat_dead_zone(edge * (1.0 - 1e-12), phi, rho), sat_dead_zone(edge * (1.0 + 1e-12), phi, rho));
            assert!((a - b).abs() < 1e-9, "continuous at {edge}");
        }
        // The dead-zone compensation: ±ρ just off zero.
        assert!((sat_dead_zone(1e-12, phi, rho) - rho).abs() < 1e-9);
        assert_eq!(sat_dead_zone(0.0, phi, rho), 0.0);
    }

    #[test]
    fn rbfn_output_and_gradient_match_a_direct_evaluation() {
        let rbf = Rbfn::diagonal(5, vec![2.0, 0.5, 1.0]);
        let xi = [0.3, -0.1, 0.7];
        let mut phi = [0.0; 5];
        rbf.eval(&xi, &mut phi);
        for (j, c) in [-1.0f64, -0.5, 0.0, 0.5, 1.0].iter().enumerate() {
            let d2 = (0.3 / 2.0 - c).powi(2) + (-0.1 / 0.5 - c).powi(2) + (0.7 - c).powi(2);
            let b = 0.5 * 3f64.sqrt();
            assert!((phi[j] - (-d2 / (2.0 * b * b)).exp()).abs() < 1e-15);
            let mut g = [0.0; 3];
            rbf.gradient(&xi, j, &mut g);
            for k in 0..3 {
                let h = 1e-6;
                let (mut xp, mut xm) = (xi, xi);
                xp[k] += h;
                xm[k] -= h;
                let (mut pp, mut pm) = ([0.0; 5], [0.0; 5]);
                rbf.eval(&xp, &mut pp);
                rbf.eval(&xm, &mut pm);
                assert!((g[k] - (pp[j] - pm[j]) / (2.0 * h)).abs() < 1e-8);
            }
        }
    }

    #[test]
    fn adaptation_laws_take_the_hand_computed_step() {
        let model = crate::multibody::robots::pam4();
        let mut d = Data::new(&model);
        let gains = NabsmcGains {
            c: vec![2.0; 4],
            lambda: vec![3.0; 4],
            k: vec![1.0; 4],
            phi: 0.1,
            rho: 0.2,
            eta: 4.0,
            f: 10.0,
            nodes: 3,
        };
        let mut c = Nabsmc::nabsmc(gains);
        let ctx = ControlContext { model: &model, dt: 0.01, provided: super::super::ALL_INTERFACES };
        super::super::prepare(&mut c, &ctx).unwrap();
        let q = [0.2, 0.3, 0.1, 0.5];
        let q_des = [0.25, 0.3, 0.1, 0.5];
        let zero = [0.0; 4];
        let x = ControlInput {
            t: 0.0,
            dt: 0.01,
            q: &q,
            qd: &zero,
            q_des: &q_des,
            qd_des: &zero,
            qdd_des: &zero,
            wrench: None,
            cuff: None,
            camera: None,
            x_des: None,
        };
        let mut out = [0.0; 4];
        c.step(&x, &model, &mut d, &mut out).unwrap();
        // s_0 = (λ + C)e1 = 5 · 0.05 = 0.25; ε̂ += η s dt; W_0j += dt f s φ_j.
        assert!((c.eps[0] - 4.0 * 0.25 * 0.01).abs() < 1e-15);
        assert_eq!(c.eps[1], 0.0);
        let mut phi = [0.0; 3];
        c.rbfn.eval(&[c.xi[0], c.xi[4], c.xi[8], c.xi[12]], &mut phi);
        for j in 0..3 {
            assert!((c.w[j] - 0.01 * 10.0 * 0.25 * phi[j]).abs() < 1e-15);
        }
    }
}
