//! Rigid-body model and algorithms, after Pinocchio: an immutable [`Model`]
//! (URDF or modified DH), a reusable [`Data`] workspace, and algorithms as
//! free functions over both — kinematics, dynamics (RNEA, CRBA, ABA),
//! the Coriolis matrix, the joint-torque regressor — plus the three robots
//! of the source documents.

pub mod coriolis;
pub mod data;
pub mod dh;
pub mod dynamics;
pub mod export;
pub mod kinematics;
pub mod lanes;
pub mod model;
pub mod regressor;
pub mod robots;
pub mod spatial;
pub mod urdf;

pub use data::Data;
pub use model::Model;
