"""The benchmark suite: population, determinism, resume, failures, user controllers."""

import csv
import signal
import subprocess
import sys
import time
import tomllib

import pytest
from conftest import ROOT, nuaa7_suite

import exorehab as ex
from exorehab import bench as S
from exorehab import metrics

TINY = (
    nuaa7_suite("tiny", 3, 3, 1.0)
    + """[[entries.tasks]]
name = "held"
held_out = true
kind = "Sinusoid"
joints = ["shoulder_fe"]
duration_s = 1.0
amplitude_deg = { shoulder_fe = 10.0 }
frequency_hz = 0.9
offset_deg = { shoulder_fe = 40.0, elbow_fe = 90.0 }
[[entries.controllers]]
name = "PID"
[[entries.controllers]]
name = "CTC"
[[entries.controllers]]
python = "user_controller:MyPD"
params = { kp = 150.0, kd = 15.0 }
[[entries.controllers]]
python = "user_controller:Broken"
"""
)


@pytest.fixture
def tiny(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "tests"))
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return S.load(path)


def read(path):
    with open(path, newline="") as f:
        return list(csv.reader(f))


def test_population_is_seeded_and_spread():
    pop = S.Population(size=200)
    a, b = S.population(pop, 1), S.population(pop, 1)
    assert [p.spec() for p in a] == [p.spec() for p in b]
    heights = [p.height_m for p in a]
    assert 1.45 <= min(heights) and max(heights) <= 2.05 and max(heights) - min(heights) > 0.2
    assert {p.sex for p in a} == {"F", "M"}
    assert any(p.spasticity for p in a) and any(p.tremor for p in a)
    with pytest.raises(ValueError, match="sum to 1"):
        S.Population(spasticity={"0": 0.5})


def test_results_do_not_depend_on_the_number_of_workers_and_failures_are_kept(tiny, tmp_path):
    one = S.run(tiny, tmp_path / "one", workers=1)
    two = S.run(tiny, tmp_path / "two", workers=2)
    assert one["runs"] == two["runs"] == 2 * 3 * 4
    for name in ("results.csv", "failures.csv", "results.parquet"):  # byte-identical exports
        assert (tmp_path / "one" / name).read_bytes() == (tmp_path / "two" / name).read_bytes()
    rows = read(tmp_path / "one" / "results.csv")[1:]
    assert {r[5] for r in rows} == {"PID", "CTC", "MyPD", "Broken"}  # the user's controllers are benchmarked
    failed = [r for r in rows if r[7] == "failed" and float(r[8]) == 1.0]
    assert {r[5] for r in failed} == {"Broken"} and len(failed) == 6
    reasons = read(tmp_path / "one" / "failures.csv")[1:]
    assert len(reasons) == 6 and all("broken on purpose" in r[-1] for r in reasons)
    board = (tmp_path / "one" / "leaderboard.md").read_text()
    assert "MyPD" in board and "| 3 / 0 / 0 / 3 |" in board and "(held out)" in board
    # The per-robot summary: each controller's mean rank over the two tasks' tables.
    tables = S.tables(tiny, tmp_path / "one" / "results.csv")
    assert [t.title for t in tables] == ["nuaa7 — held (held out)", "nuaa7 — sine"]
    (overall,) = S.summary(tables)
    ranks = {name: [int(r[0]) for t in tables for r in t.rows if r[1] == name] for name in ("PID", "Broken")}
    by_name = {row[0]: row for row in overall.rows}
    assert by_name["Broken"] == ["Broken", "4.00", "0", "2 of 2"]  # failed runs rank last
    assert float(by_name["PID"][1]) == sum(ranks["PID"]) / 2 and "## nuaa7: overall" in board
    assert "patients in these results" in board
    report = (tmp_path / "one" / "report.html").read_text()
    assert report.count("data:image/png;base64,") == 2 and "MyPD" in report


def test_the_overall_ranking_puts_controllers_that_ran_every_table_first():
    """A mean rank over one table is not comparable with a mean over several:
    a controller that ran in fewer tables follows those that ran in all."""
    one = S.Table("r", "r — a", ["rank", "controller"], [["1", "Rare"], ["2", "A"], ["3", "B"]])
    two = S.Table("r", "r — b", ["rank", "controller"], [["1", "B"], ["2", "A"]])
    (overall,) = S.summary([one, two])
    assert [row[0] for row in overall.rows] == ["A", "B", "Rare"]
    assert overall.rows[2] == ["Rare", "1.00", "1", "1 of 2"]
    assert "those in fewer than all 2 follow" in overall.title


def test_killing_the_command_and_rerunning_it_gives_the_same_results(tiny, tmp_path):
    import os
    import sqlite3

    suite_file = tmp_path / "tiny.toml"
    env = {"PYTHONPATH": os.pathsep.join([str(ROOT / "python"), str(ROOT / "tests")])}
    cmd = [sys.executable, "-m", "exorehab", "bench", str(suite_file), "--workers", "1"]

    proc = subprocess.Popen(
        [*cmd, "--out", str(tmp_path / "killed")], env={**os.environ, **env}, stdout=subprocess.DEVNULL
    )
    store = tmp_path / "killed" / "bench.sqlite"

    def finished():
        if not store.exists():
            return 0
        with sqlite3.connect(f"file:{store}?mode=ro", uri=True) as c:
            try:
                return c.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
            except sqlite3.OperationalError:  # its tables not made yet
                return 0

    deadline = time.time() + 120
    while time.time() < deadline and finished() < 5:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    assert 0 < finished() < 24, "the kill should land mid-way"
    subprocess.run(
        [*cmd, "--out", str(tmp_path / "killed")], env={**os.environ, **env}, check=True, capture_output=True
    )
    subprocess.run([*cmd, "--out", str(tmp_path / "clean")], env={**os.environ, **env}, check=True, capture_output=True)
    for name in ("results.csv", "failures.csv", "results.parquet"):
        assert (tmp_path / "killed" / name).read_bytes() == (tmp_path / "clean" / name).read_bytes()


def test_the_default_suite_is_valid_and_its_quick_form_covers_every_robot_and_controller():
    suite = S.load(ROOT / "suites" / "default.toml")
    runs = S.plan(suite, quick=True)
    assert {r["robot"] for r in runs} == {"nuaa7", "pam4", "ets_marse"}
    for e in suite.entries:
        assert {r["key"][4] for r in runs if r["robot"] == e.robot} == {c.key for c in e.controllers}
        assert any(t.held_out for t in e.tasks)


def test_tuning_is_reproducible_from_its_seed_and_writes_a_usable_controller_entry(tiny, tmp_path):
    import tomllib

    from exorehab import controllers
    from exorehab import tune as T

    a = T.tune(tiny, "CTC", "nuaa7", "sine", trials=4, seed=5, train=1, test=1)
    b = T.tune(tiny, "CTC", "nuaa7", "sine", trials=4, seed=5, train=1, test=1)
    assert a == b
    assert set(a["params"]) == set(T.SPACES["CTC"]) and not set(a["train_subjects"]) & set(a["test_subjects"])
    # Re-running the best gains reproduces the best trial (gains rounded to 5 digits).
    assert abs(a["train_tuned"] - a["best_trial"]) < 1e-3 * max(a["best_trial"], 1e-9)
    a["baseline_source"] = "library defaults"
    # Every TOML value type survives the file (booleans, lists, tables).
    odd = T.write({**a, "params": {**a["params"], "flag": True, "gains": [1.0, 2.0]}}, tmp_path / "odd.toml")
    assert tomllib.loads(odd.read_text())["controllers"][0]["params"]["flag"] is True
    written = tomllib.loads(T.write(a, tmp_path / "ctc.toml").read_text())
    # Scoring the written study again gives its recorded per-patient scores.
    again = T.rescore(tiny, tmp_path / "ctc.toml")
    assert again["test_scores_tuned"] == a["test_scores_tuned"] == written["tuning"]["test_scores_tuned"]
    assert len(a["test_scores_tuned"]) == 1 and again["train_default"] == a["train_default"]
    entry = written["controllers"][0]
    assert entry["label"] == "CTC-tuned" and "test patients" in entry["provenance"]
    assert written["tuning"]["test_tuned"] == a["test_tuned"] and written["tuning"]["metric"] == "rms_error"
    controllers.by_name(entry["name"], **entry["params"])
    # A suite (or experiment) file takes the tuned entry by reference, relative to itself.
    (tmp_path / "suites").mkdir()
    ref = TINY + '[[entries.controllers]]\nfrom = "../ctc.toml"\ntasks = ["held"]\n'
    (tmp_path / "suites" / "ref.toml").write_text(ref)
    tuned = S.load(tmp_path / "suites" / "ref.toml").entries[0].controllers[-1]
    assert (tuned.key, tuned.params, tuned.tasks) == ("CTC-tuned", entry["params"], ["held"])
    assert tuned.provenance.startswith("../ctc.toml: Optuna TPE")
    (tmp_path / "suites" / "ref.toml").write_text(ref.replace("../ctc.toml", "../nope.toml"))
    with pytest.raises(ValueError, match="nope.toml.*no such file"):
        S.load(tmp_path / "suites" / "ref.toml")
    with pytest.raises(ValueError, match="tunable"):
        T.tune(tiny, "ZeroTorque", "nuaa7", "sine", trials=1)
    with pytest.raises(ValueError, match="task"):
        T.tune(tiny, "CTC", "nuaa7", "nope", trials=1)


def test_a_dask_cluster_gives_the_local_results(tiny, tmp_path):
    from dask.distributed import Client, LocalCluster

    S.run(tiny, tmp_path / "local", workers=1)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        with Client(cluster) as client:
            res = S.run(tiny, tmp_path / "dask", client=client)
    assert res["ran"] == res["runs"] and res["failed"] == 6
    for name in ("results.csv", "failures.csv", "results.parquet"):
        assert (tmp_path / "dask" / name).read_bytes() == (tmp_path / "local" / name).read_bytes()


def test_tuning_compares_with_an_experiment_files_gains_when_asked(tiny):
    from exorehab import tune as T

    base = T.baseline_from(ROOT / "experiments" / "wu2019_table1.toml", "OBSMC")
    # The file takes OBSMC's gains from its tuned file by reference: those are the baseline.
    tuned = ex.schema.read_toml(ROOT / "tuned" / "experiments" / "wu2019_table1_OBSMC.toml", "tuned")
    assert base == tuned["controllers"][0]["params"]
    res = T.tune(tiny, "OBSMC", "nuaa7", "sine", trials=2, seed=1, train=1, test=1, baseline=base)
    assert res["baseline"] == base
    with pytest.raises(ValueError, match="no controller"):
        T.baseline_from(ROOT / "experiments" / "wu2019_table1.toml", "BFO")


SCENARIOS = """
name = "scenarios"
[population]
size = 2
[[entries]]
robot = "nuaa7"
scenario = { perturbation = 0.05 }
scenarios = { default = {}, heavy = { payload_kg = 1.0 } }
[[entries.tasks]]
name = "sine"
kind = "Sinusoid"
joints = ["shoulder_fe"]
duration_s = 1.0
amplitude_deg = { shoulder_fe = 20.0 }
frequency_hz = 0.5
[[entries.tasks]]
name = "heavy_sine"
scenarios = ["heavy"]
kind = "Sinusoid"
joints = ["shoulder_fe"]
duration_s = 1.0
amplitude_deg = { shoulder_fe = 10.0 }
frequency_hz = 0.5
[[entries.controllers]]
name = "PID"
[[entries.controllers]]
name = "CTC"
tasks = ["heavy_sine"]
"""


def test_named_scenarios_and_controller_tasks_decide_the_runs(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SCENARIOS)
    suite = S.load(path)
    keys = {(r["key"][1], r["key"][3], r["key"][4]) for r in S.plan(suite)}
    assert keys == {
        ("sine", "default", "PID"),
        ("sine", "heavy", "PID"),
        ("heavy_sine", "heavy", "PID"),
        ("heavy_sine", "heavy", "CTC"),
    }
    # Each named scenario is the base updated with its own fields.
    runs = {(r["key"][1], r["key"][3]): r["scenario"] for r in S.plan(suite)}
    assert runs[("sine", "default")] == {"perturbation": 0.05}
    assert runs[("heavy_sine", "heavy")] == {"perturbation": 0.05, "payload_kg": 1.0}
    # Quick mode keeps a controller that runs neither of the first tasks.
    quick = {r["key"][4] for r in S.plan(suite, quick=True)}
    assert quick == {"PID", "CTC"}
    for bad, match in (
        (SCENARIOS.replace('scenarios = ["heavy"]', 'scenarios = ["light"]'), "unknown scenarios.*light"),
        (SCENARIOS.replace('tasks = ["heavy_sine"]', 'tasks = ["nope"]'), "unknown tasks.*nope"),
        (SCENARIOS.replace("heavy = { payload_kg = 1.0 }", "heavy = { payload_kg = -1.0 }"), "heavy"),
        (SCENARIOS + SCENARIOS[SCENARIOS.index("[[entries]]") :], "robots .* must be unique"),
    ):
        path.write_text(bad)
        with pytest.raises(ValueError, match=match):
            S.load(path)


ACTIVE = """
name = "active"
[population]
size = 1
[[entries]]
robot = "ets_marse"
scenario = { perturbation = 0.05 }
scenarios = { default = {}, camera = { camera = true } }
[[entries.tasks]]
name = "push"
scenarios = ["default"]
kind = "Sinusoid"
duration_s = 1.5
amplitude_deg = 0.0
frequency_hz = 0.0
joints = ["shoulder_vertical_fe", "elbow_fe"]
patient = { preset = "healthy", path_offset_m = [[0.0, -0.05, 0.05]] }
[[entries.tasks]]
name = "reach"
scenarios = ["camera"]
kind = "CartesianWaypoints"
joints = ["shoulder_vertical_fe", "elbow_fe"]
waypoints_offset_m = [[0.05, -0.12, 0.10]]
speed_m_s = 0.15
hold_s = 0.1
[[entries.controllers]]
name = "BITDE-R"
mode = { kind = "intention", damping = 0.6, gain = 0.005 }
tasks = ["push"]
[[entries.controllers]]
name = "AVSMC"
params = { kf = 1000.0 }
tasks = ["reach"]
"""


def test_a_suite_run_is_the_trial_its_specs_describe(tmp_path):
    import numpy as np

    import exorehab as ex

    path = tmp_path / "a.toml"
    path.write_text(ACTIVE)
    suite = S.load(path)
    runs = {r["key"][1]: r for r in S.plan(suite)}
    # The active task: the controller's mode and the task's patient reach the simulation.
    run = runs["push"]
    _, rows, reason = S.execute(run)
    assert not reason
    robot = ex.robots.ets_marse()
    spec = suite.entries[0].tasks[0]
    trial = ex.simulate(
        robot,
        ex.controllers.BITDE_R(),
        spec.build(robot),
        subject=run["subject"],
        scenario=run["scenario"],
        seed=run["seed"],
        mode=ex.active.Intention(damping=0.6, gain=0.005),
        patient=spec.patient.build(robot),
    )
    got = {m: v for j, m, v in rows if j == "all"}
    assert got["intention_error_m"] == metrics.rms_error_norm(trial.intended - trial.x)
    assert np.isclose(got["rms_torque"], metrics.rms_torque_norm(trial.tau), rtol=0, atol=0)
    # The named scenario's camera reaches the simulation too.
    _, rows, reason = S.execute(runs["reach"])
    assert not reason and "rms_camera_error_m" in {m for _, m, _ in rows}
    # The leaderboard ranks each task by its own tracking error.
    S.run(suite, tmp_path / "out", workers=1)
    board = (tmp_path / "out" / "leaderboard.md").read_text()
    assert "## ets_marse — push" in board and "intention error median (m)" in board
    assert "## ets_marse (camera) — reach" in board and "‖e_x‖_RMS median (m)" in board


def test_the_tuning_split_is_disjoint_and_spans_the_impairments():
    from exorehab import subjects
    from exorehab import tune as T

    people = S.population(S.Population(size=18), 11)
    train, test = T.split(people, 6)
    assert len(train) == 6 and len(test) == 12
    assert {p.name for p in train} | {p.name for p in test} == {p.name for p in people}
    assert not {p.name for p in train} & {p.name for p in test}

    def reflex(p):
        return subjects.ASHWORTH[p.spasticity][0] if p.spasticity else 0.0

    # Training patients reach from the mildest third to the most impaired third.
    ordered = sorted(reflex(p) for p in people)
    assert min(map(reflex, train)) <= ordered[5] and max(map(reflex, train)) >= ordered[12]
    assert T.split(people, 6) == (train, test)


def test_a_cartesian_run_is_lost_by_its_handle_not_by_null_space_drift():
    from types import SimpleNamespace

    import numpy as np

    path = S.SuiteTask(name="c", kind="CartesianWaypoints", joints=["elbow_fe"], waypoints_offset_m=[(0, 0, 0.1)])
    joints = S.SuiteTask(name="j", kind="Sinusoid", joints=["elbow_fe"], duration_s=1.0)
    q_des, drifted = np.zeros((2, 7)), np.zeros((2, 7))
    drifted[-1, 6] = 0.8  # the wrist far from the joint reference
    x_des = np.zeros((2, 6))
    on_target = SimpleNamespace(q_des=q_des, q=drifted, x_des=x_des, x=np.full((2, 3), 0.01))
    off_target = SimpleNamespace(q_des=q_des, q=q_des, x_des=x_des, x=np.array([[0, 0, 0], [0.0, 0.0, 0.11]]))
    assert not metrics.lost(path, on_target) and metrics.lost(path, off_target)
    assert metrics.lost(joints, on_target) and not metrics.lost(joints, off_target)


def test_nominal_tuning_is_reproducible_and_writes_a_usable_entry(tmp_path):
    """exorehab tune NAME --nominal: the registry's space, on the robot alone,
    reproducible from its seed, written as a controller entry experiment files take."""
    from exorehab import experiments
    from exorehab import tune as T

    exp = experiments.load(ROOT / "experiments" / "wu2019_table1.toml")
    a = T.nominal.optimise(exp, "OBSMC", trials=3, seed=1, duration=0.5)
    b = T.nominal.optimise(exp, "OBSMC", trials=3, seed=1, duration=0.5)
    assert a == b and set(a["params"]) == set(ex.controllers.search_space("OBSMC"))
    for k, (lo, hi) in ex.controllers.search_space("OBSMC").items():
        assert lo <= a["params"][k] <= hi
    path = T.nominal.write(a, tmp_path / "OBSMC_nominal.toml")
    entry = experiments.ControllerSpec.model_validate(tomllib.loads(path.read_text())["controllers"][0])
    assert entry.name == "OBSMC" and entry.params == a["params"]
    with pytest.raises(ValueError, match="no search space"):
        T.nominal.optimise(exp, "ZeroTorque", trials=1)


def _trial(n=1000, joints=2, **over):
    """A synthetic trial of n samples over 1 s, on its reference unless told."""
    from types import SimpleNamespace

    import numpy as np

    t = np.linspace(0.0, 1.0, n)
    q_des = np.column_stack([0.3 * np.sin(2 * np.pi * t)] * joints)
    fields = dict(t=t, q_des=q_des, q=q_des.copy(), x=np.zeros((n, 3)), x_des=np.zeros((n, 9)))
    fields["tau"] = fields["command"] = np.zeros((n, joints))
    fields.update(over)
    return SimpleNamespace(**fields)


class _Robot:
    lower, upper, effort_limit = [-2.0, -2.0], [2.0, 2.0], [10.0, 10.0]


def test_instability_is_judged_over_the_whole_trial_not_its_last_sample():
    """Reliability issue, item 6: "unstable" was the last sample only."""
    import numpy as np

    joint = S.SuiteTask(name="j", kind="Sinusoid", joints=["elbow_fe"], duration_s=1.0)
    path = S.SuiteTask(name="c", kind="CartesianWaypoints", joints=["elbow_fe"], waypoints_offset_m=[(0, 0, 0.1)])
    robot = _Robot()
    assert metrics.instability(joint, _trial(), robot) == ""
    # Swung 1.5 rad off mid-trial, back on the reference at the end.
    q = _trial().q_des.copy()
    q[400:500, 0] += 1.5
    assert metrics.instability(joint, _trial(q=q), robot) == "joint 0 1.5 rad off its reference (bound 1.0 rad)"
    # A step's own jump is not the controller's error; 1 rad more is.
    step = np.zeros((1000, 2))
    step[500:, 0] = 1.2
    lag = np.zeros((1000, 2))
    lag[500:, 0] = 1.2 * (1 - np.exp(-np.arange(500) / 20.0))
    assert not metrics.lost(joint, _trial(q_des=step, q=lag), robot)
    spike = lag.copy()
    spike[700, 0] -= 1.1  # 1.1 rad off: within 1 rad beyond the step's 1.2
    assert not metrics.lost(joint, _trial(q_des=step, q=spike), robot)
    spike[700, 0] -= 1.2
    assert "joint 0 2.3 rad off" in metrics.instability(joint, _trial(q_des=step, q=spike), robot)
    # Through an end stop: 0.3 rad beyond the range while its reference is too.
    far = np.full((1000, 2), 2.3)
    assert "outside its range" in metrics.instability(joint, _trial(q_des=far, q=far), robot)
    # Saturated nearly all the time: a sign only when far off too.
    pinned = np.full((1000, 2), 10.0)
    assert not metrics.lost(joint, _trial(command=pinned, q=_trial().q_des + 0.01), robot)
    assert "saturated 100%" in metrics.instability(joint, _trial(command=pinned, q=_trial().q_des + 0.2), robot)
    assert not metrics.lost(joint, _trial(command=pinned, q=_trial().q_des + 0.2))  # no robot, no limits
    # Ends lost over the last tenth, or diverging, whatever the last sample.
    off = _trial().q_des + np.linspace(0, 1, 1000)[:, None] ** 8 * 0.45
    off[-1] = _trial().q_des[-1]
    assert "diverging" in metrics.instability(joint, _trial(q=off), robot)
    drift = _trial().q_des.copy()
    drift[900:-1, 0] += 0.6
    assert "over its last tenth" in metrics.instability(joint, _trial(q=drift), robot)
    nan = _trial().q.copy()
    nan[10, 1] = np.nan
    assert metrics.instability(joint, _trial(q=nan), robot) == "non-finite q"
    # A Cartesian path: the handle decides, plus the range.
    x = np.zeros((1000, 3))
    x[300:310, 2] = 0.3
    assert "handle 0.3 m off" in metrics.instability(path, _trial(x=x), robot)
    assert not metrics.lost(path, _trial(q=_trial().q + 0.8), robot)  # null-space drift


UNSTABLE = """
name = "unstable"
[population]
size = 1
[[entries]]
robot = "ets_marse"
scenario = { perturbation = 0.05 }
# push: the plant by RK4 at 10 kHz, where the 1e9 N push leaves the state finite (the judgement of a
# finished but lost run is tested; with the default plant the state overflows and the run is a failure).
[entries.scenarios]
rate100 = { control_rate_hz = 100.0 }
push = { plant_rate_hz = 10000.0, plant_integrator = "rk4", disturbances = [
    { kind = "impulse", time = 0.5, wrench = [1e9, 0.0, 0.0, 0.0, 0.0, 0.0] } ] }
[[entries.tasks]]
name = "elbow"
kind = "ConstantSpeed"
joints = ["elbow_fe", "forearm_ps"]
duration_s = 3.0
speed_deg_s = { elbow_fe = 48.0, forearm_ps = 48.0 }
low_deg = { elbow_fe = 30.0, forearm_ps = -60.0 }
high_deg = { elbow_fe = 110.0, forearm_ps = 60.0 }
[[entries.controllers]]
name = "BITDE-R"
label = "BITDE-R-hot"
params = { k1 = 1e4, k2 = 1e4 }
[[entries.controllers]]
name = "BITDE-R"
"""


def test_the_testers_unstable_runs_are_unstable_and_working_ones_are_not(tmp_path):
    """Reliability issue, item 6: BITDE-R with k1 = k2 = 1e4 at 100 Hz on an Ashworth-4
    patient, saturated 2.99 of 3 s, and a 1e9 N push were reported stable."""
    import numpy as np

    from exorehab import experiments

    (tmp_path / "u.toml").write_text(UNSTABLE)
    suite = S.load(tmp_path / "u.toml")
    entry = suite.entries[0]
    robot = ex.robots.ets_marse()

    def judged(controller, scenario, patient, seed):
        run = S.make_run(suite, entry, entry.tasks[0], patient, controller, scenario)
        run["seed"] = seed  # a seed where the last sample happens to be near the reference
        _, rows, reason = S.execute(run)
        # The same trial, to look at it.
        spec = entry.tasks[0]
        task = spec.build(robot)
        scen = experiments.trial_scenario(run["scenario"], spec, robot, task)
        trial = ex.simulate(robot, controller.build(), task, subject=patient, scenario=scen, seed=seed)
        return reason, {m: v for j, m, v in rows if j == "all"}, trial

    hot, default = entry.controllers
    a4 = ex.subjects.Subject("M", 1.70, 70.0, name="A4", spasticity="4")
    reason, values, trial = judged(hot, "rate100", a4, 3617882105153068840)
    assert not reason and values["saturation_time_s"] > 2.9 and values["rms_error"] > 0.5
    assert np.abs(trial.q_des[-1] - trial.q[-1]).max() < metrics.LOST_JOINT_RAD, "the last sample alone looks fine"
    assert values["unstable"] == 1.0
    # Which whole-trial judgement speaks first moves with the plant (with ETS-MARSE's plant at 2 kHz the peak
    # error, 1.18 rad, is checked before the saturation); the saturation one alone is tested above.
    why = metrics.instability(entry.tasks[0], trial, robot)
    assert why.startswith("saturated 100% of the trial") or "rad off its reference" in why, why
    b4 = ex.subjects.Subject("M", 1.77, 75.0, name="B4", spasticity="4")
    reason, values, trial = judged(default, "push", b4, 1)
    assert not reason and np.abs(trial.q_des - trial.q).max() > 10
    assert values["unstable"] == 1.0
    # With its last sample put back on the reference (so that sample alone looks fine), the run is still
    # judged lost: the judgement looks at the whole trial. (A seed where that happens by chance changed
    # with every rounding-level change of the plant.)
    trial.q[-1] = trial.q_des[-1]
    trial.q_meas[-1] = trial.q_des[-1]
    assert np.abs(trial.q_des[-1] - trial.q[-1]).max() <= metrics.LOST_JOINT_RAD
    assert metrics.instability(entry.tasks[0], trial, robot) != ""
    reason, values, _ = judged(default, "rate100", a4, 1)
    assert not reason and values["unstable"] == 0.0, "the default gains at 100 Hz work"


def test_well_tuned_default_suite_runs_stay_stable():
    suite = S.load(ROOT / "suites" / "default.toml")
    picks = {("nuaa7", "NABSMC-tuned"), ("pam4", "AFSMC-tuned"), ("ets_marse", "BITDE-R-tuned")}
    runs = [r for r in S.plan(suite, quick=True) if (r["robot"], r["key"][4]) in picks and r["key"][2] == "P000"]
    assert len(runs) == 7
    for run in runs:
        _, rows, reason = S.execute(run)
        assert not reason and dict((m, v) for _, m, v in rows)["unstable"] == 0.0, run["key"]


def test_saved_trials_hold_every_run_and_give_back_its_results(tiny, tmp_path):
    """`exorehab bench --save-trials`: a file per run, from which its results.csv row is recomputed."""
    from exorehab.bench.run import trial_file

    res = S.run(tiny, tmp_path / "b", workers=2, save_trials=True)
    files = sorted((tmp_path / "b" / "trials").glob("*.parquet"))
    assert len(files) == res["runs"] - res["failed"] and not list((tmp_path / "b" / "trials").glob(".*"))
    rows = [r for r in read(tmp_path / "b" / "results.csv")[1:] if r[7] == "rms_error" and r[6] == "all"]
    checked = 0
    for r in rows:
        key = (r[1], r[2], r[3], r[4], r[5])  # robot, task, subject, scenario, controller
        path = tmp_path / "b" / "trials" / trial_file(key)
        if r[5] == "Broken":
            assert not path.exists()  # a failed run has no trial
            continue
        trial = ex.load_trial(path)
        value = ex.metrics.rms_error_norm(trial.q_des - trial.q_meas)
        assert value == pytest.approx(float(r[8]), rel=1e-9), key
        checked += 1
    assert checked >= 12
