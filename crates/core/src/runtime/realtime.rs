//! Real-time execution: a session's cycles run on the calling thread at the
//! device's rate, each woken at an absolute deadline (`clock_nanosleep` with
//! `TIMER_ABSTIME` on `CLOCK_MONOTONIC`), under `SCHED_FIFO` with locked
//! memory when the process may (else a warning and best effort). Wake-up
//! jitter, cycle time and deadline misses are measured every cycle into
//! buffers allocated before the first one; nothing in the loop allocates,
//! locks or blocks other than the device I/O.
//!
//! Run it on a thread of its own (`std::thread::scope`), so the scheduling
//! policy applies to the loop and nothing else.

use super::device::Device;
use super::session::Session;
use crate::error::{Error, Result};

/// How to run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RtConfig {
    /// Cycles to run.
    pub cycles: u64,
    /// Cycles whose timing is kept (the buffers' size, made and touched
    /// before the first cycle; later cycles are counted in
    /// `RtReport::untimed`, not kept: the loop never allocates).
    pub timed_cycles: u64,
    /// Ask for `SCHED_FIFO` at `priority`.
    pub fifo: bool,
    /// The `SCHED_FIFO` priority (1–99).
    pub priority: i32,
    /// Lock the process's memory (`mlockall`) so no page fault stalls a cycle.
    pub lock_memory: bool,
    /// The device paces the loop (its read blocks until its next reading, as
    /// a UDP device's does): no sleeping to deadlines of our own, whose drift
    /// against the device's clock would make commands late.
    pub device_paced: bool,
    /// Sleep until this long (ns) before each deadline, then spin to it: a
    /// virtual machine's timer wakes late by tens of µs; spinning the last
    /// stretch trades that much CPU per cycle for the jitter (0 = sleep only).
    pub spin_ns: i64,
}

impl RtConfig {
    /// `seconds` at `rate_hz` under SCHED_FIFO (priority 80) with locked
    /// memory when `fifo`, else the default scheduler.
    pub fn for_seconds(seconds: f64, rate_hz: f64, fifo: bool, device_paced: bool, spin_ns: i64) -> RtConfig {
        RtConfig {
            cycles: (seconds * rate_hz).round() as u64,
            timed_cycles: (seconds * rate_hz).round() as u64,
            fifo,
            priority: 80,
            lock_memory: fifo,
            device_paced,
            spin_ns,
        }
    }
}

/// What a real-time run measured, per cycle (nanoseconds).
#[derive(Clone, Debug, Default)]
pub struct RtReport {
    /// Wake-up time minus the deadline, per cycle (ns).
    pub wake_jitter_ns: Vec<u64>,
    /// Time from wake-up to the end of the cycle's work, per cycle (ns).
    pub cycle_ns: Vec<u64>,
    /// Cycles whose work ended after the next deadline.
    pub misses: u64,
    /// Cycles run beyond `RtConfig::timed_cycles`, whose timing was not kept.
    pub untimed: u64,
    /// Whether `SCHED_FIFO` was in force.
    pub fifo: bool,
    /// Whether memory was locked.
    pub memory_locked: bool,
    /// What could not be had, in words.
    pub warnings: Vec<String>,
}

fn now() -> libc::timespec {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: a valid pointer to a timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts
}

fn ns(ts: &libc::timespec) -> i128 {
    ts.tv_sec as i128 * 1_000_000_000 + ts.tv_nsec as i128
}

fn add_ns(ts: &mut libc::timespec, dt: i64) {
    let total = ts.tv_nsec + dt;
    ts.tv_sec += total.div_euclid(1_000_000_000);
    ts.tv_nsec = total.rem_euclid(1_000_000_000);
}

/// Run `cfg.cycles` cycles of `session` at its device's rate on this thread.
/// A session error stops the run and is returned (the supervisor has put
/// the arm in its safe state first).
pub fn run<D: Device + ?Sized>(session: &mut Session<'_, D>, rate_hz: f64, cfg: &RtConfig) -> Result<RtReport> {
    run_with(session, rate_hz, cfg, |_, _| true)
}

/// [`run`], calling `after` after every cycle with the session and the
/// timing so far (to pass requests in and status out, lock-free); the loop
/// ends early when it returns false.
pub fn run_with<D: Device + ?Sized>(
    session: &mut Session<'_, D>,
    rate_hz: f64,
    cfg: &RtConfig,
    mut after: impl FnMut(&mut Session<'_, D>, &RtReport) -> bool,
) -> Result<RtReport> {
    if !(rate_hz > 0.0 && rate_hz.is_finite()) {
        return Err(Error::argument("rate_hz", format!("{rate_hz} must be > 0")));
    }
    let period = (1e9 / rate_hz).round() as i64;
    let n = cfg.cycles as usize;
    let timed = cfg.timed_cycles.min(cfg.cycles) as usize;
    let mut report = RtReport {
        wake_jitter_ns: Vec::with_capacity(timed),
        cycle_ns: Vec::with_capacity(timed),
        ..RtReport::default()
    };
    // Touched now, so their pages are in before the first cycle: a page fault in the loop waits for
    // the process's address-space lock, which another thread's allocation may hold.
    report.wake_jitter_ns.resize(timed, 0);
    report.wake_jitter_ns.clear();
    report.cycle_ns.resize(timed, 0);
    report.cycle_ns.clear();
    if cfg.lock_memory {
        // MCL_CURRENT only: everything the loop touches exists before it
        // starts (it allocates nothing). MCL_FUTURE would make every later
        // allocation of the other threads (the recorder, Python) fault its
        // pages in under the address-space lock, and stalled this loop by up
        // to 50 ms on the UDP path (measured, docs/performance.md).
        // SAFETY: plain syscall; failure is reported, not fatal.
        if unsafe { libc::mlockall(libc::MCL_CURRENT) } == 0 {
            report.memory_locked = true;
        } else {
            report
                .warnings
                .push(format!("mlockall refused ({}): pages may fault in the loop", std::io::Error::last_os_error()));
        }
    }
    if cfg.fifo {
        let param = libc::sched_param { sched_priority: cfg.priority };
        // SAFETY: 0 = this thread; param is valid.
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0 {
            report.fifo = true;
        } else {
            report.warnings.push(format!(
                "SCHED_FIFO refused ({}): running under the default scheduler",
                std::io::Error::last_os_error()
            ));
        }
    }
    // Timer slack (50 µs by default for normal threads) delays every wake-up; 1 ns is the least.
    // SAFETY: plain prctl on this thread.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0) };
    let mut deadline = now();
    add_ns(&mut deadline, period);
    let spin = cfg.spin_ns.clamp(0, period / 2);
    let mut result = Ok(());
    for _ in 0..n {
        let mut woke = now();
        if cfg.device_paced {
            deadline = woke;
        } else {
            let mut wake = deadline;
            add_ns(&mut wake, -spin);
            // SAFETY: a valid absolute time on CLOCK_MONOTONIC; an interrupted
            // sleep (EINTR) is retried.
            while unsafe {
                libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &wake, std::ptr::null_mut())
            } == libc::EINTR
            {}
            let target = ns(&deadline);
            woke = now();
            while ns(&woke) < target {
                std::hint::spin_loop();
                woke = now();
            }
        }
        if let Err(e) = session.cycle() {
            result = Err(e);
            break;
        }
        let done = now();
        let late = ns(&woke) - ns(&deadline);
        if report.cycle_ns.len() < timed {
            report.wake_jitter_ns.push(late.max(0) as u64);
            report.cycle_ns.push((ns(&done) - ns(&woke)).max(0) as u64);
        } else {
            report.untimed += 1;
        }
        add_ns(&mut deadline, period);
        // Paced by the device, a cycle's time includes waiting for its reading: no miss of ours to count.
        if !cfg.device_paced && ns(&done) > ns(&deadline) {
            report.misses += 1;
            // Skip the deadlines already gone instead of running late cycles back to back.
            while ns(&now()) > ns(&deadline) {
                add_ns(&mut deadline, period);
            }
        }
        if !after(session, &report) {
            break;
        }
    }
    if report.fifo {
        let param = libc::sched_param { sched_priority: 0 };
        // SAFETY: back to the default policy for whatever runs on this thread next.
        unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) };
    }
    if report.memory_locked {
        // SAFETY: plain syscall.
        unsafe { libc::munlockall() };
    }
    result.map(|_| report)
}

/// The p-th percentile (0–100) of `values` (nearest rank), 0 for none.
pub fn percentile(values: &[u64], p: f64) -> u64 {
    if values.is_empty() {
        return 0;
    }
    let mut v = values.to_vec();
    v.sort_unstable();
    let rank = ((p / 100.0) * v.len() as f64).ceil() as usize;
    v[rank.clamp(1, v.len()) - 1]
}

/// The session `benchmark` runs, on any device.
fn benchmark_setup(
    model: &crate::multibody::model::Model,
    seconds: f64,
) -> Result<(Vec<f64>, crate::reference::trajectory::Task, Box<dyn crate::control::Controller>)> {
    use crate::control::params::BuildContext;
    use crate::control::registry;
    use crate::control::tde::Velocity;
    use crate::reference::trajectory::Task;
    if !(seconds > 0.0 && seconds <= 3600.0) {
        return Err(Error::argument("seconds", format!("{seconds} must be in (0, 3600]")));
    }
    let n = model.dof();
    let q0: Vec<f64> = model.joints.iter().map(|j| 0.5 * (j.limits.lower + j.limits.upper)).collect();
    let task = Task::Sinusoid {
        amplitude: vec![0.1; n],
        frequency: vec![0.5; n],
        phase: vec![0.0; n],
        offset: q0.clone(),
        duration: seconds + 1.0,
    };
    let rate = crate::world::scenario::robot_defaults(model)?.control_rate_hz;
    let ctx = BuildContext {
        model,
        control_rate_hz: rate,
        filter_cutoff: None,
        velocity: Velocity::Exact,
        q0: &q0,
        actuator_lag_s: 0.0,
    };
    let controller = registry::build("CTC", &[], &ctx)?;
    Ok((q0, task, controller))
}

/// The UDP half of `exorehab perf rt`: the benchmark's session against the
/// device emulator on loopback (in this process, on a thread of its own),
/// paced by the device. Returns the loop's timing and every cycle's round
/// trip as the emulator saw it, STATE sent to COMMAND received (ns).
pub fn benchmark_udp(model: &crate::multibody::model::Model, seconds: f64, fifo: bool) -> Result<(RtReport, Vec<u64>)> {
    use crate::runtime::emulator::Emulator;
    use crate::runtime::udp::UdpDevice;
    use crate::runtime::{Limits, SimDevice};
    use crate::world::scenario::Scenario;
    let (q0, task, mut controller) = benchmark_setup(model, seconds)?;
    let sim = SimDevice::new(model, &Scenario::default(), None, &q0, 0)?;
    let emulator = Emulator::start("127.0.0.1:0", model, sim)?;
    let addr = emulator.addr().to_string();
    let limits = Limits::for_robot(model, &q0)?;
    let report = std::thread::scope(|s| {
        s.spawn(|| {
            let mut device = UdpDevice::new(&addr, model, std::time::Duration::from_secs(1))?;
            let mut session = Session::new(model, controller.as_mut(), &task, None, &mut device, limits)?;
            let rate = session.device().info().rate_hz;
            let cfg = RtConfig::for_seconds(seconds, rate, fifo, true, 0);
            let r = run(&mut session, rate, &cfg);
            session.close()?;
            r
        })
        .join()
        .unwrap_or_else(|_| Err(Error::argument("realtime", "the loop thread panicked")))
    })?;
    let (_, round_trips) = emulator.stop_timed()?;
    Ok((report, round_trips))
}

/// The benchmark behind `exorehab perf rt`: `seconds` of a session on the
/// simulated `model` (CTC with its registry defaults on a 0.5 Hz sinusoid
/// of 0.1 rad about mid-range, the robot's default scenario) at its control
/// rate, on a thread of its own.
pub fn benchmark(model: &crate::multibody::model::Model, seconds: f64, fifo: bool, spin_ns: i64) -> Result<RtReport> {
    use crate::runtime::{Limits, SimDevice};
    use crate::world::scenario::Scenario;

    let (q0, task, mut controller) = benchmark_setup(model, seconds)?;
    let mut device = SimDevice::new(model, &Scenario::default(), None, &q0, 0)?;
    let rate = crate::runtime::Device::info(&device).rate_hz;
    let limits = Limits::for_robot(model, &q0)?;
    let cfg = RtConfig::for_seconds(seconds, rate, fifo, false, spin_ns);
    std::thread::scope(|s| {
        s.spawn(|| {
            let mut session = Session::new(model, controller.as_mut(), &task, None, &mut device, limits)?;
            run(&mut session, rate, &cfg)
        })
        .join()
        .unwrap_or_else(|_| Err(Error::argument("realtime", "the loop thread panicked")))
    })
}
