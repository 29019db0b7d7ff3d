//! The per-sample control loop and the batch trial built on it.
//!
//! [`ControlLoop`] is what runs on a patient: one control sample split into
//! named stages, after MuJoCo's `mj_step1` / `mj_step2` — `step1` = sense
//! (take the measurements), interact (an active mode reads the force at the
//! handle), reference (the task's or the active mode's); `step2` = control
//! (the controller's law), actuate (joint torque → the actuators' own input),
//! limit (clamp to what the actuators accept; the safety supervisor's place).
//! It knows nothing of where measurements come from or where the command
//! goes. A batch trial ([`trial`]) drives it in lock-step with the simulated
//! robot ([`SimulatedRobot`]: truth plant, sensors, virtual patient), which
//! advances between samples; a real-time session drives the same loop
//! against a device clock; a [`Stepper`] puts a caller's command in the
//! law's place, one sample per call.

pub mod control_loop;
pub mod log;
pub mod simulated;
pub mod stepper;
pub mod timing;
pub mod trial;

pub use control_loop::{Actuation, ControlLoop, Measurement};
pub use log::TrialLog;
pub use simulated::{Probes, SimulatedRobot};
pub use stepper::Stepper;
pub use timing::Timing;
pub use trial::{
    run, run_with, sample_counts, Interaction, PatientSpec, RunOptions, Trial, TrialBuilder, MAX_LOG_BYTES, WATCH_EVERY,
};
