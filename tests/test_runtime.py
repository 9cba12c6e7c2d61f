"""hybridgen.runtime: compiled C vs CasADi's evaluator vs Pinocchio; batches; input errors."""

from __future__ import annotations

import ctypes
import weakref
from pathlib import Path

import numpy as np
import pytest

from hybridgen.derive.schemes import DERIVATIONS
from hybridgen.runtime import InputError, StatusError, load

from conftest import record_error
from reference import pinocchio_reference, random_states, rel_err

ROOT = Path(__file__).resolve().parents[1]
TASKS = ["panda", "ur5", "double_pendulum"]
N_STATES = 500


@pytest.mark.parametrize("name", TASKS)
def test_compiled_c_matches_casadi_and_pinocchio(name, modules, tasks):
    robot = tasks[name].robot
    Q, V, A = random_states(robot, N_STATES, seed=11)
    for fn_name in tasks[name].functions:
        fn = DERIVATIONS[fn_name].build(tasks[name]).fn
        c_fn = modules[name].functions[fn_name]  # C vs CasADi: not a reference, not counted
        args = {"q": Q, "q_dot": V, "q_ddot": A}
        inputs = {p: args[p] for p in fn.name_in()}
        batch = c_fn.batch(**inputs)
        worst_casadi = 0.0
        for k in range(N_STATES):
            ref = fn.call({p: v[k] for p, v in inputs.items()})
            single = c_fn(**{p: v[k] for p, v in inputs.items()})
            for out in fn.name_out():
                ours = np.asarray(ref[out]).reshape(single[out].shape, order="F")
                worst_casadi = max(worst_casadi, rel_err(single[out], ours))
                assert np.array_equal(single[out], batch[out][k])
        record_error(name, f"C vs CasADi: {fn_name}", worst_casadi, N_STATES)
        assert worst_casadi <= 1e-13
    worst: dict[str, float] = {}
    module = modules[name]
    for k in range(N_STATES):
        out = module["dynamics"](q=Q[k], q_dot=V[k])
        out.update(module["inverse_dynamics"](q=Q[k], q_dot=V[k], q_ddot=A[k]))
        out.update(module["regressor"](q=Q[k], q_dot=V[k], q_ddot=A[k]))
        ref = pinocchio_reference(robot, Q[k], V[k], A[k])
        for key in out:
            worst[key] = max(worst.get(key, 0.0), rel_err(out[key], ref[key]))
    for key, err in worst.items():
        record_error(name, f"C vs Pinocchio: {key}", err, N_STATES)
        assert err <= 1e-10, key


def test_output_shapes_follow_the_manifest(modules):
    out = modules["panda"]["dynamics"](q=np.zeros(7), q_dot=np.zeros(7))
    assert {k: v.shape for k, v in out.items()} == {
        "M": (7, 7), "h": (7,), "g": (7,), "oMf": (4, 4), "J": (6, 7), "J_dot_q_dot": (6,)}
    batch = modules["panda"]["dynamics"].batch(q=np.zeros((3, 7)), q_dot=np.zeros((3, 7)))
    assert batch["J"].shape == (3, 6, 7) and batch["h"].shape == (3, 7)


def test_column_matrix_is_accepted_for_a_vector_port(modules):
    """An n x 1 array (as numpy slicing of a 6 x 1 N gives) holds the same numbers as the
    n-vector the port expects."""
    fn = modules["panda"]["dynamics"]
    q = np.linspace(-1, 1, 7)
    assert np.array_equal(fn(q=q[:, None], q_dot=q)["M"], fn(q=q, q_dot=q)["M"])


def test_outputs_are_copies(modules):
    fn = modules["ur5"]["dynamics"]
    first = fn(q=np.zeros(6), q_dot=np.zeros(6))["M"]
    kept = first.copy()
    fn(q=np.ones(6), q_dot=np.ones(6))
    assert np.array_equal(first, kept)


def test_compiled_call_path_is_used_and_equals_the_python_path(modules):
    """runtime/_fastcall.c and the Python steps it replaces give identical outputs, also for
    strided and transposed (non-contiguous) inputs and for matrix inputs."""
    from hybridgen.runtime.core import fastcall

    assert fastcall.extension() is not None, "the compiled call path did not build"
    assert "__call__" not in vars(type(modules["panda"]["dynamics"]))  # the C slot is used
    rng = np.random.default_rng(3)
    cases = [(modules["panda"]["dynamics"], {"q": rng.standard_normal((7, 2))[:, 0],
                                             "q_dot": rng.standard_normal(14)[::2]})]
    rod = load(ROOT / "generated" / "panda_rod")["projections"]
    A, B = rng.standard_normal((2, 6, 6))
    N = rng.standard_normal((2, 6)).T
    T = np.linalg.svd(N.T)[2][2:].T  # N^T T = 0, the projections' precondition
    cases.append((rod, {"N": N, "T": T[:, ::-1],  # a strided view
                        "A": A @ A.T + np.eye(6), "B": np.asfortranarray(B @ B.T + np.eye(6))}))
    for fn, inputs in cases:
        fast, slow = fn(**inputs), fn._call(**inputs)
        assert fast.keys() == slow.keys()
        for name in fast:
            assert fast[name].shape == slow[name].shape and fast[name].flags.f_contiguous
            assert np.array_equal(fast[name], slow[name]), name


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize(
    ("inputs", "message"),
    [
        ({"q": np.zeros(6), "q_dot": np.zeros(7)}, "input 'q' must have shape (7,), got (6,)"),
        ({"q": np.zeros((1, 7)), "q_dot": np.zeros(7)}, "got (1, 7)"),
        ({"q": np.zeros(7)}, "missing ['q_dot']"),
        ({"q": np.zeros(7), "q_dot": np.zeros(7), "q_ddot": np.zeros(7)}, "unexpected ['q_ddot']"),
        ({"q": np.zeros(7, dtype=complex), "q_dot": np.zeros(7)}, "got dtype complex128"),
        ({"q": ["a"] * 7, "q_dot": np.zeros(7)}, "must hold real numbers"),
        ({"q": np.zeros(7), "q_dot": np.r_[np.zeros(6), np.inf]},
         "'q_dot' is not finite at index [6]"),
    ],
)
def test_bad_inputs_raise_naming_the_input(modules, inputs, message, compiled):
    fn = modules["panda"]["dynamics"]
    with pytest.raises(InputError) as err:
        (fn if compiled else fn._call)(**inputs)
    assert message in str(err.value)


def test_batch_errors(modules):
    fn = modules["panda"]["dynamics"]
    with pytest.raises(InputError, match="'q_dot' has 4 rows, earlier inputs 3"):
        fn.batch(q=np.zeros((3, 7)), q_dot=np.zeros((4, 7)))
    with pytest.raises(InputError, match=r"shape \('K', 7\)"):
        fn.batch(q=np.zeros(7), q_dot=np.zeros(7))
    Q = np.zeros((5, 7))
    Q[3, 2] = np.nan
    with pytest.raises(InputError, match=r"\(batch element 3\): status -2 \(NONFINITE_INPUT\): "
                                         r"input 'q' is not finite at index \[2\]"):
        fn.batch(q=Q, q_dot=np.zeros((5, 7)))
    assert fn.last_batch_status.tolist() == [0, 0, 0, -2, 0] and fn.last_status == -2
    with pytest.raises(InputError, match=r"shape \('K', 7\)"):  # whatever raise_on_error says
        fn.batch(q=np.zeros(7), q_dot=np.zeros(7), raise_on_error=False)


def test_batch_reports_every_element(modules):
    """Every element runs and has its code in last_batch_status; raise_on_error=False returns
    the outputs (refused rows zero, the others as single calls give them), the default raises
    for the first refused element, naming the input where one is at fault (a BatchInputError,
    both an InputError and a StatusError) and the element otherwise; n = 0 is an empty batch."""
    fn = modules["panda"]["inverse_dynamics"]
    rng = np.random.default_rng(3)
    Q, V, A = (rng.uniform(-1, 1, (4, 7)) for _ in range(3))
    V[1, 4] = np.inf
    V[2] = 1e200  # finite, but the q_dot^2 terms overflow: NONFINITE_OUTPUT
    outs = fn.batch(q=Q, q_dot=V, q_ddot=A, raise_on_error=False)
    assert fn.last_batch_status.tolist() == [0, -2, -3, 0] and fn.last_status == -3  # most negative
    assert not outs["tau"][1:3].any()
    for k in (0, 3):
        assert np.array_equal(outs["tau"][k], fn(q=Q[k], q_dot=V[k], q_ddot=A[k])["tau"])
    with pytest.raises(StatusError) as err:
        fn.batch(q=Q, q_dot=V, q_ddot=A)
    assert isinstance(err.value, InputError) and err.value.status == -2
    assert str(err.value) == ("panda.inverse_dynamics (batch element 1): status -2 "
                              "(NONFINITE_INPUT): input 'q_dot' is not finite at index [4]")
    assert fn.last_batch_status.tolist() == [0, -2, -3, 0]
    V[1, 4] = 0.0
    with pytest.raises(StatusError) as err:
        fn.batch(q=Q, q_dot=V, q_ddot=A)
    assert not isinstance(err.value, InputError) and err.value.status == -3
    assert str(err.value) == ("panda.inverse_dynamics (batch element 2): status -3 "
                              "(NONFINITE_OUTPUT)")
    assert fn.last_batch_status.tolist() == [0, 0, -3, 0]
    empty = fn.batch(q=np.zeros((0, 7)), q_dot=np.zeros((0, 7)), q_ddot=np.zeros((0, 7)))
    assert empty["tau"].shape == (0, 7)
    assert fn.last_status == 0 and fn.last_batch_status.shape == (0,)


def test_batch_buffers_are_reused_only_when_no_result_is_alive(modules):
    """A batch of the same K reuses the kept output buffer only once every array returned from
    it is gone: a held result keeps its values (no aliasing), a refused row of a reused buffer
    is zeros again, and a reused buffer's rows equal a fresh batch's."""
    fn = modules["panda"]["dynamics"]
    rng = np.random.default_rng(11)
    Q1, Q2 = rng.uniform(-2, 2, (2, 5, 7))
    V = rng.standard_normal((5, 7))
    first = fn.batch(q=Q1, q_dot=V)
    held = {k: v.copy() for k, v in first.items()}
    second = fn.batch(q=Q2, q_dot=V)  # `first` is alive: a new buffer
    for k, v in held.items():
        assert np.array_equal(first[k], v), k
    assert not np.shares_memory(first["M"], second["M"])
    M2 = second["M"].copy()
    buffer = weakref.ref(second["M"].base)  # without keeping it alive
    del first, second
    Q2[3, 0] = np.nan
    third = fn.batch(q=Q2, q_dot=V, raise_on_error=False)  # only the kept buffer is left
    assert buffer() is not None and third["M"].base is buffer()
    assert fn.last_batch_status.tolist() == [0, 0, 0, -2, 0]
    assert not third["M"][3].any() and np.array_equal(third["M"][[0, 1, 2, 4]], M2[[0, 1, 2, 4]])
    other = fn.batch(q=Q1[:4], q_dot=V[:4])  # another K: a new buffer
    assert not np.shares_memory(other["M"], third["M"])
    assert np.array_equal(other["M"], held["M"][:4])


def _raw_call(module, fn_name, values: np.ndarray):
    """Call the typed C entry point directly, bypassing the Python checks."""
    fn = module[fn_name]
    lib = ctypes.CDLL(str(module.library_path))
    c_eval = getattr(lib, f"{module.name}_{fn_name}_eval")
    c_eval.argtypes = [ctypes.c_void_p] * 3
    out = np.full(sum(p.size for p in fn.outputs), 7.0)
    work = np.zeros(4096)
    status = c_eval(values.ctypes.data, out.ctypes.data, work.ctypes.data)
    return status, out


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_c_refuses_nonfinite_input_with_zero_outputs(modules, bad):
    values = np.zeros(14)
    values[9] = bad
    status, out = _raw_call(modules["panda"], "dynamics", values)
    assert status == -2
    assert np.all(out == 0.0)


def test_c_reports_nonfinite_output(modules):
    """A finite input whose result overflows (q_dot^2 terms at q_dot = 1e200) gives NONFINITE_OUTPUT
    and zero outputs in C, and a StatusError naming the status in Python."""
    values = np.concatenate([np.zeros(7), np.full(7, 1e200), np.zeros(7)])
    status, out = _raw_call(modules["panda"], "inverse_dynamics", values)
    assert status == -3
    assert np.all(out == 0.0)
    with pytest.raises(StatusError) as err:
        modules["panda"]["inverse_dynamics"](q=np.zeros(7), q_dot=np.full(7, 1e200),
                                             q_ddot=np.zeros(7))
    assert "status -3 (NONFINITE_OUTPUT)" in str(err.value) and err.value.status == -3
    with pytest.raises(StatusError, match=r"batch element 1\): status -3"):
        modules["panda"]["inverse_dynamics"].batch(
            q=np.zeros((2, 7)), q_dot=np.array([np.zeros(7), np.full(7, 1e200)]),
            q_ddot=np.zeros((2, 7)))


def test_null_pointers_are_refused(modules):
    lib = ctypes.CDLL(str(modules["ur5"].library_path))
    c_eval = lib.ur5_dynamics_eval
    c_eval.argtypes = [ctypes.c_void_p] * 3
    out = np.full(6 * 6 + 6 + 6 + 16 + 36 + 6, 3.0)
    assert c_eval(None, out.ctypes.data, None) == -1
    assert np.all(out == 0.0)
    assert c_eval(None, None, None) == -1


def test_library_is_cached_by_source_hash(modules, tmp_path, monkeypatch):
    monkeypatch.setenv("HYBRIDGEN_CACHE", str(tmp_path / "cache"))
    first = load(ROOT / "generated/double_pendulum").library_path
    second = load(ROOT / "generated/double_pendulum").library_path
    assert first == second and first.is_file()
    assert len(list((tmp_path / "cache").iterdir())) == 1


def test_unknown_function_and_folder():
    with pytest.raises(FileNotFoundError, match="make codegen"):
        load(ROOT / "tasks")
    module = load(ROOT / "generated/double_pendulum")
    with pytest.raises(KeyError, match="has no function 'euler_pose'"):
        module["euler_pose"]


def test_generated_projections_are_the_oblique_projectors():
    """panda_rod's projections (000 (5)-(8)) against projectors built here by a linear solve:
    Omega_f = X diag(1_r, 0) X^-1 with X = [N, A T] (onto range N along range A T), Omega_m =
    Y diag(1_{6-r}, 0) Y^-1 with Y = [T, B N], the barred ones their complements; 100 random
    contacts (condition <= 30 each) and SPD A, B of condition 1e3: relative 1e-10 (the solves
    lose ~ eps cond(X) <= 1e-11)."""
    from reference import random_contact, random_spd

    fn = load(ROOT / "generated" / "panda_rod")["projections"]
    rng = np.random.default_rng(29)
    r = 2
    worst = 0.0
    for _ in range(100):
        N, T = random_contact(rng, r)
        A, B = random_spd(rng), random_spd(rng)
        out = fn(N=N, T=T, A=A, B=B)
        X, Y = np.hstack([N, A @ T]), np.hstack([T, B @ N])
        Omega_f = X @ np.diag([1.0] * r + [0.0] * (6 - r)) @ np.linalg.inv(X)
        Omega_m = Y @ np.diag([1.0] * (6 - r) + [0.0] * r) @ np.linalg.inv(Y)
        for key, ref in (("Omega_f", Omega_f), ("Omega_f_bar", np.eye(6) - Omega_f),
                         ("Omega_m", Omega_m), ("Omega_m_bar", np.eye(6) - Omega_m)):
            worst = max(worst, rel_err(out[key], ref))
    record_error("panda_rod", "projections vs oblique projectors", worst, 100)
    assert worst < 1e-10, worst
