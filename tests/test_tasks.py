"""Tasks belong to the robot they were built for."""

import pytest

import exorehab as ex


def test_a_task_built_for_one_robot_is_refused_on_another_with_as_many_joints():
    """Issue 15, item 12: a NUAA-7 task on ETS-MARSE (both 7 joints) drove the wrong joints."""
    ets, nuaa = ex.robots.ets_marse(), ex.robots.nuaa7()
    task = ex.tasks.Sinusoid(nuaa, {"wrist_fe": 0.2}, 0.5, duration_s=2)
    with pytest.raises(ValueError, match=r"built for robot 'nuaa7'.*this robot is 'ets_marse'"):
        ex.simulate(ets, ex.controllers.CTC(), task)
    with pytest.raises(ValueError, match="built for robot 'nuaa7'"):
        task.sample(ets, [0.0])
    with pytest.raises(ValueError, match="built for robot 'nuaa7'"):
        ex.runtime.Session(ets, ex.controllers.CTC(), task)
    assert ex.simulate(nuaa, ex.controllers.PDGravity(), task).q.shape[1] == 7  # on its own robot it runs


@pytest.mark.parametrize("name", ["../../x", "a/b", "..", "", " padded", "tab\there"])
def test_names_that_would_write_outside_the_output_folder_are_refused_before_any_work(tmp_path, name):
    """Issue 15, item 9: an experiment's names become file names under --out."""
    from exorehab.experiments import TaskSpec

    with pytest.raises(ValueError, match="it becomes a file name"):
        TaskSpec.model_validate({"name": name, "kind": "Sinusoid", "joints": ["elbow_fe"], "duration_s": 1.0})
    text = open("experiments/brahmi2019_ch3.toml").read().replace('name = "brahmi2019_ch3"', f"name = '{name}'", 1)
    path = tmp_path / "bad.toml"
    path.write_text(text)  # a TOML literal string: the name exactly as given
    with pytest.raises(ValueError, match="bad.toml"):
        ex.experiments.load(path)
    assert not any(tmp_path.glob("*.png")), "nothing ran"
