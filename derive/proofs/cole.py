"""Theorems 1-3 of paper 001 (Cole) in sympy: (24) substituted into (15) gives (19) and (23).

``planar_2r`` is a small robot in closed form (two revolute links in the vertical plane, point
masses at the link ends, X = tip position, m = n = 2); ``circle`` a constraint surface on it
(r = 1, X = c + rho (cos u, sin u), B the outward normal). ``generic_2`` replaces the robot by
arbitrary symbols (M symmetric, J, N, J'q' and the surface's J_r, J_r'u' free, B = J_r rotated
by 90 degrees), which proves the algebra for every 2-DoF robot and surface.

``theorem3`` builds the control law (24) with H = J^-1 J_r (14) and N_cal (13), solves the
constrained dynamics (15) M H u'' + N_cal = tau - J^T B lambda for (u'', lambda), and returns
the residuals that must vanish identically:

- "(19)": u'' - (u_d'' + k_v e_r' + k_p e_r);
- "(23)": lambda - (lambda_d + k_f I) with I = int e_f, i.e. e_f + k_f int e_f = 0;
- "(17)": M H (e_r'' + k_v e_r' + k_p e_r) - (J^T B lambda - tau_n) + (residual of (15)); the
  transcription prints the right-hand side as tau_n - J^T B lambda (docs/errata.md);
- "(18)": H^T J^T B, the projection that removes the force from the motion equation.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp


@dataclass(frozen=True)
class Robot2:
    q: sp.Matrix
    q_dot: sp.Matrix
    M: sp.Matrix
    N: sp.Matrix
    J: sp.Matrix
    J_dot_q_dot: sp.Matrix


@dataclass(frozen=True)
class Surface:
    u: sp.Matrix
    ud: sp.Matrix
    J_r: sp.Matrix
    J_r_dot_u_dot: sp.Matrix
    B: sp.Matrix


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
    T = (q_dot.T * M * q_dot)[0] / 2
    N = (M_dot * q_dot - sp.Matrix([T]).jacobian(q).T + sp.Matrix([V]).jacobian(q).T)
    J_dot_q_dot = (J2 * q_dot).jacobian(q) * q_dot
    return Robot2(q, q_dot, M.applyfunc(sp.simplify), N.applyfunc(sp.simplify), J2, J_dot_q_dot)


def circle() -> Surface:
    u, ud, rho = sp.symbols("u ud rho", real=True)
    cx, cy = sp.symbols("c_x c_y", real=True)
    phi = sp.Matrix([cx + rho * sp.cos(u), cy + rho * sp.sin(u)])
    J_r = phi.jacobian(sp.Matrix([u]))
    J_r_dot_u_dot = (J_r * sp.Matrix([ud])).jacobian(sp.Matrix([u])) * sp.Matrix([ud])
    return Surface(sp.Matrix([u]), sp.Matrix([ud]), J_r, J_r_dot_u_dot,
                   sp.Matrix([sp.cos(u), sp.sin(u)]))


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


def theorem3(robot: Robot2, surface: Surface) -> dict[str, sp.Matrix]:
    r = surface.u.shape[0]
    k = surface.B.shape[1]
    u_d, u_dot_d, u_ddot_d = (sp.Matrix(sp.symbols(f"{n}0:{r}", real=True))
                        for n in ("u_d", "u_dot_d", "u_ddot_d"))
    lambda_d = sp.Matrix(sp.symbols(f"lambda_d0:{k}", real=True))
    integral = sp.Matrix(sp.symbols(f"I0:{k}", real=True))
    lam = sp.Matrix(sp.symbols(f"lambda0:{k}", real=True))
    udd = sp.Matrix(sp.symbols(f"udd0:{r}", real=True))
    k_p, k_v, k_f = sp.symbols("k_p k_v k_f", positive=True)
    M, J, B = robot.M, robot.J, surface.B
    J_inv = J.inv()
    H = J_inv * surface.J_r                                            # (14)
    N_cal = M * J_inv * (surface.J_r_dot_u_dot - robot.J_dot_q_dot) + robot.N  # (13)
    e_r, e_rd = u_d - surface.u, u_dot_d - surface.ud
    w = u_ddot_d + k_v * e_rd + k_p * e_r
    tau_n = J.T * B * (lambda_d + k_f * integral)                     # (20)
    tau = M * H * w + N_cal + tau_n                                    # (24)
    system = sp.Matrix.hstack(M * H, J.T * B)                          # (15), unknowns
    solution = system.LUsolve(tau - N_cal)                             # (u'', lambda)
    residual_15 = M * H * udd + N_cal - tau + J.T * B * lam
    e_rdd = u_ddot_d - udd
    return {
        "(19)": (solution[:r, :] - w).applyfunc(sp.simplify),
        "(23)": (solution[r:, :] - (lambda_d + k_f * integral)).applyfunc(sp.simplify),
        "(17)": (M * H * (e_rdd + k_v * e_rd + k_p * e_r) - (J.T * B * lam - tau_n)
                 + residual_15).applyfunc(sp.simplify),
        "(17) as printed": (M * H * (e_rdd + k_v * e_rd + k_p * e_r) - (tau_n - J.T * B * lam)
                            + residual_15).applyfunc(sp.simplify),
        "(18)": (H.T * J.T * B).applyfunc(sp.simplify),
    }


__all__ = ["Robot2", "Surface", "circle", "generic_2", "planar_2r", "theorem3"]
