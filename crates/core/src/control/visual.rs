//! Uncertain kinematics seen through a camera, shared by document 002's
//! AVSMC (ch. 6) and the adaptive-Jacobian baseline (Cheah et al. 2006):
//!
//! - the kinematic regressor of eq. (6.5), ẋ = J(q, γ)q̇ = Q(q, q̇)γ;
//! - the filtered regressor of eqs. (6.6)–(6.8), (d/dt + Λ)z = Λẋ,
//!   z = φ(t)γ, φ = Λ/(s + Λ)·Q;
//! - the estimated Jacobian Ĵ(q, γ̂) and its damped pseudo-inverse (6.15),
//!   Ĵ⁺ = Ĵᵀ(ĴĴᵀ)⁻¹ (errata 002), with its time derivative by difference.
//!
//! Parameterisation. The hand position is the base point plus a sum of
//! link-fixed segments: x = x0 + Σ_k γ_k v_k(q), v_k the unit direction of
//! segment k (joint origin to the next joint origin along the end
//! effector's chain, or to the end-effector frame) rotated by the joints
//! that carry it, γ_k its length. A camera with unknown calibration
//! x_cam = C x + t (C = s·R, scale and rotation) sees ẋ_cam = Σ_k C γ_k v̇_k,
//! with v̇_k = ω_k × v_k. That is linear in the 9 products θ_kab = C_ab γ_k
//! of every segment: Q[a, 9k + 3a + b] = (v̇_k)_b. θ̂(0) is the nominal
//! model with a perfect camera (C = I). The thesis's γ_k ∈ R⁶ (link lengths
//! and the image Jacobian, eq. 6.4) is this, for the position part: the
//! Kinect measures a position, so x ∈ R³ here (the orientation is not seen).
//! Segments fixed to the base carry no velocity and are left out.

use nalgebra::{Matrix3, Vector3};

use crate::error::{Error, Result};
use crate::multibody::data::Data;
use crate::multibody::kinematics::forward_kinematics;
use crate::multibody::model::{FrameId, Model};

/// Damping onset of Ĵ⁺: below this smallest singular value (m) Ĵ⁺ is damped
/// with λ² = σ_d² − σ² (as `trajectory::CartesianIk::PseudoInverse`).
const SIGMA_DAMP: f64 = 0.03;

/// The kinematic regressor of the end effector's chain (module docs): the
/// estimate θ̂, the regressor Q and its filtered form φ, and the estimated
/// Jacobian Ĵ with its pseudo-inverse.
#[derive(Clone, Debug, Default)]
pub struct KinematicRegressor {
    /// (joint carrying the segment, segment vector in that joint's frame).
    segments: Vec<(usize, Vector3<f64>)>,
    /// Estimate θ̂, 9 products θ_kab = C_ab γ_k per segment k (m).
    pub theta: Vec<f64>,
    /// θ̂(0): the nominal segment lengths with a perfect camera (C = I) (m).
    pub theta0: Vec<f64>,
    /// Regressor Q(q, q̇), 3 × 9K row-major, K segments (1/s).
    pub q_reg: Vec<f64>,
    /// Filtered regressor φ = Λ/(s + Λ)·Q, laid out as `q_reg` (1/s).
    pub phi: Vec<f64>,
    /// Filtered velocity z, (d/dt + Λ)z = Λẋ, from the difference of the measured position (m/s).
    pub z: [f64; 3],
    /// Estimated hand velocity ẋ̂ = Qθ̂ (m/s).
    pub xhat_dot: Vector3<f64>,
    /// Estimated Jacobian Ĵ, 3 × n row-major (m/rad).
    pub jac: Vec<f64>,
    /// Damped pseudo-inverse Ĵ⁺, n × 3 row-major (rad/m).
    pub pinv: Vec<f64>,
    /// Ĵ⁺ of the previous sample, laid out as `pinv` (rad/m).
    pub pinv_prev: Vec<f64>,
    /// d/dt Ĵ⁺ by backward difference, laid out as `pinv` (rad/(m·s)); 0 at the first sample.
    pub pinv_dot: Vec<f64>,
    x_prev: Vector3<f64>,
    samples: usize,
}

impl KinematicRegressor {
    /// Segments of `frame`'s chain in `model` (the nominal lengths).
    pub fn new(model: &Model, frame: FrameId) -> Result<KinematicRegressor> {
        let f = model
            .frames
            .get(frame.0)
            .ok_or_else(|| Error::argument("frame", format!("frame {} does not exist", frame.0)))?;
        let last = f.joint.ok_or_else(|| Error::argument("frame", "the end effector is fixed to the base"))?;
        let chain = &model.joints[last].support;
        let mut segments = Vec::new();
        for w in chain.windows(2) {
            let r = model.joints[w[1]].placement.trans;
            if r.norm() > 1e-9 {
                segments.push((w[0], r));
            }
        }
        if f.placement.trans.norm() > 1e-9 {
            segments.push((last, f.placement.trans));
        }
        if segments.is_empty() {
            return Err(Error::argument("frame", "the end effector does not move with any joint"));
        }
        let theta0: Vec<f64> = segments
            .iter()
            .flat_map(|(_, r)| {
                let g = r.norm();
                [g, 0.0, 0.0, 0.0, g, 0.0, 0.0, 0.0, g]
            })
            .collect();
        let p = theta0.len();
        let n = model.dof();
        Ok(KinematicRegressor {
            segments,
            theta: theta0.clone(),
            theta0,
            q_reg: vec![0.0; 3 * p],
            phi: vec![0.0; 3 * p],
            z: [0.0; 3],
            xhat_dot: Vector3::zeros(),
            jac: vec![0.0; 3 * n],
            pinv: vec![0.0; 3 * n],
            pinv_prev: vec![0.0; 3 * n],
            pinv_dot: vec![0.0; 3 * n],
            x_prev: Vector3::zeros(),
            samples: 0,
        })
    }

    /// Number of kinematic parameters (9 per segment).
    pub fn parameters(&self) -> usize {
        self.theta.len()
    }

    /// Back to θ̂(0) with the filters cleared, for a new trial (allocation-free).
    pub fn reset(&mut self) {
        self.theta.copy_from_slice(&self.theta0);
        self.phi.fill(0.0);
        self.z = [0.0; 3];
        self.samples = 0;
    }

    /// Θ_k (3 × 3) of segment k from θ̂.
    fn theta_k(&self, k: usize) -> Matrix3<f64> {
        Matrix3::from_row_slice(&self.theta[9 * k..9 * k + 9])
    }

    /// Q, Ĵ, Ĵ⁺ and its derivative at (q, q̇); the filters z, φ with the
    /// measured position x (camera) at rate `lambda` (rad/s), period dt.
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        model: &Model,
        data: &mut Data,
        q: &[f64],
        qd: &[f64],
        x: &Vector3<f64>,
        lambda: f64,
        dt: f64,
    ) -> Result<()> {
        let n = model.dof();
        forward_kinematics(model, data, q)?;
        let p = self.theta.len();
        self.q_reg.fill(0.0);
        self.jac.fill(0.0);
        for (k, (j, r)) in self.segments.iter().enumerate() {
            let rot = data.o_m_i[*j].rot;
            let v = rot * (r / r.norm());
            // ω of the link carrying the segment, and Ĵ's columns from it.
            let mut omega = Vector3::zeros();
            let th = self.theta_k(k);
            for &s in &model.joints[*j].support {
                let axis = data.o_m_i[s].rot * model.joints[s].axis;
                omega += axis * qd[s];
                let col = th * axis.cross(&v);
                for a in 0..3 {
                    self.jac[a * n + s] += col[a];
                }
            }
            let vd = omega.cross(&v);
            for a in 0..3 {
                for b in 0..3 {
                    self.q_reg[a * p + 9 * k + 3 * a + b] = vd[b];
                }
            }
        }
        let mut xd = Vector3::zeros();
        for a in 0..3 {
            xd[a] = (0..p).map(|c| self.q_reg[a * p + c] * self.theta[c]).sum();
        }
        self.xhat_dot = xd;
        // (6.6)–(6.8): first-order filters of ẋ (from x) and of Q, exact for a held input.
        let alpha = 1.0 - (-lambda * dt).exp();
        if self.samples == 0 {
            self.x_prev = *x;
            self.phi.copy_from_slice(&self.q_reg);
            self.z = [xd.x, xd.y, xd.z];
        } else {
            let v = (x - self.x_prev) / dt;
            for a in 0..3 {
                self.z[a] += alpha * (v[a] - self.z[a]);
            }
            for (f, qv) in self.phi.iter_mut().zip(&self.q_reg) {
                *f += alpha * (qv - *f);
            }
            self.x_prev = *x;
        }
        // Ĵ⁺ = Ĵᵀ(ĴĴᵀ + λ²I)⁻¹, damped near singular configurations.
        let mut jjt: Matrix3<f64> = Matrix3::zeros();
        for r in 0..3 {
            for c in 0..3 {
                jjt[(r, c)] = (0..n).map(|i| self.jac[r * n + i] * self.jac[c * n + i]).sum();
            }
        }
        let sigma = jjt.symmetric_eigenvalues().min().max(0.0).sqrt();
        if sigma < SIGMA_DAMP {
            jjt += Matrix3::identity() * (SIGMA_DAMP * SIGMA_DAMP - sigma * sigma);
        }
        let inv = jjt.try_inverse().ok_or_else(|| Error::Numerical("estimated Jacobian is singular".into()))?;
        self.pinv_prev.copy_from_slice(&self.pinv);
        for i in 0..n {
            for c in 0..3 {
                self.pinv[i * 3 + c] = (0..3).map(|r| self.jac[r * n + i] * inv[(r, c)]).sum();
            }
        }
        if self.samples > 0 {
            for ((d, a), b) in self.pinv_dot.iter_mut().zip(&self.pinv).zip(&self.pinv_prev) {
                *d = (a - b) / dt;
            }
        } else {
            self.pinv_dot.fill(0.0);
        }
        self.samples += 1;
        Ok(())
    }

    /// Kinematic adaptation of eq. (6.22), explicit Euler:
    /// θ̂̇ = −k_f⁻¹φᵀk2(φθ̂ − z) + k_f⁻¹Qᵀ(k1 + βk2)e_x. The first term's sign
    /// is the one the Lyapunov derivative (6.33) needs (−Δγᵀφᵀk2φΔγ with
    /// Δγ = γ − γ̂, eq. 6.35); the print has +, which would climb the
    /// filtered prediction error instead of descending it.
    pub fn adapt(&mut self, kf: f64, k_pred: f64, k_track: f64, e_x: &Vector3<f64>, dt: f64) {
        let p = self.theta.len();
        let mut pred = [0.0; 3];
        for (a, pr) in pred.iter_mut().enumerate() {
            *pr = (0..p).map(|c| self.phi[a * p + c] * self.theta[c]).sum::<f64>() - self.z[a];
        }
        for c in 0..p {
            let mut g = 0.0;
            for a in 0..3 {
                g += -k_pred * self.phi[a * p + c] * pred[a] + k_track * self.q_reg[a * p + c] * e_x[a];
            }
            self.theta[c] += dt * g / kf;
        }
    }

    /// ‖φ(θ̂ − θ_ref)‖ style check: the filtered prediction error φθ̂ − z.
    pub fn prediction_error(&self) -> f64 {
        let p = self.theta.len();
        (0..3)
            .map(|a| ((0..p).map(|c| self.phi[a * p + c] * self.theta[c]).sum::<f64>() - self.z[a]).powi(2))
            .sum::<f64>()
            .sqrt()
    }

    /// Row a of Ĵᵀv for a Cartesian vector v, joint i.
    #[inline]
    pub fn jt(&self, n: usize, i: usize, v: &Vector3<f64>) -> f64 {
        (0..3).map(|a| self.jac[a * n + i] * v[a]).sum()
    }

    /// (Ĵ⁺ v)_i.
    #[inline]
    pub fn pinv_mul(&self, i: usize, v: &Vector3<f64>) -> f64 {
        (0..3).map(|c| self.pinv[i * 3 + c] * v[c]).sum()
    }

    /// (d/dt Ĵ⁺ · v)_i.
    #[inline]
    pub fn pinv_dot_mul(&self, i: usize, v: &Vector3<f64>) -> f64 {
        (0..3).map(|c| self.pinv_dot[i * 3 + c] * v[c]).sum()
    }

    /// ((I − Ĵ⁺Ĵ) v)_i for a joint vector v.
    pub fn null_mul(&self, n: usize, i: usize, v: &[f64]) -> f64 {
        let mut jv = [0.0; 3];
        for (a, x) in jv.iter_mut().enumerate() {
            *x = (0..n).map(|k| self.jac[a * n + k] * v[k]).sum();
        }
        v[i] - (0..3).map(|c| self.pinv[i * 3 + c] * jv[c]).sum::<f64>()
    }
}

/// The Cartesian errors both visual laws start from: the hand position seen
/// by the camera (the nominal FK without one), the reference, and the path
/// followed relative to where the camera saw the hand at the start
/// (targets are placed relative to the wearer's start posture, so the
/// calibration offset is not a step at t = 0).
pub struct CartesianErrors {
    /// Position error e_x = x − x_d less its value at the start (m).
    pub e_x: Vector3<f64>,
    /// Reference velocity ẋ_d (m/s).
    pub v_d: Vector3<f64>,
    /// Reference acceleration ẍ_d (m/s²).
    pub a_d: Vector3<f64>,
}

/// The measured position for `x` and, after `kin.update`, the errors (see [`CartesianErrors`]).
pub fn measured_position(
    model: &Model,
    data: &mut Data,
    x: &super::ControlInput<'_>,
    law: &str,
) -> Result<(Vector3<f64>, [f64; 9])> {
    let xd = *x.x_des.ok_or_else(|| {
        Error::argument("task", format!("{law} tracks a Cartesian reference: give it a Cartesian task"))
    })?;
    let pos = match x.camera {
        Some(c) => Vector3::new(c[0], c[1], c[2]),
        None => crate::multibody::kinematics::fk(model, data, x.q, model.end_effector)?.trans,
    };
    Ok((pos, xd))
}

/// e_x = x − x_d − (x(0) − x_d(0)) with the start offset kept in `start`.
pub fn cartesian_errors(pos: Vector3<f64>, xd: &[f64; 9], start: &mut Option<Vector3<f64>>) -> CartesianErrors {
    let (p_d, v_d, a_d) =
        (Vector3::new(xd[0], xd[1], xd[2]), Vector3::new(xd[3], xd[4], xd[5]), Vector3::new(xd[6], xd[7], xd[8]));
    let offset = *start.get_or_insert(pos - p_d);
    CartesianErrors { e_x: pos - p_d - offset, v_d, a_d }
}
