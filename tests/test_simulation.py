"""The human-in-the-loop simulation: energy, subjects, sensors, determinism,
CTC precision, torque limits, Python controllers, tasks, scenarios."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import exorehab as ex
from exorehab import _core

ETS = ex.robots.ets_marse()
IDEAL = {"sensors": "ideal", "friction": False, "actuator_lag_s": 0.0, "drive_inertia": False}


def sine(robot, duration=2.0, **amp):
    amp = amp or {"shoulder_ie": 0.3, "elbow_fe": 0.4}
    return ex.tasks.Sinusoid(robot, amplitude_rad=amp, frequency_hz=0.5, duration_s=duration)


def test_free_motion_conserves_energy():
    """No friction, stops, springs or actuator: E = T + V is constant up to the
    RK4 truncation error (documented bound: 1e-6 relative over 3 s at 10 kHz)."""
    for name in ex.BUILTIN_ROBOTS:
        r = ex.robots.by_name(name)
        scen = {
            "sensors": "ideal",
            "friction": False,
            "end_stops": False,
            "gravity_springs": False,
            "cable": False,
            "control_rate_hz": 1000.0,
            "plant_rate_hz": 10000.0,
            "plant_integrator": "rk4",  # the bound is RK4's (the midpoint rule's order: below)
        }
        lo, hi = r.lower, r.upper
        mid = np.clip(ex.robots.home(r) + 0.1, lo, hi)
        task = ex.tasks.Sinusoid(r, amplitude_rad=0.05, frequency_hz=0.5, offset_rad=mid, duration_s=3.0)
        trial = ex.simulate(r, ex.controllers.ZeroTorque(), task, scenario=scen)
        truth = ex.plant_model(r, None, scen)
        energy = np.array(
            [truth.kinetic_energy(q, qd) + truth.potential_energy(q) for q, qd in zip(trial.q, trial.qd, strict=True)]
        )
        swing = np.ptp([truth.potential_energy(q) for q in trial.q])
        assert swing > 0.01, f"{name}: the robot should move under gravity"
        drift = np.max(np.abs(energy - energy[0])) / max(swing, 1e-9)
        assert drift < 1e-6, f"{name}: energy drift {drift:.2e} of the potential-energy swing"


@pytest.mark.parametrize(
    ("integrator", "order", "rate"),
    [("rk4", 4, 50.0), ("rk3", 3, 200.0), ("midpoint", 2, 500.0), ("semi_implicit_euler", 1, 2000.0)],
)
def test_each_plant_scheme_converges_at_its_order(integrator, order, rate):
    """Free motion under gravity (no friction, stops or actuator lag, ideal
    sensors): halving the plant step divides the error of q at the end, against
    RK4 at 100 kHz, by 2^order (the scheme's order, analytic)."""
    scen = {**IDEAL, "end_stops": False, "control_rate_hz": rate}
    mid = np.clip(ex.robots.home(ETS) + 0.4, ETS.lower, ETS.upper)
    task = ex.tasks.Sinusoid(ETS, amplitude_rad=0.0, frequency_hz=0.0, offset_rad=mid, duration_s=0.6)

    def end(rate, scheme):
        plant = {"plant_rate_hz": rate, "plant_integrator": scheme}
        return ex.simulate(ETS, ex.controllers.ZeroTorque(), task, scenario={**scen, **plant}).q[-1]

    exact = end(100000.0, "rk4")
    err = [np.max(np.abs(end(k * rate, integrator) - exact)) for k in (1, 2, 4)]
    assert err[0] > 1e-9, "the motion must be resolved above round-off"
    for coarse, fine in zip(err, err[1:], strict=False):
        assert 0.7 * 2**order < coarse / fine < 1.4 * 2**order, (integrator, err)


def test_the_plant_scheme_and_friction_smoothing_are_validated_and_applied():
    with pytest.raises(ValueError, match="plant_integrator"):
        ex.Scenario(plant_integrator="euler")
    with pytest.raises(ValueError, match="friction_time_constant_s"):
        ex.Scenario.load({"plant": {"friction_time_constant_s": 0.0}})
    defaults = ex._core.robot_defaults(ETS)
    assert defaults["plant_integrator"] in ex._core.plant_integrators() and defaults["friction_time_constant_s"] > 0
    task = sine(ETS, 0.3)
    base = ex.simulate(ETS, ex.controllers.PID(), task)
    same = ex.simulate(ETS, ex.controllers.PID(), task, scenario={"plant_integrator": defaults["plant_integrator"]})
    assert np.array_equal(base.q, same.q)  # None is the robot's scheme
    tau_f = defaults["friction_time_constant_s"]
    smoother = ex.simulate(ETS, ex.controllers.PID(), task, scenario={"plant": {"friction_time_constant_s": 5 * tau_f}})
    assert not np.array_equal(base.q, smoother.q)


def _segment_gravity(robot, subject, q):
    """G of the subject's segments alone, from de Leva's table and the
    documented attachment (independent of the core's human module)."""
    sex = subject.sex
    table = {  # mass fraction, COM fraction (human-arm.md)
        "M": [(0.0271, 0.5772), (0.0162, 0.4574), (0.0061, 0.7900)],
        "F": [(0.0255, 0.5754), (0.0138, 0.4559), (0.0056, 0.7474)],
    }[sex]
    att = [("link3", [0, 0, -0.25], [0, 0, 1]), ("link5", [0, 0, -0.267], [0, 0, 1]), ("link7", [0, 0, 0], [1, 0, 0])]

    def potential(qq):
        e = 0.0
        for (mf, cf), (link, prox, axis), length in zip(table, att, subject.lengths, strict=True):
            x = robot.fk(qq, link)
            p = x[:3, :3] @ (np.array(prox) + cf * length * np.array(axis)) + x[:3, 3]
            e += mf * subject.mass_kg * 9.81 * p[2]
        return e

    h = 1e-6
    return np.array([(potential(q + h * e) - potential(q - h * e)) / (2 * h) for e in np.eye(robot.dof)])


def test_subject_segments_change_gravity_as_the_table_predicts():
    s = ex.subjects.wu2019("S1")
    truth = ex.plant_model(ETS, s)
    rng = np.random.default_rng(5)
    for _ in range(10):
        q = rng.uniform(ETS.lower, ETS.upper)
        np.testing.assert_allclose(truth.gravity(q) - ETS.gravity(q), _segment_gravity(ETS, s, q), atol=1e-6)
    masses = truth.inertial_parameters[0::10] - ETS.inertial_parameters[0::10]
    assert masses.sum() == pytest.approx((0.0271 + 0.0162 + 0.0061) * 63.0)


def test_perturbation_and_payload_change_the_plant_only():
    s = ex.Scenario(perturbation=0.2, payload_kg=1.5)
    a = ex.plant_model(ETS, None, s, seed=1)
    b = ex.plant_model(ETS, None, s, seed=1)
    c = ex.plant_model(ETS, None, s, seed=2)
    np.testing.assert_array_equal(a.inertial_parameters, b.inertial_parameters)
    assert not np.array_equal(a.inertial_parameters, c.inertial_parameters)
    ratio = a.inertial_parameters[0:10:1][0] / ETS.inertial_parameters[0]
    assert 0.8 <= ratio <= 1.2
    total = a.inertial_parameters[0::10].sum() - ETS.inertial_parameters[0::10].sum()
    assert abs(total - 1.5) < 0.2 * ETS.inertial_parameters[0::10].sum() + 1e-9


def test_same_seed_is_bit_identical_and_seeds_differ():
    r = ex.robots.nuaa7()
    task = ex.tasks.Sinusoid(
        r, amplitude_rad={"shoulder_fe": 0.4, "shoulder_ie": 0.3}, frequency_hz=0.5, duration_s=3.0
    )
    subj = ex.subjects.wu2019("S2")
    scen = {"perturbation": 0.1}
    a = ex.simulate(r, ex.controllers.PDGravity(), task, subject=subj, scenario=scen, seed=3)
    b = ex.simulate(r, ex.controllers.PDGravity(), task, subject=subj, scenario=scen, seed=3)
    c = ex.simulate(r, ex.controllers.PDGravity(), task, subject=subj, scenario=scen, seed=4)
    for name in ("q", "qd", "q_meas", "qd_meas", "tau", "command", "x"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert not np.array_equal(a.q_meas, c.q_meas)


def test_ctc_with_exact_model_and_ideal_sensors_tracks_to_numerical_precision():
    # RK4 at the control rate: with the plant integrated to fourth order the only error source left is
    # the zero-order hold of the command. (The default, semi-implicit Euler at 4 kHz, adds its
    # first-order truncation: 2e-5 rad here.)
    accurate = {**IDEAL, "plant_rate_hz": 2000.0, "plant_integrator": "rk4"}
    trial = ex.simulate(ETS, ex.controllers.CTC(), sine(ETS, 4.0), scenario=accurate)
    assert np.max(np.abs(trial.error)) < 1e-5


def test_ctc_error_grows_with_the_human_and_realistic_sensors():
    exact = ex.simulate(ETS, ex.controllers.CTC(), sine(ETS, 4.0), scenario=IDEAL)
    real = ex.simulate(ETS, ex.controllers.CTC(), sine(ETS, 4.0), subject=ex.subjects.brahmi2019(5, 1))
    e0, e1 = exact.metrics()["rms_error"], real.metrics()["rms_error"]
    assert e1 > 100 * e0 and e1 < 0.1, (e0, e1)


def test_quantized_hall_sensors_and_differentiated_velocity():
    trial = ex.simulate(ETS, ex.controllers.CTC(), sine(ETS, 1.0))
    step = 2 * math.pi / (72 * ETS.gear_ratio)
    counts = trial.q_meas / step
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
    assert np.max(np.abs(trial.q_meas - trial.q)) <= np.max(step) / 2 + 1e-12
    # Velocity is an estimate, not the plant's: close but not equal.
    assert not np.array_equal(trial.qd_meas, trial.qd)
    assert np.sqrt(np.mean((trial.qd_meas - trial.qd)[100:] ** 2)) < 0.05


def test_potentiometer_butterworth_lags_the_true_angle():
    """nuaa7: a 30 rad/s 2nd-order Butterworth delays a 0.5 Hz sine by about
    √2/ω_c (group delay at low frequency) ≈ 47 ms."""
    r = ex.robots.nuaa7()
    task = ex.tasks.Sinusoid(r, amplitude_rad={"shoulder_fe": 0.5}, frequency_hz=0.5, duration_s=6.0)
    trial = ex.simulate(r, ex.controllers.PDGravity(), task, scenario={"position_noise_rad": 0.0})
    j = r.joint_names.index("shoulder_fe")
    x, y = trial.q[:, j] - trial.q[:, j].mean(), trial.q_meas[:, j] - trial.q_meas[:, j].mean()
    lags = np.arange(0, 20)
    corr = [np.dot(x[: len(x) - k], y[k:]) for k in lags]
    lag_s = lags[int(np.argmax(corr))] / trial.control_rate_hz
    assert 0.03 <= lag_s <= 0.07, lag_s


@settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(
    robot=st.sampled_from(list(ex.BUILTIN_ROBOTS)),
    gain=st.floats(0, 1e6),
    mode=st.sampled_from(["ctc", "pd", "wild"]),
)
def test_applied_torque_never_leaves_the_limits(robot, gain, mode):
    r = ex.robots.by_name(robot)
    task = ex.tasks.Sinusoid(
        r,
        amplitude_rad=0.05,
        frequency_hz=1.0,
        offset_rad=np.clip(ex.robots.home(r) + 0.2, r.lower, r.upper),
        duration_s=0.5,
    )

    class Wild:
        def __init__(self):
            self.rng = np.random.default_rng(int(gain) % 1000)

        def step(self, t, q, qd, q_des, qd_des, qdd_des, extras):
            return self.rng.normal(0, gain + 1.0, q.size) * 1e3

    ctl = {
        "ctc": ex.controllers.CTC(kp=gain, kd=math.sqrt(gain)),
        "pd": ex.controllers.PDGravity(kp=gain, kd=gain / 10),
        "wild": Wild(),
    }[mode]
    try:
        trial = ex.simulate(r, ctl, task, scenario={"control_rate_hz": 200.0, "plant_rate_hz": 2000.0})
    except ValueError as e:  # an unstable trial is reported, never silent
        assert "not finite" in str(e)
        return
    if robot == "pam4":
        assert np.all(trial.tau >= -1e-12)
    assert np.all(np.abs(trial.tau) <= r.effort_limit + 1e-9)


class PythonCTC:
    """The core's CTC written in Python: same semantics, slower."""

    def __init__(self, wn):
        self.kp, self.kd = wn * wn, 2 * wn

    def reset(self, robot):
        self.robot = robot

    def step(self, t, q, qd, q_des, qd_des, qdd_des, extras):
        v = qdd_des + self.kd * (qd_des - qd) + self.kp * (q_des - q)
        return self.robot.inverse_dynamics(q, qd, v)


def test_python_controller_has_the_same_semantics():
    wn = 2 * math.pi * 8
    task = sine(ETS, 0.5)
    subj = ex.subjects.brahmi2019(4, 1)
    a = ex.simulate(ETS, ex.controllers.CTC(kp=wn * wn, kd=2 * wn), task, subject=subj, seed=9)
    b = ex.simulate(ETS, PythonCTC(wn), task, subject=subj, seed=9)
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.tau, b.tau, rtol=0, atol=1e-9)


def test_python_controller_errors_propagate():
    class Bad:
        def step(self, *args):
            raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        ex.simulate(ETS, Bad(), sine(ETS, 0.1))

    class WrongLength:
        def step(self, *args):
            return [0.0, 1.0]

    with pytest.raises(ValueError, match="controller.step"):
        ex.simulate(ETS, WrongLength(), sine(ETS, 0.1))
    with pytest.raises(ValueError, match="step"):
        ex.simulate(ETS, object(), sine(ETS, 0.1))


def test_a_task_outside_the_range_is_rejected_before_the_trial():
    task = ex.tasks.Sinusoid(ETS, amplitude_rad={"elbow_fe": 1.2}, frequency_hz=0.5)
    with pytest.raises(ValueError, match="elbow_fe.*t = "):
        ex.simulate(ETS, ex.controllers.CTC(), task)


def _derivatives_consistent(robot, task, t_end):
    dt = 1e-4
    t = np.arange(0, t_end, dt)
    s = task.sample(robot, t)
    q, qd, qdd = s["q"], s["qd"], s["qdd"]
    np.testing.assert_allclose(np.gradient(q, dt, axis=0)[2:-2], qd[2:-2], atol=2e-3)
    np.testing.assert_allclose(np.gradient(qd, dt, axis=0)[2:-2], qdd[2:-2], atol=2e-2 * max(1.0, np.abs(qdd).max()))
    assert np.max(np.abs(np.diff(q, axis=0))) < 1e-2  # continuous


def test_tasks_are_continuous_and_consistent():
    r = ETS
    _derivatives_consistent(r, sine(r, 3.0), 3.0)
    pw = ex.tasks.PiecewiseSinusoid(
        r,
        [
            (0, {"shoulder_ie": 0.5, "elbow_fe": 0.5}, 0.25),
            (4, {"shoulder_ie": 0.4, "elbow_fe": 0.4}, 0.5),
            (8, {"shoulder_ie": 0.3, "elbow_fe": 0.3}, 1.0),
        ],
        phase_rad={"elbow_fe": math.pi / 2},
        duration_s=10.0,
    )
    _derivatives_consistent(r, pw, 10.0)
    _derivatives_consistent(r, ex.tasks.MinJerk(r, goal_rad={"elbow_fe": 0.8}, move_time_s=1.5), 3.0)
    _derivatives_consistent(
        r, ex.tasks.Step(r, target_rad={"elbow_fe": 0.8}, time_s=1.0, rise_s=0.5, duration_s=3.0), 3.0
    )
    cs = ex.tasks.ConstantSpeed(
        r, speed_rad_s={"elbow_fe": math.radians(48)}, low_rad={"elbow_fe": 0.3}, high_rad={"elbow_fe": 1.8}
    )
    s = cs.sample(r, np.arange(0, 10, 1e-3))
    j = r.joint_names.index("elbow_fe")
    assert np.max(np.abs(s["qd"][:, j])) == pytest.approx(math.radians(48), rel=1e-6)
    assert s["q"][:, j].min() >= 0.3 - 1e-12 and s["q"][:, j].max() <= 1.8 + 1e-12
    # A step without smoothing jumps at its time and holds before/after.
    st_ = ex.tasks.Step(r, target_rad={"elbow_fe": 1.0}, time_s=2.0).sample(r, [1.999, 2.0])
    assert st_["q"][0, j] == pytest.approx(math.pi / 2) and st_["q"][1, j] == pytest.approx(1.0)


def test_cartesian_waypoints_reach_their_targets():
    q0 = ex.robots.home(ETS)
    x0 = ETS.fk(q0)[:3, 3]
    pts = [ETS.fk(q0 + [0.3, 0.2, 0, 0, 0, 0, 0])[:3, 3], ETS.fk(q0 + [0.1, 0.4, 0, -0.3, 0, 0, 0])[:3, 3]]
    task = ex.tasks.CartesianWaypoints(ETS, pts, speed_m_s=0.05)
    trial = ex.simulate(ETS, ex.controllers.CTC(), task, scenario=IDEAL)
    x_ref = np.array([ETS.fk(q)[:3, 3] for q in trial.q_des[::50]])
    for p in pts:
        assert np.min(np.linalg.norm(x_ref - p, axis=1)) < 1e-3
    assert np.linalg.norm(x_ref[-1] - x0) < 1e-3


def test_impulse_disturbance_is_felt_and_measured():
    scen = {
        "sensors": "ideal",
        "disturbances": [{"kind": "impulse", "time": 0.5, "duration": 0.1, "wrench": [0, 0, -20, 0, 0, 0]}],
    }
    calm = ex.simulate(ETS, ex.controllers.PDGravity(), sine(ETS, 1.5))
    hit = ex.simulate(ETS, ex.controllers.PDGravity(), sine(ETS, 1.5), scenario=scen)
    k = int(0.55 * hit.control_rate_hz)
    assert np.linalg.norm(hit.wrench[k, :3]) == pytest.approx(20.0, rel=1e-6)
    assert np.all(hit.wrench[: int(0.5 * hit.control_rate_hz)] == 0)
    assert np.max(np.abs(hit.q - calm.q)) > 1e-3


def test_spasticity_resists_stretch_and_tremor_shows_at_its_frequency():
    task = ex.tasks.MinJerk(ETS, goal_rad={"elbow_fe": 0.2}, move_time_s=0.6, t0_s=0.2, duration_s=1.5)
    healthy = ex.simulate(ETS, ex.controllers.CTC(), task, subject=ex.Subject("M", 1.75, 75), scenario=IDEAL)
    spastic = ex.simulate(
        ETS,
        ex.controllers.CTC(),
        task,
        subject=ex.Subject("M", 1.75, 75, spasticity=ex.subjects.Spasticity.ashworth("4")),
        scenario=IDEAL,
    )
    j = ETS.joint_names.index("elbow_fe")
    moving = (healthy.t > 0.3) & (healthy.t < 0.7)
    # The robot must push harder towards extension (negative torque) against the reflex.
    assert np.mean(spastic.tau[moving, j] - healthy.tau[moving, j]) < -0.05
    hold = ex.tasks.Sinusoid(ETS, amplitude_rad=0.0, frequency_hz=0.0, duration_s=4.0)

    def spectrum(subject):
        trial = ex.simulate(ETS, ex.controllers.PDGravity(), hold, subject=subject, scenario=IDEAL)
        e = trial.error[trial.t > 1.0, j]
        amp = np.abs(np.fft.rfft(e - e.mean()))
        return np.fft.rfftfreq(len(e), 1 / trial.control_rate_hz), amp

    freqs, calm = spectrum(ex.Subject("M", 1.75, 75))
    _, shaky = spectrum(ex.Subject("M", 1.75, 75, tremor=ex.subjects.Tremor(7.0, 0.5)))
    band = freqs > 2.0
    assert abs(freqs[band][np.argmax(shaky[band])] - 7.0) < 0.3
    k = np.argmin(np.abs(freqs - 7.0))
    assert shaky[k] > 100 * calm[k]


def test_voluntary_effort_moves_a_passive_robot_towards_the_intended_target():
    target = ex.robots.home(ETS).copy()
    j = ETS.joint_names.index("elbow_fe")
    target[j] = 1.2
    subj = ex.Subject(
        "M", 1.75, 75, voluntary=ex.subjects.Voluntary(tuple(target), start=0.1, move_time=1.0, stiffness=30, damping=3)
    )
    hold = ex.tasks.Sinusoid(ETS, amplitude_rad=0.0, frequency_hz=0.0, duration_s=2.0)
    # Gravity compensated by the robot at the start posture only: PD with zero gains = G(q).
    trial = ex.simulate(ETS, ex.controllers.PDGravity(kp=0.0, kd=0.0), hold, subject=subj, scenario=IDEAL)
    assert trial.q[-1, j] < ex.robots.home(ETS)[j] - 0.15  # moved towards 1.2 rad


def test_scenarios_are_validated_data(tmp_path):
    with pytest.raises(ValueError, match="perturbaton"):
        ex.Scenario.load({"perturbaton": 0.1})
    with pytest.raises(ValueError, match="perturbation"):
        ex.Scenario(perturbation=-0.1)
    with pytest.raises(ValueError, match="plant_rate_hz"):
        ex.simulate(
            ETS, ex.controllers.CTC(), sine(ETS, 0.1), scenario={"control_rate_hz": 2000.0, "plant_rate_hz": 3000.0}
        )
    path = tmp_path / "s.toml"
    path.write_text(
        'sensors = "ideal"\npayload_kg = 0.5\n'
        '[[disturbances]]\nkind = "impulse"\ntime = 1.0\nwrench = [0, 0, 20, 0, 0, 0]\n'
    )
    s = ex.Scenario.load(path)
    assert s.sensors == "ideal" and s.disturbances[0].time == 1.0
    path.write_text("sensors = [")
    with pytest.raises(ValueError, match="s.toml"):
        ex.Scenario.load(path)


def test_document_subjects_and_defaults():
    assert (ex.subjects.wu2019("S3").sex, ex.subjects.wu2019("S3").height_m) == ("F", 1.61)
    assert ex.subjects.brahmi2019(5, 2).mass_kg == 83.5
    with pytest.raises(ValueError, match="S4"):
        ex.subjects.wu2019("S4")
    with pytest.raises(ValueError, match="height_m"):
        ex.Subject("M", 3.0, 70)
    assert ex._core.robot_defaults(ETS)["control_rate_hz"] == 2000.0
    assert ex._core.robot_defaults(ex.robots.nuaa7())["control_rate_hz"] == 100.0
    trial = ex.simulate(ETS, ex.controllers.PDGravity(), sine(ETS, 0.2))
    m = trial.metrics()
    for key in ("mae_deg", "maxe_deg", "prmse_pct", "rms_error", "rms_torque"):
        assert key in m
    assert m["mae_deg"].shape == (7,)


def test_pam_return_spring_and_cable_hysteresis():
    r = ex.robots.pam4()
    hold = ex.tasks.Sinusoid(
        r, amplitude_rad=0.0, frequency_hz=0.0, offset_rad={"shoulder_ie": 0.5, "shoulder_aa": 0.3}, duration_s=1.0
    )
    j = r.joint_names.index("shoulder_ie")
    free = ex.simulate(r, ex.controllers.ZeroTorque(), hold, scenario={"sensors": "ideal"})
    sprung = ex.simulate(
        r, ex.controllers.ZeroTorque(), hold, scenario={"sensors": "ideal", "return_spring": ["shoulder_ie", 5.0]}
    )
    assert sprung.q[-1, j] < free.q[-1, j] - 0.05  # the spring pulls J3 back towards 0
    with pytest.raises(ValueError, match="pneumatic"):
        ex.simulate(ETS, ex.controllers.ZeroTorque(), sine(ETS, 0.1), scenario={"return_spring": ["elbow_fe", 1.0]})


def test_trial_metrics_say_which_angle_they_are_on():
    task = ex.tasks.Sinusoid(ETS, amplitude_rad={"elbow_fe": 0.3}, frequency_hz=0.5, duration_s=1.0)
    trial = ex.simulate(ETS, ex.controllers.CTC(), task)
    true, seen = trial.metrics(), trial.metrics(measure="sensor")
    assert true["measure"] == "true" and seen["measure"] == "sensor"
    assert true["rms_error"] == ex.metrics.rms_error_norm(trial.q_des - trial.q)
    assert seen["rms_error"] == ex.metrics.rms_error_norm(trial.q_des - trial.q_meas)
    assert true["rms_error"] != seen["rms_error"]  # realistic sensors: quantised, filtered
    with pytest.raises(ValueError, match="measure"):
        trial.metrics(measure="measured")


def test_the_core_reads_every_scenario_field():
    """One vocabulary: each field of the Python scenario schema is read by the
    compiled core under the same name (dropping it is an error naming it)."""
    spec = ex.Scenario().spec(ETS.name)
    robot, task = ETS, ex.tasks.Sinusoid(ETS, amplitude_rad=0.0, frequency_hz=0.0, duration_s=0.01).spec(ETS)
    _core.simulate(robot, {"kind": "ZeroTorque"}, task, None, spec, 0)
    for field in spec:
        partial = {k: v for k, v in spec.items() if k != field}
        with pytest.raises(ValueError, match=f"'{field}'"):
            _core.simulate(robot, {"kind": "ZeroTorque"}, task, None, partial, 0)
    assert set(spec["plant"]) == set(ex.scenario.PlantParameters.model_fields)
    for field in spec["plant"]:
        plant = {k: v for k, v in spec["plant"].items() if k != field}
        with pytest.raises(ValueError, match=f"'{field}'"):
            _core.simulate(robot, {"kind": "ZeroTorque"}, task, None, {**spec, "plant": plant}, 0)


def test_a_controller_whose_needs_are_unmet_is_refused_before_the_first_sample():
    with pytest.raises(ValueError, match="AVSMC-R needs a Cartesian reference"):
        ex.simulate(ETS, ex.controllers.AVSMC_R(), ex.tasks.Sinusoid(ETS, 0.0, 0.0, duration_s=0.1))


def test_compliant_harmonic_drives_deviate_like_one_over_their_stiffness():
    """ETS-MARSE's harmonic drives made compliant (``plant.harmonic_drive_stiffness_scale``):
    the link's deviation from the rigid plant, and the wind-up between the motor
    side the Hall sensors read and the link, both fall like 1/k (a linear spring
    carrying the same torque), with no lost motion to blur it."""
    task = sine(ETS, duration=4.0)
    rigid = ex.simulate(ETS, ex.controllers.CTC(), task, scenario={"sensors": "ideal"}, seed=0)
    assert np.array_equal(rigid.q_meas, rigid.q)  # rigid drives: the sensors read the link
    dev, wind = [], []
    for k in (0.3, 1.0, 3.0):
        plant = {"harmonic_drive_stiffness_scale": k, "harmonic_drive_lost_motion_rad": 0.0}
        tr = ex.simulate(ETS, ex.controllers.CTC(), task, scenario={"sensors": "ideal", "plant": plant}, seed=0)
        dev.append(np.abs(tr.q - rigid.q).max())
        wind.append(np.abs(tr.q_meas - tr.q).max())
    for d in (dev, wind):
        assert d[0] > d[1] > d[2] > 0
        for a, b in zip(d, d[1:], strict=False):
            assert 2.0 < a / b < 4.5, d  # 10/3 for an exact 1/k
    # The rigid plant is the limit: at 3× the catalogue's stiffness the link is within 1 mrad of it.
    assert dev[-1] < 1e-3
    # The drives start wound up against the held command with the motor side (what the sensors
    # read) where it was measured and the link hanging back: no step between the first readings.
    plant = {"harmonic_drive_stiffness_scale": 1.0, "harmonic_drive_lost_motion_rad": 1e-3}
    hold = sine(ETS, duration=0.05, elbow_fe=0.0)
    tr = ex.simulate(ETS, ex.controllers.PDGravity(), hold, scenario={"sensors": "ideal", "plant": plant})
    assert np.abs(tr.q_meas[1] - tr.q_meas[0]).max() < 1e-6
    assert np.abs(tr.q[0] - tr.q_meas[0]).max() > 1e-4  # the elbow's wind-up under its gravity torque


def test_harmonic_drive_parameters_are_refused_where_there_are_none():
    task = sine(ex.robots.nuaa7(), duration=0.1, shoulder_fe=0.1)
    with pytest.raises(ValueError, match="harmonic_drive_stiffness_scale.*no harmonic drives"):
        ex.simulate(
            ex.robots.nuaa7(),
            ex.controllers.PID(),
            task,
            scenario={"plant": {"harmonic_drive_stiffness_scale": 1.0}},
        )
    with pytest.raises(ValueError, match="harmonic_drive_lost_motion_rad.*needs"):
        ex.simulate(
            ETS, ex.controllers.PID(), sine(ETS, 0.1), scenario={"plant": {"harmonic_drive_lost_motion_rad": 1e-4}}
        )
