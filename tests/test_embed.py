"""examples/embed builds from the generated files and libm alone, and runs its loop."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EMBED = ROOT / "examples" / "embed"


@pytest.mark.parametrize("task", ["panda", "double_pendulum"])
def test_make_builds_and_runs_the_loop(task, tmp_path):
    # A copy of the example and of the task folder only: nothing else is reachable.
    (tmp_path / "examples").mkdir()
    shutil.copytree(EMBED, tmp_path / "examples" / "embed",
                    ignore=shutil.ignore_patterns("build"))
    shutil.copytree(ROOT / "generated" / task, tmp_path / "generated" / task)
    proc = subprocess.run(["make", "-C", str(tmp_path / "examples" / "embed"), "run",
                           f"TASK={task}", "TICKS=50"], capture_output=True, text=True,
                          check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "50 ticks at 1000 Hz" in proc.stdout
    assert "NaN input -> status -2" in proc.stdout
    binary = tmp_path / "examples" / "embed" / "build" / f"embed_{task}"
    libs = subprocess.run(["ldd", str(binary)], capture_output=True, text=True).stdout
    names = {line.split()[0] for line in libs.splitlines() if line.strip()}
    allowed = ("linux-vdso", "libm.so", "libc.so", "/lib64/ld-linux", "ld-linux")
    assert all(any(n.startswith(a) or a in n for a in allowed) for n in names), names


def test_cmake_builds_the_example(tmp_path):
    if shutil.which("cmake") is None:
        pytest.skip("cmake not installed")
    build = tmp_path / "build"
    configure = subprocess.run(["cmake", "-S", str(EMBED), "-B", str(build), "-DTASK=ur5"],
                               capture_output=True, text=True, check=False)
    assert configure.returncode == 0, configure.stderr
    proc = subprocess.run(["cmake", "--build", str(build)], capture_output=True, text=True,
                          check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    run = subprocess.run([str(build / "embed_ur5"), "20"], capture_output=True, text=True,
                         check=False)
    assert run.returncode == 0 and "20 ticks" in run.stdout


def test_paper_000_tick_builds_and_runs(tmp_path):
    """examples/embed/rod_loop.c: contact + force_loop + decoupled_control of panda_rod in the
    1 kHz loop, from the generated folder and libm alone; an asymmetric metric gives -6."""
    (tmp_path / "examples").mkdir()
    shutil.copytree(EMBED, tmp_path / "examples" / "embed",
                    ignore=shutil.ignore_patterns("build"))
    shutil.copytree(ROOT / "generated" / "panda_rod", tmp_path / "generated" / "panda_rod")
    proc = subprocess.run(["make", "-C", str(tmp_path / "examples" / "embed"), "rod",
                           "TICKS=50"], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "50 ticks at 1000 Hz: paper-000 tick" in proc.stdout
    assert "asymmetric A -> status -6" in proc.stdout
