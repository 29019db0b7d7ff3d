//! Criterion benchmarks of every algorithm on the three robots.
//! Run: `cargo bench -p exorehab-core --bench dynamics`

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use exorehab_core::multibody::robots;
use exorehab_core::*;

fn bench(c: &mut Criterion) {
    for model in [robots::ets_marse(), robots::nuaa7(), robots::pam4()] {
        let n = model.dof();
        let mut d = Data::new(&model);
        let ee = model.end_effector;
        let q: Vec<f64> = (0..n).map(|i| 0.1 + 0.2 * i as f64).collect();
        let v: Vec<f64> = (0..n).map(|i| 0.5 - 0.1 * i as f64).collect();
        let a: Vec<f64> = (0..n).map(|i| -1.0 + 0.3 * i as f64).collect();
        let mut g = c.benchmark_group(model.name.clone());
        g.bench_function("fk", |b| b.iter(|| fk(&model, &mut d, black_box(&q), ee).unwrap().trans.x));
        g.bench_function("jacobian", |b| b.iter(|| frame_jacobian(&model, &mut d, black_box(&q), ee).unwrap()[(0, 0)]));
        g.bench_function("jacobian_dot", |b| {
            b.iter(|| frame_jacobian_time_variation(&model, &mut d, black_box(&q), &v, ee).unwrap()[(0, 0)])
        });
        g.bench_function("rnea", |b| b.iter(|| rnea(&model, &mut d, black_box(&q), &v, &a, &[]).unwrap()[0]));
        g.bench_function("crba", |b| b.iter(|| crba(&model, &mut d, black_box(&q)).unwrap()[(0, 0)]));
        g.bench_function("coriolis", |b| {
            b.iter(|| coriolis_matrix(&model, &mut d, black_box(&q), &v).unwrap()[(0, 0)])
        });
        g.bench_function("gravity", |b| b.iter(|| gravity(&model, &mut d, black_box(&q)).unwrap()[0]));
        g.bench_function("aba", |b| b.iter(|| aba(&model, &mut d, black_box(&q), &v, &a, &[]).unwrap()[0]));
        g.bench_function("regressor", |b| {
            b.iter(|| joint_torque_regressor(&model, &mut d, black_box(&q), &v, &a).unwrap()[(0, 0)])
        });
        let mut y = nalgebra::DMatrix::zeros(n, 10 * n);
        g.bench_function("slotine_li_regressor", |b| {
            b.iter(|| {
                slotine_li_regressor(&model, &mut d, black_box(&q), &v, &a, &q, &mut y).unwrap();
                y[(0, 0)]
            })
        });
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
