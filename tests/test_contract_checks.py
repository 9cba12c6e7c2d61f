"""The contract checks added for issue 13's preconditions, on the generated C and the Python
runtime: ``nonnegative``, ``range`` and ``psd`` inputs, ``condition`` (refusal), ``residual``
(OFF_MODEL) and ``margin`` (MARGIN_NOT_REACHED) outputs on the test-only probe
(tests/contract_probe.py, ``checks``); unit (cos, sin) pairs in q on a robot with continuous
joints (jaco_plane); the symmetry test against the matrix's scale; tiny inputs read as 0."""

from __future__ import annotations

import ctypes

import numpy as np
import pytest
from contract_probe import RESIDUAL_TOLERANCE
from test_status import (
    CODE,
    MANIFESTS,
    assert_refused,
    c_batch,
    function,
    library,
    probe,
    unit_pairs,
    valid_inputs,
    workspace_doubles,
)

from hybridgen.runtime import InputError
from hybridgen.runtime.core.contract import DT_RANGE, PSD_TOLERANCE, TINY_INPUT


def checks_inputs(**changes: object) -> dict[str, np.ndarray]:
    values = {"lam": np.array([1.0, 0.0]), "dt": np.array([1e-3]),
              "Phi": np.array([[2.0, 1.0], [1.0, 0.5]]),  # PSD, singular
              "c": np.array([1.0]), "r": np.array([0.0]), "m": np.array([0.0])}
    values.update({k: np.array(v, dtype=float) for k, v in changes.items()})
    return values


def expected(values: dict[str, np.ndarray]) -> np.ndarray:
    return values["dt"][0] * values["Phi"] @ values["lam"] + np.r_[values["c"], values["r"]]


def run(probe_module, values):
    fn = probe_module["checks"]
    _, lib = probe(probe_module)
    status, out = c_batch("contract_probe", fn, [values], lib)
    return fn, int(status[0]), out[0]


def test_the_probe_declares_each_check(probe_module):
    spec = probe_module.manifest["functions"]["checks"]
    checks = {p["name"]: p["checks"] for p in spec["inputs"] + spec["outputs"]}
    assert checks == {"lam": ["nonnegative"], "dt": ["range"], "Phi": ["psd"], "c": [],
                      "r": [], "m": [], "y": [], "condition": ["condition"],
                      "residual": ["residual"], "margin": ["margin"]}
    dt = next(p for p in spec["inputs"] if p["name"] == "dt")
    assert dt["bounds"] == list(DT_RANGE)
    residual = next(p for p in spec["outputs"] if p["name"] == "residual")
    assert residual["tolerance"] == RESIDUAL_TOLERANCE


def test_accepted_at_the_edges_of_each_check(probe_module):
    """lam = 0 (nonnegative), dt at both ends of its range, a singular PSD Phi, r at its
    tolerance and m = 0 all pass with status OK and the law's outputs."""
    for values in (checks_inputs(), checks_inputs(dt=[DT_RANGE[0]]),
                   checks_inputs(dt=[DT_RANGE[1]], lam=[0.0, 0.0]),
                   checks_inputs(Phi=np.zeros((2, 2))), checks_inputs(r=[RESIDUAL_TOLERANCE])):
        fn, status, out = run(probe_module, values)
        assert status == CODE["OK"], (values, status)
        result = fn(**values)
        assert fn.last_status == CODE["OK"]
        assert np.allclose(result["y"], expected(values), rtol=1e-15, atol=0)


REFUSED = {
    "lam negative": ({"lam": [1.0, -1e-9]}, r"input 'lam' must be nonnegative"),
    "dt zero": ({"dt": [0.0]}, r"input 'dt' must be within \[1e-06, 0.1\]"),
    "dt 1000 s": ({"dt": [1000.0]}, r"input 'dt' must be within"),
    "dt just below": ({"dt": [DT_RANGE[0] * (1 - 1e-12)]}, r"input 'dt' must be within"),
    "Phi indefinite": ({"Phi": [[1.0, 0.0], [0.0, -1e-3]]},
                       r"input 'Phi' must be symmetric positive semi-definite"),
    "Phi negative": ({"Phi": -np.eye(2)}, r"input 'Phi' must be symmetric positive semi"),
    "Phi asymmetric": ({"Phi": [[1.0, 0.1], [0.0, 1.0]]}, r"input 'Phi' must be symmetric "
                                                          r"positive semi-definite \(not"),
    "condition zero": ({"c": [0.0]}, r"condition output condition = 0 is not > 0"),
    "condition negative": ({"c": [-5.0]}, r"condition output condition = -5 is not > 0"),
}


@pytest.mark.parametrize("case", sorted(REFUSED))
def test_refused_with_every_output_zero_and_named(probe_module, case):
    """Each violated input check, and a condition output <= 0: INVALID_INPUT, every output
    zero (C), an InputError naming the input or the condition (Python, both call paths); a
    refusal takes precedence over the degraded residual and margin."""
    change, reason = REFUSED[case]
    values = checks_inputs(**change, r=[10.0], m=[-1.0])
    fn, status, out = run(probe_module, values)
    assert status == CODE["INVALID_INPUT"]
    assert not out.any()
    for call in (fn, fn._call):
        with pytest.raises(InputError, match=reason):
            call(**values)
        assert fn.last_status == CODE["INVALID_INPUT"]


def test_psd_tolerance_is_relative_to_the_scale(probe_module):
    """An eigenvalue of -1e-3 PSD_TOLERANCE times the scale is rounding (accepted); -1e3 times
    it is not (refused), at scales 1 and 1e6."""
    for scale in (1.0, 1e6):
        Q = np.array([[np.cos(0.3), -np.sin(0.3)], [np.sin(0.3), np.cos(0.3)]])
        for eig, ok in ((-1e-3 * PSD_TOLERANCE, True), (-1e3 * PSD_TOLERANCE, False)):
            Phi = scale * (Q * np.array([1.0, eig])) @ Q.T
            Phi = (Phi + Phi.T) / 2
            _, status, _ = run(probe_module, checks_inputs(Phi=Phi))
            assert (status == CODE["OK"]) == ok, (scale, eig, status)


@pytest.mark.parametrize(("r", "m", "label"), [
    (RESIDUAL_TOLERANCE * 1.01, 0.0, "OFF_MODEL"),
    (0.0, -1e-12, "MARGIN_NOT_REACHED"),
    (10.0, -1.0, "MARGIN_NOT_REACHED"),  # both: the largest code wins
])
def test_degraded_codes_keep_the_outputs(probe_module, r, m, label):
    values = checks_inputs(r=[r], m=[m])
    fn, status, out = run(probe_module, values)
    assert status == CODE[label] > 0
    result = fn(**values)
    assert fn.last_status == CODE[label]
    assert np.allclose(result["y"], expected(values), rtol=1e-15, atol=0)
    assert result["residual"][0] == r and result["margin"][0] == m


def test_tiny_inputs_are_read_as_zero(probe_module):
    """Entries below TINY_INPUT (subnormals included) give exactly the outputs of zeros; a
    tiny but nonzero negative lam is 0, hence nonnegative; the caller's input is untouched."""
    for tiny in (1e-310, -1e-310, 0.5 * TINY_INPUT, -0.9 * TINY_INPUT):
        values = checks_inputs(lam=[1.0, tiny], r=[tiny], Phi=[[2.0, tiny], [tiny, 0.5]])
        zeros = checks_inputs(lam=[1.0, 0.0], r=[0.0], Phi=[[2.0, 0.0], [0.0, 0.5]])
        fn, status, out = run(probe_module, values)
        _, status0, out0 = run(probe_module, zeros)
        assert status == status0 == CODE["OK"]
        assert np.array_equal(out, out0)
        kept = values["lam"].copy()
        assert np.array_equal(fn(**values)["y"], fn(**zeros)["y"])
        assert np.array_equal(values["lam"], kept)
    # at the threshold itself the value is kept
    values = checks_inputs(r=[TINY_INPUT])
    assert probe_module["checks"](**values)["residual"][0] == TINY_INPUT


def test_unit_pairs_in_q_are_required_on_a_robot_with_continuous_joints():
    """jaco_plane (continuous joints, (cos, sin) pairs in q): a pair of norm 1.5 or 0 is
    INVALID_INPUT with every output zero and tau_safe zero (no valid q), named in Python;
    the pair off by half the tolerance passes."""
    fn = function("jaco_plane", "dynamics")
    base = valid_inputs(fn)[0]
    pair = next(j["idx_q"] for j in MANIFESTS["jaco_plane"]["robot"]["joints"]
                if j["kind"] == "continuous")
    for factor in (1.5, 0.0, 1 + 1e-5):
        bad = dict(base, q=base["q"].copy())
        bad["q"][pair : pair + 2] *= factor
        status, out = c_batch("jaco_plane", fn, [bad], library("jaco_plane"))
        assert_refused(status, out, "INVALID_INPUT")
        with pytest.raises(InputError, match=rf"input 'q' holds the \(cos, sin\) pair "
                                             rf"q\[{pair}:{pair + 2}\]"):
            fn(**bad)
    ok = dict(base, q=base["q"].copy())
    ok["q"][pair : pair + 2] *= np.sqrt(1 + 0.5e-6)  # |c^2 + s^2 - 1| = 0.5e-6
    status, _ = c_batch("jaco_plane", fn, [ok], library("jaco_plane"))
    assert status[0] == CODE["OK"]
    torque = function("jaco_plane", "decoupled_control")
    bad = dict(valid_inputs(torque)[0])
    bad["q"] = bad["q"].copy()
    bad["q"][pair : pair + 2] *= 2.0
    with pytest.raises(InputError) as err:
        torque(**bad)
    assert torque.last_status == CODE["INVALID_INPUT"]
    assert not err.value.kept["tau_safe"].any()  # no valid q: the safe torque is zero too
    assert np.allclose(unit_pairs("jaco_plane", bad["q"])[pair : pair + 2],
                       base["q"][pair : pair + 2] / np.linalg.norm(base["q"][pair : pair + 2]))


def test_symmetry_is_judged_against_the_matrix_scale():
    """R I R^T computed in floating point (asymmetric in the last bits) is accepted although
    a relative test per entry pair refused it for a near-zero off-diagonal entry; an
    asymmetric matrix with entries near the largest double is refused (no overflow)."""
    fn = function("panda_rod", "force_loop")
    assert "symmetric" in next(p for p in fn.inputs if p.name == "Lambda_0o").checks
    base = valid_inputs(fn)[0]
    rng = np.random.default_rng(3)
    accepted = 0
    for _ in range(50):
        R, _ = np.linalg.qr(rng.standard_normal((6, 6)))
        I = np.diag(rng.uniform(0.01, 2.0, 6))
        L = R @ I @ R.T
        gap = np.abs(L - L.T).max()
        assert gap < 1e-14
        status, _ = c_batch("panda_rod", fn, [dict(base, Lambda_0o=L)], library("panda_rod"))
        accepted += status[0] >= 0
    assert accepted == 50
    huge = 1e300 * np.eye(6)
    huge[0, 1], huge[1, 0] = 9e307, -9e307
    status, _ = c_batch("panda_rod", fn, [dict(base, Lambda_0o=huge)], library("panda_rod"))
    assert status[0] == CODE["INVALID_INPUT"]


SCANNED = [("panda_rod", "tick_000"), ("panda_rod", "tick_000_special"),
           ("panda_rod", "decoupled_control"), ("panda", "dynamics")]


def flat_batch(task: str, fn, flat_in: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """c_batch on rows already in the ``_in`` struct's layout (one row per call)."""
    lib = library(task)
    flat_in = np.ascontiguousarray(flat_in, dtype=float)
    flat_out = np.full((len(flat_in), sum(p.size for p in fn.outputs)), 7.0)
    status = np.full(len(flat_in), 99, dtype=np.intc)
    batch = getattr(lib, str(fn.spec["c_function"]) + "_batch")
    batch.argtypes = [ctypes.c_long] + [ctypes.c_void_p] * 4
    batch.restype = ctypes.c_int
    work = np.zeros(workspace_doubles(task, fn, lib))
    batch(len(flat_in), flat_in.ctypes.data, flat_out.ctypes.data, work.ctypes.data,
          status.ctypes.data)
    return status, flat_out


def flat_sample(fn, values: dict[str, np.ndarray]) -> np.ndarray:
    row = np.zeros(sum(p.size for p in fn.inputs))
    for port in fn.inputs:
        row[port.offset : port.offset + port.size] = port.to_flat(np.asarray(values[port.name]))
    return row


@pytest.mark.parametrize(("task", "fn_name"), SCANNED)
def test_one_pass_scan_sees_every_entry_of_the_inputs(task, fn_name):
    """The wrapper reads the whole ``_in`` struct in one pass (docs/performance.md, "The
    wrapper's checks"): NaN, +Inf, -Inf at each of its entries (the unrolled steps and the
    remainder alike) -> NONFINITE_INPUT with every output zero but tau_safe; a subnormal, or a
    value just below TINY_INPUT, at each entry is read as 0 (status and outputs bit-equal to the
    row with that entry 0); TINY_INPUT itself, -0.0 and the largest double are finite inputs,
    never NONFINITE_INPUT (what the kernel makes of the largest double is the output check's;
    that TINY_INPUT is kept as it is: test_tiny_inputs_are_read_as_zero)."""
    fn = function(task, fn_name)
    base = flat_sample(fn, valid_inputs(fn)[0])
    n = base.size
    rows = np.repeat(base[None, :], 3 * n, axis=0)
    for k in range(n):
        rows[3 * k : 3 * k + 3, k] = (np.nan, np.inf, -np.inf)
    status, out = flat_batch(task, fn, rows)
    assert (status == CODE["NONFINITE_INPUT"]).all(), np.flatnonzero(status != -2)
    safe = [p for p in fn.outputs if p.safe]
    for port in safe:
        out[:, port.offset : port.offset + port.size] = 0
    assert not out.any()
    for tiny in (5e-324, -1e-310, -0.9 * TINY_INPUT):
        rows = np.repeat(base[None, :], n, axis=0)
        zeros = rows.copy()
        for k in range(n):
            rows[k, k], zeros[k, k] = tiny, 0.0
        status, out = flat_batch(task, fn, rows)
        status0, out0 = flat_batch(task, fn, zeros)
        assert np.array_equal(status, status0) and (status0 >= 0).any()
        assert np.array_equal(out, out0)
    edge = np.repeat(base[None, :], 3 * n, axis=0)  # finite: never NONFINITE_INPUT
    for k in range(n):
        edge[3 * k : 3 * k + 3, k] = (TINY_INPUT, -0.0, np.finfo(float).max)
    status, out = flat_batch(task, fn, edge)
    assert (status != CODE["NONFINITE_INPUT"]).all()
    zeros = edge[1::3].copy()
    zeros[zeros == 0] = 0.0  # -0.0 as +0.0: the same call
    status0, out0 = flat_batch(task, fn, zeros)
    assert np.array_equal(status[1::3], status0) and np.array_equal(out[1::3], out0)


@pytest.mark.parametrize(("task", "fn_name"), [s for s in SCANNED if s[1] != "dynamics"])
def test_each_symmetric_and_psd_refusal_still_triggers(task, fn_name):
    """Every off-diagonal pair of each "symmetric" input, broken by 1e-6 of the matrix's scale
    on either side -> INVALID_INPUT; broken by 1e-12 -> accepted. A "psd" input with one
    negative eigenvalue (-1e-6 of its scale, along each axis and a random direction) ->
    INVALID_INPUT; the same with +1e-6 accepted. Where the task folds every such input
    (tick_000_special), the test asserts there is none."""
    fn = function(task, fn_name)
    values = valid_inputs(fn)[0]
    sym = [p for p in fn.inputs if "symmetric" in p.checks]
    psd = [p for p in fn.inputs if "psd" in p.checks]
    if fn_name == "tick_000_special":
        assert not sym and not psd  # A, B, Lambda_0o and Phi_e are folded: checked at codegen
        return
    assert sym and psd
    refused, accepted = [], []
    for port in sym:
        A = np.asarray(values[port.name], float)
        scale = np.abs(A).max()
        for i in range(A.shape[0]):
            for j in range(A.shape[0]):
                if i != j:
                    for gap, target in ((1e-6, refused), (1e-12, accepted)):
                        B = A.copy()
                        B[i, j] += gap * scale
                        target.append(dict(values, **{port.name: B}))
    rng = np.random.default_rng(7)
    for port in psd:
        n = port.shape[0]
        R, _ = np.linalg.qr(rng.standard_normal((n, n)))
        for rotation in (np.eye(n), R):
            for axis in range(n):
                lam = rng.uniform(0.5, 2.0, n)
                for sign, target in ((-1.0, refused), (1.0, accepted)):
                    lam[axis] = sign * 1e-6 * lam.max()
                    P = rotation @ np.diag(lam) @ rotation.T
                    target.append(dict(values, **{port.name: (P + P.T) / 2}))
    status, out = c_batch(task, fn, refused)
    assert_refused(status, out, "INVALID_INPUT", fn, refused)
    status, _ = c_batch(task, fn, accepted)
    assert (status >= 0).all(), status
