//! Invariants of the rigid-body algorithms, checked against finite
//! differences and against each other on the three robots and a branched
//! test tree, over random states. The Pinocchio comparison lives in the
//! Python suite (tests/test_pinocchio.py).

use exorehab_core::multibody::robots;
use exorehab_core::*;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use rand::{rngs::StdRng, Rng, SeedableRng};

fn models() -> Vec<Model> {
    let tree = model_from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/tree.urdf")).unwrap();
    vec![robots::ets_marse(), robots::nuaa7(), robots::pam4(), tree]
}

fn random(rng: &mut StdRng, n: usize, scale: f64) -> Vec<f64> {
    (0..n).map(|_| rng.gen_range(-scale..scale)).collect()
}

fn mass(model: &Model, q: &[f64]) -> DMatrix<f64> {
    let mut d = Data::new(model);
    crba(model, &mut d, q).unwrap().clone()
}

fn assert_close(a: &DMatrix<f64>, b: &DMatrix<f64>, tol: f64, what: &str) {
    let scale = 1.0f64.max(b.abs().max());
    let err = (a - b).abs().max();
    assert!(err <= tol * scale, "{what}: max error {err:e} (scale {scale:e})\n{}", a - b);
}

fn col(v: &DVector<f64>) -> DMatrix<f64> {
    DMatrix::from_column_slice(v.len(), 1, v.as_slice())
}

const STATES: usize = 60;

#[test]
fn mass_matrix_is_symmetric_positive_definite_and_matches_rnea() {
    let mut rng = StdRng::seed_from_u64(1);
    for model in models() {
        let n = model.dof();
        let mut d = Data::new(&model);
        for _ in 0..STATES {
            let (q, qd, qdd) = (random(&mut rng, n, 3.0), random(&mut rng, n, 2.0), random(&mut rng, n, 5.0));
            let m = crba(&model, &mut d, &q).unwrap().clone();
            assert_close(&m, &m.transpose(), 1e-14, "M symmetric");
            assert!(m.clone().cholesky().is_some(), "{}: M not positive definite", model.name);
            let nle = nonlinear_effects(&model, &mut d, &q, &qd).unwrap().clone();
            let tau = rnea(&model, &mut d, &q, &qd, &qdd, &[]).unwrap().clone();
            let qddv = DVector::from_column_slice(&qdd);
            assert_close(&col(&(&m * qddv + &nle)), &col(&tau), 1e-12, "M q̈ + h = RNEA");
        }
    }
}

#[test]
fn coriolis_matrix_is_christoffel_and_mdot_minus_2c_is_skew() {
    let mut rng = StdRng::seed_from_u64(2);
    let h = 1e-6;
    for model in models() {
        let n = model.dof();
        let mut d = Data::new(&model);
        for _ in 0..20 {
            let (q, qd) = (random(&mut rng, n, 3.0), random(&mut rng, n, 2.0));
            let c = coriolis_matrix(&model, &mut d, &q, &qd).unwrap().clone();
            // ∂M/∂q_k by central differences.
            let dm: Vec<DMatrix<f64>> = (0..n)
                .map(|k| {
                    let (mut qp, mut qm) = (q.clone(), q.clone());
                    qp[k] += h;
                    qm[k] -= h;
                    (mass(&model, &qp) - mass(&model, &qm)) / (2.0 * h)
                })
                .collect();
            let mut christoffel = DMatrix::zeros(n, n);
            for i in 0..n {
                for j in 0..n {
                    christoffel[(i, j)] =
                        (0..n).map(|k| 0.5 * (dm[k][(i, j)] + dm[j][(i, k)] - dm[i][(j, k)]) * qd[k]).sum();
                }
            }
            assert_close(&c, &christoffel, 1e-7, "C = Christoffel");
            let mdot = dm.iter().zip(&qd).fold(DMatrix::zeros(n, n), |acc, (dmk, v)| acc + dmk * *v);
            let skew = &mdot - &c * 2.0;
            assert_close(&(&skew + skew.transpose()), &DMatrix::zeros(n, n), 1e-7, "Ṁ − 2C skew");
            // C q̇ + G = nonlinear effects.
            let g = gravity(&model, &mut d, &q).unwrap().clone();
            let nle = nonlinear_effects(&model, &mut d, &q, &qd).unwrap().clone();
            assert_close(&col(&(&c * DVector::from_column_slice(&qd) + g)), &col(&nle), 1e-12, "C q̇ + G");
        }
    }
}

#[test]
fn forward_dynamics_inverts_inverse_dynamics_with_external_wrench() {
    let mut rng = StdRng::seed_from_u64(3);
    for model in models() {
        let n = model.dof();
        let mut d = Data::new(&model);
        let ee = model.end_effector;
        for _ in 0..STATES {
            let (q, qd, qdd) = (random(&mut rng, n, 3.0), random(&mut rng, n, 2.0), random(&mut rng, n, 5.0));
            let w = random(&mut rng, 6, 20.0);
            let ext = [ExternalWrench { frame: ee, wrench: [w[0], w[1], w[2], w[3], w[4], w[5]] }];
            let tau = rnea(&model, &mut d, &q, &qd, &qdd, &ext).unwrap().clone();
            let tau0 = rnea(&model, &mut d, &q, &qd, &qdd, &[]).unwrap().clone();
            let j = frame_jacobian(&model, &mut d, &q, ee).unwrap().clone();
            let jtw = j.transpose() * DVector::from_column_slice(&w);
            assert_close(&col(&tau), &col(&(&tau0 - jtw)), 1e-12, "RNEA with wrench = RNEA − Jᵀw");
            let back = aba(&model, &mut d, &q, &qd, tau.as_slice(), &ext).unwrap().clone();
            // Any forward-dynamics algorithm loses digits in proportion to cond(M)
            // (ETS-MARSE has massless links and near-singular postures).
            let sv = crba(&model, &mut d, &q).unwrap().clone().singular_values();
            let cond = sv.max() / sv.min();
            let tol = (1e-14 * cond).max(1e-11);
            assert_close(
                &col(&back),
                &col(&DVector::from_column_slice(&qdd)),
                tol,
                &format!("ABA ∘ RNEA = id ({}, cond {cond:.1e})", model.name),
            );
        }
    }
}

#[test]
fn regressor_times_parameters_is_rnea() {
    let mut rng = StdRng::seed_from_u64(4);
    for model in models() {
        if model.joints.iter().any(|j| j.drive.armature != 0.0) {
            continue; // armature is not a link parameter
        }
        let n = model.dof();
        let mut d = Data::new(&model);
        let pi = DVector::from_vec(model.inertial_parameters());
        for _ in 0..STATES {
            let (q, qd, qdd) = (random(&mut rng, n, 3.0), random(&mut rng, n, 2.0), random(&mut rng, n, 5.0));
            let y = joint_torque_regressor(&model, &mut d, &q, &qd, &qdd).unwrap().clone();
            let tau = rnea(&model, &mut d, &q, &qd, &qdd, &[]).unwrap().clone();
            assert_close(&col(&(y * &pi)), &col(&tau), 1e-12, "Y π = τ");
        }
    }
}

#[test]
fn slotine_li_regressor_times_parameters_is_m_qddr_plus_c_qdr_plus_g() {
    let mut rng = StdRng::seed_from_u64(6);
    for model in models() {
        let n = model.dof();
        let mut d = Data::new(&model);
        let pi = DVector::from_vec(model.inertial_parameters());
        let armature = DVector::from_iterator(n, model.joints.iter().map(|j| j.drive.armature));
        let mut y = DMatrix::zeros(n, 10 * n);
        for _ in 0..STATES {
            let (q, qd) = (random(&mut rng, n, 3.0), random(&mut rng, n, 2.0));
            let (qd_r, qdd_r) = (random(&mut rng, n, 2.0), random(&mut rng, n, 5.0));
            slotine_li_regressor(&model, &mut d, &q, &qd, &qd_r, &qdd_r, &mut y).unwrap();
            let m = crba(&model, &mut d, &q).unwrap().clone();
            let c = coriolis_matrix(&model, &mut d, &q, &qd).unwrap().clone();
            let g = gravity(&model, &mut d, &q).unwrap().clone();
            let (qd_r, qdd_r) = (DVector::from_column_slice(&qd_r), DVector::from_column_slice(&qdd_r));
            // The regressor leaves out armature (not a link parameter); CRBA has it.
            let expected = &m * &qdd_r + c * qd_r - armature.component_mul(&qdd_r) + g;
            assert_close(&col(&(&y * &pi)), &col(&expected), 1e-9, "Y_SL π = M q̈_r + C q̇_r + G");
            // With q̇_r = q̇ it is the joint-torque regressor itself.
            slotine_li_regressor(&model, &mut d, &q, &qd, &qd, qdd_r.as_slice(), &mut y).unwrap();
            let y0 = joint_torque_regressor(&model, &mut d, &q, &qd, qdd_r.as_slice()).unwrap().clone();
            assert_close(&y, &y0, 1e-12, "Y_SL(q̇_r = q̇) = Y(q, q̇, q̈_r)");
        }
    }
}

#[test]
fn slotine_li_products_are_the_regressors_products() {
    // torque += Y_SL·π and grad = Y_SLᵀ·s without forming Y_SL: against the
    // products of the regressor itself, on every model (the tree included).
    let mut rng = StdRng::seed_from_u64(7);
    for model in models() {
        let n = model.dof();
        let mut d = Data::new(&model);
        let mut y = DMatrix::zeros(n, 10 * n);
        let (mut torque, mut grad) = (vec![0.0; n], vec![0.0; 10 * n]);
        for _ in 0..STATES {
            let (q, qd) = (random(&mut rng, n, 3.0), random(&mut rng, n, 2.0));
            let (qd_r, qdd_r) = (random(&mut rng, n, 2.0), random(&mut rng, n, 5.0));
            let pi = random(&mut rng, 10 * n, 1.0);
            let (s, start) = (random(&mut rng, n, 1.0), random(&mut rng, n, 1.0));
            slotine_li_regressor(&model, &mut d, &q, &qd, &qd_r, &qdd_r, &mut y).unwrap();
            torque.copy_from_slice(&start);
            slotine_li_products(&model, &mut d, &q, &qd, &qd_r, &qdd_r, &pi, &s, &mut torque, &mut grad).unwrap();
            let expected = &y * DVector::from_column_slice(&pi) + DVector::from_column_slice(&start);
            assert_close(&col(&DVector::from_column_slice(&torque)), &col(&expected), 1e-12, "torque = start + Y_SL π");
            let expected = y.transpose() * DVector::from_column_slice(&s);
            assert_close(&col(&DVector::from_column_slice(&grad)), &col(&expected), 1e-12, "grad = Y_SLᵀ s");
        }
    }
    let model = robots::pam4();
    let mut d = Data::new(&model);
    let z = [0.0; 4];
    let (mut torque, mut grad) = (vec![0.0; 4], vec![0.0; 40]);
    let arg = |r: Result<()>| matches!(r, Err(Error::Argument { .. }));
    assert!(arg(slotine_li_products(&model, &mut d, &z, &z, &z, &z, &[0.0; 30], &z, &mut torque, &mut grad)));
    assert!(arg(slotine_li_products(&model, &mut d, &z, &z, &z, &z, &[0.0; 40], &z, &mut torque, &mut grad[..39])));
    assert!(arg(slotine_li_products(&model, &mut d, &z, &z, &z, &z, &[f64::NAN; 40], &z, &mut torque, &mut grad)));
}

#[test]
fn slotine_li_regressor_rejects_bad_sizes_and_values() {
    let model = robots::pam4();
    let mut d = Data::new(&model);
    let z = [0.0; 4];
    let mut y = DMatrix::zeros(4, 40);
    let arg = |r: Result<()>| matches!(r, Err(Error::Argument { .. }));
    assert!(arg(slotine_li_regressor(&model, &mut d, &z, &z, &z[..3], &z, &mut y)));
    assert!(arg(slotine_li_regressor(&model, &mut d, &z, &z, &z, &[0.0, f64::NAN, 0.0, 0.0], &mut y)));
    assert!(arg(slotine_li_regressor(&model, &mut d, &z, &z, &z, &z, &mut DMatrix::zeros(4, 30))));
    assert!(arg(slotine_li_regressor(&model, &mut Data::new(&robots::nuaa7()), &z, &z, &z, &z, &mut y)));
    // An error inside (q̇ + q̇_r overflows) still returns the workspace's velocity buffer.
    let big = [1e308; 4];
    assert!(arg(slotine_li_regressor(&model, &mut d, &z, &big, &big, &z, &mut y)));
    assert_eq!(d.qd_sl.len(), 4);
    slotine_li_regressor(&model, &mut d, &z, &z, &z, &z, &mut y).unwrap();
}

/// Rotation vector of a small rotation from its skew part (acos-based logs
/// lose half the digits near the identity).
fn rotation_log(r: &Matrix3<f64>) -> Vector3<f64> {
    let a = (r - r.transpose()) * 0.5;
    Vector3::new(a[(2, 1)], a[(0, 2)], a[(1, 0)])
}

#[test]
fn jacobian_and_its_derivative_match_finite_differences() {
    let mut rng = StdRng::seed_from_u64(5);
    let h = 1e-6;
    for model in models() {
        let n = model.dof();
        let mut d = Data::new(&model);
        for frame in [model.end_effector, FrameId(model.frames.len() / 2)] {
            for _ in 0..20 {
                let (q, qd) = (random(&mut rng, n, 3.0), random(&mut rng, n, 2.0));
                let x0 = fk(&model, &mut d, &q, frame).unwrap();
                let j = frame_jacobian(&model, &mut d, &q, frame).unwrap().clone();
                let mut jfd = DMatrix::zeros(6, n);
                for k in 0..n {
                    let mut qp = q.clone();
                    qp[k] += h;
                    let x1 = fk(&model, &mut d, &qp, frame).unwrap();
                    let lin = (x1.trans - x0.trans) / h;
                    let ang = rotation_log(&(x1.rot * x0.rot.transpose())) / h;
                    for r in 0..3 {
                        jfd[(r, k)] = lin[r];
                        jfd[(r + 3, k)] = ang[r];
                    }
                }
                assert_close(
                    &DMatrix::from_column_slice(6, n, j.as_slice()),
                    &jfd,
                    1e-5,
                    &format!("J of {} frame {}", model.name, frame.0),
                );
                let dj = frame_jacobian_time_variation(&model, &mut d, &q, &qd, frame).unwrap().clone();
                let qp: Vec<f64> = q.iter().zip(&qd).map(|(a, b)| a + h * b).collect();
                let qm: Vec<f64> = q.iter().zip(&qd).map(|(a, b)| a - h * b).collect();
                let jp = frame_jacobian(&model, &mut d, &qp, frame).unwrap().clone();
                let jm = frame_jacobian(&model, &mut d, &qm, frame).unwrap().clone();
                let djfd = (jp - jm) / (2.0 * h);
                assert_close(
                    &DMatrix::from_column_slice(6, n, dj.as_slice()),
                    &DMatrix::from_column_slice(6, n, djfd.as_slice()),
                    1e-6,
                    "J̇",
                );
            }
        }
    }
}

#[test]
fn dh_builder_matches_craig_closed_form_for_a_planar_arm() {
    let inertial = LinkInertial { mass: 1.0, com: Vector3::new(0.2, 0.0, 0.0), inertia: Matrix3::identity() * 0.01 };
    let row = |name: &str, a: f64| DhRow {
        joint: name.into(),
        link: format!("{name}_link"),
        alpha: 0.0,
        a,
        d: 0.0,
        theta_offset: 0.0,
        inertial,
        limits: JointLimits::default(),
        drive: Drive::default(),
    };
    let tool = SE3::new(Matrix3::identity(), Vector3::new(0.3, 0.0, 0.0));
    let model = model_from_dh("planar", "base", None, &[row("j1", 0.0), row("j2", 0.4)], Some(("tip", tool))).unwrap();
    let mut d = Data::new(&model);
    let (q1, q2) = (0.7, -1.1);
    let x = fk(&model, &mut d, &[q1, q2], model.end_effector).unwrap();
    let expected = Vector3::new(0.4 * q1.cos() + 0.3 * (q1 + q2).cos(), 0.4 * q1.sin() + 0.3 * (q1 + q2).sin(), 0.0);
    assert!((x.trans - expected).norm() < 1e-14);
    // Gravity along −z does not load joints with vertical axes.
    assert!(gravity(&model, &mut d, &[q1, q2]).unwrap().norm() < 1e-14);
}

#[test]
fn pendulum_matches_the_analytic_equation_of_motion() {
    // One link, COM at distance l, inertia I_c about the COM, horizontal axis.
    let (m, l, ic) = (2.0, 0.3, 0.01);
    let text = format!(
        r#"<robot name="pendulum"><link name="base"/>
        <joint name="j" type="revolute"><parent link="base"/><child link="bob"/>
        <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="10" velocity="5"/></joint>
        <link name="bob"><inertial><origin xyz="0 0 -{l}"/><mass value="{m}"/>
        <inertia ixx="{ic}" ixy="0" ixz="0" iyy="{ic}" iyz="0" izz="{ic}"/></inertial></link></robot>"#
    );
    let model = model_from_urdf_str(&text, "pendulum").unwrap();
    let mut d = Data::new(&model);
    let q = 0.4;
    let tau = rnea(&model, &mut d, &[q], &[1.3], &[2.0], &[]).unwrap()[0];
    let expected = (ic + m * l * l) * 2.0 + m * 9.81 * l * q.sin();
    assert!((tau - expected).abs() < 1e-12, "{tau} vs {expected}");
}

#[test]
fn mismatched_workspace_and_singular_models_are_errors_not_panics() {
    let (a, b) = (robots::ets_marse(), robots::pam4());
    let mut data_b = Data::new(&b);
    let q = [0.0; 7];
    assert!(matches!(rnea(&a, &mut data_b, &q, &q, &q, &[]), Err(Error::Argument { .. })));
    assert!(matches!(crba(&a, &mut data_b, &q), Err(Error::Argument { .. })));
    assert!(matches!(fk(&a, &mut data_b, &q, a.end_effector), Err(Error::Argument { .. })));
    // A joint that moves nothing makes M singular: forward dynamics says so.
    let text = r#"<robot name="s"><link name="base"/>
        <joint name="j" type="revolute"><parent link="base"/><child link="tip"/>
        <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
        <link name="tip"/></robot>"#;
    let m = model_from_urdf_str(text, "s.urdf").unwrap();
    let mut d = Data::new(&m);
    let err = aba(&m, &mut d, &[0.0], &[0.0], &[1.0], &[]).unwrap_err();
    assert!(matches!(err, Error::Numerical(_)) && err.to_string().contains("'j'"), "{err}");
}
