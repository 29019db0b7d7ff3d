//! The long soak: random faults on a seeded schedule, on every robot, worn,
//! for minutes of simulated session (the tests run the short ones).
//!
//! ```text
//! cargo run --release -p exorehab-core --example soak -- [MINUTES=10] [SEED=2026] [ROBOT…]
//! ```
//!
//! Every 2 s (simulated) one fault is drawn: a stale link, a NaN, spiking or
//! frozen reading, the device's fault flag, or an e-stop. Each must be
//! detected within its bound in seconds; 1 s after detection the fault is
//! cleared and the session reset (asked again until the supervisor accepts),
//! and it must resume without tripping again. Prints per robot and fault
//! class: how many, the worst detection time and the worst excursion over
//! the second after; exits 1 if a fault went undetected, was late, or a
//! fault nobody injected tripped.

use rand::{Rng, SeedableRng};

use exorehab_core::control::params::{BuildContext, Value};
use exorehab_core::control::registry;
use exorehab_core::control::tde::Velocity;
use exorehab_core::multibody::robots;
use exorehab_core::reference::trajectory::Task;
use exorehab_core::runtime::sim_device::SimFaults;
use exorehab_core::runtime::{Limits, Mode, Session, SimDevice};
use exorehab_core::world::human::{Sex, Subject};
use exorehab_core::world::scenario::{robot_defaults, Scenario};
use exorehab_core::Model;

const CLASSES: [&str; 6] = ["stale link", "NaN reading", "spike", "frozen reading", "device fault", "e-stop"];

#[derive(Default, Clone, Copy)]
struct Tally {
    count: u32,
    worst_ms: f64,
    worst_deg: f64,
}

fn home(m: &Model) -> Vec<f64> {
    m.joints
        .iter()
        .map(|j| {
            let margin = 12f64.to_radians().min(0.25 * (j.limits.upper - j.limits.lower));
            let q = if j.name.contains("elbow") { std::f64::consts::FRAC_PI_2 } else { 0.0 };
            q.clamp(j.limits.lower + margin, j.limits.upper - margin)
        })
        .collect()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let minutes: f64 = args.first().and_then(|a| a.parse().ok()).unwrap_or(10.0);
    let seed: u64 = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(2026);
    let names: Vec<&str> =
        if args.len() > 2 { args[2..].iter().map(|s| s.as_str()).collect() } else { robots::NAMES.to_vec() };
    let mut failed = false;
    for name in names {
        let Some(m) = robots::by_name(name) else {
            eprintln!("soak: unknown robot '{name}' (known: {:?})", robots::NAMES);
            std::process::exit(2);
        };
        failed |= !soak(&m, minutes, seed);
    }
    std::process::exit(i32::from(failed));
}

/// One robot's soak; false if any check failed.
fn soak(m: &Model, minutes: f64, seed: u64) -> bool {
    let d = robot_defaults(m).unwrap();
    let rate = d.control_rate_hz;
    let dt = 1.0 / rate;
    let per_s = rate as u64;
    let q0 = home(m);
    let n = m.dof();
    let mut amplitude = vec![0.0; n];
    let elbow = m.joints.iter().position(|j| j.name.contains("elbow")).unwrap_or(n - 1);
    amplitude[elbow] = 0.2;
    let seconds = minutes * 60.0;
    let task = Task::Sinusoid {
        amplitude,
        frequency: vec![0.25; n],
        phase: vec![0.0; n],
        offset: q0.clone(),
        duration: seconds * 2.0 + 60.0,
    };
    // CTC at its default gains; on NUAA-7 at 5 rad/s, as the fault matrix runs it. A softer law on
    // ETS-MARSE (CTC at 5 rad/s) trips the frozen-reading check now and then: the worn elbow's
    // encoder stands still while the error grows (the check is on the error, not yet on the model).
    let ctx = BuildContext {
        model: m,
        control_rate_hz: rate,
        filter_cutoff: d.sensors.butterworth,
        velocity: Velocity::Differenced { cutoff_hz: d.sensors.velocity_cutoff_hz },
        q0: &q0,
        actuator_lag_s: d.actuator.lag(),
    };
    let w: f64 = 5.0;
    let given = if m.name == "nuaa7" {
        vec![("kp".to_string(), Value::Vector(vec![w * w; n])), ("kd".to_string(), Value::Vector(vec![2.0 * w; n]))]
    } else {
        Vec::new()
    };
    let law = if given.is_empty() { "CTC at its default gains" } else { "CTC at 5 rad/s" };
    let mut ctl = registry::build("CTC", &given, &ctx).unwrap();
    let subject = Subject::new("wearer", Sex::Male, 1.70, 70.0).unwrap();
    let mut dev = SimDevice::new(m, &Scenario::default(), Some(&subject), &q0, seed).unwrap();
    let lim = Limits::for_robot(m, &q0).unwrap();
    let (stale_s, frozen_s) = (lim.stale_s, lim.frozen_s);
    let mut s = Session::new(m, ctl.as_mut(), &task, None, &mut dev, lim).unwrap();
    s.set_wearer(&subject).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut tallies = [Tally::default(); 6];
    let (mut undetected, mut late, mut unexpected) = (0u32, 0u32, 0u32);
    // (class, injected at, bound in cycles, detected at)
    let mut pending: Option<(usize, u64, u64, Option<u64>)> = None;
    let mut reset_at: Option<u64> = None;
    let mut at_fault: Vec<f64> = Vec::new();
    let total = (seconds * rate) as u64;
    for k in 0..total {
        let t = k as f64 * dt;
        if pending.is_none()
            && reset_at.is_none()
            && k % (2 * per_s) == per_s
            && t > 3.0
            && s.supervisor().mode() == Mode::Running
        {
            let class = rng.gen_range(0..CLASSES.len());
            let at = k + 1;
            let f = &mut s.device_mut().faults;
            *f = SimFaults::default();
            let bound = match class {
                0 => {
                    f.stale_from = Some(at);
                    f.stale_cycles = 10 * per_s;
                    ((stale_s + dt) * rate).ceil() as u64
                }
                1 => {
                    f.nan_at = Some(at);
                    f.nan_joint = rng.gen_range(0..n);
                    0
                }
                2 => {
                    f.spike_at = Some(at);
                    f.spike_joint = rng.gen_range(0..n);
                    f.spike_rad = 0.15;
                    0
                }
                3 => {
                    f.frozen_from = Some(at);
                    f.frozen_joint = elbow;
                    // The frozen check needs the reference to move away: up to a quarter period of the sinusoid.
                    ((frozen_s + 1.0) * rate) as u64
                }
                4 => {
                    f.device_fault_at = Some(at);
                    0
                }
                _ => {
                    s.estop();
                    0
                }
            };
            pending = Some((class, if class == 5 { k } else { at }, bound, None));
        }
        let r = s.cycle().unwrap();
        if let Some((class, at, bound, detected)) = pending.as_mut() {
            if detected.is_none() && r.mode == Mode::Safe {
                *detected = Some(k);
                at_fault = s.device().true_q().to_vec();
                let ms = (k as f64 - *at as f64) * dt * 1e3;
                if k > *at + *bound {
                    late += 1;
                    eprintln!(
                        "{}: {} detected {ms:.1} ms after injection, bound {:.1} ms",
                        m.name,
                        CLASSES[*class],
                        *bound as f64 * dt * 1e3
                    );
                }
                let tl = &mut tallies[*class];
                tl.count += 1;
                tl.worst_ms = tl.worst_ms.max(ms);
            } else if detected.is_none() && k > *at + *bound + per_s {
                undetected += 1;
                eprintln!("{}: {} at cycle {at} not detected", m.name, CLASSES[*class]);
                s.device_mut().faults = SimFaults::default();
                pending = None;
            }
        }
        if let Some((class, _, _, Some(kd))) = pending {
            let exc = s.device().true_q().iter().zip(&at_fault).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            let tl = &mut tallies[class];
            tl.worst_deg = tl.worst_deg.max(exc.to_degrees());
            if k >= kd + per_s {
                s.device_mut().faults = SimFaults::default();
                pending = None;
                reset_at = Some(k + 1);
            }
        } else if pending.is_none() && reset_at.is_none() && r.mode == Mode::Safe {
            unexpected += 1;
            eprintln!("{}: a fault nobody injected at {t:.2} s: {:?}", m.name, s.supervisor().fault());
            reset_at = Some(k + per_s);
        }
        if reset_at == Some(k) {
            // Refused while the last reading still carries the cause: asked again next cycle.
            reset_at = if s.reset_fault().is_ok() { None } else { Some(k + 1) };
        }
    }
    println!("{} ({rate} Hz, worn, {law}, {minutes} min, seed {seed}):", m.name);
    for (i, c) in CLASSES.iter().enumerate() {
        let tl = tallies[i];
        println!(
            "  {c:<15} {:>4} detected; worst {:>7.1} ms after injection; worst excursion over the next 1 s {:>6.2}°",
            tl.count, tl.worst_ms, tl.worst_deg
        );
    }
    println!("  undetected {undetected}, late {late}, faults nobody injected {unexpected}");
    undetected == 0 && late == 0 && unexpected == 0
}
