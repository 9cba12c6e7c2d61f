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

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = sorted(p for p in (ROOT / "generated").iterdir() if p.is_dir())


@pytest.mark.parametrize("folder", FOLDERS, ids=lambda p: p.name)
def test_manifest_and_header_carry_the_contract(folder):
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["contract"] == contract.manifest_entry()
    header = (folder / f"{folder.name}.h").read_text()
    up = folder.name.upper()
    codes = dict(re.findall(rf"^#define {up}_STATUS_(\w+) \((-?\d+)\)", header, re.MULTILINE))
    assert {k: int(v) for k, v in codes.items()} == {s.label: s.code for s in contract.STATUSES}
    assert f"#define {up}_PIVOT_THRESHOLD {contract.PIVOT_THRESHOLD!r} " in header
    assert f"#define {up}_SYMMETRY_TOLERANCE {contract.SYMMETRY_TOLERANCE!r} " in header
    source = (folder / f"{folder.name}.c").read_text()
    if "_SINGULAR; }" in source:
        assert f">= {contract.PIVOT_THRESHOLD!r})) {{" in source
    if "_symmetric(const" in source:
        assert f"<= {contract.SYMMETRY_TOLERANCE!r} * (fabs" in source
    for spec in manifest["functions"].values():
        for port in spec["inputs"]:
            assert set(port["checks"]) <= set(contract.PORT_CHECKS["input"])
        for port in spec["outputs"]:
            assert set(port["checks"]) <= set(contract.PORT_CHECKS["output"])


def test_no_other_module_writes_a_status_number_or_the_contract_tolerances():
    """Status codes and the contract's tolerances are literals in contract.py only (tests and
    generated/ excepted)."""
    pattern = re.compile(r"STATUS_\w+ *= *-?\d|\b-[1-6]: *\"[A-Z_]+\"|1e-9 \* \(np.abs")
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
    (folder / "manifest.json").write_text(json.dumps(manifest))
    fn = load(folder)["force_loop"]
    r = fn.inputs[2].shape[1]
    inputs = {p.name: np.zeros(p.shape) for p in fn.inputs}
    inputs.update(dt=np.array([1e-3]), k_p=np.ones(r), k_i=np.ones(r))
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
