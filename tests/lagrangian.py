"""An independent reference: Lagrange's equations in sympy for small serial chains.

T = sum_i (m_i |v_ci|^2 + w_i^T I_ci w_i) / 2 and V = -sum_i m_i g^T c_i are built from the
bodies' world poses (rotation matrices composed in sympy), with w from (dR/dt) R^T; then
M = d^2 T / dqd^2, g = dV/dq and h = M_dot q_dot - dT/dq + g. No spatial algebra, no recursion, no
Pinocchio algorithm: only the model's numbers (placements, inertias, axes).
"""

from __future__ import annotations

import numpy as np
import sympy as sp

from hybridgen.derive.models import Robot


def _rotation(axis: np.ndarray, angle: sp.Symbol) -> sp.Matrix:
    a = sp.Matrix(axis)
    K = sp.Matrix([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return sp.eye(3) + sp.sin(angle) * K + (1 - sp.cos(angle)) * K * K


def lagrangian_model(robot: Robot):
    """Functions (q, q_dot) -> M, h, g for a serial chain without continuous joints."""
    model = robot.model
    if robot.nq != robot.nv or any(int(model.parents[i]) != i - 1
                                   for i in range(1, model.njoints)):
        raise ValueError("the Lagrangian reference handles serial chains with nq = nv")
    n = robot.nv
    q = sp.Matrix(sp.symbols(f"q0:{n}"))
    q_dot = sp.Matrix(sp.symbols(f"qd0:{n}"))
    gravity = sp.Matrix(np.asarray(model.gravity.linear, dtype=float))
    R, p = sp.eye(3), sp.zeros(3, 1)
    T, V = sp.Integer(0), sp.Integer(0)
    for i, joint in enumerate(robot.joints, start=1):
        placement = model.jointPlacements[i]
        R0, p0 = sp.Matrix(placement.rotation), sp.Matrix(placement.translation)
        axis = np.asarray(joint.axis)
        p = p + R * p0
        R = R * R0
        if joint.kind == "prismatic":
            p = p + R * sp.Matrix(axis) * q[i - 1]
        else:
            R = R * _rotation(axis, q[i - 1])
        inertia = model.inertias[i]
        c = p + R * sp.Matrix(inertia.lever)
        v_c = c.jacobian(q) * q_dot
        Rdot = sum((R.diff(q[k]) * q_dot[k] for k in range(n)), sp.zeros(3, 3))
        W = Rdot * R.T
        w_body = R.T * sp.Matrix([W[2, 1], W[0, 2], W[1, 0]])
        I_c = sp.Matrix(inertia.inertia)
        T += (inertia.mass * (v_c.T * v_c)[0] + (w_body.T * I_c * w_body)[0]) / 2
        V -= inertia.mass * (gravity.T * c)[0]
    M = sp.hessian(T, q_dot)
    g = sp.Matrix([V]).jacobian(q).T
    dT_dq = sp.Matrix([T]).jacobian(q).T
    Mdot_qd = (M * q_dot).jacobian(q) * q_dot
    h = Mdot_qd - dT_dq + g
    args = (list(q), list(q_dot))
    return tuple(sp.lambdify(args, expr, "numpy", cse=True) for expr in (M, h, g))
