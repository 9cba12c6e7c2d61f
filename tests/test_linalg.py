"""derive/linalg.py: Cholesky solves and the Householder complement, against numpy."""

from __future__ import annotations

import casadi as cs
import numpy as np
import pytest

from hybridgen.derive.linalg import Cholesky, householder_complement

from reference import random_spd, rel_err


def _evaluate(build, *shapes):
    syms = [cs.SX.sym(f"x{k}", *s) for k, s in enumerate(shapes)]
    outs = build(*syms)
    return cs.Function("f", syms, list(outs))


@pytest.mark.parametrize("n", [1, 2, 6, 7])
def test_cholesky_solve_inverse_and_pivot(n):
    """Solve, inverse and B^T A^-1 B against numpy for SPD A of condition 1e6: relative 1e-9
    (backward-stable Cholesky: forward error ~ eps cond = 2.2e-10, a factor 4.5 left for the
    dimension); the pivot ratio in (0, 1]."""
    f = _evaluate(lambda A, B: (Cholesky(A).solve(B), Cholesky(A).inverse(),
                                Cholesky(A).congruence_inverse(B), Cholesky(A).pivot_ratio),
                  (n, n), (n, 3))
    rng = np.random.default_rng(n)
    for _ in range(20):
        A, B = random_spd(rng, n, cond=1e6), rng.standard_normal((n, 3))
        X, Ainv, G, ratio = (np.array(v) for v in f(A, B))
        assert rel_err(A @ X, B) < 1e-9
        assert rel_err(Ainv, np.linalg.inv(A)) < 1e-9
        assert rel_err(G, B.T @ np.linalg.solve(A, B)) < 1e-9
        assert 0 < ratio.item() <= 1


def test_pivot_ratio_detects_singular_and_stays_finite():
    f = _evaluate(lambda A: (Cholesky(A).inverse(), Cholesky(A).pivot_ratio), (3, 3))
    A = np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 1.0]])  # rank 2
    Ainv, ratio = (np.array(v) for v in f(A))
    assert ratio.item() < 1e-12
    assert np.all(np.isfinite(Ainv))


@pytest.mark.parametrize("m", [1, 2, 3, 4, 5])
def test_householder_complement_is_orthonormal_null_space(m):
    """X^T Q2 = 0 and Q2^T Q2 = 1 to 1e-13 (Householder QR is backward stable: ~6 eps = 1.3e-15
    per entry, a factor 75 left for the accumulation over 6 reflections)."""
    f = _evaluate(lambda X: (householder_complement(X),), (6, m))
    rng = np.random.default_rng(m)
    cases = [rng.standard_normal((6, m)) for _ in range(30)]
    cases.append(np.eye(6)[:, :m])            # pivots exactly 0 below, +1 on the diagonal
    cases.append(-np.eye(6)[:, :m])           # negative pivots: the other reflector sign
    cases.append(np.roll(np.eye(6), 3, axis=0)[:, :m])  # zero leading entries
    for X in cases:
        Q2 = np.array(f(X))
        assert Q2.shape == (6, 6 - m)
        assert np.abs(X.T @ Q2).max() < 1e-13 * np.linalg.norm(X)
        assert np.abs(Q2.T @ Q2 - np.eye(6 - m)).max() < 1e-13


def test_pivot_ratio_sees_an_axis_aligned_singular_direction():
    """diag(1, 1e-20) and a matrix whose singular direction lines up with axis 2: the former
    min_k d_k / A_kk gave 1 (d_k and A_kk shrink together); min_k d_k / max_j A_jj gives the
    ratio of the scales, 1e-20, below the SINGULAR threshold."""
    f = _evaluate(lambda A: (Cholesky(A).pivot_ratio,), (3, 3))
    assert np.array(f(np.diag([1.0, 1e-20, 2.0]))).item() == pytest.approx(5e-21)
    A = np.array([[4.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 1e-18]])
    assert np.array(f(A)).item() == pytest.approx(2.5e-19)


@pytest.mark.parametrize("n", [2, 6, 9])
def test_pivot_ratio_bounds_the_condition_number(n):
    """1 / cond(A) <= ratio for SPD A of condition 1e2 .. 1e14 (every pivot d_k >= lambda_min,
    max_j A_jj <= lambda_max), and the ratio within 1e3 n of 1 / cond on these random matrices
    (ratio <= n min_k d_k / lambda_max, min_k d_k close to lambda_min)."""
    f = _evaluate(lambda A: (Cholesky(A).pivot_ratio,), (n, n))
    rng = np.random.default_rng(n)
    for cond in (1e2, 1e6, 1e10, 1e14):
        for _ in range(10):
            A = random_spd(rng, n, cond=cond)
            ratio = np.array(f(A)).item()
            true = np.linalg.cond(A)
            assert 1 / true * (1 - 1e-6) <= ratio <= 1e3 * n / true
