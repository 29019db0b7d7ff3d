"""Robots shared and sent, trials too long for memory, Ctrl-C in a compiled
trial, and files that are not model files (issue 15, items 7, 10, 11, 15,
17's "Already borrowed", 19, 20). The URDF/DH checks themselves are tested
against the core in crates/core/tests/model_errors.rs; here that they reach
Python and that the bindings add nothing worse."""

import copy
import os
import pickle
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest
from conftest import example_robot_urdf

import exorehab as ex
from exorehab import _core


def _states(robot, k=5, seed=0):
    rng = np.random.default_rng(seed)
    return [rng.uniform(-1, 1, (3, robot.dof)) for _ in range(k)]


def _same_numbers(a, b):
    for q, v, acc in _states(a):
        assert np.array_equal(a.mass_matrix(q), b.mass_matrix(q))
        assert np.array_equal(a.inverse_dynamics(q, v, acc), b.inverse_dynamics(q, v, acc))
        assert np.array_equal(a.fk(q), b.fk(q))


# --------------------------------------------------------------------------
# Pickling (item 20)
# --------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["ets_marse", "nuaa7", "pam4"])
def test_robot_pickles_and_deep_copies_bit_for_bit(name):
    r = ex.robots.by_name(name)
    for other in (pickle.loads(pickle.dumps(r)), copy.deepcopy(r), copy.copy(r), ex.Robot.from_bytes(r.to_bytes())):
        assert other is not r
        assert (other.name, other.joint_names, other.frame_names, other.end_effector) == (
            r.name,
            r.joint_names,
            r.frame_names,
            r.end_effector,
        )
        for attr in ("lower", "upper", "effort_limit", "gear_ratio", "armature", "inertial_parameters"):
            assert np.array_equal(getattr(other, attr), getattr(r, attr)), attr
        _same_numbers(r, other)


def test_dh_robot_pickles():
    rows = [{"a": 0.3, "alpha": 0.5 * i, "mass": 1.0, "effort": 20.0, "lower": -2, "upper": 2} for i in range(4)]
    r = ex.Robot.from_dh(rows, name="dh4")
    _same_numbers(r, pickle.loads(pickle.dumps(r)))


def test_corrupt_robot_bytes_are_a_clear_error():
    data = ex.robots.pam4().to_bytes()
    with pytest.raises(ex.ModelError, match="corrupt serialized model"):
        ex.Robot.from_bytes(data[:-7])
    with pytest.raises(ex.ModelError, match="not a serialized exorehab model"):
        ex.Robot.from_bytes(b"\x80\x04junk")


def test_pam_muscle_pickles():
    for m in _core.pam4_muscles():
        back = pickle.loads(pickle.dumps(m))
        assert (back.alpha, back.beta, back.u_max, back.pulley_radius) == (m.alpha, m.beta, m.u_max, m.pulley_radius)
        assert all(back.torque(th, 3.0) == m.torque(th, 3.0) for th in np.linspace(-1, 1, 9))
        assert copy.deepcopy(m).torque(0.3, 2.0) == m.torque(0.3, 2.0)


def _gravity_in_worker(robot, q):
    return robot.gravity(q)


def test_robot_goes_to_a_process_pool():
    r = ex.robots.ets_marse()
    q = np.linspace(-0.5, 0.5, r.dof)
    with ProcessPoolExecutor(max_workers=1) as pool:
        assert np.array_equal(pool.submit(_gravity_in_worker, r, q).result(), r.gravity(q))


# --------------------------------------------------------------------------
# Sharing a robot ("Already borrowed", item 17)
# --------------------------------------------------------------------------


class _UsesTheRobot:
    """A Python controller that calls the very robot `simulate` is running."""

    def __init__(self, robot):
        self.robot = robot
        self.calls = 0

    def step(self, t, q, qd, q_des, qd_des, qdd_des, extras):
        self.calls += 1
        self.robot.mass_matrix(q)  # the same Robot object simulate holds
        return self.robot.gravity(q) + 50.0 * (q_des - q) + 5.0 * (qd_des - qd)


def test_python_controller_may_call_the_robot_being_simulated():
    r = ex.robots.pam4()
    task = ex.tasks.Sinusoid(r, 0.05, 0.5, duration_s=0.5)
    c = _UsesTheRobot(r)
    trial = ex.simulate(r, c, task)
    assert c.calls == trial.t.size and np.all(np.isfinite(trial.q))


def test_threads_share_one_robot_and_get_the_single_thread_answers():
    r = ex.robots.ets_marse()
    states = _states(r, k=20, seed=3)
    expected = [(r.mass_matrix(q), r.inverse_dynamics(q, v, a), r.jacobian(q)) for q, v, a in states]
    errors = []

    def hammer():
        try:
            for _ in range(30):
                for (q, v, a), (m, tau, j) in zip(states, expected, strict=True):
                    assert np.array_equal(r.mass_matrix(q), m)
                    assert np.array_equal(r.inverse_dynamics(q, v, a), tau)
                    assert np.array_equal(r.jacobian(q), j)
        except Exception as e:  # reported below
            errors.append(e)

    task = ex.tasks.Sinusoid(r, {"elbow_fe": 0.3}, 0.5, duration_s=1.0)
    threads = [threading.Thread(target=hammer) for _ in range(3)]
    threads.append(threading.Thread(target=lambda: ex.simulate(r, ex.controllers.CTC(), task)))
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []


# --------------------------------------------------------------------------
# Long trials (item 7) and Ctrl-C (item 11)
# --------------------------------------------------------------------------


def test_a_log_too_large_is_refused_before_allocating_with_the_fix():
    r = ex.robots.ets_marse()
    with pytest.raises(ValueError, match="duration_s"):  # the 1e9 s: past the longest task
        ex.tasks.Sinusoid(r, {"elbow_fe": 0.3}, 0.5, duration_s=1e9)
    task = ex.tasks.Sinusoid(r, {"elbow_fe": 0.3}, 0.5, duration_s=ex.tasks.MAX_DURATION_S)  # a day at 2 kHz
    with pytest.raises(ValueError, match=r"argument 'duration'.*GiB.*record_every ≥ (\d+)") as e:
        ex.simulate(r, ex.controllers.CTC(), task)
    k = int(e.value.args[0].split("record_every ≥ ")[1].split(")")[0])
    assert k > 1


def test_record_every_keeps_every_kth_sample_of_the_full_trial():
    r = ex.robots.nuaa7()
    task = ex.tasks.Sinusoid(r, 0.05, 0.5, duration_s=2.0)
    full = ex.simulate(r, ex.controllers.CTC(), task, seed=4)
    for k in (1, 3, 7):
        part = ex.simulate(r, ex.controllers.CTC(), task, seed=4, record_every=k)
        assert part.record_every == k
        for name in ("t", "q", "q_meas", "tau", "command", "x"):
            assert np.array_equal(getattr(part, name), getattr(full, name)[::k]), (k, name)
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="record_every"):
            ex.simulate(r, ex.controllers.CTC(), task, record_every=bad)


_LONG_TRIAL = """
import sys, time
import exorehab as ex
r = ex.robots.ets_marse()
task = ex.tasks.Sinusoid(r, {"elbow_fe": 0.3}, 0.5, duration_s=3600)
print("ready", flush=True)
try:
    ex.simulate(r, ex.controllers.CTC(), task, record_every=1000)
except KeyboardInterrupt:
    print("interrupted", flush=True)
    sys.exit(0)
sys.exit(3)
"""


def test_ctrl_c_stops_a_long_compiled_trial_promptly():
    p = subprocess.Popen([sys.executable, "-c", _LONG_TRIAL], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "ready"
    time.sleep(1.0)  # inside the compiled loop by now
    sent = time.perf_counter()
    p.send_signal(signal.SIGINT)
    out, _ = p.communicate(timeout=30)
    took = time.perf_counter() - sent
    assert p.returncode == 0 and "interrupted" in out
    print(f"Ctrl-C to KeyboardInterrupt: {took * 1e3:.0f} ms")  # ~50 ms here; 10–18 s before the check


# --------------------------------------------------------------------------
# Files that are not model files (item 10); model checks reach Python (16)
# --------------------------------------------------------------------------


def test_devices_folders_and_fifos_are_refused_by_name(tmp_path):
    fifo = tmp_path / "model.urdf"
    os.mkfifo(fifo)
    for path in ("/dev/zero", str(tmp_path), str(fifo)):
        with pytest.raises(ex.ModelError, match="not a regular file") as e:
            ex.Robot.from_urdf(path)
        assert path in str(e.value)


def test_ur5_default_end_effector_is_its_tool_not_the_world_link():
    r = ex.Robot.from_urdf(example_robot_urdf("ur_description/urdf/ur5_robot.urdf"))
    assert r.end_effector == "tool0"
    assert np.linalg.norm(r.fk(np.zeros(r.dof))[:3, 3]) > 0.5


def test_kinetic_energy_overflow_raises_like_every_other_method():
    r = ex.robots.ets_marse()
    with pytest.raises(ValueError, match="kinetic_energy.*not finite"):
        r.kinetic_energy(np.zeros(r.dof), np.full(r.dof, 1e200))


def test_dh_table_over_the_joint_cap_is_refused_before_parsing_it_all():
    # 10,000 rows took 50 s and 9.6 GB; now refused at row 513 (time: exorehab perf models).
    with pytest.raises(ex.ModelError, match="more than 512 rows"):
        ex.Robot.from_dh([{"a": 0.1}] * 10_000)


def test_urdf_over_the_link_cap_is_refused():
    from exorehab.perf.models import urdf_text

    with pytest.raises(ex.ModelError, match="100001 links; at most 100000"):
        ex.Robot.from_urdf_string(urdf_text(100_001))


# --------------------------------------------------------------------------
# Cartesian tasks: unreachable with DLS (item 13), a path too long to store
# --------------------------------------------------------------------------


def test_dls_refuses_an_unreachable_waypoint_as_pinv_does():
    r = ex.robots.ets_marse()
    x0 = r.fk(ex.robots.home(r))[:3, 3]
    near = ex.tasks.CartesianWaypoints(r, [x0 + [0.1, 0, 0]], speed_m_s=0.1, ik="dls")  # reachable
    trial = ex.simulate(r, ex.controllers.CTC(), near)
    assert np.all(np.isfinite(trial.q))
    far = [x0 + [0.5, 0, 0]]  # 0.5 m further out: beyond the arm
    with pytest.raises(ex.Unreachable, match=r"DLS solution is 0\.\d+ m from the path"):
        ex.simulate(r, ex.controllers.CTC(), ex.tasks.CartesianWaypoints(r, far, speed_m_s=0.1, ik="dls"))
    with pytest.raises(ValueError, match="singularity"):
        ex.simulate(r, ex.controllers.CTC(), ex.tasks.CartesianWaypoints(r, far, speed_m_s=0.1, ik="pinv"))


def test_a_cartesian_path_too_long_to_store_is_refused_before_allocating():
    r = ex.robots.ets_marse()
    x0 = r.fk(ex.robots.home(r))[:3, 3]
    with pytest.raises(ValueError, match="the path would last"):  # past the longest task
        ex.tasks.CartesianWaypoints(r, [x0 + [0.05, 0, 0]], speed_m_s=1e-9)
    crawl = ex.tasks.CartesianWaypoints(r, [x0 + [0.05, 0, 0]], speed_m_s=3e-6)  # ~17 h: 40 GB at 2 kHz
    with pytest.raises(ValueError, match="Cartesian path lasts .* GiB stored"):
        ex.simulate(r, ex.controllers.CTC(), crawl)


def test_a_huge_disturbance_marks_the_trial_unstable():
    r = ex.robots.ets_marse()
    task = ex.tasks.Sinusoid(r, {"elbow_fe": 0.3}, 0.5, duration_s=2.0)
    calm = ex.simulate(r, ex.controllers.CTC(), task)
    assert not calm.unstable and calm.instability == ""
    # The plant by RK4 at 10 kHz, where the 1e9 N push leaves the state finite: what is tested is the
    # judgement of a finished but lost run (with the default plant the state overflows and simulate raises).
    push = {
        "plant_rate_hz": 10000.0,
        "plant_integrator": "rk4",
        "disturbances": [{"kind": "impulse", "time": 0.5, "duration": 0.3, "wrench": [1e9, 0, 0, 0, 0, 0]}],
    }
    hit = ex.simulate(r, ex.controllers.CTC(), task, scenario=push)
    assert hit.unstable and "rad" in hit.instability
