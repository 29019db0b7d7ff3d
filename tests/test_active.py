"""Active modes and the virtual patient (document 002 chs. 3 and 5)."""

import math

import numpy as np
import pytest

import exorehab as ex
from exorehab import active as A

R = ex.robots.ets_marse()
HOLD = ex.tasks.Sinusoid(R, 0.0, 0.0, duration_s=8.0)
SUBJECT = ex.subjects.brahmi2019(5, 1)


def intention_error(trial):
    return float(np.sqrt(np.mean(np.sum((trial.x - trial.intended) ** 2, axis=1))))


def corners_reached(trial, corners, tol):
    return all(np.min(np.linalg.norm(trial.x - np.asarray(c), axis=1)) < tol for c in corners)


def test_the_patient_force_is_applied_at_the_handle_and_measured_by_the_ft_sensor():
    patient = A.VirtualPatient.healthy(A.triangle(R), precision=0.0)
    trial = ex.simulate(R, ex.controllers.ZeroTorque(), HOLD, subject=SUBJECT, patient=patient, seed=1)
    assert trial.patient_force is not None and trial.intended is not None
    assert np.all(np.linalg.norm(trial.patient_force, axis=1) <= 25.0 + 1e-9)
    # The F/T sensor (handle axes, noise and bias) sees the patient's push.
    rot = np.array([R.fk(q)[:3, :3] for q in trial.q[::200]])
    seen = np.einsum("kij,kj->ki", rot, trial.wrench[::200, :3])
    assert np.abs(seen - trial.patient_force[::200]).max() < 0.5


def test_a_weak_patient_completes_the_task_only_with_assistance():
    corners = A.triangle(R)
    weak = A.VirtualPatient.weak(corners)
    alone = ex.simulate(R, ex.controllers.ZeroTorque(), HOLD, subject=SUBJECT, patient=weak, seed=0)
    helped = ex.simulate(
        R, ex.controllers.BITDE_R(), HOLD, subject=SUBJECT, patient=weak, mode=A.Intention(0.6), seed=0
    )
    assert not corners_reached(alone, corners, 0.05)
    assert corners_reached(helped, corners, 0.05)
    assert intention_error(helped) < 0.2 * intention_error(alone)


@pytest.mark.parametrize(
    "ctl, mode", [(ex.controllers.BITDE_R(), A.Intention(0.6)), (ex.controllers.AGSOSMC_TDE(), A.Compliance())]
)
def test_when_the_patient_stops_pushing_the_robot_rests_where_it_is(ctl, mode):
    patient = A.VirtualPatient.healthy(A.triangle(R), stop_time=2.0)
    trial = ex.simulate(R, ctl, HOLD, subject=SUBJECT, patient=patient, mode=mode, seed=0)
    moved = np.linalg.norm(trial.x[trial.t <= 2.0] - trial.x[0], axis=1).max()
    late = trial.t >= 4.0
    assert moved > 0.02  # it followed the patient first
    drift = np.linalg.norm(trial.x[late] - trial.x[late][0], axis=1).max()
    assert drift < 0.003, f"the hand drifts {drift * 1000:.1f} mm after the patient let go"
    # δx → 0: the reference sits on the measured posture.
    assert np.abs(trial.q_des[late] - trial.q_meas[late]).max() < math.radians(0.5)


def test_intention_and_compliance_follow_a_healthy_patient_and_are_felt_less_than_a_passive_robot():
    path = A.reach_to_eat(R)
    patient = A.VirtualPatient.healthy(path)
    runs = {
        "passive": ex.simulate(R, ex.controllers.ZeroTorque(), HOLD, subject=SUBJECT, patient=patient),
        "intention": ex.simulate(
            R, ex.controllers.BITDE_R(), HOLD, subject=SUBJECT, patient=patient, mode=A.Intention(0.6)
        ),
        "compliance": ex.simulate(
            R, ex.controllers.AGSOSMC_TDE(), HOLD, subject=SUBJECT, patient=patient, mode=A.Compliance()
        ),
    }
    force = {k: float(np.sqrt(np.mean(np.sum(t.patient_force**2, axis=1)))) for k, t in runs.items()}
    err = {k: intention_error(t) for k, t in runs.items()}
    for k in ("intention", "compliance"):
        assert err[k] < 0.05 and err[k] < 0.2 * err["passive"], err
        assert force[k] < 0.5 * force["passive"], force
        assert np.all(np.abs(runs[k].tau) <= R.effort_limit + 1e-9)


def test_active_parameters_are_validated():
    with pytest.raises(ValueError, match="kf"):
        A.Compliance(kf=-1.0).spec()
    with pytest.raises(ValueError, match="damping"):
        A.Intention(damping=float("nan")).spec()
    with pytest.raises(ValueError, match="waypoints"):
        A.VirtualPatient(waypoints=((0.0, 0.0),)).spec()
    with pytest.raises(ValueError, match="max_force"):
        A.VirtualPatient.healthy(A.triangle(R), max_force=-2.0).spec()
    with pytest.raises(ValueError, match="F/T"):
        ex.simulate(R, ex.controllers.BITDE_R(), HOLD, scenario={"force_sensor": False}, mode=A.Intention())
