//! Per-call timing of every algorithm on a model, in compiled code, for the
//! demo and the benchmark script (criterion benches in `benches/` give the
//! statistically careful numbers). States cycle through a fixed pseudo-random
//! set so that branch prediction cannot memorise one input.

use std::hint::black_box;
use std::time::Instant;

use crate::{
    aba, coriolis_matrix, crba, fk, frame_jacobian, frame_jacobian_time_variation, gravity, joint_torque_regressor,
    nonlinear_effects, rnea, Data, Model,
};

/// Names of the timed algorithms, in output order.
pub const ALGORITHMS: [&str; 10] =
    ["fk", "jacobian", "jacobian_dot", "rnea", "crba", "coriolis", "gravity", "nle", "aba", "regressor"];

fn states(n: usize, count: usize) -> Vec<Vec<f64>> {
    // Deterministic LCG: benchmarks need no statistical quality, only spread.
    let mut s: u64 = 0x9E37_79B9_7F4A_7C15;
    (0..count)
        .map(|_| {
            (0..n)
                .map(|_| {
                    s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                    ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
                })
                .collect()
        })
        .collect()
}

/// Mean nanoseconds per call of each algorithm in [`ALGORITHMS`], over `iterations` calls.
pub fn time_algorithms(model: &Model, iterations: usize) -> Vec<(&'static str, f64)> {
    let n = model.dof();
    let mut data = Data::new(model);
    let xs = states(n, 64);
    let ee = model.end_effector;
    let iterations = iterations.max(1);
    let mut out = Vec::with_capacity(ALGORITHMS.len());
    for name in ALGORITHMS {
        let start = Instant::now();
        for k in 0..iterations {
            let q = &xs[k % 64];
            let v = &xs[(k + 1) % 64];
            let a = &xs[(k + 2) % 64];
            let d = &mut data;
            let r = match name {
                "fk" => fk(model, d, q, ee).map(|x| x.trans.x),
                "jacobian" => frame_jacobian(model, d, q, ee).map(|j| j[(0, 0)]),
                "jacobian_dot" => frame_jacobian_time_variation(model, d, q, v, ee).map(|j| j[(0, 0)]),
                "rnea" => rnea(model, d, q, v, a, &[]).map(|t| t[0]),
                "crba" => crba(model, d, q).map(|m| m[(0, 0)]),
                "coriolis" => coriolis_matrix(model, d, q, v).map(|c| c[(0, 0)]),
                "gravity" => gravity(model, d, q).map(|g| g[0]),
                "nle" => nonlinear_effects(model, d, q, v).map(|h| h[0]),
                "aba" => aba(model, d, q, v, a, &[]).map(|x| x[0]),
                _ => joint_torque_regressor(model, d, q, v, a).map(|y| y[(0, 0)]),
            };
            black_box(r.ok());
        }
        out.push((name, start.elapsed().as_nanos() as f64 / iterations as f64));
    }
    out
}

/// Mean microseconds per inverse-kinematics solve on ETS-MARSE-like models
/// (document 002 Table 2.3's "execution time"): the human-like IK, and the
/// pseudo-inverse point-to-point IK both seeded with a nearby posture (one
/// sample of a 0.1 m/s path at 2 kHz away, as when following a task) and
/// from the start posture. Targets are poses of random in-range postures.
pub fn time_ik(model: &Model, solves: usize) -> crate::error::Result<Vec<(&'static str, f64)>> {
    let n = model.dof();
    let mut data = Data::new(model);
    let ee = model.end_effector;
    let solves = solves.max(1);
    let raw = states(n, 64);
    let targets: Vec<Vec<f64>> = raw
        .iter()
        .map(|x| {
            model
                .joints
                .iter()
                .zip(x)
                .map(|(j, u)| {
                    let (lo, hi) = (j.limits.lower + 0.1, j.limits.upper - 0.1);
                    lo + (u + 1.0) * 0.5 * (hi - lo)
                })
                .collect()
        })
        .collect();
    let mut poses = Vec::with_capacity(64);
    let mut swivels = Vec::with_capacity(64);
    for q in &targets {
        poses.push(fk(model, &mut data, q, ee)?);
        swivels.push(crate::reference::ik::swivel_angle(model, &mut data, q)?);
    }
    // Seeds 50 µm of hand motion away (0.1 m/s for 0.5 ms).
    let near: Vec<Vec<f64>> = targets.iter().map(|q| q.iter().map(|x| x - 1e-4).collect()).collect();
    let mut home = vec![0.0; n];
    home[3] = std::f64::consts::FRAC_PI_2;
    let mut out = Vec::new();
    let start = Instant::now();
    for k in 0..solves {
        black_box(crate::reference::ik::hik(model, &poses[k % 64], swivels[k % 64], &targets[k % 64]).ok());
    }
    out.push(("hik", start.elapsed().as_secs_f64() * 1e6 / solves as f64));
    let start = Instant::now();
    for k in 0..solves {
        black_box(crate::reference::ik::pik(model, &mut data, &poses[k % 64], &near[k % 64], ee).ok());
    }
    out.push(("pik_tracking", start.elapsed().as_secs_f64() * 1e6 / solves as f64));
    let cold = (solves / 20).max(1);
    let start = Instant::now();
    for k in 0..cold {
        black_box(crate::reference::ik::pik(model, &mut data, &poses[k % 64], &home, ee).ok());
    }
    out.push(("pik_from_start", start.elapsed().as_secs_f64() * 1e6 / cold as f64));
    Ok(out)
}
