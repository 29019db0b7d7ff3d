//! Batched forward dynamics: ns per trial-state of the production ABA and of
//! the lanes kernel at 1, 2 and 4 lanes (multibody::lanes), on four patients'
//! models of each robot. Run: `cargo bench -p exorehab-core --bench lanes`

use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use exorehab_core::multibody::lanes::{aba_lanes, Lane, LaneData, LaneModel};
use exorehab_core::multibody::robots;
use exorehab_core::{aba, Data, Model};
use wide::{f64x2, f64x4};

fn patients(base: &Model) -> Vec<Model> {
    (0..4)
        .map(|k| {
            let mut m = base.clone();
            for j in m.joints.iter_mut() {
                j.body.mass *= 1.0 + 0.05 * k as f64;
            }
            m
        })
        .collect()
}

fn lanes<V: Lane>(
    c: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    models: &[Model],
    label: &str,
) {
    let refs: Vec<&Model> = models.iter().take(V::N).collect();
    let lm = LaneModel::<V>::new(&refs).unwrap();
    let mut d = LaneData::new(&lm);
    let n = lm.dof();
    let q: Vec<V> = (0..n).map(|i| V::from_fn(|k| 0.1 + 0.2 * i as f64 + 0.01 * k as f64)).collect();
    let v: Vec<V> = (0..n).map(|i| V::splat(0.5 - 0.1 * i as f64)).collect();
    let t: Vec<V> = (0..n).map(|i| V::splat(-1.0 + 0.3 * i as f64)).collect();
    c.throughput(Throughput::Elements(V::N as u64));
    c.bench_function(label, |b| b.iter(|| aba_lanes(&lm, &mut d, black_box(&q), &v, &t).unwrap()[0]));
}

fn bench(c: &mut Criterion) {
    for base in [robots::ets_marse(), robots::nuaa7(), robots::pam4()] {
        let models = patients(&base);
        let n = base.dof();
        let mut g = c.benchmark_group(format!("{}_lanes", base.name));
        let mut d = Data::new(&models[0]);
        let q: Vec<f64> = (0..n).map(|i| 0.1 + 0.2 * i as f64).collect();
        let v: Vec<f64> = (0..n).map(|i| 0.5 - 0.1 * i as f64).collect();
        let t: Vec<f64> = (0..n).map(|i| -1.0 + 0.3 * i as f64).collect();
        g.throughput(Throughput::Elements(1));
        g.bench_function("aba (production)", |b| {
            b.iter(|| aba(&models[0], &mut d, black_box(&q), &v, &t, &[]).unwrap()[0])
        });
        lanes::<f64>(&mut g, &models, "lanes x1");
        lanes::<f64x2>(&mut g, &models, "lanes x2");
        lanes::<f64x4>(&mut g, &models, "lanes x4");
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
