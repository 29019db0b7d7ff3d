"""The whole-trial benchmark (exorehab.perf.trial): structure and sanity of
a short run, the Pinocchio truth model, and the reference loop against the
compiled trial. No timing is asserted."""

import math

import numpy as np
import pytest

import exorehab as ex
from exorehab.perf import trial as sb

# ‖e‖_RMS of this trial is ≈ 0.09 rad after 0.2 s (≈ 0.13 rad over 10 s) for
# both implementations: forearm_ps's 0.3 N·m Coulomb friction against CTC's
# nominal-model stiffness ω²·M_ii ≈ 2.6 N·m/rad. Below 0.05 rad is out of reach
# for this controller; the bound checks that both track, and that they agree.
MAX_RMS_ERROR = 0.15


@pytest.fixture(scope="module")
def result():
    return sb.run(duration=0.2, repeats=1)


def test_structure(result):
    assert set(result) == set(sb.KEYS)
    assert result["steps"] == 401
    assert isinstance(result["machine"], str) and result["machine"]
    for key in sb.KEYS:
        if key not in ("steps", "machine"):
            assert isinstance(result[key], float) and math.isfinite(result[key]) and result[key] > 0, key
    assert result["exorehab_us_per_step"] == pytest.approx(result["exorehab_ms"] * 1e3 / result["steps"])
    assert result["reference_us_per_step"] == pytest.approx(result["reference_ms"] * 1e3 / result["steps"])
    assert result["speedup"] == pytest.approx(result["reference_ms"] / result["exorehab_ms"])
    assert result["floor_ratio"] == pytest.approx(result["exorehab_us_per_step"] / result["floor_us_per_step"])


def test_both_trials_track(result):
    assert result["exorehab_rms_error"] < MAX_RMS_ERROR
    assert result["reference_rms_error"] < MAX_RMS_ERROR
    assert abs(result["exorehab_rms_error"] - result["reference_rms_error"]) < 0.01


def test_pinocchio_truth_model_matches():
    robot, subject, _ = sb._setup(0.2)
    truth = ex.plant_model(robot, subject, sb.SCENARIO, 0)
    _, plant = sb.pinocchio_models(truth)
    assert sb.model_mismatch(plant, truth) < 1e-9


def test_reference_reproduces_the_compiled_trial_without_friction():
    """Friction and the subject's passive torques off (the two things the loop
    models differently or not at all): the same trajectory to rounding."""
    robot, _, task = sb._setup(0.2)
    subject = ex.Subject("M", 1.77, 83.0, stiffness=0.0, damping=0.0)  # brahmi2019(5, 1)'s body
    scenario = {**sb.SCENARIO, "friction": False, "end_stops": False}
    trial = ex.simulate(robot, ex.controllers.CTC(), task, subject=subject, scenario=scenario, seed=0)
    nominal, plant = sb.pinocchio_models(ex.plant_model(robot, subject, scenario, 0))
    ref = sb.reference_trial(robot, nominal, plant, 0.2, friction=False)
    assert ref["q"].shape == trial.q.shape
    np.testing.assert_allclose(ref["q_des"], trial.q_des, atol=1e-12)
    np.testing.assert_allclose(ref["q"], trial.q, atol=1e-9)
    np.testing.assert_allclose(ref["tau"], trial.tau, atol=1e-6)
