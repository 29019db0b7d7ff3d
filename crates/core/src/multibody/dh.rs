//! Modified Denavit–Hartenberg (Craig) table → [`Model`].
//!
//! Row i gives α(i−1), a(i−1), d(i) and the joint offset θ0(i), so that the
//! placement of joint frame i in frame i−1 is
//! `T = RotX(α)·TransX(a)·RotZ(θ0 + q_i)·TransZ(d)`, with the joint turning
//! about its own z axis. RotZ and TransZ commute, so the constant part
//! `RotX(α)·TransX(a)·RotZ(θ0)·TransZ(d)` is the joint placement and the
//! joint variable q_i is the table's θ_i: a URDF written from the same table
//! gives the same model.

use nalgebra::{Matrix3, Vector3};

use crate::error::{Error, Result};
use crate::multibody::model::{Drive, Frame, FrameId, Joint, JointLimits, LinkInertial, Model, STANDARD_GRAVITY};
use crate::multibody::spatial::SE3;

/// One row of a modified DH table, with the link that joint i moves.
#[derive(Clone, Debug, PartialEq)]
pub struct DhRow {
    /// Name of joint i.
    pub joint: String,
    /// Name of the link (and frame) that joint i moves.
    pub link: String,
    /// α(i−1), rad.
    pub alpha: f64,
    /// a(i−1), m.
    pub a: f64,
    /// d(i), m.
    pub d: f64,
    /// Constant offset added to the joint variable, rad (e.g. −π/2 for ETS-MARSE's θ6).
    pub theta_offset: f64,
    /// Inertial data of the link, in joint frame i.
    pub inertial: LinkInertial,
    /// Limits of joint i.
    pub limits: JointLimits,
    /// Transmission and friction of joint i.
    pub drive: Drive,
}

/// Constant placement of joint frame i in frame i−1 for one row.
pub fn dh_placement(alpha: f64, a: f64, d: f64, theta_offset: f64) -> SE3 {
    let (sa, ca) = alpha.sin_cos();
    let (st, ct) = theta_offset.sin_cos();
    let rot_x = Matrix3::new(1.0, 0.0, 0.0, 0.0, ca, -sa, 0.0, sa, ca);
    let rot_z = Matrix3::new(ct, -st, 0.0, st, ct, 0.0, 0.0, 0.0, 1.0);
    // RotX(α)·TransX(a)·RotZ(θ0)·TransZ(d): translation = a·x + RotX(α)·(d·z).
    SE3::new(rot_x * rot_z, Vector3::new(a, -sa * d, ca * d))
}

/// Build a serial chain. `base` names DH frame 0. `world` (name, placement
/// of frame 0 in it) adds a fixed world frame above the base, as a URDF's
/// `world` link and fixed joint would; `tool` (name, placement in the last
/// joint frame) adds an end-effector frame, otherwise the last link is the
/// end effector. Frames come out in URDF depth-first order, so the model
/// equals the one read from a URDF of the same robot.
pub fn model_from_dh(
    name: &str,
    base: &str,
    world: Option<(&str, SE3)>,
    rows: &[DhRow],
    tool: Option<(&str, SE3)>,
) -> Result<Model> {
    let src = format!("DH table '{name}'");
    if rows.is_empty() {
        return Err(Error::model(&src, "the table has no row"));
    }
    if rows.len() > crate::multibody::model::MAX_DOF {
        return Err(Error::model(
            &src,
            format!("{} rows; at most {} joints are supported", rows.len(), crate::multibody::model::MAX_DOF),
        ));
    }
    let mut joints = Vec::with_capacity(rows.len());
    let base_placement = world.map_or(SE3::identity(), |w| w.1);
    let mut frames = Vec::with_capacity(rows.len() + 3);
    if let Some((world_name, _)) = world {
        frames.push(Frame { name: world_name.to_string(), joint: None, placement: SE3::identity() });
    }
    frames.push(Frame { name: base.to_string(), joint: None, placement: base_placement });
    for (i, r) in rows.iter().enumerate() {
        for (field, v) in [("alpha", r.alpha), ("a", r.a), ("d", r.d), ("theta_offset", r.theta_offset)] {
            if !v.is_finite() {
                return Err(Error::model(
                    &src,
                    format!("row {} (joint '{}'): {field} = {v} must be finite", i + 1, r.joint),
                ));
            }
        }
        r.inertial.validate(&src, &r.link)?;
        let mut placement = dh_placement(r.alpha, r.a, r.d, r.theta_offset);
        if i == 0 {
            placement = base_placement.compose(&placement);
        }
        joints.push(Joint {
            name: r.joint.clone(),
            parent: i.checked_sub(1),
            placement,
            axis: Vector3::z(),
            limits: r.limits,
            drive: r.drive,
            body: r.inertial.spatial(),
            support: Vec::new(),
        });
        frames.push(Frame { name: r.link.clone(), joint: Some(i), placement: SE3::identity() });
    }
    if let Some((tool_name, at)) = tool {
        frames.push(Frame { name: tool_name.to_string(), joint: Some(rows.len() - 1), placement: at });
    }
    let ee = FrameId(frames.len() - 1);
    Model::assemble(&src, name.to_string(), joints, frames, ee, Vector3::from(STANDARD_GRAVITY))
}
