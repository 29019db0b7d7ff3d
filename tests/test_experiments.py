"""Experiment files: validation, the runner's outputs, a shortened run of
each shipped file (the full run is `exorehab run experiments/<name>.toml`)."""

import csv
import pathlib

import pytest
from conftest import ROOT

import exorehab as ex
from exorehab import experiments, metrics

FILES = sorted((ROOT / "experiments").glob("*.toml"))
METRICS = (
    set(metrics.TRACKING)
    | set(metrics.STEP)
    | {"rms_error", "rms_torque", "chattering", "chattering_hf", "path_spread_m", "path_error_m"}
    | {"rms_cartesian_error_m", "rms_camera_error_m", "rms_ex_cm", "rms_ey_cm", "rms_ez_cm"}
    | {"rms_ealpha_deg", "rms_ebeta_deg", "rms_egamma_deg"}
    | {f"ik_e{a}_cm" for a in "xyz"}
    | {f"ik_e{a}_deg" for a in ("alpha", "beta", "gamma")}
    | {"intention_error_m", "interaction_force_rms_n", "patient_work_j"}
)


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.stem)
def test_each_experiment_runs_in_short_form(path, tmp_path):
    exp = experiments.load(path)
    result = experiments.run(exp, tmp_path, quick=True)
    with open(tmp_path / "metrics.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["experiment", "task", "subject", "controller", "joint", "metric", "value", "measured_on"]
    robot = ex.robots.by_name(exp.robot)
    for r in rows[1:]:
        assert r[0] == exp.name and r[5] in METRICS
        assert r[4] == "all" or r[4] in robot.joint_names
        float(r[6])
    controllers = {r[3] for r in rows[1:]}
    assert controllers == {c.key for c in exp.controllers}
    report = (tmp_path / "report.md").read_text()
    assert "Published cells beside ours" in report and "Rankings" in report and "Quick run" in report
    assert list(tmp_path.glob("*.png"))
    assert len(result["claims"]) == len(exp.claims)
    # Every claim has its verdict fields (a quick run has one subject: no interval, "not enough samples").
    with open(tmp_path / "verdicts.csv") as f:
        verdicts = list(csv.DictReader(f))
    for c in result["claims"]:
        assert c["verdict"] in ("not enough samples", "not evaluated") and "ci" in c and "counts" in c
    assert {v["claim"].split(" < ")[0] for v in verdicts} <= {c.better for c in exp.claims}
    assert all(v["verdict"] == "not enough samples" for v in verdicts)


def test_shipped_files_cite_their_gains_and_published_values():
    for path in FILES:
        exp = experiments.load(path)
        # Figures-only experiments publish paths, or say so.
        assert exp.published or exp.path_spread is not None or "figures only" in exp.notes, path
        assert exp.claims or "no ranking claim" in exp.notes, path
        for c in exp.controllers:
            assert c.provenance, f"{path}: controller {c.key} has no provenance for its gains"


def test_bad_experiment_files_are_rejected_naming_the_problem(tmp_path):
    # The tuned gains it takes by reference, found from the temporary folder too.
    good = (ROOT / "experiments" / "wu2019_table1.toml").read_text().replace('"../tuned/', f'"{ROOT}/tuned/')
    bad = tmp_path / "bad.toml"
    bad.write_text(good.replace('robot = "nuaa7"', 'robot = "nuaa8"'))
    with pytest.raises(ValueError, match="nuaa8"):
        experiments.load(bad)
    bad.write_text(good.replace('measure = "sensor"', 'measure = "sensor"\ncolour = "red"'))
    with pytest.raises(ValueError, match="colour"):
        experiments.load(bad)
    bad.write_text(good.replace('wu2019_table1_NABSMC.toml"', 'wu2019_table1_NABSMC.toml"\nname = "NABSMCX"'))
    with pytest.raises(ValueError, match="NABSMCX"):
        experiments.load(bad)
    bad.write_text("name = [")
    with pytest.raises(ValueError, match="bad.toml"):
        experiments.load(bad)
    with pytest.raises(FileNotFoundError):
        experiments.load(pathlib.Path(tmp_path / "missing.toml"))


def test_impulse_pushes_against_the_step():
    r = ex.robots.nuaa7()
    q = ex.robots.home(r)
    spec = experiments.ImpulseSpec(time_s=1.0, force_n=20.0, against="shoulder_fe")
    w = experiments.impulse_wrench(r, q, spec, step_sign=1.0)
    j = r.joint_names.index("shoulder_fe")
    torque = r.jacobian(q)[:3, j] @ w[:3]
    assert torque < 0 and abs(sum(x * x for x in w[:3]) ** 0.5 - 20.0) < 1e-9


def test_every_row_says_what_it_is_computed_on(tmp_path):
    """metrics.csv's measured_on: the joint tracking rows follow the file's
    measure; true quantities say true; nothing is left unclassified."""
    exp = experiments.load(ROOT / "experiments" / "wu2019_table1.toml")
    experiments.run(exp, tmp_path, quick=True)
    with open(tmp_path / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert rows and {r["measured_on"] for r in rows} <= {"sensor", "true", "command", "reference", "none"}
    for r in rows:
        if r["metric"] in metrics.TRACKING or r["metric"] == "rms_error":
            assert r["measured_on"] == exp.measure, r
        if r["metric"] in ("rms_torque", "chattering"):
            assert r["measured_on"] == "true", r
    with pytest.raises(ValueError, match="measure"):
        metrics.measured_on("rms_error", "truth")


def test_old_field_spellings_are_refused_naming_the_new_one(tmp_path):
    """The unit-suffix migration: an old spelling is an error that names the
    new one, and tools/migrate_files.py rewrites the file so it loads."""
    import subprocess
    import sys

    old = (ROOT / "experiments" / "wu2019_table3.toml").read_text()
    old = old.replace("duration_s = 12.0", "duration = 12.0").replace("impulse = { time_s", "impulse = { time")
    (tmp_path / "experiments").mkdir()
    (tmp_path / "tuned").symlink_to(ROOT / "tuned")  # the tuned gains it takes by reference, as in the tree
    path = tmp_path / "experiments" / "old.toml"
    path.write_text(old)
    with pytest.raises(ValueError, match="'duration' is now 'duration_s'"):
        experiments.load(path)
    done = subprocess.run([sys.executable, str(ROOT / "tools" / "migrate_files.py"), str(path)], capture_output=True)
    assert done.returncode == 0, done.stderr
    assert experiments.load(path) == experiments.load(ROOT / "experiments" / "wu2019_table3.toml")


def test_saved_trials_give_back_every_sample_of_the_run(tmp_path):
    """`exorehab run --save-trials`: one file per (task, subject, controller, seed), from which
    samples.csv's values are recomputed exactly."""
    from conftest import PAM4_ELBOW

    text = (
        'name = "saved"\ndocument = "test"\ntitle = "t"\nrobot = "pam4"\nsubjects = ["chen2020"]\n'
        'seed = 4\nrepetitions = 2\nmetrics = ["rmse_deg"]\n[statistics]\npopulation = 0\n' + PAM4_ELBOW
    )
    (tmp_path / "saved.toml").write_text(text)
    exp = experiments.load(tmp_path / "saved.toml")
    out = tmp_path / "out"
    experiments.run(exp, out, save_trials=True)
    saved = sorted(p.name for p in (out / "trials").glob("*.parquet"))
    assert saved == [f"elbow_chen2020_{c}_seed{s}.parquet" for c in ("CTC", "PDGravity") for s in (4, 5)]
    with open(out / "samples.csv") as f:
        samples = [r for r in csv.DictReader(f) if r["metric"] == "rmse_deg" and r["joint"] == "elbow_fe"]
    assert len(samples) == 4
    robot = ex.robots.pam4()
    j = robot.joint_names.index("elbow_fe")
    for r in samples:
        trial = ex.load_trial(out / "trials" / f"elbow_{r['subject']}_{r['controller']}_seed{r['seed']}.parquet")
        value = float(metrics.rmse_deg(trial.q_des, trial.q_meas)[j])
        assert value == pytest.approx(float(r["value"]), rel=1e-12)


def test_the_command_runs_a_shipped_file_from_any_directory_with_plain_progress_lines(tmp_path):
    """`exorehab run experiments/X.toml` from outside the tree finds the shipped file, and
    its progress, not on a terminal, comes as plain lines (a live bar would print nothing
    until the end in a log)."""
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-m", "exorehab", "run", "experiments/chen2020_rehab2.toml", "--quick", "--out", "o"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert any(line.startswith("chen2020_rehab2: ") and line.endswith("/6") for line in lines), out.stdout
    assert "chen2020_rehab2: R2 N000 AFSMC: 6/6" in lines
    assert (tmp_path / "o" / "report.md").is_file()
