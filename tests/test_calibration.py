"""Plant calibration (exorehab.calibration): the committed calibration files
load and say what they fitted, a calibrated scenario takes their values
(and gives way to the scenario's own), the objective is what it says, the
command writes a file that reads back, and the experiments' one tuning rule."""

import math

import pytest
from conftest import ROOT

import exorehab as ex
from exorehab import _core, calibration, experiments
from exorehab.scenario import Scenario
from exorehab.tune import experiment as TE

ROBOTS = sorted(calibration.SPACES)


@pytest.mark.parametrize("robot", ROBOTS)
def test_each_robot_has_a_calibration_file_with_its_provenance_and_residuals(robot):
    cal = calibration.load(robot)
    assert cal.robot == robot
    fitted = {f"plant.{k}" for k in cal.scenario.plant.model_fields_set} | (cal.scenario.model_fields_set - {"plant"})
    assert fitted == set(calibration.SPACES[robot]), "every parameter of the space, and only those, is fitted"
    for name, (lo, hi, _) in calibration.SPACES[robot].items():
        holder = cal.scenario.plant if name.startswith("plant.") else cal.scenario
        assert lo <= getattr(holder, name.removeprefix("plant.")) <= hi, name
    fit = cal.fit
    assert fit.command.startswith(f"exorehab calibrate {robot}") and fit.trials > 0 and fit.residuals
    # The fit minimises the cells' objective plus the baseline's torque-limit term (both recorded).
    assert fit.calibrated_saturation_cost is not None and fit.as_published_saturation_cost is not None
    assert (
        fit.calibrated_objective + fit.calibrated_saturation_cost
        <= fit.as_published_objective + fit.as_published_saturation_cost
    )
    # The objective recomputed from the residuals is the one recorded.
    logs = [math.log(r.calibrated / r.document) for r in fit.residuals]
    assert fit.calibrated_objective == pytest.approx(sum(x * x for x in logs) / len(logs), rel=1e-9)
    # The baseline named is each experiment's [calibration] baseline, on the same robot.
    for name, baseline in fit.baseline.items():
        exp = experiments.load(ROOT / "experiments" / f"{name}.toml")
        assert exp.robot == robot and exp.calibration.baseline == baseline


def test_a_calibrated_scenario_takes_the_files_values_unless_it_sets_its_own():
    cal = calibration.load("ets_marse")
    spec = Scenario(calibration="calibrated").spec("ets_marse")
    assert spec["actuator_lag_s"] == cal.scenario.actuator_lag_s
    assert spec["plant"]["friction_scale"] == cal.scenario.plant.friction_scale
    own = Scenario(calibration="calibrated", actuator_lag_s=0.002, plant={"friction_scale": 1.5}).spec("ets_marse")
    assert own["actuator_lag_s"] == 0.002 and own["plant"]["friction_scale"] == 1.5
    assert own["plant"]["velocity_cutoff_hz"] == cal.scenario.plant.velocity_cutoff_hz
    published = Scenario().spec("ets_marse")
    assert published["actuator_lag_s"] is None and all(v is None for v in published["plant"].values())


def test_the_calibrated_plant_is_what_the_core_simulates():
    """The fitted friction scale reaches the truth model (an independent read: the model's friction)."""
    r = ex.robots.ets_marse()
    scale = calibration.load("ets_marse").scenario.plant.friction_scale
    base = ex.simulation.plant_model(r, scenario={"drive_inertia": False})
    calibrated = ex.simulation.plant_model(r, scenario={"drive_inertia": False, "calibration": "calibrated"})
    assert calibrated.coulomb == pytest.approx(scale * base.coulomb)
    assert calibrated.viscous == pytest.approx(scale * base.viscous)


def test_plant_parameters_the_robot_lacks_are_refused_naming_them():
    r = ex.robots.ets_marse()
    task = ex.tasks.Sinusoid(r, amplitude_rad=0.0, frequency_hz=0.0, duration_s=0.01)
    with pytest.raises(ValueError, match="plant.cable_stiffness_nm_rad.*Bowden"):
        ex.simulate(r, ex.controllers.CTC(), task, scenario={"plant": {"cable_stiffness_nm_rad": 3000}})
    with pytest.raises(ValueError, match="friction_scale"):
        Scenario(plant={"friction_scale": -1})
    spec = Scenario().spec("ets_marse")
    spec["plant"]["velocity_cutoff_hz"] = 0.0
    with pytest.raises(ValueError, match="plant.velocity_cutoff_hz"):
        _core.simulate(r, {"kind": "ZeroTorque"}, task.spec(r), None, spec, 0)


def test_the_objective_is_the_mean_squared_log_ratio():
    cells = [(("A", "S1", "j", "m"), 2.0, 4.0), (("A", "S1", "j", "n"), 2.0, 1.0), (("A", "S1", "k", "m"), 1.0, 1.0)]
    assert calibration.objective(cells) == pytest.approx(2 * math.log(2.0) ** 2 / 3)
    assert calibration.objective([(("A", "S1", "j", "m"), 2.0, math.nan)]) == pytest.approx(math.log(10.0) ** 2)


def test_the_command_fits_and_writes_a_file_that_reads_back(tmp_path):
    res = calibration.calibrate("pam4", trials=2, seed=3)
    path = calibration.write(res, tmp_path / "pam4.calibration.toml")
    back = calibration.load_toml(calibration.Calibration, path, "calibration")
    assert back.fit.seed == 3 and back.fit.trials == 2
    assert len(back.fit.residuals) == 4  # PID's four published cells (rehab 1: J1, J2, J4; rehab 2: J3)
    for name, (lo, hi, _) in calibration.SPACES["pam4"].items():
        assert lo <= res["values"][name] <= hi
    logs = [math.log(r.calibrated / r.document) for r in back.fit.residuals]
    assert back.fit.calibrated_objective == pytest.approx(sum(x * x for x in logs) / len(logs), rel=1e-9)
    logs = [math.log(r.as_published / r.document) for r in back.fit.residuals]
    assert back.fit.as_published_objective == pytest.approx(sum(x * x for x in logs) / len(logs), rel=1e-9)
    again = calibration.calibrate("pam4", trials=2, seed=3)
    assert again["values"] == res["values"]  # seeded: the same fit


def test_every_tuned_experiment_controller_says_how_its_gains_were_obtained():
    """The one rule: every controller of the compared files takes its gains from a study of
    tuned/experiments (same procedure, budget and subjects), or its file says why not."""
    studies = {}
    for path in sorted((ROOT / "tuned" / "experiments").glob("*.toml")):
        data = ex.schema.read_toml(path, "tuned-gains")
        studies[path.name] = data["tuning"]
    assert studies
    budgets = {(s["trials"], s["seed"], len(s["train_subjects"])) for s in studies.values()}
    assert len(budgets) == 1, f"one budget for every controller: {budgets}"
    for path in sorted((ROOT / "experiments").glob("*.toml")):
        exp = experiments.load(path)
        for c in exp.controllers:
            assert "one tuning rule" in c.provenance or "not tuned" in c.provenance, (path.name, c.key)


def test_training_subjects_are_neither_the_documents_nor_the_verdicts_sample():
    exp = experiments.load(ROOT / "experiments" / "wu2019_table1.toml")
    train = TE.training_subjects(exp, 3, 0)
    judged = [s for _, s, _ in exp.all_subjects()]
    assert [p.name for p in train] == ["T000", "T001", "T002"]
    assert not {(p.height_m, p.mass_kg) for p in train} & {(p.height_m, p.mass_kg) for p in judged}


def test_a_bench_run_describes_the_calibrated_values_it_runs_with():
    """The bench folder's configuration hash covers the calibration's values, not only the
    word "calibrated": a new calibration file makes the stored results stale."""
    from exorehab import bench as S

    suite = S.load(ROOT / "suites" / "default.toml")
    run = S.plan(suite, quick=True)[0]
    cal = calibration.load(run["robot"]).scenario
    assert run["scenario"]["calibration"] == "calibrated"
    assert run["scenario"]["actuator_lag_s"] == cal.actuator_lag_s
    assert run["scenario"]["plant"]["friction_scale"] == cal.plant.friction_scale


def test_gains_pinned_at_the_torque_limits_count_as_saturated():
    """The one rule's torque-limit term: nothing below 5 % of samples at a limit, then
    10 × the share beyond it, graded; a trial held at its limits throughout pays 9.5."""
    from types import SimpleNamespace

    import numpy as np

    robot = ex.robots.ets_marse()
    lim = np.asarray(robot.effort_limit)
    n = 1000
    tau = np.tile(0.5 * lim, (n, 1))
    trial = SimpleNamespace(tau=tau)
    assert TE.saturation_cost(trial, robot) == 0.0
    tau[:40, 0] = lim[0]  # 4 %: a step's transient
    assert TE.saturation_cost(trial, robot) == 0.0
    tau[:300, 1] = -0.995 * lim[1]  # 30 % at 99.5 % of a limit
    assert TE.saturation_cost(trial, robot) == pytest.approx(10 * (0.30 - 0.05))
    tau[:] = lim  # bang-bang: pinned throughout
    assert TE.saturation_cost(trial, robot) == pytest.approx(9.5)
    with pytest.raises(ValueError, match="limit"):
        ex.metrics.saturated_share(tau, lim[:3])


def test_the_fit_runs_the_baseline_at_its_published_gains_and_checks_them_first(tmp_path):
    """Table 5.5's fit runs BITDE at Table 5.4's k1, k2 (the gains that produced its cells),
    whatever the one rule tuned; a bad gain there is refused before any trial, naming the file."""
    import shutil

    exp = experiments.load(ROOT / "experiments" / "brahmi2019_table5_5.toml")
    assert exp.calibration.baseline_params == {"k1": 15.0, "k2": 55.5}
    (cs,) = [c for c in exp.controllers if c.key == "BITDE"]
    assert cs.params["k1"] != 15.0, "the file's own gains are the one rule's, not the thesis's"
    (tmp_path / "experiments").mkdir()
    shutil.copytree(ROOT / "tuned", tmp_path / "tuned")
    text = (ROOT / "experiments" / "brahmi2019_table5_5.toml").read_text()
    bad = tmp_path / "experiments" / "brahmi2019_table5_5.toml"
    bad.write_text(text.replace("baseline_params = { k1 = 15.0, k2 = 55.5 }", "baseline_params = { k9 = 1.0 }"))
    with pytest.raises(ValueError, match=r"brahmi2019_table5_5\.toml: \[calibration\] baseline_params: .*k9"):
        calibration.calibrate("ets_marse", trials=1, folder=tmp_path / "experiments")
