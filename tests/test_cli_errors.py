"""The CLI (runtime/cli/__main__.py) on user errors: one clear line on stderr, exit status 2,
never a Python traceback. Each case runs ``python -m hybridgen`` in a subprocess."""

from __future__ import annotations

import io
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SMALL_TASK = ROOT / "tasks" / "double_pendulum.toml"   # the fastest task to load
CONTROL_TASK = ROOT / "tasks" / "jaco_plane.toml"      # one that `simulate` accepts


def hybridgen(*args: str | Path, cwd: Path = ROOT) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "hybridgen", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, check=False)


def assert_user_error(proc: subprocess.CompletedProcess[str], *expected: str) -> None:
    """Exit status 2, stderr one line (no traceback) that contains every ``expected`` text."""
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and len(lines) == 1, proc.stderr
    for text in expected:
        assert text in lines[0], lines[0]


@pytest.mark.parametrize("command", ["codegen", "simulate"])
def test_directory_as_task_path(command):
    assert_user_error(hybridgen(command, ROOT / "tasks"), f"hybridgen {command}: error:",
                      "tasks is a directory, not a task file")


@pytest.mark.parametrize("command", ["codegen", "simulate"])
def test_missing_task_file(command, tmp_path):
    assert_user_error(hybridgen(command, tmp_path / "none.toml"),
                      f"hybridgen {command}: error: task file not found:", "none.toml")


def test_lock_that_is_not_a_joint_name(tmp_path):
    task = tmp_path / "locked.toml"
    task.write_text('name = "locked"\n[robot]\nexample_robot_data = "ur5"\nframe = "tool0"\n'
                    "lock = [1]\n")
    assert_user_error(hybridgen("codegen", task, "--out", tmp_path / "out"),
                      "locked.toml: robot: lock: joints are named by strings, got 1")


def test_out_is_a_file(tmp_path):
    (tmp_path / "file").write_text("")
    assert_user_error(hybridgen("codegen", SMALL_TASK, "--out", tmp_path / "file"),
                      "--out", "a file is in the way, not a folder")


def test_out_below_a_file(tmp_path):
    (tmp_path / "file").write_text("")
    assert_user_error(hybridgen("codegen", SMALL_TASK, "--out", tmp_path / "file" / "sub"),
                      "--out", "cannot create the folder (Not a directory)")


def test_out_task_folder_blocked(tmp_path):
    """--out exists but the task's own folder cannot be written (a file of that name)."""
    (tmp_path / "double_pendulum").write_text("")
    assert_user_error(hybridgen("codegen", SMALL_TASK, "--out", tmp_path),
                      "--out", "cannot write", "double_pendulum")


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0,
                    reason="root writes into a read-only folder")
def test_out_read_only(tmp_path):
    out = tmp_path / "ro"
    out.mkdir()
    out.chmod(0o500)
    try:
        assert_user_error(hybridgen("codegen", SMALL_TASK, "--out", out), "--out",
                          "Permission denied")
    finally:
        out.chmod(0o700)


def test_simulate_out_is_a_file(tmp_path):
    (tmp_path / "file").write_text("")
    assert_user_error(hybridgen("simulate", CONTROL_TASK, "--out", tmp_path / "file"),
                      "hybridgen simulate: error: --out", "a file is in the way")


@pytest.mark.parametrize(
    ("manifest", "expected"),
    [
        ("{not json", "is not valid JSON"),
        ("[1, 2]", "not a JSON object"),
        (json.dumps({"task": {"name": "jaco_plane"}}), "no 'functions' table"),
        (json.dumps({"task": {"name": "other"}, "functions": {"f": {}}, "contract": {}}),
         "it is task 'other', not 'jaco_plane'"),
        # Shaped like a manifest, but its function has no spec and there is no C: the runtime's
        # own error, on one line.
        (json.dumps({"task": {"name": "jaco_plane"}, "functions": {"f": {}}, "contract": {}}),
         "cannot load the generated code in"),
    ],
    ids=["not_json", "not_object", "no_functions", "other_task", "unloadable"],
)
def test_simulate_malformed_manifest(tmp_path, manifest, expected):
    folder = tmp_path / "gen" / "jaco_plane"
    folder.mkdir(parents=True)
    (folder / "manifest.json").write_text(manifest)
    assert_user_error(hybridgen("simulate", CONTROL_TASK, "--generated", tmp_path / "gen",
                                "--out", tmp_path / "sim"),
                      "hybridgen simulate: error:", expected)


def test_simulate_unloadable_generated_c(tmp_path):
    """A real manifest next to a C file that does not compile: a one-line error."""
    folder = tmp_path / "gen" / "jaco_plane"
    shutil.copytree(ROOT / "generated" / "jaco_plane", folder)
    (folder / "jaco_plane.c").write_text("this is not C\n")
    env_cache = tmp_path / "cache"
    proc = subprocess.run([sys.executable, "-m", "hybridgen", "simulate", str(CONTROL_TASK),
                           "--generated", str(tmp_path / "gen"), "--out", str(tmp_path / "sim")],
                          cwd=ROOT, capture_output=True, text=True, check=False,
                          env=dict(os.environ, HYBRIDGEN_CACHE=str(env_cache)))
    assert_user_error(proc, "hybridgen simulate: error: cannot load the generated code in")


def test_a_reader_that_leaves_early_gets_no_traceback(tmp_path, monkeypatch, capsys):
    """`hybridgen codegen --list-robots | head -1`: stdout's reader has gone, every write raises
    BrokenPipeError; the CLI returns 1 with nothing on stderr, like any Unix filter (Python's
    own handling prints a traceback), and points stdout's descriptor at /dev/null so that the
    interpreter's final flush cannot raise again. In-process, so no timing decides when the
    pipe breaks."""
    from hybridgen.__main__ import main

    class Gone(io.TextIOBase):
        def __init__(self, fd: int) -> None:
            self.fd = fd

        def write(self, text: str) -> int:
            raise BrokenPipeError(32, "Broken pipe")

        def fileno(self) -> int:
            return self.fd

    fd = os.open(tmp_path / "stdout", os.O_WRONLY | os.O_CREAT)
    try:
        monkeypatch.setattr(sys, "stdout", Gone(fd))
        assert main(["codegen", "--list-robots"]) == 1
        assert os.path.samestat(os.fstat(fd), os.stat(os.devnull))
    finally:
        os.close(fd)
    assert capsys.readouterr().err == ""


def test_a_compiler_that_fails_is_one_line(tmp_path):
    """codegen compiles the C once (its stack use): a C compiler that fails (CC=false here; a
    hold-out URDF's joint table once did not compile) is one line naming the task, exit 2,
    and --out holds no partial task folder (it printed a BuildError traceback)."""
    proc = subprocess.run([sys.executable, "-m", "hybridgen", "codegen", SMALL_TASK, "--out",
                           tmp_path], cwd=ROOT, capture_output=True, text=True, check=False,
                          env={**os.environ, "CC": "false"})
    assert_user_error(proc, "hybridgen codegen: error: task 'double_pendulum': stack-usage "
                      "build of")
    assert not (tmp_path / "double_pendulum").exists()
