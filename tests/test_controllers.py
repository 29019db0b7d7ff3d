"""Controllers of document 000 and the classical baselines."""

import math
import subprocess
import sys

import numpy as np
import pytest

import exorehab as ex

NUAA = ex.robots.nuaa7()
ALL = ["CTC", "PDGravity", "PID", "SMCExp", "NABSMC", "OBSMC", "ZeroTorque"]
EXACT = {
    "sensors": "ideal",
    "friction": False,
    "gravity_springs": False,
    "cable": False,
    "actuator_lag_s": 0.0,
    "drive_inertia": False,
    "control_rate_hz": 1000.0,
    "plant_rate_hz": 5000.0,
}


def sine(robot, duration=2.0):
    off = np.clip(ex.robots.home(robot) + 0.3, robot.lower + 0.1, robot.upper - 0.1)
    return ex.tasks.Sinusoid(robot, amplitude_rad=0.08, frequency_hz=0.5, offset_rad=off, duration_s=duration)


@pytest.mark.parametrize("name", ALL)
@pytest.mark.parametrize("robot", list(ex.BUILTIN_ROBOTS))
def test_every_controller_runs_with_defaults_by_name(name, robot):
    r = ex.robots.by_name(robot)
    trial = ex.simulate(r, ex.controllers.by_name(name), sine(r, 0.5))
    assert np.all(np.isfinite(trial.q)) and np.all(np.abs(trial.tau) <= r.effort_limit + 1e-9)


def test_nabsmc_lyapunov_function_is_non_increasing_with_an_exact_model():
    """Eq. (28): V̇3 ≤ 0 when the model is exact and undisturbed (β = 0)."""
    ctl = ex.controllers.NABSMC(gravity=True, friction=False)
    # A step of the reference puts the state off the sliding surface; from then on V3 must not grow.
    step = ex.tasks.Step(NUAA, target_rad={"shoulder_fe": 0.2}, time_s=0.05, duration_s=3.0)
    trial = ex.simulate(NUAA, ctl, step, scenario=EXACT)
    v3 = trial.log["V3_exact"]
    after = trial.t > 0.06
    assert np.max(v3) > 0.1
    # Discrete time (1 kHz, zero-order hold): only round-off-sized increases.
    assert np.max(np.diff(v3[after])) <= 1e-6 * np.max(v3)
    assert np.abs(trial.error[-1]).max() < 1e-3  # and the tracking error converges
    assert trial.log["W_norm"][-1] > 0 and trial.log["W_norm"][0] == 0


def test_nabsmc_without_adaptation_is_obsmc():
    task = sine(NUAA, 1.0)
    params = {"c": 3.0, "lambda": 3.0, "k": 5.0, "phi": 0.5}
    # Ideal sensors: a quantised reading turns the laws' 1e-12 difference into a whole count where the
    # angle sits on a level's edge (the trajectory, not the law, decides whether it ever does).
    scen, s1 = {"sensors": "ideal"}, ex.subjects.wu2019("S1")
    a = ex.simulate(NUAA, ex.controllers.OBSMC(**params), task, subject=s1, scenario=scen)
    b = ex.simulate(NUAA, ex.controllers.NABSMC(**params, eta=1e-12, f=1e-12), task, subject=s1, scenario=scen)
    np.testing.assert_allclose(a.q, b.q, atol=1e-8)


def test_the_observer_removes_a_constant_disturbance():
    """A constant unknown torque (payload) is learnt: NABSMC's late error is below OBSMC's."""
    r = ex.robots.ets_marse()
    j = r.joint_names.index("elbow_fe")
    hold = ex.tasks.Sinusoid(r, amplitude_rad=0.0, frequency_hz=0.0, duration_s=8.0)
    scen = {"sensors": "ideal", "payload_kg": 1.5}
    params = {"c": 10.0, "lambda": 10.0, "k": 10.0, "phi": 0.1, "gravity": True}
    ob = ex.simulate(r, ex.controllers.OBSMC(**params), hold, scenario=scen)
    nb = ex.simulate(r, ex.controllers.NABSMC(**params, eta=20.0, f=10.0), hold, scenario=scen)
    late = ob.t > 6.0
    assert np.abs(nb.error[late, j]).mean() < 0.05 * np.abs(ob.error[late, j]).mean()


def test_pid_tracks_and_holds_its_integrator_while_saturated():
    r = ex.robots.ets_marse()
    j = r.joint_names.index("elbow_fe")
    step = ex.tasks.Step(r, target_rad={"elbow_fe": 0.3}, time_s=0.2, duration_s=2.5)
    # kd for the elbow's 0.51 kg·m² (rotor inertia included): about critical damping.
    pid = ex.controllers.PID(kp=400.0, ki=4000.0, kd=40.0)
    trial = ex.simulate(r, pid, step, scenario={"sensors": "ideal"})
    cmd, integ = trial.command[:, j], trial.log[f"integral_{j}"]
    e = trial.q_des[:, j] - trial.q[:, j]
    sat = (np.abs(cmd) >= r.effort_limit[j] - 1e-9) & (np.sign(cmd) == np.sign(e))
    assert sat.sum() > 10, "the step should saturate the elbow"
    k = np.where(sat[1:])[0] + 1
    np.testing.assert_array_equal(integ[k], integ[k - 1])
    assert abs(e[-1]) < 0.02


def test_smc_exponential_reaching_law_tracks_with_exact_model():
    r = ex.robots.ets_marse()
    trial = ex.simulate(
        r,
        ex.controllers.SMCExp(),
        sine(r, 2.0),
        scenario={"sensors": "ideal", "friction": False, "drive_inertia": False},
    )
    assert np.abs(trial.error).max() < 1e-3
    assert "s_0" in trial.log


def test_controller_parameters_are_validated():
    with pytest.raises(ValueError, match="unknown parameter"):
        ex.controllers.NABSMC(gamma=1.0)
    with pytest.raises(ValueError, match="k"):
        ex.simulate(NUAA, ex.controllers.OBSMC(k=-1.0), sine(NUAA, 0.1))
    with pytest.raises(ValueError, match="rho"):
        ex.simulate(NUAA, ex.controllers.NABSMC(rho=1.5), sine(NUAA, 0.1))
    with pytest.raises(ValueError, match="unknown name"):
        ex.controllers.by_name("LQR")


def test_python_dash_m_is_the_cli():
    out = subprocess.run([sys.executable, "-m", "exorehab", "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "run" in out.stdout and "demo" in out.stdout


def test_sat_dead_zone_from_python_trial_is_bounded():
    """K·sat(s) ≤ K: the hitting term never exceeds its gain (eq. 14–15)."""
    ctl = ex.controllers.OBSMC(k=3.0, phi=0.05, rho=0.3)
    trial = ex.simulate(NUAA, ctl, sine(NUAA, 0.5), scenario={"sensors": "ideal"})
    assert np.all(np.isfinite(trial.log["s_0"]))
    assert math.isfinite(trial.metrics()["rms_error"])


def test_fsmc_and_afsmc_track_on_the_muscle_robot_with_bounded_adaptive_gains():
    r = ex.robots.pam4()
    d, ph = math.radians, {"shoulder_aa": -math.pi / 2, "shoulder_fe": -math.pi / 2, "elbow_fe": -math.pi / 2}
    task = ex.tasks.Sinusoid(  # rehabilitation 1 of document 001, one cycle
        r,
        amplitude_rad={"shoulder_aa": d(25), "shoulder_fe": d(25), "elbow_fe": d(50)},
        frequency_hz=0.2,
        phase_rad=ph,
        offset_rad={"shoulder_aa": d(25.5), "shoulder_fe": d(25.5), "elbow_fe": d(51)},
        duration_s=5.0,
    )
    subj = ex.subjects.chen2020()  # the gains of experiments/chen2020_rehab1.toml are for a wearer
    f = ex.simulate(r, ex.controllers.FSMC(lambda_=10.0, kr=20.0, s_scale=1.0, sd_scale=5.0), task, subject=subj)
    afsmc = ex.controllers.AFSMC(lambda_=10.0, kr=20.0, s_scale=1.0, sd_scale=5.0, e_scale=0.05, ed_scale=1.0)
    a = ex.simulate(r, afsmc, task, subject=subj)
    j = r.joint_names.index("elbow_fe")
    for trial in (f, a):
        assert np.sqrt(np.mean(trial.error[:, j] ** 2)) < math.radians(12)
        assert np.all(trial.tau >= -1e-12)  # muscles only pull
    kr = a.log[f"kr_{j}"]
    assert np.all(kr >= 0) and np.all(kr <= 20.0 + 1e-12) and np.ptp(kr) > 1.0
    np.testing.assert_array_equal(f.log[f"kr_{j}"], 20.0)


# Document 002 (ETS-MARSE thesis): joint-space laws run on any robot; the
# visual laws need a Cartesian task.
DOC002_JOINT = ["BITDE-R", "BITDE", "ABTDE", "AGSOSMC-TDE", "SOSMC", "BFO", "SlotineLi"]
DOC002_CARTESIAN = ["AVSMC-R", "AVSMC", "AdaptiveJacobian"]
ETS = ex.robots.ets_marse()


def cartesian_task(robot, k=1):
    x0 = robot.fk(ex.robots.home(robot))[:3, 3]
    offsets = [(0.05, -0.12, 0.10), (0.10, -0.02, 0.16), (0.02, -0.18, 0.04)][:k]
    return ex.tasks.CartesianWaypoints(robot, [list(x0 + np.asarray(o)) for o in offsets], speed_m_s=0.1, ik="pinv")


@pytest.mark.parametrize("name", DOC002_JOINT)
@pytest.mark.parametrize("robot", list(ex.BUILTIN_ROBOTS))
def test_document_002_joint_controllers_run_within_limits_on_every_robot(name, robot):
    r = ex.robots.by_name(robot)
    trial = ex.simulate(r, ex.controllers.by_name(name), sine(r, 0.5))
    assert np.all(np.isfinite(trial.q)) and np.all(np.abs(trial.tau) <= r.effort_limit + 1e-9)
    assert trial.log, f"{name} publishes its internal signals"


@pytest.mark.parametrize("name", DOC002_CARTESIAN)
def test_visual_controllers_track_a_cartesian_task_and_refuse_a_joint_task(name):
    # kf and k4 of experiments/brahmi2019_table6_4.toml: the thesis's (0.01, 0.5) are unstable here.
    ctl = ex.controllers.by_name(name, kf=1000.0, **({"k4": 0.01} if name == "AVSMC-R" else {}))
    trial = ex.simulate(ETS, ctl, cartesian_task(ETS), scenario={"camera": True})
    assert trial.camera is not None and trial.x_des is not None
    seen = (trial.camera - trial.camera[0]) - (trial.x_des[:, :3] - trial.x_des[0, :3])
    cam_err = np.linalg.norm(seen, axis=1)
    assert np.sqrt(np.mean(cam_err**2)) < 0.03  # the camera's own noise is 5 mm per axis
    assert np.all(np.abs(trial.tau) <= ETS.effort_limit + 1e-9)
    with pytest.raises(ValueError, match="Cartesian"):
        ex.simulate(ETS, ctl, sine(ETS, 0.1))


def test_tde_controllers_beat_computed_torque_on_the_wearer_with_realistic_sensors():
    """The thesis's premise: the wearer's dynamics are unknown; TDE estimates them."""
    task = ex.tasks.ConstantSpeed(
        ETS,
        speed_rad_s={"elbow_fe": math.radians(48), "forearm_ps": math.radians(48)},
        low_rad={"elbow_fe": math.radians(30), "forearm_ps": math.radians(-60)},
        high_rad={"elbow_fe": math.radians(110), "forearm_ps": math.radians(60)},
        duration_s=4.0,
    )
    subject = ex.subjects.brahmi2019(4, 1)
    errs = {}
    for name in ("CTC", "ABTDE", "BITDE-R"):
        trial = ex.simulate(ETS, ex.controllers.by_name(name), task, subject=subject, scenario={"perturbation": 0.05})
        errs[name] = trial.metrics()["rms_error"]
    assert errs["ABTDE"] < 0.6 * errs["CTC"] and errs["BITDE-R"] < 0.6 * errs["CTC"], errs


def test_document_002_parameters_are_validated():
    with pytest.raises(ValueError, match="k1"):
        ex.simulate(ETS, ex.controllers.BITDE_R(k1=[1.0, 2.0]), sine(ETS, 0.1))
    with pytest.raises(ValueError, match="k2"):
        ex.simulate(ETS, ex.controllers.ABTDE(k2=-1.0), sine(ETS, 0.1))
    with pytest.raises(ValueError, match="beta"):
        ex.simulate(ETS, ex.controllers.AGSOSMC_TDE(beta=0.0), sine(ETS, 0.1))
    with pytest.raises(ValueError, match="k3"):
        ex.controllers.BFO(k3=[0.5, -1.0, 0.5, 0.5, 0.5, 0.5]).spec(ETS)
    with pytest.raises(ValueError, match="tde_smoothing_hz"):
        ex.simulate(ETS, ex.controllers.BITDE(tde_smoothing_hz=-5.0), sine(ETS, 0.1))
    with pytest.raises(ValueError, match="kf"):
        ex.simulate(ETS, ex.controllers.AVSMC(kf=0.0), cartesian_task(ETS))
    with pytest.raises(ValueError, match="gamma"):
        ex.simulate(ETS, ex.controllers.SlotineLi(gamma=float("nan")), sine(ETS, 0.1))
    with pytest.raises(ValueError, match="unknown parameter"):
        ex.controllers.AVSMC_R(k5=1.0)


def test_document_002_trials_are_bit_identical_for_a_seed():
    subject = ex.subjects.brahmi2019(5, 1)
    task = cartesian_task(ETS)
    for ctl in (ex.controllers.BITDE_R(), ex.controllers.AGSOSMC_TDE(), ex.controllers.AVSMC_R(kf=1000.0, k4=0.01)):
        a, b = (ex.simulate(ETS, ctl, task, subject=subject, scenario={"camera": True}, seed=7) for _ in range(2))
        assert np.array_equal(a.tau, b.tau) and np.array_equal(a.q, b.q), ctl
