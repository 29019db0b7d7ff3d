//! Active rehabilitation modes: the joint reference follows the wearer's
//! force at the handle instead of a predefined task (document 002):
//!
//! - **compliance** (ch. 3, eqs. 3.5–3.6): x_d = x_a + k_f·F, the measured
//!   F/T wrench turned to base axes, x_a the measured handle pose (the
//!   moment part rotates the orientation by k_f·M); x_d → q_d by the
//!   human-like IK at the measured swivel angle;
//! - **intention** (ch. 5, eqs. 5.6–5.10): η_d = η1 + Δη_d with
//!   Δη_d = g·Jᵀ(JJᵀ + λ²I)⁻¹F (DLS; eq. 5.7 read per errata, a gain g
//!   turning newtons into metres, the thesis's λ = 0.6 or 0.45).
//!
//! Both give a raw target q_raw at each control sample; a critically damped
//! second-order filter (`bandwidth_hz`, ASSUMED 3 Hz: voluntary arm motion is
//! below it) turns it into one consistent reference q_d, q̇_d, q̈_d — a raw
//! target jumps when the force does. When the wearer stops pushing, F → 0,
//! q_raw → the measured posture, and the robot comes to rest where it is.

use nalgebra::{Matrix6, Rotation3, Vector3, Vector6};

use crate::error::{Error, Result};
use crate::multibody::data::Data;
use crate::multibody::kinematics::{fk, frame_jacobian};
use crate::multibody::model::Model;
use crate::multibody::spatial::SE3;

/// Force (N) and moment (N·m) magnitudes the modes ignore.
pub const DEAD_BAND: [f64; 2] = [0.2, 0.01];

/// v shrunk by `band` towards 0 (zero inside it): continuous, no creep.
fn dead_band(v: Vector3<f64>, band: f64) -> Vector3<f64> {
    let n = v.norm();
    if n <= band {
        Vector3::zeros()
    } else {
        v * (1.0 - band / n)
    }
}

/// Which active mode turns the handle wrench into the raw joint target.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Mode {
    /// Compliance (eqs. 3.5–3.6): handle pose target x_a + k_f·F, solved by the human-like IK.
    Compliance {
        /// k_f for forces, m/N.
        kf_force: f64,
        /// k_f for moments, rad/(N·m).
        kf_moment: f64,
    },
    /// Intention (eqs. 5.6–5.10): joint step `g·Jᵀ(JJᵀ + λ²I)⁻¹F` from the measured posture.
    Intention {
        /// Gain g, m/N.
        gain: f64,
        /// DLS damping λ (the thesis uses 0.6 or 0.45).
        damping: f64,
    },
}

/// Joint reference of an active mode: raw target from the handle wrench,
/// smoothed by a critically damped second-order filter.
pub struct ActiveReference {
    /// The active mode and its gains.
    pub mode: Mode,
    /// Bandwidth of the reference filter, Hz (> 0).
    pub bandwidth_hz: f64,
    solver: Option<crate::reference::ik::HikSolver>,
    q_raw: Vec<f64>,
    q: Vec<f64>,
    qd: Vec<f64>,
    qdd: Vec<f64>,
    /// Samples whose target the IK could not reach (the last target is held).
    pub unreachable: usize,
}

impl ActiveReference {
    /// A reference for `mode` with filter bandwidth `bandwidth_hz` (Hz); call `reset` before use.
    pub fn new(mode: Mode, bandwidth_hz: f64) -> ActiveReference {
        ActiveReference {
            mode,
            bandwidth_hz,
            solver: None,
            q_raw: Vec::new(),
            q: Vec::new(),
            qd: Vec::new(),
            qdd: Vec::new(),
            unreachable: 0,
        }
    }

    /// Check the gains and start at rest at posture `q0` (rad).
    pub fn reset(&mut self, model: &Model, q0: &[f64]) -> Result<()> {
        crate::error::check_vector("q0", q0, model.dof())?;
        if !(self.bandwidth_hz > 0.0 && self.bandwidth_hz.is_finite()) {
            return Err(Error::argument("bandwidth_hz", format!("{} must be finite and > 0", self.bandwidth_hz)));
        }
        let check = |name: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(Error::argument(name, format!("{v} must be finite and ≥ 0")))
            }
        };
        match self.mode {
            Mode::Compliance { kf_force, kf_moment } => {
                check("kf_force", kf_force)?;
                check("kf_moment", kf_moment)?;
                self.solver = Some(crate::reference::ik::HikSolver::new(model)?);
            }
            Mode::Intention { gain, damping } => {
                check("gain", gain)?;
                check("damping", damping)?;
            }
        }
        self.q_raw = q0.to_vec();
        self.q = q0.to_vec();
        self.qd = vec![0.0; q0.len()];
        self.qdd = vec![0.0; q0.len()];
        self.unreachable = 0;
        Ok(())
    }

    /// Update with the measured posture and the wrench at the handle (base
    /// axes), advance the filter by `dt`; read the reference with `get`.
    pub fn update(&mut self, model: &Model, data: &mut Data, q: &[f64], wrench: &[f64; 6], dt: f64) -> Result<()> {
        let n = model.dof();
        let force = dead_band(Vector3::new(wrench[0], wrench[1], wrench[2]), DEAD_BAND[0]);
        let moment = dead_band(Vector3::new(wrench[3], wrench[4], wrench[5]), DEAD_BAND[1]);
        let wrench = &[force.x, force.y, force.z, moment.x, moment.y, moment.z];
        match self.mode {
            Mode::Compliance { kf_force, kf_moment } => {
                let now = fk(model, data, q, model.end_effector)?;
                let dx = Vector3::new(wrench[0], wrench[1], wrench[2]) * kf_force;
                let dr = Vector3::new(wrench[3], wrench[4], wrench[5]) * kf_moment;
                let rot = Rotation3::from_scaled_axis(dr).matrix() * now.rot;
                let target = SE3::new(rot, now.trans + dx);
                let solver = self.solver.as_mut().ok_or_else(|| Error::argument("mode", "used before reset"))?;
                let swivel = crate::reference::ik::swivel_angle_of(&solver.geometry, model, data, q)?;
                match solver.try_solve(model, &target, swivel, q)? {
                    Some(sol) => self.q_raw.copy_from_slice(&sol),
                    None => self.unreachable += 1,
                }
            }
            Mode::Intention { gain, damping } => {
                // Δη = Jᵀ(JJᵀ + λ²I)⁻¹·gF with fixed-size 6×6 algebra (no allocation).
                let j = frame_jacobian(model, data, q, model.end_effector)?;
                let jjt = Matrix6::from_fn(|r, c| {
                    (0..n).map(|k| j[(r, k)] * j[(c, k)]).sum::<f64>() + if r == c { damping * damping } else { 0.0 }
                });
                let f = Vector6::from_column_slice(wrench) * gain;
                let y = jjt
                    .cholesky()
                    .ok_or_else(|| Error::Numerical("intention: JJᵀ + λ²I is singular".into()))?
                    .solve(&f);
                for (i, jt) in model.joints.iter().enumerate() {
                    let dq: f64 = (0..6).map(|r| j[(r, i)] * y[r]).sum();
                    self.q_raw[i] = (q[i] + dq).clamp(jt.limits.lower, jt.limits.upper);
                }
            }
        }
        // q̈ = ω²(q_raw − q) − 2ω q̇, semi-implicit Euler: q_d, q̇_d, q̈_d agree.
        let w = 2.0 * std::f64::consts::PI * self.bandwidth_hz;
        for i in 0..n {
            self.qdd[i] = w * w * (self.q_raw[i] - self.q[i]) - 2.0 * w * self.qd[i];
            self.qd[i] += dt * self.qdd[i];
            self.q[i] += dt * self.qd[i];
        }
        Ok(())
    }

    /// The filtered reference (q_d in rad, q̇_d in rad/s, q̈_d in rad/s²).
    pub fn get(&self) -> (&[f64], &[f64], &[f64]) {
        (&self.q, &self.qd, &self.qdd)
    }
}
