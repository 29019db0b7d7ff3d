//! A session: the per-sample control loop (`sim::ControlLoop`, the same code
//! a batch trial runs) driven against a device, cycle by cycle, with the
//! safety supervisor between the law and the actuators:
//!
//! read the device → sense, interact, reference → control → supervise →
//! actuate, limit → write the device.
//!
//! `cycle` does one of them; the caller paces it (a real-time thread at the
//! device's rate, or as fast as possible against the simulated device).

use super::approach::Approach;
use super::clock::RefClock;
use super::device::{CommandInterface, Device, DeviceInfo, DeviceState, Lifecycle};
use super::supervisor::{Fault, Limits, Mode, ResetRefusal, Supervisor};
use crate::control::Controller;
use crate::error::{Error, Result};
use crate::multibody::model::Model;
use crate::reference::active::ActiveReference;
use crate::reference::trajectory::Task;
use crate::sim::control_loop::{Actuation, ControlLoop, ReferenceClock};

/// This thread's CPU time (s). The overrun check times the control stage
/// on it, not on the wall clock: a law too slow for its rate is a fault of
/// the session; the thread being preempted (a virtual machine's stalls, a
/// loaded test machine) is not the law's and is caught by the deadline
/// accounting and the link checks instead.
fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: a valid pointer to a timespec; the clock exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// One cycle's outcome, for the caller's status line and record.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CycleReport {
    /// Cycle index.
    pub cycle: u64,
    /// The session's time (s): the cycle's index × the period.
    pub t: f64,
    /// The supervisor's mode after this cycle.
    pub mode: Mode,
    /// Whether the controller failed this cycle (the supervisor took over).
    pub controller_failed: bool,
}

/// Largest difference (in periods) between the device's timestamp step and
/// the readings' sequence step at the declared rate, before its clock is a
/// fault: ASSUMED half a period (a clock at the declared rate steps by one
/// period per reading, give or take its jitter).
pub const CLOCK_TOLERANCE_PERIODS: f64 = 0.5;

/// Margin of the task's speed envelope: a joint may move this much faster
/// than the task's own peak speed (the law correcting an error, an
/// approach, a joint the task holds still shaken by the others) before it
/// is a fault. ASSUMED: 1.5× the task's peak plus 90°/s (at default gains
/// on NUAA-7, worn, joints the task holds still reach 65°/s under CTC).
pub const ENVELOPE_FACTOR: f64 = 1.5;
/// See [`ENVELOPE_FACTOR`] (rad/s).
pub const ENVELOPE_MARGIN: f64 = 90.0 * std::f64::consts::PI / 180.0;

/// The session's limits are the intersection of the robot's and the
/// patient's (`limits`) with what the device declares: a narrower range, a
/// lower speed or effort is enforced by the supervisor, and so what is
/// recorded is what the device was sent.
fn intersect_device(info: &DeviceInfo, model: &Model, limits: &mut Limits) -> Result<()> {
    for (i, d) in info.joint_limits.iter().enumerate().take(limits.lower.len()) {
        limits.lower[i] = limits.lower[i].max(d[0]);
        limits.upper[i] = limits.upper[i].min(d[1]);
        limits.velocity[i] = limits.velocity[i].min(d[2]);
        limits.torque[i] = limits.torque[i].min(d[3]);
        if limits.lower[i] >= limits.upper[i] {
            return Err(Error::argument(
                "device",
                format!(
                    "{}: joint '{}' range [{}, {}] rad leaves nothing of the session's",
                    info.name, model.joints[i].name, d[0], d[1]
                ),
            ));
        }
    }
    for (i, e) in info.effort_limit.iter().enumerate().take(limits.torque.len()) {
        limits.torque[i] = limits.torque[i].min(*e);
    }
    Ok(())
}

/// A task is refused before any motion if it needs a joint faster than the
/// session allows (the robot's, the patient's and the device's limit): it
/// would trip the speed limit as soon as the arm follows it, after the
/// ramp-in has set it moving. The error names the joint and both speeds.
fn check_task_speed(model: &Model, peak: &[f64], velocity: &[f64]) -> Result<()> {
    for (i, (p, v)) in peak.iter().zip(velocity).enumerate() {
        if p > v {
            return Err(Error::argument(
                "task",
                format!(
                    "joint '{}' needs {:.0}°/s at its fastest, above the session's speed limit of {:.0}°/s \
                     (the robot's, the patient's and the device's); slow the task down",
                    model.joints[i].name,
                    p.to_degrees(),
                    v.to_degrees()
                ),
            ));
        }
    }
    Ok(())
}

/// Tighten the velocity limits to the task's envelope: `ENVELOPE_FACTOR` ×
/// its peak speed per joint + `ENVELOPE_MARGIN`. A law that runs away is
/// then caught at the speed the task never needs, long before the robot's
/// own limit.
fn speed_envelope(peak: &[f64], velocity: &mut [f64]) {
    for (v, p) in velocity.iter_mut().zip(peak) {
        *v = v.min(ENVELOPE_FACTOR * p + ENVELOPE_MARGIN);
    }
}

/// A controller driving a device behind the supervisor (module docs).
pub struct Session<'a, D: Device + ?Sized = dyn Device> {
    lp: ControlLoop<'a>,
    device: &'a mut D,
    supervisor: Supervisor,
    state: DeviceState,
    supervised: Vec<f64>,
    raw: Vec<f64>,
    cycle: u64,
    failed: bool,
    dt: f64,
    /// The overrun budget (s of the thread's CPU time; 0: unchecked).
    overrun: f64,
    /// Paused: the reference held still (the supervisor, limits and
    /// watchdogs run as ever).
    paused: bool,
    /// Cycles spent paused.
    paused_cycles: u64,
    /// The reference's clock: stands still while held, leads in when motion starts.
    clock: RefClock,
    /// Whether the reference stood still last cycle.
    holding: bool,
    /// The approach planned at a reset, and its buffers.
    approach: Approach,
    target: [Vec<f64>; 3],
    /// The last fresh reading's (sequence, device timestamp), for the clock check.
    device_clock: Option<(u64, f64)>,
}

impl<'a, D: Device + ?Sized> Session<'a, D> {
    /// Configure and activate `device` for `nominal`, check the controller's
    /// needs against what the device provides (an error names the missing
    /// input), and set up the loop and the supervisor with `limits`.
    pub fn new(
        nominal: &'a Model,
        controller: &'a mut dyn Controller,
        task: &'a Task,
        active: Option<&'a mut ActiveReference>,
        device: &'a mut D,
        limits: Limits,
    ) -> Result<Session<'a, D>> {
        let joints: Vec<String> = nominal.joints.iter().map(|j| j.name.clone()).collect();
        if device.lifecycle() == Lifecycle::Unconfigured {
            device.configure()?;
        }
        let info = device.info().clone();
        info.check_joints(&joints)?;
        let actuation = match &info.command {
            CommandInterface::Torque => Actuation::Torque { effort: info.effort_limit.clone() },
            CommandInterface::MusclePressure(m) => Actuation::Muscles(m.clone()),
            CommandInterface::Position => {
                return Err(Error::argument(
                    "device",
                    format!("{} accepts joint positions only; {} commands joint torque", info.name, controller.name()),
                ))
            }
        };
        let dt = 1.0 / info.rate_hz;
        let overrun = limits.overrun_periods * dt;
        // The caller's limits must fit the robot (an error names the field);
        // the device's declared ones then narrow them.
        limits.check(nominal)?;
        let mut limits = limits;
        intersect_device(&info, nominal, &mut limits)?;
        if active.is_some() {
            // The reference follows the patient: a tracking error is theirs to make.
            limits.following_error_rad = f64::INFINITY;
        }
        if active.is_none() {
            let peak = task.peak_speed(nominal.dof());
            check_task_speed(nominal, &peak, &limits.velocity)?;
            speed_envelope(&peak, &mut limits.velocity);
        }
        let supervisor = Supervisor::new(nominal, limits, dt, info.brakes)?;
        let lp = ControlLoop::new(nominal, controller, task, active, actuation, dt, info.interfaces())?;
        device.activate()?;
        let n = nominal.dof();
        Ok(Session {
            lp,
            device,
            supervisor,
            state: DeviceState::new(n),
            supervised: vec![0.0; n],
            raw: vec![0.0; n],
            cycle: 0,
            failed: false,
            dt,
            overrun,
            paused: false,
            paused_cycles: 0,
            clock: RefClock::new(),
            holding: false,
            approach: Approach::new(n),
            target: [vec![0.0; n], vec![0.0; n], vec![0.0; n]],
            device_clock: None,
        })
    }

    /// The device's clock against its declared rate: a fresh reading's
    /// timestamp must step by its sequence step × the period, within
    /// [`CLOCK_TOLERANCE_PERIODS`]; a clock that stands still, runs
    /// backwards, jumps or runs at another rate is a fault. The session's
    /// own time is the cycle count × the period, so the device's clock never
    /// drives the reference or the ramps.
    fn check_clock(&mut self) -> Option<f64> {
        let (seq, ts) = (self.state.seq, self.state.timestamp_s);
        let prev = self.device_clock;
        match prev {
            Some((s0, _)) if s0 == seq => return None,
            _ => self.device_clock = Some((seq, ts)),
        }
        let (s0, t0) = prev?;
        let steps = seq.wrapping_sub(s0);
        if steps > 1 << 62 {
            return None; // the supervisor's sequence check has it
        }
        let step = ts - t0;
        let expected = steps as f64 * self.dt;
        (!(step.is_finite() && (step - expected).abs() <= CLOCK_TOLERANCE_PERIODS * self.dt)).then_some(step)
    }

    /// One cycle (module docs). A device error is returned after the
    /// supervisor has gone to the safe state; a controller error is not an
    /// error of the session: the supervisor takes over and says why.
    pub fn cycle(&mut self) -> Result<CycleReport> {
        let k = self.cycle;
        self.device.read(&mut self.state)?;
        // The session's time is the runtime's: cycles × period. The device's
        // timestamp (kept in `timestamp_s`) is checked, never trusted.
        let t = k as f64 * self.dt;
        self.state.measurement.t = t;
        let clock_fault = self.check_clock();
        self.lp.measurement_mut().copy_from(&self.state.measurement);
        let started = thread_cpu_s();
        // The reference's clock stands still while paused, in the safe state,
        // stopped, and during an approach: a reset resumes where it froze.
        // And while torque ramps out: the hold the law fades into keeps the
        // posture the ramp began at, so a reference running on would pull the
        // law away from it (PAM-4's worn elbow drifted 30° off by the end of a
        // stop's ramp, a following error), as a pause freezes it at once.
        let held = matches!(self.supervisor.mode(), Mode::Safe | Mode::Stopped);
        if self.supervisor.reset_pending() && held {
            self.plan_approach();
        }
        let ramping_out = self.supervisor.mode() == Mode::RampOut;
        let hold_ref = self.paused || held || ramping_out || self.approach.active();
        // Motion starts (the session, a resume, an approach's end): through a lead-in.
        let starts = if k == 0 { self.supervisor.limits().ramp_in_s > 0.0 } else { self.holding && !hold_ref };
        if starts && !self.lp.has_active() {
            self.lead_in();
        }
        self.holding = hold_ref;
        let dt = self.dt;
        let clock = if hold_ref { ReferenceClock::Held } else { ReferenceClock::At(self.clock.now(dt)) };
        if self.paused {
            self.paused_cycles += 1;
        }
        let mut ok = self.lp.step1_at(k as usize, t, clock).is_ok();
        if ok && self.approach.active() && !self.paused {
            let (q, qd, qdd) = self.lp.desired_mut();
            self.approach.next(q, qd, qdd);
        } else if ok && !hold_ref && self.clock.leading() {
            let (rho, rho_dot) = self.clock.rate(dt);
            let (_, qd, qdd) = self.lp.desired_mut();
            for i in 0..qd.len() {
                qdd[i] = rho * rho * qdd[i] + rho_dot * qd[i];
                qd[i] *= rho;
            }
        }
        ok = ok && self.lp.control_stage().is_ok();
        if !hold_ref {
            self.clock.advance(dt);
        }
        if self.overrun > 0.0 && thread_cpu_s() - started > self.overrun {
            self.supervisor.report_overrun(k, t);
        }
        if let Some(step) = clock_fault {
            self.supervisor.report(Fault::DeviceClock { step_s: step }, k, t);
        }
        if ok {
            self.raw.copy_from_slice(self.lp.command());
        } else {
            self.raw.fill(f64::NAN);
        }
        let command = if ok { Some(&self.raw[..]) } else { None };
        let q_des = self.lp.desired().0;
        self.supervisor.supervise(self.lp.nominal(), k, &self.state, q_des, command, &mut self.supervised);
        if self.supervisor.mode() == Mode::Safe {
            self.approach.cancel();
        }
        self.lp.command_mut().copy_from_slice(&self.supervised);
        let out = self.lp.output_stage();
        self.device.write(out, self.supervisor.control())?;
        self.cycle += 1;
        self.failed = !ok;
        Ok(CycleReport { cycle: k, t, mode: self.supervisor.mode(), controller_failed: !ok })
    }

    /// The move back to the frozen reference: from rest at the reading to
    /// rest at the reference's position at the time it froze (the lead-in
    /// then takes it up to the task's speed).
    fn plan_approach(&mut self) {
        let [q1, v1, a1] = &mut self.target;
        self.lp.sample_reference(self.clock.now(self.dt), q1, v1, a1);
        v1.fill(0.0);
        a1.fill(0.0);
        let l = self.supervisor.limits();
        let (speed, jerk) = (l.approach_speed, l.approach_jerk);
        let q0 = &self.state.measurement.q;
        if q0.iter().all(|v| v.is_finite()) {
            self.approach.plan(q0, [q1, v1, a1], self.dt, speed, jerk);
        }
    }

    /// A lead-in from the present task time, long enough for the task's
    /// speed there (module docs of `clock`).
    fn lead_in(&mut self) {
        let [q1, v1, a1] = &mut self.target;
        self.lp.sample_reference(self.clock.now(self.dt), q1, v1, a1);
        let speed = v1.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let l = self.supervisor.limits();
        let t = RefClock::lead_in_duration(l.ramp_in_s, speed, l.approach_jerk);
        self.clock.lead_in(t, self.dt);
    }

    /// The supervisor (mode, fault, transitions, limits).
    pub fn supervisor(&self) -> &Supervisor {
        &self.supervisor
    }

    /// The person wearing the robot (their stature and mass): the
    /// supervisor carries their arm's weight and passive pull, in the hold
    /// and under the law. Before the first cycle.
    pub fn set_wearer(&mut self, subject: &crate::world::human::Subject) -> Result<()> {
        let n = self.lp.nominal().dof();
        let (mut q, mut qd, mut qdd) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        self.lp.sample_reference(0.0, &mut q, &mut qd, &mut qdd);
        self.supervisor.set_wearer(self.lp.nominal(), subject, &q)
    }

    /// The supervisor, to take a refused reset's reason.
    pub fn supervisor_mut(&mut self) -> &mut Supervisor {
        &mut self.supervisor
    }

    /// E-stop: the safe state at the next cycle, whatever else is
    /// requested with it.
    pub fn estop(&mut self) {
        self.supervisor.estop();
    }

    /// Stop: torque ramps out, then the hold.
    pub fn stop(&mut self) {
        self.supervisor.stop();
    }

    /// Pause: the reference holds still where it is from the next cycle
    /// (the robot holds the posture); the session's clock for its planned
    /// length stops too. Safety runs unchanged.
    pub fn pause(&mut self) {
        self.paused = true;
    }

    /// Resume: the reference goes on from where it was held.
    pub fn resume(&mut self) {
        self.paused = false;
    }

    /// Whether the session is paused.
    pub fn paused(&self) -> bool {
        self.paused
    }

    /// Cycles run paused (not counted in the session's planned length).
    pub fn paused_cycles(&self) -> u64 {
        self.paused_cycles
    }

    /// The task time the reference has reached (s): the session's progress
    /// through its task.
    pub fn reference_time(&self) -> f64 {
        self.clock.now(self.dt)
    }

    /// Whether a planned approach to the reference is under way.
    pub fn approaching(&self) -> bool {
        self.approach.active()
    }

    /// Ask to clear a latched fault (an e-stop, a stop): refused, with the
    /// reason, while its cause persists or an e-stop is pending; else at the
    /// next cycle torque ramps in and the arm moves from the held posture
    /// back to the frozen reference along a planned approach.
    pub fn reset_fault(&mut self) -> std::result::Result<(), ResetRefusal> {
        self.supervisor.request_reset(&self.state)
    }

    /// The torque the supervisor let through last cycle (N·m).
    pub fn supervised(&self) -> &[f64] {
        &self.supervised
    }

    /// The controller's torque last cycle (N·m; NaN where it failed).
    pub fn controller_command(&self) -> &[f64] {
        &self.raw
    }

    /// Whether the controller failed last cycle.
    pub fn controller_failed(&self) -> bool {
        self.failed
    }

    /// Last cycle's reference: position, velocity, acceleration.
    pub fn desired(&self) -> (&[f64], &[f64], &[f64]) {
        self.lp.desired()
    }

    /// Last cycle's reading.
    pub fn state(&self) -> &DeviceState {
        &self.state
    }

    /// Cycles run.
    pub fn cycles(&self) -> u64 {
        self.cycle
    }

    /// The device (read-only: what it reports between cycles).
    pub fn device(&self) -> &D {
        self.device
    }

    /// The device, to reconfigure it between cycles (fault injection in tests and soaks).
    pub fn device_mut(&mut self) -> &mut D {
        self.device
    }

    /// Deactivate the device (after a stop or a fault).
    pub fn close(self) -> Result<()> {
        self.device.deactivate()
    }
}
