//! A model written out for other tools: URDF (RViz, Foxglove, urdf-loader,
//! Pinocchio; with exorehab's `<exorehab>` block, so it reads back as the
//! same model) and MuJoCo's MJCF (a second simulator and oracle).
//!
//! Both are written from the [`Model`] alone, so a robot made from a DH table
//! or changed in code exports as it is. What the formats cannot say:
//! - URDF has no gravity vector (the reader assumes standard gravity) and no
//!   armature or Stribeck friction outside the `<exorehab>` block.
//! - MJCF's `frictionloss` is MuJoCo's constraint-based dry friction, not
//!   the smoothed Coulomb + Stribeck law of the plant; `damping` is the viscous
//!   friction; `armature` is the same reflected rotor inertia on M's diagonal.
//!   Link frames and extra frames become sites; capsules between joint origins
//!   are drawn (visual only: `contype = conaffinity = 0`, the explicit
//!   `<inertial>` gives the mass). The URDF draws the same segments as
//!   `<visual>` and `<collision>` cylinders. Massless links get MuJoCo's minimum mass
//!   (`boundmass` 1e-12 kg, `boundinertia` 1e-14 kg·m²), far below what the
//!   dynamics resolve.

use std::fmt::Write;

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use super::model::{Frame, Model};
use super::spatial::{rot_to_rpy, SE3};

fn is_identity(x: &SE3) -> bool {
    x.trans.norm() < 1e-15 && (x.rot - Matrix3::identity()).abs().max() < 1e-15
}

/// Names of the link of each joint: the first frame that moves with the joint
/// at its origin, else `JOINT_link`; and the root (the first fixed frame).
fn link_names(model: &Model) -> (String, Vec<String>) {
    let root = model.frames.iter().find(|f| f.joint.is_none()).map_or("world".to_string(), |f| f.name.clone());
    let links = (0..model.dof())
        .map(|i| {
            model
                .frames
                .iter()
                .find(|f| f.joint == Some(i) && is_identity(&f.placement))
                .map_or_else(|| format!("{}_link", model.joints[i].name), |f| f.name.clone())
        })
        .collect();
    (root, links)
}

fn v3(v: &Vector3<f64>) -> String {
    format!("{:?} {:?} {:?}", v.x, v.y, v.z)
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

fn urdf_origin(x: &SE3) -> String {
    let rpy = rot_to_rpy(&x.rot);
    format!(r#"<origin xyz="{}" rpy="{:?} {:?} {:?}"/>"#, v3(&x.trans), rpy[0], rpy[1], rpy[2])
}

/// The frames other than the joints' links, as (name, parent link, placement).
fn extra_frames<'m>(model: &'m Model, root: &str, links: &[String]) -> Vec<(&'m Frame, String)> {
    model
        .frames
        .iter()
        .filter(|f| match f.joint {
            Some(i) => f.name != links[i],
            None => f.name != root,
        })
        .map(|f| (f, f.joint.map_or_else(|| root.to_string(), |i| links[i].clone())))
        .collect()
}

/// The model as URDF text, with the `<exorehab>` block (end effector, gear
/// ratios, armature, Stribeck friction): `model_from_urdf_str` of it gives
/// back the same joints, bodies, limits, drives and frames.
pub fn to_urdf(model: &Model) -> String {
    let (root, links) = link_names(model);
    let mut s = String::new();
    let _ = writeln!(s, r#"<?xml version="1.0"?>"#);
    let _ = writeln!(s, "<!-- Written by exorehab from the model '{}' (multibody::export::to_urdf). -->", model.name);
    let _ = writeln!(s, r#"<robot name="{}">"#, xml_escape(&model.name));
    let _ = writeln!(s, r#"  <link name="{}"/>"#, xml_escape(&root));
    for (i, j) in model.joints.iter().enumerate() {
        let parent = j.parent.map_or(root.as_str(), |p| links[p].as_str());
        let l = &j.limits;
        let f = &j.drive.friction;
        let _ = writeln!(s, r#"  <joint name="{}" type="revolute">"#, xml_escape(&j.name));
        let _ = writeln!(s, r#"    <parent link="{}"/>"#, xml_escape(parent));
        let _ = writeln!(s, r#"    <child link="{}"/>"#, xml_escape(&links[i]));
        let _ = writeln!(s, "    {}", urdf_origin(&j.placement));
        let _ = writeln!(s, r#"    <axis xyz="{}"/>"#, v3(&j.axis));
        let _ = writeln!(
            s,
            r#"    <limit lower="{:?}" upper="{:?}" effort="{:?}" velocity="{:?}"/>"#,
            l.lower, l.upper, l.effort, l.velocity
        );
        let _ = writeln!(s, r#"    <dynamics friction="{:?}" damping="{:?}"/>"#, f.coulomb, f.viscous);
        let _ = writeln!(s, "  </joint>");
        let b = &j.body;
        let shapes = segment_shapes(model, i, &extra_frames(model, &root, &links), &links[i]);
        if b.mass > 0.0 || !shapes.is_empty() {
            let _ = writeln!(s, r#"  <link name="{}">"#, xml_escape(&links[i]));
            s.push_str(&shapes);
        }
        if b.mass > 0.0 {
            let c = b.com();
            let ic = b.i_com();
            let _ = writeln!(s, "    <inertial>");
            let _ = writeln!(s, r#"      <origin xyz="{}" rpy="0 0 0"/>"#, v3(&c));
            let _ = writeln!(s, r#"      <mass value="{:?}"/>"#, b.mass);
            let _ = writeln!(
                s,
                r#"      <inertia ixx="{:?}" ixy="{:?}" ixz="{:?}" iyy="{:?}" iyz="{:?}" izz="{:?}"/>"#,
                ic[(0, 0)],
                ic[(0, 1)],
                ic[(0, 2)],
                ic[(1, 1)],
                ic[(1, 2)],
                ic[(2, 2)]
            );
            let _ = writeln!(s, "    </inertial>");
        }
        if b.mass > 0.0 || !shapes.is_empty() {
            let _ = writeln!(s, "  </link>");
        } else {
            let _ = writeln!(s, r#"  <link name="{}"/>"#, xml_escape(&links[i]));
        }
    }
    for (f, parent) in extra_frames(model, &root, &links) {
        let _ = writeln!(s, r#"  <joint name="{}_fixed" type="fixed">"#, xml_escape(&f.name));
        let _ = writeln!(s, r#"    <parent link="{}"/>"#, xml_escape(&parent));
        let _ = writeln!(s, r#"    <child link="{}"/>"#, xml_escape(&f.name));
        let _ = writeln!(s, "    {}", urdf_origin(&f.placement));
        let _ = writeln!(s, "  </joint>");
        let _ = writeln!(s, r#"  <link name="{}"/>"#, xml_escape(&f.name));
    }
    let ee = &model.frames[model.end_effector.0].name;
    let _ = writeln!(s, r#"  <exorehab end_effector="{}">"#, xml_escape(ee));
    for j in &model.joints {
        let d = &j.drive;
        let _ = writeln!(
            s,
            r#"    <drive joint="{}" gear_ratio="{:?}" armature="{:?}" stribeck_torque="{:?}" stribeck_velocity="{:?}"/>"#,
            xml_escape(&j.name),
            d.gear_ratio,
            d.armature,
            d.friction.stribeck_torque,
            d.friction.stribeck_velocity
        );
    }
    let _ = writeln!(s, "  </exorehab>");
    let _ = writeln!(s, "</robot>");
    s
}

/// Radius of the drawn segments, m (a forearm-sized tube; drawing only).
const SEGMENT_RADIUS: f64 = 0.02;

/// Where the segments of joint `i`'s link end: its child joints' origins,
/// or, on a leaf link, the frames fixed to it (the handle).
fn segment_ends(model: &Model, i: usize, extra: &[(&Frame, String)], link: &str) -> Vec<Vector3<f64>> {
    let mut ends: Vec<Vector3<f64>> = (0..model.dof())
        .filter(|&c| model.joints[c].parent == Some(i))
        .map(|c| model.joints[c].placement.trans)
        .collect();
    if ends.is_empty() {
        ends = extra.iter().filter(|(_, p)| p == link).map(|(f, _)| f.placement.trans).collect();
    }
    ends.retain(|e| e.norm() > 1e-6);
    ends
}

/// URDF `<visual>` and `<collision>` cylinders from the link's origin to each
/// segment end: RViz, Foxglove and urdf-loader draw the arm from them.
fn segment_shapes(model: &Model, i: usize, extra: &[(&Frame, String)], link: &str) -> String {
    let mut s = String::new();
    for end in segment_ends(model, i, extra, link) {
        let along = UnitQuaternion::rotation_between(&Vector3::z(), &end)
            .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI));
        let x = SE3::new(*along.to_rotation_matrix().matrix(), end * 0.5);
        let geometry =
            format!(r#"<geometry><cylinder radius="{SEGMENT_RADIUS:?}" length="{:?}"/></geometry>"#, end.norm());
        for tag in ["visual", "collision"] {
            let _ = writeln!(s, "    <{tag}>{}{geometry}</{tag}>", urdf_origin(&x));
        }
    }
    s
}

fn quat(r: &Matrix3<f64>) -> String {
    let q = UnitQuaternion::from_matrix(r);
    format!("{:?} {:?} {:?} {:?}", q.w, q.i, q.j, q.k)
}

/// An MJCF site for a frame, at its placement in its body.
fn site(s: &mut String, pad: &str, frame: &Frame) {
    let x = &frame.placement;
    let (name, pos, q) = (xml_escape(&frame.name), v3(&x.trans), quat(&x.rot));
    let _ = writeln!(s, r#"{pad}<site name="{name}" pos="{pos}" quat="{q}" size="0.008"/>"#);
}

fn mjcf_body(model: &Model, i: usize, links: &[String], extra: &[(&Frame, String)], depth: usize, s: &mut String) {
    let pad = "  ".repeat(depth);
    let j = &model.joints[i];
    let _ = writeln!(
        s,
        r#"{pad}<body name="{}" pos="{}" quat="{}">"#,
        xml_escape(&links[i]),
        v3(&j.placement.trans),
        quat(&j.placement.rot)
    );
    let b = &j.body;
    if b.mass > 0.0 {
        let ic = b.i_com();
        let _ = writeln!(
            s,
            r#"{pad}  <inertial pos="{}" mass="{:?}" fullinertia="{:?} {:?} {:?} {:?} {:?} {:?}"/>"#,
            v3(&b.com()),
            b.mass,
            ic[(0, 0)],
            ic[(1, 1)],
            ic[(2, 2)],
            ic[(0, 1)],
            ic[(0, 2)],
            ic[(1, 2)]
        );
    }
    let (l, f) = (&j.limits, &j.drive.friction);
    let _ = writeln!(
        s,
        r#"{pad}  <joint name="{}" type="hinge" axis="{}" range="{:?} {:?}" armature="{:?}" damping="{:?}" frictionloss="{:?}"/>"#,
        xml_escape(&j.name),
        v3(&j.axis),
        l.lower,
        l.upper,
        j.drive.armature,
        f.viscous,
        f.coulomb
    );
    let _ = writeln!(s, r#"{pad}  <site name="{}" size="0.008"/>"#, xml_escape(&links[i]));
    for (frame, _) in extra.iter().filter(|(_, p)| *p == links[i]) {
        site(s, &format!("{pad}  "), frame);
    }
    // A capsule from this joint to each child joint (or to the frames beyond a leaf).
    for end in segment_ends(model, i, extra, &links[i]) {
        let _ = writeln!(
            s,
            r#"{pad}  <geom type="capsule" fromto="0 0 0 {}" size="{SEGMENT_RADIUS:?}" contype="0" conaffinity="0" rgba="0.6 0.65 0.75 1"/>"#,
            v3(&end)
        );
    }
    for c in (0..model.dof()).filter(|&c| model.joints[c].parent == Some(i)) {
        mjcf_body(model, c, links, extra, depth + 1, s);
    }
    let _ = writeln!(s, "{pad}</body>");
}

/// The model as MuJoCo MJCF text: the same kinematic tree, inertias, armature,
/// joint limits, viscous (`damping`) and dry (`frictionloss`) friction, a
/// site per frame, a torque motor per joint within its effort limit, and the
/// model's gravity. Its mass matrix and bias forces are the model's.
pub fn to_mjcf(model: &Model, timestep: f64) -> String {
    let (root, links) = link_names(model);
    let extra = extra_frames(model, &root, &links);
    let mut s = String::new();
    let _ = writeln!(s, "<!-- Written by exorehab from the model '{}' (multibody::export::to_mjcf). -->", model.name);
    let _ = writeln!(s, r#"<mujoco model="{}">"#, xml_escape(&model.name));
    let _ = writeln!(s, r#"  <compiler angle="radian" autolimits="true" boundmass="1e-12" boundinertia="1e-14"/>"#);
    let _ = writeln!(s, r#"  <option gravity="{}" timestep="{:?}" integrator="RK4"/>"#, v3(&model.gravity), timestep);
    let _ = writeln!(s, "  <worldbody>");
    for (frame, _) in extra.iter().filter(|(_, p)| *p == root) {
        site(&mut s, "    ", frame);
    }
    for i in (0..model.dof()).filter(|&i| model.joints[i].parent.is_none()) {
        mjcf_body(model, i, &links, &extra, 2, &mut s);
    }
    let _ = writeln!(s, "  </worldbody>");
    let _ = writeln!(s, "  <actuator>");
    for j in &model.joints {
        let e = j.limits.effort;
        let _ = writeln!(
            s,
            r#"    <motor name="{}" joint="{}" gear="1" ctrlrange="{:?} {:?}"/>"#,
            xml_escape(&j.name),
            xml_escape(&j.name),
            -e,
            e
        );
    }
    let _ = writeln!(s, "  </actuator>");
    let _ = writeln!(s, "</mujoco>");
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::multibody::data::Data;
    use crate::multibody::dynamics::{crba, nonlinear_effects};
    use crate::multibody::robots;
    use crate::multibody::urdf::model_from_urdf_str;

    #[test]
    fn a_model_written_as_urdf_reads_back_as_the_same_model() {
        for model in [robots::ets_marse(), robots::nuaa7(), robots::pam4()] {
            let text = to_urdf(&model);
            let back = model_from_urdf_str(&text, "export").unwrap();
            assert_eq!(back.dof(), model.dof());
            assert_eq!(back.frames[back.end_effector.0].name, model.frames[model.end_effector.0].name);
            for (a, b) in model.joints.iter().zip(&back.joints) {
                assert_eq!(a.name, b.name);
                assert_eq!(a.parent, b.parent);
                assert_eq!(a.limits, b.limits);
                assert_eq!(a.drive, b.drive);
                assert!((a.axis - b.axis).norm() < 1e-15);
                assert!((a.placement.trans - b.placement.trans).norm() < 1e-14);
                assert!((a.placement.rot - b.placement.rot).abs().max() < 1e-14, "{}", a.name);
                assert!((a.body.mass - b.body.mass).abs() < 1e-14);
                assert!((a.body.h - b.body.h).norm() < 1e-14 && (a.body.i_o - b.body.i_o).abs().max() < 1e-14);
            }
            for f in &model.frames {
                assert!(back.frames.iter().any(|g| g.name == f.name), "{}: frame {}", model.name, f.name);
            }
            let (mut d1, mut d2) = (Data::new(&model), Data::new(&back));
            let q: Vec<f64> = (0..model.dof()).map(|i| 0.3 * (i as f64 + 1.0).sin()).collect();
            let qd: Vec<f64> = (0..model.dof()).map(|i| 0.5 * (i as f64).cos()).collect();
            let (m1, m2) = (crba(&model, &mut d1, &q).unwrap().clone(), crba(&back, &mut d2, &q).unwrap().clone());
            assert!((m1 - m2).abs().max() < 1e-12);
            let (n1, n2) = (
                nonlinear_effects(&model, &mut d1, &q, &qd).unwrap().clone(),
                nonlinear_effects(&back, &mut d2, &q, &qd).unwrap().clone(),
            );
            assert!((n1 - n2).abs().max() < 1e-12);
        }
    }

    #[test]
    fn the_mjcf_has_every_joint_frame_and_motor() {
        let model = robots::ets_marse();
        let text = to_mjcf(&model, 0.0005);
        for j in &model.joints {
            assert!(text.contains(&format!(r#"<joint name="{}""#, j.name)));
            assert!(text.contains(&format!(r#"<motor name="{}""#, j.name)));
        }
        for f in &model.frames[1..] {
            assert!(text.contains(&format!(r#"name="{}""#, f.name)), "{}", f.name);
        }
        assert!(text.contains(r#"gravity="0.0 0.0 -9.81""#));
    }
}
