"""Paper 000, Fig. 5 in sympy: the sampled force loop's stability region in its gains and dt.

The loop, per contact (the gains k_p, k_i are per-contact, so the r loops decouple), with the
decoupled law closing f_c = N alpha exactly within a tick and the sensor reading it one tick
later (alpha_meas[k] = alpha[k - 1]; tests/test_general_contact.py's ``_force_loop_prediction``
is the same loop):

    e[k] = alpha_d - alpha_meas[k],   z[k] = z[k - 1] + dt e[k],
    alpha[k] = alpha_d + k_p e[k] + k_i z[k]                     (force_loop, Fig. 5)

for a constant alpha_d. With the error eps = alpha_d - alpha the state x = (eps, z) obeys
x[k] = A x[k - 1]; ``pi_force_loop`` derives A from the loop's equations, det(zI - A) and its
Schur conditions (``closed_loop.schur_conditions``):

    det(zI - A) = z^2 + (k_p + k_i dt - 1) z - k_p,
    conditions:  2 - 2 k_p - k_i dt > 0,   1 + k_p > 0,   (1 + k_p) k_i dt > 0,

i.e. -1 < k_p < 1 - k_i dt / 2 with k_i > 0. At k_i = 0 the loop is proportional: z is no
longer fed back, its root z = 1 is unobservable in alpha, and eps[k] = -k_p eps[k - 1] decays
iff |k_p| < 1, the same two inequalities. ``force_loop`` therefore declares k_i
``nonnegative`` and outputs the condition min_i min(1 + k_p_i, 2 - 2 k_p_i - k_i_i dt).
"""

from __future__ import annotations

import sympy as sp

from .closed_loop import schur_conditions

k_p, k_i, dt = sp.symbols("k_p k_i dt", real=True)


def pi_force_loop() -> tuple[sp.Matrix, sp.Expr, list[sp.Expr]]:
    """(A, det(zI - A), Schur conditions) of one contact's sampled PI force loop above, with
    the symbols ``k_p``, ``k_i``, ``dt`` of this module and z the variable of the polynomial;
    A is solved from the loop's equations (not stated)."""
    alpha_d, eps_b, z_b, eps, z_now = sp.symbols("alpha_d eps_b z_b eps z_now", real=True)
    alpha_meas = alpha_d - eps_b                    # alpha[k - 1] = alpha_d - eps[k - 1]
    e = alpha_d - alpha_meas
    rows = [z_now - (z_b + dt * e),
            (alpha_d - eps) - (alpha_d + k_p * e + k_i * z_now)]
    solution = sp.solve(rows, [eps, z_now], dict=True)[0]
    A = sp.Matrix([solution[eps], solution[z_now]]).jacobian(sp.Matrix([eps_b, z_b]))
    z = sp.Symbol("z")
    poly = sp.expand((z * sp.eye(2) - A).det())
    return A, poly, schur_conditions(poly, z)


__all__ = ["dt", "k_i", "k_p", "pi_force_loop"]
