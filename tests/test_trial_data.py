"""A trial's data out of Python and back: DataFrames (wide and long) whose
columns are the trial's arrays, a Parquet file that gives the same trial
back bit for bit, clear errors for files that are not trials, a compact repr."""

import dataclasses

import numpy as np
import pytest

import exorehab as ex
from exorehab import trial_data

NUAA = ex.robots.nuaa7()


@pytest.fixture(scope="module")
def trial():
    """NUAA-7 worn by a subject, with the cuff's F/T and NABSMC's internal signals."""
    j = NUAA.joint_names[3]
    task = ex.tasks.Sinusoid(NUAA, amplitude_rad={j: 0.3}, frequency_hz=0.5, duration_s=1.0)
    return ex.simulate(NUAA, ex.controllers.NABSMC(), task, subject=ex.subjects.wu2019("S1"), seed=3)


def test_the_wide_frame_has_a_column_per_channel_with_its_unit(trial):
    df = trial.to_dataframe()
    assert df.index.name == "t" and np.array_equal(df.index.to_numpy(), trial.t)
    assert np.array_equal(df["q.elbow_fe"].to_numpy(), trial.q[:, NUAA.joint_names.index("elbow_fe")])
    assert np.array_equal(df["cuff.fz"].to_numpy(), trial.cuff[:, 2])
    assert np.array_equal(df["log.W_norm"].to_numpy(), trial.log["W_norm"])
    units = df.attrs["units"]
    assert units["t"] == "s" and units["qd.elbow_fe"] == "rad/s" and units["tau.elbow_fe"] == "N*m"
    assert units["wrench.fx"] == "N, N*m" and set(units) == {"t", *df.columns}
    assert df.attrs["trial"]["robot"] == "nuaa7" and df.attrs["trial"]["control_rate_hz"] == 100.0
    # Absent arrays are absent, not NaN columns.
    assert not any(c.startswith(("camera.", "x_des.", "patient_force.")) for c in df.columns)


def test_the_long_frame_is_the_wide_one_stacked(trial):
    wide, long = trial.to_dataframe(), trial.to_dataframe("long")
    assert list(long.columns) == ["t", "signal", "channel", "value", "unit"]
    assert len(long) == wide.size
    back = long[long.signal == "tau"].pivot(index="t", columns="channel", values="value")
    for j, name in enumerate(NUAA.joint_names):
        assert np.array_equal(back[name].to_numpy(), trial.tau[:, j])
    assert set(long.loc[long.signal == "q", "unit"]) == {"rad"}
    with pytest.raises(ValueError, match="form: 'tall' must be 'wide' or 'long'"):
        trial.to_dataframe("tall")


def test_a_saved_trial_loads_back_bit_for_bit(trial, tmp_path):
    path = trial.save(tmp_path / "t.parquet")
    back = ex.load_trial(path)
    for f in dataclasses.fields(trial):
        a, b = getattr(trial, f.name), getattr(back, f.name)
        if isinstance(a, np.ndarray):
            assert a.dtype == b.dtype and np.array_equal(a, b), f.name
        elif isinstance(a, dict):
            assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a), f.name
        else:
            assert a == b, f.name
    assert np.array_equal(back.metrics()["mae_deg"], trial.metrics()["mae_deg"])
    assert not list(tmp_path.glob(".*.tmp")), "no temporary file left behind"


def test_a_cartesian_trial_with_a_patient_round_trips_too(tmp_path):
    r = ex.robots.ets_marse()
    patient = ex.active.VirtualPatient.healthy(ex.active.triangle(r))
    task = ex.tasks.Sinusoid(r, 0.0, 0.0, duration_s=0.5)
    tr = ex.simulate(r, ex.controllers.BITDE_R(), task, mode=ex.active.Compliance(), patient=patient)
    back = ex.load_trial(tr.save(tmp_path / "a.parquet"))
    assert np.array_equal(back.patient_force, tr.patient_force) and back.cuff is None


def test_files_that_are_not_trials_are_refused_naming_them(trial, tmp_path):
    with pytest.raises(ValueError, match=r"t\.csv: a trial is saved as \.parquet"):
        trial.save(tmp_path / "t.csv")
    with pytest.raises(ValueError, match="folder .*nowhere does not exist"):
        trial.save(tmp_path / "nowhere" / "t.parquet")
    with pytest.raises(ValueError, match=r"missing\.parquet: no such file"):
        ex.load_trial(tmp_path / "missing.parquet")
    (tmp_path / "junk.parquet").write_bytes(b"not parquet at all")
    with pytest.raises(ValueError, match=r"junk\.parquet: not a Parquet file"):
        ex.load_trial(tmp_path / "junk.parquet")
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.table({"t": [0.0, 1.0]}), tmp_path / "other.parquet")
    with pytest.raises(ValueError, match=r"other\.parquet: a Parquet file, but not an exorehab trial"):
        ex.load_trial(tmp_path / "other.parquet")


def test_a_trial_shows_itself_in_a_line_and_a_notebook_table(trial):
    text = repr(trial)
    assert len(text) < 200 and text.startswith("Trial(robot='nuaa7', 7 joints, 101 samples over 1 s at 100 Hz")
    assert "with cuff" in text
    html = trial._repr_html_()
    assert html.count("<tr>") == 1 + 7 and "elbow_fe" in html


def test_every_signal_of_the_table_is_a_trial_field():
    fields = {f.name for f in dataclasses.fields(ex.Trial)}
    assert {name for name, _, _ in trial_data.SIGNALS} <= fields
    assert set(trial_data.SCALARS) <= fields


def test_a_trial_saved_as_mcap_reads_as_a_session_recording_with_the_arm_in_3d(trial, tmp_path):
    """The same topics as a session's: exorehab.log reads the controller's view, the reference,
    the command, the applied torque and both F/T sensors back exactly; the independent mcap
    reader sees the links' poses and the URDF for Foxglove's 3D panel."""
    from mcap.reader import make_reader

    path = trial.save(tmp_path / "t.mcap")
    log = ex.log.read(path)
    assert log.complete and not log.problems and log.robot == "nuaa7"
    for name in ("q_meas", "qd_meas", "q_des", "tau", "wrench", "cuff"):
        assert np.array_equal(getattr(log, name), getattr(trial, name)), name
    assert np.array_equal(log.t, trial.t) and np.array_equal(log.cycle, np.arange(len(trial.t)))
    with open(path, "rb") as f:
        topics = {c.topic for c in make_reader(f).get_summary().channels.values()}
    assert {"/exorehab/cycle", "/tf", "/exorehab/handle", "/robot_description"} <= topics
    with pytest.raises(ValueError, match="never overwritten"):
        trial.save(path)
    with pytest.raises(ValueError, match="ex.log.read"):
        ex.load_trial(path)
    urdf = ex.robots.nuaa7().to_urdf().replace('name="nuaa7"', 'name="my_arm"', 1)
    mine = ex.Robot.from_urdf_string(urdf)
    other = dataclasses.replace(trial, robot="my_arm")
    with pytest.raises(ValueError, match="not built in; pass it"):
        other.save(tmp_path / "mine.mcap")
    assert ex.log.read(other.save(tmp_path / "mine.mcap", robot=mine)).robot == "my_arm"


def test_the_view_command_writes_a_replay_for_foxglove(trial, tmp_path):
    import subprocess
    import sys

    saved = trial.save(tmp_path / "t.parquet")
    run = [sys.executable, "-m", "exorehab", "view"]
    out = subprocess.run([*run, str(saved)], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert out.returncode == 0, out.stderr
    assert np.array_equal(ex.log.read(tmp_path / "t.mcap").q_meas, trial.q_meas)
    out = subprocess.run([*run, "pam4", "--seconds", "0.5"], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert out.returncode == 0, out.stderr
    assert len(ex.log.read(tmp_path / "out" / "pam4.mcap").t) == 51  # 0.5 s at 100 Hz, both ends
