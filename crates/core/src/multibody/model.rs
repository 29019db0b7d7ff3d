//! The immutable robot model: a kinematic tree of revolute joints. Fixed joints
//! are merged into the moving body they hang from (their links stay available
//! as frames), exactly as Pinocchio does, so that both give the same numbers.
//!
//! Joints are stored in depth-first order from the root, children in file
//! order, so a joint's parent always has a smaller index.

use nalgebra::{Matrix3, Vector3};

use crate::error::{Error, Result};
use crate::multibody::spatial::{Inertia, SE3};

/// Position, velocity and effort limits of a joint, in joint (output) units.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct JointLimits {
    /// Lower position limit, rad; `-inf` for a continuous joint.
    pub lower: f64,
    /// Upper position limit, rad; `+inf` for a continuous joint.
    pub upper: f64,
    /// Speed limit, rad/s; `+inf` when not given.
    pub velocity: f64,
    /// Torque limit, N·m at the joint (after the gear); `+inf` when not given.
    pub effort: f64,
}

impl Default for JointLimits {
    fn default() -> Self {
        JointLimits { lower: f64::NEG_INFINITY, upper: f64::INFINITY, velocity: f64::INFINITY, effort: f64::INFINITY }
    }
}

/// Joint friction: Coulomb + viscous with an optional Stribeck peak,
/// `τ_f(q̇) = (F_c + (F_s − F_c)·exp(−(q̇/v_s)²))·sign(q̇) + F_v·q̇`.
/// With `stribeck_torque == coulomb` (the default) the Stribeck term vanishes.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Friction {
    /// F_c, N·m (URDF `<dynamics friction>`).
    pub coulomb: f64,
    /// F_v, N·m·s/rad (URDF `<dynamics damping>`).
    pub viscous: f64,
    /// F_s, static (breakaway) torque, N·m.
    pub stribeck_torque: f64,
    /// v_s, Stribeck velocity, rad/s (> 0).
    pub stribeck_velocity: f64,
}

impl Default for Friction {
    fn default() -> Self {
        Friction { coulomb: 0.0, viscous: 0.0, stribeck_torque: 0.0, stribeck_velocity: 0.01 }
    }
}

impl Friction {
    /// Friction torque opposing the motion at joint velocity `qd` (sign: it is
    /// the torque the friction exerts, so it has the sign of `qd`; subtract it).
    pub fn torque(&self, qd: f64) -> f64 {
        let stribeck = (self.stribeck_torque - self.coulomb) * (-(qd / self.stribeck_velocity).powi(2)).exp();
        let sign = if qd > 0.0 {
            1.0
        } else if qd < 0.0 {
            -1.0
        } else {
            0.0
        };
        (self.coulomb + stribeck) * sign + self.viscous * qd
    }
}

/// Transmission and friction of one joint.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Drive {
    /// Motor turns per joint turn (1 for a direct drive).
    pub gear_ratio: f64,
    /// Reflected rotor inertia added to M's diagonal (Pinocchio's `armature`), kg·m².
    pub armature: f64,
    /// Joint friction, at the joint (output) side.
    pub friction: Friction,
}

impl Default for Drive {
    fn default() -> Self {
        Drive { gear_ratio: 1.0, armature: 0.0, friction: Friction::default() }
    }
}

/// A revolute joint and the rigid body it moves.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Joint {
    /// Joint name (URDF joint name or DH row `joint`).
    pub name: String,
    /// Index of the parent joint; `None` when the joint hangs from the fixed base.
    pub parent: Option<usize>,
    /// Placement of the joint frame in the parent joint frame (or base) at q = 0.
    pub placement: SE3,
    /// Unit rotation axis in the joint frame.
    pub axis: Vector3<f64>,
    /// Position, velocity and effort limits.
    pub limits: JointLimits,
    /// Transmission (gear ratio, armature) and friction.
    pub drive: Drive,
    /// Inertia of everything the joint moves rigidly (its link and the links
    /// attached to it by fixed joints), in the joint frame.
    pub body: Inertia,
    /// Joint indices from the root to this joint (inclusive), root first.
    pub support: Vec<usize>,
}

/// A named frame rigidly attached to a joint (or to the base).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Frame {
    /// Frame name: the link name (or a DH table's world or tool frame name).
    pub name: String,
    /// Joint the frame moves with; `None` for frames on the fixed base.
    pub joint: Option<usize>,
    /// Placement of the frame in that joint frame (or in the base frame).
    pub placement: SE3,
}

/// Index of a frame in [`Model::frames`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct FrameId(pub usize);

/// Most moving joints in a model. The workspace holds n×n matrices and each
/// joint its support chain (O(n²) for a serial chain); exoskeletons have 4–10
/// joints, humanoids 30–70, so 512 leaves a wide margin while keeping a
/// hostile file's memory bounded (a 10,000-row DH table took 9.6 GB).
pub const MAX_DOF: usize = 512;

/// Largest link mass (kg): a hundred tonnes is beyond any robot arm.
pub const MAX_MASS_KG: f64 = 1e5;

/// Largest offset (m) of a joint origin or centre of mass: a robot larger
/// than a kilometre is a typo (or a 1e308 meant to break the dynamics).
pub const MAX_LENGTH_M: f64 = 1e3;

/// Per-link inertial data as written in a model description.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LinkInertial {
    /// Link mass, kg.
    pub mass: f64,
    /// Centre of mass in the link frame, m.
    pub com: Vector3<f64>,
    /// Inertia about the centre of mass, in link-frame axes, kg·m².
    pub inertia: Matrix3<f64>,
}

impl LinkInertial {
    /// Check that the inertial is physically possible. A mass of exactly 0 with
    /// a zero tensor marks a massless frame link, and a positive mass with a
    /// zero tensor a point mass (both common in published URDFs, e.g. UR5's
    /// `ee_link`, TALOS's F/T links); any other non-positive mass is rejected,
    /// and so is a tensor that is not symmetric positive definite or whose
    /// principal moments violate the triangle inequality.
    pub fn validate(&self, source: &str, link: &str) -> Result<()> {
        let ctx = |m: String| Error::model(source, format!("link '{link}': {m}"));
        if !self.mass.is_finite() || self.mass < 0.0 || self.mass > MAX_MASS_KG {
            return Err(ctx(format!(
                "mass {:?} must be finite, ≥ 0 (0 only for a massless link) and ≤ {MAX_MASS_KG} kg",
                self.mass
            )));
        }
        if self.com.iter().any(|v| !v.is_finite() || v.abs() > MAX_LENGTH_M) {
            return Err(ctx(format!(
                "inertial origin {:?} must be finite and within ±{MAX_LENGTH_M} m",
                self.com.as_slice()
            )));
        }
        let max_inertia = MAX_MASS_KG * MAX_LENGTH_M * MAX_LENGTH_M;
        if self.inertia.iter().any(|v| !v.is_finite() || v.abs() > max_inertia) {
            return Err(ctx(format!("inertia must be finite and within ±{max_inertia:e} kg·m²")));
        }
        let scale = self.inertia.abs().max();
        if self.mass == 0.0 {
            if scale == 0.0 {
                return Ok(());
            }
            return Err(ctx(format!("mass 0 with a non-zero inertia tensor (max |I| = {scale}); mass must be > 0")));
        }
        if scale == 0.0 {
            return Ok(()); // point mass
        }
        let asym = (self.inertia - self.inertia.transpose()).abs().max();
        if asym > 1e-12 * scale.max(1e-300) {
            return Err(ctx("inertia tensor is not symmetric".into()));
        }
        let eig = self.inertia.symmetric_eigen().eigenvalues;
        let (i1, i2, i3) = (eig[0], eig[1], eig[2]);
        if eig.iter().any(|&e| e <= 0.0) {
            return Err(ctx(format!(
                "inertia tensor is not positive definite (principal moments {i1:.6e}, {i2:.6e}, {i3:.6e})"
            )));
        }
        let tol = 1e-9 * (i1 + i2 + i3);
        if i1 + i2 < i3 - tol || i1 + i3 < i2 - tol || i2 + i3 < i1 - tol {
            return Err(ctx(format!("principal moments {i1:.6e}, {i2:.6e}, {i3:.6e} violate the triangle inequality")));
        }
        Ok(())
    }

    /// The spatial inertia about the link-frame origin.
    pub fn spatial(&self) -> Inertia {
        Inertia::from_com(self.mass, self.com, self.inertia)
    }
}

/// An immutable robot model. Create a [`crate::Data`] workspace for it to run
/// algorithms.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Model {
    /// Robot name (URDF `<robot name>` or DH table name).
    pub name: String,
    /// Revolute joints in depth-first order; index = position in q.
    pub joints: Vec<Joint>,
    /// Every link frame (plus any extra world or tool frame), indexed by [`FrameId`].
    pub frames: Vec<Frame>,
    /// Default frame of `fk`/`jacobian` when none is named.
    pub end_effector: FrameId,
    /// Gravity acceleration in the base frame, m/s².
    pub gravity: Vector3<f64>,
}

/// First bytes of [`Model::to_bytes`]: the format and its version.
const MODEL_BYTES_TAG: &[u8] = b"exorehab-model/1\n";

/// Standard gravity along −z of the base frame.
pub const STANDARD_GRAVITY: [f64; 3] = [0.0, 0.0, -9.81];

impl Model {
    /// Number of degrees of freedom.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Joint names in joint (q) order.
    pub fn joint_names(&self) -> Vec<&str> {
        self.joints.iter().map(|j| j.name.as_str()).collect()
    }

    /// The model as bytes (every f64 bit for bit), for pickling and for
    /// sending to another process; [`Model::from_bytes`] reads it back and
    /// checks it as a loaded model is checked.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = MODEL_BYTES_TAG.to_vec();
        out.extend(postcard::to_stdvec(self).expect("a model always serializes"));
        out
    }

    /// A model from [`Model::to_bytes`]; `source` names it in errors.
    pub fn from_bytes(bytes: &[u8], source: &str) -> Result<Model> {
        let body = bytes.strip_prefix(MODEL_BYTES_TAG).ok_or_else(|| {
            Error::model(source, "not a serialized exorehab model (or one from another format version)")
        })?;
        let m: Model =
            postcard::from_bytes(body).map_err(|e| Error::model(source, format!("corrupt serialized model: {e}")))?;
        let frames = m.frames.clone();
        let mut joints = m.joints.clone();
        for j in &mut joints {
            j.support.clear();
        }
        if frames.iter().any(|f| f.joint.is_some_and(|j| j >= joints.len())) {
            return Err(Error::model(source, "corrupt serialized model: a frame names a missing joint"));
        }
        let again = Model::assemble(source, m.name.clone(), joints, frames, m.end_effector, m.gravity)?;
        if again != m {
            return Err(Error::model(source, "corrupt serialized model: support chains disagree with the parents"));
        }
        Ok(m)
    }

    /// Look a frame up by name (link names; a joint name gives its child link).
    pub fn frame_id(&self, name: &str) -> Result<FrameId> {
        if let Some(i) = self.frames.iter().position(|f| f.name == name) {
            return Ok(FrameId(i));
        }
        if let Some(j) = self.joints.iter().position(|j| j.name == name) {
            if let Some(i) = self.frames.iter().position(|f| f.joint == Some(j) && f.placement == SE3::identity()) {
                return Ok(FrameId(i));
            }
        }
        Err(Error::UnknownFrame {
            name: name.to_string(),
            available: self.frames.iter().map(|f| f.name.as_str()).collect::<Vec<_>>().join(", "),
        })
    }

    /// The inertial parameters π of every moving body, 10 per joint, in
    /// Pinocchio's order (see [`Inertia::to_parameters`]); `Y(q,q̇,q̈)·π = τ`.
    pub fn inertial_parameters(&self) -> Vec<f64> {
        self.joints.iter().flat_map(|j| j.body.to_parameters()).collect()
    }

    /// Assemble and check a model. `joints` must be in an order where parents
    /// precede children; `support` lists are filled in here.
    pub(crate) fn assemble(
        source: &str,
        name: String,
        mut joints: Vec<Joint>,
        frames: Vec<Frame>,
        end_effector: FrameId,
        gravity: Vector3<f64>,
    ) -> Result<Model> {
        if joints.is_empty() {
            return Err(Error::model(source, "the model has no revolute joint"));
        }
        if joints.len() > MAX_DOF {
            return Err(Error::model(source, format!("{} joints; at most {MAX_DOF} are supported", joints.len())));
        }
        for i in 0..joints.len() {
            let mut support = match joints[i].parent {
                Some(p) if p >= i => {
                    return Err(Error::model(source, format!("joint '{}' precedes its parent", joints[i].name)))
                }
                Some(p) => joints[p].support.clone(),
                None => Vec::new(),
            };
            support.push(i);
            joints[i].support = support;
            check_joint(source, &joints[i])?;
        }
        let mut seen = std::collections::HashSet::new();
        for a in &joints {
            if !seen.insert(a.name.as_str()) {
                return Err(Error::model(source, format!("duplicate joint name '{}'", a.name)));
            }
        }
        seen.clear();
        for a in &frames {
            if a.name.trim().is_empty() {
                return Err(Error::model(source, format!("a frame has an empty name ({:?})", a.name)));
            }
            if !seen.insert(a.name.as_str()) {
                return Err(Error::model(source, format!("duplicate link name '{}'", a.name)));
            }
        }
        if end_effector.0 >= frames.len() {
            return Err(Error::model(source, "end-effector frame index out of range"));
        }
        Ok(Model { name, joints, frames, end_effector, gravity })
    }
}

fn check_joint(source: &str, j: &Joint) -> Result<()> {
    let err = |m: String| Err(Error::model(source, format!("joint '{}': {m}", j.name)));
    if j.name.trim().is_empty() {
        return Err(Error::model(source, format!("a joint has an empty name ({:?})", j.name)));
    }
    if j.placement.trans.iter().any(|v| !v.is_finite() || v.abs() > MAX_LENGTH_M) {
        return err(format!("origin {:?} must be finite and within ±{MAX_LENGTH_M} m", j.placement.trans.as_slice()));
    }
    let l = &j.limits;
    if l.lower.is_nan() || l.upper.is_nan() || l.lower > l.upper {
        return err(format!("limit lower {} must not exceed upper {}", l.lower, l.upper));
    }
    if l.velocity.is_nan() || l.velocity <= 0.0 {
        return err(format!("velocity limit {} must be > 0", l.velocity));
    }
    if l.effort.is_nan() || l.effort <= 0.0 {
        // 0 would make the joint silently passive: every command clamped to 0.
        return err(format!(
            "effort limit {} must be > 0 (N·m); a joint that is not driven is a fixed joint or has no <limit effort>",
            l.effort
        ));
    }
    let d = &j.drive;
    if !d.gear_ratio.is_finite() || d.gear_ratio <= 0.0 {
        return err(format!("gear_ratio {} must be a finite value > 0", d.gear_ratio));
    }
    if !d.armature.is_finite() || d.armature < 0.0 {
        return err(format!("armature {} must be a finite value ≥ 0", d.armature));
    }
    let f = &d.friction;
    for (field, v) in [("coulomb", f.coulomb), ("viscous", f.viscous), ("stribeck_torque", f.stribeck_torque)] {
        if !v.is_finite() || v < 0.0 {
            return err(format!("friction {field} {v} must be a finite value ≥ 0"));
        }
    }
    if !f.stribeck_velocity.is_finite() || f.stribeck_velocity <= 0.0 {
        return err(format!("stribeck_velocity {} must be > 0", f.stribeck_velocity));
    }
    if (j.axis.norm() - 1.0).abs() > 1e-9 {
        return err("axis must be a unit vector".into());
    }
    Ok(())
}
