//! The controller interface. A controller is a small object with validated
//! parameters, a `reset` that clears its internal state for a new trial, and
//! a per-sample `step` that turns measurements and the reference into a
//! command. It gets the *nominal* model and a workspace for it, never the
//! plant. Internal signals (integrators, estimates, adaptive weights) are
//! published through `log_names` / `log` so a trial can record them.

pub mod abtde;
pub mod afsmc;
pub mod agsosmc;
pub mod avsmc;
pub mod bfo;
pub mod bitde;
pub mod cheah;
pub mod ctc;
pub mod fsmc;
pub mod fuzzy;
pub mod nabsmc;
pub mod obsmc;
pub mod open_loop;
pub mod pd_gravity;
pub mod pid;
pub mod slotine_li;
pub mod smc_exp;
pub mod tde;
pub mod transparent;
pub mod visual;
pub mod zero;

pub use abtde::abtde;
pub use afsmc::afsmc;
pub use agsosmc::SecondOrderSmcTde;
pub use avsmc::{Avsmc, AvsmcGains};
pub use bfo::BacksteppingForceObserver;
pub use bitde::BacksteppingTde;
pub use cheah::{AdaptiveJacobian, CheahGains};
pub use ctc::ComputedTorque;
pub use fsmc::Fsmc;
pub use nabsmc::Nabsmc;
pub use obsmc::obsmc;
pub use open_loop::OpenLoop;
pub use pd_gravity::PdGravity;
pub use pid::Pid;
pub use slotine_li::SlotineLi;
pub use smc_exp::SmcExp;
pub use transparent::Transparent;
pub use zero::ZeroTorque;

use crate::error::Result;
use crate::multibody::data::Data;
use crate::multibody::model::Model;

/// What a controller's output means.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Output {
    /// Joint torque, N·m (converted by the runner for non-torque actuators).
    Torque,
    /// The actuator's own input (e.g. muscle pressure in bar).
    ActuatorInput,
}

/// Everything a controller may read at one control sample.
#[derive(Debug)]
pub struct ControlInput<'a> {
    /// Time (s) and control period (s).
    pub t: f64,
    pub dt: f64,
    /// Measured joint positions and estimated velocities.
    pub q: &'a [f64],
    pub qd: &'a [f64],
    /// Reference.
    pub q_des: &'a [f64],
    pub qd_des: &'a [f64],
    pub qdd_des: &'a [f64],
    /// F/T sensor at the handle, `[f; τ]` in the sensor frame, if fitted.
    pub wrench: Option<&'a [f64; 6]>,
    /// Camera measurement of the end-effector position, if fitted.
    pub camera: Option<&'a [f64; 3]>,
    /// Cartesian reference `[x; ẋ; ẍ]` of a Cartesian task.
    pub x_des: Option<&'a [f64; 9]>,
}

pub trait Controller: Send {
    fn name(&self) -> &str;

    fn output(&self) -> Output {
        Output::Torque
    }

    /// Prepare for a trial on `model` (check sizes, clear state).
    fn reset(&mut self, model: &Model) -> Result<()>;

    /// Compute the command for this sample into `out` (length = dof).
    fn step(&mut self, input: &ControlInput<'_>, model: &Model, data: &mut Data, out: &mut [f64]) -> Result<()>;

    /// Names of the internal signals `log` writes, one value each per sample.
    fn log_names(&self) -> Vec<String> {
        Vec::new()
    }

    fn log(&self, _out: &mut [f64]) {}
}

/// Default gains for a robot: a critically damped second-order error
/// response of natural frequency ω_n = min(2π·8 Hz, 2π·rate/25, ω_f/3) —
/// a margin to the control rate and to the position filter's cutoff ω_f
/// (rad/s) when the sensors have one — scaled by the nominal M_ii at the
/// start posture for PD-type laws.
pub fn default_bandwidth(control_rate_hz: f64, filter_cutoff: Option<f64>) -> f64 {
    let wn = 2.0 * std::f64::consts::PI * (8.0f64).min(control_rate_hz / 25.0);
    filter_cutoff.map_or(wn, |wf| wn.min(wf / 3.0))
}

/// Check a gain vector: per-joint length and finite, non-negative values.
pub(crate) fn check_gains(name: &str, gains: &[f64], n: usize) -> Result<()> {
    crate::error::check_vector(name, gains, n)?;
    if let Some(i) = gains.iter().position(|g| *g < 0.0) {
        return Err(crate::error::Error::argument(name, format!("gain {i} is {} (must be ≥ 0)", gains[i])));
    }
    Ok(())
}

/// Add the nominal drive friction F̂(q̇) (Coulomb with a smoothed sign,
/// ε = 0.01 rad/s, plus viscous) to `out`: the compensation term of the laws
/// that model friction (documents 000 and 002).
pub(crate) fn add_friction_compensation(model: &Model, qd: &[f64], out: &mut [f64]) {
    for (i, j) in model.joints.iter().enumerate() {
        let f = &j.drive.friction;
        out[i] += f.coulomb * crate::filters::smooth_sign(qd[i], 1e-2) + f.viscous * qd[i];
    }
}

/// The F/T reading at the end effector (sensor axes) in base axes, `[f; m]`.
pub(crate) fn wrench_in_base(model: &Model, data: &mut Data, q: &[f64], w: &[f64; 6]) -> Result<[f64; 6]> {
    crate::multibody::kinematics::forward_kinematics(model, data, q)?;
    let r = crate::multibody::kinematics::frame_placement(model, data, model.end_effector)?.rot;
    let f = r * nalgebra::Vector3::new(w[0], w[1], w[2]);
    let m = r * nalgebra::Vector3::new(w[3], w[4], w[5]);
    Ok([f.x, f.y, f.z, m.x, m.y, m.z])
}
