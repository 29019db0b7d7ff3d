//! Fuzzy sliding-mode control, document 001 (Chen et al. 2020) eqs. (33)–(36),
//! Table 1, with the adaptive fuzzy gain of AFSMC (Table 2) as an option:
//!
//! - (33): θ̃ = θ − θ_d, θ̇_r = θ̇_d − Λθ̃, s = θ̇ − θ̇_r;
//! - (34): equivalent control M θ̈_r + H θ̇_r + G on the nominal model (H the
//!   Coriolis matrix, θ̈_r = θ̈_d − Λθ̃̇);
//! - (35): reaching control K_r·FSMC(s, ṡ), FSMC the Mamdani system of Table 1
//!   (product inference, singleton inputs, centroid) on s/s_scale and
//!   ṡ/sd_scale, |FSMC| ≤ 1, s·FSMC(s, 0) ≤ 0;
//! - (36): u = B⁻¹(M θ̈_r + H θ̇_r + G + K_r FSMC): the controller returns the
//!   torque in parentheses and the runner applies B⁻¹ = diag(1/f_i(θ_i)) of
//!   eq. (30) and the one-way saturation, in one place, for every controller.
//!
//! AFSMC: k_r(i) = k_max(i)·|FIS₂(θ̃_i/e_scale, θ̃̇_i/ed_scale)|, FIS₂ the
//! Table 2 rules with correlation-minimum inference and centroid. Table 2
//! prints signed output sets NB…PB for a gain; we read them on [−1, 1] and
//! take the magnitude, which makes the gain large when the error and its
//! rate have the same sign (the error grows) and small when it decays
//! (documented choice; Fig. 5 is not in the text).
//!
//! ṡ is the backward difference of s low-passed at 10 Hz (it feeds a
//! normalised fuzzy input, not a derivative term).

use super::params::{Bounds, BuildContext, ParamDefault, ParamSpec, Params, Shape};
use super::registry::ControllerSpec;
use super::{check_gains, ControlContext, ControlInput, Controller, Needs};
use crate::control::fuzzy::{FuzzySystem, Inference};
use crate::error::{Error, Result};
use crate::filters::FirstOrder;
use crate::multibody::coriolis::coriolis_matrix;
use crate::multibody::data::Data;
use crate::multibody::dynamics::{crba, gravity};
use crate::multibody::model::Model;

const LAMBDA: ParamSpec = ParamSpec {
    default: ParamDefault::Rule { rule: "ω_n", of: lambda_default },
    search: Some((1.0, 30.0)),
    meaning: "sliding-surface slope Λ",
    equation: "(33)",
    ..ParamSpec::new("lambda", "1/s", Shape::PerJoint, 0.0, Bounds::at_least(0.0))
};
const KR: ParamSpec = ParamSpec {
    search: Some((1.0, 100.0)),
    meaning: "reaching gain K_r (AFSMC: its upper bound k_max)",
    equation: "(35)",
    ..ParamSpec::new("kr", "N·m", Shape::PerJoint, 5.0, Bounds::at_least(0.0))
};
const S_SCALE: ParamSpec = ParamSpec {
    search: Some((0.05, 5.0)),
    meaning: "normalising scale of s for the fuzzy input",
    equation: "Table 1",
    ..ParamSpec::new("s_scale", "rad/s", Shape::Scalar, 0.5, Bounds::above(0.0))
};
const SD_SCALE: ParamSpec = ParamSpec {
    meaning: "normalising scale of ṡ for the fuzzy input",
    equation: "Table 1",
    ..ParamSpec::new("sd_scale", "rad/s²", Shape::Scalar, 5.0, Bounds::above(0.0))
};

/// Registry entry: FSMC.
pub const FSMC: ControllerSpec = ControllerSpec {
    name: "FSMC",
    file: file!(),
    source: "document 001, eqs. (33)–(36), Table 1",
    summary: "fuzzy sliding-mode control: equivalent control plus K_r·FSMC(s, ṡ)",
    params: &[LAMBDA, KR, S_SCALE, SD_SCALE],
    needs: Needs::JOINTS,
    build: build_fsmc,
};

/// Registry entry: AFSMC.
pub const AFSMC: ControllerSpec = ControllerSpec {
    name: "AFSMC",
    file: file!(),
    source: "document 001, eqs. (33)–(36), Tables 1–2",
    summary: "FSMC with adaptive fuzzy reaching gains k_r(i) = k_max(i)·|FIS₂(θ̃/e_scale, θ̃̇/ed_scale)|",
    params: &[
        LAMBDA,
        KR,
        S_SCALE,
        SD_SCALE,
        ParamSpec {
            search: Some((0.01, 1.0)),
            meaning: "normalising scale of θ̃ for the gain's fuzzy system",
            equation: "Table 2",
            ..ParamSpec::new("e_scale", "rad", Shape::Scalar, 0.1, Bounds::above(0.0))
        },
        ParamSpec {
            meaning: "normalising scale of θ̃̇ for the gain's fuzzy system",
            equation: "Table 2",
            ..ParamSpec::new("ed_scale", "rad/s", Shape::Scalar, 0.5, Bounds::above(0.0))
        },
    ],
    needs: Needs::JOINTS,
    build: build_afsmc,
};

fn lambda_default(c: &BuildContext<'_>) -> Result<Vec<f64>> {
    Ok(vec![c.bandwidth(); c.model.dof()])
}

fn gains(p: &Params) -> Result<FsmcGains> {
    Ok(FsmcGains {
        lambda: p.vector("lambda")?,
        kr: p.vector("kr")?,
        s_scale: p.scalar("s_scale")?,
        sd_scale: p.scalar("sd_scale")?,
    })
}

fn build_fsmc(p: &Params, _: &BuildContext<'_>) -> Result<Box<dyn Controller>> {
    Ok(Box::new(Fsmc::fsmc(gains(p)?)))
}

fn build_afsmc(p: &Params, _: &BuildContext<'_>) -> Result<Box<dyn Controller>> {
    Ok(Box::new(Fsmc::afsmc(gains(p)?, p.scalar("e_scale")?, p.scalar("ed_scale")?)))
}

/// FSMC gains (see [`FSMC`]).
#[derive(Clone, Debug, PartialEq)]
pub struct FsmcGains {
    /// Λ per joint.
    pub lambda: Vec<f64>,
    /// K_r per joint.
    pub kr: Vec<f64>,
    /// Scale of s.
    pub s_scale: f64,
    /// Scale of ṡ.
    pub sd_scale: f64,
}

/// FSMC / AFSMC (module docs).
pub struct Fsmc {
    /// Its gains.
    pub gains: FsmcGains,
    /// AFSMC: normalising scales of θ̃ and θ̃̇; None = FSMC (fixed gains).
    pub adaptive: Option<(f64, f64)>,
    fsmc: FuzzySystem,
    gain: FuzzySystem,
    s: Vec<f64>,
    s_last: Vec<f64>,
    sd: Vec<FirstOrder>,
    k_now: Vec<f64>,
    qd_r: Vec<f64>,
    qdd_r: Vec<f64>,
    started: bool,
    dt: f64,
}

impl Fsmc {
    /// FSMC with these gains.
    // Named after the law it builds, beside its sibling laws' constructors.
    #[allow(clippy::self_named_constructors)]
    pub fn fsmc(gains: FsmcGains) -> Fsmc {
        Fsmc::new(gains, None)
    }

    /// AFSMC with these gains and the error scales (rad, rad/s) of its gain.
    pub fn afsmc(gains: FsmcGains, e_scale: f64, ed_scale: f64) -> Fsmc {
        Fsmc::new(gains, Some((e_scale, ed_scale)))
    }

    fn new(gains: FsmcGains, adaptive: Option<(f64, f64)>) -> Fsmc {
        Fsmc {
            gains,
            adaptive,
            fsmc: FuzzySystem::table_001(Inference::Product),
            gain: FuzzySystem::table_001(Inference::Minimum),
            s: Vec::new(),
            s_last: Vec::new(),
            sd: Vec::new(),
            k_now: Vec::new(),
            qd_r: Vec::new(),
            qdd_r: Vec::new(),
            started: false,
            dt: 0.0,
        }
    }
}

impl Controller for Fsmc {
    fn name(&self) -> &str {
        if self.adaptive.is_some() {
            AFSMC.name
        } else {
            FSMC.name
        }
    }

    fn configure(&mut self, ctx: &ControlContext<'_>) -> Result<()> {
        let n = ctx.model.dof();
        check_gains("lambda", &self.gains.lambda, n)?;
        check_gains("kr", &self.gains.kr, n)?;
        let mut scales = vec![("s_scale", self.gains.s_scale), ("sd_scale", self.gains.sd_scale)];
        if let Some((e, ed)) = self.adaptive {
            scales.push(("e_scale", e));
            scales.push(("ed_scale", ed));
        }
        for (name, v) in scales {
            if v.is_nan() || v <= 0.0 || v.is_infinite() {
                return Err(Error::argument(name, format!("normalising scale {v} must be finite and > 0")));
            }
        }
        self.s = vec![0.0; n];
        self.s_last = vec![0.0; n];
        self.dt = ctx.dt;
        self.sd = (0..n).map(|_| FirstOrder::new(10.0, ctx.dt)).collect();
        self.k_now = self.gains.kr.clone();
        self.qd_r = vec![0.0; n];
        self.qdd_r = vec![0.0; n];
        Ok(())
    }

    fn reset(&mut self) {
        self.s.fill(0.0);
        self.s_last.fill(0.0);
        for f in &mut self.sd {
            *f = FirstOrder::new(10.0, self.dt);
        }
        self.k_now.copy_from_slice(&self.gains.kr);
        self.qd_r.fill(0.0);
        self.qdd_r.fill(0.0);
        self.started = false;
    }

    fn step(&mut self, x: &ControlInput<'_>, model: &Model, data: &mut Data, out: &mut [f64]) -> Result<()> {
        let n = model.dof();
        for i in 0..n {
            let (e, ed) = (x.q[i] - x.q_des[i], x.qd[i] - x.qd_des[i]);
            self.qd_r[i] = x.qd_des[i] - self.gains.lambda[i] * e;
            self.qdd_r[i] = x.qdd_des[i] - self.gains.lambda[i] * ed;
            let s = x.qd[i] - self.qd_r[i];
            let sd = if self.started { self.sd[i].step((s - self.s_last[i]) / x.dt) } else { 0.0 };
            self.s_last[i] = s;
            self.s[i] = s;
            if let Some((es, eds)) = self.adaptive {
                self.k_now[i] = self.gains.kr[i] * self.gain.eval(e / es, ed / eds).abs();
            }
            out[i] = self.k_now[i] * self.fsmc.eval(s / self.gains.s_scale, sd / self.gains.sd_scale);
        }
        self.started = true;
        // Equivalent control M θ̈_r + H θ̇_r + G.
        let m = crba(model, data, x.q)?;
        for i in 0..n {
            out[i] += (0..n).map(|k| m[(i, k)] * self.qdd_r[k]).sum::<f64>();
        }
        let c = coriolis_matrix(model, data, x.q, x.qd)?;
        for i in 0..n {
            out[i] += (0..n).map(|k| c[(i, k)] * self.qd_r[k]).sum::<f64>();
        }
        let g = gravity(model, data, x.q)?;
        for i in 0..n {
            out[i] += g[i];
        }
        Ok(())
    }

    fn log_names(&self) -> Vec<String> {
        let n = self.s.len();
        (0..n).map(|i| format!("s_{i}")).chain((0..n).map(|i| format!("kr_{i}"))).collect()
    }

    fn log(&self, out: &mut [f64]) {
        let n = self.s.len();
        out[..n].copy_from_slice(&self.s);
        out[n..2 * n].copy_from_slice(&self.k_now);
    }
}
