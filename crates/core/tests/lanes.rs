//! Batched forward dynamics (multibody::lanes): lane k of a batch is
//! bit-identical to trial k alone through the same kernel, and agrees with
//! the production ABA (and so with Pinocchio, tests/properties.rs) to rounding.

use exorehab_core::multibody::lanes::{aba_lanes, Lane, LaneData, LaneModel};
use exorehab_core::multibody::robots;
use exorehab_core::{aba, Data, Model};
use wide::{f64x2, f64x4};

/// Four patients' truth models of one robot: other masses, inertias and link lengths.
fn patients(base: &Model) -> Vec<Model> {
    (0..4)
        .map(|k| {
            let mut m = base.clone();
            for (i, j) in m.joints.iter_mut().enumerate() {
                let s = 1.0 + 0.07 * (k as f64) - 0.02 * (i as f64);
                j.body.mass *= s;
                j.body.h *= s * 1.01;
                j.body.i_o *= s;
                j.placement.trans *= 1.0 + 0.01 * k as f64;
                j.drive.armature *= 1.0 + 0.1 * k as f64;
            }
            m
        })
        .collect()
}

/// (q, q̇, τ) of one trial.
type State = (Vec<f64>, Vec<f64>, Vec<f64>);

fn state(n: usize, seed: u64) -> State {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut next = || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    let q = (0..n).map(|_| 1.5 * next()).collect();
    let v = (0..n).map(|_| 2.0 * next()).collect();
    let t = (0..n).map(|_| 10.0 * next()).collect();
    (q, v, t)
}

fn alone(m: &Model, q: &[f64], v: &[f64], t: &[f64]) -> Vec<f64> {
    let lm = LaneModel::<f64>::new(&[m]).unwrap();
    let mut d = LaneData::new(&lm);
    aba_lanes(&lm, &mut d, q, v, t).unwrap().to_vec()
}

fn batch<V: Lane>(models: &[&Model], states: &[State]) -> Vec<Vec<f64>> {
    let lm = LaneModel::<V>::new(models).unwrap();
    let mut d = LaneData::new(&lm);
    let n = lm.dof();
    let pack =
        |f: &dyn Fn(&State) -> &Vec<f64>| -> Vec<V> { (0..n).map(|i| V::from_fn(|k| f(&states[k])[i])).collect() };
    let (q, v, t) = (pack(&|s| &s.0), pack(&|s| &s.1), pack(&|s| &s.2));
    let out = aba_lanes(&lm, &mut d, &q, &v, &t).unwrap().to_vec();
    (0..V::N).map(|k| out.iter().map(|x| x.lane(k)).collect()).collect()
}

#[test]
fn lanes_are_bit_identical_to_trials_alone_and_agree_with_aba() {
    for base in [robots::ets_marse(), robots::nuaa7(), robots::pam4()] {
        let models = patients(&base);
        let refs: Vec<&Model> = models.iter().collect();
        let n = base.dof();
        for seed in 0..20u64 {
            let states: Vec<_> = (0..4).map(|k| state(n, seed * 4 + k)).collect();
            let four = batch::<f64x4>(&refs, &states);
            let two = batch::<f64x2>(&refs[..2], &states[..2]);
            for k in 0..4 {
                let (q, v, t) = &states[k];
                let one = alone(refs[k], q, v, t);
                assert_eq!(
                    four[k].iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                    one.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                    "{} lane {k} of 4",
                    base.name
                );
                if k < 2 {
                    assert_eq!(two[k], one, "{} lane {k} of 2", base.name);
                }
                let mut d = Data::new(refs[k]);
                let prod = aba(refs[k], &mut d, q, v, t, &[]).unwrap();
                let scale = prod.amax().max(1.0);
                for i in 0..n {
                    assert!(
                        (prod[i] - one[i]).abs() <= 1e-10 * scale,
                        "{} joint {i}: {} vs {}",
                        base.name,
                        prod[i],
                        one[i]
                    );
                }
            }
        }
    }
}

#[test]
fn lanes_of_different_robots_or_counts_are_refused() {
    let (a, b) = (robots::ets_marse(), robots::nuaa7());
    assert!(LaneModel::<f64x2>::new(&[&a, &b]).is_err());
    assert!(LaneModel::<f64x4>::new(&[&a, &a]).is_err());
    let lm = LaneModel::<f64>::new(&[&a]).unwrap();
    let mut d = LaneData::new(&lm);
    assert!(aba_lanes(&lm, &mut d, &[0.0; 3], &[0.0; 7], &[0.0; 7]).is_err());
}
