//! What is benchmarked is what runs: a session on the simulated device,
//! assembled by the trial builder, equals the batch trial of the same setup
//! bit for bit — every registry law that drives the joints, on every robot,
//! under scenarios that change the sensors, the rate and the start velocity
//! — for as long as the supervisor lets the law's torque through unchanged
//! (until a fault, if the law trips one).

use exorehab_core::control::{registry, Interfaces};
use exorehab_core::multibody::robots;
use exorehab_core::reference::trajectory::Task;
use exorehab_core::runtime::runner::DeviceSpec;
use exorehab_core::runtime::{Limits, Mode, Session, SimDevice};
use exorehab_core::world::scenario::{Scenario, SensorModel};
use exorehab_core::*;

/// A sinusoid of every joint about mid-range, moving at t = 0 (a start velocity).
fn task(m: &Model) -> Task {
    let n = m.dof();
    let offset: Vec<f64> = m.joints.iter().map(|j| 0.5 * (j.limits.lower + j.limits.upper)).collect();
    let amplitude: Vec<f64> = m.joints.iter().map(|j| (0.15 * (j.limits.upper - j.limits.lower)).min(0.2)).collect();
    Task::Sinusoid { amplitude, frequency: vec![0.5; n], phase: vec![0.3; n], offset, duration: 0.6 }
}

fn scenarios() -> Vec<(&'static str, Scenario)> {
    let mut slow = Scenario::default();
    slow.plant.velocity_cutoff_hz = Some(5.0);
    let ideal = Scenario { sensors: SensorModel::Ideal, ..Scenario::default() };
    let fast = Scenario { control_rate_hz: Some(500.0), ..Scenario::default() };
    vec![("default", Scenario::default()), ("velocity at 5 Hz", slow), ("ideal sensors", ideal), ("500 Hz", fast)]
}

/// Limits that leave a law's torque alone while nothing trips: no ramps, no
/// soft zone, no CPU-time check (which depends on the machine).
fn transparent(m: &Model, q0: &[f64]) -> Limits {
    let mut l = Limits::for_robot(m, q0).unwrap();
    l.ramp_in_s = 0.0;
    l.ramp_out_s = 0.0;
    l.soft_zone_rad = 0.0;
    l.overrun_periods = 0.0;
    l
}

#[test]
fn a_sim_session_is_the_batch_trial_bit_for_bit() {
    let laws: Vec<&str> =
        registry::REGISTRY.iter().filter(|s| s.needs.required == Interfaces::JOINTS).map(|s| s.name).collect();
    let (mut compared, mut cycles, mut tripped) = (0, 0usize, Vec::new());
    let mut whole = std::collections::BTreeMap::new();
    for m in [robots::ets_marse(), robots::nuaa7(), robots::pam4()] {
        let t = task(&m);
        for (what, scen) in scenarios() {
            let spec = DeviceSpec::Sim { scenario: scen, seed: 11, subject: None, patient: None };
            for name in &laws {
                let mut trial = spec.trial(&m, &t).unwrap();
                let ctx = trial.controller_context();
                let q0 = ctx.q0.to_vec();
                let Ok(mut batch_law) = registry::build(name, &[], &ctx) else { continue };
                let Ok(log) = trial.run(batch_law.as_mut()) else { continue }; // a law that diverges in batch
                                                                               // The session: its law built from the setting the session uses.
                let setting = spec.controller_setting(&m, &t, None).unwrap();
                let ctx = setting.context(&m, &q0);
                let mut law = registry::build(name, &[], &ctx).unwrap();
                let mut dev = SimDevice::from_trial(spec.trial(&m, &t).unwrap()).unwrap();
                let mut s = Session::new(&m, law.as_mut(), &t, None, &mut dev, transparent(&m, &q0)).unwrap();
                let n = m.dof();
                let mut ran = 0;
                for k in 0..log.steps {
                    let rep = s.cycle().unwrap();
                    if rep.mode == Mode::Safe {
                        tripped.push(format!("{} {what} {name}: {:?} at cycle {k}", m.name, s.supervisor().fault()));
                        break;
                    }
                    let row = k * n..(k + 1) * n;
                    let label = || format!("{} ({what}) {name}, cycle {k}", m.name);
                    assert_eq!(s.state().measurement.q[..], log.q_meas[row.clone()], "{}: reading", label());
                    assert_eq!(s.desired().0[..], log.q_des[row.clone()], "{}: reference", label());
                    assert_eq!(s.controller_command()[..], log.command[row], "{}: the law's command", label());
                    cycles += 1;
                    ran += 1;
                }
                compared += 1;
                if ran == log.steps {
                    *whole.entry(m.name.clone()).or_insert(0) += 1;
                }
            }
        }
    }
    eprintln!(
        "{compared} law × robot × scenario runs, {cycles} cycles equal bit for bit; whole runs per robot {whole:?}; \
         tripped (the supervisor's speed envelope on laws at default gains, unworn): {tripped:#?}"
    );
    assert!(compared >= 3 * 4 * 10, "only {compared} runs compared");
    for m in ["ets_marse", "nuaa7", "pam4"] {
        assert!(whole.get(m).copied().unwrap_or(0) >= 4, "{m}: fewer than 4 runs compared to their end: {whole:?}");
    }
}
