"""Task files: the shipped ones load, and every malformed field is named in the error."""

from __future__ import annotations

from pathlib import Path

import pytest

from hybridgen.derive.task import TaskError, load_task

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("path", sorted((ROOT / "tasks").glob("*.toml")), ids=lambda p: p.stem)
def test_shipped_tasks_load(path):
    task = load_task(path)
    assert task.name == path.stem
    assert "dynamics" in task.functions


GOOD_ROBOT = '[robot]\nexample_robot_data = "ur5"\nframe = "tool0"\n'


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('name = "x"\n' + GOOD_ROBOT + "extra = 1\n", "unknown field 'robot.extra'"),
        ('name = "x"\ncolour = 1\n' + GOOD_ROBOT, "unknown field 'colour'"),
        (GOOD_ROBOT, "missing field 'name'"),
        ('name = "x"\n', "missing field 'robot'"),
        ('name = "Bad-Name"\n' + GOOD_ROBOT, "field 'name': 'Bad-Name' is not a valid name"),
        ('name = 3\n' + GOOD_ROBOT, "field 'name' must be a str, got int"),
        ('name = "x"\n[robot]\nexample_robot_data = "ur5"\n', "missing field 'robot.frame'"),
        ('name = "x"\n[robot]\nframe = "tool0"\n', "exactly one of 'robot.example_robot_data'"),
        ('name = "x"\n[robot]\nurdf = "a.urdf"\nexample_robot_data = "ur5"\nframe = "t"\n',
         "exactly one of"),
        ('name = "x"\n' + GOOD_ROBOT + 'lock = "elbow_joint"\n',
         "field 'robot.lock' must be a list"),
        ('name = "x"\n' + GOOD_ROBOT + '[codegen]\nfunctions = ["dynamics", "fly"]\n',
         "unknown function 'fly'"),
        ('name = "x"\n' + GOOD_ROBOT + '[codegen]\nfunctions = ["dynamics", "dynamics"]\n',
         "list each function once"),
        ('name = "x"\n[robot]\nurdf = "nowhere.urdf"\nframe = "t"\n', "URDF file not found"),
        ('name = "x"\n' + GOOD_ROBOT.replace("tool0", "flange"), "robot: no frame named"),
        ("name = \n", "not valid TOML"),
    ],
)
def test_task_errors_name_the_field(tmp_path, text, message):
    path = tmp_path / "task.toml"
    path.write_text(text)
    with pytest.raises(TaskError) as err:
        load_task(path)
    assert message in str(err.value)
    assert str(path) in str(err.value)


def test_missing_task_file(tmp_path):
    with pytest.raises(TaskError, match="task file not found"):
        load_task(tmp_path / "none.toml")


def test_urdf_path_is_relative_to_the_task_file(tmp_path):
    from hybridgen.derive.models import example_robot_urdf

    (tmp_path / "robots").mkdir()
    (tmp_path / "robots" / "arm.urdf").write_bytes(example_robot_urdf("ur5").read_bytes())
    path = tmp_path / "arm.toml"
    path.write_text('name = "arm"\n[robot]\nurdf = "robots/arm.urdf"\nframe = "tool0"\n')
    task = load_task(path)
    assert task.robot.nv == 6 and task.robot_source == "urdf:robots/arm.urdf"
    assert task.functions == ("dynamics",)
