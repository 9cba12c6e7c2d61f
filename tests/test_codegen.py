"""Generated C: strict compilation, exported symbols, determinism, manifest, golden folders."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hybridgen.derive.codegen import generate
from hybridgen.derive.task import load_task
from hybridgen.runtime.core.build import compiler

ROOT = Path(__file__).resolve().parents[1]
TASKS = sorted((ROOT / "tasks").glob("*.toml"))
STRICT = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-Wvla", "-O2"]
FORBIDDEN = {"malloc", "calloc", "realloc", "free", "printf", "fprintf", "puts", "abort",
             "exit"}


def codegen_cli(*args: str, hashseed: str = "0") -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONHASHSEED=hashseed)
    return subprocess.run([sys.executable, "-m", "hybridgen", "codegen", *args], cwd=ROOT,
                          env=env, capture_output=True, text=True, check=False)


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory):
    """Every task regenerated twice, under two PYTHONHASHSEEDs."""
    out = {}
    for seed in ("0", "4242"):
        folder = tmp_path_factory.mktemp(f"gen{seed}")
        proc = codegen_cli(*map(str, TASKS), "--out", str(folder), hashseed=seed)
        assert proc.returncode == 0, proc.stderr
        out[seed] = folder
    return out


def folder_files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


def test_generated_folder_is_what_make_codegen_writes(regenerated):
    committed = folder_files(ROOT / "generated")
    fresh = folder_files(regenerated["0"])
    stale = sorted(set(committed) ^ set(fresh))
    changed = sorted(k for k in set(committed) & set(fresh) if committed[k] != fresh[k])
    assert not stale and not changed, (
        f"generated/ is out of date (files added/removed: {stale}, changed: {changed}): "
        "run make codegen")


def test_codegen_is_byte_identical_under_another_hash_seed(regenerated):
    assert folder_files(regenerated["0"]) == folder_files(regenerated["4242"])


def test_every_task_has_a_generated_folder():
    names = {load_task(t).name for t in TASKS}
    assert names == {p.name for p in (ROOT / "generated").iterdir() if p.is_dir()}


@pytest.mark.parametrize("task", TASKS, ids=lambda p: p.stem)
def test_strict_compile_and_symbols(task, tmp_path):
    name = load_task(task).name
    folder = ROOT / "generated" / name
    obj = tmp_path / f"{name}.o"
    proc = subprocess.run([compiler(), *STRICT, "-c", str(folder / f"{name}.c"), "-o", str(obj)],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == "", proc.stderr
    nm = subprocess.run(["nm", str(obj)], capture_output=True, text=True, check=True).stdout
    defined, undefined = [], []
    for line in nm.splitlines():
        parts = line.split()
        if len(parts) == 2 and parts[0] == "U":
            undefined.append(parts[1])
        elif len(parts) == 3 and parts[1].isupper():
            defined.append(parts[2])
    assert defined, "no exported symbol"
    leaking = [s for s in defined if not s.startswith(f"{name}_")]
    assert not leaking, f"symbols without the task prefix: {leaking}"
    assert not FORBIDDEN & set(undefined), f"references {FORBIDDEN & set(undefined)}"
    libm = {"sin", "cos", "sincos", "sqrt", "atan2", "tan", "asin", "acos", "atan", "exp",
            "log", "pow", "fabs", "fmin", "fmax", "floor", "ceil", "fmod", "tanh", "sinh",
            "cosh", "log1p", "expm1", "erf", "copysign"}
    assert set(undefined) <= libm, f"references outside libm: {set(undefined) - libm}"


@pytest.mark.parametrize("task", TASKS, ids=lambda p: p.stem)
def test_generated_source_has_no_dynamic_memory_or_stdio(task):
    """(VLAs are refused by -Wvla -Werror in the strict compile.)"""
    name = load_task(task).name
    text = (ROOT / "generated" / name / f"{name}.c").read_text()
    for word in ("malloc", "free(", "printf", "<stdio.h>", "<stdlib.h>", "alloca"):
        assert word not in text
    banner = text.split("*/", 1)[0]
    assert "Do not edit" in banner and f"from {task.name}" in banner


def test_manifest_documents_every_port():
    manifest = json.loads((ROOT / "generated/panda/manifest.json").read_text())
    assert manifest["robot"]["nq"] == manifest["robot"]["nv"] == 7
    assert set(manifest["tools"]) == {"hybridgen", "casadi", "sympy", "pin",
                                      "example-robot-data"}
    assert manifest["tools"]["casadi"] == "3.8.2" and manifest["tools"]["pin"] == "4.1.0"
    assert len(manifest["robot"]["model_sha256"]) == 64
    assert len(manifest["task"]["sha256"]) == 64
    dyn = manifest["functions"]["dynamics"]
    shapes = {p["name"]: p["shape"] for p in dyn["outputs"]}
    assert shapes == {"M": [7, 7], "h": [7], "g": [7], "oMf": [4, 4], "J": [6, 7],
                      "J_dot_q_dot": [6]}
    assert dyn["sx_operations"] > 0
    for fn in manifest["functions"].values():
        for port in fn["inputs"] + fn["outputs"]:
            assert port["storage"] == "column-major"
            assert port["unit"] and port["symbol"] and port["description"]


def test_codegen_from_urdf_without_task_file(tmp_path):
    from hybridgen.derive.models import example_robot_urdf

    proc = codegen_cli("--urdf", str(example_robot_urdf("ur5")), "--frame", "tool0", "--name",
                       "arm", "--out", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    manifest = json.loads((tmp_path / "arm" / "manifest.json").read_text())
    assert list(manifest["functions"]) == ["dynamics"]
    # Same robot and function as the ur5 task: the same algorithm under another prefix.
    text = (tmp_path / "arm" / "arm.c").read_text()
    assert "arm_dynamics_eval" in text and "ur5_dynamics" not in text
    ur5 = json.loads((ROOT / "generated/ur5/manifest.json").read_text())
    assert (manifest["functions"]["dynamics"]["sx_operations"]
            == ur5["functions"]["dynamics"]["sx_operations"])


def test_cli_version_and_function_list():
    """`hybridgen --version` prints the installed version; `codegen --list-functions` names
    every registered function with its module (the --functions help points there)."""
    import importlib.metadata

    from hybridgen.derive.schemes import DERIVATIONS

    version = subprocess.run([sys.executable, "-m", "hybridgen", "--version"], cwd=ROOT,
                             capture_output=True, text=True, check=True).stdout
    assert version.strip() == f"hybridgen {importlib.metadata.version('hybridgen')}"
    proc = codegen_cli("--list-functions")
    assert proc.returncode == 0, proc.stderr
    listed = {line.split()[0]: line.split()[1] for line in proc.stdout.splitlines()}
    assert listed == {name: d.module for name, d in DERIVATIONS.items()}


def test_kinova_is_an_example_robot_short_name():
    """tasks/jaco_plane.toml names the Kinova Jaco2 by its short name: nq 9, nv 6 (three
    continuous joints)."""
    from hybridgen.derive.models import example_robot_urdf, load_urdf

    robot = load_urdf(example_robot_urdf("kinova"), "j2s6s200_end_effector", [])
    assert (robot.nq, robot.nv) == (9, 6)
    assert sum(j.kind == "continuous" for j in robot.joints) == 3


def test_codegen_cli_reports_bad_input(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[robot]\nexample_robot_data = "ur5"\nframe = "nope"\n')
    proc = codegen_cli(str(bad), "--out", str(tmp_path))
    assert proc.returncode == 2
    assert "no frame named 'nope'" in proc.stderr
    proc = codegen_cli("--urdf", "missing.urdf", "--frame", "f", "--name", "x")
    assert proc.returncode == 2 and "URDF file not found" in proc.stderr


def test_generate_is_deterministic_in_process(tmp_path):
    task = load_task(ROOT / "tasks/double_pendulum.toml")
    a = folder_files(generate(task, tmp_path / "a"))
    b = folder_files(generate(task, tmp_path / "b"))
    assert a == b


@pytest.mark.parametrize("task", TASKS, ids=lambda p: p.stem)
def test_generated_c_is_ascii(task):
    """Embedded toolchains need not accept UTF-8; the C and the header are plain ASCII."""
    name = load_task(task).name
    for suffix in (".c", ".h"):
        assert (ROOT / "generated" / name / f"{name}{suffix}").read_bytes().isascii()


def _compile_panda(tmp_path: Path, *flags: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([compiler(), *STRICT, *flags, "-I", str(ROOT / "generated/panda"), "-c",
                           str(ROOT / "generated/panda/panda.c"), "-o", str(tmp_path / "x.o")],
                          capture_output=True, text=True, check=False)


def _predefines(*flags: str) -> str:
    proc = subprocess.run([compiler(), *flags, "-dM", "-E", "-"], input="",
                          capture_output=True, text=True, check=False)
    return proc.stdout if proc.returncode == 0 else ""


# Flags that break the NaN/Inf guards (measured, see the comment at the top of
# derive/templates/task_typed.c.j2) -> the text of the #error that refuses them.
BROKEN_FP_FLAGS = {
    "-ffast-math": "-ffast-math breaks isfinite()",
    "-Ofast": "-ffast-math breaks isfinite()",
    "-ffinite-math-only": "-ffinite-math-only (or -fno-honor-nans -fno-honor-infinities)",
    "-fno-signed-zeros": "-fno-signed-zeros (also set by -funsafe-math-optimizations)",
    "-funsafe-math-optimizations": "-fno-signed-zeros (also set by -funsafe-math-optimizations)",
}


@pytest.mark.parametrize("flag", BROKEN_FP_FLAGS)
def test_flags_that_break_the_nan_guards_are_refused(tmp_path, flag):
    """Every flag that lets the compiler drop the NaN/Inf guards stops the build with an
    #error naming it (gcc: each defines __FAST_MATH__, __FINITE_MATH_ONLY__ = 1 or
    __NO_SIGNED_ZEROS__; clang defines no macro for -fno-signed-zeros and
    -funsafe-math-optimizations: skipped there, the guards are under a pragma instead)."""
    defined = _predefines(*STRICT, flag)
    if not any(m in defined for m in ("__FAST_MATH__ 1", "__FINITE_MATH_ONLY__ 1",
                                      "__NO_SIGNED_ZEROS__ 1")):
        pytest.skip(f"{compiler()} defines no macro for {flag}")
    proc = _compile_panda(tmp_path, flag)
    assert proc.returncode != 0 and BROKEN_FP_FLAGS[flag] in proc.stderr, proc.stderr


@pytest.mark.parametrize("flag", ["", "-fno-math-errno", "-fno-trapping-math",
                                  "-freciprocal-math", "-ffp-contract=fast",
                                  "-fno-finite-math-only"])
def test_harmless_fp_flags_compile_cleanly(tmp_path, flag):
    """Without a guard-breaking flag (or with one that no guard depends on) the generated C
    compiles under the strict flags, warning-free."""
    proc = _compile_panda(tmp_path, *([flag] if flag else []))
    assert proc.returncode == 0 and "#error" not in proc.stderr, proc.stderr


ODD_FRAME = 'tip */ #define X \\ "\u00e9" ??/'  # a comment's end, a quote, a trigraph, UTF-8
ODD_JOINT = 'j2 */ "x" ??= \u00e9'


def test_odd_urdf_names_compile_strictly(tmp_path):
    """Link and joint names are any XML string and reach the C: the banner and the joints'
    comment (c_comment: no delimiter, trigraph or non-ASCII left) and the joints table's string
    literals (c_string: escaped, the bytes of the UTF-8 name). A frame named ``tip */ ...``
    ended the banner's comment and the generated C did not compile (hold-out pass 3); now it
    compiles strictly, is ASCII, and ``<task>_joints[1].name`` is the URDF's name."""
    import ctypes
    from xml.sax.saxutils import quoteattr

    from hybridgen.runtime import load

    urdf = (ROOT / "tasks" / "robots" / "odd_arm.urdf").read_text()
    urdf = urdf.replace('<child link="tool"/>', f"<child link={quoteattr(ODD_FRAME)}/>")
    urdf = urdf.replace('<link name="tool"/>', f"<link name={quoteattr(ODD_FRAME)}/>")
    urdf = urdf.replace('<joint name="j2"', f"<joint name={quoteattr(ODD_JOINT)}")
    (tmp_path / "odd.urdf").write_text(urdf, encoding="utf-8")
    frame = json.dumps(ODD_FRAME)  # a TOML basic string is a JSON string here
    (tmp_path / "odd_names.toml").write_text(
        f'name = "odd_names"\n[robot]\nurdf = "odd.urdf"\nframe = {frame}\n'
        f"effort_limits = {{ {json.dumps(ODD_JOINT)} = 50.0 }}\n"
        '[codegen]\nfunctions = ["dynamics"]\n', encoding="utf-8")
    folder = generate(load_task(tmp_path / "odd_names.toml"), tmp_path / "gen" / "odd_names")
    for suffix in (".c", ".h"):
        assert (folder / f"odd_names{suffix}").read_bytes().isascii()
    proc = subprocess.run([compiler(), *STRICT, "-c", str(folder / "odd_names.c"), "-o",
                           str(tmp_path / "odd.o")], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    module = load(folder)
    out = module["dynamics"](q=np.array([0, 0, 0, 0, 1.0, 0, 0]), q_dot=np.zeros(6))  # j5: (1, 0)
    assert np.isfinite(out["M"]).all()
    lib = ctypes.CDLL(str(module.library_path))

    class Joint(ctypes.Structure):  # odd_names_joint_info (odd_names.h)
        _fields_ = [("name", ctypes.c_char_p), ("kind", ctypes.c_int), ("idx_q", ctypes.c_int),
                    ("idx_v", ctypes.c_int), ("lower", ctypes.c_double),
                    ("upper", ctypes.c_double), ("velocity", ctypes.c_double),
                    ("effort", ctypes.c_double)]

    joints = (Joint * 2).in_dll(lib, "odd_names_joints")
    assert joints[0].name.decode() == "j1"
    assert joints[1].name.decode() == ODD_JOINT and joints[1].effort == 50.0
