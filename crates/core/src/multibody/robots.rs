//! The three exoskeletons of the source documents. The URDF files in
//! `models/` are compiled in, so these constructors work anywhere; each file
//! states its sources and every assumed value.

use crate::multibody::model::Model;
use crate::multibody::urdf::model_from_urdf_str;
use crate::world::actuator::PamMuscle;

/// URDF text of ETS-MARSE (`models/ets_marse.urdf`).
pub const ETS_MARSE_URDF: &str = include_str!("../../../../models/ets_marse.urdf");
/// URDF text of the NUAA 7-DOF exoskeleton (`models/nuaa7.urdf`).
pub const NUAA7_URDF: &str = include_str!("../../../../models/nuaa7.urdf");
/// URDF text of the 4-DOF pneumatic-muscle exoskeleton (`models/pam4.urdf`).
pub const PAM4_URDF: &str = include_str!("../../../../models/pam4.urdf");

fn load(text: &str, name: &str) -> Model {
    // The embedded files are checked by the test suite; failing here is a build defect.
    model_from_urdf_str(text, name).unwrap_or_else(|e| panic!("embedded model {name} is invalid: {e}"))
}

/// ETS-MARSE, 7 DOF (document 002).
pub fn ets_marse() -> Model {
    load(ETS_MARSE_URDF, "models/ets_marse.urdf")
}

/// NUAA 7-DOF exoskeleton (document 000), parameters assumed for a 1.75 m wearer.
pub fn nuaa7() -> Model {
    load(NUAA7_URDF, "models/nuaa7.urdf")
}

/// 4-DOF cable-driven pneumatic-muscle exoskeleton (document 001).
pub fn pam4() -> Model {
    load(PAM4_URDF, "models/pam4.urdf")
}

/// Joint pulley radii of `pam4` (document 001), m.
pub const PAM4_PULLEY_RADII: [f64; 4] = [0.06, 0.06, 0.06, 0.03];

/// The four muscles of `pam4`, joint order.
pub fn pam4_muscles() -> [PamMuscle; 4] {
    PAM4_PULLEY_RADII.map(PamMuscle::festo_mas20)
}

/// Names of the built-in robots.
pub const NAMES: [&str; 3] = ["ets_marse", "nuaa7", "pam4"];

/// A built-in robot by name.
pub fn by_name(name: &str) -> Option<Model> {
    match name {
        "ets_marse" => Some(ets_marse()),
        "nuaa7" => Some(nuaa7()),
        "pam4" => Some(pam4()),
        _ => None,
    }
}
