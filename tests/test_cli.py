"""The CLI a new user needs (runtime/cli/__main__.py): --version, the functions in codegen's
help, example-robot-data robots by any folder or URDF name, `schema`, `tasks` (the shipped task
files), and `demo`'s option errors (one line, no traceback). Each case runs
``python -m hybridgen`` in a subprocess."""

from __future__ import annotations

import importlib.metadata
import json
import shutil
from collections import Counter

import pytest
from test_cli_errors import ROOT, assert_user_error, hybridgen

from hybridgen.derive import schema
from hybridgen.derive.models import EXAMPLE_ROBOTS, example_robot_names, example_robot_urdf
from hybridgen.derive.schemes import DERIVATIONS
from hybridgen.derive.task import load_task


def test_version():
    proc = hybridgen("--version")
    assert proc.returncode == 0
    assert proc.stdout == f"hybridgen {importlib.metadata.version('hybridgen')}\n"


def test_codegen_help_lists_every_function():
    proc = hybridgen("codegen", "--help")
    assert proc.returncode == 0, proc.stderr
    listed = " ".join(proc.stdout.split("functions (--functions", 1)[1].split())
    for name in DERIVATIONS:
        assert f" {name}," in listed or listed.endswith(f" {name}"), name


def test_schema_prints_every_key():
    proc = hybridgen("schema")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == schema.text()
    rows = {tuple(line.split()[:2]) for line in proc.stdout.splitlines()[1:]}
    assert rows == {(table or "-", key) for table, keys in schema.tables() for key in keys}


def test_robot_names_reach_every_folder():
    """Every robot folder of example-robot-data with one URDF (or one named after it) is a
    name; the five names tasks used before still resolve to the same files."""
    root = example_robot_urdf("panda").parents[2]
    stems = Counter(u.stem for u in root.rglob("*.urdf"))
    folders = 0
    for folder in sorted(p for p in root.iterdir() if p.is_dir()):
        urdfs = sorted(folder.rglob("*.urdf"))
        short = folder.name.removesuffix("_description").removesuffix("_data")
        own = urdfs if len(urdfs) == 1 else [u for u in urdfs if u.stem == short]
        if len(own) == 1:
            assert example_robot_urdf(short) == own[0] == example_robot_urdf(folder.name)
            folders += 1
        for urdf in urdfs:
            if stems[urdf.stem] == 1 and urdf.stem not in EXAMPLE_ROBOTS:
                assert example_robot_urdf(urdf.stem) == urdf
    assert folders >= 30
    assert example_robot_urdf("xarm").name == "xarm7.urdf"
    assert example_robot_urdf("talos_left_arm").name == "talos_left_arm.urdf"
    assert example_robot_urdf("ur5").name == "ur5_robot.urdf"
    assert example_robot_urdf("kinova").name == "kinova.urdf"


def test_list_robots():
    proc = hybridgen("codegen", "--list-robots")
    assert proc.returncode == 0, proc.stderr
    listed = dict(line.split() for line in proc.stdout.splitlines())
    assert listed == example_robot_names()


def test_task_file_takes_any_robot_name(tmp_path):
    path = tmp_path / "z1.toml"
    path.write_text('name = "z1"\n[robot]\nexample_robot_data = "z1"\nframe = "link06"\n')
    task = load_task(path)
    # six arm joints and the gripper
    assert task.robot_source == "example-robot-data:z1" and task.robot.nv == 7


def test_codegen_from_an_example_robot_name(tmp_path):
    proc = hybridgen("codegen", "--example-robot-data", "talos_left_arm", "--frame",
                     "arm_left_7_link", "--name", "talos_arm", "--out", tmp_path)
    assert proc.returncode == 0, proc.stderr
    manifest = json.loads((tmp_path / "talos_arm" / "manifest.json").read_text())
    assert manifest["robot"]["source"] == "example-robot-data:talos_left_arm"
    assert manifest["robot"]["nv"] == 7


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--example-robot-data", "talos", "--frame", "x", "--name", "t"],
         "folder talos_data holds several robots: name one of talos_full_v2"),
        (["--example-robot-data", "nao_typo", "--frame", "x", "--name", "t"],
         "example-robot-data has no robot 'nao_typo' (robot folders: a1,"),
        (["--example-robot-data", "xarm", "--urdf", "arm.urdf", "--frame", "x", "--name", "t"],
         "give --urdf or --example-robot-data, not both"),
        (["--example-robot-data", "xarm", "--name", "t"],
         "--example-robot-data needs --frame and --name"),
        (["--example-robot-data", "xarm", "--frame", "no_frame", "--name", "t"],
         "--example-robot-data xarm: no frame named 'no_frame'"),
    ],
    ids=["folder_of_several", "unknown", "both", "no_frame_option", "wrong_frame"],
)
def test_example_robot_user_errors(tmp_path, args, expected):
    assert_user_error(hybridgen("codegen", *args, "--out", tmp_path),
                      "hybridgen codegen: error:", expected)


def test_demo_root_that_is_no_checkout(tmp_path):
    """An explicit --root must hold tasks/ and generated/; outside a checkout without --root
    the demo runs from the cache instead (tests/test_wheel.py)."""
    assert_user_error(hybridgen("demo", "--root", tmp_path, "--out", tmp_path / "demo"),
                      f"hybridgen demo: error: --root {tmp_path}: no tasks/panda.toml",
                      "--root is a checkout of the hybridgen repository")
    assert not (tmp_path / "demo").exists()


@pytest.mark.parametrize("args, expected", [
    (["--only", "bogus,contact"], "--only bogus,contact: no part named bogus (parts: "
                                  "computed_torque, contact, surfaces, environment, parallel, "
                                  "mujoco, dual_arm)"),
    (["--root", ".", "--cache", "cache"], "give --root or --cache, not both"),
    (["--cache", "/proc/hybridgen"], "--cache /proc/hybridgen: cannot create the folder"),
], ids=["unknown_part", "root_and_cache", "unwritable_cache"])
def test_demo_option_errors(tmp_path, args, expected):
    assert_user_error(hybridgen("demo", *args, "--out", tmp_path / "demo", cwd=tmp_path),
                      "hybridgen demo: error:", expected)
    assert not (tmp_path / "cache").exists()


def test_tasks_lists_the_shipped_task_files():
    proc = hybridgen("tasks")
    assert proc.returncode == 0, proc.stderr
    rows = [line.split(maxsplit=2) for line in proc.stdout.splitlines()]
    assert [row[0] for row in rows] == sorted(p.stem for p in ROOT.glob("tasks/*.toml"))
    assert rows[[row[0] for row in rows].index("hand_pen")][1] == "robots/three_finger_hand.urdf"
    assert hybridgen("tasks", "--path").stdout == f"{ROOT / 'tasks'}\n"


def test_codegen_unknown_shipped_task(tmp_path):
    assert_user_error(hybridgen("codegen", "--task", "nope", "--out", tmp_path),
                      "hybridgen codegen: error: --task nope: no shipped task 'nope' "
                      "(hybridgen tasks lists them: cartesian3_peg, ")


def test_demo_root_missing_a_generated_task(tmp_path):
    (tmp_path / "tasks").mkdir()
    for task in ROOT.glob("tasks/*.toml"):
        (tmp_path / "tasks" / task.name).write_text(task.read_text())
    assert_user_error(hybridgen("demo", "--root", tmp_path, "--out", tmp_path / "demo"),
                      "no generated/panda/manifest.json")


def test_demo_cache_root(tmp_path, monkeypatch, capsys):
    """``shipped.prepare_root`` copies the task files and generates a task once; the cache
    root's digest changes with a task file (a copy stands in for the shipped folder)."""
    from hybridgen import shipped

    root = shipped.prepare_root(tmp_path / "root", ("double_pendulum",))
    manifest = root / "generated" / "double_pendulum" / "manifest.json"
    assert manifest.read_bytes() == (ROOT / "generated" / "double_pendulum" /
                                     "manifest.json").read_bytes()
    assert sorted(p.name for p in (root / "tasks").glob("*.toml")) == \
        sorted(p.name for p in (ROOT / "tasks").glob("*.toml"))
    assert capsys.readouterr().out.startswith("double_pendulum: generated into ")
    stamp = manifest.stat().st_mtime_ns
    shipped.prepare_root(root, ("double_pendulum",))
    assert capsys.readouterr().out == "" and manifest.stat().st_mtime_ns == stamp

    before = shipped.demo_cache(tmp_path)
    copy = tmp_path / "tasks"
    shutil.copytree(ROOT / "tasks", copy)
    monkeypatch.setattr(shipped, "tasks_folder", lambda: copy)
    assert shipped.demo_cache(tmp_path) == before
    (copy / "ur5.toml").write_text((copy / "ur5.toml").read_text() + "\n")
    changed = shipped.demo_cache(tmp_path)
    assert changed.parent == before.parent == tmp_path / "demo" and changed != before
