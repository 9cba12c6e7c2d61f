"""The task schema (derive/schema.py): docs/tasks.md is what ``hybridgen schema --markdown``
writes, every table's keys are the parser's (an unknown key stays a TaskError), and the "your
own robot" guide runs as written: its task file generates, its Python calls work and give
Pinocchio's torques, and its statement of the payload's parameters matches the regressor."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from hybridgen.derive import schema
from hybridgen.derive.models import example_robot_urdf
from hybridgen.derive.task import TaskError, load_task

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "tasks.md"
ROBOT = 'name = "t"\n[robot]\nexample_robot_data = "double_pendulum"\nframe = "link2"\n'
WORKCELL = (ROOT / "tasks" / "scara_rod.toml").read_text().replace(
    'urdf = "robots/', f'urdf = "{ROOT / "tasks" / "robots"}/')
# a task file with the table `where` holding the key "typo" (every other key valid)
UNKNOWN = {
    "": 'typo = 1\n' + ROBOT,
    "robot": ROBOT + "typo = 1\n",
    "robot.payload": ROBOT + "[robot.payload]\ntypo = 1\n",
    "robot.wrist": ROBOT + "[robot.wrist]\ntypo = 1\n",
    "contact": ROBOT + "[contact]\ntypo = 1\n",
    "surface": ROBOT + "[surface]\ntypo = 1\n",
    "grasp": ROBOT + "[grasp]\ntypo = 1\n",
    "environment": ROBOT + "[environment]\ntypo = 1\n",
    "robots": WORKCELL.replace('name = "left"', 'name = "left"\ntypo = 1', 1),
    "object": WORKCELL.replace("[object]", "[object]\ntypo = 1", 1),
    "safety": ROBOT + "[safety]\ntypo = 1\n",
    "codegen": ROBOT + "[codegen]\ntypo = 1\n",
    "codegen.structure": ROBOT + "[codegen.structure]\ntypo = 1\n",
}


def test_docs_tasks_md_is_current():
    assert DOC.read_text() == schema.markdown(), (
        "docs/tasks.md is stale: run `hybridgen schema --markdown > docs/tasks.md`")


def test_every_key_is_documented():
    names = [table for table, _ in schema.tables()]
    assert names == list(UNKNOWN)
    for table, keys in schema.tables():
        assert keys, table
        for key, k in keys.items():
            assert k.type and k.default and k.doc, f"{table}.{key}"
            assert "\n" not in k.doc and len(k.doc) <= 200, f"{table}.{key}"
    text = schema.text().splitlines()
    assert len(text) == 1 + sum(len(keys) for _, keys in schema.tables())


@pytest.mark.parametrize("table", list(UNKNOWN))
def test_an_unknown_key_is_a_task_error(tmp_path, table):
    path = tmp_path / "t.toml"
    path.write_text(UNKNOWN[table])
    dotted = f"{table}.typo" if table else "typo"
    allowed = dict(schema.tables())[table]
    with pytest.raises(TaskError, match=rf"unknown field '{re.escape(dotted)}' \(allowed: "
                                         rf"{re.escape(str(sorted(allowed)))}\)"):
        load_task(path)


def _block(text: str, language: str, containing: str) -> str:
    blocks = re.findall(rf"```{language}\n(.*?)```", text, re.S)
    (block,) = [b for b in blocks if containing in b]
    return "\n".join(line.removeprefix("   ") for line in block.splitlines())


@pytest.fixture(scope="module")
def guide(tmp_path_factory):
    """The guide's task file next to a copy of the xArm7 URDF as my_arm.urdf, generated with
    the guide's command; returns the folder."""
    folder = tmp_path_factory.mktemp("guide")
    shutil.copy(example_robot_urdf("xarm"), folder / "my_arm.urdf")
    text = DOC.read_text()
    (folder / "my_arm.toml").write_text(_block(text, "toml", 'name = "my_arm"'))
    command = re.search(r"`hybridgen (codegen my_arm\.toml --out generated)`", text).group(1)
    proc = subprocess.run([sys.executable, "-m", "hybridgen", *command.split()], cwd=folder,
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    return folder


def _pinocchio_model(folder: Path, task) -> pin.Model:
    """The xArm7 with the payload added by hand: ``placement.act`` of the guide's numbers
    onto the frame's parent joint."""
    model = pin.buildModelFromUrdf(str(folder / "my_arm.urdf"))
    frame = model.frames[model.getFrameId("link_eef")]
    p = task.robot.payload
    model.inertias[frame.parentJoint] = model.inertias[frame.parentJoint] + frame.placement.act(
        pin.Inertia(p.mass, np.array(p.com), np.array(p.inertia)))
    return model


def test_guide_runs_and_matches_pinocchio(guide, monkeypatch):
    monkeypatch.chdir(guide)
    scope: dict = {}
    exec(_block(DOC.read_text(), "python", 'load("generated/my_arm")'), scope)  # noqa: S102
    task = load_task(guide / "my_arm.toml")
    model = _pinocchio_model(guide, task)
    data = model.createData()
    assert scope["tau"].shape == (7,) and scope["M"].shape == (7, 7)
    np.testing.assert_allclose(scope["tau"], pin.rnea(model, data, scope["q"], scope["q_dot"],
                                                      scope["q_ddot"]), atol=1e-10)
    rng = np.random.default_rng(15)
    for _ in range(5):
        q, v, a = (rng.uniform(-1.5, 1.5, 7) for _ in range(3))
        tau = scope["arm"]["inverse_dynamics"](q=q, q_dot=v, q_ddot=a)["tau"]
        np.testing.assert_allclose(tau, pin.rnea(model, data, q, v, a), rtol=1e-12, atol=1e-10)


def test_payload_parameters_as_the_guide_states(guide):
    """I_o = I_c + m (c^T c 1 - c c^T) in Pinocchio's order [xx, xy, yy, xz, yz, zz], and the
    payload's pi (placed in the parent joint's body) added to that body's columns of Y gives
    the payload task's torques."""
    task = load_task(guide / "my_arm.toml")
    p = task.robot.payload
    m, c, I_c = p.mass, np.array(p.com), np.array(p.inertia)
    I_o = I_c + m * (c @ c * np.eye(3) - np.outer(c, c))
    stated = np.array([m, *(m * c), I_o[0, 0], I_o[0, 1], I_o[1, 1], I_o[0, 2], I_o[1, 2],
                       I_o[2, 2]])
    np.testing.assert_allclose(stated, pin.Inertia(m, c, I_c).toDynamicParameters(),
                               rtol=1e-14, atol=1e-16)
    # the task file's list is [ixx, iyy, izz, ixy, ixz, iyz]: not the regressor's order
    listed = np.array(re.search(r"inertia = \[(.*?)\]", (guide / "my_arm.toml").read_text())
                      .group(1).split(","), dtype=float)
    np.testing.assert_array_equal(listed, [I_c[0, 0], I_c[1, 1], I_c[2, 2], I_c[0, 1],
                                           I_c[0, 2], I_c[1, 2]])

    bare = pin.buildModelFromUrdf(str(guide / "my_arm.urdf"))
    frame = bare.frames[bare.getFrameId("link_eef")]
    pi = np.concatenate([bare.inertias[j].toDynamicParameters() for j in range(1, bare.njoints)])
    k = 10 * (frame.parentJoint - 1)
    pi[k:k + 10] += frame.placement.act(pin.Inertia(m, c, I_c)).toDynamicParameters()
    from hybridgen.runtime import load

    arm = load(guide / "generated" / "my_arm")
    rng = np.random.default_rng(16)
    for _ in range(5):
        q, v, a = (rng.uniform(-1.5, 1.5, 7) for _ in range(3))
        Y = arm["regressor"](q=q, q_dot=v, q_ddot=a)["Y"]
        tau = arm["inverse_dynamics"](q=q, q_dot=v, q_ddot=a)["tau"]
        np.testing.assert_allclose(Y @ pi, tau, rtol=1e-10, atol=1e-9)
