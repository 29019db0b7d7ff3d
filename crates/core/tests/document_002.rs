//! Document 002's controllers in closed loop on ETS-MARSE: properties the
//! thesis's proofs promise, checked on simulated trials.

use exorehab_core::control::tde::Velocity;
use exorehab_core::control::{
    AdaptiveJacobian, AdaptiveJacobianGains, Agsosmc, Avsmc, AvsmcGains, Bfo, Bitde, BitdeGains, Controller, Ctc,
};
use exorehab_core::multibody::robots;
use exorehab_core::reference::trajectory::{cartesian_waypoints, CartesianIk, Task};
use exorehab_core::sim::{run, Probes, TrialLog};
use exorehab_core::world::human::{Sex, Subject};
use exorehab_core::world::plant::Disturbance;
use exorehab_core::world::scenario::{build, DisturbanceSpec, Scenario, SensorModel};
use exorehab_core::*;

fn sine(model: &Model, duration: f64) -> Task {
    let n = model.dof();
    let mut offset = vec![0.3, 0.4, 0.0, 1.2, 0.0, 0.0, 0.0];
    offset.truncate(n);
    Task::Sinusoid { amplitude: vec![0.15; n], frequency: vec![0.4; n], phase: vec![0.0; n], offset, duration }
}

fn exact() -> Scenario {
    Scenario {
        sensors: SensorModel::Ideal,
        friction: false,
        end_stops: false,
        actuator_lag_s: Some(0.0),
        drive_inertia: Some(false),
        ..Scenario::default()
    }
}

/// Run `ctl` on `truth` (plant) with `nominal` as the controller's model.
fn trial(
    nominal: &Model,
    truth: &Model,
    subject: Option<&Subject>,
    scenario: &Scenario,
    task: &Task,
    ctl: &mut dyn Controller,
) -> TrialLog {
    let n = nominal.dof();
    let (mut q0, mut qd0, mut qdd0) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    task.sample(0.0, &mut q0, &mut qd0, &mut qdd0);
    let (mut plant, mut sensors, timing, ft) = build(truth, subject, scenario, &q0, &qd0, 3).unwrap();
    let probes = Probes::new(nominal, ft).unwrap();
    run(nominal, &mut plant, &mut sensors, task, ctl, &timing, probes).unwrap()
}

fn rms_error(log: &TrialLog) -> f64 {
    let sq: f64 = log.q_des.iter().zip(&log.q).map(|(a, b)| (a - b).powi(2)).sum();
    (sq / log.steps as f64).sqrt()
}

fn log_column(log: &TrialLog, name: &str) -> Vec<f64> {
    let c = log.log_names.iter().position(|s| s == name).unwrap_or_else(|| panic!("no log column {name}"));
    let w = log.log_names.len();
    (0..log.steps).map(|k| log.log[k * w + c]).collect()
}

fn subject() -> Subject {
    Subject::new("s", Sex::Male, 1.77, 83.0).unwrap()
}

/// The TDE controllers know nothing of the wearer; with exact measurements
/// they estimate the wearer's dynamics one sample late and track an order
/// of magnitude better than computed torque on the robot's model.
#[test]
fn tde_controllers_cancel_the_unknown_wearer() {
    let m = robots::ets_marse();
    let n = m.dof();
    let task = sine(&m, 3.0);
    let s = subject();
    let ctc = rms_error(&trial(&m, &m, Some(&s), &exact(), &task, &mut Ctc::new(vec![2500.0; n], vec![100.0; n])));
    let mut laws: Vec<Box<dyn Controller>> = vec![
        Box::new(Bitde::thesis(n, Velocity::Exact)),
        Box::new(Bitde::abtde(
            BitdeGains { k1: vec![15.0; n], k2: vec![150.0; n], k3: vec![0.12; n], gamma: vec![0.0; n] },
            Velocity::Exact,
            f64::INFINITY,
        )),
        Box::new(Agsosmc::thesis(n, Velocity::Exact)),
    ];
    for c in laws.iter_mut() {
        let e = rms_error(&trial(&m, &m, Some(&s), &exact(), &task, c.as_mut()));
        assert!(e < 0.1 * ctc, "{}: RMS error {e:.2e} vs CTC {ctc:.2e}", c.name());
    }
}

/// Eq. (3.18): with v(t) = 1/(1 + t²) the gains only grow while |ρ| > 0; on
/// a noise-free run ρ → 0, so k̂ stays bounded and settles.
#[test]
fn agsosmc_adaptive_gains_stay_bounded_and_converge() {
    let m = robots::ets_marse();
    let n = m.dof();
    let task = sine(&m, 6.0);
    let scen = Scenario { perturbation: 0.1, ..exact() };
    let mut c = Agsosmc::thesis(n, Velocity::Exact);
    let log = trial(&m, &m, Some(&subject()), &scen, &task, &mut c);
    let k_end = log.steps - 1;
    let k_5s = (5.0 * 2000.0) as usize;
    for i in 0..n {
        let k = log_column(&log, &format!("k_hat_{i}"));
        assert!(k.iter().all(|v| v.is_finite() && *v >= 0.0 && *v < 100.0), "joint {i}: k̂ left [0, 100)");
        assert!(k[k_end] >= k[0], "joint {i}: k̂ only grows while v → 0");
        let late = k[k_end] - k[k_5s];
        assert!(late <= 0.01 * k[k_end].max(1e-3), "joint {i}: k̂ still moving in the last second ({late:.3e})");
    }
    assert!(rms_error(&log) < 2e-3, "tracking {:.2e}", rms_error(&log));
}

/// BFO's observer (2.48, the sign of its proof): a constant wrench on the
/// handle is estimated, and the F/T sensor logged beside it agrees.
#[test]
fn bfo_observer_estimates_a_constant_handle_force() {
    let m = robots::ets_marse();
    let task = sine(&m, 4.0);
    let push = [0.0, 0.0, -15.0, 0.0, 0.0, 0.0];
    let scen = Scenario {
        disturbances: vec![DisturbanceSpec {
            frame: None,
            kind: Disturbance::Constant { frame: m.end_effector, start: 0.0, end: f64::INFINITY, wrench: push },
        }],
        ..exact()
    };
    let mut c = Bfo::thesis();
    c.gains.k3 = vec![0.0005; 6];
    c.friction = false;
    let log = trial(&m, &m, None, &scen, &task, &mut c);
    let fz = log_column(&log, "f_hat_fz");
    let ft = log_column(&log, "ft_fz");
    let last = log.steps - 1;
    assert!((fz[last] - push[2]).abs() < 0.15 * push[2].abs(), "f̂_z = {:.2} vs {}", fz[last], push[2]);
    assert!((ft[last] - push[2]).abs() < 1e-6, "the F/T sensor sees {:.3}", ft[last]);
    let axes = ["f_hat_fx", "f_hat_fy", "f_hat_fz", "f_hat_mx", "f_hat_my", "f_hat_mz"];
    let miss: f64 = axes.iter().zip(push).map(|(a, p)| (log_column(&log, a)[last] - p).powi(2)).sum::<f64>().sqrt();
    assert!(miss < 0.1 * 15.0, "|f̂ − F| = {miss:.2} N (mixed units: the moments must vanish too)");
    // The printed sign (−k3⁻¹Je2) would drive f̂ away from the push.
    assert!(fz[last] * push[2] > 0.0);
}

/// A Cartesian path through eq. (5.1): the joint reference is one consistent
/// trajectory (q̇, q̈ integrate to q) and its FK follows x_d.
#[test]
fn pseudo_inverse_reference_is_consistent_and_follows_the_path() {
    let m = robots::ets_marse();
    let n = m.dof();
    let q0 = vec![0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0];
    let mut d = Data::new(&m);
    let x0 = fk(&m, &mut d, &q0, m.end_effector).unwrap().trans;
    let wp = [[x0.x + 0.05, x0.y - 0.12, x0.z + 0.10], [x0.x + 0.10, x0.y - 0.02, x0.z + 0.16]];
    let dt = 5e-4;
    let task = cartesian_waypoints(&m, m.end_effector, &q0, &wp, 0.1, dt, 0.3, CartesianIk::PseudoInverse).unwrap();
    task.validate(&m).unwrap();
    let steps = (task.duration() / dt) as usize;
    let (mut q, mut qd, mut qdd) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let (mut q_prev, mut qd_prev) = (vec![0.0; n], vec![0.0; n]);
    let mut worst_x: f64 = 0.0;
    for k in 0..steps {
        let t = k as f64 * dt;
        task.sample(t, &mut q, &mut qd, &mut qdd);
        if k > 0 {
            for i in 0..n {
                // Semi-implicit Euler: q_k − q_{k−1} = dt·q̇_k, q̇_k − q̇_{k−1} ≈ dt·q̈ (substeps).
                assert!((q[i] - q_prev[i] - dt * qd[i]).abs() < 1e-3 * dt, "q̇ inconsistent at {t}");
                assert!((qd[i] - qd_prev[i] - dt * qdd[i]).abs() < 0.05 * dt * (1.0 + qdd[i].abs()), "q̈ at {t}");
            }
        }
        let x = fk(&m, &mut d, &q, m.end_effector).unwrap().trans;
        let xd = task.cartesian(t).unwrap();
        worst_x = worst_x.max((x - nalgebra::Vector3::new(xd[0], xd[1], xd[2])).norm());
        q_prev.copy_from_slice(&q);
        qd_prev.copy_from_slice(&qd);
    }
    assert!(worst_x < 1e-4, "FK of the reference leaves the path by {worst_x:.2e} m");
    // Out of reach (straight elbow): refused, naming the singularity.
    let far = [[x0.x + 0.6, x0.y, x0.z + 0.3]];
    let err = match cartesian_waypoints(&m, m.end_effector, &q0, &far, 0.1, dt, 0.0, CartesianIk::PseudoInverse) {
        Ok(_) => panic!("an unreachable target must be refused"),
        Err(e) => e,
    };
    assert!(err.to_string().contains("singularity"), "{err}");
}

/// A nominal model whose forearm and hand segments are 10 % too long: the
/// kinematics the visual controllers must learn.
fn wrong_lengths(m: &Model) -> Model {
    let mut w = m.clone();
    for j in w.joints.iter_mut().skip(3) {
        j.placement.trans *= 1.1;
    }
    for f in w.frames.iter_mut() {
        f.placement.trans *= 1.1;
    }
    w
}

fn cartesian_task(m: &Model) -> Task {
    let q0 = vec![0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0];
    let mut d = Data::new(m);
    let x0 = fk(m, &mut d, &q0, m.end_effector).unwrap().trans;
    let wp = [
        [x0.x + 0.05, x0.y - 0.12, x0.z + 0.10],
        [x0.x + 0.10, x0.y - 0.02, x0.z + 0.16],
        [x0.x + 0.02, x0.y - 0.18, x0.z + 0.04],
        [x0.x, x0.y, x0.z],
    ];
    cartesian_waypoints(m, m.end_effector, &q0, &wp, 0.1, 5e-4, 0.3, CartesianIk::PseudoInverse).unwrap()
}

/// Eq. (6.22) on a noise-free run: the filtered prediction error φθ̂ − z =
/// φΔγ is driven down by the kinematic adaptation (and stays where it is
/// without it), and the end effector tracks the path.
#[test]
fn avsmc_kinematic_adaptation_drives_the_prediction_error_to_zero() {
    let truth = robots::ets_marse();
    let nominal = wrong_lengths(&truth);
    let n = truth.dof();
    let task = cartesian_task(&truth);
    let scen = Scenario { camera: true, ..exact() };
    let late = |kf: f64| {
        let mut c =
            Avsmc::avsmc_r(AvsmcGains { kf, ..AvsmcGains::thesis() }, vec![0.01; n], Velocity::Exact, f64::INFINITY);
        let log = trial(&nominal, &truth, None, &scen, &task, &mut c);
        let p = log_column(&log, "prediction_error");
        let tail = &p[p.len() * 3 / 4..];
        let cart: f64 = (0..log.steps)
            .map(|k| (0..3).map(|a| (log.x_des[9 * k + a] - log.x[3 * k + a]).powi(2)).sum::<f64>())
            .sum::<f64>()
            / log.steps as f64;
        (tail.iter().sum::<f64>() / tail.len() as f64, cart.sqrt())
    };
    let (adapted, cart) = late(1.0);
    let (frozen, _) = late(1e12);
    assert!(adapted < 0.3 * frozen, "φΔγ: {adapted:.2e} adapted vs {frozen:.2e} frozen");
    assert!(cart < 5e-3, "Cartesian RMS error {cart:.2e} m");
}

/// Ranking of Table 6.4 in the noise-free case: the recursive term helps
/// AVSMC, and AVSMC beats the adaptive-Jacobian baseline on the wearer.
#[test]
fn avsmc_with_recursive_term_tracks_best_without_noise() {
    let m = robots::ets_marse();
    let n = m.dof();
    let task = cartesian_task(&m);
    let s = subject();
    let scen = Scenario { camera: true, payload_kg: 0.5, ..exact() };
    let cart = |c: &mut dyn Controller| {
        let log = trial(&m, &m, Some(&s), &scen, &task, c);
        let sq: f64 = (0..log.steps)
            .map(|k| (0..3).map(|a| (log.x_des[9 * k + a] - log.x[3 * k + a]).powi(2)).sum::<f64>())
            .sum();
        (sq / log.steps as f64).sqrt()
    };
    // kf and k4 as in experiments/brahmi2019_table6_4.toml (the thesis's are unstable here).
    let gains = AvsmcGains { kf: 1000.0, ..AvsmcGains::thesis() };
    let with = cart(&mut Avsmc::avsmc_r(gains, vec![0.01; n], Velocity::Exact, f64::INFINITY));
    let without = cart(&mut Avsmc::avsmc(gains, n, Velocity::Exact, f64::INFINITY));
    let cheah = AdaptiveJacobianGains { kp: 400.0, kv: 40.0, alpha: 10.0, kf: 1000.0, gamma_d: 0.05, filter: 20.0 };
    let mut data = Data::new(&m);
    let q0 = vec![0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0];
    let mm = crba(&m, &mut data, &q0).unwrap().clone();
    let conventional = cart(&mut AdaptiveJacobian::new(cheah, (0..n).map(|i| 20.0 * mm[(i, i)]).collect()));
    assert!(
        with < without && without < conventional,
        "with {with:.2e}, without {without:.2e}, Cheah {conventional:.2e}"
    );
}
