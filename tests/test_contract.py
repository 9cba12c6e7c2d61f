"""One contract (runtime/core/contract.py): every copy agrees with it, and the runtime core
imports without the derivation stack and compiles nothing at import."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hybridgen.runtime import StatusError, load
from hybridgen.runtime.core import contract
from hybridgen.runtime.core.integrity import digest_line

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = sorted(p for p in (ROOT / "generated").iterdir() if p.is_dir())


def assert_carries_the_contract(folder: Path) -> None:
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["contract"] == contract.manifest_entry()
    header = (folder / f"{folder.name}.h").read_text()
    up = folder.name.upper()
    codes = dict(re.findall(rf"^#define {up}_STATUS_(\w+) \((-?\d+)\)", header, re.MULTILINE))
    assert {k: int(v) for k, v in codes.items()} == {s.label: s.code for s in contract.STATUSES}
    assert f"#define {up}_PIVOT_THRESHOLD {contract.PIVOT_THRESHOLD!r} " in header
    assert f"#define {up}_SINGULAR_THRESHOLD {contract.SINGULAR_THRESHOLD!r} " in header
    assert (f"#define {up}_NEAR_SINGULAR_THRESHOLD {contract.NEAR_SINGULAR_THRESHOLD!r} "
            in header)
    # The single-precision build's own, before double's (float's rounding grows like
    # 1 / pivot_ratio: an OK float tau needs the larger one, docs/performance.md "Cortex-M7").
    single = (f"#ifdef HYBRIDGEN_SINGLE_PRECISION\n#define {up}_NEAR_SINGULAR_THRESHOLD "
              f"{contract.NEAR_SINGULAR_THRESHOLD_SINGLE!r} ")
    assert single in header
    assert header.index(single) < header.index(
        f"#define {up}_NEAR_SINGULAR_THRESHOLD {contract.NEAR_SINGULAR_THRESHOLD!r} ")
    assert f"#define {up}_UNIT_NORM_TOLERANCE {contract.UNIT_NORM_TOLERANCE!r} " in header
    assert f"#define {up}_SYMMETRY_TOLERANCE {contract.SYMMETRY_TOLERANCE!r} " in header
    rules = header.split(" * Checks, in this order", 1)[1].split("*/", 1)[0]
    assert re.findall(r"^ \*   (\w+) +(input|output), else (\w+): (.*)$", rules, re.M) == [
        (c.name, c.applies_to, c.status, c.rule) for c in contract.CHECKS]
    source = (folder / f"{folder.name}.c").read_text()
    if "_STATUS_SINGULAR" in source.split("/* ---- hybridgen typed interface", 1)[1]:
        assert f"[0] < {contract.SINGULAR_THRESHOLD!r}) " in source
    if "_symmetric(const" in source:
        assert f"<= {contract.SYMMETRY_TOLERANCE!r} * scale;" in source
    if "_psd(const" in source:
        assert f"? {contract.PSD_TOLERANCE!r} * scale : 1.0" in source
    assert "_tiny(const" not in source  # the one-pass scan replaced it (issue 18)
    assert f"const casadi_real inf = INFINITY, tiny = {up}_TINY_INPUT;" in source
    assert f"#define {up}_TINY_INPUT {contract.TINY_INPUT!r} " in header
    # The single-precision build (-DHYBRIDGEN_SINGLE_PRECISION) has its own tiny and floor.
    assert f"#define {up}_TINY_INPUT {contract.TINY_INPUT_SINGLE!r} " in header
    assert f"#define HYBRIDGEN_FLOOR {contract.PIVOT_FLOOR!r}\n" in source
    assert f"#define HYBRIDGEN_FLOOR {contract.PIVOT_FLOOR_SINGLE!r}\n" in source
    assert f"{contract.PIVOT_FLOOR:.16e}" not in source
    tol = contract.ORTHOGONALITY_TOLERANCE_SINGLE
    assert f"#define HYBRIDGEN_ORTHOGONALITY_TOLERANCE {tol!r}\n" in source
    # The kernels' 1e-9 literals are the orthogonality conditions' (the hook turns every one
    # into the macro): at least one per function with such an output, none left.
    conditions = sum(any(p["name"] == "orthogonality" for p in spec["outputs"])
                     for spec in manifest["functions"].values())
    assert source.count("=HYBRIDGEN_ORTHOGONALITY_TOLERANCE;") >= conditions
    assert f"={contract.ORTHOGONALITY_TOLERANCE:.16e};" not in source
    # 003's Gauss-Newton step tolerance: the float build's from the task's scale
    # (dynamic_environment.step_tolerance_single), every fit's literal the macro.
    fits = sum(any(p["name"] == "converged" for p in spec["outputs"]) and "s_guess" in {
        p["name"] for p in spec["inputs"]} for spec in manifest["functions"].values())
    if fits:
        step = manifest["environment"]["gauss_newton_step_tolerance"]
        assert f"#define HYBRIDGEN_STEP_TOLERANCE {step['single']!r}\n" in source
        assert f"#define HYBRIDGEN_STEP_TOLERANCE {step['double']!r}\n" in source
        assert source.count("=HYBRIDGEN_STEP_TOLERANCE;") == fits
        assert f"={step['double']:.16e};" not in source
        assert 1e3 * step["double"] < step["single"] < 1e-3
    if "_spd(const" in source:
        assert f"!(d >= {contract.PIVOT_THRESHOLD!r} * (a[j + n * j] + shift))" in source
    for spec in manifest["functions"].values():
        for port in spec["inputs"]:
            assert set(port["checks"]) <= set(contract.PORT_CHECKS["input"])
        for port in spec["outputs"]:
            assert set(port["checks"]) <= set(contract.PORT_CHECKS["output"])
        wrapper = re.search(rf"\nint {spec['c_function']}\(.*?\n\}}", source, re.S)
        assert wrapper
        body = wrapper.group(0)
        for port in spec["inputs"]:
            name, numel = port["name"], int(np.prod(port["shape"]))
            calls = {"spd": f"_spd(in->{name}, {port['shape'][0]}, 0.0, l)",
                     "identity_plus_spd": f"_spd(in->{name}, {port['shape'][0]}, 1.0, l)",
                     "psd": f"_psd(in->{name}, {port['shape'][0]}, l)",
                     "nonnegative": f"_nonnegative(in->{name}, {numel})",
                     "positive": f"_positive(in->{name}, {numel})",
                     "range": f"_in_range(in->{name}, {numel}, "}
            for check, call in calls.items():
                assert (call in body) == (check in port["checks"]), (name, check)
            if "range" in port["checks"]:
                lower, upper = port["bounds"]
                assert f"_in_range(in->{name}, {numel}, {lower!r}, {upper!r})" in body
            # every input is flushed (|x| < TINY_INPUT read as 0) before its checks
            assert f"_flush(work->flushed.{name}, {numel});" in body
            assert body.index("in = &work->flushed;") < body.index("work->arg[0]")
        pairs = any(j["kind"] == "continuous" for j in manifest["robot"]["joints"])
        has_q = any(p["name"] == "q" for p in spec["inputs"])
        assert ("_unit_pairs(in->q)" in body) == (pairs and has_q)
        refusal = body.index("_STATUS_NONFINITE_OUTPUT")
        for port in spec["outputs"]:
            name = port["name"]
            macro = f"{spec['c_function'][:-5]}_out_{name}".upper()
            if "pivot" in port["checks"]:  # its own threshold: amplification 1e3 at it
                p = port["amplification_exponent"]
                near, single = (port["near_singular_threshold"],
                                port["near_singular_threshold_single"])
                assert near == contract.near_singular_threshold(p) and single == max(
                    near, contract.NEAR_SINGULAR_THRESHOLD_SINGLE)
                assert abs(near ** -p / contract.AMPLIFICATION_BOUND - 1) < 1e-2
                assert (f"#define {macro}_NEAR_SINGULAR_THRESHOLD {single!r}  " in header
                        and f"#define {macro}_NEAR_SINGULAR_THRESHOLD {near!r}  " in header)
            guards = {
                "converged": f"if (!(out->{name}[0] == 1) && status < {up}_STATUS_NOT_CONVERGED)"
                             f" status = {up}_STATUS_NOT_CONVERGED;",
                "pivot": f"if (!(out->{name}[0] >= {macro}_NEAR_SINGULAR_THRESHOLD) && "
                         f"status < {up}_STATUS_NEAR_SINGULAR) status = "
                         f"{up}_STATUS_NEAR_SINGULAR;",
                "saturate": f"v = out->{name}[k];",  # the clip loop of this port
                "residual": f"if (!(out->{name}[0] <= {port.get('tolerance')!r}) && status < "
                            f"{up}_STATUS_OFF_MODEL) status = {up}_STATUS_OFF_MODEL;",
                "margin": f"if (!(out->{name}[0] >= 0) && status < "
                          f"{up}_STATUS_MARGIN_NOT_REACHED) status = "
                          f"{up}_STATUS_MARGIN_NOT_REACHED;",
            }
            condition = f"if (!(out->{name}[0] > 0)) "
            assert (condition in body) == ("condition" in port["checks"]), name
            if condition in body:  # a precondition refusal precedes every output guard
                assert body.index(condition) < refusal
            for check, guard in guards.items():
                assert (guard in body) == (check in port["checks"]), (name, check)
                if guard in body:  # a degraded code comes after every refusal
                    assert body.index(guard) > refusal
            if "saturate" in port["checks"]:
                saturated = body.index(f"if (clipped && status < {up}_STATUS_SATURATED) "
                                       f"status = {up}_STATUS_SATURATED;")
                assert saturated > refusal
                for pivot in (p["name"] for p in spec["outputs"] if "pivot" in p["checks"]):
                    # near-singular and clipped: refused before SATURATED is given
                    threshold = next(p["near_singular_threshold"] for p in spec["outputs"]
                                     if p["name"] == pivot)
                    near = body.index(f"if (clipped && !(out->{pivot}[0] >= "
                                      f"{threshold!r})) ")
                    assert near < saturated
                    assert body[near:saturated].count("_STATUS_SINGULAR") == 1
            if "safe" in port["checks"]:  # a refusal keeps tau_safe (the refuse helper)
                assert name == "tau_safe"
                assert f"return {spec['c_function'][:-5]}_refuse(in, out, work, " in body
                after_null = body.split("_STATUS_NULL_POINTER; }", 1)[1]
                assert "_zero(out); return" not in after_null


@pytest.mark.parametrize("folder", FOLDERS, ids=lambda p: p.name)
def test_manifest_and_header_carry_the_contract(folder):
    assert_carries_the_contract(folder)


def test_the_probe_carries_the_new_checks(probe_folder):
    """The test-only probe (tests/contract_probe.py) declares spd, identity_plus_spd and
    converged: its wrapper has each check, its header the NOT_CONVERGED code."""
    assert_carries_the_contract(probe_folder)
    source = (probe_folder / "contract_probe.c").read_text()
    assert "static int contract_probe_spd(const" in source
    header = (probe_folder / "contract_probe.h").read_text()
    assert "#define CONTRACT_PROBE_STATUS_NOT_CONVERGED (1)" in header


def test_degraded_codes_are_positive_and_refusals_negative():
    """Five degraded codes, in the order of their precedence (the largest wins); exactly the
    checks near_singular, converged, saturate, residual and margin give one."""
    assert [s.label for s in contract.STATUSES if s.degraded] == [
        "NOT_CONVERGED", "NEAR_SINGULAR", "SATURATED", "OFF_MODEL", "MARGIN_NOT_REACHED"]
    assert all(contract.STATUS_BY_LABEL[c.status].degraded
               == (c.name in ("near_singular", "converged", "saturate", "residual", "margin"))
               for c in contract.CHECKS)
    assert contract.SINGULAR_THRESHOLD < contract.NEAR_SINGULAR_THRESHOLD
    assert "none defined yet" not in (contract.__doc__ or "")


def test_ports_refuse_the_new_checks_where_they_cannot_apply():
    """spd and identity_plus_spd only on a square input, converged only on a scalar output;
    each on the wrong side is refused by Signature and by the CodegenContext."""
    import casadi as cs

    from hybridgen.derive.codegen import CodegenContext
    from hybridgen.derive.ports import Port, Signature

    def port(*checks):
        return Port("1", "k", "test", "test port", checks=checks)

    sig = Signature("f")
    for check in ("spd", "identity_plus_spd"):
        with pytest.raises(ValueError, match=f"{check} input 'K' must be square, got 2 x 3"):
            sig.input("K", 2, 3, port(check))
        with pytest.raises(ValueError, match="output 'y' cannot have the check"):
            sig.output("y", cs.SX.eye(2), port(check))
    with pytest.raises(ValueError, match="converged output 'c' must be a scalar, got 2 x 1"):
        sig.output("c", cs.SX.zeros(2), port("converged"))
    with pytest.raises(ValueError, match="input 'x' cannot have the check"):
        sig.input("x", 1, port("converged"))
    with pytest.raises(ValueError, match="not in the contract"):
        port("positive_definite")
    x = cs.SX.sym("x", 2, 2)
    ctx = CodegenContext("t", "t", {})
    fn = cs.Function("f", [x], [x[0, 0]], ["K"], ["c"])
    with pytest.raises(ValueError, match="output 'c' cannot have the checks \\['spd'\\]"):
        ctx.add(fn, {"K": port(), "c": port("spd")}, "test")
    with pytest.raises(ValueError, match="input 'K' cannot have the checks \\['converged'\\]"):
        ctx.add(fn, {"K": port("converged"), "c": port()}, "test")


def test_no_other_module_writes_a_status_number_or_the_contract_tolerances():
    """Status codes and the contract's tolerances are literals in contract.py only (tests and
    generated/ excepted)."""
    pattern = re.compile(r"STATUS_\w+ *= *-?\d|\b-?[1-6]: *\"[A-Z_]+\"|1e-9 \* \(np.abs")
    offenders = []
    for path in list((ROOT / "derive").rglob("*.py")) + list((ROOT / "runtime").rglob("*.py")):
        if path.name == "contract.py":
            continue
        if pattern.search(path.read_text()):
            offenders.append(str(path.relative_to(ROOT)))
    assert not offenders


def test_runtime_status_labels_come_from_the_manifest(tmp_path):
    """The runtime reads status labels and the symmetry tolerance from the manifest: a manifest
    that relabels a code changes the error message (nothing is hard-coded in Python)."""
    folder = tmp_path / "panda_rod"
    folder.mkdir()
    for f in (ROOT / "generated/panda_rod").iterdir():
        (folder / f.name).write_bytes(f.read_bytes())
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["contract"]["status_codes"]["-5"] = "SINGULAR_RELABELLED"
    text = json.dumps(manifest)
    (folder / "manifest.json").write_text(text)
    # an edited manifest is refused unless re-sealed (runtime/core/integrity.py)
    (folder / "manifest.sha256").write_text(digest_line(text.encode()))
    fn = load(folder)["force_loop"]
    r = fn.inputs[2].shape[1]
    inputs = {p.name: np.zeros(p.shape) for p in fn.inputs}
    inputs.update(dt=np.array([1e-3]), k_p=np.full(r, 0.5), k_i=np.ones(r))  # stable gains
    inputs["Lambda_0o"] = np.eye(6)  # N = 0: the Gram matrix N^T Lambda^-1 N is singular
    with pytest.raises(StatusError, match=r"status -5 \(SINGULAR_RELABELLED\)"):
        fn(**inputs)


@pytest.mark.parametrize("package", ["hybridgen.runtime", "hybridgen.runtime.simulation"])
def test_runtime_layers_import_without_the_derivation_stack(package, tmp_path):
    """`import hybridgen.runtime` (the core) and the simulation layer load neither casadi,
    sympy, hybridgen.derive nor a layer above them, and compile nothing (the build cache stays
    empty)."""
    cache = tmp_path / "cache"
    code = (f"import sys, {package}\n"
            "bad = [m for m in sys.modules if m.split('.')[0] in ('casadi', 'sympy') "
            "or m.startswith(('hybridgen.derive', 'hybridgen.runtime.scenarios'))"
            + (" or m.startswith('hybridgen.runtime.simulation')]\n"
               if package == "hybridgen.runtime" else "]\n")
            + "print(bad)\nsys.exit(1 if bad else 0)\n")
    env = dict(os.environ, HYBRIDGEN_CACHE=str(cache))
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert not cache.exists() or not any(cache.iterdir())
