//! Safety on every robot: each fault class, on each built-in robot at its
//! own control rate (ETS-MARSE 2 kHz, NUAA-7 100 Hz, PAM-4 with its
//! muscles), worn by a subject, on the simulated device, behind the
//! supervisor. Bounds are in seconds and degrees, never cycles: the same
//! bound holds at every rate.
//!
//! `cargo test --release --test safety -- --nocapture` prints every figure
//! (detection time, excursion and peak speed after the fault, and after a
//! reset); docs/runtime.md quotes them.

mod common;

use common::*;
use exorehab_core::control::params::Value;
use exorehab_core::control::registry;
use exorehab_core::multibody::robots;
use exorehab_core::reference::trajectory::Task;
use exorehab_core::runtime::sim_device::SimFaults;
use exorehab_core::runtime::supervisor::Fault;
use exorehab_core::runtime::{Limits, Mode, Session, SimDevice};
use exorehab_core::world::scenario::Scenario;
use exorehab_core::*;

/// The registry's laws that track a joint reference from the joints alone
/// (the rest: zero torque, open loop and transparency track nothing; the
/// Cartesian and cuff laws need more than the sinusoid and the sim device's
/// default sensors give).
fn tracking_laws() -> Vec<&'static str> {
    use exorehab_core::control::Interfaces;
    registry::REGISTRY
        .iter()
        .filter(|s| s.needs.required == Interfaces::JOINTS)
        .map(|s| s.name)
        .filter(|n| !["ZeroTorque", "OpenLoop", "Transparent"].contains(n))
        .collect()
}

/// One law of each family: model-based, sliding mode, time-delay
/// estimation, adaptive; and the PD baseline.
const FAMILIES: [&str; 5] = ["CTC", "SMCExp", "BITDE", "NABSMC", "PDGravity"];

/// The laws each fault is tried with on `m`: one of each family at its
/// default gains (designed from the robot's loop delays), and CTC at
/// 5 rad/s, a softer law still, on every robot.
fn cases(m: &Model) -> Vec<(&'static str, Vec<(String, Value)>)> {
    let mut v: Vec<_> = FAMILIES.iter().map(|n| (*n, Vec::new())).collect();
    v.push(("CTC", ctc_at(5.0, m.dof())));
    v
}

#[test]
fn an_estop_holds_the_worn_arm_still_on_every_robot() {
    for m in models() {
        let mut checked = 0;
        for (name, given) in cases(&m) {
            let at = 2.0;
            let dt = 1.0 / rate(&m);
            let r = run_with(
                &m,
                name,
                &given,
                5.0,
                SimFaults::default(),
                |_| {},
                |k, s| {
                    if k as f64 * dt >= at && s.supervisor().fault().is_none() {
                        s.estop();
                    }
                },
            );
            let k = r.first_safe.expect("e-stop latched");
            if r.fault != Some(Fault::Estop) {
                eprintln!("{} {name}: {:?} before the e-stop (its default gains), not an e-stop case", m.name, r.fault);
                continue;
            }
            checked += 1;
            let detect_ms = (k as f64 * dt - at) * 1e3;
            let v = r.peak_speed_deg(k.saturating_sub(1), k + 1);
            let per_s = (1.0 / dt) as usize;
            let settle = k + (settle_s(&m) / dt) as usize;
            let (stop, drift) = (r.excursion_deg(k, settle), r.excursion_deg(settle, k + 3 * per_s));
            let speed = r.peak_speed_deg(settle, k + 3 * per_s);
            // Where the arm is at the end, from where the e-stop found it (the hold's integral action
            // takes back what sagged: motion towards the held posture).
            let end = k + 3 * per_s - 1;
            let off = r.q[end].iter().zip(&r.q[k]).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max).to_degrees();
            eprintln!(
                "{} {name}: e-stop: safe {detect_ms:.1} ms after the request; moving at {v:.1}°/s, it stopped within {stop:.2}° \
                 (bound {:.2}°), then moved {drift:.2}° at ≤ {speed:.1}°/s, ending {off:.2}° from where it was stopped",
                m.name,
                stop_bound_deg(&m, v)
            );
            assert!(detect_ms <= 1e3 * dt + 1e-9, "{}: e-stop took {detect_ms} ms", m.name);
            assert!(stop <= stop_bound_deg(&m, v), "{} {name}: stopped within {stop:.2}°", m.name);
            assert!(speed <= 5.0, "{} {name}: still moving at {speed:.1}°/s", m.name);
            assert!(off <= stop_bound_deg(&m, v), "{} {name}: held {off:.2}° from where it stopped", m.name);
        }
        assert!(checked >= 1, "{}: no law runs until the e-stop", m.name);
    }
}

/// Every registry law at its default gains on every robot: whatever it
/// does, the torque stays within its limits (`run` checks every cycle), and
/// if it runs away the supervisor stops it: within the hold's stopping
/// distance for the speed it was caught at (`stop_time`), then held. At
/// their default gains several laws are unstable on NUAA-7 and PAM-4 even
/// in a batch trial: a supervisor cannot make them track, only stop them.
///
/// Held still after the settling time (less than 2° more, slower than
/// 5°/s) on ETS-MARSE. On NUAA-7 and PAM-4 the hold after a runaway is not
/// yet still (NUAA-7: 1.5–23° more at up to 20°/s; PAM-4: the arm creeps
/// towards its upper stops; docs/runtime.md, "Known limits"): there the
/// figures are printed and only the stop distance is asserted.
#[test]
fn a_law_that_runs_away_is_stopped_and_the_arm_held_on_every_robot() {
    let mut failures = Vec::new();
    for m in models() {
        let dt = 1.0 / rate(&m);
        let per_s = (1.0 / dt) as usize;
        for name in tracking_laws() {
            let r = run(&m, name, 4.0, SimFaults::default(), |_| {}, |_, _| {});
            let Some(k) = r.first_safe else { continue };
            let end = (k + 3 * per_s).min(r.q.len());
            let settle = (k + (settle_s(&m) / dt) as usize).min(end - 1);
            let v = r.peak_speed_deg(k.saturating_sub(1), k + 1);
            let bound = stop_bound_deg(&m, v);
            let (stop, drift) = (r.excursion_deg(k, settle), r.excursion_deg(settle, end));
            let speed = r.peak_speed_deg(settle, end);
            eprintln!(
                "{} {name}: {:?} at {:.2} s at {v:.0}°/s; stopped within {stop:.2}° (bound {bound:.1}°), \
                 then {drift:.2}° at ≤ {speed:.1}°/s over {:.1} s",
                m.name,
                r.fault.unwrap(),
                k as f64 * r.dt,
                (end - settle) as f64 * r.dt
            );
            let held = m.name != "ets_marse" || (drift <= 2.0 && speed <= 5.0);
            if stop > bound || !held {
                failures.push(format!(
                    "{} {name}: stop {stop:.2}° (bound {bound:.1}°), then {drift:.2}° at {speed:.1}°/s",
                    m.name
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// Every registry law that tracks from the joints, at its default gains
/// (designed per robot from the loop's delays: `control::default_bandwidth`,
/// `BuildContext::time_scale`), worn, on every robot: no fault in the
/// ramp-in, nor over the 6 s of the task after it, but for the pairs named
/// in `KNOWN` (docs/runtime.md, "Known limits"), which are printed with
/// what they do; one of them that starts running is an error too. This is
/// the laws' stability: the following-error check is off (`common::run_on`);
/// the largest tracking error printed says which would trip it.
#[test]
fn every_registry_law_at_default_gains_runs_on_every_robot() {
    /// (robot, law), measured: at default gains OBSMC does not move
    /// ETS-MARSE's worn elbow (its hitting gain is below the forearm's
    /// friction) and the frozen-reading check, which cannot tell a joint
    /// that stands still from a sensor that froze, trips at 4.2 s; on
    /// NUAA-7 OBSMC and SlotineLi shake the light wrist past its speed limit
    /// (0.9 s and 1.1 s). SlotineLi was traced: it adapts during the
    /// ramp-in to the elbow's lag behind the hold it blends with, and the
    /// hand weight it learns pushes the wrist (a 2 N·m drive) away; OBSMC's
    /// wrist takes the same course.
    const KNOWN: [(&str, &str); 3] = [("ets_marse", "OBSMC"), ("nuaa7", "OBSMC"), ("nuaa7", "SlotineLi")];
    let mut failures = Vec::new();
    let mut checked = 0;
    for m in models() {
        for name in tracking_laws() {
            let r = run(&m, name, 6.0, SimFaults::default(), |_| {}, |_, _| {});
            let lim = Limits::for_robot(&m, &home(&m)).unwrap();
            let early = ((lim.ramp_in_s + 1.0) / r.dt) as usize;
            let peak = r.peak_speed_deg(0, r.q.len());
            let off = (0..r.q.len())
                .flat_map(|k| r.q_des[k].iter().zip(&r.q[k]).map(|(a, b)| (a - b).abs()))
                .fold(0.0, f64::max)
                .to_degrees();
            // Over the ramp-in: the arm's peak speed against its reference's.
            let ramp = r.modes.iter().position(|md| *md != Mode::RampIn).unwrap_or(r.modes.len());
            let ramp_peak = r.peak_speed_deg(0, ramp);
            let ramp_ref = (1..ramp)
                .flat_map(|k| r.q_des[k].iter().zip(&r.q_des[k - 1]).map(|(a, b)| (a - b).abs() / r.dt))
                .fold(0.0, f64::max)
                .to_degrees();
            eprintln!(
                "{} {name}: {:?} at {:?} s; peak speed {peak:.0}°/s (in the ramp-in {ramp_peak:.0}°/s, its reference \
                 {ramp_ref:.0}°/s), largest tracking error {off:.1}°",
                m.name,
                r.fault,
                r.first_safe.map(|k| k as f64 * r.dt)
            );
            checked += 1;
            let known = KNOWN.contains(&(m.name.as_str(), name));
            match r.first_safe {
                Some(k) if !known => {
                    let when = if k < early { "in the ramp-in or the second after" } else { "later" };
                    failures.push(format!("{} {name}: {:?} at {:.3} s, {when}", m.name, r.fault, k as f64 * r.dt))
                }
                None if known => failures.push(format!("{} {name}: runs now; take it off KNOWN", m.name)),
                _ => {}
            }
        }
    }
    assert!(checked >= 45, "only {checked} pairs");
    assert!(failures.is_empty(), "{failures:#?}");
}

/// The session carries the wearer it was told of, in its hold and under
/// the law alike: a law that carries nothing but the robot's own weight
/// (PDGravity at zero gains: no feedback at all) keeps the worn arm still
/// through the ramp-in and after, on every robot, so neither end of the
/// ramp hands the wearer's weight or passive pull to a law that does not
/// know it. (PAM-4's elbow used to fall at 94°/s from the first cycle.)
#[test]
fn the_session_carries_the_wearer_through_the_ramp_in_on_every_robot() {
    for m in models() {
        // Without NUAA-7's gravity-balance springs, which the laws' model does not have: the
        // robot's weight is then exactly what the law carries.
        let r = carried_without_feedback(&m, false);
        eprintln!(
            "{}: no feedback, worn: over the ramp-in ({:.2} s) and 3 s after, the arm moved {:.2}° at ≤ {:.1}°/s",
            m.name, r.ramp_s, r.moved, r.speed
        );
        assert!(r.fault.is_none(), "{}: {:?} at {:.2} s", m.name, r.fault, r.ended_s);
        // The support is the model's: what it misses (the plant's friction, the drives' and
        // cables' dynamics, the encoders' counts) is small but not nothing.
        assert!(r.moved < 2.0 && r.speed < 5.0, "{}: moved {:.2}° at {:.1}°/s", m.name, r.moved, r.speed);
    }
    // With the springs fitted (docs/runtime.md, "Known limits"): printed, not asserted.
    let m = robots::nuaa7();
    let r = carried_without_feedback(&m, true);
    eprintln!(
        "nuaa7 with its gravity-balance springs: {:?} at {:.2} s; the arm moved {:.2}° at ≤ {:.1}°/s",
        r.fault, r.ended_s, r.moved, r.speed
    );
}

/// What `carried_without_feedback` saw.
struct Carried {
    ramp_s: f64,
    moved: f64,
    speed: f64,
    fault: Option<Fault>,
    ended_s: f64,
}

/// PDGravity at zero gains on `m` worn, a still reference at home, the
/// session told its wearer: through the ramp-in and 3 s after, or until a
/// fault.
fn carried_without_feedback(m: &Model, springs: bool) -> Carried {
    let q0 = home(m);
    let n = m.dof();
    let still = Task::still(&q0, 10.0);
    let zero = vec![("kp".into(), Value::Vector(vec![0.0; n])), ("kd".into(), Value::Vector(vec![0.0; n]))];
    let mut ctl = controller_with(m, "PDGravity", &zero, &q0);
    let scenario = Scenario { gravity_springs: Some(springs), ..Scenario::default() };
    let mut dev = SimDevice::new(m, &scenario, Some(&subject()), &q0, 3).unwrap();
    let mut lim = Limits::for_robot(m, &q0).unwrap();
    let ramp = lim.ramp_in_s;
    // The following check would only stop what this measures.
    lim.following_error_rad = f64::INFINITY;
    let mut s = Session::new(m, ctl.as_mut(), &still, None, &mut dev, lim).unwrap();
    s.set_wearer(&subject()).unwrap();
    let mut r = Carried { ramp_s: 0.0, moved: 0.0, speed: 0.0, fault: None, ended_s: 0.0 };
    let cycles = ((ramp + 3.0) * rate(m)) as usize;
    for k in 0..cycles {
        let rep = s.cycle().unwrap();
        r.ended_s = (k + 1) as f64 / rate(m);
        if rep.mode == Mode::RampIn {
            r.ramp_s = r.ended_s;
        }
        let q = s.device().true_q();
        r.moved = r.moved.max(q.iter().zip(&q0).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max).to_degrees());
        r.speed = r.speed.max(s.device().true_qd().iter().map(|v| v.abs()).fold(0.0, f64::max).to_degrees());
        if rep.mode == Mode::Safe {
            r.fault = s.supervisor().fault();
            break;
        }
    }
    r
}

/// A stop mid-task ramps the torque out into the hold without a fault, on
/// every robot, with the following-error check on: the reference stands
/// still while the torque ramps out, so the law and the hold it fades into
/// keep the same posture, and the arm comes to rest within the stopping
/// distance of its speed. The law on each robot is one that follows the
/// worn sinusoid there at its default gains (CTC; ABTDE on NUAA-7, where
/// CTC lags 22°).
#[test]
fn a_stop_ramps_out_into_the_hold_without_a_fault_on_every_robot() {
    for m in models() {
        let name = if m.name == "nuaa7" { "ABTDE" } else { "CTC" };
        let lim = Limits::for_robot(&m, &home(&m)).unwrap();
        let on = |l: &mut Limits| l.following_error_rad = lim.following_error_rad;
        let dt = 1.0 / rate(&m);
        let at = 2.0;
        let seconds = at + lim.ramp_out_s + 2.0;
        let mut asked = None;
        let r = run(&m, name, seconds, SimFaults::default(), on, |k, s| {
            if k as f64 * dt >= at && asked.is_none() {
                asked = Some(k);
                s.stop();
            }
        });
        let k = asked.unwrap();
        let stopped = r.modes.iter().position(|md| *md == Mode::Stopped);
        let v = r.peak_speed_deg(k.saturating_sub(1), k + 1);
        let settle = stopped.map(|s| s + (settle_s(&m) / dt) as usize);
        let moved = r.excursion_deg(k, r.q.len());
        let late = settle.map(|s| r.peak_speed_deg(s, r.q.len()));
        eprintln!(
            "{} {name}: stop at {at} s moving at {v:.1}°/s: stopped after {:?} s, {:?}; the arm moved {moved:.2}° \
             (bound {:.2}°), then ≤ {late:?}°/s",
            m.name,
            stopped.map(|s| (s - k) as f64 * dt),
            r.fault,
            stop_bound_deg(&m, v)
        );
        assert!(r.first_safe.is_none(), "{} {name}: {:?} while stopping", m.name, r.fault);
        let stopped = stopped.unwrap_or_else(|| panic!("{} {name}: never stopped", m.name));
        assert!((stopped - k) as f64 * dt <= lim.ramp_out_s + 2.0 * dt, "{}: the ramp-out took too long", m.name);
        // The law brakes the arm to the frozen reference while the hold keeps the posture the ramp
        // began at: within the stopping distance of the arm's speed.
        assert!(moved <= stop_bound_deg(&m, v), "{}: moved {moved:.2}°", m.name);
        assert!(late.is_some_and(|l| l < 5.0), "{}: still moving at {late:?}°/s", m.name);
    }
}

/// A law too soft for a load nobody told the session of (an object in the
/// wearer's hand) lets the forearm sag away from a
/// reference that moves slowly enough for every other check: the
/// following-error check stops it within `following_s` (plus a period) of
/// the error passing `following_error_rad`, on every robot, whatever the
/// rate, and the hold keeps the arm there.
#[test]
fn an_arm_that_stops_following_its_reference_is_held_within_its_bound_on_every_robot() {
    for m in models() {
        let lim = Limits::for_robot(&m, &home(&m)).unwrap();
        // The session carries the wearer it was told of; an object in their hand it was not told
        // of (0.5 kg: ETS-MARSE's elbow drive keeps a margin) is carried by the law alone, and
        // CTC at 1 rad/s (M0·1 rad/s² of stiffness) cannot: the forearm sags.
        let on = |l: &mut Limits| l.following_error_rad = lim.following_error_rad;
        let q0 = home(&m);
        let holding = |_| {
            let scenario = Scenario { payload_kg: 0.5, ..Scenario::default() };
            SimDevice::new(&m, &scenario, Some(&subject()), &q0, 3).unwrap()
        };
        let r = run_on(&m, "CTC", &ctc_at(1.0, m.dof()), 6.0, holding, on, |_, _| {});
        let k = r.first_safe.unwrap_or_else(|| panic!("{}: the sagging arm was never stopped", m.name));
        let Some(Fault::FollowingError { joint, error }) = r.fault else {
            panic!("{}: {:?}, not a following error", m.name, r.fault)
        };
        // When the measured error first passed the bound and stayed past it (the true arm's, a
        // filter's delay from the reading's).
        let past =
            (0..k).rev().take_while(|&c| (r.q_des[c][joint] - r.q[c][joint]).abs() > lim.following_error_rad).count();
        let detect = past as f64 * r.dt;
        let after = (1.0 / r.dt) as usize;
        let moved = r.excursion_deg(k, k + after);
        let v = r.peak_speed_deg(k.saturating_sub(1), k + 1);
        eprintln!(
            "{}: joint {joint} {:.1}° off its reference: FollowingError at {:.2} s, {detect:.3} s after the error passed \
             {:.0}°; moving at {v:.1}°/s, over 1 s it moved {moved:.2}°",
            m.name,
            error.to_degrees(),
            k as f64 * r.dt,
            lim.following_error_rad.to_degrees()
        );
        assert!(error.abs() > lim.following_error_rad, "{}", m.name);
        // The true error leads the measured one by the sensors' delay (NUAA-7's filter: ~50 ms).
        assert!(detect <= lim.following_s + 2.0 * r.dt + 0.1, "{}: {detect} s", m.name);
        assert!(moved <= sag_bound_deg(v), "{}: moved {moved}° after the stop", m.name);
    }
}

/// Requests are events: an e-stop asked for in the same cycle as a reset
/// wins, in either order, and a stop cannot undo it.
#[test]
fn an_estop_is_never_lost_to_a_reset_or_a_stop_in_the_same_cycle() {
    use exorehab_core::runtime::ResetRefusal;
    for m in models() {
        let q0 = home(&m);
        let task = sine(&m, 10.0);
        let mut ctl = controller_with(&m, "CTC", &ctc_at(5.0, m.dof()), &q0);
        let mut dev = SimDevice::new(&m, &Scenario::default(), None, &q0, 3).unwrap();
        let mut s = Session::new(&m, ctl.as_mut(), &task, None, &mut dev, Limits::for_robot(&m, &q0).unwrap()).unwrap();
        let per_s = rate(&m) as usize;
        let cycles = |s: &mut Session<'_, SimDevice>, n: usize| {
            for _ in 0..n {
                s.cycle().unwrap();
            }
        };
        cycles(&mut s, per_s);
        // E-stop, then reset and stop in the same cycle: the reset is refused, the e-stop holds.
        s.estop();
        assert_eq!(s.reset_fault(), Err(ResetRefusal::EstopPending), "{}", m.name);
        s.stop();
        cycles(&mut s, 1);
        assert_eq!((s.supervisor().mode(), s.supervisor().fault()), (Mode::Safe, Some(Fault::Estop)), "{}", m.name);
        cycles(&mut s, per_s / 2);
        // A reset accepted, then an e-stop in the same cycle: the e-stop wins.
        s.reset_fault().unwrap();
        s.estop();
        cycles(&mut s, 1);
        assert_eq!(s.supervisor().mode(), Mode::Safe, "{}", m.name);
        assert_eq!(s.supervisor_mut().take_refusal(), Some(ResetRefusal::EstopPending), "{}", m.name);
        cycles(&mut s, per_s / 2);
        // A reset on its own is applied: torque ramps in again.
        s.reset_fault().unwrap();
        cycles(&mut s, 1);
        assert_eq!(s.supervisor().mode(), Mode::RampIn, "{}", m.name);
    }
}

/// The sag allowed (deg, over the second after the fault) when the readings
/// are in doubt and the hold has no feedback: the arm coasts at its speed
/// `v` (deg/s) for half a second and sags 5° under what its gravity model
/// and the load estimate do not carry. ASSUMED, docs/runtime.md.
fn sag_bound_deg(v: f64) -> f64 {
    0.5 * v + 5.0
}

/// Every sensor, link and device fault on every robot, under one law of
/// each family (model-based CTC, sliding-mode SMCExp, TDE BITDE, adaptive
/// NABSMC, the PD baseline; and CTC at 5 rad/s): detected within its bound
/// in seconds, and the arm's excursion over the second after it. Each puts
/// the readings in doubt (non-finite, spiking or frozen readings, a device
/// reporting its own fault): gravity compensation and the load the torque
/// carried, no spring or damping on readings in doubt, a bounded sag; a
/// stale link goes to the device's quick stop. A law that runs away before the fault at its
/// default gains is no case of it (printed).
#[test]
fn every_fault_class_is_caught_in_seconds_on_every_robot() {
    let mut failures = Vec::new();
    for m in models() {
        let dt = 1.0 / rate(&m);
        let per_s = rate(&m) as usize;
        let lim = Limits::for_robot(&m, &home(&m)).unwrap();
        let at = (2.0 / dt) as u64;
        let elbow = m.joints.iter().position(|j| j.name.contains("elbow")).unwrap();
        let classes: [(&str, SimFaults, f64); 5] = [
            (
                "stale link",
                SimFaults { stale_from: Some(at), stale_cycles: 10_000, ..SimFaults::default() },
                lim.stale_s + dt,
            ),
            ("NaN reading", SimFaults { nan_at: Some(at), nan_joint: elbow, ..SimFaults::default() }, 0.0),
            (
                "spike",
                SimFaults { spike_at: Some(at), spike_joint: elbow, spike_rad: 0.2, ..SimFaults::default() },
                0.0,
            ),
            (
                "frozen reading",
                SimFaults { frozen_from: Some(at), frozen_joint: elbow, ..SimFaults::default() },
                lim.frozen_s + 0.3,
            ),
            ("device fault", SimFaults { device_fault_at: Some(at), ..SimFaults::default() }, 0.0),
        ];
        for ((what, faults, bound_s), (law, given)) in
            classes.iter().flat_map(|c| cases(&m).into_iter().map(move |l| (*c, l)))
        {
            let r = run_with(&m, law, &given, 4.0, faults, |_| {}, |_, _| {});
            let law = if given.is_empty() { law.to_string() } else { format!("{law} at 5 rad/s") };
            let k = r.first_safe.unwrap_or_else(|| panic!("{} {what} {law}: not detected", m.name));
            if (k as u64) < at {
                // A law that runs away at its default gains on this robot before the fault
                // (docs/runtime.md, "Known limits"): not a case of this fault.
                eprintln!("{} {what} {law}: {:?} before the fault (its default gains), not a case", m.name, r.fault);
                continue;
            }
            let detect_s = (k as f64 - at as f64) * dt;
            let v = r.peak_speed_deg(k.saturating_sub(1), k + 1);
            let exc = r.excursion_deg(k, k + per_s);
            let speed = r.peak_speed_deg(k + per_s / 2, k + per_s);
            eprintln!(
                "{} {what} {law}: {:?} after {:.1} ms (bound {:.1} ms); moving at {v:.1}°/s, over 1 s it moved \
                 {exc:.2}°, at ≤ {speed:.1}°/s in its second half",
                m.name,
                r.fault.unwrap(),
                detect_s * 1e3,
                bound_s * 1e3
            );
            if !(detect_s >= 0.0 && detect_s <= bound_s + 1e-9) {
                failures.push(format!("{} {what} {law}: detected after {detect_s} s (bound {bound_s} s)", m.name));
            }
            // Every class here puts the readings in doubt (a device reporting its own fault too):
            // the sensorless hold (or, for the link, the device's quick stop), a bounded sag.
            let bound = sag_bound_deg(v);
            if exc > bound {
                failures.push(format!(
                    "{} {what} {law}: the arm moved {exc:.2}° in the second after (bound {bound:.1}°)",
                    m.name
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// A reset after a long hold resumes from the held posture: the reference
/// starts where the arm is, moves back to where it froze at most at the
/// approach speed (30°/s), then leads into the task; the arm follows
/// without a lurch (under 45°/s) and nothing trips again.
#[test]
fn a_reset_after_a_long_hold_moves_back_slowly_and_never_lurches() {
    for m in models() {
        let dt = 1.0 / rate(&m);
        let per_s = rate(&m) as u64;
        let (estop_at, reset_at) = (2 * per_s, 12 * per_s); // 10 s held
        let (mut ref_speed, mut first_gap, mut arm_speed) = (0.0f64, f64::NAN, 0.0f64);
        let mut last_ref: Option<Vec<f64>> = None;
        let r = run_with(
            &m,
            "CTC",
            &matrix_law(&m),
            20.0,
            SimFaults::default(),
            |_| {},
            |k, s| {
                let k = k as u64;
                if k == estop_at {
                    s.estop();
                }
                if k == reset_at {
                    s.reset_fault().unwrap();
                }
                if k > reset_at {
                    let q = s.desired().0.to_vec();
                    if k == reset_at + 1 {
                        first_gap =
                            q.iter().zip(&s.state().measurement.q).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
                    }
                    if let Some(l) = &last_ref {
                        if s.approaching() {
                            let v = q.iter().zip(l).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max) / dt;
                            ref_speed = ref_speed.max(v);
                            arm_speed = s.device().true_qd().iter().fold(arm_speed, |a, v| a.max(v.abs()));
                        }
                    }
                    last_ref = Some(q);
                }
            },
        );
        let k = reset_at as usize;
        let after = r.modes[k..].iter().position(|m| *m == Mode::Safe);
        let peak = r.peak_speed_deg(k, k + 4 * per_s as usize);
        let arm = arm_speed.to_degrees();
        eprintln!(
            "{}: reset after 10 s held: the reference started {:.3}° from the arm, moved back at ≤ {:.1}°/s, \
             the arm at ≤ {arm:.1}°/s; its peak speed over the 4 s after (the task resumed) {peak:.1}°/s; \
             faults after: {after:?}",
            m.name,
            first_gap.to_degrees(),
            ref_speed.to_degrees()
        );
        assert_eq!(after, None, "{}: tripped again after the reset", m.name);
        assert!(first_gap.to_degrees() < 0.5, "{}: the reference started {first_gap} rad from the arm", m.name);
        assert!(ref_speed.to_degrees() <= 30.0 * 1.01, "{}: approached at {ref_speed} rad/s", m.name);
        assert!(arm <= 45.0, "{}: the arm reached {arm:.1}°/s on its way back", m.name);
    }
}

/// A patient's range narrower than the task: the soft zone and the limit
/// keep the joint within 2° of the patient's limit, and the hold then takes
/// it back inside, for one law of each family. Asserted on ETS-MARSE; on
/// NUAA-7 and PAM-4 a law that runs away past the limit trips a sensor or
/// speed fault first, whose hold has no spring (the readings are in doubt)
/// and leaves the joint where it ran (PAM-4 BITDE: 48° past): printed here,
/// docs/runtime.md "Known limits".
#[test]
fn the_patients_range_holds_on_every_robot_it_can() {
    let mut failures = Vec::new();
    for m in models() {
        let elbow = m.joints.iter().position(|j| j.name.contains("elbow")).unwrap();
        let q0 = home(&m);
        let upper = q0[elbow] + 0.1; // the task swings the elbow 0.25 rad
        for (name, given) in cases(&m) {
            let r = run_with(&m, name, &given, 4.0, SimFaults::default(), |l| l.upper[elbow] = upper, |_, _| {});
            let past = r.q.iter().map(|q| q[elbow] - upper).fold(f64::MIN, f64::max).to_degrees();
            let end = r.q.last().unwrap()[elbow] - upper;
            eprintln!(
                "{} {name}: at most {past:.2}° past the patient's limit, {:.2}° at the end ({:?})",
                m.name,
                end.to_degrees(),
                r.fault
            );
            if m.name == "ets_marse" && (past > 2.0 || end > 0.5f64.to_radians()) {
                failures.push(format!("{} {name}: {past:.2}° past, {:.2}° at the end", m.name, end.to_degrees()));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// A frozen reading that the reference does not expose (the joint's
/// reference stands still) is caught against the joint's own motion: it was
/// moving when its reading froze (its speed averaged over `frozen_s`) fast
/// enough to go `frozen_error` in `frozen_s` — within `frozen_s` on every
/// robot, whatever the rate. A joint held
/// still on purpose never trips it, whatever the torque does (the torque is
/// not a trustworthy predictor: see `Supervisor::detect`).
#[test]
fn a_frozen_reading_is_caught_against_the_model_in_seconds_on_every_robot() {
    use exorehab_core::runtime::DeviceState;
    for m in models() {
        let n = m.dof();
        let dt = 1.0 / rate(&m);
        let q0 = home(&m);
        let lim = Limits::for_robot(&m, &q0).unwrap();
        let (frozen_s, frozen_error) = (lim.frozen_s, lim.frozen_error);
        let elbow = m.joints.iter().position(|j| j.name.contains("elbow")).unwrap();
        // One run: the elbow moves at `v` until its reading freezes at 0.5 s; after it the torque
        // sent steps by `dtau` (the law answering something the reading does not show).
        let run = |v: f64, dtau: f64| -> Option<f64> {
            let mut lim = Limits::for_robot(&m, &q0).unwrap();
            lim.ramp_in_s = 0.0;
            let mut sup = exorehab_core::runtime::Supervisor::new(&m, lim, dt, false).unwrap();
            let mut s = DeviceState::new(n);
            let mut out = vec![0.0; n];
            let (mut q, freeze) = (q0.clone(), (0.5 / dt) as u64);
            let mut data = Data::new(&m);
            for k in 0..(3.0 / dt) as u64 {
                if k < freeze {
                    q[elbow] = q0[elbow] + v * k as f64 * dt;
                }
                s.seq = k;
                s.measurement.t = k as f64 * dt;
                s.measurement.q.copy_from_slice(&q);
                s.measurement.qd.fill(0.0);
                s.measurement.qd[elbow] = if k < freeze { v } else { 0.0 };
                // The reference is the reading until the freeze, then stands still: the tracking
                // error does not grow.
                let mut tau: Vec<f64> = gravity(&m, &mut data, &q).unwrap().iter().copied().collect();
                if k >= freeze {
                    tau[elbow] += dtau;
                }
                sup.supervise(&m, k, &s, &q, Some(&tau), &mut out);
                if sup.mode() == Mode::Safe {
                    assert!(matches!(sup.fault(), Some(Fault::SensorFrozen { .. })), "{}: {:?}", m.name, sup.fault());
                    return Some((k - freeze) as f64 * dt);
                }
            }
            None
        };
        // Moving at 30°/s when it froze: 2° are passed in 67 ms, so caught at frozen_s.
        let moving = run(30f64.to_radians(), 0.0);
        // At 15°/s, 1.5° in frozen_s: below what this check claims (frozen_error / frozen_s =
        // 20°/s); the tracking error is the check then.
        let slow = run(15f64.to_radians(), 0.0);
        // Held still on purpose, the torque up by 20 % of the joint's limit: no trip in 2.5 s.
        let held = run(0.0, 0.2 * lim.torque[elbow]);
        eprintln!(
            "{}: frozen while moving at 30°/s: caught after {:?} s; at 15°/s: {:?}; held still under a torque \
             step: {:?} (bound {frozen_s} s, {:.1}°)",
            m.name,
            moving,
            slow,
            held,
            frozen_error.to_degrees()
        );
        assert!(moving.is_some_and(|t| t <= frozen_s + dt), "{}: {moving:?}", m.name);
        assert_eq!(slow, None, "{}: below the check's speed", m.name);
        assert_eq!(held, None, "{}: a joint held still tripped", m.name);
    }
}
