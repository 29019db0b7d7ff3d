//! The safety supervisor: independent of the controller, it runs after the
//! controller every cycle, on the controller's joint torque, and what it
//! returns is what goes to the actuators — the controller cannot bypass it.
//!
//! Requests (e-stop, stop, reset) are events applied at the next cycle in
//! the order reset, stop, e-stop: an e-stop asked for in the same cycle as a
//! reset always wins, and a reset is refused with the reason
//! ([`ResetRefusal`]) while the fault's cause is still in the reading or the
//! check that tripped has not been able to run since.
//!
//! Every cycle it checks, in this order (the first fault found is the cause):
//! e-stop (requested, or reported by the device), a late reading, the
//! device's fault flag, the link (no fresh reading for more than `stale_s`;
//! more than `max_gap_s` of readings lost; the sequence running back), the
//! sensors (a non-finite reading; a position change larger than the velocity
//! limit allows over the time between the readings plus `jump_s`; at the
//! first reading a start more than `start_tolerance_rad` from the task's; a
//! reading frozen for `frozen_s` while the tracking error grows by more than
//! `frozen_error`, or while the joint was moving fast enough to go
//! `frozen_error` in `frozen_s` when it froze), the controller (an error or a
//! non-finite command), and
//! the session's limits (position range — the patient's range of motion
//! inside the robot's and the device's — and velocity). Every bound is in
//! seconds, so it is the same at every rate.
//!
//! On any fault it enters the safe state in the same cycle: a hold of the
//! posture it began at (taken back inside the session's range),
//! τ = G(q) + b + K (q_hold − q) − D q̇, with G the gravity of the robot and,
//! when the session knows the wearer, of their arm; b the load the torque
//! was carrying when the hold took over (not when the torque itself was the
//! fault), trimmed by integral action; K and D designed from the loop's
//! delays ([`HoldDesign`]). On a device with brakes the hold runs until the
//! device reports them engaged, then torque goes off; a ramp-in releases them
//! first (holding) and ramps once they report released. For a fault that puts
//! the readings in doubt the device is also told to run its own quick stop
//! ([`Supervisor::control`]). Spring,
//! damping and integral act only on fresh readings the fault leaves
//! trustworthy. Torque ramps in over `ramp_in_s` at the start and after a
//! reset, and out over `ramp_out_s` at a stop, blended with the hold's
//! torque, on the cycle count (never on the device's clock). Before each
//! position limit a soft zone of width `soft_zone_rad` adds damping of motion
//! towards the limit and a spring that grows to it, on the depth beyond the
//! task reference's own. Every command is clamped to the session's torque
//! limit. Every mode change is recorded with its cycle, time and cause.
//!
//! Detection bounds: e-stop, device fault, late reading, non-finite reading
//! or command, controller error, position or velocity limit, sequence gap
//! or restart: the cycle they are seen in; stale link: `stale_s` plus one
//! period after the last fresh reading; frozen reading: `frozen_s` once the
//! error has grown by `frozen_error`; following error: `following_s` plus
//! one period after the error passed `following_error_rad`.

use crate::error::{Error, Result};
use crate::multibody::data::Data;
use crate::multibody::dynamics::{crba, gravity};
use crate::multibody::model::Model;

use super::device::{control, status, DeviceState};

/// Default longest time without a fresh reading, and longest stretch of
/// lost readings (s). ASSUMED: 10 ms, in which a joint at 1 rad/s moves
/// 0.6°; one period at 100 Hz, twenty at 2 kHz (docs/runtime.md).
pub const STALE_S: f64 = 0.010;

/// A session's speed limit (rad/s) for a joint whose robot declares none.
/// ASSUMED: 180°/s, above every built-in robot's task speeds and below the
/// fastest built-in drive's 288°/s.
pub const UNSET_VELOCITY: f64 = std::f64::consts::PI;

/// Share of the loop's phase the safe hold may spend on the delays around
/// it (rad): its bandwidth is this over the total delay. ASSUMED 0.3 rad
/// (17°): with critical damping it keeps a phase margin above 55°.
pub const HOLD_PHASE_BUDGET: f64 = 0.3;

/// Highest bandwidth of the safe hold (rad/s): 5 Hz, a stop within ~0.1 s.
pub const HOLD_MAX_BANDWIDTH: f64 = 2.0 * std::f64::consts::PI * 5.0;

/// What the safe hold's gains are derived from: the delays in its loop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HoldDesign {
    /// Control rate (Hz): a sample-and-hold and a cycle of computation
    /// delay the loop by 1.5 periods.
    pub rate_hz: f64,
    /// Cut-off of the velocity the hold damps with (Hz; infinite: a raw
    /// difference, half a period late): a first-order filter delays it by
    /// 1/(2π f).
    pub velocity_cutoff_hz: f64,
    /// Cut-off of a 2nd-order Butterworth filter on the positions (rad/s),
    /// if the device filters them: it delays them by √2/ω_c.
    pub position_filter_rad_s: Option<f64>,
    /// Time constant of the actuator's own lag (s): a current loop's, a
    /// pneumatic muscle's pressure.
    pub actuator_lag_s: f64,
}

impl HoldDesign {
    /// From the robot's defaults (`world::scenario::robot_defaults`).
    pub fn for_robot(model: &Model) -> Result<HoldDesign> {
        let d = crate::world::scenario::robot_defaults(model)?;
        Ok(HoldDesign {
            rate_hz: d.control_rate_hz,
            velocity_cutoff_hz: d.sensors.velocity_cutoff_hz,
            position_filter_rad_s: d.sensors.butterworth,
            actuator_lag_s: d.actuator.lag(),
        })
    }

    /// The delay around the hold's loop (s): [`crate::control::loop_delay_s`]
    /// with a differenced velocity.
    pub fn delay_s(&self) -> f64 {
        crate::control::loop_delay_s(
            self.rate_hz,
            Some(self.velocity_cutoff_hz),
            self.position_filter_rad_s,
            self.actuator_lag_s,
        )
    }

    /// The hold's bandwidth ω_h (rad/s): `HOLD_PHASE_BUDGET` over the
    /// delay, at most `HOLD_MAX_BANDWIDTH`. ETS-MARSE (2 kHz, velocity at
    /// 20 Hz, 0.5 ms drive lag): 31 rad/s; NUAA-7 (100 Hz, positions through
    /// a 30 rad/s Butterworth, 5 ms drive lag): 4.2 rad/s; PAM-4 (100 Hz,
    /// 20 Hz, 80 ms muscle): 2.7 rad/s.
    pub fn bandwidth(&self) -> f64 {
        (HOLD_PHASE_BUDGET / self.delay_s()).min(HOLD_MAX_BANDWIDTH)
    }

    fn check(&self) -> Result<()> {
        for (name, v) in [
            ("rate_hz", self.rate_hz),
            ("velocity_cutoff_hz", self.velocity_cutoff_hz.min(1e12)),
            ("position_filter_rad_s", self.position_filter_rad_s.unwrap_or(1.0)),
            ("actuator_lag_s", self.actuator_lag_s + 1.0),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::argument("hold design", format!("{name} must be finite and > 0")));
            }
        }
        Ok(())
    }
}

/// What the supervisor enforces in one session. Defaults: [`Limits::for_robot`].
#[derive(Clone, Debug, PartialEq)]
pub struct Limits {
    /// Lower joint positions (rad): the patient's range inside the robot's.
    pub lower: Vec<f64>,
    /// Upper joint positions (rad).
    pub upper: Vec<f64>,
    /// Joint speed limits (rad/s).
    pub velocity: Vec<f64>,
    /// Joint torque limits (N·m), never above the robot's effort limits.
    pub torque: Vec<f64>,
    /// Width of the soft zone inside each position limit (rad).
    pub soft_zone_rad: f64,
    /// Damping of the safe hold and of the soft zone, per joint (N·m·s/rad).
    pub damping: Vec<f64>,
    /// A control stage (reference and control law) using more than this
    /// many periods of the thread's CPU time is an overrun (0: not checked).
    pub overrun_periods: f64,
    /// Optional box the handle (the model's end effector) must stay in:
    /// `[min, max]` corners (m, base frame). Checked on the measured angles.
    pub handle_box: Option<[[f64; 3]; 2]>,
    /// Stiffness of the soft zone's repulsion and of the safe hold's spring, per joint (N·m/rad).
    pub soft_stiffness: Vec<f64>,
    /// Integral time of the safe hold (s): the hold takes up what its
    /// spring alone would leave as sag (a wearer's arm the robot's model
    /// does not know) at K_i = K / `hold_integral_s`.
    pub hold_integral_s: f64,
    /// Longest time without a fresh reading (s) before the link is stale:
    /// detected by `stale_s` + one period after the last fresh reading,
    /// whatever the rate.
    pub stale_s: f64,
    /// Longest stretch of lost readings accepted (s): a sequence gap of
    /// more than `max_gap_s / T` readings is a fault.
    pub max_gap_s: f64,
    /// Slack (s) of the jump check: a position may change by at most its
    /// velocity limit × (the time between the readings + `jump_s`).
    pub jump_s: f64,
    /// Time (s) a reading may stay frozen while the tracking error grows.
    pub frozen_s: f64,
    /// Largest tracking error (rad) a joint may keep for `following_s`
    /// while torque flows before it is a fault: a drive's following-error
    /// window (CiA 402's 0x6065/0x6066). The arm is not following its
    /// reference: a law too soft for the wearer's weight letting the
    /// forearm sag, a blocked joint, a patient resisting. ∞: not checked
    /// (an active mode's reference follows the patient).
    pub following_error_rad: f64,
    /// Time (s) the tracking error may stay beyond `following_error_rad`.
    pub following_s: f64,
    /// Carry the wearer the session was told of under the law
    /// (`Supervisor::wearer_support`; default on). Off, the law carries
    /// them alone, as in a batch trial, which a session then equals bit for
    /// bit while nothing trips; the hold carries them either way.
    pub carry_wearer: bool,
    /// Growth of the tracking error (rad) over a frozen stretch beyond which
    /// the reading is implausible.
    pub frozen_error: f64,
    /// Peak joint speed (rad/s) of a planned approach: the move from the
    /// held posture back to the reference after a reset.
    pub approach_speed: f64,
    /// Peak joint jerk (rad/s³) of a planned approach.
    pub approach_jerk: f64,
    /// How far past a position limit a reading may go before it is a fault
    /// (rad): sensor noise and quantisation at a start posture on a limit
    /// (ETS-MARSE's home has the shoulder on its 0° stop); the soft zone
    /// pushes the joint back meanwhile.
    pub limit_tolerance_rad: f64,
    /// Largest difference (rad) between the first reading and the task's
    /// start posture: a session never swings the arm to its start.
    pub start_tolerance_rad: f64,
    /// Torque ramp at the start and after a reset (s).
    pub ramp_in_s: f64,
    /// Torque ramp at a stop (s).
    pub ramp_out_s: f64,
    /// Longest time (s) a device's brakes may take to report engaged (the
    /// safe state keeps holding with torque until they do, and for ever if
    /// they never do) or released (a ramp-in waits for them, holding; past
    /// this it is a `BrakeRelease` fault).
    pub brake_s: f64,
}

impl Limits {
    /// [`Limits::designed`] for the robot's own defaults (control rate,
    /// sensors, actuator: [`HoldDesign::for_robot`]).
    pub fn for_robot(model: &Model, q0: &[f64]) -> Result<Limits> {
        Limits::designed(model, q0, &HoldDesign::for_robot(model)?)
    }

    /// The robot's own range, speed and effort limits; a 5° soft zone; the
    /// safe hold's gains from `design`: at the bandwidth ω_h of
    /// [`HoldDesign::bandwidth`], damping D_i = 2·M0_ii(q0)·ω_h (critical)
    /// and stiffness K_i = M0_ii·ω_h², on the robot's own inertia (a
    /// wearer's adds to it and only slows the hold, never destabilises it);
    /// docs/runtime.md.
    pub fn designed(model: &Model, q0: &[f64], design: &HoldDesign) -> Result<Limits> {
        design.check()?;
        let mut data = Data::new(model);
        let m = crba(model, &mut data, q0)?;
        let w = design.bandwidth();
        let n = model.dof();
        let j = &model.joints;
        Ok(Limits {
            lower: j.iter().map(|j| j.limits.lower).collect(),
            upper: j.iter().map(|j| j.limits.upper).collect(),
            // A robot without a speed limit (URDF velocity="0") still gets one in a session.
            velocity: j
                .iter()
                .map(|j| if j.limits.velocity.is_finite() { j.limits.velocity } else { UNSET_VELOCITY })
                .collect(),
            torque: j.iter().map(|j| j.limits.effort).collect(),
            soft_zone_rad: 5f64.to_radians(),
            damping: (0..n).map(|i| 2.0 * m[(i, i)] * w).collect(),
            soft_stiffness: (0..n).map(|i| m[(i, i)] * w * w).collect(),
            hold_integral_s: 4.0 / w,
            stale_s: STALE_S,
            max_gap_s: STALE_S,
            jump_s: 2.0e-3,
            frozen_s: 0.1,
            frozen_error: 2f64.to_radians(),
            // ASSUMED: 15° for 0.25 s. Laws that track at all keep a worn sinusoid within a few
            // degrees on every robot; a forearm sagging under a soft law passes 15° within a
            // second, at the speeds (≤ 50°/s) no other check sees. Not shorter: at 0.1 s document
            // 002's own forearm experiment (brahmi2019_ch3, AGSOSMC-TDE, SOSMC) trips on its
            // transient; the cost is measured: an arm falling at 100°/s goes 38° before the stop.
            following_error_rad: 15f64.to_radians(),
            following_s: 0.25,
            carry_wearer: true,
            approach_speed: 30f64.to_radians(),
            approach_jerk: 300f64.to_radians(),
            start_tolerance_rad: 5f64.to_radians(),
            limit_tolerance_rad: 1f64.to_radians(),
            handle_box: None,
            overrun_periods: 2.0,
            // Ramps no faster than the hold responds (five of its time constants, at least
            // 0.5 s): the law's feedback takes over the load it does not model (the wearer's
            // arm) at the hold's pace. ETS-MARSE 0.5 s, NUAA-7 1.2 s, PAM-4 1.9 s.
            ramp_in_s: (5.0 / w).max(0.5),
            ramp_out_s: (5.0 / w).max(0.5),
            // ASSUMED: spring-applied holding brakes of drives this size engage in 10–50 ms and
            // release in 20–100 ms (drive vendors' data sheets); 0.3 s leaves room for a slow one.
            brake_s: 0.3,
        })
    }

    /// An error naming the field unless these limits fit `model`: sizes,
    /// finite values, ranges inside the robot's, torques within its efforts.
    pub fn check(&self, model: &Model) -> Result<()> {
        let n = model.dof();
        for (name, v) in [
            ("lower", &self.lower),
            ("upper", &self.upper),
            ("velocity", &self.velocity),
            ("torque", &self.torque),
            ("damping", &self.damping),
            ("soft_stiffness", &self.soft_stiffness),
        ] {
            crate::error::check_vector(&format!("limits.{name}"), v, n)?;
        }
        for (i, j) in model.joints.iter().enumerate() {
            let bad = |what: String| Err(Error::argument("limits", format!("joint {}: {what}", j.name)));
            if self.lower[i] < j.limits.lower || self.upper[i] > j.limits.upper || self.lower[i] >= self.upper[i] {
                return bad(format!(
                    "range [{}, {}] rad must lie inside the robot's [{}, {}]",
                    self.lower[i], self.upper[i], j.limits.lower, j.limits.upper
                ));
            }
            if !(self.torque[i] > 0.0 && self.torque[i] <= j.limits.effort) {
                return bad(format!("torque limit {} N·m must be in (0, {}]", self.torque[i], j.limits.effort));
            }
            if self.velocity[i] <= 0.0 || self.damping[i] < 0.0 || self.soft_stiffness[i] < 0.0 {
                return bad("velocity must be > 0, damping and soft stiffness ≥ 0".into());
            }
        }
        if let Some([lo, hi]) = &self.handle_box {
            if (0..3).any(|k| !(lo[k].is_finite() && hi[k].is_finite() && lo[k] < hi[k])) {
                return Err(Error::argument(
                    "limits",
                    format!("handle_box {lo:?}..{hi:?}: each min must be finite and below its max (m)"),
                ));
            }
        }
        for (name, v) in [
            ("stale_s", self.stale_s),
            ("max_gap_s", self.max_gap_s),
            ("jump_s", self.jump_s),
            ("frozen_s", self.frozen_s),
            ("frozen_error", self.frozen_error),
            ("following_s", self.following_s),
            ("hold_integral_s", self.hold_integral_s),
            ("approach_speed", self.approach_speed),
            ("approach_jerk", self.approach_jerk),
            ("brake_s", self.brake_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::argument("limits", format!("{name} = {v}: must be finite and > 0")));
            }
        }
        if let Some(i) = self.velocity.iter().position(|v| !v.is_finite()) {
            return Err(Error::argument(
                "limits",
                format!("joint {}: velocity limit {} must be finite", model.joints[i].name, self.velocity[i]),
            ));
        }
        if self.following_error_rad.is_nan() || self.following_error_rad <= 0.0 {
            return Err(Error::argument(
                "limits",
                format!("following_error_rad = {}: must be > 0 (∞: not checked)", self.following_error_rad),
            ));
        }
        if !(self.soft_zone_rad >= 0.0
            && self.ramp_in_s >= 0.0
            && self.ramp_out_s >= 0.0
            && self.overrun_periods >= 0.0)
        {
            return Err(Error::argument(
                "limits",
                "soft_zone_rad, ramp_in_s, ramp_out_s and overrun_periods must be ≥ 0",
            ));
        }
        Ok(())
    }
}

/// Why the supervisor left normal operation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Fault {
    /// E-stop requested through the API or the command line.
    Estop,
    /// The device's own e-stop.
    DeviceEstop,
    /// The device reported a fault (its status word).
    DeviceFault {
        /// The status word.
        status: u32,
    },
    /// The reading did not change sequence number for this many cycles.
    Stale {
        /// Cycles without a fresh reading.
        cycles: u32,
    },
    /// The sequence number jumped: this many readings were lost.
    SequenceGap {
        /// Readings missing.
        missed: u64,
    },
    /// A joint's position or velocity reading is not finite.
    SensorInvalid {
        /// Joint index.
        joint: usize,
    },
    /// A joint's position changed more than the velocity limit allows.
    SensorJump {
        /// Joint index.
        joint: usize,
        /// The change (rad).
        delta: f64,
    },
    /// A joint's reading stayed frozen while a large torque was commanded.
    SensorFrozen {
        /// Joint index.
        joint: usize,
    },
    /// A joint stayed more than `following_error_rad` from its reference
    /// for `following_s` while torque flowed.
    FollowingError {
        /// Joint index.
        joint: usize,
        /// Its tracking error q_des − q (rad).
        error: f64,
    },
    /// The controller returned an error.
    ControllerError,
    /// The controller's command is not finite.
    NonFiniteCommand {
        /// Joint index.
        joint: usize,
    },
    /// A joint left the session's position range.
    PositionLimit {
        /// Joint index.
        joint: usize,
        /// Its position (rad).
        q: f64,
    },
    /// A joint moved faster than the session's velocity limit.
    VelocityLimit {
        /// Joint index.
        joint: usize,
        /// Its velocity (rad/s).
        qd: f64,
    },
    /// The device's timestamp did not step by the declared period per
    /// reading (a clock jump, a stall, another rate than declared).
    DeviceClock {
        /// Its step between two fresh readings (s).
        step_s: f64,
    },
    /// The sequence number went backwards (a device restart, a replayed or
    /// forged frame).
    SequenceRestart,
    /// The control stage (reference and law) took longer than
    /// `overrun_periods` periods.
    Overrun,
    /// The handle left the session's Cartesian box.
    HandleOutOfBox {
        /// Its position (m, base frame).
        x: [f64; 3],
    },
    /// A reading came more than its sequence step × the period plus `udp::LATE_S` after the one
    /// before it (the link or the loop stalled).
    LateReading,
    /// The device's brakes did not report released within `brake_s` of a
    /// ramp-in asking for it.
    BrakeRelease,
    /// At the start, a joint is this far from the task's start posture.
    StartMismatch {
        /// Joint index.
        joint: usize,
        /// Reference minus reading (rad).
        delta: f64,
    },
}

/// What the supervisor lets through.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Torque ramping in after the start or a reset.
    RampIn,
    /// The controller's command, limited.
    Running,
    /// Torque ramping out after a stop request.
    RampOut,
    /// Stopped on request: the safe hold, no fault.
    Stopped,
    /// A fault latched: the safe state until reset.
    Safe,
}

/// One mode change.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transition {
    /// Cycle index.
    pub cycle: u64,
    /// Time (s).
    pub t: f64,
    /// Mode before.
    pub from: Mode,
    /// Mode after.
    pub to: Mode,
    /// The fault that caused it, if one did.
    pub cause: Option<Fault>,
}

/// Why a reset was refused.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ResetRefusal {
    /// An e-stop was requested in the same cycle: it dominates.
    EstopPending,
    /// The latched fault's cause is still present in the latest reading.
    CausePersists(Fault),
    /// A check that could not run since the fault has not run yet (a frozen
    /// reading has not changed since; a stale link has sent nothing fresh).
    CheckNotRun(Fault),
    /// The session has ended (or was not answering).
    SessionEnded,
}

impl std::fmt::Display for ResetRefusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ResetRefusal::EstopPending => write!(f, "an e-stop was requested in the same cycle; it dominates"),
            ResetRefusal::CausePersists(c) => write!(f, "the cause is still present: {}", describe(c)),
            ResetRefusal::SessionEnded => write!(f, "the session has ended"),
            ResetRefusal::CheckNotRun(c) => {
                write!(f, "the check that tripped has not been able to run again since: {}", describe(c))
            }
        }
    }
}

/// A fault in words, for a refusal a person reads.
pub fn describe(f: &Fault) -> String {
    match f {
        Fault::Estop => "e-stop".into(),
        Fault::DeviceEstop => "the device's e-stop is engaged".into(),
        Fault::DeviceFault { status } => format!("the device reports a fault (status 0x{status:x})"),
        Fault::Stale { .. } => "the link sends no fresh reading".into(),
        Fault::SequenceGap { missed } => format!("{missed} readings were lost"),
        Fault::SensorInvalid { joint } => format!("joint {joint}'s reading is not finite"),
        Fault::SensorJump { joint, delta } => format!("joint {joint}'s reading jumped {:.2}°", delta.to_degrees()),
        Fault::SensorFrozen { joint } => format!("joint {joint}'s reading is frozen"),
        Fault::FollowingError { joint, error } => {
            format!("joint {joint} stayed {:.1}° from its reference: the arm is not following", error.to_degrees())
        }
        Fault::ControllerError => "the controller failed".into(),
        Fault::NonFiniteCommand { joint } => format!("the controller's torque on joint {joint} is not finite"),
        Fault::PositionLimit { joint, q } => {
            format!("joint {joint} at {:.2}° is outside its range", q.to_degrees())
        }
        Fault::VelocityLimit { joint, qd } => {
            format!("joint {joint} moves at {:.1}°/s, over its limit", qd.to_degrees())
        }
        Fault::Overrun => "the control stage overran its budget".into(),
        Fault::HandleOutOfBox { x } => format!("the handle at {x:.3?} m is outside its box"),
        Fault::LateReading => "readings arrive late".into(),
        Fault::SequenceRestart => "the device's sequence number went backwards".into(),
        Fault::DeviceClock { step_s } => format!("the device's clock stepped {:.3} ms between readings", step_s * 1e3),
        Fault::BrakeRelease => "the device's brakes did not release".into(),
        Fault::StartMismatch { joint, delta } => {
            format!("joint {joint} is {:.2}° from the task's start", delta.to_degrees())
        }
    }
}

/// The supervisor (module docs).
pub struct Supervisor {
    limits: Limits,
    brakes: bool,
    dt: f64,
    data: Data,
    mode: Mode,
    fault: Option<Fault>,
    /// The cycle the current ramp began at: ramps run on the cycle count
    /// (the runtime's clock), never on the device's timestamps.
    ramp_start: u64,
    started: bool,
    start_checked: bool,
    fresh: bool,
    /// The e-stop, latched until a reset that no e-stop request accompanies.
    estop: bool,
    stop: bool,
    /// Requests, applied as events at the next cycle (reset first, then
    /// stop, then e-stop: an e-stop in the same cycle always wins).
    pending_reset: bool,
    pending_stop: bool,
    pending_estop: bool,
    /// A reset accepted when asked and refused when applied (an e-stop came).
    refused: Option<ResetRefusal>,
    last_seq: Option<u64>,
    /// Cycles since the last fresh reading.
    stale: u32,
    last_q: Vec<f64>,
    /// Cycles each joint's reading has stayed the same.
    frozen: Vec<u32>,
    /// Fresh readings in a row each joint has been beyond `following_error_rad`.
    following: Vec<u32>,
    /// Tracking error when each joint's reading last changed (rad).
    frozen_error_at: Vec<f64>,
    /// Each joint's speed from its readings, averaged over `frozen_s` (a
    /// first-order average of the position steps: quantisation and noise
    /// average out, a real motion does not), rad/s; and that speed when its
    /// reading froze.
    vel_avg: Vec<f64>,
    frozen_v: Vec<f64>,
    /// Whether each joint's reading has changed since the fault latched.
    moved_since_fault: Vec<bool>,
    hold_q: Vec<f64>,
    /// The hold's torque while a ramp blends it in or out.
    blend: Vec<f64>,
    /// What the session carries under the law for its wearer this cycle (N·m).
    support: Vec<f64>,
    /// The posture the hold keeps: the measured one when the hold began
    /// (the safe state entered, a ramp begun).
    anchor: Vec<f64>,
    anchored: bool,
    /// The valid posture read before this cycle's (the anchor: a fault is often in this cycle's reading).
    prev_q: Vec<f64>,
    have_prev: bool,
    started_valid: bool,
    transitions: Vec<Transition>,
    /// The load beyond the robot's own gravity (the wearer's arm) while
    /// torque flows: a low-pass of the torque sent minus what the hold
    /// carries from its models (gravity, the wearer's passive pull) (N·m).
    load: Vec<f64>,
    /// The hold's bias: the load when the hold took over, then trimmed by
    /// its integral action (N·m).
    bias: Vec<f64>,
    /// The torque sent last cycle (N·m).
    sent: Vec<f64>,
    /// The robot with its wearer's arm, when the session knows the wearer:
    /// the hold compensates the arm's gravity too.
    worn: Option<Model>,
    /// The wearer's passive joint stiffness (N·m/rad, about the robot's zero
    /// posture, as `world::human` models it; 0 without a wearer): the hold
    /// carries that pull too. On PAM-4 it is 1.6 N·m at the elbow at 90°,
    /// more than the hold's soft spring can take up without sagging.
    passive: f64,
    /// This cycle's control word for the device (`device::control`).
    control: u16,
    /// The cycle the brakes were last asked to engage or release.
    brake_asked: u64,
    /// Whether the brakes were asked to be released at the last cycle.
    brakes_released: bool,
    /// Whether the brakes failed to report engaged within `brake_s`.
    brakes_failed: bool,
    /// A fault reset for the device at the next cycle (its rising edge).
    device_fault_reset: bool,
}

/// Time constant of the load estimate (s). ASSUMED: long beside a task's
/// accelerations (a 0.5 Hz sinusoid's inertia averages out), short beside
/// a posture's change of gravity.
const LOAD_TIME_S: f64 = 0.3;

/// The share of a joint's torque limit the hold's bias may reach (the
/// estimate is taken only when the torque was not itself the fault).
const BIAS_SHARE: f64 = 0.5;

/// Mode changes kept before the oldest are dropped (they are also recorded
/// by the session's log).
const TRANSITIONS: usize = 256;

impl Supervisor {
    /// A supervisor enforcing `limits` on `model` at control period `dt`
    /// (s); `brakes`: the device's safe state is torque off with brakes on.
    pub fn new(model: &Model, limits: Limits, dt: f64, brakes: bool) -> Result<Supervisor> {
        limits.check(model)?;
        if !(dt > 0.0 && dt.is_finite()) {
            return Err(Error::argument("dt", format!("control period {dt} must be > 0")));
        }
        let n = model.dof();
        Ok(Supervisor {
            limits,
            brakes,
            dt,
            data: Data::new(model),
            mode: Mode::RampIn,
            fault: None,
            ramp_start: 0,
            started: false,
            start_checked: false,
            fresh: true,
            estop: false,
            stop: false,
            pending_reset: false,
            pending_stop: false,
            pending_estop: false,
            refused: None,
            last_seq: None,
            stale: 0,
            last_q: vec![0.0; n],
            frozen: vec![0; n],
            following: vec![0; n],
            frozen_error_at: vec![0.0; n],
            vel_avg: vec![0.0; n],
            frozen_v: vec![0.0; n],
            moved_since_fault: vec![true; n],
            hold_q: vec![0.0; n],
            blend: vec![0.0; n],
            support: vec![0.0; n],
            anchor: vec![0.0; n],
            anchored: false,
            prev_q: vec![0.0; n],
            have_prev: false,
            started_valid: false,
            transitions: Vec::with_capacity(TRANSITIONS),
            load: vec![0.0; n],
            bias: vec![0.0; n],
            sent: vec![0.0; n],
            worn: None,
            passive: 0.0,
            control: control::SWITCHED_ON,
            brake_asked: 0,
            brakes_released: false,
            brakes_failed: false,
            device_fault_reset: false,
        })
    }

    /// Back to the state of a new supervisor, keeping its limits and the
    /// wearer, without allocating (a device's firmware re-arms its hold in
    /// its loop).
    pub fn restart(&mut self) {
        self.mode = Mode::RampIn;
        self.fault = None;
        self.ramp_start = 0;
        (self.started, self.start_checked, self.fresh) = (false, false, true);
        (self.estop, self.stop) = (false, false);
        (self.pending_reset, self.pending_stop, self.pending_estop) = (false, false, false);
        self.refused = None;
        self.last_seq = None;
        self.stale = 0;
        for v in [&mut self.last_q, &mut self.frozen_error_at, &mut self.hold_q, &mut self.blend, &mut self.anchor] {
            v.fill(0.0);
        }
        for v in [&mut self.prev_q, &mut self.load, &mut self.bias, &mut self.sent] {
            v.fill(0.0);
        }
        for v in [&mut self.vel_avg, &mut self.frozen_v] {
            v.fill(0.0);
        }
        self.frozen.fill(0);
        self.following.fill(0);
        self.moved_since_fault.fill(true);
        (self.anchored, self.have_prev, self.started_valid) = (false, false, false);
        self.transitions.clear();
        self.control = control::SWITCHED_ON;
        self.brake_asked = 0;
        (self.brakes_released, self.brakes_failed, self.device_fault_reset) = (false, false, false);
    }

    /// The person wearing the robot: the hold, the load estimate and the
    /// support under the law carry their arm's gravity (de Leva's segments
    /// from their stature and mass, `world::human`) and passive pull, from
    /// the first cycle on.
    pub fn set_wearer(&mut self, model: &Model, subject: &crate::world::human::Subject, q: &[f64]) -> Result<()> {
        let mut worn = model.clone();
        crate::world::human::attach(&mut worn, subject)?;
        // The hold's gains at the same bandwidth on the worn arm's inertia (at
        // the start posture `q`).
        let m0 = crba(model, &mut self.data, q)?.clone();
        let m1 = crba(&worn, &mut self.data, q)?.clone();
        for i in 0..model.dof() {
            let r = m1[(i, i)] / m0[(i, i)];
            if r.is_finite() && r > 0.0 {
                self.limits.damping[i] *= r;
                self.limits.soft_stiffness[i] *= r;
            }
        }
        self.worn = Some(worn);
        self.passive = subject.stiffness;
        Ok(())
    }

    /// The load the torque carries beyond the robot's own gravity (N·m),
    /// when it is known from elsewhere: a device's firmware taking the arm
    /// over from the runtime knows what it was applying. The next hold
    /// starts from it.
    pub fn set_load(&mut self, load: &[f64]) {
        for (l, v) in self.load.iter_mut().zip(load) {
            *l = if v.is_finite() { *v } else { 0.0 };
        }
    }

    /// The mode now.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The latched fault, if any.
    pub fn fault(&self) -> Option<Fault> {
        self.fault
    }

    /// The mode changes so far (the latest `TRANSITIONS`).
    pub fn transitions(&self) -> &[Transition] {
        &self.transitions
    }

    /// The limits it enforces.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// The control period (s).
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Request an e-stop: the safe state at the next cycle, whatever else
    /// was requested with it.
    pub fn estop(&mut self) {
        self.pending_estop = true;
    }

    /// Request a stop: torque ramps out, then the hold.
    pub fn stop(&mut self) {
        self.pending_stop = true;
    }

    /// Whether a request to reset (accepted by [`Supervisor::request_reset`])
    /// waits for the next cycle.
    pub fn reset_pending(&self) -> bool {
        self.pending_reset
    }

    /// A reset that was accepted when asked but refused at the cycle it was
    /// to apply at (an e-stop came with it), taken once.
    pub fn take_refusal(&mut self) -> Option<ResetRefusal> {
        self.refused.take()
    }

    /// Ask to clear a latched fault (or an e-stop, or a stop): checked now
    /// against `state` (the latest reading) and applied at the next cycle,
    /// when torque ramps in again from the held posture. Refused, with the
    /// reason, while an e-stop is pending, while the fault's cause is still
    /// in the reading, or while the check that tripped has not been able to
    /// run since.
    pub fn request_reset(&mut self, state: &DeviceState) -> std::result::Result<(), ResetRefusal> {
        if self.pending_estop {
            return Err(ResetRefusal::EstopPending);
        }
        if matches!(self.fault, Some(Fault::DeviceFault { .. })) && state.status & status::FAULT != 0 {
            // The device latches its own fault until a fault reset: send one; the reset itself is
            // accepted once the device reports its fault cleared.
            self.device_fault_reset = true;
        }
        self.reset_check(state)?;
        self.pending_reset = true;
        Ok(())
    }

    fn reset_check(&self, s: &DeviceState) -> std::result::Result<(), ResetRefusal> {
        let Some(f) = self.fault else { return Ok(()) };
        let l = &self.limits;
        let (q, qd) = (&s.measurement.q, &s.measurement.qd);
        let persists = match f {
            Fault::DeviceEstop => s.status & status::ESTOP != 0,
            Fault::DeviceFault { .. } => s.status & status::FAULT != 0,
            Fault::LateReading => s.status & status::LATE != 0,
            Fault::SensorInvalid { .. } => q.iter().chain(qd.iter()).any(|v| !v.is_finite()),
            Fault::PositionLimit { joint, .. } => !(q[joint] >= l.lower[joint] && q[joint] <= l.upper[joint]),
            Fault::VelocityLimit { joint, .. } => qd[joint].is_nan() || qd[joint].abs() > l.velocity[joint],
            Fault::HandleOutOfBox { .. } => false,
            _ => false,
        };
        if persists {
            return Err(ResetRefusal::CausePersists(f));
        }
        let not_run = match f {
            // A frozen sensor cannot be seen to work again while the arm is held
            // still: a reset waits for its reading to change.
            Fault::SensorFrozen { joint } => !self.moved_since_fault[joint],
            Fault::Stale { .. } | Fault::SequenceGap { .. } => !self.fresh,
            _ => false,
        };
        if not_run {
            return Err(ResetRefusal::CheckNotRun(f));
        }
        Ok(())
    }

    fn apply_reset(&mut self, cycle: u64, t: f64) {
        self.estop = false;
        self.stop = false;
        self.fault = None;
        self.stale = 0;
        self.frozen.fill(0);
        self.following.fill(0);
        self.frozen_error_at.fill(0.0);
        self.moved_since_fault.fill(true);
        self.ramp_start = cycle;
        self.enter(Mode::RampIn, cycle, t, None);
    }

    /// Requests are events: a reset first, then a stop, then an e-stop, so
    /// that an e-stop asked for in the same cycle as a reset wins.
    fn apply_requests(&mut self, state: &DeviceState, cycle: u64, t: f64) {
        if std::mem::take(&mut self.pending_reset) {
            if self.pending_estop {
                self.refused = Some(ResetRefusal::EstopPending);
            } else {
                match self.reset_check(state) {
                    Ok(()) => self.apply_reset(cycle, t),
                    Err(r) => self.refused = Some(r),
                }
            }
        }
        if std::mem::take(&mut self.pending_stop) {
            self.stop = true;
        }
        if std::mem::take(&mut self.pending_estop) {
            self.estop = true;
        }
    }

    /// The controller's overrun, reported by the session's timing: the
    /// safe state from this cycle's output on.
    pub fn report_overrun(&mut self, cycle: u64, t: f64) {
        self.report(Fault::Overrun, cycle, t);
    }

    /// A fault the session found (its timing, the device's clock): the safe
    /// state from this cycle's output on.
    pub fn report(&mut self, fault: Fault, cycle: u64, t: f64) {
        if !self.started {
            self.started = true;
            self.ramp_start = cycle;
        }
        self.trip(fault, cycle, t);
    }

    fn enter(&mut self, to: Mode, cycle: u64, t: f64, cause: Option<Fault>) {
        if self.mode == to {
            return;
        }
        if self.transitions.len() == TRANSITIONS {
            self.transitions.remove(0);
        }
        self.transitions.push(Transition { cycle, t, from: self.mode, to, cause });
        // The hold anchors afresh where the arm is when it takes over (the ramp out's hold
        // runs on into the stop with the same anchor: no torque step at the end of the ramp).
        if to != Mode::Stopped {
            self.anchored = false;
        }
        // The hold takes over the load the torque was carrying (the wearer's arm),
        // unless the torque itself was the fault (a law that ran away or failed).
        let law_fault = matches!(
            cause,
            Some(
                Fault::VelocityLimit { .. }
                    | Fault::PositionLimit { .. }
                    | Fault::ControllerError
                    | Fault::NonFiniteCommand { .. }
                    | Fault::Overrun
                    | Fault::HandleOutOfBox { .. }
            )
        );
        if law_fault {
            self.bias.fill(0.0);
        } else if matches!(to, Mode::Safe | Mode::RampOut) && matches!(self.mode, Mode::RampIn | Mode::Running) {
            for i in 0..self.bias.len() {
                let cap = BIAS_SHARE * self.limits.torque[i];
                self.bias[i] = if self.load[i].is_finite() { self.load[i].clamp(-cap, cap) } else { 0.0 };
            }
        }
        self.mode = to;
    }

    fn trip(&mut self, fault: Fault, cycle: u64, t: f64) {
        if self.fault.is_none() {
            self.fault = Some(fault);
            self.moved_since_fault.fill(false);
            self.enter(Mode::Safe, cycle, t, Some(fault));
        }
    }

    /// Readings a stretch of `seconds` spans at this rate (at least one).
    fn periods(&self, seconds: f64) -> f64 {
        (seconds / self.dt).max(1.0)
    }

    /// The first fault in this cycle's reading and command (module docs).
    fn detect(&mut self, s: &DeviceState, q_des: &[f64], command: Option<&[f64]>) -> Option<Fault> {
        let l = &self.limits;
        let (q, qd) = (&s.measurement.q, &s.measurement.qd);
        if self.estop {
            return Some(Fault::Estop);
        }
        if s.status & status::LATE != 0 {
            return Some(Fault::LateReading);
        }
        if s.status & status::ESTOP != 0 {
            return Some(Fault::DeviceEstop);
        }
        if s.status & status::FAULT != 0 {
            return Some(Fault::DeviceFault { status: s.status });
        }
        let (stale_limit, gap_limit) = (self.periods(l.stale_s), (l.max_gap_s / self.dt).floor());
        match self.last_seq {
            Some(last) if s.seq == last => {
                self.stale += 1;
                if self.stale as f64 > stale_limit {
                    return Some(Fault::Stale { cycles: self.stale });
                }
            }
            // Wrap-aware: the distance forward from the last sequence number.
            Some(last) => {
                let ahead = s.seq.wrapping_sub(last);
                // Behind the last (or absurdly far ahead): the device restarted or the frame is forged.
                if ahead > (1u64 << 62) {
                    return Some(Fault::SequenceRestart);
                }
                if (ahead - 1) as f64 > gap_limit {
                    return Some(Fault::SequenceGap { missed: ahead - 1 });
                }
                self.stale = 0;
            }
            None => self.stale = 0,
        }
        if let Some(i) = (0..q.len()).find(|&i| !q[i].is_finite() || !qd[i].is_finite()) {
            return Some(Fault::SensorInvalid { joint: i });
        }
        if !self.start_checked {
            self.start_checked = true;
            if let Some(i) = (0..q.len()).find(|&i| (q_des[i] - q[i]).abs() > l.start_tolerance_rad) {
                return Some(Fault::StartMismatch { joint: i, delta: q_des[i] - q[i] });
            }
        }
        let fresh = self.last_seq.is_some_and(|last| s.seq != last);
        if fresh {
            let readings = s.seq.wrapping_sub(self.last_seq.unwrap_or(0)) as f64;
            for i in 0..q.len() {
                let delta = q[i] - self.last_q[i];
                // A joint whose measured speed is over its limit too really moves that fast: a
                // velocity fault below (the readings trusted), not a sensor's.
                if delta.abs() > l.velocity[i] * (readings * self.dt + l.jump_s) && qd[i].abs() <= l.velocity[i] {
                    return Some(Fault::SensorJump { joint: i, delta });
                }
            }
        }
        let frozen_limit = self.periods(l.frozen_s);
        match command {
            None => return Some(Fault::ControllerError),
            Some(c) => {
                if let Some(i) = c.iter().position(|v| !v.is_finite()) {
                    return Some(Fault::NonFiniteCommand { joint: i });
                }
                // Only at full torque: while torque ramps in (or out) a joint
                // may rightly lag a moving reference.
                if fresh && self.mode == Mode::Running {
                    // A reading that does not move while (a) the reference moves away from it: the
                    // tracking error grows by more than `frozen_error` over a frozen stretch; or
                    // (b) the joint was moving when its reading froze, fast enough to go
                    // `frozen_error` in `frozen_s` (its speed from the readings averaged over
                    // `frozen_s`: a joint does not stop dead from that speed within `frozen_s`
                    // under a session's torques). A joint held still on purpose never trips
                    // either; a stuck sensor or a blocked joint does, and both call for a stop.
                    // (The torque sent does not predict the motion well enough: the nominal model
                    // lacks ETS-MARSE's drive inertia and every joint's friction, and a prediction
                    // from it tripped quantised wrist readings at rest; nor does the differenced
                    // velocity of one quantum step.)
                    let span = s.seq.wrapping_sub(self.last_seq.unwrap_or(s.seq)) as f64 * self.dt;
                    let a = span / (l.frozen_s + span);
                    for i in 0..q.len() {
                        let e = q_des[i] - q[i];
                        if q[i] == self.last_q[i] {
                            self.frozen[i] += 1;
                            if self.frozen[i] == 1 {
                                self.frozen_v[i] = self.vel_avg[i];
                            }
                        } else {
                            self.frozen[i] = 0;
                            self.frozen_error_at[i] = e;
                        }
                        let step = (q[i] - self.last_q[i]) / span;
                        if step.is_finite() {
                            self.vel_avg[i] += a * (step - self.vel_avg[i]);
                        }
                        let long = self.frozen[i] as f64 >= frozen_limit;
                        let tracked = (e - self.frozen_error_at[i]).abs() > l.frozen_error;
                        let modelled = self.frozen_v[i].abs() * l.frozen_s > l.frozen_error;
                        if long && (tracked || modelled) {
                            return Some(Fault::SensorFrozen { joint: i });
                        }
                    }
                }
            }
        }
        // While torque flows (the ramps included: a soft law lets the arm sag as its share grows),
        // counted in fresh readings so that the bound is in seconds whatever the rate.
        if fresh && matches!(self.mode, Mode::RampIn | Mode::Running | Mode::RampOut) {
            let window = self.periods(l.following_s);
            for i in 0..q.len() {
                let e = q_des[i] - q[i];
                if e.abs() > l.following_error_rad {
                    self.following[i] += 1;
                    if self.following[i] as f64 > window {
                        return Some(Fault::FollowingError { joint: i, error: e });
                    }
                } else {
                    self.following[i] = 0;
                }
            }
        }
        for i in 0..q.len() {
            if q[i] < l.lower[i] - l.limit_tolerance_rad || q[i] > l.upper[i] + l.limit_tolerance_rad {
                return Some(Fault::PositionLimit { joint: i, q: q[i] });
            }
            if qd[i].abs() > l.velocity[i] {
                return Some(Fault::VelocityLimit { joint: i, qd: qd[i] });
            }
        }
        None
    }

    /// The handle's position when the session has a box and it is outside it.
    fn outside_box(&mut self, model: &Model, state: &DeviceState) -> Option<Fault> {
        let [lo, hi] = self.limits.handle_box?;
        let q = &state.measurement.q;
        if q.iter().any(|v| !v.is_finite()) {
            return None; // SensorInvalid has it
        }
        crate::multibody::kinematics::forward_kinematics(model, &mut self.data, q).ok()?;
        let x = crate::multibody::kinematics::frame_placement(model, &self.data, model.end_effector).ok()?.trans;
        let x = [x.x, x.y, x.z];
        (0..3).any(|k| x[k] < lo[k] || x[k] > hi[k]).then_some(Fault::HandleOutOfBox { x })
    }

    /// Supervise one cycle: `state` is the device's reading, `q_des` the
    /// reference position (rad) the controller tracks, `command` the
    /// controller's joint torque (None if the controller failed); `out`
    /// receives the torque to send. `model` is the nominal model (for the
    /// hold's gravity compensation).
    pub fn supervise(
        &mut self,
        model: &Model,
        cycle: u64,
        state: &DeviceState,
        q_des: &[f64],
        command: Option<&[f64]>,
        out: &mut [f64],
    ) {
        let t = state.measurement.t;
        if !self.started {
            self.started = true;
            self.ramp_start = cycle;
        }
        self.apply_requests(state, cycle, t);
        if let Some(f) = self.detect(state, q_des, command).or_else(|| self.outside_box(model, state)) {
            self.trip(f, cycle, t);
        }
        let valid = state.measurement.q.iter().all(|v| v.is_finite());
        if valid {
            if self.started_valid {
                self.prev_q.copy_from_slice(&self.hold_q);
                self.have_prev = true;
            }
            self.hold_q.copy_from_slice(&state.measurement.q);
            self.started_valid = true;
        }
        let fresh = state.seq != self.last_seq.unwrap_or(state.seq.wrapping_add(1));
        if fresh && valid {
            if self.fault.is_some() {
                for (m, (a, b)) in self.moved_since_fault.iter_mut().zip(state.measurement.q.iter().zip(&self.last_q)) {
                    *m |= a != b;
                }
            }
            self.last_q.copy_from_slice(&state.measurement.q);
        }
        self.fresh = fresh;
        self.last_seq = Some(state.seq);
        if self.stop && matches!(self.mode, Mode::RampIn | Mode::Running) {
            self.ramp_start = cycle;
            self.enter(Mode::RampOut, cycle, t, None);
        }
        // A ramp-in on braked joints first releases the brakes, holding the posture with torque
        // (the hold's), and ramps only once the device reports them released.
        if self.mode == Mode::RampIn && self.brakes && state.status & status::BRAKES_ON != 0 {
            if !self.brakes_released {
                self.brakes_released = true;
                self.brake_asked = cycle;
            }
            if cycle.saturating_sub(self.brake_asked) as f64 * self.dt > self.limits.brake_s {
                self.trip(Fault::BrakeRelease, cycle, t);
            } else {
                self.ramp_start = cycle;
            }
        }
        // Ramps count cycles (the runtime's clock): a device clock that jumps cannot cut one short.
        let elapsed = cycle.saturating_sub(self.ramp_start) as f64 * self.dt;
        match self.mode {
            Mode::Safe | Mode::Stopped => self.hold(model, state, out),
            Mode::RampIn | Mode::Running | Mode::RampOut => {
                // A missing command has tripped ControllerError above; the hold covers it anyway.
                let Some(c) = command else {
                    self.hold(model, state, out);
                    return;
                };
                if self.limits.carry_wearer {
                    self.wearer_support(model);
                } else {
                    self.support.fill(0.0);
                }
                let mut scale = 1.0;
                if self.mode == Mode::RampIn {
                    scale = ramp(elapsed, self.limits.ramp_in_s);
                    if scale >= 1.0 {
                        self.enter(Mode::Running, cycle, t, None);
                    }
                } else if self.mode == Mode::RampOut {
                    scale = 1.0 - ramp(elapsed, self.limits.ramp_out_s);
                }
                // Ramps blend the controller's torque with the safe hold's (gravity
                // compensation, damping), never with zero: the arm does not sag
                // while the torque comes in or goes out.
                // Under the law, the wearer the session was told of (`wearer_support`).
                if scale < 1.0 {
                    let mut h = std::mem::take(&mut self.blend);
                    self.hold(model, state, &mut h);
                    for i in 0..out.len() {
                        out[i] = scale * (c[i] + self.support[i]) + (1.0 - scale) * h[i];
                    }
                    self.blend = h;
                } else {
                    for i in 0..out.len() {
                        out[i] = c[i] + self.support[i];
                    }
                }
                self.soft_zone(state, q_des, out);
                if self.mode == Mode::RampOut && scale <= 0.0 {
                    self.enter(Mode::Stopped, cycle, t, None);
                    self.hold(model, state, out);
                }
            }
        }
        for (i, u) in out.iter_mut().enumerate() {
            let lim = self.limits.torque[i];
            *u = if u.is_finite() { u.clamp(-lim, lim) } else { 0.0 };
        }
        self.control = self.drive_word(state, cycle, out);
        self.track_load(model, state, out);
    }

    /// This cycle's control word for the device (`device::control`): operate
    /// while torque flows (brakes released); in the safe state and stopped,
    /// brakes engaging with the hold's torque until the device reports them
    /// on, then torque off; the device's own quick stop when the fault puts
    /// the runtime's readings in doubt (the link, a sensor, the device's own
    /// fault: its own feedback may still see the arm; the runtime's does not).
    pub fn control(&self) -> u16 {
        self.control
    }

    /// Whether the device's brakes failed to report engaged within
    /// `brake_s` of the safe state asking (the hold keeps the torque on).
    pub fn brakes_failed(&self) -> bool {
        self.brakes_failed
    }

    fn drive_word(&mut self, state: &DeviceState, cycle: u64, out: &mut [f64]) -> u16 {
        let flowing = matches!(self.mode, Mode::RampIn | Mode::Running | Mode::RampOut);
        // Readings in doubt (the link, a sensor, the device's own fault): the device's quick stop,
        // on its own feedback, next to the runtime's sensorless hold.
        let doubt = !self.readings_trusted();
        let mut word = if !flowing && doubt { control::QUICK_STOP } else { control::OPERATE };
        if self.brakes {
            if flowing {
                if !self.brakes_released {
                    self.brakes_released = true;
                    self.brake_asked = cycle;
                }
                word |= control::RELEASE_BRAKES;
            } else {
                if self.brakes_released {
                    self.brakes_released = false;
                    self.brake_asked = cycle;
                    self.brakes_failed = false;
                }
                // Torque goes off only once every brake reports engaged: the arm is never
                // dropped into brakes that are still opening or have failed.
                if state.status & status::BRAKES_ON != 0 {
                    if word == control::OPERATE {
                        out.fill(0.0);
                        word = control::SWITCHED_ON;
                    }
                } else if cycle.saturating_sub(self.brake_asked) as f64 * self.dt > self.limits.brake_s {
                    self.brakes_failed = true;
                }
            }
        }
        if std::mem::take(&mut self.device_fault_reset) {
            word |= control::FAULT_RESET;
        }
        word
    }

    /// The load estimate: while torque flows and the reading is sound, a
    /// low-pass of what was sent minus the robot's own gravity.
    fn track_load(&mut self, model: &Model, state: &DeviceState, out: &[f64]) {
        let flowing = matches!(self.mode, Mode::RampIn | Mode::Running) && self.fault.is_none();
        if flowing && self.fresh && state.measurement.q.iter().all(|v| v.is_finite()) {
            if let Ok(g) = gravity(self.worn.as_ref().unwrap_or(model), &mut self.data, &state.measurement.q) {
                let a = self.dt / (LOAD_TIME_S + self.dt);
                for i in 0..self.load.len() {
                    let carried = g[i] + self.passive * state.measurement.q[i];
                    // What the law pushed against the joint's friction (the model's) is no load
                    // on a held arm: left in, the hold's bias starts that far off, friction keeps
                    // the joint until the integral has taken it back, and the joint then slips
                    // (NUAA-7's shoulder, 1 N·m: 7°/s after an e-stop).
                    let qd = state.measurement.qd[i];
                    let friction = if qd.is_finite() { model.joints[i].drive.friction.torque(qd) } else { 0.0 };
                    self.load[i] += a * (self.sent[i] - carried - friction - self.load[i]);
                }
            }
        }
        self.sent.copy_from_slice(out);
    }

    /// The safe state: a hold of the posture the
    /// hold began at: gravity compensation of the robot and of the wearer's
    /// arm when known, with the wearer's passive pull (at the last valid
    /// posture), a spring back to that posture (`soft_stiffness`: 5 Hz at
    /// the joint's own inertia) and damping. The spring carries what the
    /// robot's model does not know — the wearer's arm: with gravity
    /// compensation and damping alone a patient's forearm sagged 5°/s out of
    /// their range after an e-stop (the console's browser test).
    fn hold(&mut self, model: &Model, state: &DeviceState, out: &mut [f64]) {
        let q = &state.measurement.q;
        let valid = q.iter().all(|v| v.is_finite());
        if !self.anchored && (self.have_prev || valid) {
            // The posture before this cycle's reading, which may be the faulty one (a spike).
            self.anchor.copy_from_slice(if self.have_prev { &self.prev_q } else { q });
            // A hold never keeps a joint past the session's range: the anchor is taken back inside it.
            for i in 0..self.anchor.len() {
                self.anchor[i] = self.anchor[i].clamp(self.limits.lower[i], self.limits.upper[i]);
            }
            self.anchored = true;
        }
        let trusted = self.readings_trusted();
        let g = match gravity(self.worn.as_ref().unwrap_or(model), &mut self.data, &self.hold_q) {
            Ok(g) => g,
            Err(_) => {
                out.fill(0.0);
                return;
            }
        };
        // Damping acts on a fresh velocity only: a stale one would push the
        // arm along for as long as the link is down.
        // The spring, like the damping, acts on a fresh, valid reading only, and not at all once a
        // fault has put the readings in doubt (a stale, jumping, frozen or invalid sensor, a late or
        // faulty device): pulling towards a posture measured by a bad sensor moves the arm.
        let spring = self.anchored && valid && self.fresh && trusted;
        // Integral action only while holding (not in a ramp, where the law carries the load).
        let integrate = spring && matches!(self.mode, Mode::Safe | Mode::Stopped);
        let l = &self.limits;
        for i in 0..out.len() {
            let qd = state.measurement.qd[i];
            if integrate {
                let cap = BIAS_SHARE * l.torque[i];
                let ki = l.soft_stiffness[i] / l.hold_integral_s;
                self.bias[i] = (self.bias[i] + self.dt * ki * (self.anchor[i] - q[i])).clamp(-cap, cap);
            }
            let carried = g[i] + self.passive * self.hold_q[i];
            out[i] = carried + self.bias[i] - if qd.is_finite() && self.fresh { l.damping[i] * qd } else { 0.0 };
            if spring {
                out[i] += l.soft_stiffness[i] * (self.anchor[i] - q[i]);
            }
        }
    }

    /// What the session carries under the law for the wearer it was told
    /// of, into `support`: their arm's weight, which the law's model (the
    /// robot's) lacks, and their passive pull — what the hold carries, so
    /// that neither ramp nor fault hands the arm's weight over to a law that
    /// does not know it (PAM-4's elbow dropped at 2.5 rad/s as its ramp-in
    /// ended). At the last valid posture; zero without a wearer. The law
    /// still carries the robot.
    fn wearer_support(&mut self, model: &Model) {
        let Some(worn) = self.worn.as_ref() else {
            self.support.fill(0.0);
            return;
        };
        let q = &self.hold_q;
        match gravity(worn, &mut self.data, q) {
            Ok(g) => self.support.copy_from_slice(g.as_slice()),
            Err(_) => return self.support.fill(0.0),
        }
        match gravity(model, &mut self.data, q) {
            Ok(g) => {
                for i in 0..self.support.len() {
                    self.support[i] += self.passive * q[i] - g[i];
                }
            }
            Err(_) => self.support.fill(0.0),
        }
    }

    /// Whether the latched fault (if any) leaves the readings trustworthy.
    fn readings_trusted(&self) -> bool {
        match self.fault {
            None => true,
            Some(f) => matches!(
                f,
                Fault::Estop
                    | Fault::DeviceEstop
                    | Fault::ControllerError
                    | Fault::NonFiniteCommand { .. }
                    | Fault::PositionLimit { .. }
                    | Fault::VelocityLimit { .. }
                    | Fault::Overrun
                    | Fault::HandleOutOfBox { .. }
                    | Fault::FollowingError { .. }
            ),
        }
    }

    /// Inside the soft zone before a limit: a spring growing to the limit
    /// (on the depth beyond the reference's own depth in the zone) and
    /// damping of the motion towards it.
    fn soft_zone(&self, state: &DeviceState, q_des: &[f64], out: &mut [f64]) {
        let l = &self.limits;
        if l.soft_zone_rad <= 0.0 {
            return;
        }
        for i in 0..out.len() {
            let (q, qd) = (state.measurement.q[i], state.measurement.qd[i]);
            let (zone_lo, zone_hi) = (l.lower[i] + l.soft_zone_rad, l.upper[i] - l.soft_zone_rad);
            // The reference's own depth in the zone is allowed; a reference
            // beyond the limit (outside the patient's range) loses that
            // allowance over one zone width, continuously.
            let allowed = |past_zone: f64| {
                let z = l.soft_zone_rad;
                if past_zone <= z {
                    past_zone.max(0.0)
                } else {
                    (2.0 * z - past_zone).max(0.0)
                }
            };
            let r = if q_des[i].is_finite() { q_des[i] } else { q };
            let below = zone_lo - q;
            let above = q - zone_hi;
            if below > 0.0 {
                let depth = (below - allowed(zone_lo - r)).max(0.0);
                out[i] += l.soft_stiffness[i] * depth - if qd < 0.0 { l.damping[i] * qd } else { 0.0 };
            } else if above > 0.0 {
                let depth = (above - allowed(r - zone_hi)).max(0.0);
                out[i] -= l.soft_stiffness[i] * depth + if qd > 0.0 { l.damping[i] * qd } else { 0.0 };
            }
        }
    }
}

/// A smooth ramp 0 → 1 over `duration` s (minimum-jerk), 1 when duration is 0.
fn ramp(elapsed: f64, duration: f64) -> f64 {
    if duration <= 0.0 || elapsed >= duration {
        return 1.0;
    }
    let s = (elapsed / duration).max(0.0);
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}
