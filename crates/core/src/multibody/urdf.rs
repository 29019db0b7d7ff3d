//! URDF → [`Model`]. The standard elements are read with `urdf-rs`; the same
//! text is also walked with `roxmltree` to tell an omitted `<inertial>` or
//! `<limit>` from a default one (urdf-rs fills both in silently) and to read
//! exorehab's optional extension block, which standard URDF tools ignore:
//!
//! ```xml
//! <exorehab end_effector="hand">
//!   <drive joint="j1" gear_ratio="120" armature="0" stribeck_torque="0.6" stribeck_velocity="0.02"/>
//! </exorehab>
//! ```
//!
//! Coulomb and viscous friction come from the standard
//! `<dynamics friction=".." damping=".."/>`. A continuous joint is a revolute
//! joint without position limits (one coordinate, the angle; Pinocchio instead
//! uses (cos, sin) for it).

use std::collections::HashMap;

use nalgebra::{Matrix3, Vector3};

use crate::error::{Error, Result};
use crate::multibody::model::{
    Drive, Frame, FrameId, Friction, Joint, JointLimits, LinkInertial, Model, MAX_DOF, MAX_LENGTH_M, STANDARD_GRAVITY,
};
use crate::multibody::spatial::{Inertia, SE3};

/// Largest URDF file read (bytes). Published robot descriptions are well
/// under 1 MiB (TALOS, the largest in example-robot-data, is 0.2 MiB); the cap
/// keeps a wrong path (`/dev/zero`, a disk image) from filling the memory.
pub const MAX_URDF_BYTES: u64 = 32 << 20;

/// Read a URDF file. Errors name the file and the problem. Only a regular
/// file is read (a FIFO would block, a device never end), at most
/// [`MAX_URDF_BYTES`].
pub fn model_from_urdf_file(path: &str) -> Result<Model> {
    let text = read_model_file(path, MAX_URDF_BYTES)?;
    model_from_urdf_str(&text, path)
}

/// Read a text file that must be a regular file of at most `cap` bytes.
pub fn read_model_file(path: &str, cap: u64) -> Result<String> {
    use std::io::Read;
    let meta = std::fs::metadata(path).map_err(|e| Error::model(path, format!("cannot read file: {e}")))?;
    if !meta.is_file() {
        return Err(Error::model(path, "not a regular file (a directory, device or FIFO cannot be read as a model)"));
    }
    if meta.len() > cap {
        return Err(Error::model(path, format!("file is {} bytes; at most {cap} bytes are read", meta.len())));
    }
    let file = std::fs::File::open(path).map_err(|e| Error::model(path, format!("cannot read file: {e}")))?;
    // The length is read again through the cap: the file may grow after the check.
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    file.take(cap + 1).read_to_end(&mut bytes).map_err(|e| Error::model(path, format!("cannot read file: {e}")))?;
    if bytes.len() as u64 > cap {
        return Err(Error::model(path, format!("file grew past {cap} bytes while being read")));
    }
    String::from_utf8(bytes).map_err(|e| Error::model(path, format!("not UTF-8 text ({e})")))
}

/// Parse URDF text; `source_name` (a file name) is used in error messages.
pub fn model_from_urdf_str(text: &str, source_name: &str) -> Result<Model> {
    let src = source_name;
    let xml = roxmltree::Document::parse(text).map_err(|e| Error::model(src, format!("not well-formed XML: {e}")))?;
    let root = xml.root_element();
    if root.tag_name().name() != "robot" {
        return Err(Error::model(src, format!("root element is <{}>, expected <robot>", root.tag_name().name())));
    }
    check_structure(&root, src)?;
    let robot = urdf_rs::read_from_string(text).map_err(|e| Error::model(src, format!("invalid URDF: {e}")))?;

    // Facts urdf-rs hides: which links wrote an <inertial>, which joints a <limit>.
    let mut has_inertial: HashMap<String, bool> = HashMap::new();
    let mut has_limit: HashMap<String, bool> = HashMap::new();
    for node in root.children().filter(|n| n.is_element()) {
        let name = node.attribute("name").unwrap_or("").to_string();
        let has = |tag: &str| node.children().any(|c| c.is_element() && c.tag_name().name() == tag);
        match node.tag_name().name() {
            "link" => {
                has_inertial.insert(name, has("inertial"));
            }
            "joint" => {
                has_limit.insert(name, has("limit"));
            }
            _ => {}
        }
    }
    let ext = Extension::parse(&root, src)?;

    // Names must be unique and every joint must connect two declared links.
    let mut link_index: HashMap<&str, usize> = HashMap::new();
    for (i, l) in robot.links.iter().enumerate() {
        if link_index.insert(l.name.as_str(), i).is_some() {
            return Err(Error::model(src, format!("duplicate link name '{}'", l.name)));
        }
    }
    if robot.links.is_empty() {
        return Err(Error::model(src, "the robot has no link"));
    }
    if robot.links.len() > MAX_LINKS {
        return Err(Error::model(src, format!("{} links; at most {MAX_LINKS} are loaded", robot.links.len())));
    }
    let revolute = robot.joints.iter().filter(|j| j.joint_type != urdf_rs::JointType::Fixed).count();
    if revolute > MAX_DOF {
        return Err(Error::model(src, format!("{revolute} moving joints; at most {MAX_DOF} are supported")));
    }
    if let Some(l) = robot.links.iter().find(|l| l.name.trim().is_empty()) {
        return Err(Error::model(src, format!("a link has an empty name ({:?})", l.name)));
    }
    if let Some(j) = robot.joints.iter().find(|j| j.name.trim().is_empty()) {
        return Err(Error::model(src, format!("a joint has an empty name ({:?})", j.name)));
    }
    let mut parent_joint: Vec<Option<usize>> = vec![None; robot.links.len()];
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); robot.links.len()];
    let mut joint_names: std::collections::HashSet<&str> = std::collections::HashSet::new();
    for (ji, j) in robot.joints.iter().enumerate() {
        if !joint_names.insert(j.name.as_str()) {
            return Err(Error::model(src, format!("duplicate joint name '{}'", j.name)));
        }
        let p = *link_index.get(j.parent.link.as_str()).ok_or_else(|| {
            Error::model(src, format!("joint '{}': parent link '{}' is not declared", j.name, j.parent.link))
        })?;
        let c = *link_index.get(j.child.link.as_str()).ok_or_else(|| {
            Error::model(src, format!("joint '{}': child link '{}' is not declared", j.name, j.child.link))
        })?;
        if let Some(other) = parent_joint[c] {
            return Err(Error::model(
                src,
                format!(
                    "link '{}' is the child of joints '{}' and '{}' (kinematic loop or several parents)",
                    j.child.link, robot.joints[other].name, j.name
                ),
            ));
        }
        parent_joint[c] = Some(ji);
        children[p].push(ji);
    }
    let roots: Vec<usize> = (0..robot.links.len()).filter(|&i| parent_joint[i].is_none()).collect();
    match roots.len() {
        1 => {}
        0 => {
            let joints: Vec<String> = robot.joints.iter().map(|j| format!("'{}'", j.name)).collect();
            return Err(Error::model(
                src,
                format!(
                    "every link has a parent joint, so there is no root: the joints {} form a kinematic loop",
                    joints.join(", ")
                ),
            ));
        }
        _ => {
            let names: Vec<&str> = roots.iter().map(|&i| robot.links[i].name.as_str()).collect();
            return Err(Error::model(
                src,
                format!("several root links (links without a parent joint): {}", names.join(", ")),
            ));
        }
    }

    // Depth-first walk from the root, children in file order (Pinocchio's
    // order). An explicit stack, so a very deep file cannot overflow the call stack.
    enum Via {
        /// Attached to joint `joint` (None = base) at `placement` in that joint's frame.
        Rigid { joint: Option<usize>, placement: SE3 },
        /// Moved by URDF joint `urdf_joint`, which hangs from `parent` at `at`.
        Revolute { urdf_joint: usize, parent: Option<usize>, at: SE3 },
    }
    let mut joints: Vec<Joint> = Vec::new();
    let mut frames: Vec<Frame> = Vec::new();
    let mut stack = vec![(roots[0], Via::Rigid { joint: None, placement: SE3::identity() })];
    let mut visited = 0usize;
    while let Some((link, via)) = stack.pop() {
        visited += 1;
        let (joint, placement) = match via {
            Via::Rigid { joint, placement } => (joint, placement),
            Via::Revolute { urdf_joint, parent, at } => {
                let uj = &robot.joints[urdf_joint];
                let limit = *has_limit.get(&uj.name).unwrap_or(&false);
                let j = make_joint(uj, limit, ext.drives.get(&uj.name).copied(), parent, at, src)?;
                joints.push(j);
                (Some(joints.len() - 1), SE3::identity())
            }
        };
        let l = &robot.links[link];
        frames.push(Frame { name: l.name.clone(), joint, placement });
        if *has_inertial.get(&l.name).unwrap_or(&false) {
            let li = link_inertial(l);
            li.validate(src, &l.name)?;
            if let Some(j) = joint {
                joints[j].body = joints[j].body.add(&li.spatial().transformed(&placement));
            }
        }
        // Push in reverse so that the first child in the file is visited first.
        for &ji in children[link].iter().rev() {
            let uj = &robot.joints[ji];
            let origin = pose(&uj.origin);
            if origin.rot.iter().chain(origin.trans.iter()).any(|v| !v.is_finite())
                || uj.origin.xyz.0.iter().any(|v| v.abs() > MAX_LENGTH_M)
            {
                return Err(Error::model(
                    src,
                    format!(
                        "joint '{}': origin xyz {:?} must be finite and within ±{MAX_LENGTH_M} m",
                        uj.name, uj.origin.xyz.0
                    ),
                ));
            }
            let at = placement.compose(&origin);
            let child = link_index[uj.child.link.as_str()];
            let via = match uj.joint_type {
                urdf_rs::JointType::Fixed => Via::Rigid { joint, placement: at },
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    Via::Revolute { urdf_joint: ji, parent: joint, at }
                }
                ref other => {
                    return Err(Error::UnsupportedJoint {
                        source_name: src.to_string(),
                        joint: uj.name.clone(),
                        kind: format!("{other:?}").to_lowercase(),
                    })
                }
            };
            stack.push((child, via));
        }
    }
    if visited != robot.links.len() {
        let reached: std::collections::HashSet<&str> = frames.iter().map(|f| f.name.as_str()).collect();
        let cut: Vec<String> = robot
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|n| !reached.contains(n))
            .map(|n| format!("'{n}'"))
            .collect();
        return Err(Error::model(
            src,
            format!("links {} are not connected to the root link: their joints form a kinematic loop", cut.join(", ")),
        ));
    }

    let end_effector = match &ext.end_effector {
        Some(name) => FrameId(
            frames
                .iter()
                .position(|f| &f.name == name)
                .ok_or_else(|| Error::model(src, format!("<exorehab end_effector='{name}'>: no such link")))?,
        ),
        None => default_end_effector(&joints, &frames),
    };
    for name in ext.drives.keys() {
        if !joints.iter().any(|j| &j.name == name) {
            return Err(Error::model(src, format!("<exorehab><drive joint='{name}'>: no such revolute joint")));
        }
    }
    Model::assemble(src, robot.name.clone(), joints, frames, end_effector, Vector3::from(STANDARD_GRAVITY))
}

/// The end effector when the file names none: the last frame (file order)
/// of the deepest moving joint — the tip of the longest chain. The last
/// frame of the file alone is not enough: files such as UR5's end with a
/// `world` link fixed to the base, whose pose never moves.
fn default_end_effector(joints: &[Joint], frames: &[Frame]) -> FrameId {
    // Joints are in depth-first order: a parent's depth is known before its children's.
    let mut depths = Vec::with_capacity(joints.len());
    for j in joints {
        depths.push(j.parent.map_or(1, |p: usize| depths[p] + 1));
    }
    let depth = |f: &Frame| f.joint.map_or(0, |j| depths[j]);
    let deepest = frames.iter().map(depth).max().unwrap_or(0);
    FrameId(frames.iter().rposition(|f| depth(f) == deepest).unwrap_or(frames.len() - 1))
}

fn pose(p: &urdf_rs::Pose) -> SE3 {
    SE3::from_xyz_rpy(p.xyz.0, p.rpy.0)
}

/// Most links (frames) loaded: 10× the largest published humanoid with its
/// sensor frames; loading is linear in the count, the cap bounds its memory.
pub const MAX_LINKS: usize = 100_000;

/// Deepest element nesting accepted. URDF needs 4 levels
/// (robot/link/inertial/origin); the limit keeps a hostile file from
/// exhausting the stack of the URDF parser.
const MAX_DEPTH: usize = 64;

/// Numeric attributes of the standard elements, checked here so that a bad
/// value is reported with its element, owner and attribute.
const NUMERIC: &[(&str, &[&str], usize)] = &[
    ("origin", &["xyz", "rpy"], 3),
    ("axis", &["xyz"], 3),
    ("mass", &["value"], 1),
    ("inertia", &["ixx", "ixy", "ixz", "iyy", "iyz", "izz"], 1),
    ("limit", &["lower", "upper", "effort", "velocity"], 1),
    ("dynamics", &["damping", "friction"], 1),
];

/// Reject over-deep nesting and non-numeric values in the elements exorehab reads.
fn check_structure(root: &roxmltree::Node<'_, '_>, src: &str) -> Result<()> {
    let mut stack = vec![(*root, 1usize)];
    while let Some((node, depth)) = stack.pop() {
        if depth > MAX_DEPTH {
            return Err(Error::model(src, format!("elements are nested deeper than {MAX_DEPTH} levels")));
        }
        stack.extend(node.children().filter(|c| c.is_element()).map(|c| (c, depth + 1)));
    }
    for top in root.children().filter(|n| n.is_element()) {
        let kind = top.tag_name().name();
        if kind != "link" && kind != "joint" {
            continue;
        }
        let owner = top.attribute("name").unwrap_or("?");
        for el in top.descendants().filter(|n| n.is_element()) {
            let tag = el.tag_name().name();
            let Some((_, attrs, count)) = NUMERIC.iter().find(|(t, _, _)| *t == tag) else { continue };
            for &attr in attrs.iter() {
                let Some(value) = el.attribute(attr) else { continue };
                let parts: Vec<&str> = value.split_whitespace().collect();
                let ok = parts.len() == *count && parts.iter().all(|p| p.parse::<f64>().is_ok());
                if !ok {
                    let expect = if *count == 1 { "a number".to_string() } else { format!("{count} numbers") };
                    return Err(Error::model(
                        src,
                        format!("{kind} '{owner}': <{tag} {attr}=\"{value}\"> must be {expect}"),
                    ));
                }
            }
        }
    }
    Ok(())
}

/// The link's inertial in link-frame axes (URDF writes the tensor in the
/// rotated `<inertial><origin>` frame).
fn link_inertial(l: &urdf_rs::Link) -> LinkInertial {
    let i = &l.inertial.inertia;
    let o = pose(&l.inertial.origin);
    let tensor = Matrix3::new(i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz);
    LinkInertial { mass: l.inertial.mass.value, com: o.trans, inertia: o.rot * tensor * o.rot.transpose() }
}

#[derive(Default)]
struct Extension {
    end_effector: Option<String>,
    drives: HashMap<String, DriveExt>,
}

#[derive(Default, Clone, Copy)]
struct DriveExt {
    gear_ratio: Option<f64>,
    armature: Option<f64>,
    stribeck_torque: Option<f64>,
    stribeck_velocity: Option<f64>,
}

impl Extension {
    fn parse(root: &roxmltree::Node<'_, '_>, src: &str) -> Result<Extension> {
        let mut ext = Extension::default();
        for node in root.children().filter(|n| n.is_element() && n.tag_name().name() == "exorehab") {
            if let Some(ee) = node.attribute("end_effector") {
                if let Some(first) = ext.end_effector.replace(ee.to_string()) {
                    return Err(Error::model(
                        src,
                        format!("two <exorehab end_effector=...> attributes ('{first}' and '{ee}'); give one"),
                    ));
                }
            }
            for d in node.children().filter(|n| n.is_element()) {
                if d.tag_name().name() != "drive" {
                    return Err(Error::model(src, format!("<exorehab>: unknown element <{}>", d.tag_name().name())));
                }
                let joint = d
                    .attribute("joint")
                    .ok_or_else(|| Error::model(src, "<exorehab><drive>: missing attribute 'joint'"))?
                    .to_string();
                let num = |attr: &str| -> Result<Option<f64>> {
                    match d.attribute(attr) {
                        None => Ok(None),
                        Some(s) => s.trim().parse::<f64>().map(Some).map_err(|_| {
                            Error::model(
                                src,
                                format!("<exorehab><drive joint='{joint}'>: {attr}='{s}' is not a number"),
                            )
                        }),
                    }
                };
                for a in d.attributes() {
                    if !["joint", "gear_ratio", "armature", "stribeck_torque", "stribeck_velocity"].contains(&a.name())
                    {
                        return Err(Error::model(
                            src,
                            format!("<exorehab><drive joint='{joint}'>: unknown attribute '{}'", a.name()),
                        ));
                    }
                }
                let de = DriveExt {
                    gear_ratio: num("gear_ratio")?,
                    armature: num("armature")?,
                    stribeck_torque: num("stribeck_torque")?,
                    stribeck_velocity: num("stribeck_velocity")?,
                };
                if ext.drives.insert(joint.clone(), de).is_some() {
                    return Err(Error::model(src, format!("<exorehab>: two <drive> elements for joint '{joint}'")));
                }
            }
        }
        Ok(ext)
    }
}

/// Build the exorehab joint for URDF joint `uj`.
fn make_joint(
    uj: &urdf_rs::Joint,
    has_limit: bool,
    ext: Option<DriveExt>,
    parent: Option<usize>,
    placement: SE3,
    src: &str,
) -> Result<Joint> {
    let axis = Vector3::from(uj.axis.xyz.0);
    let n = axis.norm();
    if !n.is_finite() || n < 1e-12 {
        return Err(Error::model(
            src,
            format!("joint '{}': axis {:?} is not a valid direction", uj.name, uj.axis.xyz.0),
        ));
    }
    let continuous = uj.joint_type == urdf_rs::JointType::Continuous;
    let mut limits = JointLimits::default();
    if continuous {
        if has_limit {
            limits.effort = uj.limit.effort;
            limits.velocity = uj.limit.velocity;
        }
    } else {
        if !has_limit {
            return Err(Error::model(src, format!("joint '{}': a revolute joint needs a <limit> element", uj.name)));
        }
        limits = JointLimits {
            lower: uj.limit.lower,
            upper: uj.limit.upper,
            velocity: uj.limit.velocity,
            effort: uj.limit.effort,
        };
    }
    if limits.velocity == 0.0 {
        // URDF files often write velocity="0" for "not specified".
        limits.velocity = f64::INFINITY;
    }
    let mut friction = Friction::default();
    if let Some(d) = &uj.dynamics {
        friction.coulomb = d.friction;
        friction.viscous = d.damping;
    }
    friction.stribeck_torque = friction.coulomb;
    let mut drive = Drive { friction, ..Drive::default() };
    if let Some(e) = ext {
        drive.gear_ratio = e.gear_ratio.unwrap_or(1.0);
        drive.armature = e.armature.unwrap_or(0.0);
        drive.friction.stribeck_torque = e.stribeck_torque.unwrap_or(drive.friction.coulomb);
        drive.friction.stribeck_velocity = e.stribeck_velocity.unwrap_or(drive.friction.stribeck_velocity);
    }
    Ok(Joint {
        name: uj.name.clone(),
        parent,
        placement,
        axis: axis / n,
        limits,
        drive,
        body: Inertia::zero(),
        support: Vec::new(),
    })
}
