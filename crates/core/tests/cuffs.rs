//! Document 000's cuffs: the subject's segments load the robot through the
//! cuffs, and the F/T sensors fitted there read their weight.
//!
//! Oracle: the weight of every segment, read at its carrying link and mapped
//! through that link's Jacobian, is exactly the gravity torque the subject
//! adds to the robot, computed the other way — the segments merged into the
//! link inertias (`human::attach`) and RNEA's gravity on the whole.

use exorehab_core::control::{standalone, ControlInput, Controller, Nabsmc, NabsmcGains};
use exorehab_core::multibody::robots;
use exorehab_core::sim::control_loop::Measurement;
use exorehab_core::sim::simulated::{Probes, SimulatedRobot};
use exorehab_core::world::human::{attachments, segment_com, upper_arm_cuff, CuffSite, SegmentLoad, Sex, Subject};
use exorehab_core::world::patient::VirtualPatient;
use exorehab_core::world::plant::Plant;
use exorehab_core::world::scenario::{build, truth_model, Scenario, SensorModel};
use exorehab_core::world::sensors::Sensors;
use exorehab_core::*;

fn subject() -> Subject {
    Subject::new("s", Sex::Female, 1.68, 61.0).unwrap()
}

/// Deterministic postures inside the joint limits.
fn postures(model: &Model, count: usize) -> Vec<Vec<f64>> {
    let mut x = 0x2545_F491_4F6C_DD1Du64;
    (0..count)
        .map(|_| {
            model
                .joints
                .iter()
                .map(|j| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    let u = (x >> 11) as f64 / (1u64 << 53) as f64;
                    j.limits.lower + u * (j.limits.upper - j.limits.lower)
                })
                .collect()
        })
        .collect()
}

fn ideal() -> Scenario {
    Scenario { sensors: SensorModel::Ideal, ..Scenario::default() }
}

/// Jᵀ(R w): the joint torques of a reading `w` in the axes of `frame`.
fn through_jacobian(model: &Model, q: &[f64], frame: FrameId, w: &[f64; 6]) -> Vec<f64> {
    let mut data = Data::new(model);
    let r = fk(model, &mut data, q, frame).unwrap().rot;
    let f = r * nalgebra::Vector3::new(w[0], w[1], w[2]);
    let m = r * nalgebra::Vector3::new(w[3], w[4], w[5]);
    let base = [f.x, f.y, f.z, m.x, m.y, m.z];
    let j = frame_jacobian(model, &mut data, q, frame).unwrap();
    (0..model.dof()).map(|i| (0..6).map(|r| j[(r, i)] * base[r]).sum()).collect()
}

#[test]
fn every_segments_weight_read_at_its_link_is_the_gravity_torque_the_subject_adds() {
    let s = subject();
    for robot in [robots::nuaa7(), robots::ets_marse(), robots::pam4()] {
        let n = robot.dof();
        let truth = truth_model(&robot, Some(&s), &ideal(), 0).unwrap();
        let att = attachments(&robot.name).unwrap();
        let segments = s.segments();
        let q0 = vec![0.0; n];
        let (mut plant, _, _, _) = build(&robot, Some(&s), &ideal(), &q0, &q0, 0).unwrap();
        for q in postures(&robot, 20) {
            plant.y[..n].copy_from_slice(&q);
            let mut sum = vec![0.0; n];
            for k in 0..3 {
                let link = robot.frame_id(att[k].link).unwrap();
                plant.config.segment_loads = vec![SegmentLoad {
                    site: CuffSite::UpperArm,
                    link,
                    mass: segments[k].0,
                    com: segment_com(&segments[k], &att[k]),
                }];
                let w = plant.sensed_wrench(link, CuffSite::UpperArm, 0.0).unwrap();
                for (a, b) in sum.iter_mut().zip(through_jacobian(&robot, &q, link, &w)) {
                    *a += b;
                }
            }
            let g_truth = gravity(&truth, &mut Data::new(&truth), &q).unwrap().clone();
            let g_robot = gravity(&robot, &mut Data::new(&robot), &q).unwrap().clone();
            for i in 0..n {
                let expected = -(g_truth[i] - g_robot[i]);
                assert!(
                    (sum[i] - expected).abs() < 1e-10 * (1.0 + expected.abs()),
                    "{} joint {i} at {q:?}: Σ Jᵀw = {} vs −ΔG = {expected}",
                    robot.name,
                    sum[i]
                );
            }
        }
    }
}

fn sensed(robot: &Model, scenario: &Scenario, q: &[f64]) -> Measurement {
    let n = robot.dof();
    let (plant, sensors, _, ft) = build(robot, Some(&subject()), scenario, q, &vec![0.0; n], 0).unwrap();
    let probes = Probes::new(robot, ft).unwrap();
    let mut sim: SimulatedRobot<Plant, Sensors, VirtualPatient> =
        SimulatedRobot::new(plant, sensors, None, probes, false);
    let mut m = Measurement::new(n);
    sim.sense(0.0, &mut m).unwrap();
    m
}

#[test]
fn the_simulated_nuaa7_reads_the_upper_arm_in_the_cuff_and_the_hand_at_the_handle() {
    let robot = robots::nuaa7();
    let [upper, _, hand] = subject().segments();
    for q in postures(&robot, 5) {
        let m = sensed(&robot, &ideal(), &q);
        let force = |w: &[f64; 6]| (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
        let cuff = m.cuff.expect("NUAA-7 has a cuff sensor");
        assert!((force(&cuff) - upper.0 * 9.81).abs() < 1e-9, "cuff reads {} N", force(&cuff));
        let handle = m.wrench.expect("and a handle sensor");
        assert!((force(&handle) - hand.0 * 9.81).abs() < 1e-9, "handle reads {} N", force(&handle));
    }
    // Without the F/T sensors fitted, neither reads.
    let off = Scenario { force_sensor: Some(false), ..ideal() };
    let m = sensed(&robot, &off, &[0.0; 7]);
    assert!(m.cuff.is_none() && m.wrench.is_none());
    // The other robots have no cuff sensor, and their handles do not read the hand.
    for other in [robots::ets_marse(), robots::pam4()] {
        assert!(upper_arm_cuff(&other.name).is_none());
        let m = sensed(&other, &ideal(), &vec![0.0; other.dof()]);
        assert!(m.cuff.is_none());
        if let Some(w) = m.wrench {
            assert!(w.iter().all(|v| *v == 0.0), "{}: the handle reads {w:?} with nobody pushing", other.name);
        }
    }
}

#[test]
fn the_realistic_cuff_reading_has_its_own_noise_and_bias_and_leaves_the_other_streams_alone() {
    let robot = robots::nuaa7();
    let q = vec![0.0, 0.3, 0.2, 0.8, 0.0, 0.0, 0.0];
    let exact = sensed(&robot, &ideal(), &q).cuff.unwrap();
    let real = sensed(&robot, &Scenario::default(), &q);
    let cuff = real.cuff.unwrap();
    let off: f64 = cuff.iter().zip(&exact).map(|(a, b)| (a - b).abs()).sum();
    assert!(off > 0.0 && off < 1.0, "bias and noise move the reading a little: {off}");
    // The joint readings are drawn from the sensors' main stream, which the
    // cuff's stream does not touch: the same with and without the cuff fitted.
    let without = sensed(&robot, &Scenario { force_sensor: Some(false), ..Scenario::default() }, &q);
    assert_eq!(real.q, without.q);
}

#[test]
fn document_000s_laws_subtract_the_cuff_reading_through_its_jacobian() {
    let robot = robots::nuaa7();
    let n = robot.dof();
    let gains = NabsmcGains {
        c: vec![5.0; n],
        lambda: vec![5.0; n],
        k: vec![2.0; n],
        phi: 0.05,
        rho: 0.2,
        eta: 5.0,
        f: 10.0,
        nodes: 9,
    };
    let q = [0.1, 0.4, -0.2, 0.9, 0.1, 0.0, 0.05];
    let (qd, q_des, zero) = ([0.05; 7], [0.15, 0.35, -0.1, 1.0, 0.1, 0.0, 0.0], [0.0; 7]);
    let gamma1 = [1.0, -2.0, -14.0, 0.3, -0.2, 0.1];
    let cuff_frame = robot.frame_id(upper_arm_cuff(&robot.name).unwrap()).unwrap();
    for law in [Nabsmc::obsmc(gains.clone()), Nabsmc::nabsmc(gains.clone())] {
        let mut outs = Vec::new();
        for cuff in [None, Some(&gamma1)] {
            let mut c = law_copy(&law);
            standalone(&mut c, &robot, 0.01).unwrap();
            let x = ControlInput {
                t: 0.0,
                dt: 0.01,
                q: &q,
                qd: &qd,
                q_des: &q_des,
                qd_des: &zero,
                qdd_des: &zero,
                wrench: None,
                cuff,
                camera: None,
                x_des: None,
            };
            let mut out = vec![0.0; n];
            c.step(&x, &robot, &mut Data::new(&robot), &mut out).unwrap();
            outs.push(out);
        }
        let j1 = through_jacobian(&robot, &q, cuff_frame, &gamma1);
        for i in 0..n {
            let d = outs[1][i] - outs[0][i];
            assert!((d + j1[i]).abs() < 1e-12, "{} joint {i}: {d} vs −J1ᵀΓ1 = {}", law.name(), -j1[i]);
        }
    }
}

fn law_copy(law: &Nabsmc) -> Nabsmc {
    if law.observer {
        Nabsmc::nabsmc(law.gains.clone())
    } else {
        Nabsmc::obsmc(law.gains.clone())
    }
}
