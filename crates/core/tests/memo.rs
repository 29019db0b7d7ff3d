//! The Cartesian-reference memo (`reference::memo`) gives exactly what the
//! IK gives, and never one model's or one path's reference for another's.

use exorehab_core::multibody::data::Data;
use exorehab_core::multibody::kinematics::fk;
use exorehab_core::multibody::robots;
use exorehab_core::reference::memo::{cartesian_waypoints_memo, memo_stats};
use exorehab_core::reference::trajectory::{cartesian_waypoints, CartesianIk};
use exorehab_core::Model;

fn path(m: &Model) -> (Vec<f64>, Vec<[f64; 3]>) {
    let q0 = vec![0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0];
    let mut d = Data::new(m);
    let x0 = fk(m, &mut d, &q0, m.end_effector).unwrap().trans;
    (q0, vec![[x0.x + 0.05, x0.y - 0.12, x0.z + 0.10], [x0.x + 0.10, x0.y - 0.02, x0.z + 0.16]])
}

#[test]
fn memo_returns_the_solved_reference_and_tells_paths_and_models_apart() {
    let m = robots::ets_marse();
    let (q0, wp) = path(&m);
    let (hits0, _, _) = memo_stats();
    for method in [CartesianIk::PseudoInverse, CartesianIk::HumanLike { swivel: 0.0 }] {
        let direct = cartesian_waypoints(&m, m.end_effector, &q0, &wp, 0.1, 5e-4, 0.3, method).unwrap();
        let first = cartesian_waypoints_memo(&m, m.end_effector, &q0, &wp, 0.1, 5e-4, 0.3, method).unwrap();
        let again = cartesian_waypoints_memo(&m, m.end_effector, &q0, &wp, 0.1, 5e-4, 0.3, method).unwrap();
        assert_eq!(direct, first);
        assert_eq!(direct, again);
    }
    assert!(memo_stats().0 >= hits0 + 2, "the second call of each path is a hit");
    // Another speed, another control period, another swivel, another model: another reference.
    let base =
        cartesian_waypoints_memo(&m, m.end_effector, &q0, &wp, 0.1, 5e-4, 0.3, CartesianIk::PseudoInverse).unwrap();
    let faster =
        cartesian_waypoints_memo(&m, m.end_effector, &q0, &wp, 0.12, 5e-4, 0.3, CartesianIk::PseudoInverse).unwrap();
    let finer =
        cartesian_waypoints_memo(&m, m.end_effector, &q0, &wp, 0.1, 2.5e-4, 0.3, CartesianIk::PseudoInverse).unwrap();
    assert_ne!(base, faster);
    assert_ne!(base, finer);
    let hik =
        cartesian_waypoints_memo(&m, m.end_effector, &q0, &wp, 0.1, 5e-4, 0.3, CartesianIk::HumanLike { swivel: 0.0 })
            .unwrap();
    assert_ne!(base, hik);
    let mut longer = m.clone();
    for j in longer.joints.iter_mut().skip(3) {
        j.placement.trans *= 1.05;
    }
    let on_longer =
        cartesian_waypoints_memo(&longer, longer.end_effector, &q0, &wp, 0.1, 5e-4, 0.3, CartesianIk::PseudoInverse)
            .unwrap();
    let direct_longer =
        cartesian_waypoints(&longer, longer.end_effector, &q0, &wp, 0.1, 5e-4, 0.3, CartesianIk::PseudoInverse)
            .unwrap();
    assert_ne!(base, on_longer);
    assert_eq!(direct_longer, on_longer);
    // A refused path is refused every time (errors are not kept).
    let far = vec![[wp[0][0] + 0.6, wp[0][1], wp[0][2] + 0.3]];
    for _ in 0..2 {
        let e = cartesian_waypoints_memo(&m, m.end_effector, &q0, &far, 0.1, 5e-4, 0.0, CartesianIk::PseudoInverse);
        assert!(e.is_err());
    }
}
