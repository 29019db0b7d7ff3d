"""Agreement with Pinocchio (the independent oracle) on the three robots of
the documents, a branched test tree and two third-party URDFs, over 100 random
states each: FK, J, J̇, J̇q̇, M, C, G, nonlinear effects, RNEA with and without an
external wrench, forward dynamics and the torque regressor, to 1e-9 relative
to each quantity's scale."""

import numpy as np
import pinocchio as pin
import pytest
from conftest import MODELS, TREE_URDF, example_robot_urdf

import exorehab as ex

STATES = 100
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

CASES = {
    "ets_marse": lambda: MODELS / "ets_marse.urdf",
    "nuaa7": lambda: MODELS / "nuaa7.urdf",
    "pam4": lambda: MODELS / "pam4.urdf",
    "tree": lambda: TREE_URDF,
    "ur5": lambda: example_robot_urdf("ur_description/urdf/ur5_robot.urdf"),
    "talos_left_arm": lambda: example_robot_urdf("talos_data/robots/talos_left_arm.urdf"),
}


def close(ours, theirs, what, tol=1e-9):
    ours, theirs = np.asarray(ours), np.asarray(theirs)
    assert ours.shape == theirs.shape, what
    scale = max(1.0, float(np.max(np.abs(theirs))))
    err = float(np.max(np.abs(ours - theirs)))
    assert err <= tol * scale, f"{what}: max error {err:.3e} (scale {scale:.3e})"


class Pair:
    """Our robot and Pinocchio's model of the same URDF, with q mapped."""

    def __init__(self, path):
        self.ours = ex.Robot.from_urdf(path)
        self.model = pin.buildModelFromUrdf(str(path))
        self.data = self.model.createData()
        assert list(self.model.names)[1:] == self.ours.joint_names
        self.model.armature = self.ours.armature

    def pin_q(self, q):
        """Continuous joints are (cos, sin) in Pinocchio."""
        out = np.zeros(self.model.nq)
        for k, j in enumerate(self.model.joints[1:]):
            if j.nq == 2:
                out[j.idx_q : j.idx_q + 2] = np.cos(q[k]), np.sin(q[k])
            else:
                out[j.idx_q] = q[k]
        return out

    def frame(self, name):
        return self.model.getFrameId(name, pin.BODY)

    def local_force(self, frame_name, wrench, q):
        """Our wrench ([f; τ] at the frame origin, world axes) as Pinocchio's per-joint fext."""
        fid = self.frame(frame_name)
        pin.framesForwardKinematics(self.model, self.data, q)
        p = self.data.oMf[fid].translation
        f, t = wrench[:3], wrench[3:]
        at_origin = pin.Force(f, t + np.cross(p, f))
        joint = self.model.frames[fid].parentJoint
        fext = [pin.Force.Zero() for _ in range(self.model.njoints)]
        fext[joint] = self.data.oMi[joint].actInv(at_origin)
        return fext


@pytest.fixture(params=sorted(CASES), scope="module")
def pair(request):
    return Pair(CASES[request.param]())


def states(pair, seed):
    rng = np.random.default_rng(seed)
    n = pair.ours.dof
    for _ in range(STATES):
        lo = np.where(np.isfinite(pair.ours.lower), pair.ours.lower, -np.pi)
        hi = np.where(np.isfinite(pair.ours.upper), pair.ours.upper, np.pi)
        yield rng.uniform(lo, hi), rng.uniform(-2, 2, n), rng.uniform(-5, 5, n), rng.uniform(-20, 20, 6)


def test_inertial_parameters_match(pair):
    theirs = np.concatenate([pair.model.inertias[i].toDynamicParameters() for i in range(1, pair.model.njoints)])
    close(pair.ours.inertial_parameters, theirs, "inertial parameters", 1e-12)


def test_kinematics(pair):
    ours, model, data = pair.ours, pair.model, pair.data
    frames = [ours.end_effector, ours.frame_names[len(ours.frame_names) // 2]]
    for q, qd, _, _ in states(pair, 1):
        pq = pair.pin_q(q)
        pin.forwardKinematics(model, data, pq, qd, np.zeros(model.nv))
        pin.updateFramePlacements(model, data)
        pin.computeJointJacobians(model, data, pq)
        pin.computeJointJacobiansTimeVariation(model, data, pq, qd)
        for name in frames:
            fid = pair.frame(name)
            close(ours.fk(q, name), data.oMf[fid].homogeneous, f"fk {name}")
            close(ours.jacobian(q, name), pin.getFrameJacobian(model, data, fid, LWA), f"J {name}")
            close(
                ours.jacobian_dot(q, qd, name), pin.getFrameJacobianTimeVariation(model, data, fid, LWA), f"dJ {name}"
            )
            acc = pin.getFrameClassicalAcceleration(model, data, fid, LWA).vector
            close(ours.jdot_qdot(q, qd, name), acc, f"dJ qd {name}")


def test_dynamics(pair):
    ours, model, data = pair.ours, pair.model, pair.data
    for q, qd, qdd, w in states(pair, 2):
        pq = pair.pin_q(q)
        m = pin.crba(model, data, pq)
        m = np.triu(m) + np.triu(m, 1).T
        close(ours.mass_matrix(q), m, "M")
        close(ours.coriolis_matrix(q, qd), pin.computeCoriolisMatrix(model, data, pq, qd), "C")
        close(ours.gravity(q), pin.computeGeneralizedGravity(model, data, pq), "G")
        close(ours.nonlinear_effects(q, qd), pin.nonLinearEffects(model, data, pq, qd), "nle")
        close(ours.inverse_dynamics(q, qd, qdd), pin.rnea(model, data, pq, qd, qdd), "rnea")
        tau = pin.rnea(model, data, pq, qd, qdd)
        close(ours.forward_dynamics(q, qd, tau), pin.aba(model, data, pq, qd, tau), "aba")
        fext = pair.local_force(ours.end_effector, w, pq)
        close(ours.inverse_dynamics(q, qd, qdd, wrench=w), pin.rnea(model, data, pq, qd, qdd, fext), "rnea fext")
        close(ours.forward_dynamics(q, qd, tau, wrench=w), pin.aba(model, data, pq, qd, tau, fext), "aba fext")


def test_regressor(pair):
    ours, model, data = pair.ours, pair.model, pair.data
    for q, qd, qdd, _ in states(pair, 3):
        pq = pair.pin_q(q)
        theirs = pin.computeJointTorqueRegressor(model, data, pq, qd, qdd)
        close(ours.regressor(q, qd, qdd), theirs, "regressor")
