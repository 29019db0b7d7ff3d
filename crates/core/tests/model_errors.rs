//! Malformed or physically invalid model descriptions (URDF text and files,
//! modified-DH tables) are rejected with an [`Error`] of the model kind
//! (`Error::Model`, or `Error::UnsupportedJoint` for a joint type the core
//! does not model) whose message names the source, the element and the
//! offending value. The Python suite (tests/test_robustness.py) keeps only a
//! few cases that check these errors reach Python as `exorehab.ModelError`,
//! plus the errors that the bindings raise themselves (DH dict keys and types).

use exorehab_core::*;
use nalgebra::{Matrix3, Vector3};

// --------------------------------------------------------------------------
// Helpers
// --------------------------------------------------------------------------

/// The source name of the URDF strings below.
const SRC: &str = "case.urdf";

const LIMIT: &str = r#"<limit lower="-1" upper="1" effort="10" velocity="2"/>"#;
const AXIS: &str = r#"<axis xyz="0 0 1"/>"#;

/// `<inertial>` of the link 'forearm'; the values are written as given.
#[derive(Clone, Copy)]
struct Inertial<'a> {
    mass: &'a str,
    ixx: &'a str,
    iyy: &'a str,
    izz: &'a str,
    ixy: &'a str,
    ixz: &'a str,
    iyz: &'a str,
    origin: &'a str,
}

const INERTIAL: Inertial<'static> =
    Inertial { mass: "1.0", ixx: "0.1", iyy: "0.1", izz: "0.1", ixy: "0.0", ixz: "0.0", iyz: "0.0", origin: "" };

impl Inertial<'_> {
    fn xml(&self) -> String {
        let Inertial { mass, ixx, iyy, izz, ixy, ixz, iyz, origin } = self;
        format!(
            r#"<inertial>{origin}<mass value="{mass}"/><inertia ixx="{ixx}" ixy="{ixy}" ixz="{ixz}" iyy="{iyy}" iyz="{iyz}" izz="{izz}"/></inertial>"#
        )
    }
}

/// A robot 'arm': link 'base' -- joint 'elbow' (`joint_type`) --> link
/// 'forearm', then `extra`. `link_body: None` gives the default inertial.
#[derive(Clone, Copy)]
struct Arm<'a> {
    joint_type: &'a str,
    axis: &'a str,
    joint_body: &'a str,
    link_body: Option<&'a str>,
    extra: &'a str,
}

const ARM: Arm<'static> = Arm { joint_type: "revolute", axis: AXIS, joint_body: LIMIT, link_body: None, extra: "" };

impl Arm<'_> {
    fn urdf(&self) -> String {
        let Arm { joint_type, axis, joint_body, link_body, extra } = self;
        let link_body = link_body.map_or_else(|| INERTIAL.xml(), str::to_string);
        format!(
            r#"<robot name="arm"><link name="base"/><joint name="elbow" type="{joint_type}"><parent link="base"/><child link="forearm"/>{axis}{joint_body}</joint><link name="forearm">{link_body}</link>{extra}</robot>"#
        )
    }
}

fn with_link(link_body: &str) -> String {
    Arm { link_body: Some(link_body), ..ARM }.urdf()
}

fn with_joint_body(joint_body: &str) -> String {
    Arm { joint_body, ..ARM }.urdf()
}

fn with_extra(extra: &str) -> String {
    Arm { extra, ..ARM }.urdf()
}

/// `result` must be a model-kind error from `source` whose message contains
/// every needle; returns the message.
fn expect_model_error(result: Result<Model>, source: &str, needles: &[&str]) -> String {
    let e = match result {
        Ok(m) => panic!("the invalid description was accepted (model '{}', {} dof)", m.name, m.dof()),
        Err(e) => e,
    };
    let msg = e.to_string();
    match &e {
        Error::Model { source_name, .. } | Error::UnsupportedJoint { source_name, .. } => {
            assert_eq!(source_name, source, "wrong source in {msg:?}")
        }
        other => panic!("not a model error: {other:?}"),
    }
    assert!(msg.starts_with(&format!("{source}: ")), "message does not start with the source: {msg:?}");
    for n in needles {
        assert!(msg.contains(n), "message does not contain {n:?}: {msg:?}");
    }
    msg
}

/// Parse URDF `text` from [`SRC`]; it must fail naming every needle.
fn urdf_error(text: &str, needles: &[&str]) -> String {
    expect_model_error(model_from_urdf_str(text, SRC), SRC, needles)
}

/// A fresh path under Cargo's scratch directory for this test target.
fn scratch_path(name: &str) -> String {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("model_errors");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name).to_string_lossy().into_owned()
}

/// Write `bytes` to a fresh file `name`; returns its path.
fn scratch_file(name: &str, bytes: &[u8]) -> String {
    let path = scratch_path(name);
    std::fs::write(&path, bytes).unwrap();
    path
}

const TABLE: &str = "test_table";
const TABLE_SRC: &str = "DH table 'test_table'";

/// The DH row of the Python tests: joint 'shoulder' moving link 'upper_arm'.
fn dh_row() -> DhRow {
    DhRow {
        joint: "shoulder".into(),
        link: "upper_arm".into(),
        alpha: 0.0,
        a: 0.1,
        d: 0.0,
        theta_offset: 0.0,
        inertial: LinkInertial {
            mass: 1.0,
            com: Vector3::new(0.05, 0.0, 0.0),
            inertia: Matrix3::from_diagonal_element(0.01),
        },
        limits: JointLimits { lower: -1.0, upper: 1.0, velocity: 2.0, effort: 10.0 },
        drive: Drive::default(),
    }
}

fn dh(rows: &[DhRow]) -> Result<Model> {
    model_from_dh(TABLE, "base", None, rows, None)
}

fn dh_error(rows: &[DhRow], needles: &[&str]) -> String {
    expect_model_error(dh(rows), TABLE_SRC, needles)
}

// --------------------------------------------------------------------------
// Baselines: the descriptions the error cases below are variations of load
// --------------------------------------------------------------------------

#[test]
fn baseline_urdf_and_dh_table_load() {
    let m = model_from_urdf_str(&ARM.urdf(), SRC).unwrap();
    assert_eq!(m.joint_names(), ["elbow"]);
    let m = dh(&[dh_row(), DhRow { joint: "elbow".into(), link: "forearm".into(), ..dh_row() }]).unwrap();
    assert_eq!(m.joint_names(), ["shoulder", "elbow"]);
}

// --------------------------------------------------------------------------
// URDF files
// --------------------------------------------------------------------------

#[test]
fn missing_file_is_a_model_error_naming_the_path() {
    let path = scratch_path("does_not_exist.urdf");
    let _ = std::fs::remove_file(&path);
    expect_model_error(model_from_urdf_file(&path), &path, &["does_not_exist.urdf", "cannot read"]);
}

#[test]
fn malformed_file_names_the_file() {
    let path = scratch_file("broken_robot.urdf", b"<robot name='x'><link name='a'>");
    expect_model_error(model_from_urdf_file(&path), &path, &["broken_robot.urdf", "XML"]);
}

#[test]
fn file_that_is_not_utf8_names_the_file() {
    let path = scratch_file("latin1_robot.urdf", b"<robot name=\"\xe9\xff\"><link name=\"a\"/></robot>");
    expect_model_error(model_from_urdf_file(&path), &path, &["latin1_robot.urdf"]);
}

#[test]
fn path_that_is_a_directory_names_the_path() {
    let path = scratch_path("a_directory.urdf");
    std::fs::create_dir_all(&path).unwrap();
    expect_model_error(model_from_urdf_file(&path), &path, &["a_directory.urdf"]);
}

// --------------------------------------------------------------------------
// XML and document structure
// --------------------------------------------------------------------------

#[test]
fn text_that_is_not_xml_is_rejected() {
    for text in ["hello", "", "   ", "<robot", "<robot></robt>", r#"<?xml version="1.0"?>"#, "a\0b"] {
        let r = model_from_urdf_str(text, "garbage.urdf");
        expect_model_error(r, "garbage.urdf", &["XML"]);
    }
}

#[test]
fn dtd_is_rejected() {
    let text = r#"<!DOCTYPE robot [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;">]><robot name="&b;"/>"#;
    urdf_error(text, &["DTD"]);
}

#[test]
fn deeply_nested_xml_is_rejected_without_overflowing_the_stack() {
    // 50 000 nested unknown elements: a model error (or acceptance), never a stack overflow.
    let depth = 50_000;
    let nest = format!("{}{}", "<x>".repeat(depth), "</x>".repeat(depth));
    let cases = [
        ("inside_link", format!(r#"<robot name="r"><link name="a">{nest}</link></robot>"#)),
        ("inside_robot", format!(r#"<robot name="r"><link name="a"/>{nest}</robot>"#)),
    ];
    for (where_, text) in cases {
        let r = model_from_urdf_str(&text, "deep.urdf");
        if r.is_err() {
            let msg = expect_model_error(r, "deep.urdf", &[]);
            println!("{where_}: {msg}");
        }
    }
}

#[test]
fn root_element_must_be_robot() {
    urdf_error(r#"<model name="r"><link name="a"/></model>"#, &["<model>", "<robot>"]);
}

#[test]
fn robot_without_links_is_rejected() {
    urdf_error(r#"<robot name="r"/>"#, &["no link"]);
}

#[test]
fn robot_without_revolute_joint_is_rejected() {
    let text = r#"<robot name="r"><link name="base"/><joint name="weld" type="fixed"><parent link="base"/><child link="tip"/></joint><link name="tip"/></robot>"#;
    urdf_error(text, &["no revolute joint"]);
}

#[test]
fn missing_required_attribute_is_named() {
    urdf_error(&ARM.urdf().replace(r#" type="revolute""#, ""), &["type"]);
    urdf_error(&with_joint_body(r#"<limit lower="-1" upper="1" effort="1"/>"#), &["velocity"]);
}

// --------------------------------------------------------------------------
// Links, joints and the kinematic tree
// --------------------------------------------------------------------------

#[test]
fn undeclared_parent_link_is_named() {
    // 'forearm' already has a parent; the undeclared parent must still be what is reported.
    let text =
        with_extra(r#"<joint name="wrist" type="fixed"><parent link="ghost_link"/><child link="forearm"/></joint>"#);
    urdf_error(&text, &["wrist", "ghost_link"]);
}

#[test]
fn undeclared_child_link_is_named() {
    let text =
        with_extra(r#"<joint name="wrist" type="fixed"><parent link="forearm"/><child link="ghost_link"/></joint>"#);
    urdf_error(&text, &["wrist", "ghost_link", "not declared"]);
}

#[test]
fn duplicate_link_names_are_rejected() {
    urdf_error(&with_extra(r#"<link name="forearm"/>"#), &["duplicate link", "forearm"]);
}

#[test]
fn duplicate_joint_names_are_rejected() {
    let text = with_extra(
        r#"<joint name="elbow" type="fixed"><parent link="forearm"/><child link="hand"/></joint><link name="hand"/>"#,
    );
    urdf_error(&text, &["duplicate joint", "elbow"]);
}

#[test]
fn link_that_is_the_child_of_two_joints_names_both() {
    let text =
        with_extra(r#"<joint name="second_parent" type="fixed"><parent link="base"/><child link="forearm"/></joint>"#);
    urdf_error(&text, &["'forearm'", "'elbow'", "'second_parent'"]);
}

#[test]
fn cycle_without_root_is_a_named_loop() {
    let text = r#"<robot name="r"><link name="upper_arm"/><link name="forearm"/><joint name="elbow" type="continuous"><parent link="upper_arm"/><child link="forearm"/></joint><joint name="closing" type="fixed"><parent link="forearm"/><child link="upper_arm"/></joint></robot>"#;
    let msg = urdf_error(text, &["loop"]);
    let names = ["'upper_arm'", "'forearm'", "'elbow'", "'closing'"];
    assert!(names.iter().any(|n| msg.contains(n)), "the loop's links/joints are not named: {msg:?}");
}

#[test]
fn detached_cycle_is_a_named_loop() {
    let text = with_extra(
        r#"<link name="ring_a"/><link name="ring_b"/><joint name="ring_1" type="fixed"><parent link="ring_a"/><child link="ring_b"/></joint><joint name="ring_2" type="fixed"><parent link="ring_b"/><child link="ring_a"/></joint>"#,
    );
    let msg = urdf_error(&text, &["loop"]);
    let names = ["ring_a", "ring_b", "ring_1", "ring_2"];
    assert!(names.iter().any(|n| msg.contains(n)), "the links not connected to the root are not named: {msg:?}");
}

#[test]
fn several_root_links_are_named() {
    urdf_error(&with_extra(r#"<link name="orphan"/>"#), &["several root links", "base", "orphan"]);
}

#[test]
fn unsupported_joint_types_are_named() {
    for kind in ["prismatic", "floating", "planar", "spherical"] {
        let r = model_from_urdf_str(&Arm { joint_type: kind, ..ARM }.urdf(), SRC);
        let e = r.as_ref().err().cloned();
        expect_model_error(r, SRC, &["unsupported joint type", "'elbow'", kind]);
        assert!(
            matches!(&e, Some(Error::UnsupportedJoint { joint, kind: k, .. }) if joint == "elbow" && k == kind),
            "{kind}: {e:?}"
        );
    }
}

#[test]
fn unknown_joint_type_is_named() {
    urdf_error(&Arm { joint_type: "telescopic", ..ARM }.urdf(), &["telescopic"]);
}

// --------------------------------------------------------------------------
// Joint limits, friction, axis and origin
// --------------------------------------------------------------------------

#[test]
fn revolute_joint_without_limit_is_rejected() {
    urdf_error(&with_joint_body(""), &["'elbow'", "<limit>"]);
}

#[test]
fn lower_limit_above_upper_is_rejected() {
    urdf_error(
        &with_joint_body(r#"<limit lower="2" upper="1" effort="1" velocity="1"/>"#),
        &["'elbow'", "lower 2", "1"],
    );
}

#[test]
fn nan_limit_is_rejected() {
    urdf_error(&with_joint_body(r#"<limit lower="nan" upper="1" effort="1" velocity="1"/>"#), &["'elbow'", "NaN"]);
}

#[test]
fn negative_velocity_limit_is_rejected() {
    let text = with_joint_body(r#"<limit lower="-1" upper="1" effort="1" velocity="-3"/>"#);
    urdf_error(&text, &["'elbow'", "velocity", "-3"]);
}

#[test]
fn negative_effort_limit_is_rejected() {
    let text = with_joint_body(r#"<limit lower="-1" upper="1" effort="-4" velocity="1"/>"#);
    urdf_error(&text, &["'elbow'", "effort", "-4"]);
}

#[test]
fn negative_friction_is_rejected() {
    let body = format!(r#"{LIMIT}<dynamics friction="-0.5" damping="0"/>"#);
    urdf_error(&with_joint_body(&body), &["'elbow'", "coulomb", "-0.5"]);
}

#[test]
fn zero_axis_is_rejected() {
    let body = format!(r#"{LIMIT}<axis xyz="0 0 0"/>"#);
    urdf_error(&Arm { axis: "", joint_body: &body, ..ARM }.urdf(), &["'elbow'", "axis"]);
}

#[test]
fn nan_axis_is_rejected() {
    let body = format!(r#"{LIMIT}<axis xyz="nan 0 1"/>"#);
    urdf_error(&Arm { axis: "", joint_body: &body, ..ARM }.urdf(), &["'elbow'", "axis"]);
}

#[test]
fn non_finite_joint_origin_is_rejected() {
    for attr in ["xyz", "rpy"] {
        let body = format!(r#"{LIMIT}<origin {attr}="0 nan 0"/>"#);
        urdf_error(&with_joint_body(&body), &["'elbow'", "origin"]);
    }
}

// --------------------------------------------------------------------------
// Attribute values
// --------------------------------------------------------------------------

#[test]
fn vector_of_wrong_length_names_the_value() {
    let joint_origin = with_joint_body(&format!(r#"{LIMIT}<origin xyz="1 0"/>"#));
    urdf_error(&joint_origin, &["1 0"]);
    let body = format!(r#"{LIMIT}<axis xyz="1 2 3 4"/>"#);
    urdf_error(&Arm { axis: "", joint_body: &body, ..ARM }.urdf(), &["1 2 3 4"]);
    let inertial_origin = Inertial { origin: r#"<origin xyz="a b c"/>"#, ..INERTIAL }.xml();
    urdf_error(&with_link(&inertial_origin), &["a b c"]);
}

#[test]
fn non_numeric_scalar_attribute_names_the_attribute_or_value() {
    let v = "bogus7";
    let cases = [
        ("value", with_link(&Inertial { mass: v, ..INERTIAL }.xml())),
        ("ixx", with_link(&Inertial { ixx: v, ..INERTIAL }.xml())),
        ("lower", with_joint_body(&format!(r#"<limit lower="{v}" upper="1" effort="1" velocity="1"/>"#))),
        ("effort", with_joint_body(&format!(r#"<limit lower="-1" upper="1" effort="{v}" velocity="1"/>"#))),
        ("damping", with_joint_body(&format!(r#"{LIMIT}<dynamics friction="0" damping="{v}"/>"#))),
    ];
    for (field, text) in cases {
        let msg = urdf_error(&text, &[]);
        assert!(
            msg.contains(v) || msg.contains(&format!("'{field}'")) || msg.contains(&format!("`{field}`")),
            "{field}: neither value nor field named: {msg:?}"
        );
    }
}

// --------------------------------------------------------------------------
// Link inertials
// --------------------------------------------------------------------------

#[test]
fn negative_mass_is_rejected() {
    urdf_error(&with_link(&Inertial { mass: "-2.5", ..INERTIAL }.xml()), &["'forearm'", "mass", "-2.5"]);
}

#[test]
fn non_finite_mass_is_rejected() {
    for mass in ["nan", "inf"] {
        urdf_error(&with_link(&Inertial { mass, ..INERTIAL }.xml()), &["'forearm'", "mass"]);
    }
}

#[test]
fn zero_mass_with_nonzero_inertia_is_rejected() {
    urdf_error(&with_link(&Inertial { mass: "0.0", ..INERTIAL }.xml()), &["'forearm'", "mass 0", "inertia"]);
}

#[test]
fn inertia_that_is_not_positive_definite_is_rejected() {
    let diagonal = Inertial { ixx: "-1.0", iyy: "1.0", izz: "1.0", ..INERTIAL };
    urdf_error(&with_link(&diagonal.xml()), &["'forearm'", "positive definite"]);
    let off_diagonal = Inertial { ixx: "1.0", iyy: "1.0", izz: "1.0", ixy: "2.0", ..INERTIAL };
    urdf_error(&with_link(&off_diagonal.xml()), &["'forearm'", "positive definite"]);
}

#[test]
fn inertia_violating_the_triangle_inequality_is_rejected() {
    let i = Inertial { ixx: "1.0", iyy: "1.0", izz: "5.0", ..INERTIAL };
    urdf_error(&with_link(&i.xml()), &["'forearm'", "triangle inequality"]);
}

#[test]
fn non_finite_inertia_is_rejected() {
    urdf_error(&with_link(&Inertial { ixx: "nan", ..INERTIAL }.xml()), &["'forearm'", "inertia", "finite"]);
}

#[test]
fn non_finite_inertial_origin_is_rejected() {
    let i = Inertial { origin: r#"<origin xyz="0 inf 0"/>"#, ..INERTIAL };
    urdf_error(&with_link(&i.xml()), &["'forearm'", "finite"]);
}

// --------------------------------------------------------------------------
// The <exorehab> extension
// --------------------------------------------------------------------------

#[test]
fn drive_gear_ratio_that_is_not_a_number_is_named() {
    let text = with_extra(r#"<exorehab><drive joint="elbow" gear_ratio="abc"/></exorehab>"#);
    urdf_error(&text, &["'elbow'", "gear_ratio", "'abc'", "not a number"]);
}

#[test]
fn drive_gear_ratio_must_be_finite_and_positive() {
    for value in ["0", "-3", "nan", "inf"] {
        let text = with_extra(&format!(r#"<exorehab><drive joint="elbow" gear_ratio="{value}"/></exorehab>"#));
        urdf_error(&text, &["'elbow'", "gear_ratio"]);
    }
}

#[test]
fn drive_for_missing_joint_is_named() {
    let text = with_extra(r#"<exorehab><drive joint="no_such_joint" gear_ratio="2"/></exorehab>"#);
    urdf_error(&text, &["no_such_joint", "no such"]);
}

#[test]
fn drive_for_fixed_joint_is_named() {
    let text = with_extra(
        r#"<joint name="weld" type="fixed"><parent link="forearm"/><child link="hand"/></joint><link name="hand"/><exorehab><drive joint="weld" gear_ratio="2"/></exorehab>"#,
    );
    urdf_error(&text, &["weld"]);
}

#[test]
fn drive_unknown_attribute_element_missing_joint_and_duplicate_are_named() {
    urdf_error(&with_extra(r#"<exorehab><drive joint="elbow" torque="1"/></exorehab>"#), &["elbow", "torque"]);
    urdf_error(&with_extra(r#"<exorehab><motor joint="elbow"/></exorehab>"#), &["<motor>"]);
    urdf_error(&with_extra(r#"<exorehab><drive gear_ratio="1"/></exorehab>"#), &["joint"]);
    let twice = with_extra(r#"<exorehab><drive joint="elbow"/><drive joint="elbow"/></exorehab>"#);
    urdf_error(&twice, &["two <drive>", "elbow"]);
}

#[test]
fn unknown_end_effector_is_named() {
    urdf_error(&with_extra(r#"<exorehab end_effector="no_such_link"/>"#), &["no_such_link"]);
}

// --------------------------------------------------------------------------
// Modified-DH tables
// --------------------------------------------------------------------------

#[test]
fn dh_empty_table_is_rejected() {
    dh_error(&[], &["test_table", "no row"]);
}

#[test]
fn dh_non_finite_geometry_names_row_and_field() {
    for value in [f64::NAN, f64::INFINITY] {
        let cases = [
            ("alpha", DhRow { alpha: value, ..dh_row() }),
            ("a", DhRow { a: value, ..dh_row() }),
            ("d", DhRow { d: value, ..dh_row() }),
            ("theta_offset", DhRow { theta_offset: value, ..dh_row() }),
        ];
        for (field, row) in cases {
            dh_error(&[row], &["test_table", "row 1", field, "finite"]);
        }
    }
}

#[test]
fn dh_invalid_inertia_names_the_link() {
    let cases = [
        (Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 5.0), "triangle inequality"),
        (Matrix3::new(-1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0), "positive definite"),
        (Matrix3::new(1.0, 0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0), "not symmetric"),
        (Matrix3::new(1.0, 0.0, 0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0, 1.0), "finite"),
    ];
    for (inertia, needle) in cases {
        let mut row = dh_row();
        row.inertial.inertia = inertia;
        dh_error(&[row], &["test_table", "'upper_arm'", needle]);
    }
}

#[test]
fn dh_zero_mass_with_inertia_and_negative_mass_are_rejected() {
    for (mass, needle) in [(0.0, "mass 0"), (-1.0, "mass -1")] {
        let mut row = dh_row();
        row.inertial.mass = mass;
        dh_error(&[row], &["'upper_arm'", needle]);
    }
}

#[test]
fn dh_invalid_limits_and_drive_name_the_joint() {
    let mut swapped = dh_row();
    (swapped.limits.lower, swapped.limits.upper) = (2.0, 1.0);
    dh_error(&[swapped], &["'shoulder'", "lower 2"]);
    let mut velocity = dh_row();
    velocity.limits.velocity = -1.0;
    dh_error(&[velocity], &["'shoulder'", "velocity"]);
    let mut gear = dh_row();
    gear.drive.gear_ratio = 0.0;
    dh_error(&[gear], &["'shoulder'", "gear_ratio"]);
    // The bindings default stribeck_torque to coulomb, as here.
    let mut coulomb = dh_row();
    (coulomb.drive.friction.coulomb, coulomb.drive.friction.stribeck_torque) = (-1.0, -1.0);
    dh_error(&[coulomb], &["'shoulder'", "coulomb"]);
    let mut stribeck = dh_row();
    stribeck.drive.friction.stribeck_velocity = 0.0;
    dh_error(&[stribeck], &["'shoulder'", "stribeck_velocity"]);
}

#[test]
fn dh_duplicate_names_are_rejected() {
    dh_error(&[dh_row(), DhRow { link: "forearm".into(), ..dh_row() }], &["duplicate joint", "shoulder"]);
    dh_error(&[dh_row(), DhRow { joint: "elbow".into(), ..dh_row() }], &["duplicate link", "upper_arm"]);
    let base_named_like_a_link = model_from_dh(TABLE, "upper_arm", None, &[dh_row()], None);
    expect_model_error(base_named_like_a_link, TABLE_SRC, &["duplicate link", "upper_arm"]);
}

// --------------------------------------------------------------------------
// Descriptions that used to load but must not (issue 15, item 16), size caps
// and file kinds (items 10 and 19)
// --------------------------------------------------------------------------

#[test]
fn two_end_effector_attributes_are_rejected() {
    let two = with_extra(r#"<exorehab end_effector="forearm"/><exorehab end_effector="base"/>"#);
    urdf_error(&two, &["two <exorehab end_effector", "'forearm'", "'base'"]);
}

#[test]
fn zero_effort_is_rejected_not_silently_passive() {
    let zero = with_joint_body(r#"<limit lower="-1" upper="1" effort="0" velocity="2"/>"#);
    urdf_error(&zero, &["joint 'elbow'", "effort limit 0", "> 0"]);
    let mut row = dh_row();
    row.limits.effort = 0.0;
    dh_error(&[row], &["'shoulder'", "effort limit 0"]);
}

#[test]
fn empty_names_are_rejected() {
    let link = r#"<robot name="arm"><link name=""/><joint name="elbow" type="revolute"><parent link=""/><child link="forearm"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="2"/></joint><link name="forearm"/></robot>"#;
    urdf_error(link, &["link has an empty name"]);
    let joint = ARM.urdf().replace(r#"joint name="elbow""#, r#"joint name=" ""#);
    urdf_error(&joint, &["joint has an empty name"]);
    dh_error(&[DhRow { joint: "".into(), ..dh_row() }], &["joint has an empty name"]);
}

#[test]
fn huge_offsets_and_masses_are_rejected_before_the_dynamics() {
    let origin = with_joint_body(&format!(r#"<origin xyz="1e308 0 0"/>{LIMIT}"#));
    urdf_error(&origin, &["joint 'elbow'", "origin xyz", "1000 m"]);
    let com = with_link(
        r#"<inertial><origin xyz="0 0 5e3"/><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>"#,
    );
    urdf_error(&com, &["link 'forearm'", "inertial origin", "1000 m"]);
    let mass = with_link(
        r#"<inertial><mass value="1e300"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>"#,
    );
    urdf_error(&mass, &["link 'forearm'", "mass 1e300", "100000 kg"]);
    let mut far = dh_row();
    far.a = 1e308;
    dh_error(&[far], &["'shoulder'", "origin"]);
}

#[test]
fn default_end_effector_is_the_deepest_chain_tip_not_a_trailing_root_frame() {
    // Like UR5's file: the last link declared is a `world` fixed to the base.
    let text = r#"<robot name="ur"><link name="base"/>
        <joint name="j1" type="revolute"><parent link="base"/><child link="upper"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="2"/></joint>
        <link name="upper"/>
        <joint name="j2" type="revolute"><parent link="upper"/><child link="fore"/><origin xyz="0 0 0.4"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="10" velocity="2"/></joint>
        <link name="fore"/>
        <joint name="tool" type="fixed"><parent link="fore"/><child link="tool0"/><origin xyz="0.3 0 0"/></joint>
        <link name="tool0"/>
        <joint name="world_joint" type="fixed"><parent link="base"/><child link="world"/></joint>
        <link name="world"/></robot>"#;
    let m = model_from_urdf_str(text, SRC).unwrap();
    assert_eq!(m.frames[m.end_effector.0].name, "tool0");
}

#[test]
fn link_and_joint_caps_are_enforced_with_the_count() {
    let mut text = String::from(r#"<robot name="big"><link name="l0"/>"#);
    for i in 1..=(MAX_DOF + 1) {
        text += &format!(
            r#"<link name="l{i}"/><joint name="j{i}" type="revolute"><parent link="l{}"/><child link="l{i}"/><axis xyz="0 0 1"/>{LIMIT}</joint>"#,
            i - 1
        );
    }
    text += "</robot>";
    urdf_error(&text, &[&format!("{} moving joints", MAX_DOF + 1), &format!("at most {MAX_DOF}")]);
    let rows: Vec<DhRow> =
        (0..=MAX_DOF).map(|i| DhRow { joint: format!("j{i}"), link: format!("l{i}"), ..dh_row() }).collect();
    dh_error(&rows, &[&format!("{} rows", MAX_DOF + 1)]);
}

#[test]
fn only_regular_files_under_the_cap_are_read() {
    expect_model_error(model_from_urdf_file("/dev/zero"), "/dev/zero", &["not a regular file"]);
    let dir = scratch_path("a_folder");
    std::fs::create_dir_all(&dir).unwrap();
    expect_model_error(model_from_urdf_file(&dir), &dir, &["not a regular file"]);
    // A sparse file one byte over the cap: refused from its length, never read.
    let big = scratch_path("big.urdf");
    let f = std::fs::File::create(&big).unwrap();
    f.set_len(MAX_URDF_BYTES + 1).unwrap();
    expect_model_error(model_from_urdf_file(&big), &big, &["bytes", "at most"]);
    std::fs::remove_file(&big).unwrap();
}

#[test]
fn a_fifo_is_refused_without_blocking() {
    let fifo = scratch_path("model.fifo");
    let _ = std::fs::remove_file(&fifo);
    let c = std::ffi::CString::new(fifo.clone()).unwrap();
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    expect_model_error(model_from_urdf_file(&fifo), &fifo, &["not a regular file"]);
    std::fs::remove_file(&fifo).unwrap();
}

#[test]
fn a_model_round_trips_through_bytes_bit_for_bit() {
    for name in multibody::robots::NAMES {
        let m = multibody::robots::by_name(name).unwrap();
        let back = Model::from_bytes(&m.to_bytes(), "bytes").unwrap();
        assert_eq!(back, m, "{name}");
    }
    let m = multibody::robots::by_name("pam4").unwrap();
    let bytes = m.to_bytes();
    expect_model_error(Model::from_bytes(&bytes[..bytes.len() / 2], "half"), "half", &["corrupt"]);
    expect_model_error(Model::from_bytes(b"not a model", "text"), "text", &["not a serialized exorehab model"]);
}
