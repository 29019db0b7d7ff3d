//! Where the reference comes from: trajectories and tasks (joint-space and
//! Cartesian), inverse kinematics (document 002's human-like IK, the
//! pseudo-inverse and DLS), and the active modes that turn the force at the
//! handle into the reference.

pub mod active;
pub mod ik;
pub mod memo;
pub mod trajectory;
