//! A session on a thread of its own: the real-time loop owns the robot, the
//! controller, the task and the device for the session's life; the caller
//! (the non-real-time side: Python, the command line, the console) reads
//! the status and sends e-stop, stop and reset through atomics, so the loop
//! never waits on a lock.

use std::sync::atomic::{AtomicBool, AtomicU64, AtomicU8, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use super::device::Device;
use super::realtime::{run_with, RtConfig, RtReport};
use super::record::{CycleRecord, RecordConfig, RecordSummary, Recorder};
use super::session::Session;
use super::supervisor::{Fault, Limits, Mode, ResetRefusal, Transition};
use super::udp::UdpDevice;
use super::SimDevice;
use crate::control::Controller;
use crate::error::{Error, Result};
use crate::multibody::model::Model;
use crate::reference::active::ActiveReference;
use crate::reference::trajectory::Task;
use crate::sim::trial::PatientSpec;
use crate::world::human::Subject;
use crate::world::scenario::Scenario;

/// Which device a session drives.
// Made once per session and moved into its thread: the variants' sizes do not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
pub enum DeviceSpec {
    /// The simulated device with this scenario and seed.
    Sim {
        /// The scenario of the truth plant.
        scenario: Scenario,
        /// Its seed.
        seed: u64,
        /// The person wearing it (their arm's dynamics, spasticity), if any.
        subject: Option<Subject>,
        /// A virtual patient pushing the handle (active modes), if any.
        patient: Option<PatientSpec>,
    },
    /// A device speaking the protocol at this address (e.g. `127.0.0.1:9870`).
    Udp {
        /// Address and port.
        addr: String,
        /// The pre-shared key: every frame authenticated (`auth`).
        key: Option<crate::runtime::auth::PresharedKey>,
    },
}

/// How a session's controller is built: its control rate, its position
/// filter, how velocities are measured (`control::params::BuildContext`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControllerSetting {
    /// Control rate (Hz).
    pub rate_hz: f64,
    /// Cut-off of the positions' Butterworth filter (rad/s), if any.
    pub filter_cutoff: Option<f64>,
    /// How velocities are measured.
    pub velocity: crate::control::tde::Velocity,
    /// The actuator's own lag (s).
    pub actuator_lag_s: f64,
}

impl ControllerSetting {
    /// What a law's builder gets in this setting, for `model` from `q0`.
    pub fn context<'a>(&self, model: &'a Model, q0: &'a [f64]) -> crate::control::BuildContext<'a> {
        crate::control::BuildContext {
            model,
            control_rate_hz: self.rate_hz,
            filter_cutoff: self.filter_cutoff,
            velocity: self.velocity,
            q0,
            actuator_lag_s: self.actuator_lag_s,
        }
    }
}

impl DeviceSpec {
    /// The batch trial of `task` on the simulated device (an error for a
    /// real one): the one assembly a sim session's device comes from.
    pub fn trial<'m>(&self, model: &'m Model, task: &Task) -> Result<crate::sim::trial::Trial<'m>> {
        match self {
            DeviceSpec::Sim { scenario, seed, subject, patient } => {
                crate::sim::trial::TrialBuilder::new(model, scenario.clone(), subject.clone(), *seed)?.build(
                    task.clone(),
                    None,
                    patient.as_ref(),
                )
            }
            DeviceSpec::Udp { addr, .. } => {
                Err(Error::argument("device", format!("udp://{addr} is a real device; it has no trial")))
            }
        }
    }

    /// How the controller of a session on this device is built: the batch
    /// trial's setting on the simulated device (its scenario's rate and
    /// sensors), so the session and the trial run the same law; the robot's
    /// defaults (at `rate_hz`, when the caller knows it) on a real one.
    pub fn controller_setting(&self, model: &Model, task: &Task, rate_hz: Option<f64>) -> Result<ControllerSetting> {
        if matches!(self, DeviceSpec::Sim { .. }) {
            let trial = self.trial(model, task)?;
            let c = trial.controller_context();
            return Ok(ControllerSetting {
                rate_hz: c.control_rate_hz,
                filter_cutoff: c.filter_cutoff,
                velocity: c.velocity,
                actuator_lag_s: c.actuator_lag_s,
            });
        }
        let d = crate::world::scenario::robot_defaults(model)?;
        Ok(ControllerSetting {
            rate_hz: rate_hz.unwrap_or(d.control_rate_hz),
            filter_cutoff: d.sensors.butterworth,
            velocity: crate::control::tde::Velocity::Differenced { cutoff_hz: d.sensors.velocity_cutoff_hz },
            actuator_lag_s: d.actuator.lag(),
        })
    }

    /// The one parser of a device's address: `sim` (the simulated device with
    /// `sim`'s scenario, seed and wearer) or `udp://HOST:PORT`, optionally
    /// `udp://HOST:PORT?key=FILE` (a pre-shared key in hex: every frame
    /// authenticated). The key file is read now, so a bad one is an error
    /// naming it before any work.
    pub fn parse(text: &str, sim: impl FnOnce() -> DeviceSpec) -> Result<DeviceSpec> {
        let bad =
            |why: &str| Error::argument("device", format!("'{text}' {why}; use 'sim' or 'udp://HOST:PORT[?key=FILE]'"));
        if text == "sim" {
            return Ok(sim());
        }
        let rest = text.strip_prefix("udp://").ok_or_else(|| bad("is not a device"))?;
        let (addr, query) = match rest.split_once('?') {
            Some((a, q)) => (a, Some(q)),
            None => (rest, None),
        };
        addr.parse::<std::net::SocketAddr>().map_err(|e| bad(&format!("has no HOST:PORT ({e})")))?;
        let key = match query {
            None => None,
            Some(q) => {
                let path = q.strip_prefix("key=").ok_or_else(|| bad(&format!("has an unknown option '{q}'")))?;
                Some(crate::runtime::auth::PresharedKey::from_file(std::path::Path::new(path))?)
            }
        };
        Ok(DeviceSpec::Udp { addr: addr.to_string(), key })
    }
}

/// How a session runs.
#[derive(Clone, Debug, PartialEq)]
pub struct RunConfig {
    /// Length (s).
    pub seconds: f64,
    /// Ask for SCHED_FIFO.
    pub fifo: bool,
    /// Lock the process's memory (`mlockall`) as well. A small process (the
    /// command line) locks in a few ms; a large one (a web console: NumPy,
    /// Matplotlib, a web server) took 50 ms, and then relies on the loop's
    /// memory being touched before the first cycle instead.
    pub lock_memory: bool,
    /// Spin this long (ns) before each deadline (see [`RtConfig::spin_ns`]).
    pub spin_ns: i64,
    /// What to record and stream (nothing by default).
    pub record: RecordConfig,
    /// How long (s) a session in the safe state waits for a reset before it
    /// ends (0: it ends at once; a console keeps it open for the therapist).
    /// Time in the safe state counts against [`MAX_PAUSE_S`] with pauses.
    pub safe_wait_s: f64,
}

impl RunConfig {
    /// `seconds` under the default scheduler, nothing recorded.
    pub fn seconds(seconds: f64) -> RunConfig {
        RunConfig {
            seconds,
            fifo: false,
            lock_memory: false,
            spin_ns: 0,
            record: RecordConfig::default(),
            safe_wait_s: 0.0,
        }
    }
}

/// The status the loop publishes every cycle.
#[derive(Default)]
struct Shared {
    cycle: AtomicU64,
    mode: AtomicU8,
    misses: AtomicU64,
    last_cycle_ns: AtomicU64,
    dropped: AtomicU64,
    /// The largest |q_des − q_meas| over joints last cycle (f64 bits, rad).
    error: AtomicU64,
    estop: AtomicBool,
    stop: AtomicBool,
    quit: AtomicBool,
    done: AtomicBool,
    /// Requested: true pauses, false resumes (read every cycle).
    pause: AtomicBool,
    /// Reset requests asked for, and answered (the answer in `answer`).
    reset_asked: AtomicU64,
    reset_answered: AtomicU64,
    /// The answer to the latest reset request: None accepted, else why not.
    /// The loop writes it with `try_lock` only, so it never waits on it.
    answer: Mutex<Option<ResetRefusal>>,
    /// The loop's answer: paused now.
    paused: AtomicBool,
}

/// The longest a session may stay paused in all (s). The loop's timing
/// buffers are sized before it starts (it allocates nothing), so its length
/// is bounded: planned + this + the ramp out. Five minutes covers adjusting
/// a cuff or a short rest; past it the session ends with a normal stop
/// (torque ramps out, then the hold).
pub const MAX_PAUSE_S: f64 = 300.0;

/// The time paused whose cycles' timing is kept (s): the buffers stay small (they are touched
/// before the first cycle, between a UDP device's handshake and its first command).
pub const PAUSE_TIMED_S: f64 = 10.0;

fn mode_code(m: Mode) -> u8 {
    match m {
        Mode::RampIn => 0,
        Mode::Running => 1,
        Mode::RampOut => 2,
        Mode::Stopped => 3,
        Mode::Safe => 4,
    }
}

fn mode_of(c: u8) -> Mode {
    match c {
        0 => Mode::RampIn,
        1 => Mode::Running,
        2 => Mode::RampOut,
        3 => Mode::Stopped,
        _ => Mode::Safe,
    }
}

/// Marks the loop ended when dropped, whatever ended it.
struct DoneOnDrop(Arc<Shared>);

impl Drop for DoneOnDrop {
    fn drop(&mut self) {
        self.0.done.store(true, Ordering::Release);
    }
}

/// Publish the answer to reset request `id`; false if the answer's lock was
/// held (the loop never waits: it answers at the next cycle).
fn answer(s: &Shared, id: u64, refusal: Option<ResetRefusal>) -> bool {
    match s.answer.try_lock() {
        Ok(mut a) => {
            *a = refusal;
            s.reset_answered.store(id, Ordering::Release);
            true
        }
        Err(_) => false,
    }
}

/// A snapshot of a running session.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Status {
    /// Cycles done.
    pub cycle: u64,
    /// The supervisor's mode.
    pub mode: Mode,
    /// Deadline misses so far.
    pub misses: u64,
    /// The last cycle's work (ns).
    pub last_cycle_ns: u64,
    /// The largest joint tracking error last cycle, |q_des − q_meas| (rad).
    pub error: f64,
    /// Records the recorder dropped (0 unless the disk cannot keep up).
    pub dropped: u64,
    /// Whether the loop has ended.
    pub done: bool,
    /// Whether the session is paused (the reference held still).
    pub paused: bool,
}

/// What a session leaves when it ends.
#[derive(Clone, Debug)]
pub struct Outcome {
    /// Timing of every cycle.
    pub timing: RtReport,
    /// The supervisor's mode changes with their causes.
    pub transitions: Vec<Transition>,
    /// The fault latched at the end, if any.
    pub fault: Option<Fault>,
    /// The mode at the end.
    pub mode: Mode,
    /// What the recording holds, when there is one.
    pub record: Option<RecordSummary>,
}

/// A session running on its own thread (module docs).
pub struct Runner {
    shared: Arc<Shared>,
    // In a Mutex so that `wait` takes `&self`: another thread (a console, a
    // Python thread) can still e-stop while one waits.
    thread: Mutex<Option<JoinHandle<Result<Outcome>>>>,
    live_port: Option<u16>,
}

impl Runner {
    /// Start `controller` on `model` following `task` (or, with `active`,
    /// the reference an active mode makes from the force at the handle, the
    /// task giving the start posture) against `device` behind `limits`, as
    /// `run` says. The recording's file and live server
    /// are opened here, so a path that cannot be written or a port in use
    /// is an error before anything runs. The device is configured on the
    /// loop's thread before the first cycle; an error there (a refused
    /// handshake, a mismatch) is what `wait` returns.
    pub fn spawn(
        model: Model,
        mut controller: Box<dyn Controller>,
        task: Task,
        active: Option<ActiveReference>,
        device: DeviceSpec,
        limits: Limits,
        run: RunConfig,
    ) -> Result<Runner> {
        let seconds = run.seconds;
        if !(seconds > 0.0 && seconds.is_finite()) {
            return Err(Error::argument("seconds", format!("{seconds} must be > 0")));
        }
        limits.check(&model)?;
        let record = match (&run.record.path, &run.record.live) {
            (None, None) => None,
            _ => Some(Recorder::open(run.record.clone())?),
        };
        let live_port = record.as_ref().and_then(|r| r.live_port());
        let ramp_out_s = limits.ramp_out_s;
        let shared = Arc::new(Shared::default());
        let s = shared.clone();
        let thread = std::thread::spawn(move || {
            let n = model.dof();
            let mut q0 = vec![0.0; n];
            let (mut qd, mut qdd) = (vec![0.0; n], vec![0.0; n]);
            task.sample(0.0, &mut q0, &mut qd, &mut qdd);
            // Lock memory before the device is opened: locking a large process (a console's: a web
            // server, NumPy, Matplotlib) took 50 ms, more than a UDP device's watchdog allows
            // between its handshake and the first command (measured: the emulator's 20 periods at
            // 2 kHz, LateReading at cycle 74).
            // SAFETY: plain syscall; a refusal is reported by the loop, which tries again.
            let prelocked = run.lock_memory && unsafe { libc::mlockall(libc::MCL_CURRENT) } == 0;
            // `done` is set however the loop ends, a panic included: nothing waits on a loop that is gone.
            let _done = DoneOnDrop(s.clone());
            let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                let mut dev: Box<dyn Device> = match &device {
                    // The batch trial's own assembly of this task: the session runs what it runs.
                    DeviceSpec::Sim { .. } => Box::new(SimDevice::from_trial(device.trial(&model, &task)?)?),
                    // The wait per reading: two of the device's periods, learnt at the handshake.
                    DeviceSpec::Udp { addr, key } => {
                        let d = UdpDevice::new(addr, &model, Duration::from_secs(1))?;
                        Box::new(match key {
                            Some(k) => d.with_key(k.clone()),
                            None => d,
                        })
                    }
                };
                let mut active = active;
                let mut session =
                    Session::new(&model, controller.as_mut(), &task, active.as_mut(), dev.as_mut(), limits)?;
                // Who wears the simulated device is known: the supervisor's holds compensate
                // their arm's weight too, as in the safety tests. (A real device's wearer is not
                // yet told to a session: its holds take over the load the torque was carrying.)
                if let DeviceSpec::Sim { subject: Some(who), .. } = &device {
                    session.set_wearer(who)?;
                }
                let rate = session.device().info().rate_hz;
                let mut recorder = match record {
                    Some(r) => Some(r.start(&model, rate)?),
                    None => None,
                };
                // The session's time, then the ramp out: a session that runs
                // its course ends stopped, never with torque cut mid-motion.
                let planned = (seconds * rate).round() as u64;
                let tail = (ramp_out_s * rate).ceil() as u64 + 2;
                let pause_budget = (MAX_PAUSE_S * rate).round() as u64;
                let ramp_in = (session.supervisor().limits().ramp_in_s * rate).ceil() as u64;
                let cfg = RtConfig {
                    // A lead-in's lost task time counts against the pause budget; 2 s more of margin.
                    cycles: planned + pause_budget + tail + ramp_in + (2.0 * rate) as u64,
                    // The timing of the planned cycles, the ramp out and up to PAUSE_TIMED_S paused.
                    timed_cycles: planned + tail + ((MAX_PAUSE_S.min(PAUSE_TIMED_S)) * rate).round() as u64,
                    fifo: run.fifo,
                    priority: 80,
                    lock_memory: run.lock_memory && !prelocked,
                    device_paced: matches!(device, DeviceSpec::Udp { .. }),
                    spin_ns: run.spin_ns,
                };
                let mut rec = CycleRecord::default();
                let (mut misses, mut transitions) = (0u64, 0usize);
                let mut planned_stop = false;
                let safe_wait = (run.safe_wait_s.clamp(0.0, MAX_PAUSE_S) * rate).round() as u64;
                let mut safe_since: Option<u64> = None;
                let mut stop_in_safe = false;
                // A reset accepted at the last cycle, answered once it has been applied (or refused).
                let mut reset_applying: Option<u64> = None;
                let timing = run_with(&mut session, rate, &cfg, |session, report| {
                    if let Some(id) = reset_applying.take() {
                        let refusal = session.supervisor_mut().take_refusal();
                        if !answer(&s, id, refusal) {
                            reset_applying = Some(id);
                        }
                    }
                    // Requests are events, applied in this order at the next cycle: reset,
                    // stop, e-stop; an e-stop asked for with a reset wins.
                    let asked = s.reset_asked.load(Ordering::Acquire);
                    if asked != s.reset_answered.load(Ordering::Acquire) && reset_applying.is_none() {
                        match session.reset_fault() {
                            Ok(()) => reset_applying = Some(asked),
                            // If the answer's lock was held, the request stays unanswered and is
                            // asked again at the next cycle.
                            Err(r) => {
                                answer(&s, asked, Some(r));
                            }
                        }
                    }
                    if s.stop.swap(false, Ordering::AcqRel) {
                        // In the safe state a stop ends the session (the arm held until the device is
                        // deactivated); otherwise torque ramps out first.
                        stop_in_safe |= session.supervisor().mode() == Mode::Safe;
                        session.stop();
                    }
                    if s.estop.swap(false, Ordering::AcqRel) {
                        session.estop();
                    }
                    let want_pause = s.pause.load(Ordering::Relaxed);
                    if want_pause != session.paused() {
                        if want_pause {
                            session.pause();
                        } else {
                            session.resume();
                        }
                    }
                    let mode = session.supervisor().mode();
                    // Cycles the reference stood still (paused, safe, stopped, approaching, leading in).
                    let held = session.cycles().saturating_sub((session.reference_time() * rate).round() as u64);
                    if held >= pause_budget && matches!(mode, Mode::RampIn | Mode::Running) {
                        session.resume();
                        s.pause.store(false, Ordering::Relaxed);
                        session.stop();
                    }
                    s.paused.store(session.paused(), Ordering::Relaxed);
                    // The planned length counts the task time the reference advanced.
                    if session.reference_time() * rate >= planned as f64 - 0.5
                        && !planned_stop
                        && !session.approaching()
                    {
                        planned_stop = true;
                        session.stop();
                    }
                    safe_since = match (mode, safe_since) {
                        (Mode::Safe, None) => Some(session.cycles()),
                        (Mode::Safe, since) => since,
                        _ => None,
                    };
                    let waited = safe_since.is_some_and(|k| session.cycles() - k >= safe_wait || held >= pause_budget);
                    let ended = mode == Mode::Stopped
                        || (mode == Mode::Safe && (waited || stop_in_safe) && reset_applying.is_none());
                    rec.capture(session);
                    rec.wake_jitter_ns = report.wake_jitter_ns.last().copied().unwrap_or(0);
                    rec.cycle_ns = report.cycle_ns.last().copied().unwrap_or(0);
                    rec.miss = report.misses > misses;
                    misses = report.misses;
                    if let Some(r) = recorder.as_mut() {
                        let all = session.supervisor().transitions();
                        for t in &all[transitions.min(all.len())..] {
                            r.push_transition(t);
                        }
                        transitions = all.len();
                        r.push(&rec);
                        s.dropped.store(r.dropped(), Ordering::Relaxed);
                    }
                    let err = (0..rec.n).map(|j| (rec.q_des[j] - rec.q_meas[j]).abs()).fold(0.0, f64::max);
                    s.error.store(err.to_bits(), Ordering::Relaxed);
                    s.cycle.store(session.cycles(), Ordering::Relaxed);
                    s.mode.store(mode_code(session.supervisor().mode()), Ordering::Relaxed);
                    s.misses.store(report.misses, Ordering::Relaxed);
                    s.last_cycle_ns.store(rec.cycle_ns, Ordering::Relaxed);
                    !s.quit.load(Ordering::Relaxed) && !ended
                });
                // A reset asked for as the loop ended is refused, never left unanswered.
                let asked = s.reset_asked.load(Ordering::Acquire);
                if asked != s.reset_answered.load(Ordering::Acquire) {
                    *s.answer.lock().unwrap_or_else(|p| p.into_inner()) = Some(ResetRefusal::SessionEnded);
                    s.reset_answered.store(asked, Ordering::Release);
                }
                // The recording is closed whatever the loop's end: what was
                // queued before a device error is written too.
                let summary = recorder.map(|r| r.finish()).transpose();
                let mut timing = timing?;
                timing.memory_locked |= prelocked;
                let record = summary?;
                let sup = session.supervisor();
                let outcome = Outcome {
                    timing,
                    transitions: sup.transitions().to_vec(),
                    fault: sup.fault(),
                    mode: sup.mode(),
                    record,
                };
                session.close()?;
                Ok(outcome)
            }))
            .unwrap_or_else(|panic| {
                let what = panic
                    .downcast_ref::<&str>()
                    .map(|m| m.to_string())
                    .or_else(|| panic.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "a panic".into());
                // The device is dropped with the loop: a UDP device stops hearing commands and its
                // own watchdog takes it to its safe state (docs/protocol.md).
                Err(Error::argument("session", format!("the control loop panicked ({what}); the session ended")))
            });
            if prelocked {
                // SAFETY: plain syscall.
                unsafe { libc::munlockall() };
            }
            result
        });
        Ok(Runner { shared, thread: Mutex::new(Some(thread)), live_port })
    }

    /// The port of the live telemetry server, when one runs.
    pub fn live_port(&self) -> Option<u16> {
        self.live_port
    }

    /// The latest status.
    pub fn status(&self) -> Status {
        let s = &self.shared;
        Status {
            cycle: s.cycle.load(Ordering::Relaxed),
            mode: mode_of(s.mode.load(Ordering::Relaxed)),
            misses: s.misses.load(Ordering::Relaxed),
            last_cycle_ns: s.last_cycle_ns.load(Ordering::Relaxed),
            error: f64::from_bits(s.error.load(Ordering::Relaxed)),
            dropped: s.dropped.load(Ordering::Relaxed),
            done: s.done.load(Ordering::Relaxed),
            paused: s.paused.load(Ordering::Relaxed),
        }
    }

    /// E-stop: the safe state from the loop's next cycle.
    pub fn estop(&self) {
        self.shared.estop.store(true, Ordering::Relaxed);
    }

    /// Stop: torque ramps out, then the hold, and the session ends; in the
    /// safe state it ends the session at once (the arm held).
    pub fn stop(&self) {
        self.shared.stop.store(true, Ordering::Relaxed);
    }

    /// Pause: the reference holds still from the loop's next cycle (the
    /// robot holds the posture; the supervisor runs as ever), at most
    /// [`MAX_PAUSE_S`] in all.
    pub fn pause(&self) {
        self.shared.pause.store(true, Ordering::Relaxed);
    }

    /// Resume: the reference goes on from where it was held.
    pub fn resume(&self) {
        self.shared.pause.store(false, Ordering::Relaxed);
    }

    /// Clear a latched fault (an e-stop, a stop): torque ramps in again and
    /// the arm moves from the held posture back to the frozen reference
    /// along a planned approach. Waits for the loop's answer (a few cycles)
    /// and returns why it refused: the cause persists, a check has not run,
    /// an e-stop came in the same cycle, or the session has ended.
    pub fn reset_fault(&self) -> std::result::Result<(), ResetRefusal> {
        let s = &self.shared;
        let id = s.reset_asked.fetch_add(1, Ordering::AcqRel) + 1;
        let deadline = std::time::Instant::now() + Duration::from_secs(2);
        loop {
            if s.reset_answered.load(Ordering::Acquire) >= id {
                return match *s.answer.lock().unwrap_or_else(|p| p.into_inner()) {
                    Some(r) => Err(r),
                    None => Ok(()),
                };
            }
            if s.done.load(Ordering::Acquire) || std::time::Instant::now() > deadline {
                return Err(ResetRefusal::SessionEnded);
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    }

    /// End the loop after its current cycle (after `estop` or `stop`, so the
    /// device is left safe); the device is then deactivated.
    pub fn quit(&self) {
        self.shared.quit.store(true, Ordering::Relaxed);
    }

    /// Wait for the end and return what the session leaves. The other
    /// methods stay usable from other threads meanwhile; a second `wait` is
    /// an error.
    pub fn wait(&self) -> Result<Outcome> {
        let handle = self.thread.lock().unwrap_or_else(|p| p.into_inner()).take();
        handle
            .ok_or_else(|| Error::argument("session", "already waited for"))?
            .join()
            .unwrap_or_else(|_| Err(Error::argument("session", "the loop thread panicked")))
    }
}

impl Drop for Runner {
    /// A runner dropped while running stops safely: e-stop, a few cycles in
    /// the safe state, then the loop ends and the device is deactivated.
    fn drop(&mut self) {
        if let Some(t) = self.thread.get_mut().unwrap_or_else(|p| p.into_inner()).take() {
            self.shared.estop.store(true, Ordering::Relaxed);
            std::thread::sleep(Duration::from_millis(20));
            self.shared.quit.store(true, Ordering::Relaxed);
            let _ = t.join();
        }
    }
}
