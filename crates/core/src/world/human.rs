//! Virtual subjects: arm segments from stature and body mass (de Leva 1996,
//! Drillis & Contini proportions; `../shared/reference/human-arm.md`), their
//! attachment to each robot, and the joint torques a person adds: passive
//! stiffness and damping, spasticity, tremor and voluntary effort.
//!
//! The human's joint centres are taken as aligned with the robot's. Each
//! segment hangs from the robot link that carries it, its COM on the robot's
//! segment axis at de Leva's fraction of the subject's own segment length;
//! radii of gyration are fractions of that length (longitudinal about the
//! segment axis, the two transverse about the perpendicular axes).

use std::f64::consts::PI;

use nalgebra::Vector3;

use crate::error::{Error, Result};
use crate::multibody::model::{FrameId, Model};
use crate::multibody::spatial::Inertia;
use crate::reference::trajectory::min_jerk;

/// Sex of a subject, which selects de Leva's segment table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sex {
    /// de Leva's female table.
    Female,
    /// de Leva's male table.
    Male,
}

/// de Leva (1996) parameters of one segment: mass fraction of body mass, COM
/// fraction of segment length from the proximal joint, radii of gyration
/// (sagittal, transverse, longitudinal) as fractions of segment length.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SegmentTable {
    /// Segment mass as a fraction of body mass.
    pub mass: f64,
    /// COM distance from the proximal joint as a fraction of segment length.
    pub com: f64,
    /// Radii of gyration about the COM (sagittal, transverse, longitudinal), fractions of segment length.
    pub rg: [f64; 3],
}

/// de Leva's upper arm, forearm, hand for `sex` (human-arm.md).
pub fn de_leva(sex: Sex) -> [SegmentTable; 3] {
    match sex {
        Sex::Female => [
            SegmentTable { mass: 0.0255, com: 0.5754, rg: [0.278, 0.260, 0.148] },
            SegmentTable { mass: 0.0138, com: 0.4559, rg: [0.261, 0.257, 0.094] },
            SegmentTable { mass: 0.0056, com: 0.7474, rg: [0.631, 0.454, 0.335] },
        ],
        Sex::Male => [
            SegmentTable { mass: 0.0271, com: 0.5772, rg: [0.285, 0.269, 0.158] },
            SegmentTable { mass: 0.0162, com: 0.4574, rg: [0.276, 0.265, 0.121] },
            SegmentTable { mass: 0.0061, com: 0.7900, rg: [0.628, 0.513, 0.401] },
        ],
    }
}

/// Drillis & Contini segment lengths as fractions of stature: upper arm,
/// forearm, hand (wrist to finger tip).
pub const LENGTH_FRACTIONS: [f64; 3] = [0.186, 0.146, 0.108];

/// Spasticity of one joint (Lance 1980): a resistive torque
/// `τ = −gain·max(0, |q̇| − threshold)·sign(q̇)` when the joint moves in the
/// direction that stretches the spastic muscle group (`stretch_direction` =
/// +1 or −1; −1 for elbow flexors, stretched by extension).
#[derive(Clone, Debug, PartialEq)]
pub struct Spasticity {
    /// Name of the spastic joint.
    pub joint: String,
    /// Resistive gain above the threshold, N·m·s/rad.
    pub gain: f64,
    /// Velocity threshold |q̇| of the stretch reflex, rad/s.
    pub threshold: f64,
    /// Sign (+1 or −1) of the joint velocity that stretches the muscle group.
    pub stretch_direction: f64,
}

/// A sinusoidal tremor torque on some joints.
#[derive(Clone, Debug, PartialEq)]
pub struct Tremor {
    /// Names of the joints that tremble.
    pub joints: Vec<String>,
    /// Tremor frequency, Hz (4–12 for physiological or pathological tremor).
    pub frequency: f64,
    /// Torque amplitude on each of those joints, N·m.
    pub amplitude: f64,
}

/// The subject pushes towards their own target along a minimum-jerk path
/// (Flash & Hogan 1985): `τ = K(q_int − q) + D(q̇_int − q̇)`, q_int moving from
/// the trial's start posture to `target` over [start, start + move_time].
#[derive(Clone, Debug, PartialEq)]
pub struct Voluntary {
    /// The subject's target posture, one angle per joint, rad.
    pub target: Vec<f64>,
    /// Time at which the movement starts, s.
    pub start: f64,
    /// Duration of the intended movement, s.
    pub move_time: f64,
    /// Stiffness K of the push towards the intended posture, N·m/rad.
    pub stiffness: f64,
    /// Damping D of the push towards the intended velocity, N·m·s/rad.
    pub damping: f64,
}

/// A virtual subject.
#[derive(Clone, Debug, PartialEq)]
pub struct Subject {
    /// Name of the subject.
    pub name: String,
    /// Sex, which selects de Leva's segment table.
    pub sex: Sex,
    /// Stature, m.
    pub height: f64,
    /// Body mass, kg.
    pub mass: f64,
    /// True for the right arm, false for the left.
    pub right_side: bool,
    /// Upper arm, forearm, hand lengths (m); stature fractions unless given.
    pub lengths: [f64; 3],
    /// Passive joint stiffness, every joint, about the robot's zero posture
    /// (arm hanging, elbow straight), N·m/rad.
    pub stiffness: f64,
    /// Passive joint damping, every joint, N·m·s/rad.
    pub damping: f64,
    /// Spastic joints (empty for a healthy subject).
    pub spasticity: Vec<Spasticity>,
    /// Tremor, if any.
    pub tremor: Option<Tremor>,
    /// Voluntary effort towards a target, if any.
    pub voluntary: Option<Voluntary>,
}

impl Subject {
    /// A healthy subject with stature-derived segments and the middle of
    /// human-arm.md's passive ranges (1 N·m/rad, 0.1 N·m·s/rad).
    pub fn new(name: &str, sex: Sex, height: f64, mass: f64) -> Result<Subject> {
        if !(height.is_finite() && (1.0..=2.5).contains(&height)) {
            return Err(Error::argument("height_m", format!("{height} m is not a human stature (1.0–2.5 m)")));
        }
        if !(mass.is_finite() && (20.0..=250.0).contains(&mass)) {
            return Err(Error::argument("mass_kg", format!("{mass} kg is not a human body mass (20–250 kg)")));
        }
        Ok(Subject {
            name: name.to_string(),
            sex,
            height,
            mass,
            right_side: true,
            lengths: LENGTH_FRACTIONS.map(|f| f * height),
            stiffness: 1.0,
            damping: 0.1,
            spasticity: Vec::new(),
            tremor: None,
            voluntary: None,
        })
    }

    /// Mass (kg), COM distance from the proximal joint (m) and principal
    /// moments about the COM (transverse, transverse, longitudinal, kg·m²)
    /// of upper arm, forearm and hand.
    pub fn segments(&self) -> [(f64, f64, [f64; 3]); 3] {
        let table = de_leva(self.sex);
        let mut out = [(0.0, 0.0, [0.0; 3]); 3];
        for k in 0..3 {
            let (t, l) = (table[k], self.lengths[k]);
            let m = t.mass * self.mass;
            out[k] = (m, t.com * l, [m * (t.rg[0] * l).powi(2), m * (t.rg[1] * l).powi(2), m * (t.rg[2] * l).powi(2)]);
        }
        out
    }
}

/// Where a segment hangs on a robot: the carrying link, the proximal joint
/// centre in that link's frame and the unit segment axis (proximal → distal).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Attachment {
    /// Name of the robot link that carries the segment.
    pub link: &'static str,
    /// Proximal joint centre in that link's frame, m.
    pub proximal: [f64; 3],
    /// Unit segment axis (proximal → distal) in that link's frame.
    pub axis: [f64; 3],
}

/// Upper arm, forearm, hand attachments of the built-in robots.
///
/// - ets_marse: upper arm on link3 (frame 3 sits at the elbow; the shoulder
///   is d_e back along z3), forearm on link5 (at the wrist, elbow d_w back
///   along z5, so pronation turns it), hand on link7 along +x7.
/// - nuaa7: upper arm on shoulder_fe_link (shoulder at its origin, −z),
///   forearm on forearm_ps_link (elbow 0.10 m above its origin), hand on
///   wrist_ur_link (wrist at its origin, −z).
/// - pam4: upper arm on upper_arm (+x from the shoulder), forearm on forearm
///   (+x from the elbow), hand rigid with the forearm beyond l2 = 0.2 m (the
///   robot has no wrist). Document 001 calls m1, m2 "arm + wearer", yet
///   m1 = 1.26 kg is less than an adult upper arm (~2 kg), so they are taken
///   as the robot's and the subject is added as on the other robots.
pub fn attachments(robot: &str) -> Option<[Attachment; 3]> {
    let (de, dw) = (0.25, 0.267);
    match robot {
        "ets_marse" => Some([
            Attachment { link: "link3", proximal: [0.0, 0.0, -de], axis: [0.0, 0.0, 1.0] },
            Attachment { link: "link5", proximal: [0.0, 0.0, -dw], axis: [0.0, 0.0, 1.0] },
            Attachment { link: "link7", proximal: [0.0, 0.0, 0.0], axis: [1.0, 0.0, 0.0] },
        ]),
        "nuaa7" => Some([
            Attachment { link: "shoulder_fe_link", proximal: [0.0, 0.0, 0.0], axis: [0.0, 0.0, -1.0] },
            Attachment { link: "forearm_ps_link", proximal: [0.0, 0.0, 0.10], axis: [0.0, 0.0, -1.0] },
            Attachment { link: "wrist_ur_link", proximal: [0.0, 0.0, 0.0], axis: [0.0, 0.0, -1.0] },
        ]),
        "pam4" => Some([
            Attachment { link: "upper_arm", proximal: [0.0, 0.0, 0.0], axis: [1.0, 0.0, 0.0] },
            Attachment { link: "forearm", proximal: [0.0, 0.0, 0.0], axis: [1.0, 0.0, 0.0] },
            Attachment { link: "forearm", proximal: [0.2, 0.0, 0.0], axis: [1.0, 0.0, 0.0] },
        ]),
        _ => None,
    }
}

/// Where a force/torque sensor reads the subject's load.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CuffSite {
    /// The upper-arm cuff's sensor (document 000's Γ1), at the origin of the
    /// link [`upper_arm_cuff`] names, in its axes.
    UpperArm,
    /// The handle's sensor at the end effector (document 000's Γ2).
    Handle,
}

/// The link whose frame origin and axes the upper-arm cuff's six-axis
/// sensor measures in, on robots that have one. Only NUAA-7: document 000
/// fits two NANO-25s, "on the upper arm and distal end-effector"; ETS-MARSE
/// and PAM-4 have no cuff sensor. Any point of the carrying link gives the
/// same joint torques through its Jacobian; the link's origin (the shoulder
/// centre) is the one the robot's model names.
pub fn upper_arm_cuff(robot: &str) -> Option<&'static str> {
    match robot {
        "nuaa7" => Some("shoulder_fe_link"),
        _ => None,
    }
}

/// Which of the subject's segments (0 upper arm, 1 forearm, 2 hand) load a
/// sensor, and which. On NUAA-7 the upper arm lies in the cuff over Γ1 and
/// the hand holds the handle over Γ2; the forearm's strap has no sensor
/// (the document names two), so its weight stays a load no law measures.
/// ETS-MARSE's handle sensor is tared with the hand in it (document 002's
/// active modes read only the push) and PAM-4 has no F/T: none.
pub fn sensed_segments(robot: &str) -> &'static [(usize, CuffSite)] {
    match robot {
        "nuaa7" => &[(0, CuffSite::UpperArm), (2, CuffSite::Handle)],
        _ => &[],
    }
}

/// A segment's load as a sensor reads it: its weight, at its COM, carried
/// by a link (see [`segment_loads`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SegmentLoad {
    /// The sensor that reads it.
    pub site: CuffSite,
    /// The robot frame whose link carries the segment.
    pub link: FrameId,
    /// Segment mass, kg.
    pub mass: f64,
    /// Its COM in that frame, m.
    pub com: Vector3<f64>,
}

/// The COM of segment `seg` (mass, COM distance, moments) in the frame of
/// the link of attachment `a`.
pub fn segment_com(seg: &(f64, f64, [f64; 3]), a: &Attachment) -> Vector3<f64> {
    Vector3::from(a.proximal) + Vector3::from(a.axis) * seg.1
}

/// The loads of `subject`'s segments that `model`'s sensors read
/// ([`sensed_segments`]); empty on robots without such sensors.
pub fn segment_loads(model: &Model, subject: &Subject) -> Result<Vec<SegmentLoad>> {
    let Some(att) = attachments(&model.name) else { return Ok(Vec::new()) };
    let segments = subject.segments();
    let mut out = Vec::new();
    for &(k, site) in sensed_segments(&model.name) {
        out.push(SegmentLoad {
            site,
            link: model.frame_id(att[k].link)?,
            mass: segments[k].0,
            com: segment_com(&segments[k], &att[k]),
        });
    }
    Ok(out)
}

/// Add the subject's three segments to `model`'s bodies (in place).
pub fn attach(model: &mut Model, subject: &Subject) -> Result<()> {
    let att = attachments(&model.name).ok_or_else(|| {
        Error::argument("subject", format!("no human attachment is defined for robot '{}'", model.name))
    })?;
    for (seg, a) in subject.segments().iter().zip(att.iter()) {
        let fid = model.frame_id(a.link)?;
        let frame = model.frames[fid.0].clone();
        let joint =
            frame.joint.ok_or_else(|| Error::argument("subject", format!("link '{}' does not move", a.link)))?;
        let axis = Vector3::from(a.axis);
        let com_link = segment_com(seg, a);
        // Principal axes: e1 (sagittal moment) the link axis most perpendicular
        // to the segment, e2 = axis × e1 (transverse), the segment axis (longitudinal).
        let helper = if axis.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
        let e1 = (helper - axis * axis.dot(&helper)).normalize();
        let e2 = axis.cross(&e1);
        let ic = e1 * e1.transpose() * seg.2[0] + e2 * e2.transpose() * seg.2[1] + axis * axis.transpose() * seg.2[2];
        let body = Inertia::from_com(seg.0, com_link, ic).transformed(&frame.placement);
        model.joints[joint].body = model.joints[joint].body.add(&body);
    }
    Ok(())
}

/// Joint torques of the subject at a state: passive, spastic, tremor and voluntary.
#[derive(Clone, Debug)]
pub struct HumanTorques {
    stiffness: f64,
    damping: f64,
    spastic: Vec<(usize, f64, f64, f64)>,
    tremor: Vec<(usize, f64)>,
    tremor_freq: f64,
    tremor_phase: f64,
    voluntary: Option<Intent>,
}

/// The voluntary-effort model bound to a trial: start posture, target, timing, gains.
#[derive(Clone, Debug)]
struct Intent {
    q0: Vec<f64>,
    target: Vec<f64>,
    start: f64,
    move_time: f64,
    stiffness: f64,
    damping: f64,
}

impl HumanTorques {
    /// Bind a subject to a model; `q0` is the trial's start posture and
    /// `tremor_phase` a seeded random phase.
    pub fn new(model: &Model, s: &Subject, q0: &[f64], tremor_phase: f64) -> Result<HumanTorques> {
        let index = |name: &str| {
            model.joints.iter().position(|j| j.name == name).ok_or_else(|| {
                Error::argument("subject", format!("joint '{name}' is not a joint of robot '{}'", model.name))
            })
        };
        let mut spastic = Vec::new();
        for sp in &s.spasticity {
            spastic.push((index(&sp.joint)?, sp.gain, sp.threshold, sp.stretch_direction));
        }
        let (mut tremor, mut tremor_freq) = (Vec::new(), 0.0);
        if let Some(t) = &s.tremor {
            for j in &t.joints {
                tremor.push((index(j)?, t.amplitude));
            }
            tremor_freq = t.frequency;
        }
        let voluntary = match &s.voluntary {
            Some(v) => {
                if v.target.len() != model.dof() {
                    return Err(Error::argument("voluntary.target", format!("expected {} joint angles", model.dof())));
                }
                Some(Intent {
                    q0: q0.to_vec(),
                    target: v.target.clone(),
                    start: v.start,
                    move_time: v.move_time.max(1e-3),
                    stiffness: v.stiffness,
                    damping: v.damping,
                })
            }
            None => None,
        };
        Ok(HumanTorques {
            stiffness: s.stiffness,
            damping: s.damping,
            spastic,
            tremor,
            tremor_freq,
            tremor_phase,
            voluntary,
        })
    }

    /// The intended posture and velocity of joint i at time t (voluntary model), if any.
    pub fn intent(&self, t: f64, i: usize) -> Option<(f64, f64)> {
        self.voluntary.as_ref().map(|v| {
            let (s, sd, _) = min_jerk((t - v.start) / v.move_time);
            (v.q0[i] + (v.target[i] - v.q0[i]) * s, (v.target[i] - v.q0[i]) * sd / v.move_time)
        })
    }

    /// Add the subject's joint torques at (t, q, q̇) to `tau`.
    pub fn add(&self, t: f64, q: &[f64], qd: &[f64], tau: &mut [f64]) {
        for i in 0..q.len() {
            tau[i] += -self.stiffness * q[i] - self.damping * qd[i];
        }
        for &(i, gain, th, dir) in &self.spastic {
            if qd[i] * dir > 0.0 {
                tau[i] -= gain * (qd[i].abs() - th).max(0.0) * qd[i].signum();
            }
        }
        if !self.tremor.is_empty() {
            let s = (2.0 * PI * self.tremor_freq * t + self.tremor_phase).sin();
            for &(i, a) in &self.tremor {
                tau[i] += a * s;
            }
        }
        if let Some(v) = &self.voluntary {
            for i in 0..q.len() {
                if let Some((qi, qdi)) = self.intent(t, i) {
                    tau[i] += v.stiffness * (qi - q[i]) + v.damping * (qdi - qd[i]);
                }
            }
        }
    }
}
