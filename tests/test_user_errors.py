"""A user's mistake is refused before any work, in one line naming the file,
the field, the value and what is allowed; a trial that fails loses only
itself (issue 15: each test names its item).

1. Failed trials are recorded, the finished ones kept (item 8).
2. Checks before the work: output folders, metric names (item 9).
3. Files a user names: regular files only, bounded, UTF-8 (item 10).
4. Cartesian paths out of reach are refused by every IK (item 13).
5. Subject fields are checked when made (item 14).
6. The command line: one line and exit status 2, --debug (item 17).
7. ``exorehab tune`` never overwrites without --force (item 18).
"""

import csv
import errno
import math
import os
import re
import subprocess
import sys

import numpy as np
import pytest
from conftest import PAM4_ELBOW, ROOT

import exorehab as ex
from exorehab import bench, experiments, schema, tune

# A small experiment on PAM-4 (100 Hz control, 1 kHz plant): fast trials.
TINY = (
    """
name = "tiny"
document = "test"
title = "a tiny experiment"
robot = "pam4"
subjects = ["chen2020"]
metrics = ["mae_deg"]
statistics = { population = 0 }  # the file's subject alone: the counts below are the file's trials
"""
    + PAM4_ELBOW
)

UNSTABLE_TASK = """
[[tasks]]
name = "unstable"
kind = "Sinusoid"
duration_s = 1.0
amplitude_deg = { elbow_fe = 10.0 }
frequency_hz = 1e6
offset_deg = { elbow_fe = 45.0 }
joints = ["elbow_fe"]
"""


def write(tmp_path, text, name="exp.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def cli(*args, cwd=None):
    """``exorehab ARGS`` in a subprocess: (exit status, stdout, stderr)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT / "python"), "COLUMNS": "200"}
    done = subprocess.run(
        [sys.executable, "-m", "exorehab", *map(str, args)], capture_output=True, text=True, env=env, cwd=cwd
    )
    return done.returncode, done.stdout, done.stderr


def rows(path):
    with open(path, newline="") as f:
        return list(csv.reader(f))


# --------------------------------------------------------------------------
# 1. Failed trials are recorded, the finished ones kept (item 8)
# --------------------------------------------------------------------------


def test_an_unstable_trial_is_recorded_and_the_finished_ones_are_kept(tmp_path):
    """Item 8: a second task at 1 MHz made the plant unstable and lost the
    whole experiment (no metrics.csv even for the finished trials)."""
    exp = experiments.load(write(tmp_path, TINY + UNSTABLE_TASK))
    res = experiments.run(exp, tmp_path / "out")
    metrics_rows = rows(tmp_path / "out" / "metrics.csv")
    assert {(r[1], r[3]) for r in metrics_rows[1:]} == {("elbow", "CTC"), ("elbow", "PDGravity")}
    failed = rows(tmp_path / "out" / "failures.csv")
    assert failed[0] == ["experiment", "task", "subject", "controller", "reason"]
    assert [(r[1], r[3]) for r in failed[1:]] == [("unstable", "CTC"), ("unstable", "PDGravity")]
    assert all("unstable trial" in r[4] for r in failed[1:])
    assert [f[1] for f in res["failures"]] == ["unstable", "unstable"]
    report = (tmp_path / "out" / "report.md").read_text()
    assert "## Failed trials (2" in report and "unstable" in report
    assert list((tmp_path / "out").glob("tiny_elbow_chen2020.png"))  # the finished task's figure


def test_the_command_line_exits_1_when_a_trial_failed_and_says_where(tmp_path):
    path = write(tmp_path, TINY + UNSTABLE_TASK)
    status, out, err = cli("run", path, "--out", tmp_path / "out")
    assert status == 1, err
    assert "2 trials failed" in out and "failures.csv" in out and "unstable trial" in out
    assert (tmp_path / "out" / "metrics.csv").exists()
    status, out, err = cli("run", write(tmp_path, TINY, "fine.toml"), "--out", tmp_path / "fine")
    assert status == 0, err
    assert rows(tmp_path / "fine" / "failures.csv") == [["experiment", "task", "subject", "controller", "reason"]]


def test_a_bug_in_a_trial_still_leaves_metrics_csv_of_the_finished_ones(tmp_path, monkeypatch):
    """Anything but a trial's failure is raised (a bug), after what finished is written."""
    runner = sys.modules["exorehab.experiments.run"]  # the module (the package's `run` is its function)
    exp = experiments.load(write(tmp_path, TINY))
    real = runner.simulate
    calls = []

    def second_breaks(*args, **kw):
        calls.append(1)
        if len(calls) == 2:
            raise KeyError("a bug")
        return real(*args, **kw)

    monkeypatch.setattr(runner, "simulate", second_breaks)
    with pytest.raises(KeyError):
        experiments.run(exp, tmp_path / "out")
    assert {r[3] for r in rows(tmp_path / "out" / "metrics.csv")[1:]} == {"CTC"}


def test_a_task_the_robot_cannot_follow_is_refused_before_the_first_trial(tmp_path):
    """The same class: a task leaving the joint range failed every trial; now the file is refused first."""
    text = TINY.replace("amplitude_deg = { elbow_fe = 10.0 }", "amplitude_deg = { elbow_fe = 170.0 }")
    exp = experiments.load(write(tmp_path, text))
    with pytest.raises(ValueError, match=r"task 'elbow'.*leaves the range of joint 'elbow_fe'"):
        experiments.run(exp, tmp_path / "out")
    assert not (tmp_path / "out" / "metrics.csv").exists()


# --------------------------------------------------------------------------
# 2. Checks before the work (item 9)
# --------------------------------------------------------------------------


def test_an_empty_out_is_an_error_not_the_current_folder(tmp_path):
    """Item 9: ``--out ""`` wrote into the current folder."""
    exp = experiments.load(write(tmp_path, TINY))
    with pytest.raises(ValueError, match="empty path"):
        experiments.run(exp, "")
    status, _, err = cli("run", tmp_path / "exp.toml", "--out", "", cwd=tmp_path)
    assert status == 2 and "--out folder: an empty path" in err, err
    assert not list(tmp_path.glob("*.png"))


def test_an_output_folder_that_cannot_be_written_is_refused_before_the_first_trial(tmp_path, monkeypatch):
    """Item 9: a read-only --out failed after every trial had run."""
    exp = experiments.load(write(tmp_path, TINY))
    (tmp_path / "a_file").write_text("")
    with pytest.raises(ValueError, match="a_file: the output folder is a file"):
        experiments.run(exp, tmp_path / "a_file")
    with pytest.raises(ValueError, match="cannot make the output folder: Not a directory"):
        experiments.run(exp, tmp_path / "a_file" / "below")
    ran = []
    monkeypatch.setattr(sys.modules["exorehab.experiments.run"], "simulate", lambda *a, **k: ran.append(1))

    def read_only(*args, **kwargs):
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(schema.tempfile, "mkstemp", read_only)  # what a read-only file system answers
    with pytest.raises(ValueError, match="cannot write in the output folder: Read-only file system"):
        experiments.run(exp, tmp_path / "ro")
    assert not ran, "no trial ran"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes in a read-only folder")
def test_a_read_only_output_folder_is_refused(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        with pytest.raises(ValueError, match="cannot write in the output folder"):
            schema.output_dir(ro, "output folder")
    finally:
        ro.chmod(0o755)


@pytest.mark.parametrize(
    ("replace", "by", "needle"),
    [
        ('metrics = ["mae_deg"]', 'metrics = ["mae_degs"]', r"metrics: unknown \['mae_degs'\]"),
        ('metrics = ["mae_deg"]', 'metrics = ["rise_time"]', r"no task gives \['rise_time'\]"),
        ('subjects = ["chen2020"]', 'subjects = ["chen2021"]', "subject 'chen2021'"),
        ('joints = ["elbow_fe"]', 'joints = ["elbow"]', "unknown joint 'elbow'"),
        ('name = "PDGravity"', 'name = "CTC"', r"controller names must be unique .*\['CTC'\]"),
    ],
)
def test_names_metrics_subjects_and_joints_are_checked_when_the_file_is_loaded(tmp_path, replace, by, needle):
    """Item 9: an unknown metric was silently ignored; the same class: a bad
    subject, joint or a duplicate name failed only when its trial came."""
    with pytest.raises(ValueError, match=needle):
        experiments.load(write(tmp_path, TINY.replace(replace, by)))


def test_claims_and_published_values_name_known_metrics_and_tasks(tmp_path):
    claim = '\n[[claims]]\nbetter = "CTC"\nworse = "PDGravity"\nmetrics = ["mae"]\n'
    with pytest.raises(ValueError, match=r"unknown metrics \['mae'\]"):
        experiments.load(write(tmp_path, TINY + claim))
    claim = claim.replace('["mae"]', '["mae_deg"]\ntasks = ["nope"]')
    with pytest.raises(ValueError, match=r"no such tasks \['nope'\]"):
        experiments.load(write(tmp_path, TINY + claim))
    published = 'published = [{ task = "elbow", subject = "chen2020", controller = "CTC", joint = "elbow_fe", '
    text = TINY.replace('metrics = ["mae_deg"]', f'metrics = ["mae_deg"]\n{published}metric = "maeX", value = 1.0 }}]')
    with pytest.raises(ValueError, match="unknown metric 'maeX'"):
        experiments.load(write(tmp_path, text))


def test_seeds_past_the_cores_u64_are_refused_naming_the_seed(tmp_path):
    """Item 17: seed ≥ 2⁶⁴ was an OverflowError without the name."""
    r = ex.robots.pam4()
    task = ex.tasks.Sinusoid(r, {"elbow_fe": 0.1}, 0.5, offset_rad={"elbow_fe": 0.8}, duration_s=0.05)
    for bad in (2**64, -1, 1.5, "0", True, None):
        with pytest.raises(ValueError, match=r"seed: .* must be an integer in \[0, 2\*\*64 - 1\]"):
            ex.simulate(r, ex.controllers.CTC(), task, seed=bad)
    assert ex.simulate(r, ex.controllers.CTC(), task, seed=2**64 - 1).q.shape[1] == 4
    assert ex.simulate(r, ex.controllers.CTC(), task, seed=np.uint64(7)).q.shape[1] == 4
    with pytest.raises(ValueError, match="seed = 18446744073709551616: Input should be less than or equal"):
        experiments.load(write(tmp_path, TINY.replace('robot = "pam4"', 'robot = "pam4"\nseed = 18446744073709551616')))
    text = TINY.replace('robot = "pam4"', 'robot = "pam4"\nseed = 18446744073709551615\nrepetitions = 2')
    with pytest.raises(ValueError, match="passes the largest seed"):
        experiments.load(write(tmp_path, text))
    with pytest.raises(ValueError, match="seed"):
        ex.runtime.Session(r, ex.controllers.CTC(), task, seed=2**64)


# --------------------------------------------------------------------------
# 3. Files a user names (item 10)
# --------------------------------------------------------------------------


def fifo(tmp_path, name="pipe.toml"):
    path = tmp_path / name
    os.mkfifo(path)
    return path


@pytest.mark.parametrize("kind", ["char device", "fifo", "directory", "too big", "binary"])
def test_only_bounded_regular_text_files_are_read(tmp_path, kind):
    """Item 10: /dev/zero was read until memory ran out; a FIFO blocked."""
    path, needle = {
        "char device": (lambda: "/dev/zero", "is a character device"),
        "fifo": (lambda: fifo(tmp_path), r"is a FIFO \(named pipe\)"),
        "directory": (lambda: tmp_path, "is a directory"),
        "too big": (lambda: write(tmp_path, "#" * (schema.MAX_TEXT_BYTES + 1)), "larger than 4194304 bytes"),
        "binary": (lambda: write(tmp_path, ""), "not UTF-8 text"),
    }[kind]
    path = path()
    if kind == "binary":
        path.write_bytes(b"name = '\xff\xfe'\n")
    with pytest.raises(ValueError, match=needle) as info:
        experiments.load(path)
    assert str(path) in str(info.value) and "experiment file" in str(info.value)


def test_every_reader_of_user_files_goes_through_the_helper(tmp_path):
    """Item 10, everywhere a file is read: suites, scenarios, tuned files,
    ``from =``, task files, recordings, URDF files on the command line."""
    pipe = fifo(tmp_path)
    with pytest.raises(ValueError, match="suite file is a FIFO"):
        bench.load(pipe)
    with pytest.raises(ValueError, match="scenario file is a FIFO"):
        ex.Scenario.load(str(pipe))
    with pytest.raises(ValueError, match="file is a FIFO"):
        tune.baseline_from(pipe, "CTC")
    with pytest.raises(ValueError, match="tuned-gains file is a FIFO"):
        tune.rescore(None, pipe)
    with pytest.raises(ValueError, match="recording file is a FIFO"):
        ex.log.read(pipe)
    with pytest.raises(ValueError, match="recording file is a character device"):
        ex.log.read("/dev/zero")
    for target in ("/dev/zero", pipe, "bin.toml"):
        (tmp_path / "bin.toml").write_bytes(bytes(range(256)))
        text = TINY.replace('name = "PDGravity"', f"from = '{target}'")
        with pytest.raises(ValueError, match=r"exp.toml: controller from = .*(character device|FIFO|not UTF-8)"):
            experiments.load(write(tmp_path, text))
    status, _, err = cli("info", "/dev/zero.urdf")
    assert status == 2 and "no such URDF file" in err, err
    os.mkfifo(tmp_path / "robot.urdf")
    status, _, err = cli("info", tmp_path / "robot.urdf")
    assert status == 2 and "URDF file is a FIFO" in err, err
    status, _, err = cli("session", "run", "--task", pipe)
    assert status == 2 and "task file is a FIFO" in err, err


def test_a_utf8_byte_order_mark_is_accepted(tmp_path):
    """Item 17: a BOM (some Windows editors write one) made TOML 'Invalid statement'."""
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + TINY.encode())
    assert experiments.load(path) == experiments.load(write(tmp_path, TINY))


def test_a_binary_from_file_names_both_files(tmp_path):
    """Item 17: a binary file in from = was a bare UnicodeDecodeError."""
    (tmp_path / "gains.toml").write_bytes(b"\x00\xd0\x01binary")
    text = TINY.replace('name = "PDGravity"', 'from = "gains.toml"')
    with pytest.raises(ValueError, match=r"exp.toml: controller from = 'gains.toml': .*gains.toml: .*not UTF-8 text"):
        experiments.load(write(tmp_path, text))


# --------------------------------------------------------------------------
# 4. Cartesian paths out of reach (item 13)
# --------------------------------------------------------------------------


@pytest.mark.parametrize("ik", ["dls", "pinv", "hik", "pik"])
def test_every_ik_refuses_a_target_out_of_reach(ik):
    """Item 13: ik="dls" accepted a target 0.5 m beyond the hand's reach and
    stopped short of it; pinv, hik and pik refused it."""
    r = ex.robots.ets_marse()
    far = [list(r.fk(ex.robots.home(r))[:3, 3] + [0.5, 0.0, 0.0])]
    with pytest.raises(ValueError, match="unreachable|singularity"):
        task = ex.tasks.CartesianWaypoints(r, far, ik=ik)
        task.sample(r, [0.0], 5e-4)
    if ik == "dls":
        with pytest.raises(ex.Unreachable, match=r"the DLS solution is 0\.\d+ m from the path"):
            ex.simulate(r, ex.controllers.CTC(), ex.tasks.CartesianWaypoints(r, far, ik=ik))


def test_dls_follows_a_reachable_path_within_the_tolerance():
    r = ex.robots.ets_marse()
    x0 = r.fk(ex.robots.home(r))[:3, 3]
    task = ex.tasks.CartesianWaypoints(r, [x0 + [0.05, -0.12, 0.10], x0 + [0.10, -0.02, 0.16]], ik="dls")
    t = np.arange(0.0, 10.0, 0.01)
    s = task.sample(r, t, 5e-4)
    off = [np.linalg.norm(r.fk(q)[:3, 3] - x[:3]) for q, x in zip(s["q"], s["x"], strict=True)]
    assert max(off) < ex.tasks.DLS_REACH_TOL_M / 10


# --------------------------------------------------------------------------
# 5. Subject fields (item 14)
# --------------------------------------------------------------------------

S = ex.subjects


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: S.Spasticity(gain=-5), "gain"),
        (lambda: S.Spasticity(gain=math.nan), "gain"),
        (lambda: S.Spasticity(gain=100.0), "gain"),
        (lambda: S.Spasticity(threshold=math.nan), "threshold"),
        (lambda: S.Spasticity(threshold=-1.0), "threshold"),
        (lambda: S.Spasticity(stretch_direction=0), "stretch_direction"),
        (lambda: S.Spasticity(stretch_direction=0.5), "stretch_direction"),
        (lambda: S.Spasticity(joint=3), "joint"),
        (lambda: S.Spasticity(gain="high"), "gain"),
        (lambda: S.Voluntary((0.1,), move_time=-1), "move_time"),
        (lambda: S.Voluntary((0.1,), move_time=0), "move_time"),
        (lambda: S.Voluntary((0.1,), stiffness=-100), "stiffness"),
        (lambda: S.Voluntary((0.1,), damping=1e9), "damping"),
        (lambda: S.Voluntary((0.1,), start=math.inf), "start"),
        (lambda: S.Voluntary((math.nan,)), "target"),
        (lambda: S.Voluntary(()), "target"),
        (lambda: S.Tremor(frequency="6"), "frequency"),
        (lambda: S.Tremor(joints="elbow_fe"), "joints"),
        (lambda: S.Subject("M", 1.75, 70, damping=1e9), "damping"),
        (lambda: S.Subject("M", 1.75, 70, stiffness=-100), "stiffness"),
        (lambda: S.Subject("M", 1.75, 70, stiffness=math.inf), "stiffness"),
        (lambda: S.Subject("M", "tall", 70), "height_m"),
        (lambda: S.Subject("M", 1.75, 70, forearm_m="x"), "forearm_m"),
        (lambda: S.Subject(1, 1.75, 70), "sex"),
        (lambda: S.Subject("M", 1.75, 70, spasticity=["2"]), "spasticity"),
        (lambda: S.Subject("M", 1.75, 70, spasticity=2), "spasticity"),
        (lambda: S.Subject("M", 1.75, 70, tremor=6.0), "tremor"),
        (lambda: S.Subject("M", 1.75, 70, voluntary=(0.1,)), "voluntary"),
    ],
)
def test_subject_fields_are_checked_when_made_naming_the_field(make, field):
    """Item 14: gain −5, threshold NaN, stretch_direction 0, move_time −1 and
    stiffness −100 were accepted; damping 1e9 failed in the trial as
    "argument 'tau': entry 0 is inf"."""
    with pytest.raises(ValueError, match=field):
        make()


def test_a_subjects_joints_are_checked_against_the_robot_naming_the_field():
    r = ex.robots.pam4()
    task = ex.tasks.Sinusoid(r, {"elbow_fe": 0.1}, 0.5, offset_rad={"elbow_fe": 0.8}, duration_s=0.05)
    for person, needle in (
        (S.Subject("M", 1.75, 70, tremor=S.Tremor(joints=("wrist_fe",))), "tremor: joints: 'wrist_fe'"),
        (S.Subject("M", 1.75, 70, spasticity=S.Spasticity(joint="wrist_fe")), "spasticity: joint: 'wrist_fe'"),
        (S.Subject("M", 1.75, 70, voluntary=S.Voluntary((0.1,) * 7)), "voluntary: target has 7 angles"),
    ):
        with pytest.raises(ValueError, match=needle):
            ex.simulate(r, ex.controllers.CTC(), task, subject=person)


def test_subjects_at_the_bounds_run_finite_on_every_robot():
    """The viscous bounds together (passive + voluntary damping + reflex gain) keep every plant integrable."""
    for name in ex.BUILTIN_ROBOTS:
        r = ex.robots.by_name(name)
        person = S.stiffest(r)
        task = ex.tasks.Sinusoid(r, {"elbow_fe": 0.2}, 1.0, duration_s=0.5)
        trial = ex.simulate(r, ex.controllers.PDGravity(), task, subject=person)
        assert np.all(np.isfinite(trial.q)) and np.all(np.isfinite(trial.tau)), name


# --------------------------------------------------------------------------
# 6. The command line (item 17)
# --------------------------------------------------------------------------


def test_a_user_error_is_one_line_exit_2_and_debug_shows_the_traceback(tmp_path):
    """Item 17: every user error was a 30–70 line traceback."""
    bad = write(tmp_path, TINY.replace("frequency_hz = 0.5", 'frequency_hz = "high"'))
    status, _, err = cli("run", bad, "--out", tmp_path / "out")
    assert status == 2
    assert err.count("\n") == 1 and "Traceback" not in err, err
    expected = f"exorehab: error: {bad}: tasks[0]: frequency_hz = 'high': text, not a number"
    assert err.startswith(expected), err
    status, _, err = cli("--debug", "run", bad, "--out", tmp_path / "out")
    assert status == 2 and "Traceback (most recent call last)" in err
    assert err.rstrip().splitlines()[-1].startswith(expected)
    status, _, err = cli("run", bad, "--out", tmp_path / "out", "--debug")  # anywhere on the line
    assert status == 2 and "Traceback" in err


@pytest.mark.parametrize(
    ("replace", "by", "needle"),
    [
        # A gain that is no number: the controller, the parameter and the value.
        (
            'name = "CTC"',
            'name = "CTC"\nparams = { kp = "high" }',
            "controllers[0] (CTC): CTC: parameter 'kp' must be a number, numbers or a flag, got 'high'",
        ),
        ('robot = "pam4"', 'robot = "pam4"\nseed = 18446744073709551616', "seed = 18446744073709551616"),
        ("duration_s = 1.0", "duration_s = -1.0", "tasks[0].duration_s = -1.0: Input should be greater than 0"),
        ('metrics = ["mae_deg"]', 'metrics = ["mae_deg"]\ncolour = "red"', "colour = 'red': Extra inputs"),
        ("[[tasks]]", '[scenario]\npayload_kg = "x"\n\n[[tasks]]', "scenario: payload_kg = 'x': text, not a number"),
    ],
)
def test_unclear_messages_now_name_the_field_and_the_value(tmp_path, replace, by, needle):
    """Item 17: kp = "high" said "could not convert string to float"; the
    others were pydantic's multi-line reports."""
    text = TINY.replace(replace, by, 1)
    status, _, err = cli("run", write(tmp_path, text), "--out", tmp_path / "out")
    assert status == 2 and err.count("\n") == 1, err
    assert needle in err, err


def test_pydantic_never_quietly_converts_text_or_flags_into_numbers(tmp_path):
    """The same class: lax validation took duration_s = "2.0" as 2.0, true as 1.0 and "yes" as a flag."""
    for replace, by, needle in (
        ("duration_s = 1.0", 'duration_s = "1.0"', "duration_s = '1.0': text, not a number"),
        ("duration_s = 1.0", "duration_s = true", "duration_s = True: a flag, not a number"),
        ("frequency_hz = 0.5", 'frequency_hz = { elbow_fe = "0.5" }', "['elbow_fe']: text, not a number"),
    ):
        with pytest.raises(ValueError, match=re.escape(needle)):
            experiments.load(write(tmp_path, TINY.replace(replace, by)))
    with pytest.raises(ValueError, match=re.escape("delay = 'yes': text, not a flag")):
        ex.Scenario.load({"delay": "yes"})
    with pytest.raises(ValueError, match=re.escape("friction = 1: a number, not a flag")):
        ex.Scenario.load({"friction": 1})


def test_python_api_errors_name_the_argument():
    """Item 17: BFO(k3=[1, 2]) failed as a numpy broadcast error in the
    trial; simulate(task=None) as "'NoneType' object has no attribute 'spec'"."""
    r = ex.robots.pam4()
    task = ex.tasks.Sinusoid(r, {"elbow_fe": 0.1}, 0.5, offset_rad={"elbow_fe": 0.8}, duration_s=0.05)
    with pytest.raises(ValueError, match="BFO: parameter 'k3' takes a scalar or 6 values, got 2"):
        ex.controllers.BFO(k3=[1, 2])
    assert ex.controllers.BFO(k3=[1, 2, 3, 4, 5, 6]).params["k3"] == [1, 2, 3, 4, 5, 6]
    for kw, needle in (
        ({"task": None}, "task: expected an exorehab task"),
        ({"task": "sine"}, "task: expected an exorehab task"),
        ({"robot": "pam4"}, "robot: expected an exorehab Robot"),
        ({"subject": "wu2019:S1"}, "subject: expected an ex.Subject"),
        ({"mode": "compliance"}, "mode: expected"),
        ({"patient": 1}, "patient: expected"),
    ):
        args = {"robot": r, "controller": ex.controllers.CTC(), "task": task, **kw}
        with pytest.raises(ValueError, match=needle):
            ex.simulate(**args)


def test_bugs_keep_their_traceback(tmp_path):
    """Anything that is not a user error is a bug: its traceback is shown, always."""
    code = (
        "import sys, exorehab.cli as c\n"
        "@c.app.command('boom')\n"
        "def boom():\n    raise KeyError('a bug')\n"
        "sys.argv = ['exorehab', 'boom']\nc.main()\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT / "python")}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert done.returncode == 1 and "Traceback" in done.stderr and "KeyError: 'a bug'" in done.stderr


def test_the_bench_command_gets_one_line_errors_too(tmp_path):
    status, _, err = cli("bench", tmp_path / "missing.toml", "--out", tmp_path / "out")
    assert status == 2 and err.count("\n") == 1 and "missing.toml: no such suite file" in err, err


# --------------------------------------------------------------------------
# 7. exorehab tune never overwrites without --force (item 18)
# --------------------------------------------------------------------------


def test_tune_writes_to_an_output_folder_and_refuses_to_overwrite(tmp_path):
    """Item 18: the README's example replaced a committed tuned file."""
    from exorehab import cli as C

    assert C.TUNE_OUT == "out/tuned"
    target = C._tuned_file(str(tmp_path / "tuned"), "CTC_pam4_t.toml", force=False)
    assert target == tmp_path / "tuned" / "CTC_pam4_t.toml"
    target.write_text("committed")
    with pytest.raises(ValueError, match="exists; refusing to overwrite it"):
        C._tuned_file(str(tmp_path / "tuned"), "CTC_pam4_t.toml", force=False)
    assert C._tuned_file(str(tmp_path / "tuned"), "CTC_pam4_t.toml", force=True) == target
    assert C._tuned_file(str(tmp_path / "mine.toml"), "ignored.toml", force=False) == tmp_path / "mine.toml"
    committed = ROOT / "tuned" / "BITDE-R_ets_marse_002_ch5_cartesian.toml"
    before = committed.read_bytes()
    status, _, err = cli("tune", "BITDE-R", "--robot", "ets_marse", "--task", "002_ch5_cartesian", "--out", "tuned")
    assert status == 2 and "exists; refusing to overwrite it (--force replaces it)" in err, err
    assert committed.read_bytes() == before
    status, _, err = cli("tune", "CTC", "--nominal", ROOT / "experiments" / "wu2019_table1.toml", "--out", "")
    assert status == 2 and "--out: an empty path" in err, err


def test_docs_never_tune_into_the_committed_files_without_force():
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), ROOT / "tuned" / "README.md"]:
        for line in path.read_text().splitlines():
            if re.search(r"exorehab tune \S+ .*--out tuned\b", line):
                assert "--force" in line, f"{path.name}: {line}"
