"""The generated header an embedder uses alone: compiles as C99 and C++17, its macros and joint
table agree with the manifest and with Pinocchio, q_from_angles builds Pinocchio's layout, the
stated stack bound holds, and the post-processing of CasADi's text fails loudly."""

from __future__ import annotations

import ctypes
import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from hybridgen.derive import c_text
from hybridgen.derive.codegen import generate
from hybridgen.derive.models import example_robot_urdf
from hybridgen.derive.task import task_from_urdf
from hybridgen.runtime.core.build import compiler

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = sorted(p for p in (ROOT / "generated").iterdir() if p.is_dir())
KINOVA = "kinova_description/robots/kinova.urdf"
WARN = ["-Wall", "-Wextra", "-Werror", "-pedantic"]


def manifest(folder: Path) -> dict:
    return json.loads((folder / "manifest.json").read_text())


@pytest.mark.parametrize("folder", FOLDERS, ids=lambda p: p.name)
@pytest.mark.parametrize("header", ["{}.h", "{}_casadi.h"])
@pytest.mark.parametrize("language", ["c99", "c++17"])
def test_header_compiles_alone(folder, header, language, tmp_path):
    cxx = shutil.which("c++") or shutil.which("g++")
    if language == "c++17" and cxx is None:
        pytest.skip("no C++ compiler")
    src = tmp_path / ("use.cpp" if language == "c++17" else "use.c")
    src.write_text(f'#include "{header.format(folder.name)}"\nint main(void) {{ return 0; }}\n')
    cc = cxx if language == "c++17" else compiler()
    proc = subprocess.run([cc, f"-std={language}", *WARN, f"-I{folder}", "-c", str(src), "-o",
                           str(tmp_path / "use.o")], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr


def defines(folder: Path) -> dict[str, str]:
    text = (folder / f"{folder.name}.h").read_text()
    return dict(re.findall(r"^#define (\w+) (\S+)", text, re.MULTILINE))


@pytest.mark.parametrize("folder", FOLDERS, ids=lambda p: p.name)
def test_size_macros_match_the_manifest(folder):
    m, macros, up = manifest(folder), defines(folder), folder.name.upper()
    assert int(macros[f"{up}_NQ"]) == m["robot"]["nq"]
    assert int(macros[f"{up}_NV"]) == m["robot"]["nv"]
    assert int(macros[f"{up}_NJOINTS"]) == len(m["robot"]["joints"])
    if "contact" in m:
        assert int(macros[f"{up}_CONTACT_RANK"]) == m["contact"]["rank"]
    else:
        assert f"{up}_CONTACT_RANK" not in macros
    checked = 0
    for fn, spec in m["functions"].items():
        for kind in ("inputs", "outputs"):
            for port in spec[kind]:
                key = f"{up}_{fn.upper()}_{kind[:-4].upper()}_{port['name'].upper()}"
                assert int(macros[key + "_LEN"]) == int(np.prod(port["shape"])), key
                if len(port["shape"]) == 2:
                    assert [int(macros[key + "_ROWS"]), int(macros[key + "_COLS"])] == \
                        port["shape"], key
                checked += 1
    assert checked == sum(len(s["inputs"]) + len(s["outputs"]) for s in m["functions"].values())


@pytest.mark.parametrize("folder", FOLDERS, ids=lambda p: p.name)
def test_every_port_is_documented_in_its_block(folder):
    """Each function's doc block names every port with its shape, unit and (for 6D
    quantities) frame; no unit 'various'."""
    text = (folder / f"{folder.name}.h").read_text()
    for fn, spec in manifest(folder)["functions"].items():
        block = text.split(f"/* ==== {folder.name}_{fn}(", 1)[1].split("*/", 1)[0]
        for port in spec["inputs"] + spec["outputs"]:
            shape = "x".join(map(str, port["shape"]))
            assert f"  {port['name']}[{shape}" in block, (fn, port["name"])
            assert f"unit {port['unit']}" in block, (fn, port["name"])
            if port["frame"]:
                assert f"frame: {port['frame']}" in block, (fn, port["name"])
        assert "Stack: <= " in block


@pytest.fixture(scope="module")
def jaco(tmp_path_factory):
    """A Kinova Jaco (nq 9, nv 6: three continuous joints) generated and compiled."""
    task = task_from_urdf(example_robot_urdf(KINOVA), "j2s6s200_end_effector", "jaco", [],
                          ["dynamics"])
    folder = generate(task, tmp_path_factory.mktemp("jaco") / "jaco")
    lib = folder / "libjaco.so"
    subprocess.run([compiler(), "-std=c99", "-O2", "-fPIC", "-shared", *WARN, f"-I{folder}",
                    str(folder / "jaco.c"), "-o", str(lib), "-lm"], check=True)
    return task, folder, ctypes.CDLL(str(lib))


class JointInfo(ctypes.Structure):
    _fields_ = [("name", ctypes.c_char_p), ("kind", ctypes.c_int), ("idx_q", ctypes.c_int),
                ("idx_v", ctypes.c_int), ("lower", ctypes.c_double), ("upper", ctypes.c_double),
                ("velocity", ctypes.c_double), ("effort", ctypes.c_double)]


def test_joint_table_holds_the_urdf_limits(jaco):
    """Names, kinds, indices and limits against the Pinocchio model built from the URDF."""
    task, folder, lib = jaco
    model = pin.buildModelFromUrdf(str(example_robot_urdf(KINOVA)))
    assert (model.nq, model.nv) == (9, 6)
    table = (JointInfo * 6).in_dll(lib, "jaco_joints")
    kinds = {0: "revolute", 1: "prismatic", 2: "continuous"}
    for row in table:
        jid = model.getJointId(row.name.decode())
        joint = model.joints[jid]
        assert (row.idx_q, row.idx_v) == (joint.idx_q, joint.idx_v)
        continuous = joint.nq == 2
        assert kinds[row.kind] == ("continuous" if continuous else "revolute")
        if continuous:
            assert row.lower == -np.inf and row.upper == np.inf
        else:
            assert (row.lower, row.upper) == (model.lowerPositionLimit[joint.idx_q],
                                              model.upperPositionLimit[joint.idx_q])
        assert (row.velocity, row.effort) == (model.velocityLimit[joint.idx_v],
                                              model.effortLimit[joint.idx_v])
    assert sum(row.kind == 2 for row in table) == 3


def test_q_from_angles_is_pinocchios_layout(jaco):
    """q_from_angles(angles) = pin.integrate(neutral, angles) for any angles (the tangent of
    each joint is its angle), exactly up to round-off; angles_from_q inverts it (mod 2 pi);
    a NaN angle is refused with q zeroed."""
    task, folder, lib = jaco
    model = task.robot.model
    arr = ctypes.POINTER(ctypes.c_double)
    rng = np.random.default_rng(3)
    for _ in range(50):
        angles = rng.uniform(-3.0, 3.0, 6)
        q = np.zeros(9)
        status = lib.jaco_q_from_angles(angles.ctypes.data_as(arr), q.ctypes.data_as(arr))
        assert status == 0
        expected = pin.integrate(model, pin.neutral(model), angles)
        assert np.abs(q - expected).max() <= 4e-16
        back = np.zeros(6)
        assert lib.jaco_angles_from_q(q.ctypes.data_as(arr), back.ctypes.data_as(arr)) == 0
        assert np.abs(np.angle(np.exp(1j * (back - angles)))).max() <= 1e-15
    angles[2] = np.nan
    q = np.ones(9)
    assert lib.jaco_q_from_angles(angles.ctypes.data_as(arr), q.ctypes.data_as(arr)) == -2
    assert not q.any()


def test_stack_bound_covers_the_frames(jaco):
    """The header's bound per function is at least the _eval frame the compiler reports, and
    the manifest carries the same number."""
    task, folder, lib = jaco
    m = manifest(folder)
    text = (folder / "jaco.h").read_text()
    bound = m["functions"]["dynamics"]["stack_bytes"]
    assert isinstance(bound, int) and bound > 0
    assert re.search(rf"jaco_dynamics_eval +<= {bound} bytes", text)
    su_dir = folder / "su"
    su_dir.mkdir()
    subprocess.run([compiler(), "-std=c99", "-O2", "-fstack-usage", f"-I{folder}", "-c",
                    str(folder / "jaco.c"), "-o", str(su_dir / "jaco.o")], check=True, cwd=su_dir)
    frames = {line.split("\t")[0].rsplit(":", 1)[-1]: int(line.split("\t")[1])
              for line in (su_dir / "jaco.su").read_text().splitlines()}
    assert frames["jaco_dynamics_eval"] <= bound
    qualifiers = [line.split("\t")[2] for line in (su_dir / "jaco.su").read_text().splitlines()]
    assert set(qualifiers) == {"static"}, qualifiers


def test_postprocessing_fails_loudly_on_changed_casadi_text():
    """Each step of derive/c_text.py raises when CasADi's text no longer has the expected
    shape, instead of leaving the code silently unchanged."""
    code = (ROOT / "generated/panda_rod/panda_rod.c").read_text()
    # The committed file is post-processed: undo the min/max inlining to get CasADi's shape.
    raw = code.replace("  return (x > y || y != y) ? x : y; /* fmax: a NaN argument loses */",
                       "  return fmax(x, y);").replace(
        "  return (x < y || y != y) ? x : y; /* fmin: a NaN argument loses */",
        "  return fmin(x, y);")
    assert c_text.inline_min_max(raw) == code
    with pytest.raises(c_text.CasadiTextError, match="casadi_fmax"):
        c_text.inline_min_max(raw.replace("  return fmax(x, y);", "  return my_fmax(x, y);"))
    with pytest.raises(c_text.CasadiTextError, match="casadi_fmin"):
        c_text.inline_min_max(raw.replace("casadi_real casadi_fmin(casadi_real x, casadi_real y)",
                                          "double casadi_fmin(double x, double y)"))
    with pytest.raises(c_text.CasadiTextError, match="panda_rod_nowhere"):
        c_text.void_unused_parameters(raw, ["panda_rod_dynamics", "panda_rod_nowhere"])
    assert "(void)mem;" in c_text.void_unused_parameters(raw, ["panda_rod_dynamics"])
    assert c_text.ascii("θ̇'_u = Ω_f(Λ_0) Jᵀ ⁰M_f 𝒩") == (
        "theta_dot'_u = Omega_f(Lambda_0) J^T ^0M_f N_cal")
    with pytest.raises(c_text.CasadiTextError, match="no ASCII form"):
        c_text.ascii("x ∈ R")


def test_a_urdf_without_limits_gets_unbounded_entries():
    """double_pendulum's URDF gives lower = upper = 0 and zero velocity and effort: no limits,
    written as None in the manifest and +-INFINITY in the table (a clamp to 0 would freeze
    the robot)."""
    folder = ROOT / "generated" / "double_pendulum"
    for joint in manifest(folder)["robot"]["joints"]:
        assert joint["limits"] == {"lower": None, "upper": None, "velocity": None,
                                   "effort": None}
    source = (folder / "double_pendulum.c").read_text()
    assert '{"joint1", DOUBLE_PENDULUM_JOINT_REVOLUTE, 0, 0, -INFINITY, INFINITY, INFINITY, ' \
           'INFINITY}' in source


@pytest.mark.parametrize("language", ["c99", "c++17"])
def test_probe_header_compiles_alone_and_documents_its_checks(probe_folder, language, tmp_path):
    """The test-only probe (tests/contract_probe.py: spd, identity_plus_spd, converged): its
    header compiles alone, its source under the strict flags with -Wvla (the LDL^T helper's
    array is sized at generation), and the doc block names each port's check."""
    test_header_compiles_alone(probe_folder, "{}.h", language, tmp_path)
    test_every_port_is_documented_in_its_block(probe_folder)
    proc = subprocess.run([compiler(), "-std=c99", "-O2", "-Wvla", *WARN, f"-I{probe_folder}",
                           "-c", str(probe_folder / "contract_probe.c"), "-o",
                           str(tmp_path / "probe.o")], capture_output=True, text=True,
                          check=False)
    assert proc.returncode == 0, proc.stderr
    text = (probe_folder / "contract_probe.h").read_text()
    block = text.split("/* ==== contract_probe_gains(", 1)[1].split("*/", 1)[0]
    for port, check in (("K_P", "spd"), ("K_F", "identity_plus_spd"), ("converged", "converged")):
        entry = re.split(r"\n \*   (?! )", block.split(f"  {port}[", 1)[1])[0]
        assert f"checked: {check}" in entry, port
    assert "positive: degraded" in text and "or where none is negative the largest" in text


MATH_H = {f"{name}{suffix}" for name in (
    "sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh", "asinh",
    "acosh", "atanh", "exp", "expm1", "log", "log10", "log1p", "pow", "sqrt", "cbrt", "hypot",
    "fabs", "floor", "ceil", "fmod", "erf", "copysign", "fmin", "fmax", "round", "trunc")
    for suffix in ("", "f")}
"""C99 <math.h> functions a kernel might call (double and float forms)."""


def test_stack_bound_says_what_it_covers_and_the_libm_margin_holds(tmp_path):
    """stack_bytes counts the generated code's frames only (the .su file has no libm frame):
    the manifest and the header say so and give the margin to add, and the margin covers the
    deepest call of every libm function the generated code makes on this host's libm
    (bench/libm_stack.c: glibc 2.36 x86-64 168 B, cos; the Cortex-M7's newlib 92 B,
    tests/test_cortex_m7.py). Before, the M7's measured stack exceeded stack_bytes by up to
    64 B with no word saying why."""
    folder = ROOT / "generated" / "panda_rod"
    usage = manifest(folder)["stack_usage"]
    margin = usage["libm_margin_bytes"]
    assert "not libm's" in usage["covers"] and margin > 0
    assert f"add\n * {margin} bytes for libm's" in (folder / "panda_rod.h").read_text()
    code = "\n".join(line for c in sorted((ROOT / "generated").glob("*/*.c"))
                     for line in c.read_text().splitlines() if not line.startswith("#"))
    measured = {}
    subprocess.run([compiler(), "-std=c99", "-O2", str(ROOT / "bench" / "libm_stack.c"),
                    "-o", str(tmp_path / "libm_stack"), "-lm", "-lpthread", "-Wl,-z,now"],
                   check=True)
    for line in subprocess.run([str(tmp_path / "libm_stack")], capture_output=True, text=True,
                               check=True).stdout.splitlines():
        name, depth = line.split()
        measured[name] = int(depth)
    called = set(re.findall(r"\b([a-z]+[0-9]?f?)\(", code)) & MATH_H
    assert called <= set(measured), called - set(measured)  # every call is measured
    assert 0 < max(measured.values()) <= margin, measured


def test_stack_bound_covers_the_refusal_path(tmp_path):
    """A torque-producing function's bound covers the refusal chain too: _eval, every typed
    helper, _refuse, the safe kernel <task>_<fn>_safe and its casadi_f<m> (compiled here)."""
    folder = ROOT / "generated" / "panda_rod"
    bound = manifest(folder)["functions"]["decoupled_control"]["stack_bytes"]
    subprocess.run([compiler(), "-std=c99", "-O2", "-fstack-usage", f"-I{folder}", "-c",
                    str(folder / "panda_rod.c"), "-o", str(tmp_path / "t.o")], check=True,
                   cwd=tmp_path)
    frames: dict[str, int] = {}
    for line in (tmp_path / "t.su").read_text().splitlines():  # a clone: f3.constprop
        name = line.split("\t")[0].rsplit(":", 1)[-1].split(".")[0]
        frames[name] = max(frames.get(name, 0), int(line.split("\t")[1]))
    code = (folder / "panda_rod.c").read_text()

    def kernel(entry: str) -> int:  # casadi_f<k> is the symbol panda_rod__f<k>
        k = re.search(rf"int {entry}\(const casadi_real\*\* arg.*?\n  return casadi_(f\d+)\(",
                      code, re.S)
        assert k, entry
        return frames[f"panda_rod__{k.group(1)}"]

    safe = "panda_rod_decoupled_control_safe"
    assert safe in frames
    refusal = (frames["panda_rod_decoupled_control_eval"]
               + frames.get("panda_rod_decoupled_control_refuse", 0) + frames[safe]
               + kernel(safe))
    assert refusal <= bound, (refusal, bound)
    # The main chain: the kernel's frame (kilobytes: 2.3 kB for decoupled_control) is counted.
    main = frames["panda_rod_decoupled_control_eval"] + kernel("panda_rod_decoupled_control")
    assert main <= bound, (main, bound)


def test_hoisted_io_pointers_keep_casadis_null_rules(tmp_path):
    """derive/c_text.hoist_io_pointers on a CasADi kernel, compiled strictly: the same outputs
    as CasADi's evaluator, an input passed as NULL read as zeros and an output passed as NULL
    skipped (CasADi's rules for its entry points); a kernel using arg[ or res[ otherwise, or no
    kernel at all, raises."""
    import ctypes
    import shutil
    import subprocess

    import casadi as cs
    import numpy as np

    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        pytest.skip("no C compiler")
    x, y = cs.SX.sym("x", 3), cs.SX.sym("y", 2)
    fn = cs.Function("probe", [x, y], [x[0] * y[1] + cs.sin(x), cs.vertcat(x[2] - y[0], y[1])])
    gen = cs.CodeGenerator("probe.c", {"with_header": False, "verbose": False})
    gen.add(fn)
    source = Path(gen.generate(str(tmp_path) + "/"))
    raw = c_text.inline_min_max(c_text.void_unused_parameters(source.read_text(), ["probe"]))
    text = c_text.hoist_io_pointers(raw)
    assert "arg[0]? arg[0]" not in text and "if (res[" not in text
    assert "static const casadi_real hybridgen_zeros[3] = {0};" in text
    source.write_text(text)
    lib_path = tmp_path / "probe.so"
    subprocess.run([cc, "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2", "-fPIC",
                    "-shared", str(source), "-o", str(lib_path), "-lm"], check=True)
    lib = ctypes.CDLL(str(lib_path))
    lib.probe.restype = ctypes.c_int
    P = ctypes.POINTER(ctypes.c_double)

    def call(xv, yv, outputs):
        args = (P * 2)(*[v.ctypes.data_as(P) if v is not None else None for v in (xv, yv)])
        res = (P * 2)(*[o.ctypes.data_as(P) if o is not None else None for o in outputs])
        iw, w = (ctypes.c_longlong * 8)(), (ctypes.c_double * 64)()
        assert lib.probe(args, res, iw, w, 0) == 0

    xv, yv = np.array([0.3, -1.2, 2.0]), np.array([0.5, -0.7])
    o0, o1 = np.full(3, 7.0), np.full(2, 7.0)
    call(xv, yv, (o0, o1))
    ref = fn(xv, yv)
    assert np.array_equal(o0, np.array(ref[0]).ravel()) and np.array_equal(
        o1, np.array(ref[1]).ravel())
    o0, o1 = np.full(3, 7.0), np.full(2, 7.0)
    call(xv, None, (o0, None))  # y NULL: zeros; the second output NULL: not written
    assert np.array_equal(o0, np.array(fn(xv, np.zeros(2))[0]).ravel())
    with pytest.raises(c_text.CasadiTextError, match="casadi_f0 uses arg"):
        c_text.hoist_io_pointers(raw.replace("arg[1]? arg[1][1] : 0", "arg[1][1]", 1))
    with pytest.raises(c_text.CasadiTextError, match="no SX kernel"):
        c_text.hoist_io_pointers(raw.replace("static int casadi_f0(", "static int other_f0("))
