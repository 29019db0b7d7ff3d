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
