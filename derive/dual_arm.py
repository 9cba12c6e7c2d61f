"""Paper 000, Sec. 6: the combined operational-space model of two arms holding one rod through
hinges, on CasADi SX (the symbolic twin of ``hybridgen.runtime.simulation.dual_arm``).

Plücker coordinates at the world origin, linear rows first (Pinocchio's WORLD frame). Arm i
(``Robot``, operational frame = its flange) reaches the rod through G_i = [J_i  s_i] (6 x 5):
J_i the flange's WORLD Jacobian, s_i = [p_h x h; h] the hinge twist (axis h = the flange's x
axis, through p_h, ``hinge_drop`` below the flange). With E = [1_4 0], G_i^+ = (G_i^T G_i)^-1
G_i^T (guarded Cholesky) and B_i = G_i^{+T} E^T (6 x 4):

    Lambda_0 = B_l M_l B_l^T + B_r M_r B_r^T + Lambda_0o                  (000 Sec. 6, 13)
    mu_0 + p_0 = sum_i (B_i h_i - B_i M_i B_i^T c_i) + theta x* Lambda_0o theta - Lambda_0o a_g
    f = B_l tau_l + B_r tau_r,   N_b = [0; n_b],   n_b = z x h / |z x h|,
    N_b^T theta_dot = N_b^T c_l

with c_i = J_dot_i q_dot_i + s_dot_i phi_dot_i and theta = G_l [q_dot_l; phi_dot_l] the rod's
twist. Not yet registered for code generation (no task format); tests/test_dual_arm.py checks
it against the Pinocchio reference.
"""

from __future__ import annotations

import casadi as cs
import numpy as np

from .linalg import Cholesky, min_ratio
from .models import Robot
from .robot import SymbolicRobot
from .spatial import cross, skew, sx


def _world(sym: SymbolicRobot, q_dot: cs.SX) -> tuple[cs.SX, cs.SX, cs.SX, cs.SX]:
    """The flange's WORLD Jacobian (6 x nv), J_dot q_dot (6), rotation R and origin p."""
    J = sym.frame_jacobian()
    a = sym.frame_jdot_qd(q_dot)
    oMf = sym.frame_placement()
    p = oMf.p
    v_p, w = cs.mtimes(J[:3, :], q_dot), cs.mtimes(J[3:, :], q_dot)
    J_w = cs.vertcat(J[:3, :] + cs.mtimes(skew(p), J[3:, :]), J[3:, :])
    a_w = cs.vertcat(a[:3] + cross(v_p, w) + cross(p, a[3:]), a[3:])
    return J_w, a_w, oMf.R, p


def _motion_cross(v: cs.SX, s: cs.SX) -> cs.SX:
    return cs.vertcat(cross(v[3:], s[:3]) + cross(v[:3], s[3:]), cross(v[3:], s[3:]))


def rod_spatial_inertia(mass: float, inertia: np.ndarray, c: cs.SX, R: cs.SX) -> cs.SX:
    """Lambda_0o (6 x 6): the rod's spatial inertia at the origin, centre c (3), axes R."""
    C = skew(c)
    I_c = cs.mtimes(cs.mtimes(R, sx(inertia)), R.T)
    return cs.vertcat(cs.horzcat(mass * cs.SX.eye(3), -mass * C),
                      cs.horzcat(mass * C, I_c - mass * cs.mtimes(C, C)))


def build_dual_arm_model(left: Robot, right: Robot, rod_mass: float, rod_inertia: np.ndarray,
                         grip: float, hinge_drop: float) -> cs.Function:
    """``dual_arm_model``: (q_l, q_dot_l, phi_l, phi_dot_l, q_r, q_dot_r, phi_dot_r) ->
    (Lambda_0 6x6, mu_p 6, B_l 6x4, B_r 6x4, N_b 6, b_rate 1, theta 6, pivot_ratio 1); the rod
    (``rod_mass`` kg, ``rod_inertia`` 3 x 3 about its centre, kg m^2) is gripped by the left
    hinge at rod y = +``grip`` (m)."""
    ins, Lam, bias, B, G, c = {}, {}, {}, {}, {}, {}
    ratios = []
    E = np.eye(5)[:4]
    poses = {}
    for side, robot in (("left", left), ("right", right)):
        q, qd = cs.SX.sym(f"q_{side[0]}", robot.nq), cs.SX.sym(f"q_dot_{side[0]}", robot.nv)
        phi_dot = cs.SX.sym(f"phi_dot_{side[0]}")
        ins[side] = (q, qd, phi_dot)
        sym = SymbolicRobot(robot, q)
        M = sym.crba()
        h = sym.rnea(qd, None, gravity=True)
        J, a, R, p = _world(sym, qd)
        axis = R[:, 0]
        p_h = p - hinge_drop * R[:, 2]
        s = cs.vertcat(cross(p_h, axis), axis)
        Gi = cs.horzcat(J, s)
        chol = Cholesky(cs.mtimes(Gi.T, Gi))
        Bi = cs.mtimes(chol.solve(Gi.T).T, E.T)
        ratios.append(chol.pivot_ratio)
        Lam[side] = cs.mtimes(cs.mtimes(Bi, M), Bi.T)
        c[side] = a + _motion_cross(cs.mtimes(J, qd), s) * phi_dot
        bias[side] = cs.mtimes(Bi, h) - cs.mtimes(Lam[side], c[side])
        B[side], G[side], poses[side] = Bi, Gi, (R, p_h)
    phi_l = cs.SX.sym("phi_l")
    R_f, p_h = poses["left"]
    Rx = cs.vertcat(cs.horzcat(1, 0, 0), cs.horzcat(0, cs.cos(phi_l), -cs.sin(phi_l)),
                    cs.horzcat(0, cs.sin(phi_l), cs.cos(phi_l)))
    R_rod = cs.mtimes(R_f, Rx)
    centre = p_h - grip * R_rod[:, 1]
    q_l, qd_l, phid_l = ins["left"]
    theta = cs.mtimes(G["left"], cs.vertcat(qd_l, phid_l))
    I_o = rod_spatial_inertia(rod_mass, rod_inertia, centre, R_rod)
    h_o = cs.mtimes(I_o, theta)
    g = sx(np.array([0.0, 0.0, -9.81, 0.0, 0.0, 0.0]))
    bias_o = cs.vertcat(cross(theta[3:], h_o[:3]),
                        cross(theta[3:], h_o[3:]) + cross(theta[:3], h_o[:3])) - cs.mtimes(I_o, g)
    n_b = cross(sx(np.array([0.0, 0.0, 1.0])), R_rod[:, 0])
    n_b = n_b / cs.norm_2(n_b)
    N_b = cs.vertcat(cs.SX.zeros(3, 1), n_b)
    q_r, qd_r, phid_r = ins["right"]
    return cs.Function(
        "dual_arm_model",
        [q_l, qd_l, phi_l, phid_l, q_r, qd_r, phid_r],
        [Lam["left"] + Lam["right"] + I_o, bias["left"] + bias["right"] + bias_o, B["left"],
         B["right"], N_b, cs.mtimes(N_b.T, c["left"]), theta, min_ratio(*ratios)],
        ["q_l", "q_dot_l", "phi_l", "phi_dot_l", "q_r", "q_dot_r", "phi_dot_r"],
        ["Lambda_0", "mu_p", "B_l", "B_r", "N_b", "b_rate", "theta", "pivot_ratio"])
