"""MuJoCo as a second independent oracle beside Pinocchio: each robot's
exported MJCF (``Robot.to_mjcf``), compiled by MuJoCo, has our mass matrix
and bias forces at random states to 1e-9 relative; the exported URDF reads
back as the same model; bad arguments are refused."""

import mujoco
import numpy as np
import pytest

import exorehab as ex

ROBOTS = list(ex.BUILTIN_ROBOTS)


def _states(robot, count, seed):
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(robot.lower), np.asarray(robot.upper)
    for _ in range(count):
        yield lo + rng.random(robot.dof) * (hi - lo), rng.normal(0.0, 1.0, robot.dof)


@pytest.mark.parametrize("name", ROBOTS)
def test_mujoco_computes_our_mass_matrix_and_bias_forces(name):
    robot = ex.robots.by_name(name)
    m = mujoco.MjModel.from_xml_string(robot.to_mjcf())
    d = mujoco.MjData(m)
    assert m.nv == robot.dof and [m.joint(i).name for i in range(m.njnt)] == robot.joint_names
    full = np.zeros((m.nv, m.nv))
    for q, qd in _states(robot, 25, seed=7):
        d.qpos[:], d.qvel[:] = q, qd
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, full)  # MuJoCo 4: (model, data, dst)
        ours_m, ours_b = robot.mass_matrix(q), robot.nonlinear_effects(q, qd)
        assert np.abs(full - ours_m).max() <= 1e-9 * np.abs(ours_m).max()
        assert np.abs(d.qfrc_bias - ours_b).max() <= 1e-9 * max(np.abs(ours_b).max(), 1e-3)
    # The frames are sites where our forward kinematics puts them.
    q, _ = next(_states(robot, 1, seed=1))
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    pose = robot.fk(q)
    site = d.site(robot.end_effector)
    assert np.allclose(site.xpos, pose[:3, 3], atol=1e-12)
    assert np.allclose(site.xmat.reshape(3, 3), pose[:3, :3], atol=1e-12)


@pytest.mark.parametrize("name", ROBOTS)
def test_the_exported_urdf_reads_back_as_the_same_robot(name):
    robot = ex.robots.by_name(name)
    back = ex.Robot.from_urdf_string(robot.to_urdf())
    assert back.joint_names == robot.joint_names and back.end_effector == robot.end_effector
    for attr in ("lower", "upper", "effort_limit", "armature", "coulomb", "viscous", "gear_ratio"):
        assert np.array_equal(getattr(back, attr), getattr(robot, attr)), attr
    for q, qd in _states(robot, 5, seed=3):
        assert np.allclose(back.mass_matrix(q), robot.mass_matrix(q), rtol=0, atol=1e-12)
        assert np.allclose(back.nonlinear_effects(q, qd), robot.nonlinear_effects(q, qd), rtol=0, atol=1e-12)


def test_a_dh_robot_exports_too_and_bad_timesteps_are_refused():
    inertia = [[0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.005]]
    limits = {"lower": -2.0, "upper": 2.0, "effort": 20.0, "velocity": 3.0, "armature": 0.01, "viscous": 0.1}
    rows = [
        {"joint": "j1", "link": "l1", "a": 0.0, "alpha": 0.0, "d": 0.1, "mass": 1.0, "com": [0.0, 0.0, 0.05],
         "inertia": inertia, **limits},
        {"joint": "j2", "link": "l2", "a": 0.3, "alpha": 1.5707963267948966, "d": 0.0, "mass": 0.5,
         "com": [0.1, 0.0, 0.0], "inertia": inertia, **limits},
    ]  # fmt: skip
    robot = ex.Robot.from_dh(rows)
    m = mujoco.MjModel.from_xml_string(robot.to_mjcf(timestep=0.001))
    assert m.nv == 2 and m.opt.timestep == 0.001
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = [0.4, -0.7], [1.0, 0.5]
    mujoco.mj_forward(m, d)
    assert np.allclose(d.qfrc_bias, robot.nonlinear_effects(d.qpos, d.qvel), rtol=1e-9, atol=1e-12)
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="timestep"):
            robot.to_mjcf(timestep=bad)


@pytest.mark.parametrize("name", ROBOTS)
def test_the_exported_urdf_draws_a_cylinder_along_each_segment(name):
    """Each link's <visual> (and <collision>) cylinder spans its origin to the next joint's
    origin (or, at the hand, the handle): RViz, Foxglove and urdf-loader draw the arm from them."""
    import xml.etree.ElementTree as ET

    robot = ex.robots.by_name(name)
    root = ET.fromstring(robot.to_urdf())
    joints = {j.get("name"): j for j in root.findall("joint")}
    children_of = {}
    for j in joints.values():
        o = j.find("origin")
        children_of.setdefault(j.find("parent").get("link"), []).append(np.array(o.get("xyz").split(), float))
    drawn = 0
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for v in link.findall(tag):
                xyz = np.array(v.find("origin").get("xyz").split(), float)
                r, p, y = (float(a) for a in v.find("origin").get("rpy").split())
                rz = np.array([np.cos(y) * np.sin(p) * np.cos(r) + np.sin(y) * np.sin(r),
                               np.sin(y) * np.sin(p) * np.cos(r) - np.cos(y) * np.sin(r),
                               np.cos(p) * np.cos(r)])  # fmt: skip
                length = float(v.find("geometry/cylinder").get("length"))
                end = 2 * xyz
                assert np.isclose(np.linalg.norm(end), length, atol=1e-12)
                assert np.allclose(rz * length, end, atol=1e-9), (link.get("name"), rz, end)
                assert any(np.allclose(end, c, atol=1e-12) for c in children_of[link.get("name")])
                drawn += tag == "visual"
    assert drawn >= 2  # PAM-4: three coincident shoulder axes, then the upper arm and the forearm
