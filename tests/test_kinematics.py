"""Inverse kinematics (document 002 ch. 2): human-like IK, B-PIK, DLS."""

import numpy as np
import pytest

import exorehab as ex
from exorehab import kinematics as K

R = ex.robots.ets_marse()
RNG = np.random.default_rng(11)


def random_posture():
    return RNG.uniform(R.lower + 0.05, R.upper - 0.05)


def pose_distance(a, b):
    return np.abs(a[:3, 3] - b[:3, 3]).max(), np.abs(a[:3, :3].T @ b[:3, :3] - np.eye(3)).max()


def test_fk_of_hik_is_the_pose_over_random_reachable_poses():
    for _ in range(1000):
        q = random_posture()
        pose = R.fk(q)
        phi = K.swivel_angle(R, q)
        sol = K.hik(R, pose, swivel=phi, q_ref=q)
        dp, dr = pose_distance(R.fk(sol), pose)
        assert dp < 1e-10 and dr < 1e-10
        assert np.all(sol >= R.lower) and np.all(sol <= R.upper)
        assert abs(K.swivel_angle(R, sol) - phi) < 1e-9
        np.testing.assert_allclose(sol, q, atol=1e-8)  # pose + swivel in range: one posture


def test_the_requested_swivel_angle_is_the_returned_one():
    q = np.array([0.5, 0.8, 0.1, 1.3, 0.0, -0.1, 0.1])
    pose = R.fk(q)
    phi0 = K.swivel_angle(R, q)
    hits = 0
    for phi in phi0 + np.linspace(-0.6, 0.6, 25):
        try:
            sol = K.hik(R, pose, swivel=phi, q_ref=q)
        except ex.Unreachable as e:
            assert "joint range" in str(e)  # the reason is given
            continue
        hits += 1
        assert abs(K.swivel_angle(R, sol) - phi) < 1e-9
        assert pose_distance(R.fk(sol), pose)[0] < 1e-10
    assert hits >= 5


def test_start_posture_is_swivel_zero_and_the_default():
    home = ex.robots.home(R)
    assert abs(K.swivel_angle(R, home)) < 1e-12
    np.testing.assert_allclose(K.hik(R, R.fk(home)), home, atol=1e-12)


def test_unreachable_poses_are_refused_with_a_reason():
    far = R.fk(ex.robots.home(R))
    far[0, 3] += 1.0
    with pytest.raises(ex.Unreachable, match="reaches"):
        K.hik(R, far)
    assert issubclass(ex.Unreachable, ValueError)
    with pytest.raises(ValueError, match="rotation"):
        K.hik(R, np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match="ETS-MARSE"):
        K.hik(ex.robots.nuaa7(), np.eye(4))


def test_every_branch_reaches_the_pose():
    q = random_posture()
    branches = K.hik_branches(R, R.fk(q), K.swivel_angle(R, q), q)
    assert 1 <= len(branches) <= 4
    for b in branches:
        assert pose_distance(R.fk(b), R.fk(q))[0] < 1e-10


def test_pik_reaches_the_pose_and_dls_is_the_damped_least_squares_formula():
    q = random_posture()
    sol = K.pik(R, R.fk(q), ex.robots.home(R))
    assert pose_distance(R.fk(sol), R.fk(q))[0] < 1e-6
    J = R.jacobian(q)
    w = np.array([1.0, -2.0, 0.5, 0.1, 0.0, -0.2])
    for lam in (0.0, 0.45, 0.6):
        ref = J.T @ np.linalg.solve(J @ J.T + lam**2 * np.eye(6), w)
        np.testing.assert_allclose(K.dls(J, w, lam), ref, rtol=1e-9, atol=1e-12)
    with pytest.raises(ValueError, match="x"):
        K.dls(J, w[:3], 0.6)
    with pytest.raises(ValueError, match="damping"):
        K.dls(J, w, -1.0)


def test_a_pose_task_through_hik_is_exact_and_keeps_the_start_orientation():
    home = ex.robots.home(R)
    x0 = R.fk(home)[:3, 3]
    task = ex.tasks.CartesianWaypoints(
        R, [list(x0 + [0.05, -0.12, 0.10]), list(x0 + [0.10, -0.02, 0.16])], speed_m_s=0.1, ik="hik"
    )
    s = task.sample(R, np.arange(0.0, 7.0, 0.01))
    for q, x in zip(s["q"][::10], s["x"][::10], strict=True):
        t = R.fk(q)
        assert np.abs(t[:3, 3] - x[:3]).max() < 1e-9
        assert np.abs(t[:3, :3] - R.fk(home)[:3, :3]).max() < 1e-9
    assert np.all(s["q"] >= R.lower - 1e-12) and np.all(s["q"] <= R.upper + 1e-12)


def test_the_thesis_fall_back_clamps_to_the_mechanical_limits():
    q = np.array([0.3, 0.5, 0.0, 1.0, 0.0, 0.0, 0.0])
    pose = R.fk(q)
    with pytest.raises(ex.Unreachable, match="joint range"):
        K.hik(R, pose, swivel=np.pi, q_ref=q)
    clamped = K.hik(R, pose, swivel=np.pi, q_ref=q, clamp=True)
    assert np.all(clamped >= R.lower) and np.all(clamped <= R.upper)
    assert len(K.hik_branches(R, pose, np.pi, q, within_limits=True)) == 0
    assert len(K.hik_branches(R, pose, K.swivel_angle(R, q), q, within_limits=True)) >= 1
