"""Straight-line linear algebra on CasADi SX for the generated real-time code.

Hand-written because CasADi's symbolic ``solve``/``inv`` expand into cofactor or QR graphs that
neither guard their pivots nor exploit symmetry; here every solve with a symmetric positive
definite matrix is a Cholesky factorisation A = L L^T followed by two triangular solves, with
the smallest pivot over the largest diagonal entry returned so that the generated wrapper can
report ill-conditioning (status SINGULAR, or the degraded NEAR_SINGULAR) instead of emitting
Inf/NaN or a wild command. Pivots are clamped to a tiny positive value so
that every output stays finite even then.

Also here: a Householder complement (an orthonormal basis of null(X^T), used for reciprocal
complements N <-> T) and symmetric-part helpers.
"""

from __future__ import annotations

import casadi as cs

from hybridgen.runtime.core.contract import PIVOT_FLOOR


class Cholesky:
    """A = L L^T of a symmetric positive definite n x n SX matrix (only the lower triangle of A
    is read). ``pivot_ratio`` = min_k d_k / max_j |A_jj| over the pivots d_k = L_kk^2: in
    (0, 1] for an SPD matrix, <= 0 for an indefinite or negative one.

    Scale-aware (docs/safety.md): each pivot is measured against the largest diagonal entry,
    not its own. The former min_k d_k / |A_kk| is invariant under a diagonal scaling of A, so
    it cannot see a singular direction that lines up with a coordinate axis (d_k and A_kk then
    shrink together: the UR5 at its wrist singularity + 1e-9 rad gave 0.10 with |tau| =
    1.2e9 N m). Bounds: every pivot is a Schur complement, d_k >= lambda_min(A), and
    max_j A_jj <= lambda_max(A), so ratio >= 1 / cond(A): the guard fires only on a matrix
    whose condition number exceeds 1 / threshold; and ratio <= n min_k d_k / lambda_max(A)
    (max_j A_jj >= lambda_max / n), where min_k d_k is within a small factor of lambda_min
    for the matrices here. It is not invariant under a change of units of A's rows (m vs rad);
    docs/safety.md measures how small it gets on the committed tasks."""

    def __init__(self, A: cs.SX):
        n = A.shape[0]
        if A.shape != (n, n):
            raise ValueError(f"Cholesky: square matrix expected, got {A.shape}")
        self.n = n
        L = cs.SX.zeros(n, n)
        scale = cs.fabs(A[0, 0])
        for k in range(1, n):
            scale = cs.fmax(scale, cs.fabs(A[k, k]))
        scale = cs.fmax(scale, PIVOT_FLOOR)
        pivots = []
        for k in range(n):
            d = A[k, k] - sum((L[k, j] ** 2 for j in range(k)), cs.SX(0))
            pivots.append(d)
            lkk = cs.sqrt(cs.fmax(d, PIVOT_FLOOR))
            L[k, k] = lkk
            for i in range(k + 1, n):
                s = A[i, k] - sum((L[i, j] * L[k, j] for j in range(k)), cs.SX(0))
                L[i, k] = s / lkk
        self.L = L
        self.min_pivot = pivots[0] if n == 1 else cs.mmin(cs.vertcat(*pivots))  # min_k d_k
        # min_k (d_k / scale) as (min_k d_k) / scale: one division; the same value, since
        # rounded division by a positive scale is monotone in the numerator
        self.pivot_ratio = self.min_pivot / scale

    def solve_lower(self, B: cs.SX) -> cs.SX:
        """L^-1 B by forward substitution."""
        L, n = self.L, self.n
        X = cs.SX.zeros(n, B.shape[1])
        for c in range(B.shape[1]):
            for i in range(n):
                s = B[i, c] - sum((L[i, j] * X[j, c] for j in range(i)), cs.SX(0))
                X[i, c] = s / L[i, i]
        return X

    def solve_upper(self, B: cs.SX) -> cs.SX:
        """L^-T B by back substitution."""
        L, n = self.L, self.n
        X = cs.SX.zeros(n, B.shape[1])
        for c in range(B.shape[1]):
            for i in reversed(range(n)):
                s = B[i, c] - sum((L[j, i] * X[j, c] for j in range(i + 1, n)), cs.SX(0))
                X[i, c] = s / L[i, i]
        return X

    def solve(self, B: cs.SX) -> cs.SX:
        """A^-1 B (n x m)."""
        return self.solve_upper(self.solve_lower(B))

    def inverse(self) -> cs.SX:
        """A^-1, symmetric: W^T W with W = L^-1."""
        W = self.solve_lower(cs.SX.eye(self.n))
        return cs.mtimes(W.T, W)

    def congruence_inverse(self, X: cs.SX) -> cs.SX:
        """X^T A^-1 X (m x m, symmetric) as (L^-1 X)^T (L^-1 X)."""
        W = self.solve_lower(X)
        return cs.mtimes(W.T, W)


def min_ratio(*ratios: cs.SX) -> cs.SX:
    """The smallest of several pivot ratios (one scalar)."""
    return ratios[0] if len(ratios) == 1 else cs.mmin(cs.vertcat(*ratios))


def householder_complement(X: cs.SX) -> cs.SX:
    """An orthonormal basis (6 x (n - m)) of null(X^T) for a full-column-rank n x m X
    (``householder_complement_with_ratio`` without the ratio)."""
    return householder_complement_with_ratio(X)[0]


def householder_complement_with_ratio(X: cs.SX) -> tuple[cs.SX, cs.SX]:
    """(Q2, ratio): an orthonormal basis (6 x (n - m)) of null(X^T) for a full-column-rank
    n x m X, and its rank measure min_k R_kk^2 / max_j |X_j|^2 (the squared diagonal of R
    over the largest squared column norm: the Cholesky pivot ratio of X^T X, the same
    scale-aware measure as ``Cholesky.pivot_ratio``; 0 for a rank-deficient X).

    Householder QR of X without column pivoting (backward stable for full column rank); the
    reflector signs follow the pivot's sign to avoid cancellation. Each reflection is applied
    as X - (v 2 / v^T v)(v^T X), the scale on v's entries rather than on the product's
    (panda_rod complement 256 -> 222 SX operations). The last n - m columns of
    Q = H_1 ... H_m span the Euclidean orthogonal complement of range(X), i.e. X^T Q_2 = 0.
    """
    n, m = X.shape
    R = cs.SX(X)
    reflectors = []
    pivots = []
    for k in range(m):
        x = R[k:, k]
        alpha = cs.norm_2(x)
        pivots.append(cs.dot(x, x))
        sign = cs.if_else(x[0] >= 0, 1, -1)
        v = cs.SX(x)
        v[0] = x[0] + sign * alpha
        vv = cs.fmax(cs.dot(v, v), PIVOT_FLOOR)
        R[k:, :] = R[k:, :] - cs.mtimes(v * (2 / vv), cs.mtimes(v.T, R[k:, :]))
        reflectors.append((k, v, vv))
    Q2 = cs.SX.zeros(n, n - m)
    for c in range(n - m):
        Q2[m + c, c] = 1
    for k, v, vv in reversed(reflectors):
        Q2[k:, :] = Q2[k:, :] - cs.mtimes(v * (2 / vv), cs.mtimes(v.T, Q2[k:, :]))
    scale = cs.SX(PIVOT_FLOOR)
    for j in range(m):
        scale = cs.fmax(scale, cs.dot(X[:, j], X[:, j]))
    return Q2, min_ratio(*pivots) / scale


class HouseholderQR:
    """X = Q R of an n x m SX matrix (n >= m, no column pivoting; the reflector signs follow
    the pivot's sign), for solves with a square X that need not be symmetric (T^T N' of Eq.
    (3), 000). ``pivot_ratio`` = min_k R_kk^2 / max_j |X_j|^2: the Cholesky pivot ratio of
    X^T X (``Cholesky.pivot_ratio``'s scale-aware measure, the same as
    ``householder_complement_with_ratio``'s), 0 for a rank-deficient X; since
    cond(X^T X) = cond(X)^2 it is >= 1 / cond(X)^2."""

    def __init__(self, X: cs.SX):
        n, m = X.shape
        if n < m:
            raise ValueError(f"HouseholderQR: n >= m expected, got {X.shape}")
        R = cs.SX(X)
        self.reflectors: list[tuple[int, cs.SX, cs.SX]] = []
        pivots = []
        for k in range(m):
            x = R[k:, k]
            alpha = cs.norm_2(x)
            sign = cs.if_else(x[0] >= 0, 1, -1)
            v = cs.SX(x)
            v[0] = x[0] + sign * alpha
            vv = cs.fmax(cs.dot(v, v), PIVOT_FLOOR)
            R[k:, :] = R[k:, :] - cs.mtimes(v * (2 / vv), cs.mtimes(v.T, R[k:, :]))
            self.reflectors.append((k, v, vv))
            pivots.append(R[k, k] ** 2)
        scale = cs.SX(PIVOT_FLOOR)
        for j in range(m):
            scale = cs.fmax(scale, cs.dot(X[:, j], X[:, j]))
        self.n, self.m, self.R = n, m, R
        self.pivot_ratio = min_ratio(*pivots) / scale

    def solve(self, B: cs.SX) -> cs.SX:
        """X^-1 B for a square X (n x c): Q^T B by the reflectors, then back substitution on R,
        each R_kk clamped away from 0 to +-PIVOT_FLOOR so that the result stays finite while
        the guard decides."""
        if self.n != self.m:
            raise ValueError(f"HouseholderQR.solve: square X expected, got {self.n} x {self.m}")
        Y = cs.SX(B)
        for k, v, vv in self.reflectors:
            Y[k:, :] = Y[k:, :] - cs.mtimes(v * (2 / vv), cs.mtimes(v.T, Y[k:, :]))
        R, n = self.R, self.n
        X = cs.SX.zeros(n, B.shape[1])
        for c in range(B.shape[1]):
            for i in reversed(range(n)):
                s = Y[i, c] - sum((R[i, j] * X[j, c] for j in range(i + 1, n)), cs.SX(0))
                rii = cs.if_else(R[i, i] >= 0, 1, -1) * cs.fmax(cs.fabs(R[i, i]), PIVOT_FLOOR)
                X[i, c] = s / rii
        return X


def orthogonality(X: cs.SX, Y: cs.SX, tolerance: float, unit_y: bool = False) -> cs.SX:
    """tolerance - max_ij |X_i^T Y_j| / (|X_i| |Y_j|): > 0 iff every column of X pairs to
    zero with every column of Y within ``tolerance`` (the cosine of each pair; N^T T = 0 of
    000 (3), S1^T T2 = 0 of 004 Sec. 5). Invariant under a scaling of any column; a zero
    column pairs to 0 (its rank is the pivots' to judge).

    ``unit_y``: Y's columns have unit norm by construction (``householder_complement``'s
    orthonormal basis, to rounding), so |Y_j| = 1 is not recomputed and each column of X is
    divided once, after the maximum over j: tolerance - max_i (max_j |X_i^T Y_j|) / |X_i|
    (tick_000, panda_rod: 170 -> 104 SX operations)."""
    worst = cs.SX(0)
    for i in range(X.shape[1]):
        if unit_y:
            row = cs.SX(0)
            for j in range(Y.shape[1]):
                row = cs.fmax(row, cs.fabs(cs.dot(X[:, i], Y[:, j])))
            worst = cs.fmax(worst, row / cs.fmax(cs.norm_2(X[:, i]), PIVOT_FLOOR))
            continue
        for j in range(Y.shape[1]):
            norms = cs.fmax(cs.norm_2(X[:, i]) * cs.norm_2(Y[:, j]), PIVOT_FLOOR)
            worst = cs.fmax(worst, cs.fabs(cs.dot(X[:, i], Y[:, j])) / norms)
    return tolerance - worst


__all__ = ["Cholesky", "HouseholderQR", "householder_complement",
           "householder_complement_with_ratio", "min_ratio", "orthogonality"]
