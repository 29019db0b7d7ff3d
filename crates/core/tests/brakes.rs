//! The control word on every robot: brakes engage holding the arm and only
//! then does torque go off; a ramp-in releases them first and ramps once they
//! are off; a link fault hands the arm to the device's own quick stop; the
//! device's own safe state (its watchdog) is stable, worn, on every robot.
//! Bounds are in seconds and degrees.
//!
//! `cargo test --release --test brakes -- --nocapture` prints every figure.

mod common;

use common::*;
use exorehab_core::runtime::device::control::{self, Drive};
use exorehab_core::runtime::sim_device::{Brakes, SimFaults};
use exorehab_core::runtime::supervisor::Fault;
use exorehab_core::runtime::{Device, DeviceState, Mode, SimDevice};
use exorehab_core::world::scenario::Scenario;

/// ASSUMED: spring-applied holding brakes engage in 40 ms and release in
/// 60 ms (within drive vendors' 10–100 ms).
const BRAKES: Brakes = Brakes { engage_s: 0.04, release_s: 0.06 };

fn braked(d: SimDevice) -> SimDevice {
    d.with_brakes(BRAKES).unwrap()
}

#[test]
fn a_ramp_in_releases_the_brakes_first_and_an_estop_engages_them_holding() {
    let mut failures = Vec::new();
    for m in models() {
        let dt = 1.0 / rate(&m);
        let at = (2.0 / dt) as usize;
        let r = run_on(
            &m,
            "CTC",
            &matrix_law(&m),
            4.0,
            braked,
            |_| {},
            |k, s| {
                if k == at {
                    s.estop();
                }
            },
        );
        // The start: braked until released, released within its time plus a period.
        let released = r.braked.iter().position(|b| !b).expect("the brakes release");
        let release_s = released as f64 * dt;
        let start_exc = r.excursion_deg(0, released + 1);
        eprintln!(
            "{}: brakes released after {:.0} ms; the arm moved {start_exc:.3}° meanwhile",
            m.name,
            release_s * 1e3
        );
        if release_s > BRAKES.release_s + 1.5 * dt {
            failures.push(format!("{}: released after {release_s} s", m.name));
        }
        if start_exc > 0.5 {
            failures.push(format!("{}: the arm moved {start_exc:.2}° before its brakes released", m.name));
        }
        // While torque flows, the brakes are asked released and operation enabled.
        for k in 0..at {
            if matches!(r.modes[k], Mode::RampIn | Mode::Running) {
                let w = r.words[k];
                if control::drive(w) != Drive::Operate || w & control::RELEASE_BRAKES == 0 {
                    failures.push(format!("{}: cycle {k} in {:?} sent 0x{w:04x}", m.name, r.modes[k]));
                    break;
                }
            }
        }
        // After the e-stop: the brakes engage; until they report on, torque holds (operation
        // enabled); once on, torque off.
        let k0 = r.first_safe.expect("the e-stop");
        let engaged = (k0..r.braked.len()).find(|&k| r.braked[k]).expect("the brakes engage");
        let engage_s = (engaged - k0) as f64 * dt;
        for k in k0..r.words.len() {
            let w = r.words[k];
            if w & control::RELEASE_BRAKES != 0 {
                failures.push(format!("{}: cycle {k} in the safe state asks the brakes released", m.name));
                break;
            }
            // The word of cycle k is answered by the brakes' state after it; torque may be off
            // only once the brakes had reported engaged in an earlier reading.
            if control::drive(w) != Drive::Operate && !r.braked[k - 1] {
                failures.push(format!("{}: torque off at cycle {k} before the brakes were on", m.name));
                break;
            }
        }
        let off = r.words[engaged + 2..].iter().all(|w| control::drive(*w) == Drive::Disabled)
            && r.tau[engaged + 2..].iter().all(|t| t.iter().all(|u| *u == 0.0));
        let v = r.peak_speed_deg(k0.saturating_sub(1), k0 + 1);
        let exc = r.excursion_deg(k0, r.q.len());
        let bound = stop_bound_deg(&m, v);
        eprintln!(
            "{}: e-stop at {v:.1}°/s: brakes on after {:.0} ms, the arm moved {exc:.2}° (bound {bound:.1}°), torque \
             off after: {off}",
            m.name,
            engage_s * 1e3
        );
        if engage_s > BRAKES.engage_s + 1.5 * dt {
            failures.push(format!("{}: engaged after {engage_s} s", m.name));
        }
        if !off {
            failures.push(format!("{}: torque not off once the brakes were on", m.name));
        }
        if exc > bound {
            failures.push(format!("{}: moved {exc:.2}° after the e-stop (bound {bound:.1}°)", m.name));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn brakes_that_never_release_fault_the_ramp_in_and_the_arm_stays_held() {
    for m in models() {
        let stuck = |d: SimDevice| d.with_brakes(Brakes { engage_s: 0.04, release_s: 10.0 }).unwrap();
        let r = run_on(&m, "CTC", &matrix_law(&m), 1.5, stuck, |_| {}, |_, _| {});
        let k = r.first_safe.unwrap_or_else(|| panic!("{}: no fault", m.name));
        let t = k as f64 * r.dt;
        let exc = r.excursion_deg(0, r.q.len());
        eprintln!("{}: {:?} after {:.0} ms; the arm moved {exc:.3}°", m.name, r.fault, t * 1e3);
        assert_eq!(r.fault, Some(Fault::BrakeRelease), "{}", m.name);
        // Limits::brake_s (0.3 s), whatever the rate.
        assert!((0.3..=0.3 + 2.0 * r.dt).contains(&t), "{}: {t} s", m.name);
        assert!(exc < 0.5, "{}: the arm moved {exc}°", m.name);
    }
}

#[test]
fn a_link_fault_hands_the_arm_to_the_devices_quick_stop_on_every_robot() {
    for m in models() {
        let dt = 1.0 / rate(&m);
        let at = (2.0 / dt) as u64;
        let stale = |mut d: SimDevice| {
            d.faults = SimFaults { stale_from: Some(at), stale_cycles: 100_000, ..SimFaults::default() };
            d
        };
        let r = run_on(&m, "CTC", &matrix_law(&m), 5.0, stale, |_| {}, |_, _| {});
        let k = r.first_safe.expect("stale link detected");
        assert!(matches!(r.fault, Some(Fault::Stale { .. })), "{}: {:?}", m.name, r.fault);
        assert!(r.words[k..].iter().all(|w| control::drive(*w) == Drive::QuickStop), "{}", m.name);
        let v = r.peak_speed_deg(k.saturating_sub(1), k + 1);
        let per_s = rate(&m) as usize;
        let exc = r.excursion_deg(k, k + per_s);
        // Still once the hold's own stopping time has passed (three of them, as after an e-stop):
        // PAM-4's hold, slowed by its muscles, takes longer than half a second to stop an arm
        // that was moving at the task's speed.
        let settle = k + (settle_s(&m) * rate(&m)) as usize;
        let late = r.peak_speed_deg(settle, settle + per_s / 2);
        let bound = stop_bound_deg(&m, v);
        eprintln!(
            "{}: stale link at {v:.1}°/s: the device's quick stop held it within {exc:.2}° (bound {bound:.1}°), \
             ≤ {late:.1}°/s over the half second after it settled",
            m.name
        );
        assert!(exc <= bound, "{}: {exc}° (bound {bound}°)", m.name);
        assert!(late < 5.0, "{}: still moving at {late}°/s", m.name);
    }
}

/// The device's own safe state, alone: for 2 s the worn arm is carried by
/// the torque a runtime's hold would send, then the runtime goes silent
/// (or sends nonsense) and the device's watchdog trips; its hold, taking
/// over the load it was applying, keeps the arm within 5° and still.
#[test]
fn the_devices_own_safe_state_is_stable_worn_on_every_robot() {
    for m in models() {
        let dt = 1.0 / rate(&m);
        let q0 = home(&m);
        let mut dev = SimDevice::new(&m, &Scenario::default(), Some(&subject()), &q0, 5).unwrap();
        dev.configure().unwrap();
        dev.activate().unwrap();
        let mut state = DeviceState::new(m.dof());
        let mut hold = exorehab_core::runtime::sim_device::FirmwareHold::new(&m, &q0, dt, &vec![0.0; m.dof()]).unwrap();
        let mut cmd = vec![0.0; m.dof()];
        for _ in 0..(2.0 / dt) as usize {
            dev.read(&mut state).unwrap();
            // The arm carried by a hold on the device's side until the runtime dies.
            hold.command(&m, &state, &dev.info().command.clone(), &mut cmd);
            dev.write(&cmd, control::OPERATE).unwrap();
        }
        dev.watchdog_trip();
        let start = dev.true_q().to_vec();
        let (mut exc, mut late) = (0.0f64, 0.0f64);
        let cycles = (3.0 / dt) as usize;
        for k in 0..cycles {
            dev.read(&mut state).unwrap();
            assert!(state.status & exorehab_core::runtime::device::status::FAULT != 0);
            // A runtime that died sends nothing; a broken one may send anything: the device ignores it.
            dev.write(&vec![1e3; m.dof()], control::OPERATE).unwrap();
            let d = dev.true_q().iter().zip(&start).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            exc = exc.max(d);
            if k > cycles / 2 {
                late = late.max(dev.true_qd().iter().fold(0.0, |a: f64, v| a.max(v.abs())));
            }
        }
        let (exc, late) = (exc.to_degrees(), late.to_degrees());
        eprintln!(
            "{}: the device's own safe state held the worn arm within {exc:.2}°, ≤ {late:.2}°/s after 1.5 s",
            m.name
        );
        assert!(exc < 5.0, "{}: {exc}°", m.name);
        assert!(late < 1.0, "{}: {late}°/s", m.name);
    }
}
