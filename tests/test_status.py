"""Every status code of the C contract, triggered on every generated function it applies to.

Parametrised from the manifests (generated/*/manifest.json), so a new function, input or check
is covered without editing this file: NONFINITE_INPUT (-2) for every input, INVALID_INPUT (-6)
for every input declared "symmetric" or "positive", SINGULAR (-5) for every function with a
"pivot" output (a recipe per function kind below; a kind without one fails), NULL_POINTER (-1)
for every entry point, NONFINITE_OUTPUT (-3) wherever an overflowing input reaches it.
EVAL_FAILED (-4) is unreachable: CasADi's SX kernels have no failing path (checked on the C
text below), so it is asserted absent rather than faked.

The C is called through ctypes on the task's library (``<task>_<fn>_eval`` and
``_eval_batch``), with the output buffer pre-filled with a non-zero pattern so that "every
output zero" is observed, not assumed; the runtime's InputError is checked on the same values.
"""

from __future__ import annotations

import ctypes
import json
import re
from collections.abc import Callable
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from hybridgen.runtime import GeneratedFunction, GeneratedModule, InputError, StatusError, load
from hybridgen.runtime.core.contract import STATUS_BY_LABEL

ROOT = Path(__file__).resolve().parents[1]
MANIFESTS = {p.parent.name: json.loads(p.read_text())
             for p in sorted((ROOT / "generated").glob("*/manifest.json"))}
CODE = {s.label: s.code for s in STATUS_BY_LABEL.values()}
SAMPLES = 4
FILL = 7.0  # what the output buffer holds before a call


def _functions(predicate: Callable[[dict], bool] = lambda spec: True) -> list[tuple[str, str]]:
    return [(task, fn) for task, m in MANIFESTS.items() for fn, spec in m["functions"].items()
            if predicate(spec)]


def _inputs(check: str | None) -> list[tuple[str, str, str]]:
    return [(task, fn, p["name"]) for task, m in MANIFESTS.items()
            for fn, spec in m["functions"].items() for p in spec["inputs"]
            if check is None or check in p["checks"]]


def _has_pivot(spec: dict) -> bool:
    return any("pivot" in p["checks"] for p in spec["outputs"])


@cache
def module(task: str) -> GeneratedModule:
    return load(ROOT / "generated" / task)


@cache
def library(task: str) -> ctypes.CDLL:
    """A second handle on the task's library, for calls the runtime does not make (NULL)."""
    return ctypes.CDLL(str(module(task).library_path))


def function(task: str, fn: str) -> GeneratedFunction:
    """Through ``.functions``, not ``module[fn]``: a status test is no reference check, so it
    must not count for tests/test_coverage.py (which would otherwise pass for every function
    this file parametrises over)."""
    return module(task).functions[fn]


def valid_inputs(fn: GeneratedFunction, seed: int = 0) -> list[dict[str, np.ndarray]]:
    """SAMPLES seeded input sets the function accepts (status OK, checked by
    test_valid_inputs_are_accepted): symmetric inputs SPD, positive ones in [0.5, 2], the rest
    in [-1, 1]."""
    rng = np.random.default_rng(seed)
    samples = []
    for _ in range(SAMPLES):
        values = {}
        for port in fn.inputs:
            if port.symmetric:
                W = rng.standard_normal(port.shape)
                values[port.name] = W @ W.T + port.shape[0] * np.eye(port.shape[0])
            elif port.positive:
                values[port.name] = rng.uniform(0.5, 2.0, port.shape)
            else:
                values[port.name] = rng.uniform(-1.0, 1.0, port.shape)
        samples.append(values)
    return samples


def c_batch(task: str, fn: GeneratedFunction, samples: list[dict[str, np.ndarray]]
            ) -> tuple[np.ndarray, np.ndarray]:
    """(status per sample, flat outputs per sample) from ``<task>_<fn>_eval_batch``."""
    flat_in = np.zeros((len(samples), sum(p.size for p in fn.inputs)))
    for k, values in enumerate(samples):
        for port in fn.inputs:
            flat_in[k, port.offset : port.offset + port.size] = port.to_flat(
                np.asarray(values[port.name], dtype=float))
    flat_out = np.full((len(samples), sum(p.size for p in fn.outputs)), FILL)
    status = np.full(len(samples), 99, dtype=np.intc)
    batch = getattr(library(task), str(fn.spec["c_function"]) + "_batch")
    batch.argtypes = [ctypes.c_long] + [ctypes.c_void_p] * 4
    batch.restype = ctypes.c_int
    work = np.zeros(workspace_doubles(task, fn))
    worst = batch(len(samples), flat_in.ctypes.data, flat_out.ctypes.data, work.ctypes.data,
                  status.ctypes.data)
    assert worst == status.min()
    return status, flat_out


def workspace_doubles(task: str, fn: GeneratedFunction) -> int:
    sizeof = getattr(library(task), str(fn.spec["casadi_function"]) + "_sizeof")
    sizeof.argtypes = [ctypes.c_int]
    sizeof.restype = ctypes.c_size_t
    return (sizeof(2) + 7) // 8


def assert_refused(status: np.ndarray, out: np.ndarray, label: str) -> None:
    assert (status == CODE[label]).all(), f"expected {label} ({CODE[label]}), got {status}"
    assert not out.any(), "a refused call must zero every output"


@pytest.mark.parametrize(("task", "fn_name"), _functions())
def test_valid_inputs_are_accepted(task, fn_name):
    """The baseline of every test below: status OK on every sample, so each refusal is caused
    by the one change the test makes."""
    fn = function(task, fn_name)
    status, out = c_batch(task, fn, valid_inputs(fn))
    assert (status == CODE["OK"]).all(), status
    assert np.isfinite(out).all()


@pytest.mark.parametrize(("task", "fn_name", "port"), _inputs(None))
def test_nonfinite_input_is_refused_and_named(task, fn_name, port):
    """NaN, +Inf and -Inf in the first and the last entry of each input -> NONFINITE_INPUT
    with every output zero; the runtime's InputError names the input."""
    fn = function(task, fn_name)
    base = valid_inputs(fn)[0]
    size = next(p.size for p in fn.inputs if p.name == port)
    samples = []
    for bad in (np.nan, np.inf, -np.inf):
        for index in {0, size - 1}:
            values = dict(base)
            value = np.array(base[port], dtype=float)
            value.flat[index] = bad
            values[port] = value
            samples.append(values)
    status, out = c_batch(task, fn, samples)
    assert_refused(status, out, "NONFINITE_INPUT")
    with pytest.raises(InputError, match=f"input '{port}' is not finite"):
        fn(**samples[0])


@pytest.mark.parametrize(("task", "fn_name", "port"), _inputs("symmetric"))
def test_asymmetric_input_is_refused_and_named(task, fn_name, port):
    """An input declared "symmetric" with a_01 - a_10 = 1e-6 relative (1000x the 1e-9
    tolerance) or 1 -> INVALID_INPUT, outputs zero, InputError naming it; 1e-12 relative
    (within the tolerance) is accepted."""
    fn = function(task, fn_name)
    samples, accepted = [], []
    for base in valid_inputs(fn):
        for gap, target in ((1e-6, samples), (1.0, samples), (1e-12, accepted)):
            values = dict(base)
            A = np.array(base[port])
            A[0, 1] += gap * abs(A[0, 1]) if gap < 1 else gap
            values[port] = A
            target.append(values)
    status, out = c_batch(task, fn, samples)
    assert_refused(status, out, "INVALID_INPUT")
    status, _ = c_batch(task, fn, accepted)
    assert (status == CODE["OK"]).all()
    with pytest.raises(InputError, match=f"input '{port}' must be symmetric"):
        fn(**samples[0])


@pytest.mark.parametrize(("task", "fn_name", "port"), _inputs("positive"))
def test_nonpositive_input_is_refused_and_named(task, fn_name, port):
    """An input declared "positive" with a zero, a negative or a -0.0 entry -> INVALID_INPUT,
    outputs zero, InputError naming it."""
    fn = function(task, fn_name)
    samples = []
    for base in valid_inputs(fn):
        for bad in (0.0, -0.0, -1.0, -1e-300):
            values = dict(base)
            value = np.array(base[port], dtype=float)
            value.reshape(-1)[-1] = bad
            values[port] = value
            samples.append(values)
    status, out = c_batch(task, fn, samples)
    assert_refused(status, out, "INVALID_INPUT")
    with pytest.raises(InputError, match=f"input '{port}' must be positive"):
        fn(**samples[0])


def _zero_column(port: str) -> Callable[[dict], dict]:
    def recipe(values: dict) -> dict:
        values = dict(values)
        values[port] = np.array(values[port])
        values[port][:, 0] = 0.0
        return values
    return recipe


def _repeated_column(port: str) -> Callable[[dict], dict]:
    def recipe(values: dict) -> dict:
        values = dict(values)
        values[port] = np.array(values[port])
        values[port][:, 1] = values[port][:, 0]
        return values
    return recipe


def _zero_configuration(values: dict) -> dict:
    return {**values, "q": np.zeros_like(values["q"])}


# Function kind -> an input change that makes a factorised matrix singular. N with a zero
# column makes N^T Lambda N (and N^T A N, the Gram matrices of N) singular; a repeated column of
# S1 makes the Gram matrix of [S1 T2] singular; q = 0 stretches the UR5 (elbow and wrist
# singular: J J^T singular) and straightens every finger of the hand (finger Jacobians singular).
PIVOT_RECIPES: dict[str, Callable[[dict], dict]] = {
    "decoupled_control": _zero_column("N"),
    "contact_dynamics": _zero_column("N"),
    "projections": _zero_column("N"),
    "force_loop": _zero_column("N"),
    "special_basis": _repeated_column("S1"),
    "unknown_env_contact": _repeated_column("S1"),
    "unknown_env_control": _repeated_column("S1"),
    "cole_control": _zero_configuration,
    "hand_control": _zero_configuration,
}
# (task, function) whose pivot output is a constant: no input can make it singular. Checked
# structurally (the derived pivot output depends on no input) by the test.
CONSTANT_PIVOT = {
    # a PPP robot along a straight vertical hole: J, J_r and B are constant, the ratio is 1.
    ("cartesian3_peg", "cole_control"),
}


@pytest.mark.parametrize(("task", "fn_name"), _functions(_has_pivot))
def test_singular_factorisation_is_refused(task, fn_name):
    """A recipe per function kind drives the guarded pivot ratio below 1e-12 -> SINGULAR with
    every output zero, and the runtime raises StatusError(-5). A function kind with a pivot
    output and no recipe fails here."""
    fn = function(task, fn_name)
    if (task, fn_name) in CONSTANT_PIVOT:
        from hybridgen.derive.schemes import DERIVATIONS
        from hybridgen.derive.task import load_task

        derived = DERIVATIONS[fn_name].build(load_task(ROOT / "tasks" / f"{task}.toml")).fn
        k = derived.index_out("pivot_ratio")
        assert all(derived.sparsity_jac(i, k).nnz() == 0 for i in range(derived.n_in()))
        return
    assert fn_name in PIVOT_RECIPES, f"{task}.{fn_name} has a pivot output and no recipe"
    samples = [PIVOT_RECIPES[fn_name](values) for values in valid_inputs(fn)]
    status, out = c_batch(task, fn, samples)
    assert_refused(status, out, "SINGULAR")
    with pytest.raises(StatusError) as err:
        fn(**samples[0])
    assert err.value.status == CODE["SINGULAR"]


# (task, function) whose outputs stay finite when any one input (other than a symmetric one)
# is scaled by 1e200: each output is at most linear in it, or does not depend on it.
NO_OVERFLOW = {
    ("cartesian3_peg", "dynamics"),  # PPP: no velocity terms, q enters only J_dot q_dot = 0
    ("cartesian3_peg", "surface"),
    ("cartesian3_peg", "surface_dynamics"),
    ("double_pendulum", "coriolis"), ("panda", "coriolis"), ("ur5", "coriolis"),  # linear in q_dot
    ("panda", "euler_pose"), ("ur5", "euler_pose"),  # q enters through sin and cos only
    ("hand_pen", "grasp"),
    ("panda_push", "contact"),
    ("ur5_figure8", "surface"), ("ur5_figure8", "surface_coordinates"),
    ("ur5_sphere", "surface_coordinates"),
}


@pytest.mark.parametrize(("task", "fn_name"), _functions())
def test_overflowing_input_gives_nonfinite_output(task, fn_name):
    """Scaling one input by 1e200 (quadratic terms overflow: q_dot^2 in h, N N^T, ...) ->
    NONFINITE_OUTPUT with every output zero, for every function not in NO_OVERFLOW; for those,
    no such input exists (both directions are asserted, so the table cannot go stale)."""
    fn = function(task, fn_name)
    reached = []
    for port in fn.inputs:
        if port.symmetric:
            continue
        samples = [{**values, port.name: values[port.name] * 1e200}
                   for values in valid_inputs(fn)]
        status, out = c_batch(task, fn, samples)
        overflowed = status == CODE["NONFINITE_OUTPUT"]
        assert np.isin(status, [CODE["OK"], CODE["NONFINITE_OUTPUT"]]).all(), status
        assert not out[overflowed].any()
        if overflowed.any():
            reached.append(port.name)
    assert bool(reached) != ((task, fn_name) in NO_OVERFLOW), reached


@pytest.mark.parametrize(("task", "fn_name"), _functions())
def test_null_pointers_are_refused(task, fn_name):
    """NULL in, out or work -> NULL_POINTER; where out is given it is zeroed. The batch entry
    point refuses NULL in or out for n > 0 and accepts NULL status."""
    fn = function(task, fn_name)
    lib = library(task)
    name = str(fn.spec["c_function"])
    single = getattr(lib, name)
    single.argtypes = [ctypes.c_void_p] * 3
    single.restype = ctypes.c_int
    batch = getattr(lib, name + "_batch")
    batch.argtypes = [ctypes.c_long] + [ctypes.c_void_p] * 4
    batch.restype = ctypes.c_int
    base = valid_inputs(fn)[0]
    flat_in = np.zeros(sum(p.size for p in fn.inputs))
    for port in fn.inputs:
        flat_in[port.offset : port.offset + port.size] = port.to_flat(base[port.name])
    out = np.full(sum(p.size for p in fn.outputs), FILL)
    work = np.zeros(workspace_doubles(task, fn))
    null = CODE["NULL_POINTER"]
    assert single(None, out.ctypes.data, work.ctypes.data) == null and not out.any()
    out[:] = FILL
    assert single(flat_in.ctypes.data, out.ctypes.data, None) == null and not out.any()
    assert single(flat_in.ctypes.data, None, work.ctypes.data) == null
    assert batch(1, None, out.ctypes.data, work.ctypes.data, None) == null
    assert batch(1, flat_in.ctypes.data, None, work.ctypes.data, None) == null
    assert batch(0, None, None, work.ctypes.data, None) == CODE["OK"]
    assert batch(1, flat_in.ctypes.data, out.ctypes.data, work.ctypes.data, None) == CODE["OK"]
    assert out.any()


KERNEL = re.compile(r"^static int (casadi_f\d+)\([^)]*\) \{\n(.*?)^\}", re.S | re.M)


@pytest.mark.parametrize("task", sorted(MANIFESTS))
def test_eval_failed_is_unreachable_casadi_kernels_always_return_zero(task):
    """EVAL_FAILED (-4) is what ``_eval`` returns when the CasADi kernel returns non-zero.
    CasADi's SX kernels are straight-line code whose only return is ``return 0;`` (no
    allocation, no error path), and each entry point returns its kernel: so -4 cannot be
    triggered and no test pretends to. This test fails if a kernel gains another return."""
    text = (ROOT / "generated" / task / f"{task}.c").read_text()
    kernels = dict(KERNEL.findall(text))
    assert kernels
    for name, body in kernels.items():
        assert re.findall(r"\breturn\b[^;]*;", body) == ["return 0;"], name
    for fn, spec in MANIFESTS[task]["functions"].items():
        entry = re.search(rf"int {spec['casadi_function']}\(const casadi_real\*\* arg[^{{]*\{{"
                          r"\n  return (casadi_f\d+)\(arg, res, iw, w, mem\);\n\}", text)
        assert entry and entry.group(1) in kernels, fn
        wrapper = re.search(rf"int {spec['c_function']}\(.*?\n\}}", text, re.S)
        assert wrapper and "STATUS_EVAL_FAILED" in wrapper.group(0), fn


def test_header_says_eval_failed_is_unreachable():
    header = (ROOT / "generated" / "panda" / "panda.h").read_text()
    line = next(ln for ln in header.splitlines() if "STATUS_EVAL_FAILED" in ln)
    assert "never" in line or "unreachable" in line
