//! A session: the per-sample control loop (`sim::ControlLoop`, the same code
//! a batch trial runs) driven against a device, cycle by cycle, with the
//! safety supervisor between the law and the actuators:
//!
//! read the device → sense, interact, reference → control → supervise →
//! actuate, limit → write the device.
//!
//! `cycle` does one of them; the caller paces it (a real-time thread at the
//! device's rate, or as fast as possible against the simulated device).

use super::device::{CommandInterface, Device, DeviceState, Lifecycle};
use super::supervisor::{Limits, Mode, Supervisor};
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
    /// The device's time (s).
    pub t: f64,
    /// The supervisor's mode after this cycle.
    pub mode: Mode,
    /// Whether the controller failed this cycle (the supervisor took over).
    pub controller_failed: bool,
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
    t0: Option<f64>,
    /// The control stage's budget (s; 0: unchecked).
    overrun: f64,
    /// Paused: the reference held still (the supervisor, limits and
    /// watchdogs run as ever).
    paused: bool,
    /// Time spent paused (s): the reference's clock runs this much behind.
    paused_s: f64,
    /// The device time the current pause began at.
    pause_t: Option<f64>,
    /// Cycles spent paused.
    paused_cycles: u64,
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
            t0: None,
            overrun,
            paused: false,
            paused_s: 0.0,
            pause_t: None,
            paused_cycles: 0,
        })
    }

    /// One cycle (module docs). A device error is returned after the
    /// supervisor has gone to the safe state; a controller error is not an
    /// error of the session: the supervisor takes over and says why.
    pub fn cycle(&mut self) -> Result<CycleReport> {
        let k = self.cycle;
        self.device.read(&mut self.state)?;
        // Session time: from the first reading, whatever the device's clock
        // (an embedded controller's uptime); the device's own stays in `timestamp_s`.
        let t0 = *self.t0.get_or_insert(self.state.measurement.t);
        self.state.measurement.t -= t0;
        let t = self.state.measurement.t;
        self.lp.measurement_mut().copy_from(&self.state.measurement);
        let started = thread_cpu_s();
        // Paused time in the device's own clock, so the reference resumes
        // exactly where it was held whatever the cycles' jitter.
        let clock = match (self.paused, self.pause_t) {
            (true, None) => {
                self.pause_t = Some(t);
                ReferenceClock::Held
            }
            (true, Some(_)) => ReferenceClock::Held,
            (false, Some(tp)) => {
                self.paused_s += t - tp;
                self.pause_t = None;
                ReferenceClock::At(t - self.paused_s)
            }
            (false, None) => ReferenceClock::At(t - self.paused_s),
        };
        if self.paused {
            self.paused_cycles += 1;
        }
        let ok = self.lp.step1_at(k as usize, t, clock).and_then(|_| self.lp.control_stage()).is_ok();
        if self.overrun > 0.0 && thread_cpu_s() - started > self.overrun {
            self.supervisor.report_overrun(k, t);
        }
        if ok {
            self.raw.copy_from_slice(self.lp.command());
        } else {
            self.raw.fill(f64::NAN);
        }
        let command = if ok { Some(&self.raw[..]) } else { None };
        let q_des = self.lp.desired().0;
        self.supervisor.supervise(self.lp.nominal(), k, &self.state, q_des, command, &mut self.supervised);
        self.lp.command_mut().copy_from_slice(&self.supervised);
        let out = self.lp.output_stage();
        self.device.write(out)?;
        self.cycle += 1;
        self.failed = !ok;
        Ok(CycleReport { cycle: k, t, mode: self.supervisor.mode(), controller_failed: !ok })
    }

    /// The supervisor (mode, fault, transitions, limits).
    pub fn supervisor(&self) -> &Supervisor {
        &self.supervisor
    }

    /// E-stop: the safe state from the next cycle on.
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

    /// Clear a latched fault; torque ramps in again.
    pub fn reset_fault(&mut self) {
        let t = self.state.measurement.t;
        self.supervisor.reset(self.cycle, t);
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
