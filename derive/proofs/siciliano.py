"""Paper 002 (Siciliano, parallel force/position control) in sympy: every closed loop of the
four schemes composed from the model (1) and the plane (14)-(16), their equilibria, state-space
forms, Lyapunov matrices and derivatives, and the conditions on the gains.

Gain conditions (each a list of sympy relations ``expr > 0``; all True <=> the condition holds;
``gains`` maps the paper's names "m_d", "k_P", "k_D", "k_F", "k_I", "lambda_1", "lambda_2",
"lambda_3" to numbers or symbols; ``k`` the plane's stiffness; ``lambda_M`` the bound (5) of B):

    inverse_dynamics_hurwitz(gains, k)                 (22)-(27), N&S, any B (exact model)
    normal_dynamics_hurwitz(gains, k)                  (27) alone, N&S
    inverse_dynamics_for_every_k(gains)                N&S for (27) Hurwitz at every k > 0
    passivity_hurwitz(gains, k)                        (32)+(37)-(40) known parameters, N&S
    passivity_pi_hurwitz(gains, k)                     the same with k_f = lambda_2 + lambda_3/s
    pid_hurwitz(gains, k, m)                           (56)-(57) linearised at B(x_e) = m I, N&S
    pid_asymptotic_conditions(gains, k, rho, lambda_M) P (59) > 0 and -V' > 0 for every
                                                       B <= lambda_M I; sufficient
    pid_asymptotic_gain_condition(gains, lambda_M)     k_D (1 + k_F) > k_I lambda_M: a rho of
                                                       the line above exists for every k > 0
    pid_exponential_conditions(gains, k, delta, gamma, b)  Q (61) > 0, -W' > 0 at B = b I
    output_feedback_hurwitz(gains, k, m, alpha, beta)  (77)-(78) linearised at B = m I, N&S
    output_feedback_conditions(gains, k, alpha, beta, lambda_M)  S (80) > 0, -V'' > 0 for
                                                       every B <= lambda_M I; sufficient
    output_feedback_necessary(gains, alpha, beta)      necessary for that certificate, any B

and numeric verdicts (bool, N&S for local exponential stability; B = B(x_e) (3 x 3 SPD), n the
unit normal, numpy arrays):

    is_stable_inverse_dynamics(gains, k)    is_stable_passivity(gains, k)
    is_stable_pid(gains, k, B, n)           is_stable_output_feedback(gains, k, B, n, alpha, beta)
    holds(conditions), is_stable(A), is_positive_definite(M)

``pid_F_numeric`` and ``output_feedback_H_numeric`` are (57), (78) at the equilibrium in numpy
(for gain-region grids), tested against the derived ``pid_F``, ``output_feedback_H``.

Conventions: Delta x = x_d - x, Delta f = f_d - f (the definition after (21)) everywhere;
(33)-(43) are printed in the opposite convention (docs/errata.md), and ``passivity_reference``
gives (42)-(43) in both readings. n = R e_3 with R (15) the rotation of the quaternion
(1, a, b, c) (rational in a, b, c, so identities are decided exactly by
``closed_loop.vanishes``). B symmetric symbols b_ij, C generic symbols c_ij; the property (7)
enters as the rates B' = C + C^T of ``closed_loop.time_derivative``. f = k n n^T (x - x_0) (16)
holds while in contact; the state (49) assumes the integral of Delta f has no component in the
plane ((I - n n^T) int Delta f = 0: f_d = f_d n and the integrator started at 0), which the
flow keeps since Delta f is along n.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import sympy as sp

from .closed_loop import (
    affine_state_space,
    hurwitz_conditions,
    quadratic_form_matrix,
    sylvester_conditions,
    time_derivative,
)

Gains = Mapping[str, object]

k, f_d, t = sp.symbols("k f_d t", real=True)
m_d, k_P, k_D, k_F, k_I = sp.symbols("m_d k_P k_D k_F k_I", real=True)
lambda_1, lambda_2, lambda_3 = sp.symbols("lambda_1 lambda_2 lambda_3", real=True)
rho, delta, gamma = sp.symbols("rho delta gamma", real=True)
alpha, beta, nu, k_phi = sp.symbols("alpha beta nu k_phi", real=True)
k_F1 = 1 + k_F                                                           # k'_F after (57)
SYMBOLS = {"m_d": m_d, "k_P": k_P, "k_D": k_D, "k_F": k_F, "k_I": k_I, "lambda_1": lambda_1,
           "lambda_2": lambda_2, "lambda_3": lambda_3}


def vec(name: str, size: int = 3) -> sp.Matrix:
    return sp.Matrix(sp.symbols(f"{name}0:{size}", real=True))


def contact_frame(a: sp.Expr | None = None, b: sp.Expr | None = None,
                  c: sp.Expr | None = None) -> sp.Matrix:
    """R = (t_1 t_2 n) (15): the rotation of the quaternion (1, a, b, c) (rational entries,
    R^T R = I identically); symbols q_a, q_b, q_c by default."""
    a, b, c = (sp.Symbol(f"q_{s}", real=True) if v is None else v
               for s, v in zip("abc", (a, b, c), strict=True))
    N = 1 + a**2 + b**2 + c**2
    return sp.Matrix([[1 + a**2 - b**2 - c**2, 2 * (a * b - c), 2 * (a * c + b)],
                      [2 * (a * b + c), 1 - a**2 + b**2 - c**2, 2 * (b * c - a)],
                      [2 * (a * c - b), 2 * (b * c + a), 1 - a**2 - b**2 + c**2]]) / N


@dataclass(frozen=True)
class Setting:
    """One instant of (1), (14)-(16): B (3 x 3), C (3 x 3), g, the plane's R (n = R[:, 2]),
    x_0, and the set points x_d (with rates x_d', x_d'') and f_d = f_d n."""
    B: sp.Matrix
    C: sp.Matrix
    g: sp.Matrix
    R: sp.Matrix
    x_0: sp.Matrix
    x_d: sp.Matrix
    x_d_dot: sp.Matrix
    x_d_ddot: sp.Matrix

    @property
    def n(self) -> sp.Matrix:
        return self.R[:, 2]

    @property
    def K(self) -> sp.Matrix:
        """(16) K = k n n^T."""
        return k * self.n * self.n.T

    def force(self, x: sp.Matrix) -> sp.Matrix:
        """(14) f = K (x - x_0)."""
        return self.K * (x - self.x_0)

    @property
    def d(self) -> sp.Expr:
        """(52) d = k^-1 f_d + x_0n - x_dn."""
        return f_d / k + (self.n.T * (self.x_0 - self.x_d))[0]

    @property
    def x_e(self) -> sp.Matrix:
        """(44) x_e = (I - n n^T) x_d + n n^T (k^-1 f_d + x_0) (f_d = f_d n)."""
        n = self.n
        return (sp.eye(3) - n * n.T) * self.x_d + n * (f_d / k + (n.T * self.x_0)[0])


def symmetric(name: str) -> sp.Matrix:
    return sp.Matrix(3, 3, lambda i, j: sp.Symbol(f"{name}{min(i, j)}{max(i, j)}", real=True))


def generic(B: sp.Matrix | None = None, C: sp.Matrix | None = None,
            g: sp.Matrix | None = None, tracking: bool = True) -> Setting:
    """Generic symbols: B symmetric b_ij, C c_ij, g, x_0, x_d; with ``tracking`` the set point
    moves in the plane (x_d' = T w, x_d'' = T w' with T = (t_1 t_2): x_dn constant, as (44)-(47)
    require), else x_d' = x_d'' = 0."""
    R = contact_frame()
    T = R[:, :2]
    B = symmetric("b") if B is None else B
    C = sp.Matrix(3, 3, lambda i, j: sp.Symbol(f"c{i}{j}", real=True)) if C is None else C
    moving = (T * vec("w", 2), T * vec("wd", 2)) if tracking else (sp.zeros(3, 1),) * 2
    return Setting(B, C, vec("g") if g is None else g, R, vec("x0_"), vec("xd"), *moving)


def b_rates(s: Setting) -> dict[sp.Symbol, sp.Expr]:
    """(7) B' = C + C^T as rates of B's symbols (for ``time_derivative``)."""
    Bd = s.C + s.C.T
    return {s.B[i, j]: Bd[i, j] for i in range(3) for j in range(i, 3)
            if isinstance(s.B[i, j], sp.Symbol)}


def plant_acceleration(s: Setting, x: sp.Matrix, x_dot: sp.Matrix, u: sp.Matrix) -> sp.Matrix:
    """(1) solved: x'' = B^-1 (u - f - g - C x')."""
    return s.B.inv() * (u - s.force(x) - s.g - s.C * x_dot)


# --- 3.1 inverse dynamics (17)-(27) ------------------------------------------------------------

def inverse_dynamics_law(s: Setting, x: sp.Matrix, x_dot: sp.Matrix, xi: sp.Matrix
                         ) -> tuple[sp.Matrix, sp.Matrix]:
    """(u, a): (17) with exact estimates and f measured, a = a_x + a_f (19)-(21); xi the
    integral of Delta f."""
    Dx, Dx_dot, Df = s.x_d - x, s.x_d_dot - x_dot, f_d * s.n - s.force(x)
    a = s.x_d_ddot + (k_D * Dx_dot + k_P * Dx + k_F * Df + k_I * xi) / m_d
    return s.B * a + s.C * x_dot + s.g + s.force(x), a


def inverse_dynamics_claims(s: Setting) -> dict[str, sp.Matrix]:
    """Residuals (zero iff the claim holds) of (18), (22), (23) and (25)-(27) for the law
    composed with (1), (14): X0 stands for int_0^t x, t for time (int of a constant = t c)."""
    x, x_dot, X0 = vec("x"), vec("xdot"), vec("X0_")
    xi = t * (f_d * s.n + s.K * s.x_0) - s.K * X0                 # int (f_d - K (x - x_0))
    u, a = inverse_dynamics_law(s, x, x_dot, xi)
    x_ddot = plant_acceleration(s, x, x_dot, u)
    Df = f_d * s.n - s.force(x)
    res = {"(18)": x_ddot - a,
           "(22)": (m_d * (s.x_d_ddot - x_ddot) + k_D * (s.x_d_dot - x_dot)
                    + k_P * (s.x_d - x) + k_F * Df + k_I * xi)}
    K, c = s.K, f_d * s.n + s.K * s.x_0
    lhs_23 = m_d * x_ddot + k_D * x_dot + (k_P * sp.eye(3) + k_F * K) * x + k_I * K * X0
    res["(23)"] = lhs_23 - (m_d * s.x_d_ddot + k_D * s.x_d_dot + k_P * s.x_d + k_F * c
                            + k_I * t * c)
    # (24)-(27): the unforced (23) in the contact frame, x = R (x_1, x_2, x_n)
    y, yd, ydd, Y0 = vec("y"), vec("yd"), vec("ydd"), vec("Y0_")
    R = s.R
    unforced = (m_d * R * ydd + k_D * R * yd + (k_P * sp.eye(3) + k_F * K) * R * y
                + k_I * K * R * Y0)
    decoupled = sp.Matrix([m_d * ydd[i] + k_D * yd[i] + k_P * y[i] for i in range(2)]
                          + [m_d * ydd[2] + k_D * yd[2] + (k_P + k_F * k) * y[2]
                             + k_I * k * Y0[2]])
    res["(25)-(27)"] = R.T * unforced - decoupled
    return res


def inverse_dynamics_unforced(s: Setting) -> tuple[sp.Matrix, list[sp.Matrix]]:
    """The unforced (23) as a residual in [int x, x, x', x''] (for
    ``closed_loop.error_dynamics``)."""
    errors = [vec("X0_"), vec("x"), vec("xdot"), vec("xddot")]
    K = s.K
    residual = (m_d * errors[3] + k_D * errors[2] + (k_P * sp.eye(3) + k_F * K) * errors[1]
                + k_I * K * errors[0])
    return residual, errors


def normal_polynomial(sym: sp.Symbol) -> sp.Expr:
    """(27) in Laplace (times s): m_d s^3 + k_D s^2 + (k_P + k_F k) s + k_I k."""
    return m_d * sym**3 + k_D * sym**2 + (k_P + k_F * k) * sym + k_I * k


def inverse_dynamics_state_space(s: Setting) -> tuple[sp.Matrix, sp.Matrix, sp.Matrix]:
    """(A, remainder, trajectory): the law on (1) with state (x, x', xi = int Delta f) about
    the equilibrium trajectory x_e (44), x_e' = (I - n n^T) x_d', xi_e = (k_P d / k_I) n; the
    remainder vanishes iff that is a solution (it needs x_dn constant)."""
    x, x_dot, xi = vec("x"), vec("xdot"), vec("xi")
    u, _ = inverse_dynamics_law(s, x, x_dot, xi)
    rates = sp.Matrix([x_dot, plant_acceleration(s, x, x_dot, u), f_d * s.n - s.force(x)])
    P = sp.eye(3) - s.n * s.n.T
    traj = sp.Matrix([s.x_e, P * s.x_d_dot, (k_P * s.d / k_I) * s.n])            # (44)-(46)
    A, rem = affine_state_space(rates, [*x, *x_dot, *xi], traj,
                                sp.Matrix([P * s.x_d_dot, P * s.x_d_ddot, sp.zeros(3, 1)]))
    return A, rem, traj


def inverse_dynamics_hurwitz(gains: Gains, stiffness: object) -> list[sp.Basic]:
    """N&S for (23) unforced to be exponentially stable (m_d > 0): the tangent (25)-(26)
    m_d s^2 + k_D s + k_P and the normal (27) cubic Hurwitz. Depends on k."""
    s_ = sp.Symbol("s")
    sub = _values(gains, {k: stiffness})
    tangent = hurwitz_conditions((m_d * s_**2 + k_D * s_ + k_P).xreplace(sub), s_)
    normal = hurwitz_conditions(normal_polynomial(s_).xreplace(sub), s_)
    return _positive([*tangent, *normal])


def normal_dynamics_hurwitz(gains: Gains, stiffness: object) -> list[sp.Basic]:
    """N&S for the normal dynamics (27) alone: m_d, k_D, k_D (k_P + k_F k) - m_d k_I k,
    k_I k (times the previous minor) > 0."""
    s_ = sp.Symbol("s")
    sub = _values(gains, {k: stiffness})
    return _positive(hurwitz_conditions(normal_polynomial(s_).xreplace(sub), s_))


def inverse_dynamics_for_every_k(gains: Gains) -> list[sp.Basic]:
    """N&S for (27) to be Hurwitz at every k > 0 (with m_d, k_D, k_P, k_I > 0): the Hurwitz
    minor k_D (k_P + k_F k) - m_d k_I k is positive for all k > 0 iff k_D k_F >= m_d k_I."""
    sub = _values(gains)
    return [sp.StrictGreaterThan(e.xreplace(sub), 0) for e in (m_d, k_D, k_P, k_I)] + [
        sp.GreaterThan((k_D * k_F - m_d * k_I).xreplace(sub), 0)]


# --- 4.1 passivity-based control (28)-(47) -----------------------------------------------------

READINGS = ("project", "printed_with_21")


def passivity_reference(s: Setting, x: sp.Matrix, x_dot: sp.Matrix, xi: sp.Matrix,
                        reading: str = "project") -> tuple[sp.Matrix, sp.Matrix]:
    """(r, r') of (42)-(43). "project": Delta = desired - actual (after (21)), so r = x_d' +
    lambda_1 Delta x + lambda_2 int Delta f, r' = x_d'' + lambda_1 Delta x' + lambda_2 Delta f
    (= x' - e with (33) in the convention (33)-(43) are printed in). "printed_with_21": (42),
    (43) as printed with the Delta of (21) (r = x_d' - lambda_1 Delta x - ...)."""
    sign = {"project": 1, "printed_with_21": -1}[reading]
    Dx, Dx_dot, Df = s.x_d - x, s.x_d_dot - x_dot, f_d * s.n - s.force(x)
    r = s.x_d_dot + sign * (lambda_1 * Dx + lambda_2 * xi)
    r_dot = s.x_d_ddot + sign * (lambda_1 * Dx_dot + lambda_2 * Df)
    return r, r_dot


def passivity_law(s: Setting, x: sp.Matrix, x_dot: sp.Matrix, r: sp.Matrix, r_dot: sp.Matrix
                  ) -> sp.Matrix:
    """(28) with exact estimates: u = B r' + C r + g - k_D (x' - r) + f."""
    return s.B * r_dot + s.C * r + s.g - k_D * (x_dot - r) + s.force(x)


def parameter_linear_model(p: int = 2) -> tuple[Setting, sp.Matrix, sp.Matrix, sp.Matrix]:
    """(12): B = sum_j pi_j B_j, C = sum_j pi_j C_j, g = sum_j pi_j g_j (generic symbols): the
    setting, pi, and Y(x, x', r, r') with B r' + C r + g = Y pi (Y_j = B_j r' + C_j r + g_j)."""
    pi = vec("pi", p)
    Bj = [symmetric(f"B{j}_") for j in range(p)]
    Cj = [sp.Matrix(3, 3, lambda a, b, j=j: sp.Symbol(f"C{j}_{a}{b}", real=True))
          for j in range(p)]
    gj = [vec(f"g{j}_") for j in range(p)]
    B = sum((pi[j] * Bj[j] for j in range(p)), sp.zeros(3, 3))
    C = sum((pi[j] * Cj[j] for j in range(p)), sp.zeros(3, 3))
    g = sum((pi[j] * gj[j] for j in range(p)), sp.zeros(3, 1))
    r, r_dot = vec("r"), vec("rdot")
    Y = sp.Matrix.hstack(*[Bj[j] * r_dot + Cj[j] * r + gj[j] for j in range(p)])
    return generic(B, C, g), pi, Y, sp.Matrix([r, r_dot])


def christoffel(B: sp.Matrix, x: sp.Matrix, v: sp.Matrix) -> sp.Matrix:
    """C(x, v) of the Christoffel symbols of B(x): C_ij = sum_k c_ijk v_k, c_ijk =
    (dB_ij/dx_k + dB_ik/dx_j - dB_jk/dx_i) / 2; the choice of (6)-(7) (B' - 2 C skew)."""
    m = B.shape[0]
    return sp.Matrix(m, m, lambda i, j: sum(
        (B[i, j].diff(x[c]) + B[i, c].diff(x[j]) - B[j, c].diff(x[i])) * v[c] / 2
        for c in range(m)))


def passivity_claims(printed_29: bool = False) -> dict[str, sp.Matrix]:
    """Residual of (32) B e' + C e + k_D e = Y (pi^ - pi) for the law (29) u = Y pi^ - k_D
    (x' - r) + f on (1) (any r, r'); ``printed_29``: (29) as printed, with Y pi~."""
    s, pi, Y, rr = parameter_linear_model()
    r, r_dot = rr[:3, :], rr[3:, :]
    pi_hat = vec("pihat", len(pi))
    x, x_dot = vec("x"), vec("xdot")
    estimate = pi_hat - pi if printed_29 else pi_hat
    u = Y * estimate - k_D * (x_dot - r) + s.force(x)
    x_ddot = plant_acceleration(s, x, x_dot, u)
    e, e_dot = x_dot - r, x_ddot - r_dot                                         # (30), (31)
    return {"(32)": s.B * e_dot + s.C * e + k_D * e - Y * (pi_hat - pi),
            "(12)": s.B * r_dot + s.C * r + s.g - Y * pi}


def passivity_V_dot(tilde: str = "hat_minus_true") -> tuple[sp.Expr, sp.Expr]:
    """(V', claimed): V = e^T B e / 2 + pi~^T Gamma pi~ / 2 along (32) with the adaptive law
    (41) pi^' = -Gamma^-1 Y^T e and (7); claimed V' = -k_D e^T e. ``tilde``: "hat_minus_true"
    (pi~ = pi^ - pi, (32)), or "true_minus_hat" (the theta~ = theta - theta^ of (63) used for
    pi~ with (32) as printed, B e' + C e + k_D e = Y pi~, and pi~' = -pi^': the law's
    closed loop is then -Y pi~, so V' = -k_D e^T e + 2 e^T Y pi~ is indefinite)."""
    s = generic()
    p = 2
    e, pt = vec("e"), vec("pit", p)
    Y = sp.Matrix(3, p, lambda i, j: sp.Symbol(f"Y{i}{j}", real=True))
    Gamma = sp.Matrix(p, p, lambda i, j: sp.Symbol(f"G{min(i, j)}{max(i, j)}", real=True))
    pi_hat_dot = -Gamma.inv() * Y.T * e                                          # (41)
    sign = {"hat_minus_true": 1, "true_minus_hat": -1}[tilde]
    e_dot = s.B.inv() * (Y * pt - s.C * e - k_D * e)                             # (32)
    V = ((e.T * s.B * e)[0] + (pt.T * Gamma * pt)[0]) / 2
    rates = {**b_rates(s), **dict(zip(e, e_dot, strict=True)),
             **dict(zip(pt, sign * pi_hat_dot, strict=True))}
    return time_derivative(V, rates), -k_D * (e.T * e)[0]


def transfer_functions(convention: str = "printed") -> dict[str, sp.Expr]:
    """(34)-(40) solved: Delta f_n from (34) and (14)-(16), compared with (37)-(39), (36) and
    (35) checked, (40) from (35) with f_dt = 0. ``convention``: "printed" (Delta = actual -
    desired, in which (33)-(43) are consistent) or "21" (Delta = desired - actual). Returns
    residuals name -> expression (zero iff the printed formula holds)."""
    s_, kx, kf, e_n, x_n, x_dn, f_dn, x_0n = sp.symbols("s k_x k_f e_n x_n x_dn f_dn x_0n")
    e_t, x_t, x_dt, f_dt = sp.symbols("e_t x_t x_dt f_dt")
    sign = {"printed": 1, "21": -1}[convention]
    f_n = k * (x_n - x_0n)                                                        # (14), (16)
    Dx_n, Df_n = sign * (x_n - x_dn), sign * (f_n - f_dn)
    (x_n_sol,) = sp.solve(sp.Eq(e_n, (s_ + kx) * Dx_n + kf * Df_n / s_), x_n)     # (34)
    Df = sp.simplify(Df_n.subs(x_n, x_n_sol))
    g_s = s_ / (s_**2 + kx * s_ + k * kf)                                          # (38)
    h_s = s_ * (s_ + kx) / (s_**2 + kx * s_ + k * kf)                              # (39)
    out = {"(36)": sp.simplify(x_n - (Df_n / k + f_dn / k + x_0n)),
           "(37)": sp.simplify(Df - k * (g_s * e_n + h_s * (x_dn - f_dn / k - x_0n)))}
    Dx_t, Df_t = sign * (x_t - x_dt), sign * (0 - f_dt)                           # f_t = 0
    out["(35)"] = sp.simplify((s_ + kx) * Dx_t + kf * Df_t / s_
                              - ((s_ + kx) * Dx_t - kf * f_dt / s_))
    out["(40)"] = sp.simplify((((s_ + kx) * Dx_t).subs(f_dt, 0) - e_t).subs(
        x_t, sp.solve((s_ + kx) * Dx_t - e_t, x_t)[0]))
    out["g, h"] = sp.simplify(h_s - (s_ + kx) * g_s)
    return out


def passivity_state_space(s: Setting, reading: str = "project"
                          ) -> tuple[sp.Matrix, sp.Matrix, sp.Matrix]:
    """(A, remainder, trajectory): (28) with exact estimates and (42)-(43) (``reading``) on
    (1) with a constant B, C = 0 (``s``), state (x, x', xi), about (44)-(46) with
    xi_e = (lambda_1 / lambda_2) d n; the remainder vanishes iff (44)-(47) is a solution."""
    x, x_dot, xi = vec("x"), vec("xdot"), vec("xi")
    r, r_dot = passivity_reference(s, x, x_dot, xi, reading)
    u = passivity_law(s, x, x_dot, r, r_dot)
    rates = sp.Matrix([x_dot, plant_acceleration(s, x, x_dot, u), f_d * s.n - s.force(x)])
    P = sp.eye(3) - s.n * s.n.T
    traj = sp.Matrix([s.x_e, P * s.x_d_dot, (lambda_1 * s.d / lambda_2) * s.n])  # (44)-(46)
    A, rem = affine_state_space(rates, [*x, *x_dot, *xi], traj,
                                sp.Matrix([P * s.x_d_dot, P * s.x_d_ddot, sp.zeros(3, 1)]))
    return A, rem, traj


def passivity_polynomial(sym: sp.Symbol, m: sp.Expr, reading: str = "project") -> sp.Expr:
    """det(s I - A) of ``passivity_state_space`` at B = m I, derived in the tests:
    s^2 (m s + k_D)^3 (s + l1)^2 (s^2 + l1 s + k l2) / m^3 for "project", with l1, l2 -> -l1,
    -l2 for "printed_with_21" (then roots s = l1 > 0: unstable). The s^2: the in-plane
    integral of Delta f, constant (Delta f_t = 0)."""
    sg = {"project": 1, "printed_with_21": -1}[reading]
    l1, l2 = sg * lambda_1, sg * lambda_2
    return sp.expand(sym**2 * (m * sym + k_D)**3 * (sym + l1)**2
                     * (sym**2 + l1 * sym + k * l2) / m**3)


def passivity_hurwitz(gains: Gains, stiffness: object) -> list[sp.Basic]:
    """N&S (known parameters, B = m I; for any B the e-loop (32) is exponentially stable for
    k_D > 0 by V = e^T B e / 2): k_D > 0 and the filters g(s), 1/(s + lambda_1) of (38), (40)
    Hurwitz: lambda_1 > 0, k lambda_2 > 0. Independent of k's value (k > 0)."""
    s_ = sp.Symbol("s")
    sub = _values(gains, {k: stiffness})
    return _positive([k_D.xreplace(sub),
                      *hurwitz_conditions((s_ + lambda_1).xreplace(sub), s_),
                      *hurwitz_conditions((s_**2 + lambda_1 * s_ + k * lambda_2).xreplace(sub),
                                          s_)])


def pi_force_compensator(sym: sp.Symbol) -> tuple[sp.Expr, sp.Expr]:
    """(g(s), h(s)) of (38)-(39) for k_x = lambda_1, k_f = lambda_2 + lambda_3 / s (the PI
    force action after (47)): h = s^2 (s + lambda_1) / (s^3 + lambda_1 s^2 + k lambda_2 s +
    k lambda_3), a double zero at the origin (a ramp in x_dn rejected)."""
    kf = lambda_2 + lambda_3 / sym
    den = sym**2 + lambda_1 * sym + k * kf
    return sp.cancel(sym / den), sp.cancel(sym * (sym + lambda_1) / den)


def passivity_pi_hurwitz(gains: Gains, stiffness: object) -> list[sp.Basic]:
    """N&S for g(s), h(s) of ``pi_force_compensator`` (and 1/(s + lambda_1)) to be stable:
    lambda_1 > 0, k (lambda_1 lambda_2 - lambda_3) > 0, k lambda_3 > 0 (with k_D > 0): k
    cancels from the region (k > 0)."""
    s_ = sp.Symbol("s")
    sub = _values(gains, {k: stiffness})
    den = s_**3 + lambda_1 * s_**2 + k * lambda_2 * s_ + k * lambda_3
    return _positive([k_D.xreplace(sub), lambda_1.xreplace(sub),
                      *hurwitz_conditions(den.xreplace(sub), s_)])


# --- 5.1 PID regulation (48)-(67) --------------------------------------------------------------

def pid_law(s: Setting, x: sp.Matrix, x_dot: sp.Matrix, xi: sp.Matrix,
            g_hat: sp.Matrix | None = None) -> sp.Matrix:
    """(48) u = k_P Delta x - k_D x' + g^ + f_d + k_F Delta f + k_I int Delta f."""
    Df = f_d * s.n - s.force(x)
    return (k_P * (s.x_d - x) - k_D * x_dot + (s.g if g_hat is None else g_hat) + f_d * s.n
            + k_F * Df + k_I * xi)


def pid_state(s: Setting) -> tuple[sp.Matrix, sp.Matrix, sp.Matrix, dict[sp.Symbol, sp.Expr]]:
    """(z, z_of_original, original, inverse): z = (x', epsilon, w) (49) as symbols, z as a
    function of the original state (x, x', xi) by (50)-(51), the original state symbols and
    the inverse map (xi = (k w + k_P d / k_I) n, in-plane integral 0)."""
    x, x_dot, xi = vec("x"), vec("xdot"), vec("xi")
    z = sp.Matrix([*vec("xdot"), *vec("eps"), sp.Symbol("w", real=True)])
    n = s.n
    z_of = sp.Matrix([x_dot, s.x_e - x,                                          # (50)
                      sp.Matrix([((n.T * xi)[0] - k_P * s.d / k_I) / k])])       # (51)
    inverse = {**dict(zip(x, s.x_e - z[3:6, :], strict=True)),
               **dict(zip(xi, (k * z[6] + k_P * s.d / k_I) * n, strict=True))}
    return z, z_of, sp.Matrix([x, x_dot, xi]), inverse


def pid_z_rates(s: Setting, g_hat: sp.Matrix | None = None) -> tuple[sp.Matrix, sp.Matrix]:
    """(z, z'): the law (48) on (1), (14) mapped to z (49) by the chain rule and written in z."""
    z, z_of, orig, inverse = pid_state(s)
    x, x_dot, xi = orig[:3, :], orig[3:6, :], orig[6:, :]
    u = pid_law(s, x, x_dot, xi, g_hat)
    rates = sp.Matrix([x_dot, plant_acceleration(s, x, x_dot, u), f_d * s.n - s.force(x)])
    z_dot = z_of.jacobian(orig) * rates
    return z, z_dot.xreplace(inverse)


def pid_F(s: Setting) -> sp.Matrix:
    """(57), read as 3 x 3 blocks (the transcription prints the third block column below):
    F = [[-B^-1 (C + k_D I), B^-1 (k_P I + k'_F k n n^T), k_I k B^-1 n], [-I, O, 0],
    [0^T, n^T, 0]] (7 x 7)."""
    B_inv, n = s.B.inv(), s.n
    return sp.Matrix(sp.BlockMatrix([
        [-B_inv * (s.C + k_D * sp.eye(3)), B_inv * (k_P * sp.eye(3) + k_F1 * k * n * n.T),
         k_I * k * B_inv * n],
        [-sp.eye(3), sp.zeros(3, 3), sp.zeros(3, 1)],
        [sp.zeros(1, 3), n.T, sp.zeros(1, 1)]]))


def pid_F_printed_rows(s: Setting) -> list[sp.Matrix]:
    """(57) as transcribed: six block rows of two blocks (the third column's blocks
    k_I k B^-1 n, 0, 0 printed as rows 4-6)."""
    B_inv, n = s.B.inv(), s.n
    return [sp.Matrix.hstack(-B_inv * (s.C + k_D * sp.eye(3)),
                             B_inv * (k_P * sp.eye(3) + k_F1 * k * n * n.T)),
            sp.Matrix.hstack(-sp.eye(3), sp.zeros(3, 3)),
            sp.Matrix.hstack(sp.zeros(1, 3), n.T),
            k_I * k * B_inv * n, sp.zeros(3, 1), sp.zeros(1, 1)]


def pid_P(s: Setting, rho_: sp.Expr = rho) -> sp.Matrix:
    """(59) as 3 x 3 blocks: [[B, -rho B, 0], [-rho B, (k_P + rho k_D) I + k'_F k n n^T,
    k_I k n], [0^T, k_I k n^T, rho k_I k]]."""
    n, B = s.n, s.B
    return sp.Matrix(sp.BlockMatrix([
        [B, -rho_ * B, sp.zeros(3, 1)],
        [-rho_ * B, (k_P + rho_ * k_D) * sp.eye(3) + k_F1 * k * n * n.T, k_I * k * n],
        [sp.zeros(1, 3), k_I * k * n.T, sp.Matrix([[rho_ * k_I * k]])]]))


def pid_Q(s: Setting, delta_: sp.Expr = delta, gamma_: sp.Expr = gamma) -> sp.Matrix:
    """(61) as 3 x 3 blocks: [[B, -delta B, -gamma B n], [-delta B, (k_P + delta k_D) I +
    k'_F k n n^T, (k_I k + gamma k_D) n], [-gamma n^T B, (k_I k + gamma k_D) n^T,
    delta k_I k + gamma (k_P + k'_F k)]]."""
    n, B = s.n, s.B
    c = k_I * k + gamma_ * k_D
    return sp.Matrix(sp.BlockMatrix([
        [B, -delta_ * B, -gamma_ * B * n],
        [-delta_ * B, (k_P + delta_ * k_D) * sp.eye(3) + k_F1 * k * n * n.T, c * n],
        [-gamma_ * n.T * B, c * n.T,
         sp.Matrix([[delta_ * k_I * k + gamma_ * (k_P + k_F1 * k)]])]]))


def pid_V_dot_claimed(s: Setting, z: sp.Matrix) -> sp.Expr:
    """V' of (58)-(59) along (56)-(57), derived here (the paper omits it):
    -x'^T (k_D I - rho B) x' - rho x'^T C eps - rho k_P eps^T eps - k (rho k'_F - k_I) (n^T eps)^2.
    The cubic term rho x'^T C(x, x') eps is dominated near 0 (8): the conditions are local."""
    xd, eps = z[:3, :], z[3:6, :]
    ne = (s.n.T * eps)[0]
    return (-(xd.T * (k_D * sp.eye(3) - rho * s.B) * xd)[0] - rho * (xd.T * s.C * eps)[0]
            - rho * k_P * (eps.T * eps)[0] - k * (rho * k_F1 - k_I) * ne**2)


def pid_W_dot_claimed(s: Setting, z: sp.Matrix) -> sp.Expr:
    """W' of (60)-(61) along (56)-(57), derived here: the V' above with rho -> delta, plus
    gamma [k_D (n^T eps)^2 - (n^T eps)(n^T B x') - k_I k w^2 - w x'^T C n]."""
    xd, eps, w = z[:3, :], z[3:6, :], z[6]
    ne = (s.n.T * eps)[0]
    V = pid_V_dot_claimed(s, z).xreplace({rho: delta})
    return V + gamma * (k_D * ne**2 - ne * (s.n.T * s.B * xd)[0] - k_I * k * w**2
                        - w * (xd.T * s.C * s.n)[0])


def lyapunov_derivative(s: Setting, M: sp.Matrix, z: sp.Matrix, z_dot: sp.Matrix) -> sp.Expr:
    """d/dt (z^T M z / 2) along z' = z_dot with B' = C + C^T (7)."""
    return time_derivative((z.T * M * z)[0] / 2, {**b_rates(s),
                                                  **dict(zip(z, z_dot, strict=True))})


def pid_mu(s: Setting, G: sp.Matrix, theta_tilde: sp.Matrix) -> sp.Matrix:
    """(63) mu = (-B^-1 G theta~, 0, 0) with theta~ = theta - theta^ (13)."""
    return sp.Matrix([-s.B.inv() * G * theta_tilde, sp.zeros(4, 1)])


def pid_wrong_gravity_equilibrium(s: Setting, g_tilde: sp.Matrix) -> tuple[sp.Matrix, sp.Matrix]:
    """(x^_e of (64), xi at rest): with g(x^_e) - g^(x^_e) = g_tilde, the point (64) and
    xi = xi_n n, xi_n = (n^T g~ - k_P n^T (x_d - x^_e)) / k_I, f = f_d n (65)."""
    n = s.n
    P = sp.eye(3) - n * n.T
    x_hat = n * n.T * (f_d * n + k * s.x_0) / k + P * (s.x_d - g_tilde / k_P)    # (64)
    xi_n = ((n.T * g_tilde)[0] - k_P * (n.T * (s.x_d - x_hat))[0]) / k_I
    return x_hat, xi_n * n


def pid_adaptive_W_dot(s: Setting, gamma_: sp.Expr) -> tuple[sp.Expr, sp.Expr]:
    """(W'' derived, W' of (61)) for (67) W' = z^T Q z / 2 + nu theta~^T theta~ / 2 along (48)
    with g^ = g - G theta~ (``s``: a regulation setting) and (66):
    theta^' = -(1/nu) G^T (x' - delta (Delta x + k_I k_P^-1 int Delta f)); equal
    iff the cross terms cancel, which needs gamma = delta k k_I / k_P."""
    r = 2
    G = sp.Matrix(3, r, lambda i, j: sp.Symbol(f"Gm{i}{j}", real=True))
    th_t = vec("tht", r)
    z, z_dot = pid_z_rates(s, g_hat=s.g - G * th_t)                  # g^ = G theta^
    _, _, _, inverse = pid_state(s)
    x, xi = vec("x").xreplace(inverse), vec("xi").xreplace(inverse)
    x_dot = z[:3, :]
    theta_hat_dot = -G.T * (x_dot - delta * ((s.x_d - x) + k_I / k_P * xi)) / nu   # (66)
    Wp = (z.T * pid_Q(s, delta, gamma_) * z)[0] / 2 + nu * (th_t.T * th_t)[0] / 2
    rates = {**b_rates(s), **dict(zip(z, z_dot, strict=True)),
             **dict(zip(th_t, -theta_hat_dot, strict=True))}
    return time_derivative(Wp, rates), pid_W_dot_claimed(s, z).xreplace({gamma: gamma_})


def pid_hurwitz(gains: Gains, stiffness: object, m: object) -> list[sp.Basic]:
    """N&S for (56)-(57) linearised at the equilibrium with B(x_e) = m I (C x' is quadratic
    and drops): tangent m s^2 + k_D s + k_P, normal m s^3 + k_D s^2 + (k_P + k'_F k) s + k_I k
    Hurwitz. Depends on k and m."""
    s_ = sp.Symbol("s")
    sub = _values(gains, {k: stiffness, m_d: m})
    tangent = hurwitz_conditions((m_d * s_**2 + k_D * s_ + k_P).xreplace(sub), s_)
    normal = hurwitz_conditions(normal_polynomial(s_).xreplace({k_F: k_F1}).xreplace(sub), s_)
    return _positive([*tangent, *normal])


def pid_asymptotic_conditions(gains: Gains, stiffness: object, rho_: object,
                              lambda_M: object) -> list[sp.Basic]:
    """Sufficient for local asymptotic stability (V of (58)-(59), LaSalle): P > 0 and the
    quadratic part of -V' > 0 in (x', eps) for every B with B <= lambda_M I (5); N&S for that
    certificate over that set of B (B = lambda_M I is the worst case of each):
    k_D - rho lambda_M, rho k_P, rho k_P + k (rho k'_F - k_I)            (-V')
    k_P + rho k_D - rho^2 lambda_M, rho (k_P + rho k_D - rho^2 lambda_M + k'_F k) - k_I k  (P)
    with rho > 0."""
    sub = _values(gains, {k: stiffness, rho: rho_})
    lM = sp.sympify(lambda_M)
    a = k_P + rho * k_D - rho**2 * lM
    conds = [rho, k_D - rho * lM, rho * k_P, rho * k_P + k * (rho * k_F1 - k_I),
             a, rho * (a + k_F1 * k) - k_I * k]
    return _positive([c.xreplace(sub) for c in conds])


def pid_asymptotic_gain_condition(gains: Gains, lambda_M: object) -> list[sp.Basic]:
    """k_D (1 + k_F) > k_I lambda_M (with k_P, k_D, k_I > 0): N&S for a rho in
    [k_I / k'_F, k_D / lambda_M) satisfying ``pid_asymptotic_conditions`` at every k > 0;
    so sufficient for local asymptotic stability, independent of k and of k_P (the paper's
    remark after (61)), dependent on lambda_M (5)."""
    sub = _values(gains)
    return _positive([k_P.xreplace(sub), k_D.xreplace(sub), k_I.xreplace(sub),
                      (k_D * k_F1 - k_I * sp.sympify(lambda_M)).xreplace(sub)])


def pid_asymptotic_rho(gains: Gains, lambda_M: float) -> float:
    """A rho witnessing ``pid_asymptotic_gain_condition``: the midpoint of
    [k_I / k'_F, k_D / lambda_M)."""
    g = {key: float(v) for key, v in gains.items()}   # type: ignore[arg-type]
    return 0.5 * (g["k_I"] / (1 + g["k_F"]) + g["k_D"] / lambda_M)


B_SCALAR = sp.Symbol("b", positive=True)


def pid_exponential_matrices(b: sp.Expr = B_SCALAR) -> tuple[sp.Matrix, sp.Matrix, sp.Matrix]:
    """(Q, -W' quadratic part, z) at B = b I, C = 0 and n = e_3 (B = b I makes both invariant
    under rotations of the plane's frame, so n = e_3 loses nothing)."""
    s = Setting(b * sp.eye(3), sp.zeros(3, 3), vec("g"), sp.eye(3), vec("x0_"), vec("xd"),
                sp.zeros(3, 1), sp.zeros(3, 1))
    z = sp.Matrix([*vec("xdot"), *vec("eps"), sp.Symbol("w", real=True)])
    return pid_Q(s), quadratic_form_matrix(-pid_W_dot_claimed(s, z), list(z)), z


def pid_exponential_conditions(gains: Gains, stiffness: object, delta_: object,
                               gamma_: object, b: object) -> list[sp.Basic]:
    """Q (61) > 0 and the quadratic part of -W' > 0 at B = b I (Sylvester on the tangent and
    normal blocks): N&S for W to certify local exponential stability at that B; for a B(x)
    between lambda_m I and lambda_M I only sufficient when checked numerically on B(x)
    (``is_positive_definite``). Involves k_P and k."""
    sub = _values(gains, {k: stiffness, delta: delta_, gamma: gamma_, B_SCALAR: b})
    return _positive([c.xreplace(sub) for c in _pid_exponential_minors()])


@functools.cache
def _pid_exponential_minors() -> tuple[sp.Expr, ...]:
    Q, Wd, _ = pid_exponential_matrices(B_SCALAR)
    order = [0, 3, 1, 4, 2, 5, 6]             # (x'_1, eps_1), (x'_2, eps_2), (x'_n, eps_n, w)
    conds: list[sp.Expr] = []
    for M in (Q, Wd):
        Mp = M.extract(order, order)
        for block in (Mp[:2, :2], Mp[4:, 4:]):
            conds += sylvester_conditions(block)
    return tuple(conds)


# --- 5.2 output feedback (68)-(83) -------------------------------------------------------------

def output_feedback_state(s: Setting, printed_73: bool = False
                          ) -> tuple[sp.Matrix, sp.Matrix, dict[sp.Symbol, sp.Expr]]:
    """(z', z' rates, substitutions): the law (69) with v' = -alpha v + beta x' (68),
    phi' = -alpha phi + beta Delta f (70), on (1), (14), g^ = g, mapped to z' = (e', e, v, y)
    (76), e = epsilon (50), y of (73) (``printed_73``: with + k_P d n as printed); on the
    manifold of (71), phi = (beta Delta f + K v) / alpha, and with the in-plane integral 0."""
    x, x_dot, xi, v, phi = vec("x"), vec("xdot"), vec("xi"), vec("v"), vec("phi")
    n = s.n
    Df = f_d * n - s.force(x)
    u = (k_P * (s.x_d - x) - k_D * v + s.g + f_d * n + k_F * Df + k_I * xi
         - k_phi * phi)                                                            # (69)
    rates = sp.Matrix([x_dot, plant_acceleration(s, x, x_dot, u), Df,
                       -alpha * v + beta * x_dot, -alpha * phi + beta * Df])
    orig = sp.Matrix([x, x_dot, xi, v, phi])
    sign = 1 if printed_73 else -1
    y_of = (n.T * (k_F1 * Df + k_I * xi - k_phi * phi + sign * k_P * s.d * n))[0]   # (73)
    z_of = sp.Matrix([-x_dot, s.x_e - x, v, sp.Matrix([y_of])])
    z = sp.Matrix([*vec("ed"), *vec("e"), *vec("vz"), sp.Symbol("y", real=True)])
    ed, e, vz, y = z[:3, :], z[3:6, :], z[6:9, :], z[9]
    x_s = s.x_e - e
    Df_s = f_d * n - s.force(x_s)
    phi_s = (beta * Df_s + s.K * vz) / alpha                                      # (71)
    xi_n = (y - (n.T * (k_F1 * Df_s - k_phi * phi_s + sign * k_P * s.d * n))[0]) / k_I
    subs = {**dict(zip(x, x_s, strict=True)), **dict(zip(x_dot, -ed, strict=True)),
            **dict(zip(xi, xi_n * n, strict=True)), **dict(zip(v, vz, strict=True)),
            **dict(zip(phi, phi_s, strict=True))}
    return z, (z_of.jacobian(orig) * rates).xreplace(subs), subs


def filter_mismatch_rate() -> tuple[sp.Matrix, sp.Matrix]:
    """(q', -alpha q) for q = phi' + K v (the defect of (71)) under (68), (70), (14): q' =
    -alpha q, so (71) holds for all t iff q(0) = beta Delta f(0) - alpha phi(0) + K v(0) = 0."""
    s = generic(tracking=False)
    x, x_dot, v, phi = vec("x"), vec("xdot"), vec("v"), vec("phi")
    Df = f_d * s.n - s.force(x)
    rates = {**dict(zip(x, x_dot, strict=True)),
             **dict(zip(v, -alpha * v + beta * x_dot, strict=True)),
             **dict(zip(phi, -alpha * phi + beta * Df, strict=True))}
    q = (-alpha * phi + beta * Df) + s.K * v
    return time_derivative(q, rates), -alpha * q


def output_feedback_H(s: Setting) -> sp.Matrix:
    """(78) (10 x 10)."""
    B_inv, n, I3, O3 = s.B.inv(), s.n, sp.eye(3), sp.zeros(3, 3)
    z31 = sp.zeros(3, 1)
    return sp.Matrix(sp.BlockMatrix([
        [-B_inv * s.C, -k_P * B_inv, k_D * B_inv, -B_inv * n],
        [I3, O3, O3, z31], [-beta * I3, O3, -alpha * I3, z31],
        [k * k_F1 * n.T, k * k_I * n.T, k * k_phi * n.T, sp.zeros(1, 1)]]))


def output_feedback_S(s: Setting) -> sp.Matrix:
    """(80) with rho_1 = k_I / k'_F (81), rho_2 = k_D / k_P (82)."""
    B, r1, r2, I3, O3 = s.B, k_I / k_F1, k_D / k_P, sp.eye(3), sp.zeros(3, 3)
    z31 = sp.zeros(3, 1)
    return sp.Matrix(sp.BlockMatrix([
        [B, r1 * B, r1 * r2 * B, z31], [r1 * B, k_P * I3, O3, z31],
        [r1 * r2 * B, O3, k_D / beta * I3, z31],
        [z31.T, z31.T, z31.T, sp.Matrix([[1 / (k_F1 * k)]])]]))


def output_feedback_V_dot_claimed(s: Setting, z: sp.Matrix) -> sp.Expr:
    """V'' of (79)-(80) along (77)-(78) with k_phi = rho_2 k_I (83), derived here:
    -rho_1 (beta rho_2 - 1) e'^T B e' - rho_1 k_P e^T e - k_D (alpha / beta - rho_1 rho_2) v^T v
    - alpha rho_1 rho_2 e'^T B v + rho_1 e'^T C (e + rho_2 v) (the last cubic, local); y does
    not appear (LaSalle)."""
    ed, e, v = z[:3, :], z[3:6, :], z[6:9, :]
    r1, r2 = k_I / k_F1, k_D / k_P
    return (-r1 * (beta * r2 - 1) * (ed.T * s.B * ed)[0] - r1 * k_P * (e.T * e)[0]
            - k_D * (alpha / beta - r1 * r2) * (v.T * v)[0]
            - alpha * r1 * r2 * (ed.T * s.B * v)[0] + r1 * (ed.T * s.C * (e + r2 * v))[0])


def output_feedback_hurwitz(gains: Gains, stiffness: object, m: object, alpha_: object,
                            beta_: object) -> list[sp.Basic]:
    """N&S for (77)-(78) linearised at B(x_e) = m I with k_phi of (83): tangent
    (m s^2 + k_P)(s + alpha) + k_D beta s, normal s (s + alpha)(m s^2 + k_P) + k_D beta s^2 +
    k ((k'_F s + k_I)(s + alpha) - k_phi beta s) Hurwitz."""
    sub = _values(gains, {k: stiffness, m_d: m, alpha: alpha_, beta: beta_})
    return _positive([c.xreplace(sub) for c in _output_feedback_minors()])


@functools.cache
def _output_feedback_minors() -> tuple[sp.Expr, ...]:
    s_ = sp.Symbol("s")
    tangent, normal = output_feedback_polynomials(s_)
    return (*hurwitz_conditions(tangent, s_), *hurwitz_conditions(normal, s_))


def output_feedback_polynomials(s_: sp.Symbol) -> tuple[sp.Expr, sp.Expr]:
    """The tangent and normal factors of det(s I - H) at B = m_d I, k_phi = k_D k_I / k_P."""
    kphi = k_D * k_I / k_P
    tangent = sp.expand((m_d * s_**2 + k_P) * (s_ + alpha) + k_D * beta * s_)
    normal = sp.expand(s_ * (s_ + alpha) * (m_d * s_**2 + k_P) + k_D * beta * s_**2
                       + k * ((k_F1 * s_ + k_I) * (s_ + alpha) - kphi * beta * s_))
    return tangent, normal


def output_feedback_necessary(gains: Gains, alpha_: object, beta_: object) -> list[sp.Basic]:
    """Necessary for -V'' > 0 (quadratic part) with S (80) at any B: a > 0 (e' alone) and b > 0
    (v alone), i.e. beta k_D / k_P > 1 and alpha k_P (1 + k_F) / (beta k_D k_I) > 1 (with
    k_I, k_P, k'_F > 0); input-only, so a controller can check it."""
    r1, r2 = k_I / k_F1, k_D / k_P
    sub = _values(gains, {alpha: alpha_, beta: beta_})
    return _positive([e.xreplace(sub) for e in (k_I, k_P, k_F1, beta * r2 - 1,
                                                alpha / (beta * r1 * r2) - 1)])


def output_feedback_conditions(gains: Gains, stiffness: object, alpha_: object,
                               beta_: object, lambda_M: object) -> list[sp.Basic]:
    """S (80) > 0 and -V'' > 0 (quadratic part in e', e, v) for every B with B <= lambda_M I:
    N&S for that certificate over that set (worst case B = lambda_M I), sufficient for local
    asymptotic stability. With a = rho_1 (beta rho_2 - 1), b = k_D (alpha / beta - rho_1 rho_2),
    c = alpha rho_1 rho_2:
      -V'':  rho_1 k_P > 0, a > 0, b > 0, 4 a b - c^2 lambda_M > 0
      S:     k'_F k > 0, k_P - rho_1^2 lambda_M > 0,
             k_P k_D / beta - lambda_M rho_1^2 (k_P rho_2^2 + k_D / beta) > 0.
    k enters only through k'_F k > 0 (the paper's remark after (83))."""
    lM = sp.sympify(lambda_M)
    r1, r2 = k_I / k_F1, k_D / k_P
    a, b = r1 * (beta * r2 - 1), k_D * (alpha / beta - r1 * r2)
    c = alpha * r1 * r2
    conds = [r1 * k_P, a, b, 4 * a * b - c**2 * lM, k_F1 * k, k_P - r1**2 * lM,
             k_P * k_D / beta - lM * r1**2 * (k_P * r2**2 + k_D / beta)]
    sub = _values(gains, {k: stiffness, alpha: alpha_, beta: beta_})
    return _positive([cc.xreplace(sub) for cc in conds])


# --- numeric verdicts ------------------------------------------------------------------------

def _values(gains: Gains, extra: Mapping[sp.Symbol, object] | None = None
            ) -> dict[sp.Symbol, sp.Basic]:
    unknown = set(gains) - set(SYMBOLS)
    if unknown:
        raise KeyError(f"unknown gains {sorted(unknown)}; known {sorted(SYMBOLS)}")
    out = {SYMBOLS[name]: sp.sympify(v) for name, v in gains.items()}
    out.update({s: sp.sympify(v) for s, v in (extra or {}).items()})
    return out


def _positive(exprs: list[sp.Expr]) -> list[sp.Basic]:
    return [sp.StrictGreaterThan(sp.factor(e), 0) for e in exprs]


def holds(conditions: list[sp.Basic]) -> bool:
    """All conditions true (every symbol given a number)."""
    return all(bool(c) for c in conditions)


def numeric(M: sp.MatrixBase, values: Mapping[sp.Symbol, float]) -> np.ndarray:
    """M at numbers, as a float array."""
    return np.array(sp.Matrix(M).xreplace({s: sp.Float(v) for s, v in values.items()})
                    .evalf(), dtype=float)


def restrict(A: np.ndarray, n: np.ndarray) -> np.ndarray:
    """A (9 x 9, state (x, x', xi)) restricted to the invariant subspace (I - n n^T) xi = 0
    (the in-plane integral of Delta f is constant: Delta f_t = 0): A_r (7 x 7) in (x, x',
    n^T xi), A T = T A_r with T = diag(I, I, n). Raises if the subspace is not invariant."""
    T = np.zeros((9, 7))
    T[:6, :6] = np.eye(6)
    T[6:, 6] = n
    A_r = np.linalg.pinv(T) @ A @ T
    if not np.allclose(A @ T, T @ A_r, rtol=1e-10, atol=1e-9 * max(1.0, np.abs(A).max())):
        raise ValueError("(I - n n^T) xi = 0 is not invariant under A")
    return A_r


def pid_F_numeric(gains: Mapping[str, float], stiffness: float, B: np.ndarray,
                  n: np.ndarray) -> np.ndarray:
    """(57) at x' = 0 (C = 0) in numpy: the linearisation of (56) at the equilibrium with
    B = B(x_e); for gain-region grids (``pid_F`` is the derived, symbolic one)."""
    kP, kD, kF1, kI = gains["k_P"], gains["k_D"], 1 + gains["k_F"], gains["k_I"]
    Bi = np.linalg.inv(B)
    F = np.zeros((7, 7))
    F[:3, :3] = -kD * Bi
    F[:3, 3:6] = Bi @ (kP * np.eye(3) + kF1 * stiffness * np.outer(n, n))
    F[:3, 6] = kI * stiffness * Bi @ n
    F[3:6, :3] = -np.eye(3)
    F[6, 3:6] = n
    return F


def output_feedback_H_numeric(gains: Mapping[str, float], stiffness: float, B: np.ndarray,
                              n: np.ndarray, alpha_: float, beta_: float) -> np.ndarray:
    """(78) at e' = 0 (C = 0) with k_phi of (83), in numpy."""
    kP, kD, kF1, kI = gains["k_P"], gains["k_D"], 1 + gains["k_F"], gains["k_I"]
    Bi, I3 = np.linalg.inv(B), np.eye(3)
    H = np.zeros((10, 10))
    H[:3, 3:6], H[:3, 6:9], H[:3, 9] = -kP * Bi, kD * Bi, -Bi @ n
    H[3:6, :3] = I3
    H[6:9, :3], H[6:9, 6:9] = -beta_ * I3, -alpha_ * I3
    H[9, :3], H[9, 3:6], H[9, 6:9] = (stiffness * kF1 * n, stiffness * kI * n,
                                      stiffness * kD * kI / kP * n)
    return H


def is_stable_inverse_dynamics(gains: Gains, stiffness: float) -> bool:
    """(23) exponentially stable (N&S; exact model, any B and n)."""
    return holds(inverse_dynamics_hurwitz(gains, stiffness))


def is_stable_passivity(gains: Gains, stiffness: float) -> bool:
    """(28), (42)-(43) with known parameters: e, Delta x_t, Delta f_n -> 0 (N&S)."""
    return holds(passivity_hurwitz(gains, stiffness))


def is_stable_pid(gains: Mapping[str, float], stiffness: float, B: np.ndarray,
                  n: np.ndarray) -> bool:
    """(48) locally exponentially stable at an equilibrium where B(x_e) = B (N&S: the
    linearisation (57) Hurwitz)."""
    return is_stable(pid_F_numeric(gains, stiffness, B, n))


def is_stable_output_feedback(gains: Mapping[str, float], stiffness: float, B: np.ndarray,
                              n: np.ndarray, alpha_: float, beta_: float) -> bool:
    """(69) with (68), (70), (83) locally exponentially stable at B(x_e) = B (N&S)."""
    return is_stable(output_feedback_H_numeric(gains, stiffness, B, n, alpha_, beta_))


def is_stable(A: np.ndarray) -> bool:
    """Every eigenvalue of A in Re < 0."""
    return bool(np.max(np.linalg.eigvals(A).real) < 0)


def is_positive_definite(M: np.ndarray) -> bool:
    return bool(np.min(np.linalg.eigvalsh((M + M.T) / 2)) > 0)


__all__ = ["B_SCALAR", "READINGS", "SYMBOLS", "Setting", "b_rates", "contact_frame",
           "christoffel", "filter_mismatch_rate",
           "generic", "holds", "inverse_dynamics_claims", "inverse_dynamics_for_every_k",
           "inverse_dynamics_hurwitz", "inverse_dynamics_law", "inverse_dynamics_state_space",
           "inverse_dynamics_unforced", "is_positive_definite", "is_stable",
           "is_stable_inverse_dynamics", "is_stable_output_feedback", "is_stable_passivity",
           "is_stable_pid", "normal_dynamics_hurwitz", "output_feedback_H_numeric",
           "pid_F_numeric",
           "lyapunov_derivative", "normal_polynomial", "numeric", "output_feedback_H",
           "output_feedback_S", "output_feedback_V_dot_claimed", "output_feedback_conditions",
           "output_feedback_hurwitz", "output_feedback_necessary", "output_feedback_polynomials",
           "output_feedback_state",
           "parameter_linear_model", "restrict", "passivity_V_dot", "passivity_claims",
           "passivity_hurwitz", "passivity_law", "passivity_pi_hurwitz",
           "pi_force_compensator", "passivity_polynomial", "passivity_reference",
           "passivity_state_space", "pid_F", "pid_F_printed_rows", "pid_P", "pid_Q",
           "pid_V_dot_claimed", "pid_W_dot_claimed", "pid_adaptive_W_dot",
           "pid_asymptotic_conditions", "pid_asymptotic_gain_condition", "pid_asymptotic_rho",
           "pid_exponential_conditions", "pid_exponential_matrices", "pid_hurwitz", "pid_law",
           "pid_mu", "pid_state", "pid_wrong_gravity_equilibrium", "pid_z_rates",
           "plant_acceleration", "symmetric", "transfer_functions", "vec"]
