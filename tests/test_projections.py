"""Paper 000 Sec. 4 on the generated C: Eqs. (3)-(12), ranges, null spaces, duality and the
invariance of projected quantities under changes of reciprocal coordinates, for r = 1..5."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from hybridgen.runtime import InputError, StatusError

from conftest import record_error
from reference import (
    RECIPROCAL_CHANGES,
    null_space,
    random_contact,
    random_spd,
    reciprocal_change,
    rel_err,
)

RANKS = [1, 2, 3, 4, 5]
DRAWS = 60
EYE = np.eye(6)


def _projections(module, N, T, A, B):
    out = module["projections"](N=N, T=T, A=A, B=B)
    return out["Omega_f"], out["Omega_f_bar"], out["Omega_m"], out["Omega_m_bar"]


def _scale(*mats: np.ndarray) -> float:
    return max(1.0, *(float(np.linalg.norm(m)) for m in mats))


@pytest.mark.parametrize("r", RANKS)
def test_projection_identities(r, rank_modules):
    _, module = rank_modules[r]
    rng = np.random.default_rng(100 + r)
    worst = 0.0
    for _ in range(DRAWS):
        N, T = random_contact(rng, r)
        A1, A2, B1, B2 = (random_spd(rng) for _ in range(4))
        Of1, Ofb1, Om1, Omb1 = _projections(module, N, T, A1, B1)
        Of2, Ofb2, Om2, Omb2 = _projections(module, N, T, A2, B2)
        s = _scale(Of1, Of2, Om1, Om2, Ofb1, Omb1)
        checks = [
            Of1 + Ofb1 - EYE, Om1 + Omb1 - EYE,                      # (3), (4)
            Of1 @ Of2 - Of2, Ofb1 @ Of2, Om1 @ Om2 - Om2, Omb1 @ Om2,  # (9)-(12)
            Of1 @ Of1 - Of1, Ofb1 @ Ofb1 - Ofb1, Om1 @ Om1 - Om1, Omb1 @ Omb1 - Omb1,
            Of1 @ N - N, Of1 @ A1 @ T, Ofb1 @ N, Ofb1 @ A1 @ T - A1 @ T,  # ranges / nulls
            Om1 @ T - T, Om1 @ B1 @ N, Omb1 @ T, Omb1 @ B1 @ N - B1 @ N,
            # duality: Omega_m(B)^T = Omega_f_bar(B^-1), so theta^T Omega_f(A) f = 0 on T
            Om1.T - _projections(module, N, T, np.linalg.inv(B1), B1)[1],
        ]
        worst = max(worst, max(float(np.abs(c).max()) for c in checks) / s)
        assert np.linalg.matrix_rank(Of1, tol=1e-8) == r
        assert np.linalg.matrix_rank(Om1, tol=1e-8) == 6 - r
    record_error(f"ur5 r={r}", "projection identities", worst, DRAWS)
    assert worst < 1e-10


@pytest.mark.parametrize("r", RANKS)
def test_general_forms_3_and_4(r, rank_modules):
    """(3), (4) with N' = A T, T' = B N reproduce (6), (8); with any other complements they are
    still projections with the stated ranges and null spaces."""
    _, module = rank_modules[r]
    rng = np.random.default_rng(200 + r)
    worst = 0.0
    for _ in range(DRAWS):
        N, T = random_contact(rng, r)
        A, B = random_spd(rng), random_spd(rng)
        _, Ofb, _, Omb = _projections(module, N, T, A, B)
        g = module["projections_general"](N=N, T=T, N_prime=A @ T, T_prime=B @ N)
        worst = max(worst, rel_err(g["Omega_f_bar_general"], Ofb),
                    rel_err(g["Omega_m_bar_general"], Omb))
        # any other complements: the Euclidean complement of range N (resp. T) plus a random
        # component inside it, which leaves T^T N' (N^T T') well conditioned
        Np = null_space(N) + N @ rng.standard_normal((r, 6 - r))
        Tp = null_space(T) + T @ rng.standard_normal((6 - r, r))
        g = module["projections_general"](N=N, T=T, N_prime=Np, T_prime=Tp)
        P, Q = g["Omega_f_bar_general"], g["Omega_m_bar_general"]
        s = _scale(P, Q)
        for c in (P @ P - P, P @ N, P @ Np - Np, Q @ Q - Q, Q @ T, Q @ Tp - Tp):
            worst = max(worst, float(np.abs(c).max()) / s)
    record_error(f"ur5 r={r}", "general forms (3), (4)", worst, 2 * DRAWS)
    assert worst < 1e-10


@pytest.mark.parametrize("kind", RECIPROCAL_CHANGES)
@pytest.mark.parametrize("r", RANKS)
def test_projected_quantities_are_invariant(r, kind, rank_modules):
    """Changing reciprocal coordinates (X_f = X_m^-T) changes the matrices but not the
    projected force or motion: Omega(new) X x = X Omega(old) x."""
    _, module = rank_modules[r]
    rng = np.random.default_rng(300 + r)
    worst = 0.0
    for _ in range(DRAWS):
        N, T = random_contact(rng, r)
        A, B = random_spd(rng), random_spd(rng)
        f, v = rng.standard_normal(6), rng.standard_normal(6)
        Xm = reciprocal_change(rng, kind)
        Xf = np.linalg.inv(Xm).T
        Of, Ofb, Om, Omb = _projections(module, N, T, A, B)
        new = _projections(module, Xf @ N, Xm @ T, Xf @ A @ np.linalg.inv(Xm),
                           Xm @ B @ np.linalg.inv(Xf))
        for P_old, P_new, X, x in ((Of, new[0], Xf, f), (Ofb, new[1], Xf, f),
                                   (Om, new[2], Xm, v), (Omb, new[3], Xm, v)):
            worst = max(worst, rel_err(np.linalg.solve(X, P_new @ (X @ x)), P_old @ x))
    record_error(f"ur5 r={r}", f"invariance: {kind}", worst, DRAWS)
    assert worst < 1e-10


@pytest.mark.parametrize("r", RANKS)
def test_generated_complement(r, rank_modules):
    _, module = rank_modules[r]
    rng = np.random.default_rng(400 + r)
    for _ in range(DRAWS):
        N, _ = random_contact(rng, r)
        T = module["complement"](N=N)["T"].reshape(6, 6 - r)
        assert np.abs(N.T @ T).max() < 1e-13 * np.linalg.norm(N)
        assert np.abs(T.T @ T - np.eye(6 - r)).max() < 1e-13
        assert np.linalg.matrix_rank(np.hstack([T, null_space(N)]), tol=1e-9) == 6 - r


def test_singular_inputs_give_status_singular_and_zero_outputs(rank_modules):
    _, module = rank_modules[2]
    rng = np.random.default_rng(5)
    N, T = random_contact(rng, 2)
    A = random_spd(rng)
    singular = np.diag([1.0, 1.0, 1.0, 1.0, 1.0, 0.0])
    for kwargs in ({"A": singular, "B": A}, {"A": A, "B": -A},
                   {"N": np.column_stack([N[:, 0], N[:, 0]]), "A": A, "B": A}):
        args = {"N": N, "T": T, **kwargs}
        with pytest.raises(StatusError) as err:
            module["projections"](**args)
        assert err.value.status == -5 and "SINGULAR" in str(err.value)


def test_asymmetric_metric_is_refused_naming_the_input(rank_modules):
    """A and B must be symmetric: the C wrapper returns STATUS_INVALID_INPUT (zero outputs),
    the runtime names the input; a batch reports the status of the element."""
    _, module = rank_modules[2]
    rng = np.random.default_rng(6)
    N, T = random_contact(rng, 2)
    A = random_spd(rng)
    skewed = A.copy()
    skewed[0, 1] += 1e-3
    with pytest.raises(InputError, match="input 'A' must be symmetric"):
        module["projections"](N=N, T=T, A=skewed, B=A)
    with pytest.raises(StatusError) as err:
        module["projections"].batch(N=N[None], T=T[None], A=A[None], B=skewed[None])
    assert err.value.status == -6 and "INVALID_INPUT" in str(err.value)
    module["projections"](N=N, T=T, A=A + 1e-12 * np.eye(6), B=A)  # symmetric: accepted


_ENTRIES = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)


@settings(max_examples=60, deadline=None)
@given(r=st.integers(1, 5), N=arrays(np.float64, (6, 5), elements=_ENTRIES),
       X=arrays(np.float64, (2, 6, 6), elements=_ENTRIES))
def test_projection_properties_hypothesis(rank_modules, r, N, X):
    """The same identities on inputs hypothesis chooses (and shrinks on failure): any N of
    condition <= 1e3 and A = X0 X0^T + 0.1, B = X1 X1^T + 0.1 (condition <= ~400). (An N of
    size ~1e-200, whose Gram matrix underflows, gives STATUS_SINGULAR, as hypothesis found.)"""
    N = N[:, :r]
    s = np.linalg.svd(N, compute_uv=False)
    assume(s[0] > 1e-6 and s[-1] > 1e-3 * s[0])
    T = null_space(N)
    A, B = X[0] @ X[0].T + 0.1 * EYE, X[1] @ X[1].T + 0.1 * EYE
    Of, Ofb, Om, Omb = _projections(rank_modules[r][1], N, T, A, B)
    scale = _scale(Of, Ofb, Om, Omb) * _scale(N, A @ T, B @ N)
    for c in (Of + Ofb - EYE, Om + Omb - EYE, Of @ Of - Of, Om @ Om - Om, Of @ N - N,
              Of @ A @ T, Om @ T - T, Om @ B @ N):
        assert np.abs(c).max() < 1e-9 * scale
