"""The three robots of the documents: DH builder = URDF, closed forms of the
documents, the committed URDFs are current, and the PAM muscle model."""

import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import MODELS, ROOT

import exorehab as ex
from exorehab import tables


def test_committed_urdfs_are_generated_from_the_tables():
    result = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "make_models.py"), "--check"], capture_output=True, text=True
    )
    assert result.returncode == 0, result.stdout + result.stderr


def test_builtin_models_equal_the_files_in_models():
    for name in ex.BUILTIN_ROBOTS:
        a, b = ex.robots.by_name(name), ex.Robot.from_urdf(MODELS / f"{name}.urdf")
        np.testing.assert_array_equal(a.inertial_parameters, b.inertial_parameters)
        np.testing.assert_array_equal(a.joint_placements(), b.joint_placements())


def test_dh_builder_gives_the_urdf_model():
    dh, urdf = ex.robots.ets_marse_dh(), ex.robots.ets_marse()
    assert dh.joint_names == urdf.joint_names
    assert dh.frame_names == urdf.frame_names
    assert dh.joint_parents == urdf.joint_parents
    assert dh.end_effector == urdf.end_effector
    np.testing.assert_allclose(dh.joint_placements(), urdf.joint_placements(), atol=1e-15)
    np.testing.assert_allclose(dh.joint_axes, urdf.joint_axes, atol=0)
    np.testing.assert_allclose(dh.inertial_parameters, urdf.inertial_parameters, rtol=1e-14, atol=1e-17)
    for (na, ja, xa), (nb, jb, xb) in zip(dh.frames(), urdf.frames(), strict=True):
        assert (na, ja) == (nb, jb)
        np.testing.assert_allclose(xa, xb, atol=1e-15)
    for attr in ("lower", "upper", "velocity_limit", "effort_limit", "gear_ratio", "armature", "coulomb", "viscous"):
        np.testing.assert_allclose(getattr(dh, attr), getattr(urdf, attr), rtol=1e-15, err_msg=attr)
    rng = np.random.default_rng(7)
    for _ in range(20):
        q, qd = rng.uniform(-2, 2, 7), rng.uniform(-2, 2, 7)
        np.testing.assert_allclose(dh.mass_matrix(q), urdf.mass_matrix(q), atol=1e-14)
        np.testing.assert_allclose(dh.coriolis_matrix(q, qd), urdf.coriolis_matrix(q, qd), atol=1e-13)


def test_ets_marse_elbow_follows_thesis_eq_2_16():
    """P_elbow = [d_e C1 S2, d_e S1 S2, d_s + d_e C2] in DH frame 0 (002, eq. 2.16)."""
    r = ex.robots.ets_marse()
    rng = np.random.default_rng(3)
    to_frame0 = np.diag([1.0, -1.0, -1.0])  # world -> frame 0 (RotX(pi))
    for _ in range(50):
        q = rng.uniform(-3, 3, 7)
        elbow = to_frame0 @ r.fk(q, "link4")[:3, 3]
        t1, t2 = q[0], q[1]
        expected = [
            tables.D_E * math.cos(t1) * math.sin(t2),
            tables.D_E * math.sin(t1) * math.sin(t2),
            tables.D_S + tables.D_E * math.cos(t2),
        ]
        np.testing.assert_allclose(elbow, expected, atol=1e-14)
        # The wrist centre lies d_w from the elbow (eq. 2.2's triangle).
        wrist = to_frame0 @ r.fk(q, "link5")[:3, 3]
        assert abs(np.linalg.norm(wrist - elbow) - tables.D_W) < 1e-14


def test_ets_marse_published_parameters():
    r = ex.robots.ets_marse()
    assert r.dof == 7
    masses = r.inertial_parameters[0::10]
    np.testing.assert_allclose(masses, [3.475, 3.737, 0, 2.066, 0, 0.779, 0.496])
    np.testing.assert_allclose(np.rad2deg(r.lower), [0, 0, -85, 0, -85, -30, -50])
    np.testing.assert_allclose(np.rad2deg(r.upper), [140, 140, 75, 120, 85, 20, 60])
    np.testing.assert_allclose(r.gear_ratio, [120, 120, 100, 120, 100, 100, 100])
    # COM distances of Table 4.3 (|c| = |h| / m).
    params = r.inertial_parameters.reshape(7, 10)
    for i, c in enumerate([0.0984, 0.1959, 0, 0.163, 0, 0.121, 0.0622]):
        if params[i, 0] > 0:
            assert abs(np.linalg.norm(params[i, 1:4]) / params[i, 0] - c) < 1e-12


def _pam4_lagrangian_oracle(q, qd):
    """Kinetic and potential energy of document 001, eqs. (2)-(10), (19), (24)-(27).

    Written from the paper's quasi-coordinate formulation, independently of
    the rigid-body algorithms: body angular velocities from C1 (eq. 24) and
    D2 (eq. 27), I_i about A_i in the l_i frame, d_i the COM in l_i.
    """
    m1, m2 = tables.PAM4_M
    i1, i2 = tables.PAM4_I
    l1, l2 = tables.PAM4_L
    rad = tables.LINK_RADIUS

    def rz(a):
        return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])

    def ry(a):
        return np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])

    def rx(a):
        return np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])

    r_wn = np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]], dtype=float)  # N-frame in the world
    t1, t2, t3, t4 = q
    r1 = r_wn @ rz(t1) @ ry(t2) @ rx(t3)  # eq. (4), Z-Y-X Euler
    r2 = r1 @ ry(t4)
    c1 = np.array(
        [
            [-math.sin(t2), 0, 1],
            [math.cos(t2) * math.sin(t3), math.cos(t3), 0],
            [math.cos(t2) * math.cos(t3), -math.sin(t3), 0],
        ]
    )
    # eq. (17), (23): omega_1 = C1 [theta1_dot, theta2_dot, theta3_dot] (body frame);
    # column 1 is the Z rate seen in the body frame, (-s2, c2 s3, c2 c3).
    w1 = c1 @ np.array([qd[0], qd[1], qd[2]])
    w2 = ry(t4).T @ w1 + np.array([0, qd[3], 0])  # eq. (19) with Omega_2 = theta4_dot v2 (eq. 27)
    big_i1 = np.diag([m1 * rad**2 / 2, i1, i1])
    big_i2 = np.diag([m2 * rad**2 / 2, i2, i2])
    L1, d1, d2 = np.array([l1, 0, 0]), np.array([l1 / 2, 0, 0]), np.array([l2 / 2, 0, 0])
    v_a2 = r1 @ np.cross(w1, L1)
    kinetic = (
        0.5 * w1 @ big_i1 @ w1 + 0.5 * m2 * v_a2 @ v_a2 + m2 * v_a2 @ (r2 @ np.cross(w2, d2)) + 0.5 * w2 @ big_i2 @ w2
    )
    g = np.array([0, 0, -9.81])
    potential = -m1 * g @ (r1 @ d1) - m2 * g @ (r1 @ L1) - m2 * g @ (r2 @ d2)  # eq. (10)
    return kinetic, potential


def test_pam4_reproduces_document_001_energies():
    """M from T = ½ q̇ᵀMq̇ and G = ∂V/∂q of the paper's own formulation (eq. 28's M, G)."""
    r = ex.robots.pam4()
    rng = np.random.default_rng(11)
    for _ in range(30):
        q = rng.uniform(0, 1.2, 4)
        m = np.zeros((4, 4))
        e = np.eye(4)
        for i in range(4):
            for j in range(4):
                tij = _pam4_lagrangian_oracle(q, e[i] + e[j])[0]
                m[i, j] = tij - _pam4_lagrangian_oracle(q, e[i])[0] - _pam4_lagrangian_oracle(q, e[j])[0]
        np.testing.assert_allclose(r.mass_matrix(q), m, atol=1e-12)
        h = 1e-6
        g = [
            (_pam4_lagrangian_oracle(q + h * e[k], e[k])[1] - _pam4_lagrangian_oracle(q - h * e[k], e[k])[1]) / (2 * h)
            for k in range(4)
        ]
        np.testing.assert_allclose(r.gravity(q), g, atol=1e-7)
        qd = rng.uniform(-1, 1, 4)
        assert abs(0.5 * qd @ r.mass_matrix(q) @ qd - _pam4_lagrangian_oracle(q, qd)[0]) < 1e-12


def test_pam4_published_parameters_and_muscles():
    r = ex.robots.pam4()
    assert r.dof == 4 and r.joint_names == ["shoulder_aa", "shoulder_fe", "shoulder_ie", "elbow_fe"]
    np.testing.assert_allclose(r.inertial_parameters[0::10], [0, 0, 1.26, 0.63])
    # Ranges from 25 % contraction of l0 = 0.30 m over r = 0.06, 0.06, 0.06, 0.03 m.
    np.testing.assert_allclose(r.upper, [1.25, 1.25, 1.25, 2.5])
    muscles = ex.robots.pam4_muscles()
    assert [m.pulley_radius for m in muscles] == [0.06, 0.06, 0.06, 0.03]
    m = muscles[0]
    alpha, beta = 3 / math.tan(math.radians(25)) ** 2, 1 / math.sin(math.radians(25)) ** 2
    assert m.alpha == pytest.approx(alpha) and m.beta == pytest.approx(beta)
    # eq. (30): tau = r pi r0^2 [alpha (1 - r theta / l0)^2 - beta] u, u in bar.
    theta, u = 0.5, 4.0
    expected = 0.06 * math.pi * 0.01**2 * (alpha * (1 - 0.06 * theta / 0.3) ** 2 - beta) * u * 1e5
    assert m.torque(theta, u) == pytest.approx(expected, rel=1e-12)
    assert m.torque(theta, -1.0) == 0.0  # one-way: a muscle cannot push
    assert m.torque(theta, 100.0) == m.torque(theta, m.u_max)
    assert m.contraction(5.0) == 0.25
    printed = ex.PamMuscle(0.06, printed=True)
    assert (printed.alpha, printed.beta) == (480.0, 17.58)
    # The effort limit in the URDF is the largest torque a muscle gives.
    np.testing.assert_allclose(r.effort_limit, [mm.torque(0.0, mm.u_max) for mm in muscles], rtol=1e-12)


def test_nuaa7_joint_order_as_published():
    r = ex.robots.nuaa7()
    assert r.joint_names == [
        "shoulder_ie",
        "shoulder_aa",
        "shoulder_fe",
        "elbow_fe",
        "forearm_ps",
        "wrist_fe",
        "wrist_ur",
    ]
    # Adjusted for a 1.75 m wearer: shoulder-elbow and elbow-wrist distances.
    q = np.zeros(7)
    elbow, wrist = r.fk(q, "elbow_fe_link")[:3, 3], r.fk(q, "wrist_fe_link")[:3, 3]
    assert np.linalg.norm(elbow) == pytest.approx(tables.NUAA7_UPPER_ARM)
    assert np.linalg.norm(wrist - elbow) == pytest.approx(tables.NUAA7_FOREARM)
    assert 0.186 * 1.6 <= tables.NUAA7_UPPER_ARM <= 0.186 * 1.9


def test_every_model_has_positive_limits_and_sources_in_file():
    for name in ex.BUILTIN_ROBOTS:
        r = ex.robots.by_name(name)
        assert np.all(r.effort_limit > 0) and np.all(r.velocity_limit > 0)
        assert np.all(r.lower < r.upper)
        text = (MODELS / f"{name}.urdf").read_text()
        assert "document" in text and "ASSUMED" in text
