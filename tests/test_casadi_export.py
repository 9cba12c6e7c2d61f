"""CasADi exports (derive/codegen.py): every generated function is also ``<task>_<fn>.casadi``
(``casadi.Function.save``), sealed by the manifest's "files" entry like the C; loaded with
``casadi.Function.load`` it has the C function's ports and, on seeded random inputs that pass
the typed wrapper's checks, its outputs to 1e-12 (relative to the output's scale)."""

from __future__ import annotations

import json
from pathlib import Path

import casadi as cs
import numpy as np
import pytest

from hybridgen.runtime import load
from hybridgen.runtime.core.integrity import CASADI_EXPORT, sha256_hex
from hybridgen.runtime.core.module import InputError, StatusError

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = sorted(p for p in (ROOT / "generated").iterdir() if p.is_dir())
# one task of each paper family, a continuous-joint robot (jaco_plane) and the biggest exports
NUMERIC_TASKS = ["panda", "jaco_plane", "panda_rod", "panda_push", "ur5_figure8", "hand_pen",
                 "ur5_crank", "ur5_parallel"]
SAMPLES = 6
# inputs whose columns the kernel checks to be orthogonal (the condition output "orthogonality")
ORTHOGONAL_PAIRS = [("N", "T"), ("S1", "T2")]
TOLERANCE = 1e-12
# Bytes of CasADi exports one task may add to generated/ (the largest task, panda_parallel,
# has 2.6 MB: SX serialization is about 3.4 times the C's size).
EXPORT_BUDGET = 4_000_000


def manifest(folder: Path) -> dict:
    return json.loads((folder / "manifest.json").read_text())


def export(folder: Path, fn: str) -> cs.Function:
    return cs.Function.load(str(folder / CASADI_EXPORT.format(folder.name, fn)))


def shape(port: dict) -> tuple[int, int]:
    return (port["shape"][0], port["shape"][1] if len(port["shape"]) == 2 else 1)


@pytest.mark.parametrize("folder", FOLDERS, ids=lambda p: p.name)
def test_every_function_is_exported_with_its_ports_and_digest(folder):
    data = manifest(folder)
    task = data["task"]["name"]
    total = 0
    for fn, spec in data["functions"].items():
        name = CASADI_EXPORT.format(task, fn)
        entry = data["files"][f"casadi_{fn}"]
        raw = (folder / name).read_bytes()
        total += len(raw)
        assert entry == {"name": name, "sha256": sha256_hex(raw)}
        f = export(folder, fn)
        assert f.name() == spec["casadi_function"]
        assert f.name_in() == [p["name"] for p in spec["inputs"]]
        assert f.name_out() == [p["name"] for p in spec["outputs"]]
        assert [f.size_in(k) for k in range(f.n_in())] == [shape(p) for p in spec["inputs"]]
        assert [f.size_out(k) for k in range(f.n_out())] == [shape(p) for p in spec["outputs"]]
    assert total <= EXPORT_BUDGET, f"{task}: {total} bytes of CasADi exports"


def random_input(port: dict, joints: list[dict], rng: np.random.Generator) -> np.ndarray:
    """A value that passes the port's declared checks (contract.PORT_CHECKS)."""
    rows, cols = shape(port)
    checks = set(port["checks"])
    if checks & {"symmetric", "psd", "spd", "identity_plus_spd"}:
        A = rng.standard_normal((rows, rows))
        return A @ A.T / rows + np.eye(rows)
    if (rows, cols) == (3, 3) and "a rotation" in port["description"]:
        # an orientation input (tick_000_pd's R_d): a random rotation, det +1
        Q, R = np.linalg.qr(rng.standard_normal((3, 3)))
        Q = Q * np.sign(np.diag(R))
        return Q if np.linalg.det(Q) > 0 else -Q
    x = rng.uniform(-1.0, 1.0, (rows, cols))
    if "positive" in checks:
        x = rng.uniform(0.5, 2.0, (rows, cols))
    if "nonnegative" in checks:
        x = rng.uniform(0.0, 2.0, (rows, cols))
    if "range" in checks:
        low, high = port["bounds"]
        x = rng.uniform(low, high if np.isfinite(high) else low + 1.0, (rows, cols))
    if port["name"] == "q":
        for j in joints:
            if j["kind"] == "continuous":
                angle = rng.uniform(-np.pi, np.pi)
                x[j["idx_q"] : j["idx_q"] + 2, 0] = np.cos(angle), np.sin(angle)
    return x if cols > 1 else x[:, 0]


def random_inputs(spec: dict, joints: list[dict], rng: np.random.Generator
                  ) -> dict[str, np.ndarray]:
    """Inputs of one call: each from ``random_input``, orthogonal pairs split from one random
    orthogonal 6 x 6 matrix."""
    inputs = {p["name"]: random_input(p, joints, rng) for p in spec["inputs"]}
    for a, b in ORTHOGONAL_PAIRS:
        if a in inputs and b in inputs:
            r = inputs[a].reshape(6, -1).shape[1]
            Q = np.linalg.qr(rng.standard_normal((6, 6)))[0]
            inputs[a] = Q[:, :r].reshape(inputs[a].shape)
            inputs[b] = Q[:, r:].reshape(inputs[b].shape)
    return inputs


def wrapper_clipping(spec: dict, name: str, value: np.ndarray) -> np.ndarray:
    """What the typed wrapper does to a kernel output, which the export (the kernel) leaves
    out: the ``saturate`` output (tau) and the ``safe`` one (tau_safe) clipped to +-limit."""
    ports = {p["name"]: p for p in spec["outputs"]}
    saturate = [p for p in spec["outputs"] if "saturate" in p["checks"]]
    if not saturate or not ({"saturate", "safe"} & set(ports[name]["checks"])):
        return value
    # no task of NUMERIC_TASKS sets torque_rate_limit (the wrapper's clip to tau_prev +- r dt)
    assert saturate[0]["rate_limit"] is None, "add the rate limit's clipping here"
    limit = np.array([np.inf if x is None else x for x in saturate[0]["limits"]])
    return np.clip(value.reshape(-1), -limit, limit).reshape(value.shape)


@pytest.mark.parametrize("task", NUMERIC_TASKS)
def test_export_equals_the_generated_c(task):
    """Where the C accepts a random input (status >= 0; a refusal zeroes the C's outputs, the
    raw kernel has no checks), every output of the export equals the C's, after the wrapper's
    clipping of tau and tau_safe; each function is compared on at least one sample."""
    folder = ROOT / "generated" / task
    data = manifest(folder)
    module = load(folder)
    rng = np.random.default_rng(15)
    for fn, spec in data["functions"].items():
        f = export(folder, fn)
        compared = 0
        for _ in range(SAMPLES):
            inputs = random_inputs(spec, data["robot"]["joints"], rng)
            try:
                c_out = module[fn](**inputs)
            except (InputError, StatusError):
                continue
            cs_out = f.call({k: cs.DM(v) for k, v in inputs.items()})
            for port in spec["outputs"]:
                name = port["name"]
                expected = np.asarray(c_out[name], dtype=float).reshape(shape(port))
                actual = wrapper_clipping(spec, name, np.asarray(
                    cs_out[name].full()).reshape(shape(port)))
                scale = max(1.0, float(np.abs(expected).max(initial=0.0)))
                assert np.abs(actual - expected).max(initial=0.0) <= TOLERANCE * scale, (
                    f"{task}.{fn}.{name}")
            compared += 1
        assert compared > 0, f"{task}.{fn}: the C refused every random input"
