//! After `Data::new`, no algorithm allocates: a counting global allocator
//! (per thread, so parallel tests do not disturb it) sees zero allocations
//! across many calls of every algorithm.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use exorehab_core::multibody::robots;
use exorehab_core::*;

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> usize {
    ALLOCATIONS.with(|c| c.get())
}

#[test]
fn algorithms_do_not_allocate_after_workspace_creation() {
    // The counter sees allocations (so the zero below means something).
    let b = allocations();
    let probe = std::hint::black_box(vec![1u8; 16]);
    assert!(allocations() > b && probe.len() == 16);
    for model in [robots::ets_marse(), robots::nuaa7(), robots::pam4()] {
        let mut data = Data::new(&model);
        let n = model.dof();
        let ee = model.end_effector;
        let mut q = vec![0.3; n];
        let qd = vec![-0.7; n];
        let qdd = vec![1.1; n];
        let tau = vec![2.0; n];
        let ext = [ExternalWrench { frame: ee, wrench: [1.0, -2.0, 3.0, 0.1, 0.2, -0.3] }];
        let mut y_sl = nalgebra::DMatrix::zeros(n, 10 * n);
        let before = allocations();
        let mut sink = 0.0;
        for k in 0..1000 {
            q[k % n] += 1e-3;
            sink += fk(&model, &mut data, &q, ee).unwrap().trans.x;
            sink += frame_jacobian(&model, &mut data, &q, ee).unwrap()[(0, 0)];
            sink += frame_jacobian_time_variation(&model, &mut data, &q, &qd, ee).unwrap()[(0, 0)];
            sink += frame_jdot_qdot(&model, &mut data, &q, &qd, ee).unwrap()[0];
            sink += rnea(&model, &mut data, &q, &qd, &qdd, &[]).unwrap()[0];
            sink += rnea(&model, &mut data, &q, &qd, &qdd, &ext).unwrap()[0];
            sink += crba(&model, &mut data, &q).unwrap()[(0, 0)];
            sink += coriolis_matrix(&model, &mut data, &q, &qd).unwrap()[(0, 0)];
            sink += gravity(&model, &mut data, &q).unwrap()[0];
            sink += nonlinear_effects(&model, &mut data, &q, &qd).unwrap()[0];
            sink += aba(&model, &mut data, &q, &qd, &tau, &ext).unwrap()[0];
            sink += joint_torque_regressor(&model, &mut data, &q, &qd, &qdd).unwrap()[(0, 0)];
            slotine_li_regressor(&model, &mut data, &q, &qd, &qdd, &tau, &mut y_sl).unwrap();
            sink += y_sl[(0, 0)];
        }
        let used = allocations() - before;
        assert!(sink.is_finite());
        assert_eq!(used, 0, "{}: {used} heap allocations in 13 000 algorithm calls", model.name);
    }
}

/// A controller's `step` allocates nothing after `reset` (the adaptive law
/// keeps its regressor, estimate and signals in buffers sized at reset).
#[test]
fn slotine_li_step_does_not_allocate() {
    use exorehab_core::control::{ControlInput, Controller, SlotineLi};
    for model in [robots::ets_marse(), robots::nuaa7(), robots::pam4()] {
        let n = model.dof();
        let mut data = Data::new(&model);
        let mut ctl = SlotineLi::new(vec![5.0; n], vec![1.0; n], 0.1);
        exorehab_core::control::standalone(&mut ctl, &model, 1e-3).unwrap();
        let mut log = vec![0.0; ctl.log_names().len()];
        let (mut q, qd, q_des, zero) = (vec![0.3; n], vec![-0.7; n], vec![0.2; n], vec![0.0; n]);
        let mut out = vec![0.0; n];
        let before = allocations();
        for k in 0..1000 {
            q[k % n] += 1e-4;
            let x = ControlInput {
                t: k as f64 * 1e-3,
                dt: 1e-3,
                q: &q,
                qd: &qd,
                q_des: &q_des,
                qd_des: &zero,
                qdd_des: &zero,
                wrench: None,
                cuff: None,
                camera: None,
                x_des: None,
            };
            ctl.step(&x, &model, &mut data, &mut out).unwrap();
            ctl.log(&mut log);
        }
        let used = allocations() - before;
        assert!(out.iter().chain(&log).all(|v| v.is_finite()));
        assert_eq!(used, 0, "{}: {used} heap allocations in 1000 SlotineLi steps", model.name);
    }
}

/// A trial's per-step loop allocates nothing: a 2 s trial makes exactly as
/// many allocations as a 1 s one (all of them at set-up).
#[test]
fn trial_loop_does_not_allocate_per_step() {
    use exorehab_core::control::Ctc;
    use exorehab_core::reference::trajectory::Task;
    use exorehab_core::sim::{run, Probes};
    use exorehab_core::world::human::{Sex, Subject, Tremor};
    use exorehab_core::world::plant::Disturbance;
    use exorehab_core::world::scenario::{build, DisturbanceSpec, Scenario};

    let count = |duration: f64, model: &Model| -> usize {
        let n = model.dof();
        // Mid-range posture, so the small sine stays inside every joint range.
        let mut offset: Vec<f64> = model.joints.iter().map(|j| 0.5 * (j.limits.lower + j.limits.upper)).collect();
        offset[3] = 1.2;
        let task = Task::Sinusoid {
            amplitude: vec![0.05; n],
            frequency: vec![0.5; n],
            phase: vec![0.0; n],
            offset: offset.clone(),
            duration,
        };
        let mut subject = Subject::new("s", Sex::Female, 1.65, 60.0).unwrap();
        subject.tremor = Some(Tremor { joints: vec!["elbow_fe".into()], frequency: 6.0, amplitude: 0.2 });
        let scenario = Scenario {
            perturbation: 0.1,
            disturbances: vec![DisturbanceSpec {
                frame: None,
                kind: Disturbance::Impulse {
                    frame: FrameId(0),
                    time: 0.5,
                    duration: 0.1,
                    wrench: [0.0, 0.0, 20.0, 0.0, 0.0, 0.0],
                },
            }],
            ..Scenario::default()
        };
        let mut q0 = offset.clone();
        let mut qd0 = vec![0.0; n];
        let mut qdd0 = vec![0.0; n];
        task.sample(0.0, &mut q0, &mut qd0, &mut qdd0);
        let before = allocations();
        let (mut plant, mut sensors, timing, ft) = build(model, Some(&subject), &scenario, &q0, &qd0, 1).unwrap();
        let mut ctl = Ctc::new(vec![900.0; n], vec![60.0; n]);
        let probes = Probes::new(model, ft).unwrap();
        let log = run(model, &mut plant, &mut sensors, &task, &mut ctl, &timing, probes).unwrap();
        assert!(log.q.iter().all(|v| v.is_finite()));
        allocations() - before
    };
    for model in [robots::ets_marse(), robots::nuaa7(), robots::pam4()] {
        let (a, b) = (count(1.0, &model), count(2.0, &model));
        assert_eq!(a, b, "{}: {} allocations in the second second of a trial", model.name, b as i64 - a as i64);
    }
}

/// Document 002's controllers, joint-space and visual, allocate nothing per
/// step either (same 1 s vs 2 s count, ETS-MARSE with camera and F/T).
#[test]
fn document_002_controllers_do_not_allocate_per_step() {
    use exorehab_core::control::params::BuildContext;
    use exorehab_core::control::tde::Velocity;
    use exorehab_core::control::{registry, Controller, REGISTRY};
    use exorehab_core::reference::trajectory::{cartesian_waypoints, CartesianIk};
    use exorehab_core::sim::{run, Probes};
    use exorehab_core::world::scenario::{build, Scenario};

    let model = robots::ets_marse();
    let n = model.dof();
    let q0 = vec![0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0];
    let mut d = Data::new(&model);
    let x0 = fk(&model, &mut d, &q0, model.end_effector).unwrap().trans;
    let ctx = BuildContext {
        model: &model,
        control_rate_hz: 2000.0,
        filter_cutoff: None,
        velocity: Velocity::Differenced { cutoff_hz: 20.0 },
        q0: &q0,
        actuator_lag_s: 0.0005,
    };
    // Every registered controller with its defaults; the visual laws with
    // Table 6.4's stable kf (experiments/brahmi2019_table6_4.toml).
    let make = |k: usize| -> Box<dyn Controller> {
        let spec = REGISTRY[k];
        let given: Vec<(String, registry::Value)> =
            if spec.param("kf").is_some() { vec![("kf".into(), registry::Value::Scalar(1000.0))] } else { Vec::new() };
        spec.instantiate(&given, &ctx).unwrap()
    };
    let count = |k: usize, seconds: f64| -> usize {
        // A single move whose path (hence the sampled reference) is set up before counting.
        let target = [[x0.x + 0.02, x0.y - 0.03, x0.z + 0.02]];
        let hold = seconds - 0.5;
        let task =
            cartesian_waypoints(&model, model.end_effector, &q0, &target, 0.1, 5e-4, hold, CartesianIk::PseudoInverse)
                .unwrap();
        let scenario = Scenario { camera: true, perturbation: 0.05, ..Scenario::default() };
        let mut ctl = make(k);
        let before = allocations();
        let (mut plant, mut sensors, timing, ft) = build(&model, None, &scenario, &q0, &vec![0.0; n], 1).unwrap();
        let probes = Probes::new(&model, ft).unwrap();
        let log = run(&model, &mut plant, &mut sensors, &task, ctl.as_mut(), &timing, probes).unwrap();
        assert!(log.q.iter().all(|v| v.is_finite()), "{}", ctl.name());
        allocations() - before
    };
    for (k, spec) in REGISTRY.iter().enumerate() {
        let (a, b) = (count(k, 1.0), count(k, 2.0));
        assert_eq!(a, b, "{}: {} allocations in the extra second", spec.name, b as i64 - a as i64);
    }
}

/// The active modes and the virtual patient allocate nothing per step.
#[test]
fn active_modes_and_the_patient_do_not_allocate_per_step() {
    use exorehab_core::control::tde::Velocity;
    use exorehab_core::control::Bitde;
    use exorehab_core::reference::active::{ActiveReference, Mode};
    use exorehab_core::reference::trajectory::Task;
    use exorehab_core::sim::{run_with, Interaction, Probes, RunOptions};
    use exorehab_core::world::patient::{PatientConfig, PatientManner, VirtualPatient};
    use exorehab_core::world::scenario::{build, Scenario};

    let model = robots::ets_marse();
    let n = model.dof();
    let q0 = vec![0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0];
    let mut d = Data::new(&model);
    let x0 = fk(&model, &mut d, &q0, model.end_effector).unwrap().trans;
    let count = |mode: Mode, seconds: f64| -> usize {
        let task = Task::still(&q0, seconds);
        let path: Vec<[f64; 3]> = (0..4000).map(|k| [x0.x + 1e-5 * k as f64, x0.y - 1e-5 * k as f64, x0.z]).collect();
        let cfg = PatientConfig {
            path,
            dt: 5e-4,
            manner: PatientManner {
                stiffness: 300.0,
                damping: 30.0,
                max_force: 25.0,
                delay: 0.15,
                precision: 0.005,
                stop_time: f64::INFINITY,
            },
        };
        let mut ctl = Bitde::thesis(n, Velocity::Differenced { cutoff_hz: 20.0 });
        let before = allocations();
        let mut patient = VirtualPatient::new(cfg, 5e-4, 1).unwrap();
        let mut active = ActiveReference::new(mode, 3.0);
        let (mut plant, mut sensors, timing, ft) =
            build(&model, None, &Scenario::default(), &q0, &vec![0.0; n], 1).unwrap();
        let probes = Probes::new(&model, ft).unwrap();
        let inter = Interaction { active: Some(&mut active), patient: Some(&mut patient) };
        let log =
            run_with(&model, &mut plant, &mut sensors, &task, &mut ctl, &timing, probes, inter, RunOptions::default())
                .unwrap();
        assert!(log.q.iter().all(|v| v.is_finite()));
        allocations() - before
    };
    for mode in [Mode::Intention { gain: 0.005, damping: 0.6 }, Mode::Compliance { kf_force: 0.002, kf_moment: 0.002 }]
    {
        let (a, b) = (count(mode, 1.0), count(mode, 2.0));
        assert_eq!(a, b, "{mode:?}: {} allocations in the extra second", b as i64 - a as i64);
    }
}

/// A session's cycle — device read, loop stages, supervisor, device write —
/// allocates nothing, also when the supervisor trips and holds.
#[test]
fn a_session_cycle_does_not_allocate() {
    use exorehab_core::control::Ctc;
    use exorehab_core::reference::trajectory::Task;
    use exorehab_core::runtime::record::{CycleRecord, RecordConfig, Recorder};
    use exorehab_core::runtime::sim_device::SimFaults;
    use exorehab_core::runtime::{Limits, Session, SimDevice};
    use exorehab_core::world::scenario::Scenario;

    let m = robots::ets_marse();
    let n = m.dof();
    let mut q0 = vec![0.5, 0.5, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0];
    q0.truncate(n);
    let mut amplitude = vec![0.0; n];
    amplitude[3] = 0.2;
    let task =
        Task::Sinusoid { amplitude, frequency: vec![0.5; n], phase: vec![0.0; n], offset: q0.clone(), duration: 2.0 };
    let mut dev = SimDevice::new(&m, &Scenario::default(), None, &q0, 3).unwrap();
    dev.faults = SimFaults { stale_from: Some(1500), stale_cycles: 50, ..SimFaults::default() };
    let mut ctl = Ctc::new(vec![2500.0; n], vec![100.0; n]);
    let mut s = Session::new(&m, &mut ctl, &task, None, &mut dev, Limits::for_robot(&m, &q0).unwrap()).unwrap();
    // The recorder's side of the loop too: capture and push (its writer thread allocates, on its own thread).
    let path = std::env::temp_dir().join(format!("exorehab-noalloc-{}.mcap", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let config = RecordConfig { path: Some(path.clone()), ..RecordConfig::default() };
    let mut recorder = Recorder::start(&m, 2000.0, config).unwrap();
    let mut rec = CycleRecord::default();
    let mut pushed = 0;
    for _ in 0..10 {
        s.cycle().unwrap();
    }
    let before = allocations();
    for _ in 0..3000 {
        s.cycle().unwrap();
        rec.capture(&s);
        recorder.push(&rec);
        let all = s.supervisor().transitions();
        for t in &all[pushed..] {
            recorder.push_transition(t);
        }
        pushed = all.len();
    }
    assert_eq!(allocations() - before, 0, "allocations in 3000 cycles (ramp, running, fault, hold), recorded");
    let summary = recorder.finish().unwrap();
    assert_eq!((summary.cycles, summary.dropped), (3000, 0));
    let _ = std::fs::remove_file(&path);
    assert!(s.supervisor().fault().is_some(), "the stale link tripped inside the counted cycles");
}

/// A stepped simulation's step allocates nothing: the command in, the loop's
/// stages, the plant's substeps and the next measurement (NUAA-7, with its
/// cables, cuff sensor and subject; ETS-MARSE with its compliant drives).
#[test]
fn a_stepped_simulation_does_not_allocate_per_step() {
    use exorehab_core::reference::trajectory::Task;
    use exorehab_core::sim::TrialBuilder;
    use exorehab_core::world::human::{Sex, Subject};
    use exorehab_core::world::scenario::{PlantParameters, Scenario};

    for model in [robots::nuaa7(), robots::ets_marse()] {
        let n = model.dof();
        let mut offset = vec![0.0; n];
        offset[3] = std::f64::consts::FRAC_PI_2;
        let task = Task::Sinusoid {
            amplitude: (0..n).map(|i| if i == 3 { 0.1 } else { 0.0 }).collect(),
            frequency: vec![0.5; n],
            phase: vec![0.0; n],
            offset,
            duration: 5.0,
        };
        let plant = PlantParameters {
            harmonic_drive_stiffness_scale: (model.name == "ets_marse").then_some(1.0),
            ..PlantParameters::default()
        };
        let scenario = Scenario { perturbation: 0.05, plant, ..Scenario::default() };
        let subject = Subject::new("s", Sex::Female, 1.65, 60.0).unwrap();
        let trial = TrialBuilder::new(&model, scenario, Some(subject), 1).unwrap().build(task, None, None).unwrap();
        let mut sim = trial.into_stepper().unwrap();
        let command = vec![0.5; n];
        for _ in 0..10 {
            sim.step(&command).unwrap();
        }
        let before = allocations();
        for _ in 0..1000 {
            sim.step(&command).unwrap();
        }
        assert_eq!(allocations() - before, 0, "{}: a step allocated", model.name);
        assert_eq!(sim.measurement().cuff.is_some(), model.name == "nuaa7");
    }
}
