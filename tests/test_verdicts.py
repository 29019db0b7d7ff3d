"""Claims judged with an effect size and a bootstrap interval
(exorehab.experiments.stats), subjects written in experiment files or drawn
around the document's, and `exorehab run --subjects population:N`."""

import csv
import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import PAM4_ELBOW, ROOT

import exorehab as ex
from exorehab import experiments
from exorehab.experiments import stats


def cell(better, worse):
    return ([list(x) for x in better], [list(x) for x in worse])


def test_a_clear_improvement_holds_and_its_ratio_is_the_ratio_of_means():
    rng = np.random.default_rng(0)
    worse = 1.0 + 0.05 * rng.standard_normal((8, 3))
    better = 0.5 * worse * (1.0 + 0.02 * rng.standard_normal((8, 3)))
    (c,), pooled = stats.judge([cell(better, worse)], seed=0)
    assert c.verdict == stats.HOLDS and c.high < 1.0
    assert c.ratio == pytest.approx(better.mean() / worse.mean())
    assert c.low <= c.ratio <= c.high
    assert pooled.ratio == pytest.approx(c.ratio) and pooled.verdict == stats.HOLDS


def test_swapped_controllers_reverse_and_equal_ones_show_no_difference():
    rng = np.random.default_rng(1)
    a = 1.0 + 0.1 * rng.random((6, 2))
    b = 2.0 * a
    (c,), _ = stats.judge([cell(b, a)], seed=3)
    assert c.verdict == stats.REVERSED and c.low > 1.0
    # Noise around the same mean: the interval straddles 1.
    noise = 1.0 + 0.3 * rng.standard_normal((10, 2))
    other = 1.0 + 0.3 * rng.standard_normal((10, 2))
    (c,), _ = stats.judge([cell(noise, other)], seed=3)
    assert c.verdict == stats.NO_DIFFERENCE and c.low < 1.0 < c.high
    (c,), _ = stats.judge([cell(a, a)], seed=3)
    assert c.ratio == 1.0 and c.low == 1.0 == c.high and c.verdict == stats.NO_DIFFERENCE


def test_one_subject_is_not_evidence_whatever_its_seeds_say():
    """Seeds of one subject share its arm: they are resampled within it, never as subjects."""
    (c,), pooled = stats.judge([cell([[0.1, 0.1, 0.1]] * 2, [[1.0, 1.0, 1.0]] * 2)], seed=0)
    assert c.verdict == stats.TOO_FEW and math.isnan(c.low) and c.ratio == pytest.approx(0.1)
    assert pooled.verdict == stats.TOO_FEW


def test_a_step_never_reached_counts_as_later_than_any_reached():
    reached = [[0.3], [0.4], [0.35], [0.5]]
    never = [[math.nan], [math.nan], [math.nan], [math.nan]]
    (c,), _ = stats.judge([cell(reached, never)], seed=0)
    assert c.ratio == 0.0 and c.verdict == stats.HOLDS
    (c,), _ = stats.judge([cell(never, never)], seed=0)
    assert c.ratio == 1.0 and c.verdict == stats.NO_DIFFERENCE


def test_the_pooled_verdict_is_the_geometric_mean_of_the_cells_and_the_same_for_a_seed():
    rng = np.random.default_rng(2)
    w = 1.0 + 0.05 * rng.random((5, 2))
    cells = [cell(0.5 * w, w), cell(2.0 * w, w)]  # one cell halves, one doubles: no net effect
    per, pooled = stats.judge(cells, seed=7)
    assert [c.verdict for c in per] == [stats.HOLDS, stats.REVERSED]
    assert pooled.ratio == pytest.approx(1.0) and pooled.verdict == stats.NO_DIFFERENCE
    again = stats.judge(cells, seed=7)
    assert again == (per, pooled)


def test_cells_must_pair_the_same_subjects():
    with pytest.raises(ValueError, match="same subjects"):
        stats.judge([cell([[1.0]] * 3, [[1.0]] * 2)], seed=0)


TINY = (
    """
name = "tiny"
document = "test"
title = "a tiny experiment"
robot = "pam4"
subjects = ["chen2020", { name = "short", sex = "F", height_m = 1.52, mass_kg = 48, spasticity = "1" }]
metrics = ["mae_deg"]
repetitions = 2
statistics = { population = 2 }
"""
    + PAM4_ELBOW
    + """
[[claims]]
better = "CTC"
worse = "PDGravity"
metrics = ["mae_deg", "chattering_hf"]
"""
)


def test_inline_and_drawn_subjects_run_and_the_claim_is_judged_over_subjects_and_seeds(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    exp = experiments.load(path)
    people = exp.all_subjects()
    assert [p[0] for p in people] == ["chen2020", "short", "N000", "N001"]
    assert people[1][1].height_m == 1.52 and people[1][1].spasticity == "1"
    assert all(p[1].spasticity is None for p in people[2:])  # drawn healthy, as the documents' subjects
    res = experiments.run(exp, tmp_path / "out")
    with open(tmp_path / "out" / "samples.csv") as f:
        samples = list(csv.DictReader(f))
    assert {s["subject"] for s in samples} == {"chen2020", "short", "N000", "N001"}
    assert {s["seed"] for s in samples} == {"0", "1"}
    with open(tmp_path / "out" / "verdicts.csv") as f:
        verdicts = list(csv.DictReader(f))
    assert [v["metric"] for v in verdicts] == ["chattering_hf", "mae_deg", "pooled"]
    for v in verdicts:
        assert v["subjects"] == "4" and v["verdict"] in (stats.HOLDS, stats.REVERSED, stats.NO_DIFFERENCE)
        assert float(v["ci_low"]) <= float(v["ratio"]) <= float(v["ci_high"])
    (claim,) = res["claims"]
    assert claim["verdict"] == verdicts[-1]["verdict"] and claim["subjects"] == 4
    report = (tmp_path / "out" / "report.md").read_text()
    assert "4 subjects × 2 seeds" in report and "N000, N001" in report
    # Judged again from the files alone: the same verdicts, to the last digit.
    before = (tmp_path / "out" / "verdicts.csv").read_text()
    again = experiments.rejudge(exp, tmp_path / "out")
    assert (tmp_path / "out" / "verdicts.csv").read_text() == before and again["claims"] == res["claims"]


@pytest.mark.parametrize(
    "entry, needle",
    [
        ('{ name = "x", sex = "M", height_m = 3.0, mass_kg = 70 }', "subjects[1].*height_m: 3.0"),
        ('{ name = "x", sex = "M", height_m = 1.8, mass_kg = 70, spasticity = "5" }', "subjects[1].*grade '5'"),
        ('{ name = "x", sex = "M", height_m = 1.8, mass_kg = 70, wings = 2 }', "subjects[1].*wings"),
        ('{ name = "chen2020", sex = "M", height_m = 1.8, mass_kg = 70 }', r"ids \['chen2020'\] twice"),
        ('"wu2019:S9"', "subjects[1].*S9"),
    ],
)
def test_a_bad_subject_in_a_file_is_refused_naming_it(tmp_path, entry, needle):
    path = tmp_path / "bad.toml"
    short = '{ name = "short", sex = "F", height_m = 1.52, mass_kg = 48, spasticity = "1" }'
    path.write_text(TINY.replace(short, entry))
    with pytest.raises(ValueError, match=needle.replace("[1]", r"\[1\]")):
        experiments.load(path)


def test_population_subjects_are_the_same_for_a_seed_and_differ_between_seeds():
    exp = experiments.load(ROOT / "experiments" / "wu2019_table1.toml")
    a = experiments.with_subjects(exp, "population:5", 3)
    b = experiments.with_subjects(exp, "population:5", 3)
    c = experiments.with_subjects(exp, "population:5", 4)
    assert a.subjects == b.subjects != c.subjects
    assert len(a.all_subjects()) == 5 and a.seed == 3 and a.statistics.population == 0
    with pytest.raises(ValueError, match="population:N"):
        experiments.with_subjects(exp, "population:0")


def test_the_command_line_reruns_an_experiment_on_new_subjects(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "exorehab", "run", str(ROOT / "experiments" / "chen2020_rehab2.toml"), "--quick"]
        + ["--subjects", "population:3", "--seed", "11", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr
    with open(tmp_path / "metrics.csv") as f:
        assert {r["subject"] for r in csv.DictReader(f)} == {"N000"}  # quick: the first subject
    assert "verdicts.csv" in out.stdout


def test_document_000s_push_on_the_last_link_is_felt_by_the_joints_but_not_by_the_handle_sensor():
    """Table 3's impulse acts on the robot's structure (wrist_ur_link), not through the
    handle's F/T sensor, whose reading both laws feed forward and would cancel."""
    exp = experiments.load(ROOT / "experiments" / "wu2019_table3.toml")
    spec = exp.tasks[0]
    assert spec.impulse.frame == "wrist_ur_link"
    robot = ex.robots.by_name(exp.robot)
    task = spec.model_copy(update={"duration_s": 10.3}).build(robot)
    peaks = {}
    for frame in ("wrist_ur_link", None):
        s = spec.model_copy(update={"impulse": spec.impulse.model_copy(update={"frame": frame})})
        scen = experiments.trial_scenario({"sensors": "ideal"}, s, robot, task)
        trial = ex.simulate(robot, ex.controllers.CTC(), task, scenario=scen, seed=0)
        during = (trial.t > 10.0) & (trial.t < 10.1)
        peaks[frame] = float(np.max(np.linalg.norm(trial.wrench[during, :3], axis=1)))
        peaks[(frame, "q")] = float(np.max(np.abs(trial.q_des[during] - trial.q[during])))
    assert peaks[None] == pytest.approx(20.0, rel=0.05)  # at the handle: the sensor reads the push
    assert peaks["wrist_ur_link"] < 1e-9  # on the link: the sensor reads nothing
    assert peaks[("wrist_ur_link", "q")] > 1e-4  # and the arm is pushed all the same


def test_an_impulse_frame_that_is_not_the_robots_is_refused_naming_it(tmp_path):
    text = (ROOT / "experiments" / "wu2019_table3.toml").read_text().replace('"wrist_ur_link"', '"wrist_link9"', 1)
    text = text.replace('"../tuned/', f'"{ROOT}/tuned/')  # the tuned files, from elsewhere
    (tmp_path / "bad.toml").write_text(text)
    with pytest.raises(ValueError, match="impulse frame 'wrist_link9'"):
        experiments.load(tmp_path / "bad.toml")


def test_a_cell_won_outright_weighs_as_a_large_win_not_an_infinite_one():
    """One cell where `better` scores 0 and one where `worse` does must not cancel to "1 [1, 1]"."""
    rng = np.random.default_rng(4)
    w = 1.0 + 0.05 * rng.random((5, 2))
    zero = np.zeros((5, 2))
    cells = [cell(zero, w), cell(w, zero), cell(0.5 * w, w)]
    per, pooled = stats.judge(cells, seed=1)
    assert [c.ratio for c in per[:2]] == [0.0, math.inf]
    assert pooled.ratio == pytest.approx(0.5 ** (1 / 3)) and pooled.verdict == stats.HOLDS
