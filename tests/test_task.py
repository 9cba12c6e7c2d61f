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
PAYLOAD = ("[robot.payload]\nmass = 0.4\ncom = [0.0, 0.0, 0.0]\n"
           "inertia = [0.01, 0.01, 0.01, 0.0, 0.0, 0.0]\n")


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
        ('name = "x"\n' + GOOD_ROBOT + PAYLOAD.replace("0.4", "-1.0"),
         "payload.mass must be positive"),
        ('name = "x"\n' + GOOD_ROBOT + PAYLOAD.replace("0.0, 0.0]\ninertia", "0.0]\ninertia"),
         "field 'robot.payload.com' must be a list of 3 numbers"),
        ('name = "x"\n' + GOOD_ROBOT + PAYLOAD.replace("0.01, 0.01, 0.01", "0.01, 0.01, 0.1"),
         "payload.inertia is not physical"),
        ('name = "x"\n' + GOOD_ROBOT + PAYLOAD + "colour = 1\n",
         "unknown field 'robot.payload.colour'"),
        ('name = "x"\n' + GOOD_ROBOT + "[contact]\nrank = 7\n", "contact.rank"),
        ('name = "x"\n' + GOOD_ROBOT + '[contact]\nnormals = [[1, 0, 0, 0, 0, 0]]\n'
         'frame = "wrist_1_link"\n', "contact.frame"),
        ('name = "x"\n' + GOOD_ROBOT + '[codegen]\nfunctions = ["dynamics", "force_loop"]\n',
         "'force_loop' needs a [contact] table"),
        ('name = "x"\n' + GOOD_ROBOT + '[contact]\nrank = 2\n[codegen]\n'
         'functions = ["dynamics", "contact"]\n', "N is a run-time input"),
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


def test_payload_adds_the_held_body_to_the_model(tmp_path):
    """[robot.payload] equals appending the same body to the frame's parent joint with
    Pinocchio (the mass matrices agree at random configurations)."""
    import numpy as np
    import pinocchio as pin

    path = tmp_path / "held.toml"
    path.write_text('name = "held"\n' + GOOD_ROBOT + PAYLOAD.replace(
        "com = [0.0, 0.0, 0.0]", "com = [0.0, 0.05, 0.1]"))
    task = load_task(path)
    plain = load_task(ROOT / "tasks" / "ur5.toml").robot
    model = plain.model.copy()
    frame = model.frames[plain.frame_id]
    body = pin.Inertia(0.4, np.array([0.0, 0.05, 0.1]), 0.01 * np.eye(3))
    model.appendBodyToJoint(frame.parentJoint, body, frame.placement)
    data, data_ref = task.robot.model.createData(), model.createData()
    rng = np.random.default_rng(0)
    for _ in range(10):
        q = rng.uniform(-3, 3, 6)
        M = pin.crba(task.robot.model, data, q)
        M_ref = pin.crba(model, data_ref, q)
        assert np.allclose(M, M_ref, atol=1e-12)
    assert task.robot.payload is not None and task.robot.model_hash != plain.model_hash
