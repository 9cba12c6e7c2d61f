"""Projection matrices of paper 000 and the special basis of paper 004, on CasADi SX.

Paper 000 (Featherstone, Sonck Thiebaut, Khatib), Sec. 4. N (6 x r) spans the contact normals
in F6 (force coordinates), T (6 x (6 - r)) the tangents in M6 (motion coordinates), N^T T = 0.
A: M6 -> F6 and B: F6 -> M6 are symmetric positive definite (an inertia and an inverse inertia
are the physical examples):

    Omega_f(A)     = N (N^T A^-1 N)^-1 N^T A^-1     (5)   range N, null A T
    Omega_f_bar(A) = A T (T^T A T)^-1 T^T           (6)   = 1 - Omega_f(A)
    Omega_m(B)     = T (T^T B^-1 T)^-1 T^T B^-1     (7)   range T, null B N
    Omega_m_bar(B) = B N (N^T B N)^-1 N^T           (8)   = 1 - Omega_m(B)

and, for any complements N' (6 x (6 - r)) and T' (6 x r) of N and T, the general forms
Omega_f_bar = N' (T^T N')^-1 T^T (3) and Omega_m_bar = T' (N^T T')^-1 N^T (4).

Paper 004 (Featherstone), Sec. 5: from S1 = S^c (6 x (6 - d), motion freedoms), T2 = (S^c)^perp
(6 x d) and an SPD Phi (F6 -> M6), the reciprocal special basis
T1 = Phi^-1 S1 (S1^T Phi^-1 S1)^-1 and S2 = Phi T2 (T2^T Phi T2)^-1 with [S1 S2]^T [T1 T2] = 1.

Each function returns ``(matrix, pivot_ratio)``; the ratio is the smallest scale-aware pivot of
the factorisations involved (``linalg.Cholesky``, ``linalg.HouseholderQR`` for the general
forms).
"""

from __future__ import annotations

import casadi as cs

from .linalg import Cholesky, HouseholderQR, min_ratio


def omega_f(N: cs.SX, A_inv: cs.SX) -> tuple[cs.SX, cs.SX]:
    """Omega_f(A) (6 x 6), Eq. (5), 000, from A^-1 (an inverse inertia where A is one)."""
    G = cs.mtimes(A_inv, N)  # 6 x r
    K = Cholesky(cs.mtimes(N.T, G))
    return cs.mtimes(N, K.solve(G.T)), K.pivot_ratio


def omega_f_bar(T: cs.SX, A: cs.SX) -> tuple[cs.SX, cs.SX]:
    """Omega_f_bar(A) (6 x 6), Eq. (6), 000: A T (T^T A T)^-1 T^T."""
    AT = cs.mtimes(A, T)
    K = Cholesky(cs.mtimes(T.T, AT))
    return cs.mtimes(AT, K.solve(T.T)), K.pivot_ratio


def omega_m(T: cs.SX, B_inv: cs.SX) -> tuple[cs.SX, cs.SX]:
    """Omega_m(B) (6 x 6), Eq. (7), 000, from B^-1."""
    G = cs.mtimes(B_inv, T)  # 6 x (6 - r)
    K = Cholesky(cs.mtimes(T.T, G))
    return cs.mtimes(T, K.solve(G.T)), K.pivot_ratio


def omega_m_bar(N: cs.SX, B: cs.SX) -> tuple[cs.SX, cs.SX]:
    """Omega_m_bar(B) (6 x 6), Eq. (8), 000: B N (N^T B N)^-1 N^T."""
    BN = cs.mtimes(B, N)
    K = Cholesky(cs.mtimes(N.T, BN))
    return cs.mtimes(BN, K.solve(N.T)), K.pivot_ratio


def omega_f_bar_general(T: cs.SX, N_prime: cs.SX) -> tuple[cs.SX, cs.SX]:
    """(Eq. (3), 000: N' (T^T N')^-1 T^T, pivot_ratio) for any complement N' of N. T^T N' is
    not symmetric: a Householder QR (``linalg.HouseholderQR``), whose ratio is SINGULAR where
    N' is no complement (a column of N' in range N, since null(T^T) = range N)."""
    K = HouseholderQR(cs.mtimes(T.T, N_prime))
    return cs.mtimes(N_prime, K.solve(T.T)), K.pivot_ratio


def omega_m_bar_general(N: cs.SX, T_prime: cs.SX) -> tuple[cs.SX, cs.SX]:
    """(Eq. (4), 000: T' (N^T T')^-1 N^T, pivot_ratio) for any complement T' of T (QR of
    N^T T', as above)."""
    K = HouseholderQR(cs.mtimes(N.T, T_prime))
    return cs.mtimes(T_prime, K.solve(N.T)), K.pivot_ratio


def special_basis(S1: cs.SX, T2: cs.SX, Phi: cs.SX, Phi_inv_S1: cs.SX
                  ) -> tuple[cs.SX, cs.SX, cs.SX]:
    """(T1, S2, pivot_ratio) of the special basis, Sec. 5, 004, from Phi and Phi^-1 S1:

    T1 = Phi^-1 S1 (S1^T Phi^-1 S1)^-1 (6 x (6 - d)), S2 = Phi T2 (T2^T Phi T2)^-1 (6 x d).
    """
    G = Phi_inv_S1
    K1 = Cholesky(cs.mtimes(S1.T, G))
    T1 = K1.solve(G.T).T
    PT = cs.mtimes(Phi, T2)
    K2 = Cholesky(cs.mtimes(T2.T, PT))
    S2 = K2.solve(PT.T).T
    return T1, S2, min_ratio(K1.pivot_ratio, K2.pivot_ratio)


__all__ = [
    "omega_f", "omega_f_bar", "omega_f_bar_general", "omega_m", "omega_m_bar",
    "omega_m_bar_general", "special_basis",
]
