"""derive/linalg.py: Cholesky solves and the Householder complement, against numpy."""

from __future__ import annotations

import casadi as cs
import numpy as np
import pytest

from hybridgen.derive.linalg import Cholesky, HouseholderQR, householder_complement, orthogonality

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


@pytest.mark.parametrize("n", [1, 2, 4, 6])
def test_householder_qr_solve_and_pivot(n):
    """HouseholderQR of a non-symmetric square X (cond 1e6): X^-1 B against numpy to 1e-8
    relative (forward error ~ eps cond), pivot_ratio = min_k R_kk^2 / max_j |X_j|^2 against
    numpy's R to 1e-9 relative; a rank-deficient X (a repeated column) gives ratio < 1e-28
    and finite outputs."""
    f = _evaluate(lambda X, B: (HouseholderQR(X).solve(B), HouseholderQR(X).pivot_ratio),
                  (n, n), (n, 3))
    rng = np.random.default_rng(40 + n)
    for _ in range(20):
        U, _ = np.linalg.qr(rng.standard_normal((n, n)))
        V, _ = np.linalg.qr(rng.standard_normal((n, n)))
        X = (U * np.geomspace(1.0, 1e-6, n)) @ V.T * rng.uniform(0.5, 5.0)
        B = rng.standard_normal((n, 3))
        Y, ratio = (np.array(v) for v in f(X, B))
        assert rel_err(Y, np.linalg.solve(X, B)) < 1e-8
        R = np.linalg.qr(X, mode="r")
        expected = (np.diag(R) ** 2).min() / (np.linalg.norm(X, axis=0) ** 2).max()
        assert abs(ratio.item() - expected) <= 1e-9 * expected
        if n > 1:
            X[:, 1] = X[:, 0]
            Y, ratio = (np.array(v) for v in f(X, B))
            assert ratio.item() < 1e-28 and np.isfinite(Y).all()


def test_orthogonality_is_the_tolerance_less_the_largest_cosine():
    """orthogonality(X, Y, tol) = tol - max_ij |X_i^T Y_j| / (|X_i| |Y_j|) against numpy
    (1e-15 absolute), invariant under a scaling of any column by 1e-6..1e6; a zero column
    pairs to 0 (finite)."""
    X_s, Y_s = cs.SX.sym("X", 6, 2), cs.SX.sym("Y", 6, 4)
    f = cs.Function("f", [X_s, Y_s], [orthogonality(X_s, Y_s, 1e-9)])
    rng = np.random.default_rng(45)
    for _ in range(20):
        X, Y = rng.standard_normal((6, 2)), rng.standard_normal((6, 4))
        cos = np.abs(X.T @ Y) / np.outer(np.linalg.norm(X, axis=0), np.linalg.norm(Y, axis=0))
        value = float(f(X, Y))
        assert abs(value - (1e-9 - cos.max())) < 1e-15
        scales = 10.0 ** rng.uniform(-6, 6, 4)
        assert abs(float(f(X, Y * scales)) - value) < 1e-15
    X[:, 0] = 0.0
    assert np.isfinite(float(f(X, Y)))
