//! exorehab core: rigid-body model and dynamics of upper-limb exoskeletons,
//! in pure Rust. The design follows Pinocchio: an immutable [`Model`], a
//! reusable [`Data`] workspace, and algorithms as free functions over both;
//! after `Data::new` no algorithm allocates.
//!
//! ```
//! use exorehab_core::{robots, Data, rnea};
//! let model = robots::ets_marse();
//! let mut data = Data::new(&model);
//! let q = [0.0, 0.3, 0.0, 1.2, 0.0, 0.0, 0.0];
//! let tau = rnea(&model, &mut data, &q, &[0.0; 7], &[0.0; 7], &[]).unwrap();
//! assert_eq!(tau.len(), 7);
//! ```

// Tree algorithms walk several index-parallel arrays (joints, data, q) at once.
#![allow(clippy::needless_range_loop)]

pub mod active;
pub mod actuator;
pub mod bench;
pub mod control;
pub mod coriolis;
pub mod data;
pub mod dh;
pub mod dynamics;
pub mod error;
pub mod filters;
pub mod fuzzy;
pub mod human;
pub mod ik;
pub mod kinematics;
pub mod model;
pub mod patient;
pub mod plant;
pub mod regressor;
pub mod robots;
pub mod scenario;
pub mod sensors;
pub mod sim;
pub mod spatial;
pub mod trajectory;
pub mod urdf;

pub use actuator::PamMuscle;
pub use coriolis::coriolis_matrix;
pub use data::Data;
pub use dh::{dh_placement, model_from_dh, DhRow};
pub use dynamics::{aba, crba, gravity, kinetic_energy, nonlinear_effects, potential_energy, rnea};
pub use error::{Error, Result};
pub use kinematics::{
    fk, forward_kinematics, frame_jacobian, frame_jacobian_time_variation, frame_jdot_qdot, frame_placement,
    ExternalWrench,
};
pub use model::{Drive, Frame, FrameId, Friction, Joint, JointLimits, LinkInertial, Model};
pub use regressor::{joint_torque_regressor, slotine_li_regressor};
pub use spatial::{Force, Inertia, Motion, SE3};
pub use urdf::{model_from_urdf_file, model_from_urdf_str};
