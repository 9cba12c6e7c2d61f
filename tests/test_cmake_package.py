"""The CMake package of generated/ (derive/package.py): configure, build and install tasks into
a temporary prefix, then build and run a separate consumer against the installed package,
in C and C++ through find_package (examples/cmake_consumer) and in C through pkg-config, and
compare what it prints with the same function called from Python. The installed tree is
relocatable (moved, it still builds both ways), a missing component fails find_package with a
message naming it, and a shared build links too."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hybridgen.derive.package import FILE, cmake_package_text
from hybridgen.runtime import load
from hybridgen.runtime.core.build import compiler

ROOT = Path(__file__).resolve().parents[1]
GENERATED = ROOT / "generated"


def cmake() -> str:
    """The cmake of this environment (the venv's, from the dev extra), else the PATH's."""
    here = Path(sys.executable).with_name("cmake")
    found = str(here) if here.is_file() else shutil.which("cmake")
    assert found, "cmake is needed (pip install -e '.[dev]' installs it)"
    return found


def run(*args: object, cwd: Path | None = None, env: dict[str, str] | None = None
        ) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run([str(a) for a in args], capture_output=True, text=True, cwd=cwd,
                          env=env, check=False)
    assert proc.returncode == 0, f"{args}:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc


def configure(source: Path, build: Path, *options: str) -> None:
    run(cmake(), "-S", source, "-B", build, f"-DCMAKE_C_COMPILER={compiler()}",
        "-DCMAKE_BUILD_TYPE=Release", *options)


@pytest.fixture(scope="module")
def prefix(tmp_path_factory) -> Path:
    """generated/ with HYBRIDGEN_TASKS=panda;double_pendulum, built and installed."""
    tmp = tmp_path_factory.mktemp("cmake")
    configure(GENERATED, tmp / "build", "-DHYBRIDGEN_TASKS=panda;double_pendulum")
    run(cmake(), "--build", tmp / "build", "--parallel", "2")
    run(cmake(), "--install", tmp / "build", "--prefix", tmp / "prefix")
    return tmp / "prefix"


def python_reference(q: np.ndarray) -> np.ndarray:
    out = load(GENERATED / "panda")["dynamics"](q=q, q_dot=np.zeros(7))
    return np.r_[out["g"], np.diag(out["M"])]


def printed(stdout: str) -> tuple[int, np.ndarray]:
    lines = stdout.split("\n")
    status = int(lines[0].split()[1])
    return status, np.array([float(line.split()[1]) for line in lines[1:] if line])


def consumer_via_find_package(prefix: Path, build: Path) -> list[Path]:
    configure(ROOT / "examples" / "cmake_consumer", build, f"-DCMAKE_PREFIX_PATH={prefix}",
              f"-DCMAKE_CXX_COMPILER={shutil.which('c++') or 'c++'}")
    run(cmake(), "--build", build)
    return [build / "consumer_c", build / "consumer_cxx"]


def consumer_via_pkg_config(prefix: Path, build: Path) -> Path:
    env = dict(os.environ, PKG_CONFIG_PATH=str(prefix / "lib" / "pkgconfig"))
    flags = run("pkg-config", "--cflags", "--libs", "hybridgen_panda", env=env).stdout.split()
    build.mkdir(parents=True, exist_ok=True)
    run(compiler(), "-std=c99", "-O2", "-Wall", "-Werror",
        ROOT / "examples" / "cmake_consumer" / "main.c", *flags, "-o", build / "consumer_pc")
    return build / "consumer_pc"


def test_the_package_file_is_the_one_codegen_writes():
    assert (GENERATED / FILE).read_text() == cmake_package_text()


def test_installed_tree(prefix):
    """Library, headers, manifest, CMake config (with version file) and pkg-config file of
    each built task, at the documented places; share/hybridgen/<task> loads as a task folder."""
    for task in ("panda", "double_pendulum"):
        assert (prefix / "lib" / f"libhybridgen_{task}.a").is_file()
        for header in (f"{task}.h", f"{task}_casadi.h"):
            assert (prefix / "include" / "hybridgen" / task / header).is_file()
        manifest = prefix / "share" / "hybridgen" / task / "manifest.json"
        assert json.loads(manifest.read_text())["task"]["name"] == task
        assert (prefix / "lib" / "cmake" / "hybridgen" / f"hybridgen_{task}.cmake").is_file()
        assert (prefix / "lib" / "pkgconfig" / f"hybridgen_{task}.pc").is_file()
    assert (prefix / "lib" / "cmake" / "hybridgen" / "hybridgenConfigVersion.cmake").is_file()
    # the installed share/ folder is a task folder the runtime loads (every digest checked)
    installed = load(prefix / "share" / "hybridgen" / "panda")["dynamics"]
    q = np.full(7, 0.1)
    assert np.array_equal(installed(q=q, q_dot=np.zeros(7))["g"], python_reference(q)[:7])


def test_consumers_in_c_and_cpp_agree_with_python(prefix, tmp_path):
    """find_package (C and C++) and pkg-config (C) consumers print g(q) and diag M(q) equal to
    the same generated function called from Python (1e-13), at the default and a given q."""
    binaries = [*consumer_via_find_package(prefix, tmp_path / "fp"),
                consumer_via_pkg_config(prefix, tmp_path / "pc")]
    rng = np.random.default_rng(11)
    for q in (np.full(7, 0.1), rng.uniform(-1.5, 1.5, 7)):
        expected = python_reference(q)
        for binary in binaries:
            status, values = printed(run(binary, *map(repr, q.tolist())).stdout)
            assert status == 0
            assert np.allclose(values, expected, rtol=1e-13, atol=1e-13), binary.name


def test_installed_tree_is_relocatable(prefix, tmp_path):
    """The prefix moved elsewhere still serves find_package and pkg-config."""
    moved = tmp_path / "elsewhere"
    shutil.copytree(prefix, moved)
    binaries = [*consumer_via_find_package(moved, tmp_path / "fp"),
                consumer_via_pkg_config(moved, tmp_path / "pc")]
    for binary in binaries:
        status, values = printed(run(binary).stdout)
        assert status == 0 and np.allclose(values, python_reference(np.full(7, 0.1)),
                                           rtol=1e-13, atol=1e-13)


def test_a_missing_component_fails_with_its_name(prefix, tmp_path):
    source = tmp_path / "src"
    source.mkdir()
    (source / "CMakeLists.txt").write_text(
        "cmake_minimum_required(VERSION 3.16)\nproject(c C)\n"
        "find_package(hybridgen REQUIRED COMPONENTS panda no_such_task)\n")
    proc = subprocess.run([cmake(), "-S", str(source), "-B", str(tmp_path / "b"),
                           f"-DCMAKE_PREFIX_PATH={prefix}"], capture_output=True, text=True,
                          check=False)
    assert proc.returncode != 0
    assert "hybridgen has no task 'no_such_task'" in proc.stderr + proc.stdout


def test_every_task_folder_is_a_target_and_a_shared_build_links(tmp_path):
    """Without HYBRIDGEN_TASKS every generated task is a target (configure only); a shared
    library of one task builds and installs with its soname-versioned file."""
    configure(GENERATED, tmp_path / "all")
    targets = run(cmake(), "--build", tmp_path / "all", "--target", "help").stdout
    for task in sorted(p.parent.name for p in GENERATED.glob("*/manifest.json")):
        assert f"... {task}\n" in targets + "\n", task
    configure(GENERATED, tmp_path / "shared", "-DHYBRIDGEN_TASKS=double_pendulum",
              "-DBUILD_SHARED_LIBS=ON")
    run(cmake(), "--build", tmp_path / "shared")
    run(cmake(), "--install", tmp_path / "shared", "--prefix", tmp_path / "prefix")
    assert (tmp_path / "prefix" / "lib" / "libhybridgen_double_pendulum.so").exists()


def test_a_task_list_naming_no_generated_folder_is_refused(tmp_path):
    proc = subprocess.run([cmake(), "-S", str(GENERATED), "-B", str(tmp_path / "b"),
                           "-DHYBRIDGEN_TASKS=panda;not_a_task"], capture_output=True,
                          text=True, check=False)
    assert proc.returncode != 0
    assert "not_a_task has no not_a_task.c (not a generated task)" in " ".join(
        proc.stderr.split())
