"""Every status code of the C contract, triggered on every generated function it applies to.

Parametrised from the manifests (generated/*/manifest.json), so a new function, input or check
is covered without editing this file: NONFINITE_INPUT (-2) for every input, INVALID_INPUT (-6)
for every input declared "symmetric", "positive", "spd" or "identity_plus_spd", SINGULAR (-5)
for every function with a "pivot" output (a recipe per function kind below: an input matrix
made rank-deficient, or a singular configuration q searched within the joint limits; a kind
without one fails), NULL_POINTER (-1) for every entry point, NONFINITE_OUTPUT (-3) wherever an
overflowing input reaches it, NOT_CONVERGED (+1, outputs kept) for every function with a
"converged" output (a recipe per function kind; skipped per task where no port declares it).
EVAL_FAILED (-4) is unreachable: CasADi's SX kernels have no failing path (checked on the C
text below), so it is asserted absent rather than faked.

The checks no committed task declares yet (spd, identity_plus_spd, converged) are also driven
on the test-only ``contract_probe`` (tests/contract_probe.py), generated into a temporary
folder, so that every status of the contract is reached by some test (asserted below).

A user's own tasks are checked the same way without adding them to tasks/: generate them
into a folder and name it in HYBRIDGEN_EXTRA_GENERATED (os.pathsep-separated folders; each
task's file is read from FOLDER/../tasks, for its robot's operational frame)::

    hybridgen codegen my/tasks/*.toml --out my/generated
    HYBRIDGEN_EXTRA_GENERATED=my/generated pytest tests/test_status.py -k my_task

Nothing here is keyed by task name for such a task: singular configurations are searched on
the operational frame's Jacobian and the function's own kernel (``singular_q``), constant and
step pivots are decided from the kernel, and overflow and SINGULAR under a 1e200 input are
checked against the kernel's own outputs (each test's docstring). The only per-task table left,
NO_OVERFLOW, applies to the committed tasks alone.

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

import contract_probe
import fuzz
import numpy as np
import pytest

from hybridgen.runtime import GeneratedFunction, GeneratedModule, InputError, StatusError, load
from hybridgen.runtime.core.contract import STATUS_BY_LABEL
from hybridgen.runtime.core.module import BatchInputError, _fast_base

ROOT = Path(__file__).resolve().parents[1]
# generated/<task> folders: ROOT/generated's, then those of $HYBRIDGEN_EXTRA_GENERATED
# (fuzz.EXTRA_GENERATED; the module docstring)
FOLDERS = {p.parent.name: p.parent for folder in [*fuzz.EXTRA_GENERATED, ROOT / "generated"]
           for p in sorted(folder.glob("*/manifest.json"))}
MANIFESTS = {task: json.loads((folder / "manifest.json").read_text())
             for task, folder in sorted(FOLDERS.items())}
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


def _has_converged(spec: dict) -> bool:
    return any("converged" in p["checks"] for p in spec["outputs"])


def _has_saturate(spec: dict) -> bool:
    return any("saturate" in p["checks"] for p in spec["outputs"])


def _has(check: str, spec: dict) -> bool:
    return any(check in p["checks"] for p in spec["outputs"])


def _degraded_by_state(spec: dict) -> list[int]:
    """OFF_MODEL where a residual output exists (random q is off the task's surface or
    grasp), MARGIN_NOT_REACHED where a margin output does (random states ask for more than
    s_max)."""
    return (([CODE["OFF_MODEL"]] if _has("residual", spec) else [])
            + ([CODE["MARGIN_NOT_REACHED"]] if _has("margin", spec) else []))


def _accepted(fn: GeneratedFunction) -> list[int]:
    """The codes of an accepted call: OK, and the degraded codes (outputs kept: not a refusal)
    the function can return: NOT_CONVERGED where a fixed-iteration solve may stop short,
    NEAR_SINGULAR where it has a pivot output (random inputs can sit near a singular
    configuration), SATURATED where it has a torque command (random inputs can ask for more
    than the effort limits)."""
    return ([CODE["OK"]] + ([CODE["NOT_CONVERGED"]] if _has_converged(fn.spec) else [])
            + ([CODE["NEAR_SINGULAR"]] if _has_pivot(fn.spec) else [])
            + ([CODE["SATURATED"]] if _has_saturate(fn.spec) else [])
            + _degraded_by_state(fn.spec))


@cache
def module(task: str) -> GeneratedModule:
    return load(FOLDERS[task])


@cache
def library(task: str) -> ctypes.CDLL:
    """A second handle on the task's library, for calls the runtime does not make (NULL)."""
    return ctypes.CDLL(str(module(task).library_path))


def near_threshold(task: str, fn: str) -> float:
    """The function's NEAR_SINGULAR threshold: its pivot output's (contract.
    near_singular_threshold of the law's amplification exponent); the contract's
    NEAR_SINGULAR_THRESHOLD for a function without one."""
    return next((p["near_singular_threshold"] for p in MANIFESTS[task]["functions"][fn]["outputs"]
                 if "pivot" in p["checks"]),
                MANIFESTS[task]["contract"]["tolerances"]["near_singular_threshold"])


def function(task: str, fn: str) -> GeneratedFunction:
    """Through ``.functions``, not ``module[fn]``: a status test is no reference check, so it
    must not count for tests/test_coverage.py (which would otherwise pass for every function
    this file parametrises over)."""
    return module(task).functions[fn]


def valid_inputs(fn: GeneratedFunction, seed: int = 0) -> list[dict[str, np.ndarray]]:
    """SAMPLES seeded input sets the function accepts (status OK, checked by
    test_valid_inputs_are_accepted): symmetric, spd and identity_plus_spd inputs SPD, positive
    ones in [0.5, 2], the rest in [-1, 1]; for a function with a ``condition`` output (a
    precondition on the inputs, e.g. a gain region), each sample is redrawn until the C accepts
    it, and so is a torque command's sample that the C refuses SINGULAR (a random q near a
    singularity, pivot ratio below NEAR_SINGULAR_THRESHOLD, whose law exceeds the limits)."""
    rng = np.random.default_rng(seed)
    samples = []
    while len(samples) < SAMPLES:
        values = {}
        for port in fn.inputs:
            if port.symmetric or port.spd or port.identity_plus_spd or "psd" in port.checks:
                W = rng.standard_normal(port.shape)
                values[port.name] = W @ W.T + port.shape[0] * np.eye(port.shape[0])
            elif port.positive:
                values[port.name] = rng.uniform(0.5, 2.0, port.shape)
            elif port.bounds is not None:
                values[port.name] = rng.uniform(*port.bounds, port.shape)
            elif port.nonnegative or (port.name == "lambda_d" and any(
                    p["name"] == "lambda_d_unilateral" for p in fn.spec["outputs"])):
                values[port.name] = rng.uniform(0.0, 1.0, port.shape)
            else:
                values[port.name] = rng.uniform(-1.0, 1.0, port.shape)
        if "q" in values:  # unit (cos, sin) pairs for continuous joints (unit_pairs)
            values["q"] = unit_pairs(fn.task, values["q"])
        values = fuzz.satisfy_preconditions(fn.name, values, rng, task=fn.task)  # its robot
        if (any("condition" in p["checks"] for p in fn.spec["outputs"])
                and c_batch(fn.task, fn, [values])[0][0] == CODE["INVALID_INPUT"]):
            continue
        if (_has_pivot(fn.spec) and _has_saturate(fn.spec)
                and c_batch(fn.task, fn, [values])[0][0] == CODE["SINGULAR"]):
            continue  # a random q near a singularity whose law exceeds the limits: refused
        samples.append(values)
    return samples


# Function kind -> inputs a condition output bounds, which scaled by 1e200 leave its region:
# the overflow test accepts INVALID_INPUT for these ports only (measured on the committed
# tasks). 000's force loop and ticks: ``stability`` (k_p, k_i; the real ticks' Phi_e, d_f,
# k_f), ``rotation`` (R_d, also 004's tick); 002's ``gain_margin``; 003's force integral:
# ``K_IA_stability``, the min pivot of I - dt K_IA (dt is range-checked, so never scaled);
# the wrist's ``rotation`` (R_e).
_TICK_000, _TICK_000_PD = ("k_p", "k_i"), ("k_p", "k_i", "R_d")
BOUNDED_BY_CONDITION = {
    "force_loop": _TICK_000, "tick_000": _TICK_000, "tick_000_special": _TICK_000,
    "tick_000_real": _TICK_000 + ("Phi_e", "d_f", "k_f"), "tick_000_pd": _TICK_000_PD,
    "tick_000_pd_lambda": _TICK_000_PD, "tick_004": ("R_d",),
    "parallel_inverse_dynamics": ("m_d", "k_I"),
    "parallel_output_feedback": ("k_P", "k_D", "k_I", "beta"),
    "force_control": ("K_IA", "dt"), "tick_003_force": ("K_IA", "dt"),
    "wrist_control": ("R_e",), "wrist_tick": ("R_e",)}
# Function kind -> inputs that scaled by 1e200 are refused SINGULAR (outputs zero): the SCARA
# quills at 1e200 m put p x h of the hinge twists at 1e200, G^T G overflows in the pivot's scale.
SINGULAR_WHEN_SCALED = dict.fromkeys(
    ("workcell_model", "workcell_distribute", "workcell_control"), ("q",))
def _continuous(task: str) -> bool:
    """Whether the task's robot has a continuous joint ((cos, sin) pairs in q)."""
    return any(j["kind"] == "continuous" for j in MANIFESTS[task]["robot"]["joints"])


def unit_pairs(task: str, q: np.ndarray) -> np.ndarray:
    """q with each continuous joint's (cos, sin) pair scaled to unit norm."""
    q = np.array(q, dtype=float)
    for j in MANIFESTS[task]["robot"]["joints"]:
        if j["kind"] == "continuous":
            i = j["idx_q"]
            q[i : i + 2] /= np.linalg.norm(q[i : i + 2])
    return q


def c_batch(task: str, fn: GeneratedFunction, samples: list[dict[str, np.ndarray]],
            lib: ctypes.CDLL | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(status per sample, flat outputs per sample) from ``<task>_<fn>_eval_batch`` (in
    ``lib``, by default the library of generated/<task>)."""
    lib = library(task) if lib is None else lib
    flat_in = np.zeros((len(samples), sum(p.size for p in fn.inputs)))
    for k, values in enumerate(samples):
        for port in fn.inputs:
            flat_in[k, port.offset : port.offset + port.size] = port.to_flat(
                np.asarray(values[port.name], dtype=float))
    flat_out = np.full((len(samples), sum(p.size for p in fn.outputs)), FILL)
    status = np.full(len(samples), 99, dtype=np.intc)
    batch = getattr(lib, str(fn.spec["c_function"]) + "_batch")
    batch.argtypes = [ctypes.c_long] + [ctypes.c_void_p] * 4
    batch.restype = ctypes.c_int
    work = np.zeros(workspace_doubles(task, fn, lib))
    worst = batch(len(samples), flat_in.ctypes.data, flat_out.ctypes.data, work.ctypes.data,
                  status.ctypes.data)
    assert worst == (status.min() if status.min() < 0 else status.max())  # the header's rule
    return status, flat_out


def workspace_doubles(task: str, fn: GeneratedFunction, lib: ctypes.CDLL | None = None) -> int:
    sizeof = getattr(library(task) if lib is None else lib,
                     str(fn.spec["casadi_function"]) + "_sizeof")
    sizeof.argtypes = [ctypes.c_int]
    sizeof.restype = ctypes.c_size_t
    return (sizeof(2) + 7) // 8


def assert_refused(status: np.ndarray, out: np.ndarray, label: str,
                   fn: GeneratedFunction | None = None,
                   samples: list[dict[str, np.ndarray]] | None = None) -> None:
    """Every sample refused with ``label`` and every output zero, except ``tau_safe`` (for
    ``fn`` with one): g(q) - D q_dot clipped to the effort limits where q and q_dot of the
    sample are finite (``samples``; assert_safe_torque), zero otherwise."""
    assert (status == CODE[label]).all(), f"expected {label} ({CODE[label]}), got {status}"
    out = np.array(out)
    safe = [p for p in fn.outputs if p.safe] if fn is not None else []
    for port in safe:
        assert samples is not None
        assert_safe_torque(fn, samples, out[:, port.offset : port.offset + port.size])
        out[:, port.offset : port.offset + port.size] = 0
    assert not out.any(), "a refused call must zero every output (but tau_safe)"


def assert_safe_torque(fn: GeneratedFunction, samples: list[dict[str, np.ndarray]],
                       tau_safe: np.ndarray) -> None:
    """tau_safe of refused samples: zero where q or q_dot is not finite, else finite, within
    the effort limits (tau_safe + g where the robot adds g: gravity_in_torque = false, g from
    the kernel), and equal to the kernel's own tau_safe at that (q, q_dot) (the same
    expression, here from a valid sample with the state replaced, and with the sample's
    tau_prev and dt where a torque_rate_limit clips tau_safe: a rate-limited task of
    HYBRIDGEN_EXTRA_GENERATED failed 16 of these against the valid sample's tau_prev)."""
    spec = next(p for p in fn.spec["outputs"] if "saturate" in p["checks"])
    limits = np.array([np.inf if x is None else x for x in spec["limits"]])
    base = valid_inputs(fn)[0]
    for values, safe in zip(samples, tau_safe, strict=True):
        q, q_dot = np.asarray(values["q"], float), np.asarray(values["q_dot"], float)
        if not (q_valid(fn.task, q) and np.isfinite(q_dot).all()):
            assert not safe.any(), safe
            continue
        offset = 0.0
        if spec.get("limit_offset"):
            state = {k: np.asarray(v, float) for k, v in {**base, "q": q, "q_dot": q_dot}.items()}
            offset = np.asarray(_kernel(fn.task, fn.name)(**state)[spec["limit_offset"]],
                                float).reshape(-1)
        assert np.isfinite(safe).all() and (np.abs(safe + offset) <= limits * (1 + 1e-15)).all(), \
            safe
        # a torque_rate_limit clips tau_safe to the sample's own tau_prev +- r dt (or not,
        # where those are not finite or dt is out of range): they come with the state
        rate = {k: np.asarray(values[k], float) for k in ("tau_prev", "dt") if k in values}
        try:
            expected = fn(**{**base, "q": q, "q_dot": q_dot, **rate})["tau_safe"]
        except (StatusError, InputError) as err:  # the state refused with base's other inputs
            expected = err.kept["tau_safe"]
        assert np.allclose(safe, expected, rtol=1e-12, atol=1e-12), (safe, expected)


def q_valid(task: str, q: np.ndarray) -> bool:
    """What the C's <task>_q_valid accepts: q finite and each continuous joint's (cos, sin) of
    unit norm (the contract's unit_norm_tolerance)."""
    tolerance = MANIFESTS[task]["contract"]["tolerances"]["unit_norm_tolerance"]
    if not np.isfinite(q).all():
        return False
    with np.errstate(over="ignore"):  # q scaled by 1e200: c^2 + s^2 = inf, not valid
        return all(abs(q[j["idx_q"]] ** 2 + q[j["idx_q"] + 1] ** 2 - 1) <= tolerance
                   for j in MANIFESTS[task]["robot"]["joints"] if j["kind"] == "continuous")


def assert_batch_names(fn: GeneratedFunction, bad: list[dict[str, np.ndarray]], label: str,
                       reason: str) -> None:
    """``fn.batch`` on [an accepted sample] + ``bad`` (``reason``: a regex): by default it
    raises for element 1 with the single call's naming (a BatchInputError: an InputError and a
    StatusError carrying the element's code); with ``raise_on_error=False`` it returns, every
    element's code in ``last_batch_status``, the refused rows zero, the accepted row as a
    single call gives it."""
    samples = [valid_inputs(fn, seed=1)[0]] + bad
    stacked = {p.name: np.stack([np.asarray(v[p.name], dtype=float) for v in samples])
               for p in fn.inputs}
    code = CODE[label]
    fn.last_batch_status = np.zeros(0, dtype=np.intc)
    with pytest.raises(BatchInputError) as err:
        fn.batch(**stacked)
    assert isinstance(err.value, InputError) and isinstance(err.value, StatusError)
    assert err.value.status == code == fn.last_status
    assert re.search(rf"\(batch element 1\): status {code} \({label}\): {reason}",
                     str(err.value)), str(err.value)
    assert fn.last_batch_status[1:].tolist() == [code] * len(bad)
    outs = fn.batch(**stacked, raise_on_error=False)
    assert fn.last_status == code and fn.last_batch_status[1:].tolist() == [code] * len(bad)
    assert fn.last_batch_status[0] in _accepted(fn)
    single = fn(**samples[0])
    for p in fn.outputs:
        if "safe" in p.checks:  # tau_safe is what a refusal keeps (docs/safety.md)
            assert np.isfinite(outs[p.name][1:]).all(), p.name
        else:
            assert not outs[p.name][1:].any(), p.name
        assert np.array_equal(outs[p.name][0], single[p.name]), p.name


@pytest.mark.parametrize(("task", "fn_name"), _functions())
def test_valid_inputs_are_accepted(task, fn_name):
    """The baseline of every test below: status OK on every sample, so each refusal is caused
    by the one change the test makes."""
    fn = function(task, fn_name)
    status, out = c_batch(task, fn, valid_inputs(fn))
    assert np.isin(status, _accepted(fn)).all(), status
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
    assert_refused(status, out, "NONFINITE_INPUT", fn, samples)
    with pytest.raises(InputError, match=f"input '{port}' is not finite"):
        fn(**samples[0])
    assert_batch_names(fn, samples, "NONFINITE_INPUT", f"input '{port}' is not finite")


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
    assert_refused(status, out, "INVALID_INPUT", fn, samples)
    status, _ = c_batch(task, fn, accepted)
    assert np.isin(status, _accepted(fn)).all(), status
    with pytest.raises(InputError, match=f"input '{port}' must be symmetric"):
        fn(**samples[0])
    assert_batch_names(fn, samples, "INVALID_INPUT", f"input '{port}' must be symmetric")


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
    assert_refused(status, out, "INVALID_INPUT", fn, samples)
    with pytest.raises(InputError, match=f"input '{port}' must be positive"):
        fn(**samples[0])
    assert_batch_names(fn, samples, "INVALID_INPUT", f"input '{port}' must be positive")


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


# Configurations seen to be singular on the committed robots (each found once by a search
# or a closed form: tests/test_parallel_regulation.py, test_multifinger's _pitched_hand), tried
# before the search of ``singular_q`` because they cost one evaluation; each is verified on the
# function's own kernel, never trusted, so a robot they do not fit gets the search:
# the wrist-locked UR5 at its elbow singularity (det J_A = 0, by bisection on q3), the Panda at
# a maximum of the tool point's distance from joint 2 (J_A^T (x - c) = 0 by Newton), the UR5
# with the tool's x axis vertical (pitch = pi/2), the Jaco of jaco_sphere with its wrist joint 5
# at pi (spherical wrist aligned, sigma_min(J) 2.1e-14) and at pitch pi/2 (Nelder-Mead), and
# the three-fingered hand's fingertips putting the pen at pitch pi/2 - 1e-3.
KNOWN_SINGULAR_Q = (
    (0.3, -1.0, -0.23677399645493957),
    (0.0, 0.5, 0.0, -0.46700242365301137, 0.0, 2.957079179955643, 0.0),
    (0.0, 0.0, 0.0, 0.0, 0.0, -np.pi / 2),
    (1.0, 0.0, 3.0, 1.5, 0.8775825618903728, 0.479425538604203, np.pi, 0.955336489125606,
     0.29552020666133955),
    (0.9913942802910389, -0.13090982012902203, 3.752938272794783, 0.6113456349072657,
     0.5378267317178709, 0.8430553995139782, 3.1415926749159535, 0.9805700400767708,
     0.19616930571279506),
    (0.30695363097031136, 0.3595977657813205, 0.33346247028509596, 0.9090770963748972,
     0.8435716119088121, 0.656358555650171, -0.3321324925803007, -0.30741223107921717,
     -0.09552274601514754),
)
# Function kind -> its pose output (position, roll-pitch-yaw): where the pivot is 001's Euler
# guard alone (a step to 0), singular_q minimises cos(pitch)^2 of it first.
EULER_POSE = {"surface_coordinates": "X", "grasp": "X_s"}
# Function kind -> the rows of the operational frame's Jacobian whose rank it needs (002's
# translational laws: J_A, the 3 linear rows); 6 for every other kind.
JACOBIAN_ROWS = dict.fromkeys(
    ("parallel_pid", "parallel_pid_adaptive_gravity", "parallel_output_feedback",
     "task_space_dynamics", "task_space_regressor", "gravity_regressor",
     "parallel_inverse_dynamics", "parallel_passivity", "parallel_passivity_adaptive"), 3)
SEARCH_STARTS = 8  # q_reference, the valid sample's q, then random q within the joint limits
FOUND_SINGULAR_Q: dict[str, list[tuple[float, ...]]] = {}  # task -> what singular_q found


def _angles(task: str, q: np.ndarray) -> np.ndarray:
    """The nv joint coordinates of q: each continuous joint's (cos, sin) as its angle."""
    return np.array([np.arctan2(q[j["idx_q"] + 1], q[j["idx_q"]]) if j["kind"] == "continuous"
                     else q[j["idx_q"]] for j in MANIFESTS[task]["robot"]["joints"]])


def _configuration(task: str, theta: np.ndarray) -> np.ndarray:
    """q (nq) from the nv joint coordinates theta (the inverse of ``_angles``)."""
    q = np.zeros(MANIFESTS[task]["robot"]["nq"])
    for j, angle in zip(MANIFESTS[task]["robot"]["joints"], theta, strict=True):
        if j["kind"] == "continuous":
            q[j["idx_q"] : j["idx_q"] + 2] = np.cos(angle), np.sin(angle)
        else:
            q[j["idx_q"]] = angle
    return q


def _joint_bounds(task: str) -> list[tuple[float, float]]:
    """Each joint coordinate's position limits from the manifest ([-pi, pi] where none)."""
    return [(-np.pi if j["limits"]["lower"] is None else j["limits"]["lower"],
             np.pi if j["limits"]["upper"] is None else j["limits"]["upper"])
            for j in MANIFESTS[task]["robot"]["joints"]]


def singular_q(task: str, fn_name: str) -> tuple[float, ...]:
    """A configuration within the joint limits where ``fn_name``'s pivot ratio (its kernel,
    the other inputs from the first valid sample) is below SINGULAR_THRESHOLD / 10
    (``_singular_search``); fails naming the smallest ratio the search reached."""
    found = _singular_search(task, fn_name)
    assert not isinstance(found, str), found
    return found


def _singular(ratio: float, threshold: float, fn_name: str) -> bool:
    """Whether ``ratio`` is a singular factorisation's: below ``threshold`` and not exactly 0,
    the value of a guard's step (a wrapped angle's margin, the Euler guard) that a smooth
    singularity does not reach exactly; for the EULER_POSE kinds the Euler guard's 0 is the
    singularity sought (their pivot is the guard alone)."""
    return ratio < threshold and (ratio != 0.0 or fn_name in EULER_POSE)


@cache
def _singular_search(task: str, fn_name: str) -> tuple[float, ...] | str:
    """``singular_q``'s configuration, or why none was found: q = 0, one of KNOWN_SINGULAR_Q
    or one found for another of the task's functions if it is one; else Nelder-Mead over the
    joint coordinates (within the limits, from the task's q_reference, the sample's q and
    random starts) on, in turn, cos(pitch)^2 of the function's EULER_POSE output (001's Euler
    guard), (sigma_min / sigma_max)^2 of the operational frame's Jacobian (its 3 linear rows for
    JACOBIAN_ROWS kinds, 6 else; Pinocchio, world-aligned), each result polished on, and then
    from the starts on, sqrt(pivot_ratio) of the kernel itself (~ sigma_min / sigma_max of the
    factorised matrix; a zero ratio, the Euler or rotation guard's step, scores 1 so that the
    smooth singularity is found)."""
    fn = function(task, fn_name)
    base = valid_inputs(fn)[0]
    kernel = _kernel(task, fn_name)
    threshold = MANIFESTS[task]["contract"]["tolerances"]["singular_threshold"] / 10

    def ratio(q: np.ndarray) -> float:
        return float(kernel(**{**base, "q": q})["pivot_ratio"])

    nq = MANIFESTS[task]["robot"]["nq"]
    bounds = _joint_bounds(task)
    lower, upper = np.array(bounds).T
    seeds = [np.zeros(nq)] + [np.array(q) for q in KNOWN_SINGULAR_Q if len(q) == nq] + [
        np.array(q) for q in FOUND_SINGULAR_Q.get(task, [])]
    for seed in seeds:
        theta = _angles(task, seed) if q_valid(task, seed) else np.full(len(bounds), np.nan)
        if ((lower <= theta) & (theta <= upper)).all() and _singular(ratio(seed), threshold,
                                                                      fn_name):
            return tuple(seed)

    def pitch(theta: np.ndarray) -> float:
        pose = kernel(**{**base, "q": _configuration(task, theta)})[EULER_POSE[fn_name]]
        return float(np.cos(float(pose[4]))) ** 2

    def jacobian(theta: np.ndarray) -> float:
        import pinocchio as pin

        model, data, frame = fuzz._operational_frame(task)
        J = pin.computeFrameJacobian(model, data, _configuration(task, theta), frame,
                                     pin.LOCAL_WORLD_ALIGNED)[: JACOBIAN_ROWS.get(fn_name, 6)]
        sigma = np.linalg.svd(J, compute_uv=False)
        return float(sigma[-1] / sigma[0]) ** 2

    def smooth(theta: np.ndarray) -> float:
        r = ratio(_configuration(task, theta))
        return float(np.sqrt(r)) if r > 0 else 1.0

    def descend(objective: Callable[[np.ndarray], float], start: np.ndarray) -> np.ndarray:
        from scipy.optimize import minimize  # imported here: 0.3-0.7 s, only where searched

        return minimize(objective, start, method="Nelder-Mead", bounds=bounds,
                        options={"xatol": 1e-13, "fatol": 0.0, "maxfev": 3000,
                                 "adaptive": True}).x

    reference = q_reference(task)
    rng = np.random.default_rng(0)
    starts = ([] if reference is None else [_angles(task, reference)]) + [
        np.clip(_angles(task, base["q"]), lower, upper)]
    starts += [rng.uniform(lower, upper) for _ in range(SEARCH_STARTS - len(starts))]
    objectives = (([pitch] if fn_name in EULER_POSE else [])
                  + ([jacobian] if fuzz.task_file(task).is_file() else []) + [smooth])
    best = np.inf
    for objective, start in [(f, start) for f in objectives for start in starts]:
        found = descend(objective, start)
        if objective is jacobian:
            found = descend(smooth, found)
        q = _configuration(task, found)
        best = min(best, ratio(q))
        if _singular(ratio(q), threshold, fn_name):
            FOUND_SINGULAR_Q.setdefault(task, []).append(tuple(q))
            return tuple(q)
    return (f"{task}.{fn_name}: no singular configuration found (smallest pivot ratio "
            f"{best:.3g} in {SEARCH_STARTS} searches per objective)")


@cache
def q_reference(task: str) -> np.ndarray | None:
    """The task file's robot.q_reference (fuzz.task_file), None where it declares none."""
    from hybridgen.derive.task import load_task

    path = fuzz.task_file(task)
    reference = load_task(path).q_reference if path.is_file() else None
    return None if reference is None else np.array(reference)


def _singular_configuration(task: str, fn_name: str) -> Callable[[dict], dict]:
    return lambda values: {**values, "q": np.array(singular_q(task, fn_name))}


# Function kind -> an input change that makes a factorised matrix singular. N with a zero
# column makes N^T Lambda N (and N^T A N, the Gram matrices of N) singular; a repeated column of
# S1 makes the Gram matrix of [S1 T2] singular.
PIVOT_RECIPES: dict[str, Callable[[dict], dict]] = {
    "decoupled_control": _zero_column("N"),
    "contact_dynamics": _zero_column("N"),
    "projections": _zero_column("N"),
    "projections_general": lambda values: {  # a column of N' in range N = null(T^T)
        **values, "N_prime": np.column_stack([values["N"][:, 0], values["N_prime"][:, 1:]])},
    "complement": _zero_column("N"),
    "force_loop": _zero_column("N"),
    "special_basis": _repeated_column("S1"),
    "unknown_env_contact": _repeated_column("S1"),
    "unknown_env_control": _repeated_column("S1"),
    "wrist_control": _repeated_column("S1"),
}
# Function kind whose pivot is singular at some configuration q (``singular_q``): J M^-1 J^T
# (the fused ticks, 001's laws, 003 and its fused ticks, 004's wrist and push ticks, the hand's
# fingers), J_A J_A^T or J_A M^-1 J_A^T (002's translational laws), G_i^T G_i (000 Sec. 6's
# SCARA elbows), or 001's Euler guard (the roll-pitch-yaw rate map at pitch = pi/2:
# surface_coordinates, grasp).
SINGULAR_BY_CONFIGURATION = {
    "wrist_tick", "cole_control", "surface_coordinates", "grasp", "surface_dynamics",
    "tick_000", "tick_000_special", "tick_000_real", "tick_000_pd", "tick_000_pd_lambda",
    "tick_001", "hand_control",
    "coupled_dynamics", "force_control", "motion_control", "tick_003_force", "tick_003_motion",
    "tick_004", "parallel_pid", "parallel_pid_adaptive_gravity", "parallel_output_feedback",
    "task_space_dynamics", "task_space_regressor", "gravity_regressor",
    "parallel_inverse_dynamics", "parallel_passivity", "parallel_passivity_adaptive",
    "workcell_model", "workcell_distribute", "workcell_control",
}


def pivot_recipe(task: str, fn_name: str) -> Callable[[dict], dict]:
    """The input change that makes ``task``'s function ``fn_name`` singular."""
    if fn_name in SINGULAR_BY_CONFIGURATION:
        return _singular_configuration(task, fn_name)
    return PIVOT_RECIPES[fn_name]


# Function kind whose pivot guards only the environment's geometry (T^T T, the Y_A rule, the
# fit's Gram matrix): the committed environments have T of full rank everywhere, so no input
# reaches SINGULAR here; tests/test_dynamic_environment.py generates an environment whose T
# loses rank and shows SINGULAR for each of them
# (test_geometric_pivots_refuse_a_rank_deficient_T).
# ``contact`` (paper 000): the Gram matrix N^T N of the task's own contacts, of full rank at
# every pose of the committed tasks but ur5_edge's, whose two parallel lines of action coincide
# only where the edge lies along the normal; tests/test_general_contact.py drives it there
# (test_contact_pivot_refuses_coinciding_lines_of_action). ``surface`` (001): the sphere's J_r
# has identity angle rows, never singular.
GEOMETRIC_PIVOT = {"environment", "filter_measures", "environment_coordinates", "contact",
                   "surface"}
@cache
def _constant_pivot(task: str, fn_name: str) -> bool:
    """Whether the kernel's pivot ratio depends on no input (its Jacobian structurally zero):
    cartesian3_peg, a PPP robot along a straight hole, has J, J_r and B constant."""
    kernel = _kernel(task, fn_name)
    k = kernel.index_out("pivot_ratio")
    return all(kernel.sparsity_jac(i, k).nnz() == 0 for i in range(kernel.n_in()))


@pytest.mark.parametrize(("task", "fn_name", "port"),
                         _inputs("spd") + _inputs("identity_plus_spd"))
def test_not_positive_definite_input_is_refused_and_named(task, fn_name, port):
    """An input declared "spd" or "identity_plus_spd" made indefinite (its (0, 0) entry set to
    -2: a_00 < 0, and 1 + k_00 < 0) -> INVALID_INPUT, outputs zero, InputError naming it."""
    fn = function(task, fn_name)
    samples = []
    for base in valid_inputs(fn):
        value = np.array(base[port])
        value[0, 0] = -2.0
        samples.append({**base, port: value})
    status, out = c_batch(task, fn, samples)
    assert_refused(status, out, "INVALID_INPUT", fn, samples)
    with pytest.raises(InputError, match=f"input '{port}' must be symmetric"):
        fn(**samples[0])
    assert_batch_names(fn, samples, "INVALID_INPUT", f"input '{port}' must be symmetric")


@pytest.mark.parametrize(("task", "fn_name"), _functions(_has_pivot))
def test_singular_factorisation_is_refused(task, fn_name):
    """A recipe per function kind drives the guarded pivot ratio below 1e-12 -> SINGULAR with
    every output zero, and the runtime raises StatusError(-5). A function kind with a pivot
    output and no recipe fails here."""
    fn = function(task, fn_name)
    if _constant_pivot(task, fn_name):  # accepted, at the kernel's one ratio
        samples = valid_inputs(fn)
        status, _ = c_batch(task, fn, samples)
        assert np.isin(status, _accepted(fn)).all(), status
        ratio = {float(_kernel(task, fn_name)(**values)["pivot_ratio"]) for values in samples}
        assert len(ratio) == 1 and ratio.pop() >= near_threshold(task, fn_name)
        return
    if fn_name in GEOMETRIC_PIVOT:
        status, _ = c_batch(task, fn, valid_inputs(fn))
        assert np.isin(status, _accepted(fn)).all(), status
        return
    assert fn_name in PIVOT_RECIPES or fn_name in SINGULAR_BY_CONFIGURATION, (
        f"{task}.{fn_name} has a pivot output and no recipe")
    samples = [pivot_recipe(task, fn_name)(values) for values in valid_inputs(fn)]
    if fn_name in SINGULAR_BY_CONFIGURATION:  # a singular factorisation, not a guard's step
        assert _singular(float(_kernel(task, fn_name)(**samples[0])["pivot_ratio"]),
                         MANIFESTS[task]["contract"]["tolerances"]["singular_threshold"],
                         fn_name)
    status, out = c_batch(task, fn, samples)
    assert_refused(status, out, "SINGULAR", fn, samples)
    with pytest.raises(StatusError) as err:
        fn(**samples[0])
    assert err.value.status == CODE["SINGULAR"]
    assert set(err.value.kept) == {p.name for p in fn.outputs if p.safe}


def _pivot_functions() -> list[tuple[str, str]]:
    return [(task, fn) for task, fn in _functions(_has_pivot) if fn not in GEOMETRIC_PIVOT]


@cache
def _kernel(task: str, fn_name: str):
    """The CasADi export of generated/<task>'s function (the kernel, no wrapper checks)."""
    import casadi as cs

    return cs.Function.load(str(FOLDERS[task] / f"{task}_{fn_name}.casadi"))


def _clipped(fn: GeneratedFunction, kernel: dict, values: dict) -> bool:
    """Whether the wrapper clips the kernel's torque command: beyond tau_prev +- rate dt (a
    rate limit) or beyond the effort limits (of tau + g with a limit_offset)."""
    spec = next(p for p in fn.spec["outputs"] if "saturate" in p["checks"])
    law = np.asarray(kernel[spec["name"]], float).reshape(-1)
    limits = np.array([np.inf if x is None else x for x in spec["limits"]])
    offset = (np.asarray(kernel[spec["limit_offset"]], float).reshape(-1)
              if spec.get("limit_offset") else 0.0)
    rate = spec.get("rate_limit")
    fast = rate is not None and bool(
        (np.abs(law - values["tau_prev"]) > rate * np.asarray(values["dt"]).item()).any())
    return fast or bool((np.abs(law + offset) > limits).any())


@pytest.mark.parametrize(("task", "fn_name"), _pivot_functions())
def test_near_singular_is_degraded_with_outputs_kept(task, fn_name):
    """Between a valid sample (t = 0) and its singular recipe (t = 1, SINGULAR), bisection on
    t finds inputs whose pivot ratio lies in [SINGULAR_THRESHOLD, NEAR_SINGULAR_THRESHOLD):
    status NEAR_SINGULAR (+2) with the outputs kept (finite, the pivot ratio returned) and no
    exception; or, for a torque command that the wrapper would clip there, SINGULAR (refused:
    a near-singular law beyond the effort limits, docs/safety.md), the kernel's own pivot ratio
    (the task's .casadi export) in the band and its torque beyond the limits. Where the
    recipe's singularity is a guard's step (001's Euler guard, 1 or 0: the kernel's ratio
    exactly 0 at t = 1; a plane's J_r is constant, the sphere's has identity angle rows, the
    pen's G G^T depends on its rotation only) there is no band: the bisection must end on a jump
    between adjacent t from a ratio >= NEAR_SINGULAR_THRESHOLD to exactly 0 (SINGULAR). A
    constant pivot has neither (test_singular_factorisation_is_refused checks it): skipped."""
    fn = function(task, fn_name)
    if _constant_pivot(task, fn_name):
        pytest.skip(f"{task}.{fn_name}: the pivot ratio depends on no input (no band to reach)")
    tolerances = MANIFESTS[task]["contract"]["tolerances"]
    low, high = tolerances["singular_threshold"], near_threshold(task, fn_name)
    base = valid_inputs(fn)[0]
    target = pivot_recipe(task, fn_name)(base)

    def at(t: float) -> dict:
        values = {k: (1 - t) * np.asarray(base[k], float) + t * np.asarray(target[k], float)
                  for k in base}
        if "q" in values and _continuous(task):  # each (cos, sin) back on its circle
            values["q"] = unit_pairs(task, values["q"])
        return values

    lo, hi = 0.0, 1.0
    for _ in range(200):
        t = 0.5 * (lo + hi)
        values = at(t)
        try:
            out = fn(**values)
        except StatusError as err:
            assert err.status == CODE["SINGULAR"], err.status
            kernel = _kernel(task, fn_name)(**values)
            if _has_saturate(fn.spec) and low <= float(kernel["pivot_ratio"]) < high:
                assert _clipped(fn, kernel, values), (t, float(kernel["pivot_ratio"]))
                return
            hi = t
            continue
        ratio = out["pivot_ratio"].item()
        if ratio >= high:
            lo = t
            continue
        assert low <= ratio < high
        expected = [CODE["NEAR_SINGULAR"]] + _degraded_by_state(fn.spec)
        assert fn.last_status in expected, fn.last_status
        assert all(np.isfinite(v).all() for v in out.values())
        status, flat = c_batch(task, fn, [values])
        assert status.tolist() == [fn.last_status] and (flat != FILL).any()
        return
    ratios = [float(_kernel(task, fn_name)(**at(t))["pivot_ratio"]) for t in (lo, hi, 1.0)]
    if ratios[2] == 0.0:  # a guard's step: no band on the way
        assert hi - lo <= 1e-15 and ratios[0] >= high and ratios[1] == 0.0, (lo, hi, ratios)
        assert c_batch(task, fn, [at(hi)])[0].tolist() == [CODE["SINGULAR"]]
        return
    raise AssertionError(f"{task}.{fn_name}: no t in [0, 1] gives a near-singular pivot")


@pytest.mark.parametrize(("task", "fn_name"), _functions(_has_saturate))
def test_saturated_torque_is_clipped_with_the_law_kept(task, fn_name):
    """An input scaled up until the law asks for more than the effort limits -> SATURATED
    (+3), tau = clip(tau_unsaturated, -limit, limit) entry by entry (with a limit_offset o, the
    gravity the robot adds: the total tau + o within the limits, tau = clip(tau_unsaturated,
    -limit - o, limit - o); with a torque_rate_limit r, first clipped to tau_prev +- r dt), at
    least one entry at its limit, the other outputs kept and no exception (both call paths)."""
    fn = function(task, fn_name)
    spec = next(p for p in fn.spec["outputs"] if "saturate" in p["checks"])
    limits = np.array([np.inf if x is None else x for x in spec["limits"]])
    for values in valid_inputs(fn):
        for port in fn.inputs:
            if port.symmetric or port.spd or port.identity_plus_spd or port.positive:
                continue
            for scale in (1e2, 1e4, 1e6):
                scaled = {**values, port.name: values[port.name] * scale}
                try:
                    out = fn(**scaled)
                except (StatusError, InputError):  # e.g. a scaled q off its unit pairs
                    continue
                tau, law = out["tau"], out["tau_unsaturated"]
                # a larger degraded code (OFF_MODEL: random q off the surface) may hide it
                if (fn.last_status not in [CODE["SATURATED"]] + _degraded_by_state(fn.spec)
                        or np.array_equal(tau, law)):
                    continue
                offset = out[spec["limit_offset"]] if "limit_offset" in spec else 0.0
                expected, fast = law, False
                if spec.get("rate_limit") is not None:  # tau_prev +- rate dt first
                    step = spec["rate_limit"] * np.asarray(scaled["dt"]).item()
                    prev = np.asarray(scaled["tau_prev"], float)
                    expected = np.clip(law, prev - step, prev + step)
                    fast = bool((np.abs(law - prev) > step).any())
                assert np.array_equal(tau, np.clip(expected, -limits - offset, limits - offset))
                assert fast or (np.abs(law + offset) > limits).any()
                assert (np.abs(tau + offset) <= limits * (1 + 1e-15)).all()
                status, _ = c_batch(task, fn, [scaled])
                assert status.tolist() == [fn.last_status]
                return
    raise AssertionError(f"{task}.{fn_name}: no scaled input saturates the torque")


# Function kind -> an input change that makes its fixed-iteration solve stop short of its
# tolerance (NOT_CONVERGED); the contract_probe's recipe is in
# test_probe_not_converged_keeps_the_outputs. environment_coordinates (paper 003): the valid
# samples' random q puts the frame ~1 m off the environment, a least-squares fit with a large
# residual on which Gauss-Newton converges only linearly, so ten steps stop short, unless
# Gamma is affine in s (then one step is exact: ``_fit_is_linear``).
NOT_CONVERGED_RECIPES: dict[str, Callable[[dict], dict]] = {
    "environment_coordinates": lambda values: values,
    "tick_003_force": lambda values: values,  # the fused ticks' fit is environment_coordinates'
    "tick_003_motion": lambda values: values,
}


GAUSS_NEWTON_FIT = {"environment_coordinates", "tick_003_force", "tick_003_motion"}
"""The functions whose ``converged`` is 003's Gauss-Newton fit (18)-(19)."""


def _fit_is_linear(task: str) -> bool:
    """Whether the task's environment pose Gamma(s) (manifest) has a constant Jacobian."""
    import sympy as sp

    env = MANIFESTS[task]["environment"]
    s = sp.symbols(env["dynamic"] + env["kinematic"], real=True)
    names = {str(x): x for x in s}
    Gamma = sp.Matrix([sp.sympify(e, locals=names) for e in env["pose"]])
    return not Gamma.jacobian(sp.Matrix(s)).free_symbols


@pytest.mark.parametrize("task", sorted(MANIFESTS))
def test_not_converged_is_reported_with_outputs_kept(task):
    """A recipe per function kind with a "converged" output -> NOT_CONVERGED (+1) with the
    outputs kept (finite, not zero, the converged flag 0 on every sample, also where a larger
    degraded code such as SATURATED wins; OFF_MODEL, a q off 003's environment, may hide a
    converged least-squares fit) and the runtime returning them with ``last_status``
    1; a function kind with a converged output and no recipe fails. Skipped for a task where no
    port declares "converged"."""
    fns = [fn for fn, spec in MANIFESTS[task]["functions"].items() if _has_converged(spec)]
    if not fns:
        pytest.skip(f"{task}: no output declares 'converged'")
    for fn_name in fns:
        assert fn_name in NOT_CONVERGED_RECIPES, f"{task}.{fn_name}: converged, no recipe"
        fn = function(task, fn_name)
        samples = [NOT_CONVERGED_RECIPES[fn_name](values) for values in valid_inputs(fn)]
        status, out = c_batch(task, fn, samples)
        if fn_name in GAUSS_NEWTON_FIT and _fit_is_linear(task):
            # Gauss-Newton is exact in one step; a fused tick's law may saturate its torque, or
            # be near-singular below its own threshold (1e-3 for a 1/ratio law on the UR5); a
            # random q is off the environment (OFF_MODEL)
            allowed = ([CODE["OK"], CODE["NEAR_SINGULAR"]]
                       + ([CODE["SATURATED"]] if _has_saturate(fn.spec) else [])
                       + _degraded_by_state(fn.spec))
            assert np.isin(status, allowed).all(), status
            pivot = next(p for p in fn.outputs if "pivot" in p.checks)
            near = out[status == CODE["NEAR_SINGULAR"], pivot.offset]
            assert (near < near_threshold(task, fn_name)).all(), near
            continue
        # a larger degraded code the function can return (SATURATED: the fused ticks' torque)
        # wins over NOT_CONVERGED (the contract's degraded_order); the flag stays 0 under it
        hiding = [c for c in _accepted(fn) if c > CODE["NOT_CONVERGED"]]
        assert np.isin(status, [CODE["NOT_CONVERGED"]] + hiding).all(), status
        # a sample whose torque the wrapper clipped is SATURATED; one within the limits shows
        # NOT_CONVERGED (a law may saturate on every sample: odd_crank's tick_003_motion, a
        # scratch task of the hold-out pass, 32 of 32 on seeds 0-7, its link of 50 kg m^2 on
        # joints limited to 15-60 N m)
        # OFF_MODEL (003's fit: a random q is off the environment, the residual above its
        # tolerance) hides both
        off = status == CODE["OFF_MODEL"]
        clipped = _wrapper_clipped(fn, out) & ~off
        assert (status[clipped] == CODE["SATURATED"]).all(), (status, clipped)
        if not (clipped | off).all():
            assert (status[~clipped & ~off] == CODE["NOT_CONVERGED"]).any(), (status, clipped)
        flag = next(p for p in fn.outputs if "converged" in p.checks)
        # (off the environment the fit may converge to its least-squares s: OFF_MODEL alone)
        assert not out[~off, flag.offset : flag.offset + flag.size].any()
        assert np.isfinite(out).all() and (out != FILL).any()
        shown = status == CODE["NOT_CONVERGED"]
        fn(**samples[int(np.argmax(shown))])
        assert fn.last_status == (CODE["NOT_CONVERGED"] if shown.any() else status[0])


def _wrapper_clipped(fn: GeneratedFunction, out: np.ndarray) -> np.ndarray:
    """Per row of flat C outputs: whether the torque command differs from tau_unsaturated (the
    wrapper clipped it); all False for a function without a torque command."""
    if not _has_saturate(fn.spec):
        return np.zeros(len(out), dtype=bool)
    ports = {p.name: p for p in fn.outputs}
    tau = ports[next(p["name"] for p in fn.spec["outputs"] if "saturate" in p["checks"])]
    law = ports["tau_unsaturated"]
    return (out[:, tau.offset : tau.offset + tau.size]
            != out[:, law.offset : law.offset + law.size]).any(axis=1)


# (task, function) of the committed tasks (tasks/) whose outputs stay finite when any one
# input (other than a symmetric one) is scaled by 1e200: each output is at most linear in it,
# or does not depend on it. A task outside tasks/ has no entries: the kernel decides for it.
NO_OVERFLOW = {
    ("cartesian3_peg", "dynamics"),  # PPP: no velocity terms, q enters only J_dot q_dot = 0
    ("cartesian3_peg", "surface"),
    ("cartesian3_peg", "surface_dynamics"),
    ("double_pendulum", "coriolis"), ("panda", "coriolis"), ("ur5", "coriolis"),  # linear in q_dot
    ("panda", "euler_pose"), ("ur5", "euler_pose"),  # q enters through sin and cos only
    # odd_arm: q (with a continuous pair) is not scaled (unit_pairs), q_dot enters linearly
    ("odd_arm", "coriolis"), ("odd_arm", "euler_pose"),
    ("hand_pen", "grasp"),
    ("panda_push", "contact"),
    ("panda_rod_franka", "payload"),  # q enters through sin and cos only
    ("ur5_figure8", "surface"), ("ur5_figure8", "surface_coordinates"),
    ("ur5_sphere", "surface_coordinates"), ("jaco_sphere", "surface_coordinates"),
    # paper 003: a plane's Gamma is affine in s (T constant, T_dot s_dot = 0, n_E linear); the
    # fit's q enters through sin and cos, q_dot linearly, and A cancels in each step
    ("ur5_spring_plate", "environment"), ("panda_rigid_plane", "environment"),
    ("ur5_crank", "environment_coordinates"), ("ur5_spring_plate", "environment_coordinates"),
    ("panda_rigid_plane", "environment_coordinates"),
    # paper 002: each law is linear in every input but q, which enters through sin and cos
    ("ur5_parallel", "parallel_pid"), ("ur5_parallel", "parallel_pid_adaptive_gravity"),
    ("ur5_parallel", "parallel_output_feedback"),
    ("ur5_parallel", "parallel_output_feedback_init"),
    ("panda_parallel", "parallel_pid"), ("panda_parallel", "parallel_pid_adaptive_gravity"),
    ("panda_parallel", "parallel_output_feedback"),
    ("panda_parallel", "parallel_output_feedback_init"),
    # the gravity regressor has only q; (28) for m = n is linear in q_dot (C r with r
    # independent of q_dot; the Panda's mu_N is quadratic in it)
    ("ur5_parallel", "gravity_regressor"), ("panda_parallel", "gravity_regressor"),
    ("ur5_parallel", "parallel_passivity"),
    # the distribution is linear in f and squeeze, q_dot reaches only tau_safe's D q_dot
    ("scara_rod", "workcell_distribute"),
}


def _kernel_outputs(task: str, fn_name: str, samples: list[dict[str, np.ndarray]]
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(whether every output of the kernel is finite, its pivot ratio or +inf where it has
    none) per sample, in one mapped evaluation of the task's .casadi export."""
    kernel = _kernel(task, fn_name).map(len(samples))
    names = kernel.name_in()
    with np.errstate(all="ignore"):
        out = kernel(**{name: np.hstack([np.asarray(v[name], float).reshape(
            kernel.size1_in(i), -1) for v in samples]) for i, name in enumerate(names)})
        finite = np.ones(len(samples), dtype=bool)
        for value in out.values():
            blocks = np.asarray(value, float).reshape(value.size1(), -1, len(samples),
                                                      order="F")  # (rows, columns, sample)
            finite &= np.isfinite(blocks).all(axis=(0, 1))
    pivot = (np.asarray(out["pivot_ratio"], float).ravel() if "pivot_ratio" in out
             else np.full(len(samples), np.inf))
    return finite, pivot


@pytest.mark.parametrize(("task", "fn_name"), _functions())
def test_overflowing_input_gives_nonfinite_output(task, fn_name):
    """Scaling one input by 1e200 (quadratic terms overflow: q_dot^2 in h, N N^T, ...) ->
    NONFINITE_OUTPUT with every output zero exactly where the function's own kernel (its
    .casadi export, no wrapper) gives a non-finite output (a sample the kernel keeps finite is
    never NONFINITE_OUTPUT; one it does not is refused); and, for the committed tasks, some
    input overflows for every function not in NO_OVERFLOW and none for those (both directions,
    so the table cannot go stale)."""
    fn = function(task, fn_name)
    reached = []
    for port in fn.inputs:
        if port.symmetric or port.spd or port.identity_plus_spd or port.bounds is not None:
            continue  # a range input scaled by 1e200 is refused by its range check
        if port.name == "q" and _continuous(task):
            continue  # (cos, sin) pairs scaled by 1e200 are refused by unit_pairs
        samples = [{**values, port.name: values[port.name] * 1e200}
                   for values in valid_inputs(fn)]
        status, out = c_batch(task, fn, samples)
        overflowed = status == CODE["NONFINITE_OUTPUT"]
        kernel_finite, pivot = _kernel_outputs(task, fn_name, samples)
        assert not (overflowed & kernel_finite).any(), (port.name, status)
        assert (status[~kernel_finite] < 0).all(), (port.name, status)
        # SINGULAR only where the kernel's pivot ratio is in or below the near-singular band
        # (q or u_d at 1e200 wraps to a rotation error near pi: the guard zeroes the pivot)
        high = near_threshold(task, fn_name)
        assert (pivot[status == CODE["SINGULAR"]] < high).all(), (port.name, status, pivot)
        # a port a condition output bounds (a gain region) may be refused scaled: INVALID_INPUT,
        # every output zero but tau_safe
        bounded = port.name in BOUNDED_BY_CONDITION.get(fn_name, ())
        conditioned = [CODE["INVALID_INPUT"]] if bounded else []
        refused = status == CODE["INVALID_INPUT"]
        if bounded and refused.any():
            assert_refused(status[refused], out[refused], "INVALID_INPUT", fn,
                           [v for v, r in zip(samples, refused, strict=True) if r])
        singular = port.name in SINGULAR_WHEN_SCALED.get(fn_name, ())
        if singular:
            assert_refused(status, out, "SINGULAR", fn, samples)
            continue
        assert np.isin(status, _accepted(fn) + [CODE["NONFINITE_OUTPUT"], CODE["SINGULAR"]]
                       + conditioned).all(), status
        if overflowed.any():
            assert_refused(status[overflowed], out[overflowed], "NONFINITE_OUTPUT", fn,
                           [v for v, o in zip(samples, overflowed, strict=True) if o])
        if overflowed.any():
            reached.append(port.name)
    if FOLDERS[task] == ROOT / "generated" / task:  # a committed task: NO_OVERFLOW applies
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
    assert batch(1, flat_in.ctypes.data, out.ctypes.data, work.ctypes.data, None) in _accepted(fn)
    assert out.any()


@pytest.mark.parametrize(("task", "fn_name"), _functions())
def test_batch_writes_every_status(task, fn_name):
    """``_eval_batch`` writes status[0..n) on every path with n > 0: NULL in, out or work ->
    every element NULL_POINTER, the out rows zeroed where out is given, the batch's return
    NULL_POINTER; n < 0 -> INVALID_INPUT with neither status nor out written; n = 0 -> OK,
    nothing written, also with NULL pointers (the header's batch doc block)."""
    fn = function(task, fn_name)
    lib = library(task)
    batch = getattr(lib, str(fn.spec["c_function"]) + "_batch")
    batch.argtypes = [ctypes.c_long] + [ctypes.c_void_p] * 4
    batch.restype = ctypes.c_int
    n = 3
    flat_in = np.zeros((n, sum(p.size for p in fn.inputs)))
    for k, values in enumerate(valid_inputs(fn)[:n]):
        for port in fn.inputs:
            flat_in[k, port.offset : port.offset + port.size] = port.to_flat(values[port.name])
    out = np.full((n, sum(p.size for p in fn.outputs)), FILL)
    work = np.zeros(workspace_doubles(task, fn))
    status = np.full(n, 99, dtype=np.intc)
    null = CODE["NULL_POINTER"]
    pointers = (flat_in.ctypes.data, out.ctypes.data, work.ctypes.data)
    for missing in range(3):  # in, out, work NULL in turn
        args = [None if i == missing else ptr for i, ptr in enumerate(pointers)]
        out[:] = FILL
        status[:] = 99
        assert batch(n, *args, status.ctypes.data) == null
        assert status.tolist() == [null] * n
        assert not out.any() if missing != 1 else (out == FILL).all()
        out[:] = FILL
        assert batch(n, *args, None) == null  # no status array: still refused, out zeroed
        assert not out.any() if missing != 1 else (out == FILL).all()
    status[:] = 99
    assert batch(n, None, None, None, status.ctypes.data) == null
    assert status.tolist() == [null] * n
    out[:] = FILL
    status[:] = 99
    for count in (-1, -(2**31)):
        assert batch(count, *pointers, status.ctypes.data) == CODE["INVALID_INPUT"]
        assert batch(count, None, None, None, None) == CODE["INVALID_INPUT"]
    assert (status == 99).all() and (out == FILL).all()
    assert batch(0, *pointers, status.ctypes.data) == CODE["OK"]
    assert batch(0, None, None, None, status.ctypes.data) == CODE["OK"]
    assert batch(0, None, None, None, None) == CODE["OK"]
    assert (status == 99).all() and (out == FILL).all()
    assert batch(n, *pointers, status.ctypes.data) in _accepted(fn)
    assert set(status.tolist()) <= set(_accepted(fn)) and out.any()


KERNEL = re.compile(r"^static int (casadi_f\d+)\([^)]*\) \{\n(.*?)^\}", re.S | re.M)


@pytest.mark.parametrize("task", sorted(MANIFESTS))
def test_eval_failed_is_unreachable_casadi_kernels_always_return_zero(task):
    """EVAL_FAILED (-4) is what ``_eval`` returns when the CasADi kernel returns non-zero.
    CasADi's SX kernels are straight-line code whose only return is ``return 0;`` (no
    allocation, no error path), and each entry point returns its kernel: so -4 cannot be
    triggered and no test pretends to. This test fails if a kernel gains another return."""
    text = (FOLDERS[task] / f"{task}.c").read_text()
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


# --- the test-only contract_probe (tests/contract_probe.py): the checks no committed task
# declares yet. gains(x, K_P spd, K_F identity_plus_spd) -> (y, converged = (x < 1)).

K_P = np.array([[2.0, 0.5], [0.5, 1.0]])


def probe(probe_module) -> tuple[GeneratedFunction, ctypes.CDLL]:
    return probe_module["gains"], ctypes.CDLL(str(probe_module.library_path))


def probe_inputs(x: float = 0.5, K_P: np.ndarray = K_P, K_F: np.ndarray | None = None
                 ) -> dict[str, np.ndarray]:
    return {"x": np.array([x]), "K_P": np.array(K_P, dtype=float),
            "K_F": np.zeros((2, 2)) if K_F is None else np.array(K_F, dtype=float)}


def test_probe_declares_the_new_checks(probe_module):
    spec = probe_module.manifest["functions"]["gains"]
    checks = {p["name"]: p["checks"] for p in spec["inputs"] + spec["outputs"]}
    assert checks == {"x": [], "K_P": ["spd"], "K_F": ["identity_plus_spd"], "y": [],
                      "converged": ["converged"]}


def test_probe_valid_inputs_are_accepted(probe_module):
    fn, lib = probe(probe_module)
    samples = valid_inputs(fn)
    status, out = c_batch(contract_probe.TASK, fn, samples, lib)
    assert (status == CODE["OK"]).all(), status
    for values in samples:
        out = fn(**values)
        assert fn.last_status == CODE["OK"]
        assert np.allclose(out["y"], contract_probe.expected_y(values["x"][0], values["K_P"],
                                                               values["K_F"]), rtol=1e-14)


# (name, K_P) that must be refused: the regex the InputError matches after "input 'K_P' ".
SPD_REFUSED = {
    "not symmetric": ([[2.0, 1.0], [0.0, 2.0]], r"must be symmetric positive definite \(not "
                                                r"symmetric"),
    "indefinite": ([[1.0, 0.0], [0.0, -1.0]], r"must be symmetric positive definite \(LDL\^T "
                                               r"pivot 1 is -1"),
    "negative definite": (-K_P, r"must be symmetric positive definite \(LDL\^T pivot 0"),
    "singular": ([[1.0, 1.0], [1.0, 1.0]], r"must be symmetric positive definite \(LDL\^T "
                                            r"pivot 1 is 0,"),
    "zero": (np.zeros((2, 2)), r"must be symmetric positive definite"),
    # relative pivot 1e-13 / (1 + 1e-13): positive, but below the 1e-12 threshold
    "nearly singular": ([[1.0, 1.0], [1.0, 1.0 + 1e-13]], r"must be symmetric positive "
                                                          r"definite \(LDL\^T pivot 1"),
}


@pytest.mark.parametrize("case", sorted(SPD_REFUSED))
def test_probe_spd_input_is_refused_and_named(probe_module, case):
    """Not symmetric, indefinite, singular or below the relative pivot threshold ->
    INVALID_INPUT with every output zero (C), InputError naming K_P with the reason
    (Python, both call paths)."""
    fn, lib = probe(probe_module)
    value, reason = SPD_REFUSED[case]
    bad = probe_inputs(K_P=value)
    status, out = c_batch(contract_probe.TASK, fn, [bad, bad], lib)
    assert_refused(status, out, "INVALID_INPUT")
    for call in (fn, fn._call):
        with pytest.raises(InputError, match=f"input 'K_P' {reason}"):
            call(**bad)
        assert fn.last_status == CODE["INVALID_INPUT"]
    assert_batch_names(fn, [bad, bad], "INVALID_INPUT", f"input 'K_P' {reason}")


def test_probe_spd_accepts_above_the_threshold_and_refuses_nan(probe_module):
    """A relative pivot of 1e-10 (100 x the threshold) passes; NaN in K_P is NONFINITE_INPUT
    (the finiteness check comes first), named."""
    fn, lib = probe(probe_module)
    near = probe_inputs(K_P=[[1.0, 1.0], [1.0, 1.0 + 1e-10]])
    status, _ = c_batch(contract_probe.TASK, fn, [near], lib)
    assert (status == CODE["OK"]).all()
    fn(**near)
    assert fn.last_status == CODE["OK"]
    for index in (0, 1, 3):
        K = K_P.copy()
        K.flat[index] = np.nan
        status, out = c_batch(contract_probe.TASK, fn, [probe_inputs(K_P=K)], lib)
        assert_refused(status, out, "NONFINITE_INPUT")
        with pytest.raises(InputError, match="input 'K_P' is not finite"):
            fn(**probe_inputs(K_P=K))


@pytest.mark.parametrize(("K_F", "accepted"), [
    (np.zeros((2, 2)), True),                      # K_F = 0 is allowed
    (-0.5 * np.eye(2), True),
    ([[0.3, 0.2], [0.2, -0.4]], True),             # indefinite K, I + K positive definite
    ((1e-10 - 1) * np.eye(2), True),               # I + K = 1e-10 I: relative pivot 1
    (-np.eye(2), False),                           # I + K = 0
    (-2 * np.eye(2), False),
    ([[0.0, 0.0], [0.0, -1.0]], False),            # I + K singular
    ([[0.0, 1.0], [1.0, 0.0]], False),             # I + K = [[1, 1], [1, 1]]
])
def test_probe_identity_plus_spd(probe_module, K_F, accepted):
    """K_F passes where I + K_F is positive definite (K_F = 0 and -0.5 I included) and is
    refused otherwise (-I, -2 I): INVALID_INPUT, outputs zero, InputError naming K_F."""
    fn, lib = probe(probe_module)
    values = probe_inputs(K_F=K_F)
    status, out = c_batch(contract_probe.TASK, fn, [values], lib)
    if accepted:
        assert (status == CODE["OK"]).all(), status
        fn(**values)
        assert fn.last_status == CODE["OK"]
        return
    assert_refused(status, out, "INVALID_INPUT")
    for call in (fn, fn._call):
        with pytest.raises(InputError, match=r"input 'K_F' must be symmetric and I \+ K must "
                                             r"be positive definite \(LDL"):
            call(**values)


def test_probe_identity_plus_spd_must_be_symmetric(probe_module):
    fn, lib = probe(probe_module)
    values = probe_inputs(K_F=[[0.0, 0.5], [0.0, 0.0]])
    status, out = c_batch(contract_probe.TASK, fn, [values], lib)
    assert_refused(status, out, "INVALID_INPUT")
    with pytest.raises(InputError, match=r"input 'K_F' must be symmetric and I \+ K must be "
                                         r"positive definite \(not symmetric"):
        fn(**values)


def test_probe_not_converged_keeps_the_outputs(probe_module, monkeypatch):
    """converged = 0 (x >= 1) -> NOT_CONVERGED (+1) with the outputs kept: in C (the batch
    entry point, per element; its return is the largest code where none is negative), on the
    compiled single-call path (which must not fall back to the Python path), on the Python
    (ctypes) path and in .batch, each with the status visible in last_status and
    last_batch_status."""
    fn, lib = probe(probe_module)
    xs = (0.5, 2.0, 1.0)
    samples = [probe_inputs(x=x, K_F=-0.5 * np.eye(2)) for x in xs]
    expected = [contract_probe.expected_y(x, K_P, -0.5 * np.eye(2)) for x in xs]
    status, out = c_batch(contract_probe.TASK, fn, samples, lib)
    assert status.tolist() == [CODE["OK"], CODE["NOT_CONVERGED"], CODE["NOT_CONVERGED"]]
    y = fn.outputs[0]
    for k in range(3):
        assert np.allclose(out[k, y.offset : y.offset + y.size], expected[k], rtol=1e-14)
    assert out[:, -1].tolist() == [1.0, 0.0, 0.0]

    compiled = isinstance(fn, (_fast_base() or ()))
    if compiled:
        def no_fallback(**inputs):
            raise AssertionError("a degraded status fell back to the Python path")
        monkeypatch.setattr(fn, "_call", no_fallback)
    paths = [fn] + ([type(fn)._call.__get__(fn)] if compiled else [fn._call])
    for call in paths:
        for values, want, x in zip(samples, expected, xs, strict=True):
            fn.last_status = 99
            result = call(**values)
            assert fn.last_status == (CODE["OK"] if x < 1 else CODE["NOT_CONVERGED"])
            assert np.allclose(result["y"], want, rtol=1e-14)
            assert result["converged"].tolist() == [1.0 if x < 1 else 0.0]
    monkeypatch.undo()

    stacked = {name: np.stack([v[name] for v in samples]) for name in samples[0]}
    outs = fn.batch(**stacked)
    assert fn.last_batch_status.tolist() == status.tolist()
    assert fn.last_status == CODE["NOT_CONVERGED"]
    assert np.allclose(outs["y"], np.array(expected), rtol=1e-14)
    outs = fn.batch(**{name: v[:1] for name, v in stacked.items()})
    assert fn.last_status == CODE["OK"] and fn.last_batch_status.tolist() == [CODE["OK"]]


def test_probe_refusal_takes_precedence_over_not_converged(probe_module):
    """x = 1e200 overflows y (x^2) while converged = 0: NONFINITE_OUTPUT with every output
    zero, not NOT_CONVERGED; in a batch with a degraded element the refusal is the batch's
    code, .batch raises naming the element and last_batch_status shows every element's."""
    fn, lib = probe(probe_module)
    overflow = probe_inputs(x=1e200)
    status, out = c_batch(contract_probe.TASK, fn, [overflow], lib)
    assert_refused(status, out, "NONFINITE_OUTPUT")
    with pytest.raises(StatusError) as err:
        fn(**overflow)
    assert err.value.status == CODE["NONFINITE_OUTPUT"] == fn.last_status
    samples = [probe_inputs(x=2.0), probe_inputs(x=0.5), probe_inputs(K_P=-K_P)]
    status, _ = c_batch(contract_probe.TASK, fn, samples, lib)  # asserts the batch's return
    stacked = {name: np.stack([v[name] for v in samples]) for name in samples[0]}
    with pytest.raises(StatusError, match=r"\(batch element 2\): status -6"):
        fn.batch(**stacked)
    assert fn.last_status == CODE["INVALID_INPUT"]
    assert fn.last_batch_status.tolist() == [CODE["NOT_CONVERGED"], CODE["OK"],
                                             CODE["INVALID_INPUT"]] == status.tolist()


# Every status of the contract and the test that reaches it ("unreachable": asserted so).
REACHED_BY = {
    "OK": "test_valid_inputs_are_accepted",
    "NULL_POINTER": "test_null_pointers_are_refused",
    "NONFINITE_INPUT": "test_nonfinite_input_is_refused_and_named",
    "NONFINITE_OUTPUT": "test_overflowing_input_gives_nonfinite_output",
    "EVAL_FAILED": "test_eval_failed_is_unreachable_casadi_kernels_always_return_zero",
    "SINGULAR": "test_singular_factorisation_is_refused",
    "INVALID_INPUT": "test_asymmetric_input_is_refused_and_named",
    "NOT_CONVERGED": "test_probe_not_converged_keeps_the_outputs",
    "NEAR_SINGULAR": "test_near_singular_is_degraded_with_outputs_kept",
    "SATURATED": "test_saturated_torque_is_clipped_with_the_law_kept",
    "OFF_MODEL": "test_contract_checks::test_degraded_codes_keep_the_outputs",
    "MARGIN_NOT_REACHED": "test_contract_checks::test_degraded_codes_keep_the_outputs",
}


def test_every_status_of_the_contract_has_its_test():
    """A status added to the contract without a test here (or in the module named) fails."""
    import importlib

    assert set(REACHED_BY) == set(CODE)
    for test in REACHED_BY.values():
        module, _, name = test.rpartition("::")
        where = vars(importlib.import_module(module)) if module else globals()
        assert callable(where[name]), test
