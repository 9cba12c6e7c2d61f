"""Theorems 1-3 of paper 001 (Cole) in sympy: the law (24) applied to a constrained plant
derived on its own gives (19) and (23).

The plant is not the law's (15): it is Lagrange's equations with a multiplier mu for the
constraint X(q) = phi(u), the surface parameters u being massless coordinates,

    d/dt dL/dq' - dL/dq = tau - J^T mu        (the robot, L = T - V)
    J_r^T mu = 0                               (u is massless: the surface is frictionless)
    d^2/dt^2 (X(q) - phi(u)) = 0               (the constraint at acceleration level)

solved as one linear system for (q'', u'', mu); lambda = (B^T B)^-1 B^T mu. ``theorem3``
substitutes tau of (24) (built from the model as the controller knows it: H = J^-1 J_r (14),
N_cal (13), tau_n (20)) and returns residuals that vanish identically, for free symbols
q, q', u, u', u_d, u_d', u_d'', lambda_d, int e_f and the gains:

- "(19)": u'' - (u_d'' + k_v e_r' + k_p e_r), i.e. e_r'' + k_v e_r' + k_p e_r = 0;
- "(23)": lambda - (lambda_d + k_f int e_f), i.e. e_f + k_f int e_f = 0;
- "mu = B lambda": the plant's multiplier lies in the span of the law's B.

These would fail if the law or the model were wrong: ``theorem3(..., perturb=...)`` flips one
sign of the law (``PERTURBATIONS``) and the residuals do not vanish (tests/test_proofs.py).

Robots and surfaces: ``planar_2r`` (two revolute links in the vertical plane, point masses at
the link ends, X = tip position, m = n = 2; its plant is built from T, V and X(q) by sympy
differentiation), ``circle`` and ``line`` (r = 1 curves in the plane), and ``generic_2``
(arbitrary symbols for M symmetric, N, J, J'q', J_r, J_r'u'; B = J_r rotated by 90 degrees;
its plant is the same Lagrange form with those symbols), which covers every 2-DoF robot and
curve.

Consistency checks (true by construction of the law's own algebra, kept as such):
``consistency`` gives "(17)" (the law's error equation with the sign of docs/errata.md),
"(17) as printed" (nonzero: the erratum) and "(18)" (H^T J^T B = J_r^T B = 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from .closed_loop import trig_remainder

PERTURBATIONS = ("k_v", "tau_n", "N_cal")


@dataclass(frozen=True)
class Robot2:
    q: sp.Matrix
    q_dot: sp.Matrix
    M: sp.Matrix
    N: sp.Matrix
    J: sp.Matrix
    J_dot_q_dot: sp.Matrix
    T: sp.Expr | None = None  # kinetic and potential energy and X(q), for the plant
    V: sp.Expr | None = None
    X: sp.Matrix | None = None


@dataclass(frozen=True)
class Surface:
    u: sp.Matrix
    ud: sp.Matrix
    J_r: sp.Matrix
    J_r_dot_u_dot: sp.Matrix
    B: sp.Matrix
    phi: sp.Matrix | None = None


def _velocity_product(f: sp.Matrix, x: sp.Matrix, xd: sp.Matrix) -> sp.Matrix:
    """d/dt (df/dx x') at x'' = 0: (d/dx (df/dx x')) x'."""
    return (f.jacobian(x) * xd).jacobian(x) * xd


def planar_2r() -> Robot2:
    """Point masses m1, m2 at the ends of links l1, l2; gravity g along -y."""
    q1, q2, qd1, qd2 = sp.symbols("q1 q2 qd1 qd2", real=True)
    m1, m2, l1, l2, g = sp.symbols("m1 m2 l1 l2 g", positive=True)
    q, q_dot = sp.Matrix([q1, q2]), sp.Matrix([qd1, qd2])
    p1 = sp.Matrix([l1 * sp.cos(q1), l1 * sp.sin(q1)])
    p2 = p1 + sp.Matrix([l2 * sp.cos(q1 + q2), l2 * sp.sin(q1 + q2)])
    J1, J2 = p1.jacobian(q), p2.jacobian(q)
    M = (m1 * J1.T * J1 + m2 * J2.T * J2).applyfunc(sp.simplify)
    V = g * (m1 * p1[1] + m2 * p2[1])
    M_dot = sum((M.diff(qk) * qdk for qk, qdk in zip(q, q_dot, strict=True)), sp.zeros(2, 2))
    T_M = (q_dot.T * M * q_dot)[0] / 2
    N = (M_dot * q_dot - sp.Matrix([T_M]).jacobian(q).T + sp.Matrix([V]).jacobian(q).T)
    # the plant's kinetic energy from the point velocities, not from M
    v1, v2 = J1 * q_dot, J2 * q_dot
    T = (m1 * (v1.T * v1)[0] + m2 * (v2.T * v2)[0]) / 2
    return Robot2(q, q_dot, M, N.applyfunc(sp.simplify), J2,
                  _velocity_product(p2, q, q_dot), T, V, p2)


def _curve(phi: sp.Matrix, u: sp.Symbol, ud: sp.Symbol) -> Surface:
    uu, uud = sp.Matrix([u]), sp.Matrix([ud])
    J_r = phi.jacobian(uu)
    B = sp.Matrix([-J_r[1], J_r[0]]).applyfunc(sp.simplify)
    return Surface(uu, uud, J_r, _velocity_product(phi, uu, uud), B, phi)


def circle() -> Surface:
    """X = c + rho (cos u, sin u); B the tangent rotated by 90 degrees (the inward normal)."""
    u, ud, rho = sp.symbols("u ud rho", real=True)
    cx, cy = sp.symbols("c_x c_y", real=True)
    return _curve(sp.Matrix([cx + rho * sp.cos(u), cy + rho * sp.sin(u)]), u, ud)


def line() -> Surface:
    """X = p0 + u (cos beta, sin beta)."""
    u, ud, beta = sp.symbols("u ud beta", real=True)
    x0, y0 = sp.symbols("x_0 y_0", real=True)
    return _curve(sp.Matrix([x0 + u * sp.cos(beta), y0 + u * sp.sin(beta)]), u, ud)


def generic_2() -> tuple[Robot2, Surface]:
    """Every entry a free symbol: the proof holds for any 2-DoF robot and curve."""
    m11, m12, m22 = sp.symbols("m11 m12 m22", real=True)
    J = sp.Matrix(2, 2, sp.symbols("j11 j12 j21 j22", real=True))
    a, b = sp.symbols("a b", real=True)
    robot = Robot2(sp.Matrix(sp.symbols("q1 q2")), sp.Matrix(sp.symbols("qd1 qd2")),
                   sp.Matrix([[m11, m12], [m12, m22]]), sp.Matrix(sp.symbols("n1 n2")), J,
                   sp.Matrix(sp.symbols("jd1 jd2")))
    surface = Surface(sp.Matrix([sp.Symbol("u")]), sp.Matrix([sp.Symbol("ud")]),
                      sp.Matrix([a, b]), sp.Matrix(sp.symbols("jrd1 jrd2")),
                      sp.Matrix([-b, a]))
    return robot, surface


@dataclass(frozen=True)
class _Symbols:
    u_d: sp.Matrix
    u_dot_d: sp.Matrix
    u_ddot_d: sp.Matrix
    lambda_d: sp.Matrix
    integral: sp.Matrix
    k_p: sp.Symbol
    k_v: sp.Symbol
    k_f: sp.Symbol


def _symbols(r: int, k: int) -> _Symbols:
    u_d, u_dot_d, u_ddot_d = (sp.Matrix(sp.symbols(f"{n}0:{r}", real=True))
                              for n in ("u_d", "u_dot_d", "u_ddot_d"))
    return _Symbols(u_d, u_dot_d, u_ddot_d, sp.Matrix(sp.symbols(f"lambda_d0:{k}", real=True)),
                    sp.Matrix(sp.symbols(f"I0:{k}", real=True)),
                    *sp.symbols("k_p k_v k_f", positive=True))


def control_law(robot: Robot2, surface: Surface, s: _Symbols, perturb: str | None = None
                ) -> sp.Matrix:
    """tau of (24): M H (u_d'' + k_v e_r' + k_p e_r) + N_cal + J^T B (lambda_d + k_f I).
    ``perturb`` flips the sign of one term (one of ``PERTURBATIONS``)."""
    sign = {name: (-1 if name == perturb else 1) for name in PERTURBATIONS}
    M, J, B = robot.M, robot.J, surface.B
    J_inv = J.inv()
    H = J_inv * surface.J_r                                                     # (14)
    N_cal = (M * J_inv * (surface.J_r_dot_u_dot - robot.J_dot_q_dot)
             + sign["N_cal"] * robot.N)                                         # (13)
    e_r, e_rd = s.u_d - surface.u, s.u_dot_d - surface.ud
    w = s.u_ddot_d + sign["k_v"] * s.k_v * e_rd + s.k_p * e_r
    tau_n = sign["tau_n"] * J.T * B * (s.lambda_d + s.k_f * s.integral)         # (20)
    return M * H * w + N_cal + tau_n                                            # (24)


def constrained_plant(robot: Robot2, surface: Surface, tau: sp.Matrix, qdd: sp.Matrix,
                      udd: sp.Matrix, mu: sp.Matrix) -> sp.Matrix:
    """The plant of the module docstring as A x - b (n + r + m rows) at x = (q'', u'', mu)
    under tau (Lagrange's equations with a multiplier)."""
    q, qd = robot.q, robot.q_dot
    if robot.T is not None and robot.V is not None and robot.X is not None:
        T, V = sp.Matrix([robot.T]), sp.Matrix([robot.V])
        dT_dqd = T.jacobian(qd).T
        lagrange = (dT_dqd.jacobian(qd) * qdd + dT_dqd.jacobian(q) * qd
                    - T.jacobian(q).T + V.jacobian(q).T)
        J_X = robot.X.jacobian(q)
        X_ddot = J_X * qdd + _velocity_product(robot.X, q, qd)
    else:  # the generic robot: its equations of motion are the symbols themselves
        lagrange, J_X = robot.M * qdd + robot.N, robot.J
        X_ddot = J_X * qdd + robot.J_dot_q_dot
    phi_ddot = surface.J_r * udd + surface.J_r_dot_u_dot
    rows = sp.Matrix([*(lagrange - tau + J_X.T * mu), *(surface.J_r.T * mu),
                      *(X_ddot - phi_ddot)])
    return rows


def theorem3(robot: Robot2, surface: Surface, perturb: str | None = None
             ) -> dict[str, sp.Matrix]:
    """The plant's rows A x - b at the claimed solution x = (q'', u'' = u_d'' + k_v e_r' +
    k_p e_r, mu = B (lambda_d + k_f I)) under tau of (24), q'' from the constraint rows
    (J q'' = J_r u'' + J_r' u' - J' q'). Each must vanish identically; with A nonsingular
    (det ``kkt_matrix`` not identically zero) the plant's unique (u'', lambda) is then the
    claimed one: (19) and (23). Keys: "robot" (Lagrange rows), "frictionless" (J_r^T mu),
    "constraint"."""
    n, r, k = robot.q.shape[0], surface.u.shape[0], surface.B.shape[1]
    s = _symbols(r, k)
    tau = control_law(robot, surface, s, perturb)
    w = s.u_ddot_d + s.k_v * (s.u_dot_d - surface.ud) + s.k_p * (s.u_d - surface.u)
    mu = surface.B * (s.lambda_d + s.k_f * s.integral)
    qdd = robot.J.inv() * (surface.J_r * w + surface.J_r_dot_u_dot - robot.J_dot_q_dot)
    rows = constrained_plant(robot, surface, tau, qdd, w, mu)
    rows = rows.applyfunc(trig_remainder)
    return {"robot": rows[:n, :], "frictionless": rows[n:n + r, :], "constraint": rows[n + r:, :]}


def kkt_matrix(robot: Robot2, surface: Surface) -> sp.Matrix:
    """A of the plant's linear system in (q'', u'', mu)."""
    n, r, m = robot.q.shape[0], surface.u.shape[0], surface.J_r.shape[0]
    x = [sp.Matrix(sp.symbols(f"{p}0:{d}", real=True)) for p, d in (("qdd", n), ("udd", r),
                                                                     ("mu", m))]
    rows = constrained_plant(robot, surface, sp.zeros(n, 1), *x)
    return rows.jacobian(sp.Matrix([*x[0], *x[1], *x[2]]))


def consistency(robot: Robot2, surface: Surface) -> dict[str, sp.Matrix]:
    """The law's own algebra (true by construction): (15)'s residual at the law's (u'', lambda)
    rearranged as (17), with the corrected and the printed sign, and (18)."""
    r, k = surface.u.shape[0], surface.B.shape[1]
    s = _symbols(r, k)
    lam = sp.Matrix(sp.symbols(f"lambda0:{k}", real=True))
    udd = sp.Matrix(sp.symbols(f"udd0:{r}", real=True))
    M, J, B = robot.M, robot.J, surface.B
    J_inv = J.inv()
    H = J_inv * surface.J_r
    N_cal = M * J_inv * (surface.J_r_dot_u_dot - robot.J_dot_q_dot) + robot.N
    e_r, e_rd = s.u_d - surface.u, s.u_dot_d - surface.ud
    tau_n = J.T * B * (s.lambda_d + s.k_f * s.integral)
    tau = control_law(robot, surface, s)
    residual_15 = M * H * udd + N_cal - tau + J.T * B * lam
    e_rdd = s.u_ddot_d - udd
    motion = M * H * (e_rdd + s.k_v * e_rd + s.k_p * e_r)
    return {"(17)": (motion - (J.T * B * lam - tau_n) + residual_15).applyfunc(sp.simplify),
            "(17) as printed": (motion - (tau_n - J.T * B * lam)
                                + residual_15).applyfunc(sp.simplify),
            "(18)": (H.T * J.T * B).applyfunc(sp.simplify)}


__all__ = ["PERTURBATIONS", "Robot2", "Surface", "circle", "consistency", "constrained_plant",
           "control_law", "generic_2", "kkt_matrix", "line", "planar_2r", "theorem3",
           "trig_remainder"]
