//! Inverse kinematics: the human-like analytic IK of document 002 ch. 2
//! (HIK) for ETS-MARSE, the pseudo-inverse point-to-point IK it is compared
//! with (B-PIK), and damped least squares — the last two sharing one
//! Jacobian and one singular-value treatment (`damped_pseudo_inverse`).
//!
//! HIK, derived for the modified-DH table of ETS-MARSE (errata 002 lists the
//! thesis's typos; every solution is checked by forward kinematics). Work in
//! the frame of joint 1 at θ1 = 0 (DH frame 0 moved up by d_s), so the
//! shoulder S is the origin and ẑ points down the hanging arm:
//!
//! - wrist centre W = p_h − R_h·t_7h (the handle is t_7h from the wrist in
//!   frame 7);
//! - elbow: |W|² = d_e² + d_w² + 2d_e d_w cos θ4, so θ4 = acos(·) ∈ [0, π]
//!   (θ4 = 0 is the straight arm; eq. 2.2 up to its convention);
//! - the elbow on the swivel circle (eqs. 2.3–2.10): n̂ = W/|W|,
//!   û = ẑ projected on the circle's plane (φ = 0: the elbow at its lowest,
//!   the arm's resting posture — the thesis's reference axis, our default),
//!   v̂ = n̂ × û, cos α = (d_e² + |W|² − d_w²)/(2d_e|W|),
//!   E = d_e(cos α n̂ + sin α (cos φ û + sin φ v̂));
//! - shoulder: E/d_e = (c1 s2, s1 s2, c2) (eq. 2.16), so θ2 = atan2(±√(x² + y²), z),
//!   θ1 = atan2(±y, ±x) (eqs. 2.18–2.21; both signs are branches);
//! - θ3: with A = Rz(θ1)Rx(−π/2)Rz(θ2)Rx(π/2), Aᵀ(W − E)/d_w = (c3 s4, s3 s4, c4)
//!   (eq. 2.24 in our frame);
//! - wrist: R_47 = R_04ᵀR_07 = Rx(π/2)Rz(θ5)Rx(−π/2)Rz(θ6 − π/2)Rx(−π/2)Rz(θ7),
//!   hence Rx(π/2)ᵀR_47Rx(π) = Rz(θ5)Ry(θ6 − π/2)Rz(−θ7), a ZYZ Euler
//!   decomposition with two branches (eq. 2.29's second branch is spurious).
//!
//! Singular configurations (θ2 = 0: θ1 and θ3 share an axis; θ4 = 0; the
//! wrist's sin(θ6 − π/2) = 0) keep the reference posture's value of the
//! free angle. Every branch inside the joint limits is returned; the
//! human-like one is the closest to the reference posture. A pose that no
//! branch reaches is refused with the reason.

use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Vector3};

use crate::error::{Error, Result};
use crate::multibody::data::Data;
use crate::multibody::kinematics::{fk, forward_kinematics, frame_jacobian};
use crate::multibody::model::{FrameId, Model};
use crate::multibody::spatial::SE3;

/// Onset of B-PIK's singular-value damping (mixed m / rad units of the pose Jacobian).
const PIK_SIGMA_DAMP: f64 = 0.01;

/// Below this |sin| an angle's partner is free (singular configuration).
const SINGULAR: f64 = 1e-9;

/// The geometry HIK needs, read from an ETS-MARSE-like model.
#[derive(Clone, Debug)]
pub struct ArmGeometry {
    /// World placement of joint 1's frame at θ1 = 0 (the shoulder frame).
    pub shoulder: SE3,
    /// Upper-arm length d_e, shoulder to elbow, m.
    pub upper_arm: f64,
    /// Forearm length d_w, elbow to wrist centre, m.
    pub forearm: f64,
    /// Handle offset in frame 7 and its rotation.
    pub handle: SE3,
    /// The end-effector (handle) frame the poses refer to.
    pub frame: FrameId,
}

impl ArmGeometry {
    /// Check that `model` has ETS-MARSE's structure (7 revolute joints in a
    /// chain, shoulder axes 1–3 meeting at a point, wrist axes 5–7 meeting at
    /// a point d_w from the elbow) and read its lengths.
    pub fn of(model: &Model) -> Result<ArmGeometry> {
        let bad = |why: &str| Error::argument("robot", format!("human-like IK needs ETS-MARSE's structure: {why}"));
        if model.dof() != 7 {
            return Err(bad(&format!("7 joints, this model has {}", model.dof())));
        }
        for (i, j) in model.joints.iter().enumerate() {
            if j.parent != if i == 0 { None } else { Some(i - 1) } || (j.axis - Vector3::z()).norm() > 1e-12 {
                return Err(bad("a chain of joints about their z axes"));
            }
        }
        let frame = model.end_effector;
        let f = &model.frames[frame.0];
        if f.joint != Some(6) {
            return Err(bad("an end effector on the last joint"));
        }
        let mut data = Data::new(model);
        let q = [0.3, 0.7, -0.4, 1.1, 0.2, -0.1, 0.3];
        forward_kinematics(model, &mut data, &q)?;
        let p = |i: usize| data.o_m_i[i].trans;
        let (s, e, w) = (p(0), p(2), p(4));
        let close = |a: Vector3<f64>, b: Vector3<f64>| (a - b).norm() < 1e-12;
        if !(close(p(1), s) && close(p(3), e) && close(p(5), w) && close(p(6), w)) {
            return Err(bad("shoulder axes 1–3 and wrist axes 5–7 intersecting"));
        }
        Ok(ArmGeometry {
            shoulder: model.joints[0].placement,
            upper_arm: (e - s).norm(),
            forearm: (w - e).norm(),
            handle: f.placement,
            frame,
        })
    }

    /// World → shoulder frame.
    fn to_shoulder(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.shoulder.rot.transpose() * (p - self.shoulder.trans)
    }
}

fn rx(a: f64) -> Matrix3<f64> {
    *Rotation3::from_axis_angle(&Vector3::x_axis(), a).matrix()
}

fn rz(a: f64) -> Matrix3<f64> {
    *Rotation3::from_axis_angle(&Vector3::z_axis(), a).matrix()
}

/// Swivel circle of a wrist position `w` (shoulder frame): centre, û, v̂, radius.
fn swivel_circle(g: &ArmGeometry, w: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>, f64) {
    let (de, dw) = (g.upper_arm, g.forearm);
    let r = w.norm();
    let n = w / r;
    let z = Vector3::z();
    let mut u = z - n * z.dot(&n);
    if u.norm() < 1e-12 {
        // Wrist straight below/above the shoulder: any reference will do; take x.
        u = Vector3::x() - n * n.x;
    }
    let u = u.normalize();
    let v = n.cross(&u);
    let cos_a = ((de * de + r * r - dw * dw) / (2.0 * de * r)).clamp(-1.0, 1.0);
    (n * (de * cos_a), u, v, de * (1.0 - cos_a * cos_a).sqrt())
}

/// Swivel angle φ of configuration q: the elbow's angle on its circle about
/// the shoulder–wrist axis, from the lowest point (φ = 0) towards v̂ = n̂ × û.
pub fn swivel_angle(model: &Model, data: &mut Data, q: &[f64]) -> Result<f64> {
    swivel_angle_of(&ArmGeometry::of(model)?, model, data, q)
}

/// [`swivel_angle`] with the geometry already read (allocation-free).
pub fn swivel_angle_of(g: &ArmGeometry, model: &Model, data: &mut Data, q: &[f64]) -> Result<f64> {
    forward_kinematics(model, data, q)?;
    let e = g.to_shoulder(&data.o_m_i[2].trans);
    let w = g.to_shoulder(&data.o_m_i[4].trans);
    let (c, u, v, _) = swivel_circle(g, &w);
    let d = e - c;
    Ok(d.dot(&v).atan2(d.dot(&u)))
}

/// Why a pose has no human-like solution.
#[derive(Clone, Debug, PartialEq)]
pub enum Unreachable {
    /// The wrist is farther from the shoulder than the arm reaches, or closer than it folds.
    Distance {
        /// Distance from the shoulder to the wrist centre, m.
        wrist: f64,
        /// Shortest reachable distance |d_e − d_w|, m.
        min: f64,
        /// Longest reachable distance d_e + d_w, m.
        max: f64,
    },
    /// Every branch leaves the joint range; the closest branch's violation.
    JointLimit {
        /// Name of the violated joint.
        joint: String,
        /// The angle that branch needs, rad.
        value: f64,
        /// Lower limit of the joint, rad.
        lower: f64,
        /// Upper limit of the joint, rad.
        upper: f64,
    },
}

impl std::fmt::Display for Unreachable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Unreachable::Distance { wrist, min, max } => {
                write!(f, "the wrist centre is {wrist:.4} m from the shoulder; the arm reaches {min:.4}–{max:.4} m")
            }
            Unreachable::JointLimit { joint, value, lower, upper } => write!(
                f,
                "every branch leaves the joint range; the closest needs {joint} = {:.2}° outside [{:.2}°, {:.2}°]",
                value.to_degrees(),
                lower.to_degrees(),
                upper.to_degrees()
            ),
        }
    }
}

/// Up to four analytic branches, without heap allocation.
#[derive(Clone, Copy, Debug, Default)]
pub struct Branches {
    /// Joint angles of each branch, rad; only the first `len` are valid.
    pub q: [[f64; 7]; 4],
    /// Number of valid branches.
    pub len: usize,
}

impl Branches {
    /// The valid branches.
    pub fn as_slice(&self) -> &[[f64; 7]] {
        &self.q[..self.len]
    }
}

/// A reusable human-like IK solver: the model's geometry read once and a
/// workspace for the FK checks, so a solve allocates nothing (a trial's
/// compliance mode calls it at every sample).
pub struct HikSolver {
    /// Arm geometry read from the model.
    pub geometry: ArmGeometry,
    data: Data,
}

impl HikSolver {
    /// A solver for `model`; fails unless it has ETS-MARSE's structure (see [`ArmGeometry::of`]).
    pub fn new(model: &Model) -> Result<HikSolver> {
        Ok(HikSolver { geometry: ArmGeometry::of(model)?, data: Data::new(model) })
    }

    /// Every branch for the world `pose` of the end effector at swivel φ
    /// (limits not applied); `q_ref` fills the free angle at singular configurations.
    pub fn branches(&mut self, model: &Model, pose: &SE3, swivel: f64, q_ref: &[f64]) -> Result<Branches> {
        match self.branches_or_why(model, pose, swivel, q_ref)? {
            Ok(b) => Ok(b),
            Err(why) => Err(Error::Unreachable(why.to_string())),
        }
    }

    /// `branches`, with an out-of-reach wrist as a value (no allocation).
    fn branches_or_why(
        &mut self,
        model: &Model,
        pose: &SE3,
        swivel: f64,
        q_ref: &[f64],
    ) -> Result<std::result::Result<Branches, Unreachable>> {
        let g = &self.geometry;
        crate::error::check_vector("q_ref", q_ref, 7)?;
        if !(swivel.is_finite() && pose.trans.iter().all(|x| x.is_finite()) && pose.rot.iter().all(|x| x.is_finite())) {
            return Err(Error::argument("pose", "pose and swivel angle must be finite"));
        }
        let (de, dw) = (g.upper_arm, g.forearm);
        let rot = g.shoulder.rot.transpose() * pose.rot; // R_07 R_7h in the shoulder frame
        let r07 = rot * g.handle.rot.transpose();
        let w = g.to_shoulder(&pose.trans) - r07 * g.handle.trans;
        let r = w.norm();
        let (rmin, rmax) = ((de - dw).abs(), de + dw);
        if r > rmax + 1e-12 || r < rmin - 1e-12 || r < 1e-12 {
            return Ok(Err(Unreachable::Distance { wrist: r, min: rmin, max: rmax }));
        }
        let c4 = ((r * r - de * de - dw * dw) / (2.0 * de * dw)).clamp(-1.0, 1.0);
        let t4 = c4.acos();
        let s4 = t4.sin();
        let (c, u, v, radius) = swivel_circle(g, &w);
        let e = c + (u * swivel.cos() + v * swivel.sin()) * radius;
        let ue = e / de;
        let rho = (ue.x * ue.x + ue.y * ue.y).sqrt();
        let mut out = Branches::default();
        for sign2 in [1.0, -1.0] {
            let t2 = (sign2 * rho).atan2(ue.z);
            let t1 = if rho < SINGULAR { q_ref[0] } else { (sign2 * ue.y).atan2(sign2 * ue.x) };
            let a = rz(t1) * rx(-std::f64::consts::FRAC_PI_2) * rz(t2) * rx(std::f64::consts::FRAC_PI_2);
            let f = a.transpose() * (w - e) / dw;
            let t3 = if s4 < SINGULAR { q_ref[2] } else { f.y.atan2(f.x) };
            let r04 = a * rz(t3) * rx(-std::f64::consts::FRAC_PI_2) * rz(t4);
            let n = rx(std::f64::consts::FRAC_PI_2).transpose() * r04.transpose() * r07 * rx(std::f64::consts::PI);
            let sb = (n[(0, 2)].powi(2) + n[(1, 2)].powi(2)).sqrt();
            for sign6 in [1.0, -1.0] {
                let b = (sign6 * sb).atan2(n[(2, 2)]);
                let (t5, t7) = if sb < SINGULAR {
                    // θ5 and θ7 share an axis: keep θ5, put the rest in θ7.
                    let t5 = q_ref[4];
                    let total = n[(1, 0)].atan2(n[(0, 0)]);
                    (t5, -(total - t5) * n[(2, 2)].signum())
                } else {
                    ((sign6 * n[(1, 2)]).atan2(sign6 * n[(0, 2)]), -(sign6 * n[(2, 1)]).atan2(-sign6 * n[(2, 0)]))
                };
                out.q[out.len] = [t1, t2, t3, t4, t5, b + std::f64::consts::FRAC_PI_2, t7];
                out.len += 1;
                if sb < SINGULAR {
                    break;
                }
            }
            if rho < SINGULAR {
                break;
            }
        }
        // Wrap into (−π, π] and check every branch by forward kinematics.
        for q in out.q[..out.len].iter_mut() {
            for x in q.iter_mut() {
                *x = (*x + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI;
            }
            let got = fk(model, &mut self.data, q, g.frame)?;
            let dp = (got.trans - pose.trans).norm();
            let dr = (got.rot.transpose() * pose.rot - Matrix3::identity()).norm();
            if !(dp < 1e-9 && dr < 1e-9) {
                return Err(Error::Numerical(format!(
                    "human-like IK: a branch misses the pose by {dp:.2e} m / {dr:.2e} (model is not ETS-MARSE-like?)"
                )));
            }
        }
        Ok(Ok(out))
    }

    /// `solve` without the reason: None if the pose is unreachable (no
    /// allocation either way; for loops that hold the last target).
    pub fn try_solve(&mut self, model: &Model, pose: &SE3, swivel: f64, q_ref: &[f64]) -> Result<Option<[f64; 7]>> {
        let Ok(branches) = self.branches_or_why(model, pose, swivel, q_ref)? else {
            return Ok(None);
        };
        let dist = |q: &[f64; 7]| q.iter().zip(q_ref).map(|(a, b)| (a - b).powi(2)).sum::<f64>();
        let inside =
            |q: &[f64; 7]| model.joints.iter().zip(q).all(|(j, x)| *x >= j.limits.lower && *x <= j.limits.upper);
        Ok(branches.as_slice().iter().filter(|q| inside(q)).min_by(|a, b| dist(a).total_cmp(&dist(b))).copied())
    }

    /// The human-like solution: the branch inside the joint limits closest to `q_ref`.
    pub fn solve(&mut self, model: &Model, pose: &SE3, swivel: f64, q_ref: &[f64]) -> Result<[f64; 7]> {
        if let Some(q) = self.try_solve(model, pose, swivel, q_ref)? {
            return Ok(q);
        }
        let branches = self.branches(model, pose, swivel, q_ref)?;
        let branches = branches.as_slice();
        // Explain with the branch that is least outside its range.
        let excess = |q: &[f64; 7]| -> (f64, usize) {
            let mut worst = (0.0, 0);
            for (i, (j, x)) in model.joints.iter().zip(q).enumerate() {
                let over = (j.limits.lower - x).max(x - j.limits.upper).max(0.0);
                if over > worst.0 {
                    worst = (over, i);
                }
            }
            worst
        };
        let closest = branches.iter().min_by(|a, b| excess(a).0.total_cmp(&excess(b).0)).copied().unwrap_or([0.0; 7]);
        let i = excess(&closest).1;
        let j = &model.joints[i];
        Err(Error::Unreachable(
            Unreachable::JointLimit {
                joint: j.name.clone(),
                value: closest[i],
                lower: j.limits.lower,
                upper: j.limits.upper,
            }
            .to_string(),
        ))
    }
}

/// Every HIK branch (see [`HikSolver::branches`]).
pub fn hik_branches(model: &Model, pose: &SE3, swivel: f64, q_ref: &[f64]) -> Result<Vec<[f64; 7]>> {
    Ok(HikSolver::new(model)?.branches(model, pose, swivel, q_ref)?.as_slice().to_vec())
}

/// The human-like solution (see [`HikSolver::solve`]); builds a solver per
/// call — keep a [`HikSolver`] to solve many poses.
pub fn hik(model: &Model, pose: &SE3, swivel: f64, q_ref: &[f64]) -> Result<[f64; 7]> {
    HikSolver::new(model)?.solve(model, pose, swivel, q_ref)
}

/// J⁺ with the shared singular-value treatment: Jᵀ(JJᵀ + λ²I)⁻¹, with λ² =
/// `damping`² (DLS), raised to σ_d² − σ_min² when the smallest singular
/// value falls below `sigma_damp` (so a pseudo-inverse stays bounded at a
/// singularity; Nakamura & Hanafusa 1986).
pub fn damped_pseudo_inverse(j: &DMatrix<f64>, damping: f64, sigma_damp: f64) -> Result<DMatrix<f64>> {
    let m = j.nrows();
    let jjt = j * j.transpose();
    let sigma = smallest_singular_value(j);
    let mut l2 = damping * damping;
    if sigma < sigma_damp {
        l2 = l2.max(sigma_damp * sigma_damp - sigma * sigma);
    }
    let inv = (jjt + DMatrix::identity(m, m) * l2)
        .try_inverse()
        .ok_or_else(|| Error::Numerical("singular Jacobian (give a damping > 0)".into()))?;
    Ok(j.transpose() * inv)
}

/// The smallest singular value of a wide matrix (√ of JJᵀ's smallest eigenvalue).
pub fn smallest_singular_value(j: &DMatrix<f64>) -> f64 {
    nalgebra::SymmetricEigen::new(j * j.transpose()).eigenvalues.min().max(0.0).sqrt()
}

/// Damped least squares Δ = Jᵀ(JJᵀ + λ²I)⁻¹·x (document 002 eq. 5.10).
pub fn dls(j: &DMatrix<f64>, x: &DVector<f64>, damping: f64) -> Result<DVector<f64>> {
    if x.len() != j.nrows() {
        return Err(Error::argument(
            "x",
            format!("expected {} values (J has {} rows), got {}", j.nrows(), j.nrows(), x.len()),
        ));
    }
    if !(damping.is_finite() && damping >= 0.0) {
        return Err(Error::argument("damping", format!("{damping} must be finite and ≥ 0")));
    }
    Ok(damped_pseudo_inverse(j, damping, 0.0)? * x)
}

/// Pose error [Δp; Δθ] (world axes) from `from` to `to`, Δθ the rotation vector.
fn pose_error(from: &SE3, to: &SE3) -> DVector<f64> {
    let dp = to.trans - from.trans;
    // Through a quaternion: a rotation matrix's trace can round above 3, and
    // the axis-angle of the matrix itself is then NaN.
    let q = nalgebra::UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
        to.rot * from.rot.transpose(),
    ));
    let dr = q.scaled_axis();
    DVector::from_column_slice(&[dp.x, dp.y, dp.z, dr.x, dr.y, dr.z])
}

/// Pseudo-inverse IK with point-to-point stepping (the thesis's B-PIK,
/// Spong et al.): from `q0`, move the pose towards `pose` in steps of at
/// most 2 cm / 0.1 rad, each solved by Newton with the pseudo-inverse
/// (damped below σ = 0.01, joint steps ≤ 0.2 rad), until the error is below 1e-10 or 500 steps
/// have passed; a pose still more than 1e-6 away then is refused. Near a
/// singularity (ETS-MARSE's start posture has θ2 = 0) the damped steps
/// converge slowly, which is the accuracy B-PIK gives up (Table 2.3).
pub fn pik(model: &Model, data: &mut Data, pose: &SE3, q0: &[f64], frame: FrameId) -> Result<Vec<f64>> {
    let n = model.dof();
    crate::error::check_vector("q0", q0, n)?;
    let mut q = DVector::from_column_slice(q0);
    for _ in 0..500 {
        let now = fk(model, data, q.as_slice(), frame)?;
        let e = pose_error(&now, pose);
        if e.norm() < 1e-10 {
            return Ok(q.iter().copied().collect());
        }
        // Point to point: an intermediate target no farther than one step.
        let (lin, ang) = (e.rows(0, 3).norm(), e.rows(3, 3).norm());
        let scale = (0.02 / lin.max(1e-300)).min(0.1 / ang.max(1e-300)).min(1.0);
        let j6 = frame_jacobian(model, data, q.as_slice(), frame)?;
        let j = DMatrix::from_fn(6, n, |r, c| j6[(r, c)]);
        let mut dq = damped_pseudo_inverse(&j, 0.0, PIK_SIGMA_DAMP)? * (e * scale);
        // A joint step of at most 0.2 rad: the pseudo-inverse's large
        // near-singular steps are what point-to-point stepping is for.
        let big = dq.amax();
        if big > 0.2 {
            dq *= 0.2 / big;
        }
        q += dq;
        if q.iter().any(|x| !x.is_finite()) {
            return Err(Error::Numerical("pseudo-inverse IK diverged".into()));
        }
    }
    let now = fk(model, data, q.as_slice(), frame)?;
    let left = pose_error(&now, pose).norm();
    if left < 1e-6 {
        return Ok(q.iter().copied().collect());
    }
    Err(Error::Unreachable(format!("pseudo-inverse IK did not converge in 500 steps (pose error {left:.2e})")))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::multibody::robots;
    use rand::{Rng, SeedableRng};

    fn random_q(model: &Model, rng: &mut rand_chacha::ChaCha8Rng) -> [f64; 7] {
        let mut q = [0.0; 7];
        for (x, j) in q.iter_mut().zip(&model.joints) {
            // Inside the range, away from its ends and from θ2 = 0, θ4 = 0.
            let (lo, hi) = (j.limits.lower + 0.05, j.limits.upper - 0.05);
            *x = rng.gen_range(lo..hi);
        }
        q
    }

    #[test]
    fn fk_of_hik_is_the_pose_and_the_swivel_is_kept() {
        let m = robots::ets_marse();
        let mut d = Data::new(&m);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for _ in 0..3000 {
            let q = random_q(&m, &mut rng);
            let pose = fk(&m, &mut d, &q, m.end_effector).unwrap();
            let phi = swivel_angle(&m, &mut d, &q).unwrap();
            let sol = hik(&m, &pose, phi, &q).unwrap();
            let got = fk(&m, &mut d, &sol, m.end_effector).unwrap();
            assert!((got.trans - pose.trans).norm() < 1e-10);
            assert!((got.rot.transpose() * pose.rot - Matrix3::identity()).norm() < 1e-10);
            assert!((swivel_angle(&m, &mut d, &sol).unwrap() - phi).abs() < 1e-9);
            for (x, j) in sol.iter().zip(&m.joints) {
                assert!(*x >= j.limits.lower && *x <= j.limits.upper);
            }
            // Same pose, same swivel, inside the limits: the posture it came from.
            let dq: f64 = sol.iter().zip(&q).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            assert!(dq < 1e-8, "{q:?} → {sol:?}");
        }
    }

    #[test]
    fn unreachable_poses_say_why() {
        let m = robots::ets_marse();
        let mut d = Data::new(&m);
        let q = [0.3, 0.5, 0.0, 1.0, 0.0, 0.0, 0.0];
        let mut pose = fk(&m, &mut d, &q, m.end_effector).unwrap();
        pose.trans += Vector3::new(1.0, 0.0, 0.0);
        let e = hik(&m, &pose, 0.0, &q).unwrap_err().to_string();
        assert!(e.contains("from the shoulder") && e.contains("reaches"), "{e}");
        // Reachable position, but the elbow would have to bend backwards (θ2 < 0).
        let behind = fk(&m, &mut d, &[0.3, 0.5, 0.0, 1.0, 0.0, 0.0, 0.0], m.end_effector).unwrap();
        let e = hik(&m, &behind, std::f64::consts::PI, &q).unwrap_err().to_string();
        assert!(e.contains("joint range"), "{e}");
    }

    #[test]
    fn pik_and_dls_reach_the_pose() {
        let m = robots::ets_marse();
        let mut d = Data::new(&m);
        let q0 = [0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0];
        let target_q = [0.4, 0.6, 0.2, 1.2, 0.3, -0.1, 0.2];
        let pose = fk(&m, &mut d, &target_q, m.end_effector).unwrap();
        let q = pik(&m, &mut d, &pose, &q0, m.end_effector).unwrap();
        let got = fk(&m, &mut d, &q, m.end_effector).unwrap();
        assert!((got.trans - pose.trans).norm() < 1e-10);
        // DLS with λ = 0 on a full-rank square system is the exact solve.
        let j = DMatrix::from_row_slice(2, 2, &[2.0, 0.0, 0.0, 4.0]);
        let x = dls(&j, &DVector::from_column_slice(&[2.0, 4.0]), 0.0).unwrap();
        assert!((x - DVector::from_column_slice(&[1.0, 1.0])).norm() < 1e-12);
        let xd = dls(&j, &DVector::from_column_slice(&[2.0, 4.0]), 0.6).unwrap();
        assert!(xd[0] < 1.0 && xd[1] < 1.0, "damping shrinks the step");
        assert!(dls(&j, &DVector::from_column_slice(&[1.0]), 0.1).is_err());
    }
}
