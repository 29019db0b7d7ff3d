//! The runtime: a session drives the same control loop as a batch trial
//! against the simulated device, behind the safety supervisor. Every fault
//! is injected and the time to the safe state and the joint excursion after
//! detection are measured against their documented bounds.

use exorehab_core::control::{ControlContext, ControlInput, Controller, Ctc, Needs};
use exorehab_core::multibody::robots;
use exorehab_core::reference::trajectory::Task;
use exorehab_core::runtime::device::{CommandInterface, Device, DeviceInfo, DeviceState, Lifecycle, StateInterfaces};
use exorehab_core::runtime::sim_device::SimFaults;
use exorehab_core::runtime::supervisor::Fault;
use exorehab_core::runtime::{Limits, Mode, Session, SimDevice};
use exorehab_core::sim::{run, Probes};
use exorehab_core::world::scenario::{build, Scenario};
use exorehab_core::*;

const RATE: f64 = 2000.0;

fn home(m: &Model) -> Vec<f64> {
    let mut q = vec![0.0; m.dof()];
    q[0] = 0.5; // ETS-MARSE: both shoulder joints 29° clear of their 0° stops (and their soft zones)
    q[1] = 0.5;
    q[3] = std::f64::consts::FRAC_PI_2; // elbow at 90°
    q
}

fn sine(m: &Model, duration: f64) -> Task {
    let n = m.dof();
    let mut amplitude = vec![0.0; n];
    amplitude[3] = 0.2;
    amplitude[1] = 0.15;
    Task::Sinusoid { amplitude, frequency: vec![0.5; n], phase: vec![0.0; n], offset: home(m), duration }
}

fn ctc(n: usize) -> Ctc {
    let w = 2.0 * std::f64::consts::PI * 8.0;
    Ctc::new(vec![w * w; n], vec![2.0 * w; n])
}

/// Run `cycles` cycles; return per cycle: the true q, the supervised torque,
/// the mode. Panics on a session error (none is expected).
struct Run {
    q: Vec<Vec<f64>>,
    tau: Vec<Vec<f64>>,
    modes: Vec<Mode>,
    fault: Option<Fault>,
    detected: Option<u64>,
}

fn session_run(
    ctl: &mut dyn Controller,
    faults: SimFaults,
    cycles: u64,
    limits: impl FnOnce(&Model, &[f64]) -> Limits,
    estop_at: Option<u64>,
) -> Run {
    let m = robots::ets_marse();
    let q0 = home(&m);
    let task = sine(&m, cycles as f64 / RATE + 1.0);
    let mut dev = SimDevice::new(&m, &Scenario::default(), None, &q0, 7).unwrap();
    dev.faults = faults;
    let lim = limits(&m, &q0);
    let torque = lim.torque.clone();
    let mut run = Run { q: Vec::new(), tau: Vec::new(), modes: Vec::new(), fault: None, detected: None };
    let mut s = Session::new(&m, ctl, &task, None, &mut dev, lim).unwrap();
    for k in 0..cycles {
        if estop_at == Some(k) {
            s.estop();
        }
        let r = s.cycle().unwrap();
        run.q.push(s.device().true_q().to_vec());
        run.tau.push(s.supervised().to_vec());
        run.modes.push(r.mode);
        for (i, u) in s.supervised().iter().enumerate() {
            assert!(u.is_finite() && u.abs() <= torque[i] + 1e-12, "cycle {k}: torque {u} over ±{}", torque[i]);
        }
        if run.detected.is_none() && r.mode == Mode::Safe {
            run.detected = Some(k);
            run.fault = s.supervisor().fault();
        }
    }
    run
}

fn no_ramp(m: &Model, q0: &[f64]) -> Limits {
    Limits { ramp_in_s: 0.0, ..Limits::for_robot(m, q0).unwrap() }
}

/// Largest joint excursion (deg) of the true arm from the detection cycle on.
fn excursion_deg(run: &Run, from: u64) -> f64 {
    let at = &run.q[from as usize];
    run.q[from as usize..]
        .iter()
        .flat_map(|q| q.iter().zip(at).map(|(a, b)| (a - b).abs()))
        .fold(0.0, f64::max)
        .to_degrees()
}

#[test]
fn a_session_runs_the_batch_trial_loop_bit_for_bit_when_nothing_goes_wrong() {
    let m = robots::ets_marse();
    let q0 = home(&m);
    let cycles = 2000u64;
    let task = sine(&m, (cycles - 1) as f64 / RATE);
    let (mut plant, mut sensors, timing, ft) = build(&m, None, &Scenario::default(), &q0, &[0.0; 7], 7).unwrap();
    let log = run(&m, &mut plant, &mut sensors, &task, &mut ctc(7), &timing, Probes::new(&m, ft).unwrap()).unwrap();
    let r = session_run(&mut ctc(7), SimFaults::default(), cycles, no_ramp, None);
    assert!(r.modes.iter().all(|m| *m == Mode::Running), "no fault, no ramp: always running");
    // The batch log holds q before each sample's advance; the session's q is after it.
    for k in 0..(cycles - 1) as usize {
        assert_eq!(&log.q[(k + 1) * 7..(k + 2) * 7], &r.q[k][..], "cycle {k}");
    }
}

#[test]
fn torque_ramps_in_from_the_gravity_compensated_hold() {
    let r = session_run(&mut ctc(7), SimFaults::default(), 1200, |m, q| Limits::for_robot(m, q).unwrap(), None);
    assert_eq!(r.modes[0], Mode::RampIn);
    // The first cycle sends the hold alone: gravity compensation at the rest posture (the arm does not sag).
    let m = robots::ets_marse();
    let mut data = Data::new(&m);
    let g = gravity(&m, &mut data, &home(&m)).unwrap().clone();
    for (i, u) in r.tau[0].iter().enumerate() {
        assert!((u - g[i]).abs() < 0.5, "joint {i}: first torque {u}, gravity {}", g[i]);
    }
    assert_eq!(*r.modes.last().unwrap(), Mode::Running, "after 0.5 s the controller's torque is through");
    let switched = r.modes.iter().position(|m| *m == Mode::Running).unwrap();
    assert!((switched as f64 / RATE - 0.5).abs() < 2.0 / RATE, "ramp ends at 0.5 s, not {switched}");
}

/// The fault injected at cycle `injected` is the cause, the safe state is
/// entered by cycle `detected_by` and latched, and the arm moves less than
/// `max_excursion_deg` after detection. Prints the measured figures
/// (`cargo test --release --test runtime -- --nocapture`; docs/runtime.md).
fn assert_safe(r: &Run, fault: impl Fn(&Fault) -> bool, injected: u64, detected_by: u64, max_excursion_deg: f64) {
    let k = r.detected.expect("the fault was detected");
    eprintln!(
        "{:?}: safe state {} cycle(s) after injection ({:.2} ms at 2 kHz), excursion after detection {:.3}°",
        r.fault.unwrap(),
        k - injected,
        (k - injected) as f64 / RATE * 1e3,
        excursion_deg(r, k)
    );
    assert!(fault(r.fault.as_ref().unwrap()), "cause {:?}", r.fault);
    assert!(k <= detected_by, "detected at cycle {k}, bound {detected_by}");
    assert!(r.modes[k as usize..].iter().all(|m| *m == Mode::Safe), "latched until reset");
    let e = excursion_deg(r, k);
    assert!(e < max_excursion_deg, "excursion {e:.3}° after detection (bound {max_excursion_deg}°)");
}

#[test]
fn a_stale_link_is_detected_within_its_bound_and_the_arm_stops() {
    let faults = SimFaults { stale_from: Some(1000), stale_cycles: 400, ..SimFaults::default() };
    let r = session_run(&mut ctc(7), faults, 2000, no_ramp, None);
    // Last fresh reading at 999; stale after stale_s (20 periods at 2 kHz) and one period more.
    let stale = Limits::for_robot(&robots::ets_marse(), &home(&robots::ets_marse())).unwrap().stale_s;
    assert_safe(&r, |f| matches!(f, Fault::Stale { .. }), 1000, 999 + (stale * RATE).round() as u64 + 1, 2.0);
}

#[test]
fn a_non_finite_reading_is_caught_in_the_cycle_it_arrives() {
    let faults = SimFaults { nan_at: Some(800), nan_joint: 3, ..SimFaults::default() };
    let r = session_run(&mut ctc(7), faults, 1600, no_ramp, None);
    assert_safe(&r, |f| matches!(f, Fault::SensorInvalid { joint: 3 }), 800, 800, 2.0);
}

#[test]
fn a_spike_in_a_reading_is_caught_in_the_cycle_it_arrives() {
    let faults = SimFaults { spike_at: Some(700), spike_joint: 1, spike_rad: 0.2, ..SimFaults::default() };
    let r = session_run(&mut ctc(7), faults, 1400, no_ramp, None);
    assert_safe(&r, |f| matches!(f, Fault::SensorJump { joint: 1, .. }), 700, 700, 2.0);
}

#[test]
fn a_frozen_reading_under_a_large_command_is_caught() {
    let faults = SimFaults { frozen_from: Some(600), frozen_joint: 3, ..SimFaults::default() };
    let r = session_run(&mut ctc(7), faults, 2000, no_ramp, None);
    // It takes the frozen stretch plus the time for the commanded speed to build up.
    let bound = 600
        + (2.0 * Limits::for_robot(&robots::ets_marse(), &home(&robots::ets_marse())).unwrap().frozen_s * RATE) as u64;
    assert_safe(&r, |f| matches!(f, Fault::SensorFrozen { joint: 3 }), 600, bound, 3.0);
}

#[test]
fn a_device_fault_and_an_estop_stop_the_arm_in_the_same_cycle() {
    let faults = SimFaults { device_fault_at: Some(900), ..SimFaults::default() };
    let r = session_run(&mut ctc(7), faults, 1500, no_ramp, None);
    assert_safe(&r, |f| matches!(f, Fault::DeviceFault { .. }), 900, 900, 2.0);
    let r = session_run(&mut ctc(7), SimFaults::default(), 1500, no_ramp, Some(500));
    assert_safe(&r, |f| *f == Fault::Estop, 500, 500, 2.0);
}

/// A controller that fails from a given cycle: NaN, an error, or huge torques.
struct Failing {
    inner: Ctc,
    from: usize,
    how: u8,
    k: usize,
}

impl Controller for Failing {
    fn name(&self) -> &str {
        "Failing"
    }
    fn needs(&self) -> Needs {
        Needs::JOINTS
    }
    fn configure(&mut self, ctx: &ControlContext<'_>) -> Result<()> {
        self.inner.configure(ctx)
    }
    fn reset(&mut self) {}
    fn step(&mut self, x: &ControlInput<'_>, m: &Model, d: &mut Data, out: &mut [f64]) -> Result<()> {
        self.k += 1;
        self.inner.step(x, m, d, out)?;
        if self.k > self.from {
            match self.how {
                0 => out[2] = f64::NAN,
                1 => return Err(Error::Argument { arg: "controller".into(), message: "boom".into() }),
                3 if self.k == self.from + 1 => {
                    // 3 ms of computation (CPU time: the check ignores preemption).
                    let t = std::time::Instant::now();
                    let mut x = 0.0f64;
                    while t.elapsed() < std::time::Duration::from_millis(3) {
                        x = std::hint::black_box(x + 1.0);
                    }
                }
                3 => {}
                4 => panic!("a law that panics"),
                _ => out.iter_mut().for_each(|u| *u = 1e9),
            }
        }
        Ok(())
    }
}

#[test]
fn a_controller_that_overruns_is_taken_over_in_the_same_cycle() {
    // One control stage of 3 ms of CPU, six 2 kHz periods: over the 2-period budget.
    let mut c = Failing { inner: ctc(7), from: 600, how: 3, k: 0 };
    let r = session_run(&mut c, SimFaults::default(), 1200, no_ramp, None);
    assert_safe(&r, |f| *f == Fault::Overrun, 600, 600, 2.0);
}

#[test]
fn a_controller_that_fails_is_taken_over_in_the_same_cycle() {
    let mut c = Failing { inner: ctc(7), from: 600, how: 0, k: 0 };
    let r = session_run(&mut c, SimFaults::default(), 1200, no_ramp, None);
    assert_safe(&r, |f| matches!(f, Fault::NonFiniteCommand { joint: 2 }), 600, 600, 2.0);
    let mut c = Failing { inner: ctc(7), from: 600, how: 1, k: 0 };
    let r = session_run(&mut c, SimFaults::default(), 1200, no_ramp, None);
    assert_safe(&r, |f| *f == Fault::ControllerError, 600, 600, 2.0);
}

#[test]
fn a_panic_in_the_loop_ends_the_session_and_says_so() {
    let _rt = realtime_lock();
    use exorehab_core::runtime::runner::{DeviceSpec, RunConfig, Runner};
    let m = robots::ets_marse();
    let q0 = home(&m);
    let runner = Runner::spawn(
        m.clone(),
        Box::new(Failing { inner: ctc(7), from: 200, how: 4, k: 0 }),
        sine(&m, 2.0),
        None,
        DeviceSpec::Sim { scenario: Scenario::default(), seed: 1, subject: None, patient: None },
        no_ramp(&m, &q0),
        RunConfig::seconds(1.0),
    )
    .unwrap();
    let e = runner.wait().expect_err("a panic is an error of the session").to_string();
    assert!(e.contains("panicked") && e.contains("a law that panics"), "{e}");
    assert!(runner.status().done, "a caller polling the status sees the end");
    assert!(runner.reset_fault().is_err(), "and a reset is refused, not waited for");
}

#[test]
fn huge_commands_never_pass_the_torque_limit() {
    // session_run asserts |τ| ≤ limit every cycle; here the law asks for 1e9 N·m.
    let mut c = Failing { inner: ctc(7), from: 100, how: 2, k: 0 };
    let r = session_run(&mut c, SimFaults::default(), 400, no_ramp, None);
    let lim = Limits::for_robot(&robots::ets_marse(), &home(&robots::ets_marse())).unwrap();
    assert!(r.tau[300].iter().zip(&lim.torque).all(|(u, l)| (u.abs() - l).abs() < 1e-9 || u.abs() < *l));
}

#[test]
fn leaving_the_patients_range_trips_after_the_soft_zone_pushed_back() {
    // The patient's elbow range ends 0.1 rad above home; the task swings 0.2 rad.
    let limits = |m: &Model, q: &[f64]| {
        let mut l = no_ramp(m, q);
        l.upper[3] = q[3] + 0.1;
        l
    };
    let r = session_run(&mut ctc(7), SimFaults::default(), 3000, limits, None);
    if let Some(k) = r.detected {
        assert!(matches!(r.fault, Some(Fault::PositionLimit { joint: 3, .. })), "{:?}", r.fault);
        assert!(excursion_deg(&r, k) < 2.0);
    }
    let top = r.q.iter().map(|q| q[3]).fold(f64::MIN, f64::max);
    assert!(top < home(&robots::ets_marse())[3] + 0.1 + 2f64.to_radians(), "elbow reached {top}");
}

#[test]
fn a_latched_fault_clears_only_on_reset_and_torque_ramps_in_again() {
    let m = robots::ets_marse();
    let q0 = home(&m);
    let task = sine(&m, 5.0);
    let mut dev = SimDevice::new(&m, &Scenario::default(), None, &q0, 7).unwrap();
    dev.faults = SimFaults { stale_from: Some(100), stale_cycles: 40, ..SimFaults::default() };
    let mut ctl = ctc(7);
    let mut s = Session::new(&m, &mut ctl, &task, None, &mut dev, no_ramp(&m, &q0)).unwrap();
    for _ in 0..400 {
        s.cycle().unwrap();
    }
    assert_eq!(s.supervisor().mode(), Mode::Safe, "still latched long after the link recovered");
    s.reset_fault().unwrap();
    let mut modes = Vec::new();
    for _ in 0..10 {
        modes.push(s.cycle().unwrap().mode);
    }
    assert!(modes.iter().all(|m| *m == Mode::Running), "no ramp configured: running again, {modes:?}");
    let causes: Vec<_> = s.supervisor().transitions().iter().map(|t| (t.from, t.to, t.cause)).collect();
    assert!(
        matches!(
            causes[..],
            [
                (Mode::RampIn, Mode::Running, None),
                (Mode::Running, Mode::Safe, Some(Fault::Stale { .. })),
                (Mode::Safe, Mode::RampIn, None),
                (Mode::RampIn, Mode::Running, None)
            ]
        ),
        "{causes:?}"
    );
}

#[test]
fn a_stop_ramps_torque_out_and_holds() {
    let m = robots::ets_marse();
    let q0 = home(&m);
    let task = sine(&m, 5.0);
    let mut dev = SimDevice::new(&m, &Scenario::default(), None, &q0, 7).unwrap();
    let mut ctl = ctc(7);
    let mut s = Session::new(&m, &mut ctl, &task, None, &mut dev, no_ramp(&m, &q0)).unwrap();
    for _ in 0..200 {
        s.cycle().unwrap();
    }
    s.stop();
    let mut modes = Vec::new();
    for _ in 0..1200 {
        modes.push(s.cycle().unwrap().mode);
    }
    assert_eq!(modes[0], Mode::RampOut);
    assert_eq!(*modes.last().unwrap(), Mode::Stopped);
    assert!(s.supervisor().fault().is_none(), "a stop is not a fault");
}

/// A device that accepts only joint positions.
struct PositionOnly(DeviceInfo);

impl Device for PositionOnly {
    fn info(&self) -> &DeviceInfo {
        &self.0
    }
    fn lifecycle(&self) -> Lifecycle {
        Lifecycle::Inactive
    }
    fn configure(&mut self) -> Result<()> {
        Ok(())
    }
    fn activate(&mut self) -> Result<()> {
        Ok(())
    }
    fn deactivate(&mut self) -> Result<()> {
        Ok(())
    }
    fn read(&mut self, _: &mut DeviceState) -> Result<()> {
        Ok(())
    }
    fn write(&mut self, _: &[f64], _: u16) -> Result<()> {
        Ok(())
    }
}

#[test]
fn a_session_refuses_what_does_not_fit_before_the_first_cycle() {
    let m = robots::ets_marse();
    let q0 = home(&m);
    let task = sine(&m, 1.0);
    let info = |joints: Vec<String>, command| DeviceInfo {
        name: "fake".into(),
        joints,
        rate_hz: RATE,
        state: StateInterfaces::default(),
        command,
        brakes: false,
        effort_limit: vec![10.0; 7],
        joint_limits: Vec::new(),
    };
    let names: Vec<String> = m.joints.iter().map(|j| j.name.clone()).collect();
    let err = |dev: &mut dyn Device, limits: Limits| {
        let mut ctl = ctc(7);
        Session::new(&m, &mut ctl, &task, None, dev, limits).err().expect("refused").to_string()
    };
    let lim = Limits::for_robot(&m, &q0).unwrap();
    let e = err(&mut PositionOnly(info(names.clone(), CommandInterface::Position)), lim.clone());
    assert!(e.contains("accepts joint positions only"), "{e}");
    let e = err(&mut PositionOnly(info(names[..6].to_vec(), CommandInterface::Torque)), lim.clone());
    assert!(e.contains("drives joints"), "{e}");
    let mut dev = SimDevice::new(&m, &Scenario::default(), None, &q0, 7).unwrap();
    let mut wide = lim.clone();
    wide.torque[0] *= 2.0;
    let e = err(&mut dev, wide);
    assert!(e.contains("shoulder") && e.contains("torque limit"), "{e}");
    let mut wide = lim;
    wide.upper[3] += 1.0;
    let e = err(&mut dev, wide);
    assert!(e.contains("must lie inside the robot's"), "{e}");
    // A controller whose needs the device does not meet.
    let mut avsmc = exorehab_core::control::registry::find("AVSMC-R")
        .unwrap()
        .instantiate(
            &[],
            &exorehab_core::control::BuildContext {
                model: &m,
                control_rate_hz: RATE,
                filter_cutoff: None,
                velocity: exorehab_core::control::tde::Velocity::Exact,
                q0: &q0,
                actuator_lag_s: 0.0,
            },
        )
        .unwrap();
    let mut dev = SimDevice::new(&m, &Scenario::default(), None, &q0, 7).unwrap();
    let e = Session::new(&m, avsmc.as_mut(), &task, None, &mut dev, Limits::for_robot(&m, &q0).unwrap())
        .err()
        .expect("refused")
        .to_string();
    assert!(e.contains("AVSMC-R needs a Cartesian reference"), "{e}");
}

#[test]
fn the_real_time_runner_paces_every_cycle_and_measures_it() {
    let _rt = realtime_lock();
    use exorehab_core::runtime::realtime::{benchmark, percentile};
    // Short and without SCHED_FIFO: a structural check, no timing is asserted.
    let m = robots::ets_marse();
    let r = benchmark(&m, 0.25, false, 0).unwrap();
    assert_eq!(r.cycle_ns.len(), 500, "0.25 s at 2 kHz");
    assert_eq!(r.wake_jitter_ns.len(), 500);
    assert!(!r.fifo && !r.memory_locked && r.warnings.is_empty());
    assert!(r.cycle_ns.iter().all(|c| *c > 0), "every cycle did work");
    assert_eq!(percentile(&[5, 1, 4, 2, 3], 50.0), 3);
    assert_eq!(percentile(&[5, 1, 4, 2, 3], 100.0), 5);
    assert_eq!(percentile(&[], 99.0), 0);
    assert!(benchmark(&m, -1.0, false, 0).is_err());
}

#[test]
fn a_session_runs_over_udp_against_the_emulator() {
    let _rt = realtime_lock();
    use exorehab_core::runtime::{emulator::Emulator, udp::UdpDevice};
    use std::time::Duration;
    let m = robots::ets_marse();
    let q0 = home(&m);
    let sim = SimDevice::new(&m, &Scenario::default(), None, &q0, 7).unwrap();
    let emu = Emulator::start("127.0.0.1:0", &m, sim).unwrap();
    let mut dev = UdpDevice::new(&emu.addr().to_string(), &m, Duration::from_millis(3)).unwrap();
    let task = sine(&m, 2.0);
    let mut ctl = ctc(7);
    let cycles = 1000u64;
    {
        let mut s = Session::new(&m, &mut ctl, &task, None, &mut dev, no_ramp(&m, &q0)).unwrap();
        assert_eq!(s.device().info().rate_hz, RATE, "the rate came with the HELLO");
        for _ in 0..cycles {
            s.cycle().unwrap();
        }
        s.close().unwrap();
    }
    let link = dev.stats();
    let served = emu.stop().unwrap();
    // Loopback on a loaded 2-core machine: most frames get through in time;
    // nothing is asserted on timing, only that the exchange works and is counted.
    assert!(link.states + link.timeouts == cycles, "{link:?}");
    assert!(link.states > cycles * 8 / 10, "{link:?}");
    assert!(served.commands > cycles * 7 / 10, "{served:?}");
    assert_eq!(link.malformed, 0);
}

#[test]
fn a_device_that_declares_another_robot_is_refused_at_the_handshake() {
    let _rt = realtime_lock();
    use exorehab_core::runtime::{emulator::Emulator, udp::UdpDevice};
    use std::time::Duration;
    let pam = robots::pam4();
    let sim = SimDevice::new(&pam, &Scenario::default(), None, &[0.5, 0.5, 0.5, 0.5], 1).unwrap();
    let emu = Emulator::start("127.0.0.1:0", &pam, sim).unwrap();
    let m = robots::ets_marse();
    let mut dev = UdpDevice::new(&emu.addr().to_string(), &m, Duration::from_millis(3)).unwrap();
    let e = dev.configure().unwrap_err().to_string();
    assert!(e.contains("declares joints") && e.contains("elbow_fe"), "{e}");
    assert_eq!(dev.lifecycle(), Lifecycle::Error);
    let bad = UdpDevice::new("not-an-address", &m, Duration::from_millis(3)).err().expect("refused").to_string();
    assert!(bad.contains("not an address"), "{bad}");
    // The device hears why (the runtime's NAK), as soon as its thread has read it.
    let heard = (0..200).find_map(|_| {
        std::thread::sleep(Duration::from_millis(10));
        emu.last_refusal()
    });
    let why = heard.expect("the device heard why");
    assert!(why.starts_with("refused: ") && why.contains("declares joints"), "{why}");
    assert_eq!(emu.stop().unwrap().refused, 1);
}

#[test]
fn a_session_on_its_own_thread_takes_requests_and_reports_its_end() {
    let _rt = realtime_lock();
    use exorehab_core::runtime::runner::{DeviceSpec, RunConfig, Runner};
    use std::time::Duration;
    let m = robots::ets_marse();
    let q0 = home(&m);
    let limits = no_ramp(&m, &q0);
    let task = sine(&m, 2.0);
    let runner = Runner::spawn(
        m.clone(),
        Box::new(ctc(7)),
        task,
        None,
        DeviceSpec::Sim { scenario: Scenario::default(), seed: 1, subject: None, patient: None },
        limits,
        RunConfig::seconds(0.6),
    )
    .unwrap();
    std::thread::sleep(Duration::from_millis(200));
    let mid = runner.status();
    assert!(mid.cycle > 0 && !mid.done, "{mid:?}");
    runner.estop();
    let out = runner.wait().unwrap();
    assert_eq!(out.fault, Some(Fault::Estop));
    assert_eq!(out.mode, Mode::Safe);
    // Nobody waits to reset it (safe_wait_s 0): it ends in the safe state, before its 0.6 s.
    assert!(out.timing.cycle_ns.len() < 1200, "ended at the e-stop: {}", out.timing.cycle_ns.len());
    assert!(out.transitions.iter().any(|t| t.to == Mode::Safe && t.cause == Some(Fault::Estop)));
}

#[test]
fn a_session_never_swings_the_arm_to_a_distant_start() {
    let m = robots::ets_marse();
    let q0 = home(&m);
    let mut start = q0.clone();
    start[3] -= 0.5; // the task starts 29° away from where the arm rests
    let task = Task::still(&start, 1.0);
    let mut dev = SimDevice::new(&m, &Scenario::default(), None, &q0, 7).unwrap();
    let mut ctl = ctc(7);
    let mut s = Session::new(&m, &mut ctl, &task, None, &mut dev, Limits::for_robot(&m, &q0).unwrap()).unwrap();
    let r = s.cycle().unwrap();
    assert_eq!(r.mode, Mode::Safe);
    assert!(
        matches!(s.supervisor().fault(), Some(Fault::StartMismatch { joint: 3, .. })),
        "{:?}",
        s.supervisor().fault()
    );
    for _ in 0..400 {
        s.cycle().unwrap();
    }
    let moved = (s.device().true_q()[3] - q0[3]).abs().to_degrees();
    assert!(moved < 1.0, "held where it was: moved {moved:.2}°");
}

/// Tests in this file run on parallel threads; the ones that keep real time
/// (a loop paced by a clock or by the emulator) take this lock, so on a
/// 2-core machine they never compete with each other for the processor.
fn realtime_lock() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|p| p.into_inner())
}

/// A session over UDP against the emulator with `faults` for `cycles`:
/// the link's and the emulator's counts, and the supervisor's verdict.
fn udp_with(
    faults: exorehab_core::runtime::emulator::NetFaults,
    cycles: u64,
) -> (exorehab_core::runtime::udp::LinkStats, exorehab_core::runtime::emulator::EmulatorStats, Option<Fault>, Option<u64>)
{
    use exorehab_core::runtime::{emulator::Emulator, udp::UdpDevice};
    use std::time::Duration;
    let m = robots::ets_marse();
    let q0 = home(&m);
    let sim = SimDevice::new(&m, &Scenario::default(), None, &q0, 7).unwrap();
    let emu = Emulator::start_with_faults("127.0.0.1:0", &m, sim, faults).unwrap();
    let mut dev = UdpDevice::new(&emu.addr().to_string(), &m, Duration::from_millis(5)).unwrap();
    let task = sine(&m, 3.0);
    let mut ctl = ctc(7);
    let (fault, at) = {
        let mut s = Session::new(&m, &mut ctl, &task, None, &mut dev, no_ramp(&m, &q0)).unwrap();
        let mut at = None;
        for k in 0..cycles {
            let r = s.cycle().unwrap();
            if at.is_none() && r.mode == Mode::Safe {
                at = Some(k);
            }
            let lim = &s.supervisor().limits().torque;
            assert!(s.supervised().iter().zip(lim).all(|(u, l)| u.is_finite() && u.abs() <= *l));
        }
        let f = s.supervisor().fault();
        s.close().unwrap();
        (f, at)
    };
    (dev.stats(), emu.stop().unwrap(), fault, at)
}

#[test]
fn the_link_counts_what_the_network_does_and_the_supervisor_catches_what_matters() {
    let _rt = realtime_lock();
    use exorehab_core::runtime::emulator::NetFaults;
    // Duplicates and reordering: counted and dropped, never acted on twice.
    let (link, emu, _, _) = udp_with(NetFaults { duplicate: 0.1, reorder: 0.05, seed: 1, ..NetFaults::default() }, 600);
    assert!(emu.duplicated > 0 && emu.reordered > 0, "{emu:?}");
    assert!(link.duplicates > 0, "{link:?}");
    // Random loss: every dropped frame is seen missing (skips and scheduling add more).
    let (link, emu, fault, _) = udp_with(NetFaults { loss: 0.05, seed: 2, ..NetFaults::default() }, 600);
    // (Frames dropped after the session's last read — the emulator runs on
    // until it is stopped — are never missed by the link.)
    let after = emu.cycles.saturating_sub(600);
    assert!(link.lost + after >= emu.dropped && emu.dropped > 0, "{link:?} {emu:?}");
    if let Some(f) = fault {
        assert!(matches!(f, Fault::SequenceGap { .. } | Fault::Stale { .. } | Fault::LateReading), "{f:?}");
    }
    // A burst of 40 lost frames (20 ms, past the 10 ms gap bound): the link watchdog trips within its bound.
    let (_, _, fault, at) =
        udp_with(NetFaults { burst_at: Some(300), burst_len: 40, seed: 3, ..NetFaults::default() }, 600);
    assert!(matches!(fault, Some(Fault::SequenceGap { .. } | Fault::Stale { .. } | Fault::LateReading)), "{fault:?}");
    assert!(at.unwrap() <= 300 + 40, "tripped at cycle {at:?}");
    // The cable pulled: no reading any more; stale within stale_s (20 periods) + 1 reads.
    let (link, _, fault, at) = udp_with(NetFaults { disconnect_at: Some(200), seed: 4, ..NetFaults::default() }, 400);
    // Stale, or a gap if this loaded machine stalled the loop long enough before it.
    assert!(matches!(fault, Some(Fault::Stale { .. } | Fault::SequenceGap { .. } | Fault::LateReading)), "{fault:?}");
    assert!(at.unwrap() <= 200 + 21 + 5, "tripped at cycle {at:?}");
    assert!(link.timeouts > 0);
    eprintln!("udp disconnect: safe state at cycle {:?} (disconnect at 200)", at);
}

#[test]
fn added_latency_and_jitter_within_a_period_pass_and_beyond_it_trip_the_link_watchdog() {
    let _rt = realtime_lock();
    use exorehab_core::runtime::emulator::NetFaults;
    // 150 µs late, ±100 µs: inside the 500 µs period; the readings come on
    // time (a late one here is this machine stalling the loop, rare).
    let (link, emu, fault, _) =
        udp_with(NetFaults { latency_us: 150.0, jitter_us: 100.0, seed: 5, ..NetFaults::default() }, 1000);
    eprintln!("latency 150 µs + jitter 100 µs: {link:?} {emu:?} {fault:?}");
    // At most 5 % late: this VM stalls the loop for milliseconds a few times a second (docs/performance.md).
    assert!(link.states > 900 && link.late <= 50, "{link:?}");
    assert!(!matches!(fault, Some(Fault::DeviceFault { .. })), "{fault:?}");
    // 15 ms late with 15 ms of jitter: readings stop coming every period;
    // one more than a period plus LATE_S (10 ms) after the last is late, and the supervisor trips on it.
    let (link, _, fault, at) =
        udp_with(NetFaults { latency_us: 15_000.0, jitter_us: 15_000.0, seed: 6, ..NetFaults::default() }, 400);
    eprintln!("latency 15 ms + jitter 15 ms: safe at cycle {at:?}, {fault:?}, {link:?}");
    assert!(matches!(fault, Some(Fault::LateReading | Fault::Stale { .. } | Fault::SequenceGap { .. })), "{fault:?}");
    assert!(link.late > 0 || link.timeouts > 0, "{link:?}");
    // Within a period plus LATE_S (21 periods) of the first late reading's due time, and the 15 ms it waited.
    assert!(at.unwrap() <= 60, "tripped at cycle {at:?}");
}

/// A soak: 60 s of simulated session at 2 kHz with a fault every 2 s drawn
/// from a seeded schedule (stale link, NaN, spike, device fault, e-stop,
/// controller NaN is covered above), each reset 0.5 s after it tripped.
/// Every fault is detected within its bound, none goes unnoticed, the
/// torque never passes its limit, the session runs every cycle, and the
/// recording holds every cycle once and every fault's transition.
#[test]
fn a_soak_with_a_fault_every_two_seconds_detects_every_one() {
    let _rt = realtime_lock(); // not real time, but 120,000 cycles of CPU the paced tests would lose
    use rand::{Rng, SeedableRng};
    let m = robots::ets_marse();
    let q0 = home(&m);
    let n = m.dof();
    let mut amplitude = vec![0.0; n];
    amplitude[3] = 0.2;
    let task =
        Task::Sinusoid { amplitude, frequency: vec![0.25; n], phase: vec![0.0; n], offset: q0.clone(), duration: 61.0 };
    let mut dev = SimDevice::new(&m, &Scenario::default(), None, &q0, 11).unwrap();
    let mut ctl = ctc(7);
    let limits = Limits { ramp_in_s: 0.2, ..Limits::for_robot(&m, &q0).unwrap() };
    let torque = limits.torque.clone();
    let mut s = Session::new(&m, &mut ctl, &task, None, &mut dev, limits).unwrap();
    // Every cycle and transition recorded, as a session on its runner records them.
    use exorehab_core::runtime::record::{CycleRecord, RecordConfig, Recorder};
    let path = std::env::temp_dir().join(format!("exorehab-soak-{}.mcap", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let mut recorder =
        Recorder::start(&m, RATE, RecordConfig { path: Some(path.clone()), ..RecordConfig::default() }).unwrap();
    let (mut rec, mut pushed) = (CycleRecord::default(), 0usize);
    let mut rng = rand::rngs::StdRng::seed_from_u64(2026);
    let (mut injected, mut detected) = (0u32, 0u32);
    let mut pending: Option<(u64, u64)> = None; // (injected at, bound)
    let mut reset_at: Option<u64> = None;
    for k in 0..120_000u64 {
        if k % 4000 == 1000 && pending.is_none() && s.supervisor().fault().is_none() {
            let at = k + 1;
            let f = &mut s.device_mut().faults;
            *f = SimFaults::default();
            let bound = match rng.gen_range(0..5) {
                0 => {
                    f.stale_from = Some(at);
                    f.stale_cycles = 50;
                    // The last fresh reading at − 1; stale_s (10 ms, 20 periods) and one period more.
                    at + 20
                }
                1 => {
                    f.nan_at = Some(at);
                    f.nan_joint = rng.gen_range(0..7);
                    at
                }
                2 => {
                    f.spike_at = Some(at);
                    f.spike_joint = rng.gen_range(0..7);
                    f.spike_rad = 0.1;
                    at
                }
                3 => {
                    f.device_fault_at = Some(at);
                    at
                }
                _ => {
                    s.estop();
                    at - 1
                }
            };
            pending = Some((at, bound));
            injected += 1;
        }
        let r = s.cycle().unwrap();
        rec.capture(&s);
        // This loop runs far faster than real time; let the writer keep up.
        while recorder.room() < 1000 {
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        recorder.push(&rec);
        for t in &s.supervisor().transitions()[pushed..] {
            recorder.push_transition(t);
        }
        pushed = s.supervisor().transitions().len();
        assert!(s.supervised().iter().zip(&torque).all(|(u, l)| u.abs() <= *l), "cycle {k}");
        if let Some((_, bound)) = pending {
            if r.mode == Mode::Safe {
                assert!(k <= bound, "fault {:?} detected at {k}, bound {bound}", s.supervisor().fault());
                detected += 1;
                pending = None;
                reset_at = Some(k + 1000);
            } else {
                assert!(k <= bound, "injected fault not detected by cycle {bound}");
            }
        } else {
            assert!(
                r.mode != Mode::Safe || reset_at.is_some(),
                "a fault nobody injected at {k}: {:?}",
                s.supervisor().fault()
            );
        }
        if reset_at == Some(k) {
            s.device_mut().faults = SimFaults::default();
            // Refused while the last reading still carries the cause (a device fault's status bit).
            reset_at = s.reset_fault().err().map(|_| k + 1);
        }
    }
    let summary = recorder.finish().unwrap();
    eprintln!("soak: {injected} faults injected, {detected} detected, {} cycles recorded", summary.cycles);
    assert_eq!(s.cycles(), 120_000, "every cycle ran");
    assert!(injected >= 25, "{injected} faults injected");
    assert_eq!(detected, injected, "every fault detected");
    // The recording: every cycle once, in order; every transition with its cause.
    assert_eq!((summary.cycles, summary.dropped), (120_000, 0));
    let bytes = std::fs::read(&path).unwrap();
    let (mut next, mut safe_with_cause) = (0u64, 0u32);
    for msg in mcap::MessageStream::new(&bytes).unwrap() {
        let msg = msg.unwrap();
        let v: serde_json::Value = serde_json::from_slice(&msg.data).unwrap();
        match msg.channel.topic.as_str() {
            "/exorehab/cycle" => {
                assert_eq!(v["cycle"].as_u64(), Some(next));
                next += 1;
            }
            "/exorehab/transition" if v["to"] == "safe" => {
                assert!(v["cause"].is_string(), "{v}");
                safe_with_cause += 1;
            }
            _ => {}
        }
    }
    assert_eq!(next, 120_000);
    assert_eq!(safe_with_cause, injected, "every fault's transition recorded with its cause");
    let _ = std::fs::remove_file(&path);
}

#[test]
fn the_soft_zone_does_not_fight_a_task_that_holds_a_joint_on_its_stop() {
    // ETS-MARSE's home rests the shoulder on its 0° stop: inside the soft
    // zone, where the reference is. The zone lets the task hold it there.
    let m = robots::ets_marse();
    let mut q0 = vec![0.0; 7];
    q0[3] = std::f64::consts::FRAC_PI_2;
    let mut amplitude = vec![0.0; 7];
    amplitude[3] = 0.2;
    let task =
        Task::Sinusoid { amplitude, frequency: vec![0.5; 7], phase: vec![0.0; 7], offset: q0.clone(), duration: 2.0 };
    let mut dev = SimDevice::new(&m, &Scenario::default(), None, &q0, 7).unwrap();
    let mut ctl = ctc(7);
    let mut s = Session::new(&m, &mut ctl, &task, None, &mut dev, no_ramp(&m, &q0)).unwrap();
    let mut worst = 0.0f64;
    for k in 0..2000 {
        s.cycle().unwrap();
        assert_eq!(s.supervisor().fault(), None);
        if k > 200 {
            worst = worst.max((s.device().true_q()[0] - q0[0]).abs());
            let (sup, cmd) = (s.supervised()[0], s.controller_command()[0]);
            assert!((sup - cmd).abs() < 1.0, "cycle {k}: the zone added {} N·m to the shoulder", sup - cmd);
        }
    }
    assert!(worst.to_degrees() < 0.5, "the shoulder left its stop by {:.2}°", worst.to_degrees());
}

#[test]
fn the_handle_leaving_its_box_trips_the_supervisor_and_a_wide_box_does_not() {
    let m = robots::ets_marse();
    let q0 = home(&m);
    let mut data = Data::new(&m);
    let x0 = fk(&m, &mut data, &q0, m.end_effector).unwrap().trans;
    // The elbow swings 0.2 rad: the handle moves by centimetres. A box 1 cm
    // around the start posture is left within the first second.
    let tight = move |mm: &Model, q: &[f64]| {
        let mut l = no_ramp(mm, q);
        l.handle_box = Some([[x0.x - 0.01, x0.y - 0.01, x0.z - 0.01], [x0.x + 0.01, x0.y + 0.01, x0.z + 0.01]]);
        l
    };
    let r = session_run(&mut ctc(7), SimFaults::default(), 2000, tight, None);
    let k = r.detected.expect("left the box");
    assert!(matches!(r.fault, Some(Fault::HandleOutOfBox { .. })), "{:?}", r.fault);
    eprintln!("handle out of a 1 cm box: safe at cycle {k}, excursion after {:.3}°", excursion_deg(&r, k));
    assert!(excursion_deg(&r, k) < 2.0);
    let wide = move |mm: &Model, q: &[f64]| {
        let mut l = no_ramp(mm, q);
        l.handle_box = Some([[x0.x - 1.0, x0.y - 1.0, x0.z - 1.0], [x0.x + 1.0, x0.y + 1.0, x0.z + 1.0]]);
        l
    };
    let r = session_run(&mut ctc(7), SimFaults::default(), 2000, wide, None);
    assert_eq!(r.fault, None);
    // A box inside out is refused naming it.
    let mut l = Limits::for_robot(&m, &q0).unwrap();
    l.handle_box = Some([[0.1, 0.0, 0.0], [0.0, 1.0, 1.0]]);
    let e = l.check(&m).unwrap_err().to_string();
    assert!(e.contains("handle_box"), "{e}");
}

/// Pause holds the reference still (velocity and acceleration zero, the
/// position where it was) and the arm with it; resume goes on from exactly
/// where the reference was held: it leaves rest through a lead-in (its
/// clock's rate rising 0 → 1) and then follows the task at the time it
/// would have had, less the time paused and half each lead-in's length; it
/// never jumps.
#[test]
fn pause_holds_the_reference_and_resume_goes_on_from_it() {
    let m = robots::ets_marse();
    let q0 = home(&m);
    let task = sine(&m, 4.0);
    let mut dev = SimDevice::new(&m, &Scenario::default(), None, &q0, 7).unwrap();
    let lim = Limits::for_robot(&m, &q0).unwrap();
    let mut ctl = ctc(m.dof());
    let mut s = Session::new(&m, &mut ctl, &task, None, &mut dev, lim).unwrap();
    let (pause_at, resume_at) = (1000u64, 3000u64);
    let n = m.dof();
    let (mut q, mut qd, mut qdd) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let mut held = Vec::new();
    let mut last: Vec<f64> = Vec::new();
    // The task's fastest joint speed: no cycle's reference moves by more than this × the period.
    let top = 0.2 * 2.0 * std::f64::consts::PI * 0.5;
    // The lead-in's length for that speed (the task moves at it at its start and at the resume).
    use exorehab_core::runtime::clock::RefClock;
    let lead_s = RefClock::lead_in_duration(0.5, top, Limits::for_robot(&m, &q0).unwrap().approach_jerk);
    let lead = (lead_s * RATE).ceil() as u64;
    for k in 0..5000u64 {
        if k == pause_at {
            s.pause();
        }
        if k == resume_at {
            s.resume();
        }
        let t_ref = s.reference_time();
        let r = s.cycle().unwrap();
        let (q_des, qd_des, qdd_des) = s.desired();
        if k == pause_at - 1 {
            held = q_des.to_vec();
        }
        if (pause_at..resume_at).contains(&k) {
            assert!(s.paused());
            assert_eq!(q_des, &held[..], "cycle {k}: the held reference moved");
            assert!(qd_des.iter().chain(qdd_des).all(|v| *v == 0.0), "cycle {k}: a held reference has no rates");
        }
        if k == resume_at {
            assert!(qd_des.iter().all(|v| *v == 0.0), "resumed from rest");
        }
        if !last.is_empty() {
            for j in 0..n {
                assert!((q_des[j] - last[j]).abs() <= top / RATE * 1.0001, "cycle {k}: the reference jumped");
            }
        }
        last = q_des.to_vec();
        if k > resume_at + lead {
            // Past the lead-in: the task at the reference's own time.
            task.sample(t_ref, &mut q, &mut qd, &mut qdd);
            for j in 0..n {
                assert!((q_des[j] - q[j]).abs() < 1e-12, "cycle {k} joint {j}: {} vs {}", q_des[j], q[j]);
                assert!((qd_des[j] - qd[j]).abs() < 1e-12);
            }
        }
        if k == resume_at - 1 {
            // The arm held still with the reference: after 1 s paused it is at the held posture.
            let err = s.device().true_q().iter().zip(&held).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            assert!(err < 0.01, "the arm is {err} rad from the held posture");
        }
        if k > 1100 {
            // After the 0.5 s ramp in.
            assert_eq!(r.mode, Mode::Running, "cycle {k}: pausing is not a mode change of the supervisor");
        }
    }
    // Task time lost: the pause, and half of each of the two lead-ins (start, resume; each at most `lead`).
    let lost = 5000.0 / RATE - s.reference_time() - (resume_at - pause_at) as f64 / RATE;
    assert!(lost > 0.0 && lost <= lead as f64 / RATE + 1e-9, "{lost} s lost beyond the pause");
    assert_eq!(s.paused_cycles(), resume_at - pause_at);
    assert!(s.supervisor().fault().is_none());
}

/// A session in an active mode knows its wearer from before its first
/// cycle: the wearer is placed at the task's start posture (the active
/// mode has no reference before its first sample) and the session runs.
#[test]
fn an_active_session_takes_its_wearer_before_the_first_cycle() {
    use exorehab_core::reference::active::{ActiveReference, Mode as Active};
    use exorehab_core::world::human::{Sex, Subject};
    let m = robots::ets_marse();
    let q0 = home(&m);
    let task = sine(&m, 3.0);
    let who = Subject::new("wearer", Sex::Female, 1.62, 58.0).unwrap();
    let mut dev = SimDevice::new(&m, &Scenario::default(), Some(&who), &q0, 5).unwrap();
    let mut active = ActiveReference::new(Active::Compliance { kf_force: 0.001, kf_moment: 0.01 }, 3.0);
    let mut ctl = ctc(m.dof());
    let lim = Limits::for_robot(&m, &q0).unwrap();
    let mut s = Session::new(&m, &mut ctl, &task, Some(&mut active), &mut dev, lim).unwrap();
    s.set_wearer(&who).unwrap();
    for _ in 0..200 {
        s.cycle().unwrap();
    }
    assert_eq!(s.supervisor().fault(), None);
}
