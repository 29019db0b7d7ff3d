//! The controller interface, with a lifecycle after ros2_control's:
//!
//! 1. a controller is built from its declared parameters (`registry`, one
//!    `SPEC` per law next to it);
//! 2. `configure` gets the nominal model and the control period, checks its
//!    parameters' sizes and allocates everything it will need; the loop has
//!    already checked the inputs the controller declares in `needs` against
//!    what the trial or device provides, so an unmet need is refused before
//!    the first sample;
//! 3. `reset` clears the internal state for a new trial or session;
//! 4. `step`, once per control sample, turns measurements and the reference
//!    into a joint-torque command, allocation-free.
//!
//! A controller gets the *nominal* model and a workspace for it, never the
//! plant. Internal signals (integrators, estimates, adaptive weights) are
//! published through `log_names` / `log` so a trial can record them.

pub mod adaptive_jacobian;
pub mod agsosmc;
pub mod avsmc;
pub mod bfo;
pub mod bitde;
pub mod ctc;
pub mod fsmc;
pub mod fuzzy;
pub mod nabsmc;
pub mod open_loop;
pub mod params;
pub mod pd_gravity;
pub mod pid;
pub mod registry;
pub mod slotine_li;
pub mod smc_exp;
pub mod tde;
pub mod transparent;
pub mod visual;
pub mod zero;

pub use adaptive_jacobian::{AdaptiveJacobian, AdaptiveJacobianGains};
pub use agsosmc::{Agsosmc, AgsosmcGains};
pub use avsmc::{Avsmc, AvsmcGains};
pub use bfo::{Bfo, BfoGains};
pub use bitde::{Bitde, BitdeGains};
pub use ctc::Ctc;
pub use fsmc::{Fsmc, FsmcGains};
pub use nabsmc::{Nabsmc, NabsmcGains};
pub use open_loop::OpenLoop;
pub use params::{BuildContext, ParamDefault, Params, Value};
pub use pd_gravity::PdGravity;
pub use pid::{Pid, PidGains};
pub use registry::{ControllerSpec, REGISTRY};
pub use slotine_li::SlotineLi;
pub use smc_exp::{SmcExp, SmcExpGains};
pub use transparent::Transparent;
pub use zero::ZeroTorque;

use crate::error::{Error, Result};
use crate::multibody::data::Data;
use crate::multibody::model::Model;

/// Everything a controller may read at one control sample.
#[derive(Debug)]
pub struct ControlInput<'a> {
    /// Time (s).
    pub t: f64,
    /// Control period (s).
    pub dt: f64,
    /// Measured joint positions (rad).
    pub q: &'a [f64],
    /// Estimated joint velocities (rad/s).
    pub qd: &'a [f64],
    /// Reference position (rad).
    pub q_des: &'a [f64],
    /// Reference velocity (rad/s).
    pub qd_des: &'a [f64],
    /// Reference acceleration (rad/s²).
    pub qdd_des: &'a [f64],
    /// F/T sensor at the handle, `[f; τ]` in the sensor frame, if fitted.
    pub wrench: Option<&'a [f64; 6]>,
    /// F/T sensor in the upper-arm cuff (document 000's Γ1), `[f; τ]` about
    /// the origin of the link `world::human::upper_arm_cuff` names, in its
    /// axes, if fitted.
    pub cuff: Option<&'a [f64; 6]>,
    /// Camera measurement of the end-effector position, if fitted.
    pub camera: Option<&'a [f64; 3]>,
    /// Cartesian reference `[x; ẋ; ẍ]` of a Cartesian task.
    pub x_des: Option<&'a [f64; 9]>,
}

/// Inputs beyond the joint measurements and the joint reference, which
/// every trial and device provides.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Interfaces {
    /// The F/T sensor at the handle (`ControlInput::wrench`).
    pub wrench: bool,
    /// The F/T sensor in the upper-arm cuff (`ControlInput::cuff`).
    pub cuff: bool,
    /// A camera measuring the end-effector position (`ControlInput::camera`).
    pub camera: bool,
    /// A Cartesian reference (`ControlInput::x_des`): a Cartesian task.
    pub cartesian_reference: bool,
}

impl Interfaces {
    /// No input beyond the joints.
    pub const JOINTS: Interfaces = Interfaces { wrench: false, cuff: false, camera: false, cartesian_reference: false };

    /// Names of the inputs set in `self` but not in `provided`.
    pub fn missing_from(&self, provided: &Interfaces) -> Vec<&'static str> {
        let mut out = Vec::new();
        if self.wrench && !provided.wrench {
            out.push("the F/T sensor at the handle (scenario force_sensor)");
        }
        if self.cuff && !provided.cuff {
            out.push("the F/T sensor in the upper-arm cuff (scenario force_sensor, on a robot with one)");
        }
        if self.camera && !provided.camera {
            out.push("a camera (scenario camera)");
        }
        if self.cartesian_reference && !provided.cartesian_reference {
            out.push("a Cartesian reference (a Cartesian task)");
        }
        out
    }
}

/// What a controller declares it reads: inputs it cannot run without, and
/// inputs it uses when they are there.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Needs {
    /// Refused without these.
    pub required: Interfaces,
    /// Used when provided.
    pub optional: Interfaces,
}

impl Needs {
    /// Joint measurements and reference only.
    pub const JOINTS: Needs = Needs { required: Interfaces::JOINTS, optional: Interfaces::JOINTS };

    /// An error naming the controller and every missing input, if any is missing.
    pub fn check(&self, controller: &str, provided: &Interfaces) -> Result<()> {
        let missing = self.required.missing_from(provided);
        if missing.is_empty() {
            Ok(())
        } else {
            Err(Error::argument(
                "controller",
                format!("{controller} needs {}, which this trial does not provide", missing.join(" and ")),
            ))
        }
    }
}

/// What `configure` is given.
#[derive(Clone, Copy, Debug)]
pub struct ControlContext<'a> {
    /// The nominal model (the controller's only model of the robot).
    pub model: &'a Model,
    /// Control period (s).
    pub dt: f64,
    /// The inputs the trial or device provides.
    pub provided: Interfaces,
}

/// A control law with a lifecycle (module docs).
pub trait Controller: Send {
    /// Its registry name.
    fn name(&self) -> &str;

    /// The inputs it reads beyond the joints.
    fn needs(&self) -> Needs {
        Needs::JOINTS
    }

    /// Check parameter sizes against the model and allocate; called once
    /// before the first `reset`.
    fn configure(&mut self, ctx: &ControlContext<'_>) -> Result<()>;

    /// Clear the internal state for a new trial or session (allocation-free).
    fn reset(&mut self);

    /// Compute the command (joint torques, N·m) for this sample into `out` (length = dof).
    fn step(&mut self, input: &ControlInput<'_>, model: &Model, data: &mut Data, out: &mut [f64]) -> Result<()>;

    /// Names of the internal signals `log` writes, one value each per sample.
    fn log_names(&self) -> Vec<String> {
        Vec::new()
    }

    /// Write the internal signals of the last step.
    fn log(&self, _out: &mut [f64]) {}
}

/// The bandwidth the project's default gains are designed at (rad/s):
/// 2π·8 Hz, on a robot whose loop delays leave it (ETS-MARSE at 2 kHz).
/// Default values with a time unit are given for it and scaled to a slower
/// robot's bandwidth ([`params::BuildContext::time_scale`]).
pub const DESIGN_BANDWIDTH: f64 = 2.0 * std::f64::consts::PI * 8.0;

/// Share of a joint loop's phase a law's default bandwidth may spend on the
/// delays around it (rad): ω_n ≤ this / delay. ASSUMED 0.75 rad, from a
/// sweep of the whole registry worn on every robot (0.5, 0.75, 1.0, 1.5:
/// runaways on NUAA-7 3, 1, 1, 1 of 15; on PAM-4 1, 0, 1, 5 of 15). A
/// critically damped loop crosses over at ≈ 2.06 ω_n with a 76° margin;
/// were the whole loop that late the delay would take all of it, but the P
/// term sees less delay than the D term (no velocity filter) and a wearer's
/// inertia lowers the crossover. ETS-MARSE (delay 9.5 ms) keeps the
/// 2π·8 Hz cap; NUAA-7 (72 ms) is held by its position filter's ω_f/3 =
/// 10 rad/s; PAM-4 (108 ms, its muscles' 80 ms) gets 6.9 rad/s: at 25 rad/s,
/// the old default there, most laws at default gains ran away on both.
pub const LAW_PHASE_BUDGET: f64 = 0.75;

/// The delay around a joint loop (s): a sample-and-hold and a cycle of
/// computation (1.5 periods), a differenced velocity half a period late
/// and its first-order filter 1/(2π f) (`velocity_cutoff_hz`: `None` for
/// an exact velocity, ∞ for a raw difference), a 2nd-order Butterworth on
/// the positions √2/ω_c, and the actuator's own lag (a current loop's, a
/// muscle's pressure). One definition for the laws' default gains and the
/// supervisor's safe hold.
pub fn loop_delay_s(
    rate_hz: f64,
    velocity_cutoff_hz: Option<f64>,
    position_filter_rad_s: Option<f64>,
    actuator_lag_s: f64,
) -> f64 {
    let velocity = velocity_cutoff_hz.map_or(0.0, |f| 0.5 / rate_hz + 1.0 / (2.0 * std::f64::consts::PI * f));
    let filter = position_filter_rad_s.map_or(0.0, |w| std::f64::consts::SQRT_2 / w);
    1.5 / rate_hz + velocity + filter + actuator_lag_s
}

/// Default gains for a robot: a critically damped second-order error
/// response of natural frequency ω_n = min(2π·8 Hz, 2π·rate/25, ω_f/3,
/// `LAW_PHASE_BUDGET`/delay) — a margin to the control rate, to the
/// position filter's cutoff ω_f (rad/s) when the sensors have one, and to
/// the delays around the loop ([`loop_delay_s`]) — scaled by the nominal
/// M_ii at the start posture for PD-type laws.
pub fn default_bandwidth(control_rate_hz: f64, filter_cutoff: Option<f64>, delay_s: f64) -> f64 {
    let wn = DESIGN_BANDWIDTH.min(2.0 * std::f64::consts::PI * control_rate_hz / 25.0);
    let wn = filter_cutoff.map_or(wn, |wf| wn.min(wf / 3.0));
    if delay_s > 0.0 {
        wn.min(LAW_PHASE_BUDGET / delay_s)
    } else {
        wn
    }
}

/// Default of the laws' `friction` flag: on, unless the velocity is a raw
/// difference of the readings (no filter): then the encoder's noise over one
/// period (NUAA-7: 0.05° in 10 ms, ~7°/s) flips the compensation's smoothed
/// sign (ε = 0.01 rad/s) every cycle, a ±F_c chatter that shook NUAA-7's
/// wrist and elbow past their speed limits under NABSMC, OBSMC and BFO.
pub(crate) fn friction_default(c: &params::BuildContext<'_>) -> Result<Vec<f64>> {
    let raw = matches!(c.velocity, tde::Velocity::Differenced { cutoff_hz } if cutoff_hz.is_infinite());
    Ok(vec![if raw { 0.0 } else { 1.0 }])
}

/// The rule of [`friction_default`], in words (the docs tables).
pub(crate) const FRICTION_RULE: &str =
    "on, unless the velocity is a raw difference (encoder noise would make it chatter)";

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

/// An F/T reading in the axes of `frame` (the sensor's) in base axes, `[f; m]`.
pub(crate) fn wrench_in_base(
    model: &Model,
    data: &mut Data,
    q: &[f64],
    frame: crate::multibody::model::FrameId,
    w: &[f64; 6],
) -> Result<[f64; 6]> {
    crate::multibody::kinematics::forward_kinematics(model, data, q)?;
    let r = crate::multibody::kinematics::frame_placement(model, data, frame)?.rot;
    let f = r * nalgebra::Vector3::new(w[0], w[1], w[2]);
    let m = r * nalgebra::Vector3::new(w[3], w[4], w[5]);
    Ok([f.x, f.y, f.z, m.x, m.y, m.z])
}

/// Take a controller through its lifecycle up to the first step: check its
/// declared needs against what is provided (an error names the controller
/// and every missing input), configure it, reset it.
pub fn prepare(controller: &mut dyn Controller, ctx: &ControlContext<'_>) -> Result<()> {
    controller.needs().check(controller.name(), &ctx.provided)?;
    controller.configure(ctx)?;
    controller.reset();
    Ok(())
}

/// Every input provided: for tests and tools that drive a controller by hand.
pub const ALL_INTERFACES: Interfaces = Interfaces { wrench: true, cuff: true, camera: true, cartesian_reference: true };

/// Configure and reset a controller driven by hand (tests, tools) for
/// `model` at control period `dt`, every input provided.
pub fn standalone(controller: &mut dyn Controller, model: &Model, dt: f64) -> Result<()> {
    prepare(controller, &ControlContext { model, dt, provided: ALL_INTERFACES })
}
