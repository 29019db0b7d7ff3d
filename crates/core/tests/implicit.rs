//! The plant's linearly implicit stiff terms rest on `aba_with_diagonal`:
//! forward dynamics of M(q) + diag(d). Oracle: CRBA and the bias forces,
//! solved by Cholesky.

use exorehab_core::multibody::dynamics::aba_with_diagonal;
use exorehab_core::multibody::robots;
use exorehab_core::{aba, crba, nonlinear_effects, Data};
use nalgebra::{DMatrix, DVector};

#[test]
fn aba_with_a_diagonal_solves_the_mass_matrix_plus_that_diagonal() {
    for m in [robots::ets_marse(), robots::nuaa7(), robots::pam4()] {
        let n = m.dof();
        let mut d = Data::new(&m);
        for k in 0..10 {
            let q: Vec<f64> = (0..n).map(|i| 0.3 * ((i + k) as f64).sin()).collect();
            let v: Vec<f64> = (0..n).map(|i| 0.7 * ((2 * i + k) as f64).cos()).collect();
            let tau: Vec<f64> = (0..n).map(|i| 3.0 - i as f64 + k as f64 * 0.1).collect();
            let diag: Vec<f64> = (0..n).map(|i| 0.01 * (1 + i + k) as f64).collect();
            let mut mm: DMatrix<f64> = crba(&m, &mut d, &q).unwrap().clone();
            let h = nonlinear_effects(&m, &mut d, &q, &v).unwrap().clone();
            for i in 0..n {
                mm[(i, i)] += diag[i];
            }
            let expected = mm.cholesky().unwrap().solve(&(DVector::from_column_slice(&tau) - h));
            let got = aba_with_diagonal(&m, &mut d, &q, &v, &tau, &[], Some(&diag)).unwrap().clone();
            assert!((&got - &expected).amax() <= 1e-9 * expected.amax().max(1.0), "{}: {got} vs {expected}", m.name);
            // No diagonal: exactly the production ABA.
            let plain = aba(&m, &mut d, &q, &v, &tau, &[]).unwrap().clone();
            assert_eq!(aba_with_diagonal(&m, &mut d, &q, &v, &tau, &[], None).unwrap(), &plain);
        }
        assert!(aba_with_diagonal(&m, &mut d, &vec![0.0; n], &vec![0.0; n], &vec![0.0; n], &[], Some(&[1.0])).is_err());
    }
}
