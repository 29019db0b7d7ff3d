//! Backstepping with a force observer (BFO), document 002 ch. 2, eqs.
//! (2.36)–(2.48), on the nominal model with the Christoffel Coriolis matrix:
//!
//! - (2.36)–(2.41): e1 = θ − θ_d, γ = θ̇_d − k1e1, e2 = θ̇ − γ,
//!   γ̇ = θ̈_d − k1(θ̇ − θ̇_d);
//! - (2.47): τ = −k2e2 − e1 − Jᵀf̂_e + C(θ, θ̇)γ + G(θ) + F(θ̇) + M(θ)γ̇;
//! - (2.48): f̂̇_e = k3⁻¹ J e2 (explicit Euler), f̂_e(0) = 0.
//!
//! Sign of (2.48): the thesis prints −k3⁻ᵀJe2, but its own proof (2.53)–(2.54)
//! cancels (ḟ̃ᵀk3 + e2ᵀJᵀ)f̃ with f̃ = F_ex − f̂ (2.49), which needs
//! ḟ̂ = +k3⁻¹Je2; the printed sign is the law for f̃. J is the 6×n Jacobian
//! of the handle (where the F/T sensor sits) in base-aligned axes, f̂ the
//! wrench [f; m] the wearer and the environment apply there.
//! F(θ̇) = cf·sign(θ̇) (2.34) is the nominal drive friction (smoothed sign,
//! plus its viscous part) when `friction` is set.
//!
//! The F/T reading is not used by the law (the observer replaces it, which
//! is the chapter's point); it is rotated to base axes and logged beside
//! f̂ (`ft_*`, `f_hat_*`) so the estimate can be checked against the sensor.

use super::params::{Bounds, BuildContext, ParamDefault, ParamSpec, Params, Shape};
use super::registry::ControllerSpec;
use super::{
    add_friction_compensation, check_gains, wrench_in_base, ControlContext, ControlInput, Controller, Interfaces, Needs,
};
use crate::error::Result;
use crate::multibody::coriolis::coriolis_matrix;
use crate::multibody::data::Data;
use crate::multibody::dynamics::{crba, gravity};
use crate::multibody::kinematics::frame_jacobian;
use crate::multibody::model::Model;

/// The thesis's gains (§ 2.4) for its 7 joints.
const THESIS_K1: [f64; 7] = [18.0, 16.0, 18.0, 18.0, 18.0, 18.0, 18.0];
const THESIS_K2: [f64; 7] = [80.0, 80.0, 64.0, 62.0, 80.0, 80.0, 80.0];

/// Logs the F/T reading beside its estimate when the sensor is fitted.
const NEEDS: Needs = Needs {
    required: Interfaces::JOINTS,
    optional: Interfaces { wrench: true, cuff: false, camera: false, cartesian_reference: false },
};

/// Registry entry.
pub const SPEC: ControllerSpec = ControllerSpec {
    name: "BFO",
    file: file!(),
    source: "document 002 ch. 2, eqs. (2.36)–(2.48)",
    summary: "backstepping with a force observer f̂ of the wrench at the handle",
    params: &[
        ParamSpec {
            default: ParamDefault::Rule {
                rule: "α × the thesis's [18, 16, 18, 18, 18, 18, 18] on ETS-MARSE, else 18α",
                of: k1_default,
            },
            search: Some((2.0, 40.0)),
            meaning: "position error gain k1",
            equation: "(2.37), § 2.4",
            ..ParamSpec::new("k1", "1/s", Shape::PerJoint, 0.0, Bounds::at_least(0.0))
        },
        ParamSpec {
            default: ParamDefault::Rule {
                rule: "α × the thesis's [80, 80, 64, 62, 80, 80, 80] on ETS-MARSE, else 2·M0_ii(q0)·ω_n",
                of: k2_default,
            },
            search: Some((10.0, 300.0)),
            meaning: "velocity error gain k2",
            equation: "(2.47), § 2.4",
            ..ParamSpec::new("k2", "N·m·s/rad", Shape::PerJoint, 0.0, Bounds::at_least(0.0))
        },
        ParamSpec {
            meaning: "observer gain k3 (diagonal: force then moment axes; k3⁻¹ is used)",
            equation: "(2.48), § 2.4",
            ..ParamSpec::new("k3", "", Shape::Fixed(6), 0.5, Bounds::above(0.0))
        },
        ParamSpec {
            default: ParamDefault::Rule { rule: super::FRICTION_RULE, of: super::friction_default },
            meaning: "add the nominal drive friction F(θ̇)",
            equation: "(2.34)",
            ..ParamSpec::new("friction", "", Shape::Flag, 1.0, Bounds::within(0.0, 1.0))
        },
    ],
    needs: NEEDS,
    build,
};

fn k1_default(c: &BuildContext<'_>) -> Result<Vec<f64>> {
    let n = c.model.dof();
    let a = c.time_scale(); // 1/s: the thesis's gains slowed to this robot's loop
    Ok(if thesis_robot(c) { THESIS_K1.iter().map(|k| k * a).collect() } else { vec![18.0 * a; n] })
}

/// k2 is a torque per speed: the thesis's values fit ETS-MARSE's inertia
/// only (on NUAA-7's 7 joints they made the light wrist's damping unstable
/// at 100 Hz, k2·T/M_ii ≫ 2); elsewhere the damping of a critically damped
/// joint at the default bandwidth.
fn k2_default(c: &BuildContext<'_>) -> Result<Vec<f64>> {
    if thesis_robot(c) {
        let a = c.time_scale(); // N·m·s/rad: one power of the time scale
        return Ok(THESIS_K2.iter().map(|k| k * a).collect());
    }
    let w = c.bandwidth();
    Ok(c.inertia_diagonal()?.iter().map(|m| 2.0 * m * w).collect())
}

/// Whether the thesis's per-joint gains apply: its robot, ETS-MARSE.
fn thesis_robot(c: &BuildContext<'_>) -> bool {
    c.model.name == "ets_marse" && c.model.dof() == THESIS_K1.len()
}

fn build(p: &Params, _: &BuildContext<'_>) -> Result<Box<dyn Controller>> {
    let mut c = Bfo::new(BfoGains { k1: p.vector("k1")?, k2: p.vector("k2")?, k3: p.vector("k3")? });
    c.friction = p.flag("friction")?;
    Ok(Box::new(c))
}

/// BFO gains (see [`SPEC`]).
#[derive(Clone, Debug, PartialEq)]
pub struct BfoGains {
    /// k1 per joint.
    pub k1: Vec<f64>,
    /// k2 per joint.
    pub k2: Vec<f64>,
    /// Diagonal of k3 (6 values: force then moment axes).
    pub k3: Vec<f64>,
}

/// Backstepping with a force observer (module docs).
pub struct Bfo {
    /// Its gains.
    pub gains: BfoGains,
    /// Whether the nominal drive friction F(θ̇) of (2.34) is added to the command.
    pub friction: bool,
    f_hat: [f64; 6],
    ft: [f64; 6],
    gamma: Vec<f64>,
    dgamma: Vec<f64>,
    e2: Vec<f64>,
}

impl Bfo {
    /// BFO with these gains (friction compensation on).
    pub fn new(gains: BfoGains) -> Bfo {
        Bfo {
            gains,
            friction: true,
            f_hat: [0.0; 6],
            ft: [0.0; 6],
            gamma: Vec::new(),
            dgamma: Vec::new(),
            e2: Vec::new(),
        }
    }

    /// The thesis's gains (§ 2.4): k1 = [18, 16, 18, 18, 18, 18, 18],
    /// k2 = [80, 80, 64, 62, 80, 80, 80], k3 = 0.5·I6.
    pub fn thesis() -> Bfo {
        Bfo::new(BfoGains { k1: THESIS_K1.to_vec(), k2: THESIS_K2.to_vec(), k3: vec![0.5; 6] })
    }
}

impl Controller for Bfo {
    fn name(&self) -> &str {
        SPEC.name
    }

    fn needs(&self) -> Needs {
        NEEDS
    }

    fn configure(&mut self, ctx: &ControlContext<'_>) -> Result<()> {
        let n = ctx.model.dof();
        check_gains("k1", &self.gains.k1, n)?;
        check_gains("k2", &self.gains.k2, n)?;
        check_gains("k3", &self.gains.k3, 6)?;
        if let Some(i) = self.gains.k3.iter().position(|k| *k <= 0.0) {
            return Err(crate::error::Error::argument("k3", format!("observer gain {i} must be > 0 (k3⁻¹ is used)")));
        }
        self.f_hat = [0.0; 6];
        self.ft = [0.0; 6];
        self.gamma = vec![0.0; n];
        self.dgamma = vec![0.0; n];
        self.e2 = vec![0.0; n];
        Ok(())
    }

    fn reset(&mut self) {
        self.f_hat = [0.0; 6];
        self.ft = [0.0; 6];
        self.gamma.fill(0.0);
        self.dgamma.fill(0.0);
        self.e2.fill(0.0);
    }

    fn step(&mut self, x: &ControlInput<'_>, model: &Model, data: &mut Data, out: &mut [f64]) -> Result<()> {
        let n = model.dof();
        for i in 0..n {
            let e1 = x.q[i] - x.q_des[i];
            self.gamma[i] = x.qd_des[i] - self.gains.k1[i] * e1;
            self.dgamma[i] = x.qdd_des[i] - self.gains.k1[i] * (x.qd[i] - x.qd_des[i]);
            self.e2[i] = x.qd[i] - self.gamma[i];
            out[i] = -self.gains.k2[i] * self.e2[i] - e1;
        }
        {
            let m = crba(model, data, x.q)?;
            for i in 0..n {
                out[i] += (0..n).map(|j| m[(i, j)] * self.dgamma[j]).sum::<f64>();
            }
        }
        {
            let c = coriolis_matrix(model, data, x.q, x.qd)?;
            for i in 0..n {
                out[i] += (0..n).map(|j| c[(i, j)] * self.gamma[j]).sum::<f64>();
            }
        }
        let g = gravity(model, data, x.q)?;
        for i in 0..n {
            out[i] += g[i];
        }
        if self.friction {
            add_friction_compensation(model, x.qd, out);
        }
        if let Some(w) = x.wrench {
            self.ft = wrench_in_base(model, data, x.q, model.end_effector, w)?;
        }
        let j = frame_jacobian(model, data, x.q, model.end_effector)?;
        for i in 0..n {
            out[i] -= (0..6).map(|r| j[(r, i)] * self.f_hat[r]).sum::<f64>();
        }
        // (2.48) with the sign of its proof, after the command.
        for r in 0..6 {
            let je2: f64 = (0..n).map(|i| j[(r, i)] * self.e2[i]).sum();
            self.f_hat[r] += x.dt * je2 / self.gains.k3[r];
        }
        Ok(())
    }

    fn log_names(&self) -> Vec<String> {
        let axes = ["fx", "fy", "fz", "mx", "my", "mz"];
        let mut v: Vec<String> = axes.iter().map(|a| format!("f_hat_{a}")).collect();
        v.extend(axes.iter().map(|a| format!("ft_{a}")));
        v
    }

    fn log(&self, out: &mut [f64]) {
        out[..6].copy_from_slice(&self.f_hat);
        out[6..12].copy_from_slice(&self.ft);
    }
}
