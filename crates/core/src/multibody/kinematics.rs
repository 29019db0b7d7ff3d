//! Forward kinematics, frame Jacobians and their time derivatives.
//!
//! Jacobians are Pinocchio's `LOCAL_WORLD_ALIGNED`: the twist of the frame's
//! origin, `[linear; angular]`, in base-frame axes, so `ẋ = J(q)·q̇` with ẋ the
//! origin's velocity and the frame's angular velocity.

use nalgebra::{Matrix6xX, Vector3, Vector6};

use crate::error::{check_vector, Error, Result};
use crate::multibody::data::{check_workspace, Data};
use crate::multibody::model::{FrameId, Model};
use crate::multibody::spatial::{axis_angle, Force, Motion, SE3};

/// Placement of joint i in its parent frame at angle `qi`:
/// `placement · Rot(axis, qi)`. Axes along ±x, ±y, ±z (DH tables, most URDFs)
/// take a sparse path: two columns of the placement rotation mix.
#[inline]
pub fn joint_transform(model: &Model, i: usize, qi: f64) -> SE3 {
    let j = &model.joints[i];
    let (x, y, z) = (j.axis.x, j.axis.y, j.axis.z);
    let p = &j.placement.rot;
    let (s, c) = qi.sin_cos();
    let mix = |a: usize, b: usize, sign: f64| {
        // Rotation about the axis orthogonal to columns a, b (right-handed a → b).
        let s = s * sign;
        let mut r = *p;
        let (ca, cb) = (p.column(a).into_owned(), p.column(b).into_owned());
        r.set_column(a, &(ca * c + cb * s));
        r.set_column(b, &(cb * c - ca * s));
        r
    };
    let rot = if x == 0.0 && y == 0.0 {
        mix(0, 1, z)
    } else if y == 0.0 && z == 0.0 {
        mix(1, 2, x)
    } else if x == 0.0 && z == 0.0 {
        mix(2, 0, y)
    } else {
        p * axis_angle(&j.axis, qi)
    };
    SE3 { rot, trans: j.placement.trans }
}

pub(crate) fn check_frame(model: &Model, frame: FrameId) -> Result<()> {
    if frame.0 >= model.frames.len() {
        return Err(Error::UnknownFrame {
            name: format!("#{}", frame.0),
            available: format!("{} frames", model.frames.len()),
        });
    }
    Ok(())
}

/// Fill `data.li_m_i` and `data.o_m_i` for configuration `q` (unchecked).
#[inline]
pub(crate) fn forward_kinematics_unchecked(model: &Model, data: &mut Data, q: &[f64]) {
    for i in 0..model.dof() {
        let li = joint_transform(model, i, q[i]);
        data.li_m_i[i] = li;
        data.o_m_i[i] = match model.joints[i].parent {
            Some(p) => data.o_m_i[p].compose(&li),
            None => li,
        };
    }
}

/// Forward kinematics of every joint frame.
pub fn forward_kinematics(model: &Model, data: &mut Data, q: &[f64]) -> Result<()> {
    check_workspace(model, data)?;
    check_vector("q", q, model.dof())?;
    forward_kinematics_unchecked(model, data, q);
    Ok(())
}

/// Placement of `frame` in the base frame, from the last forward kinematics
/// (call [`forward_kinematics`] first).
pub fn frame_placement(model: &Model, data: &Data, frame: FrameId) -> Result<SE3> {
    check_frame(model, frame)?;
    check_workspace(model, data)?;
    Ok(placement_unchecked(model, data, frame))
}

#[inline]
fn placement_unchecked(model: &Model, data: &Data, frame: FrameId) -> SE3 {
    let f = &model.frames[frame.0];
    match f.joint {
        Some(j) => data.o_m_i[j].compose(&f.placement),
        None => f.placement,
    }
}

/// Pose of `frame` (4×4 placement in the base frame) at configuration `q`.
pub fn fk(model: &Model, data: &mut Data, q: &[f64], frame: FrameId) -> Result<SE3> {
    check_frame(model, frame)?;
    forward_kinematics(model, data, q)?;
    Ok(placement_unchecked(model, data, frame))
}

/// World-frame motion subspaces S_i, twists v_i and Ṡ_i = v_i × S_i.
pub(crate) fn world_motion_unchecked(model: &Model, data: &mut Data, q: &[f64], qd: Option<&[f64]>) {
    forward_kinematics_unchecked(model, data, q);
    for i in 0..model.dof() {
        let j = &model.joints[i];
        let s = data.o_m_i[i].act_motion(&Motion { lin: Vector3::zeros(), ang: j.axis });
        data.o_s[i] = s;
        if let Some(qd) = qd {
            let parent_v = j.parent.map_or(Motion::zero(), |p| data.o_v[p]);
            let v = parent_v.add(&s.scale(qd[i]));
            data.o_v[i] = v;
            data.o_ds[i] = v.cross_motion(&s);
        }
    }
}

/// Column of the world-aligned Jacobian at point `p` for world motion `s`.
#[inline]
fn column_at(s: &Motion, p: &Vector3<f64>) -> Vector6<f64> {
    let lin = s.lin + s.ang.cross(p);
    Vector6::new(lin.x, lin.y, lin.z, s.ang.x, s.ang.y, s.ang.z)
}

/// Geometric Jacobian (6×n) of `frame` at `q`; columns of joints that do not
/// move the frame are zero.
pub fn frame_jacobian<'d>(model: &Model, data: &'d mut Data, q: &[f64], frame: FrameId) -> Result<&'d Matrix6xX<f64>> {
    check_frame(model, frame)?;
    check_workspace(model, data)?;
    check_vector("q", q, model.dof())?;
    world_motion_unchecked(model, data, q, None);
    fill_jacobian(model, data, frame);
    Ok(&data.j)
}

fn fill_jacobian(model: &Model, data: &mut Data, frame: FrameId) {
    let p = placement_unchecked(model, data, frame).trans;
    data.j.fill(0.0);
    if let Some(k) = model.frames[frame.0].joint {
        for &i in &model.joints[k].support {
            data.j.set_column(i, &column_at(&data.o_s[i], &p));
        }
    }
}

/// Time derivative J̇(q, q̇) of the world-aligned frame Jacobian. Fills
/// `data.j` with J as well.
pub fn frame_jacobian_time_variation<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &[f64],
    qd: &[f64],
    frame: FrameId,
) -> Result<&'d Matrix6xX<f64>> {
    check_frame(model, frame)?;
    check_workspace(model, data)?;
    check_vector("q", q, model.dof())?;
    check_vector("qd", qd, model.dof())?;
    world_motion_unchecked(model, data, q, Some(qd));
    fill_jacobian(model, data, frame);
    let p = placement_unchecked(model, data, frame).trans;
    data.dj.fill(0.0);
    if let Some(k) = model.frames[frame.0].joint {
        // Velocity of the frame origin.
        let pd = data.o_v[k].lin + data.o_v[k].ang.cross(&p);
        for &i in &model.joints[k].support {
            let s = &data.o_s[i];
            let ds = &data.o_ds[i];
            let lin = ds.lin + ds.ang.cross(&p) + s.ang.cross(&pd);
            data.dj.set_column(i, &Vector6::new(lin.x, lin.y, lin.z, ds.ang.x, ds.ang.y, ds.ang.z));
        }
    }
    Ok(&data.dj)
}

/// J̇·q̇ of `frame`: its classical acceleration `[linear; angular]` when q̈ = 0.
pub fn frame_jdot_qdot(model: &Model, data: &mut Data, q: &[f64], qd: &[f64], frame: FrameId) -> Result<Vector6<f64>> {
    frame_jacobian_time_variation(model, data, q, qd, frame)?;
    let qdv = nalgebra::DVectorView::from_slice(qd, qd.len());
    Ok(&data.dj * qdv)
}

/// A wrench `[force; torque]` acting at `frame`'s origin, in base-frame axes,
/// expressed as a spatial force in the frame's joint frame. Needs `o_m_i`.
/// Returns `None` for a frame on the fixed base (it moves no joint).
pub(crate) fn wrench_in_joint_frame(
    model: &Model,
    data: &Data,
    frame: FrameId,
    w: &[f64; 6],
) -> Option<(usize, Force)> {
    let k = model.frames[frame.0].joint?;
    let p = placement_unchecked(model, data, frame).trans;
    let omk = &data.o_m_i[k];
    let force = Vector3::new(w[0], w[1], w[2]);
    let torque_at_p = Vector3::new(w[3], w[4], w[5]);
    // Torque about the joint origin, then rotate into joint axes.
    let torque_o = torque_at_p + (p - omk.trans).cross(&force);
    let rt = omk.rot.transpose();
    Some((k, Force { lin: rt * force, ang: rt * torque_o }))
}

/// An external wrench on the robot: `[fx, fy, fz, tx, ty, tz]` at the origin
/// of `frame`, base-frame axes (the same convention as the Jacobian), so that
/// its joint-space effect is `Jᵀ·w`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExternalWrench {
    /// Frame at whose origin the wrench acts.
    pub frame: FrameId,
    /// `[fx, fy, fz, tx, ty, tz]`, N and N·m, base-frame axes.
    pub wrench: [f64; 6],
}

pub(crate) fn check_wrenches(model: &Model, ext: &[ExternalWrench]) -> Result<()> {
    for e in ext {
        check_frame(model, e.frame)?;
        check_vector("wrench", &e.wrench, 6)?;
    }
    Ok(())
}

/// Accumulate `ext` into `data.fext` (joint frames). Needs `o_m_i`.
pub(crate) fn load_wrenches(model: &Model, data: &mut Data, ext: &[ExternalWrench]) {
    for f in data.fext.iter_mut() {
        *f = Force::zero();
    }
    for e in ext {
        if let Some((k, f)) = wrench_in_joint_frame(model, data, e.frame, &e.wrench) {
            data.fext[k] = data.fext[k].add(&f);
        }
    }
}
