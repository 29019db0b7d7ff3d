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

/// Nanoseconds per control step of the dynamics calls a torque-controlled
/// trial must make, on that trial's own states: per step `aba_per_step`
/// forward dynamics of `truth` (the plant's RK4 stages) at the logged
/// (q, q̇, τ), one inverse dynamics of `nominal` (the law's model) and
/// `fk_per_step` forward kinematics of `truth` (the F/T sensor's frame and
/// the logged end effector). The trial makes these calls and more, so a
/// trial timed in the same run costs at least this much: the floor of
/// `exorehab perf trial` (issue 19: the floor is what the loop must do).
/// `q`, `qd`, `tau` are sample-major (k·n + i); best of `repeats` passes.
#[allow(clippy::too_many_arguments)]
pub fn time_floor(
    truth: &Model,
    nominal: &Model,
    q: &[f64],
    qd: &[f64],
    tau: &[f64],
    aba_per_step: usize,
    fk_per_step: usize,
    repeats: usize,
) -> crate::error::Result<f64> {
    let n = truth.dof();
    if nominal.dof() != n || q.len() != qd.len() || q.len() != tau.len() || q.is_empty() || q.len() % n != 0 {
        return Err(crate::error::Error::argument(
            "states",
            format!("q, qd, tau must hold the same whole number of {n}-joint samples"),
        ));
    }
    let steps = q.len() / n;
    let (mut dt, mut dn) = (Data::new(truth), Data::new(nominal));
    let mut best = f64::INFINITY;
    for _ in 0..repeats.max(1) {
        let start = Instant::now();
        for k in 0..steps {
            let r = k * n..(k + 1) * n;
            let (qk, vk, tk) = (&q[r.clone()], &qd[r.clone()], &tau[r]);
            for _ in 0..aba_per_step {
                black_box(aba(truth, &mut dt, black_box(qk), vk, tk, &[])?);
            }
            black_box(rnea(nominal, &mut dn, qk, vk, tk, &[])?);
            for _ in 0..fk_per_step {
                black_box(fk(truth, &mut dt, black_box(qk), truth.end_effector)?);
            }
        }
        best = best.min(start.elapsed().as_secs_f64());
    }
    Ok(best * 1e9 / steps as f64)
}
