//! exorehab core: rigid-body model and dynamics of upper-limb exoskeletons,
//! in pure Rust. The design follows Pinocchio: an immutable [`Model`], a
//! reusable [`Data`] workspace, and algorithms as free functions over both;
//! after `Data::new` no algorithm allocates.
//!
//! ```
//! use exorehab_core::{multibody::robots, Data, rnea};
//! let model = robots::ets_marse();
//! let mut data = Data::new(&model);
//! let q = [0.0, 0.3, 0.0, 1.2, 0.0, 0.0, 0.0];
//! let tau = rnea(&model, &mut data, &q, &[0.0; 7], &[0.0; 7], &[]).unwrap();
//! assert_eq!(tau.len(), 7);
//! ```

#![warn(missing_docs)]
// Tree algorithms walk several index-parallel arrays (joints, data, q) at once.
#![allow(clippy::needless_range_loop)]

pub mod control;
pub mod error;
pub mod filters;
pub mod multibody;
pub mod perf;
pub mod reference;
pub mod runtime;
pub mod sim;
pub mod world;

pub use error::{Error, Result};
pub use multibody::coriolis::coriolis_matrix;
pub use multibody::data::Data;
pub use multibody::dh::{dh_placement, model_from_dh, DhRow};
pub use multibody::dynamics::{aba, crba, gravity, kinetic_energy, nonlinear_effects, potential_energy, rnea};
pub use multibody::kinematics::{
    fk, forward_kinematics, frame_jacobian, frame_jacobian_time_variation, frame_jdot_qdot, frame_placement,
    ExternalWrench,
};
pub use multibody::model::{
    Drive, Frame, FrameId, Friction, Joint, JointLimits, LinkInertial, Model, MAX_DOF, MAX_LENGTH_M, MAX_MASS_KG,
};
pub use multibody::regressor::{joint_torque_regressor, slotine_li_products, slotine_li_regressor};
pub use multibody::spatial::{Force, Inertia, Motion, SE3};
pub use multibody::urdf::{model_from_urdf_file, model_from_urdf_str, read_model_file, MAX_LINKS, MAX_URDF_BYTES};
pub use world::actuator::PamMuscle;
