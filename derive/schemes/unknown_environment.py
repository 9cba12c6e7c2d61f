"""Paper 004 (Featherstone): contact with an environment of unknown dynamics.

Articulated-body model of the robot body B^r in contact with an environment body B^e, Eqs.
(1)-(4): a^r = Phi^r (f^r - f^c) + b^r, a^e = Phi^e f^c + b^e, a^r - a^e = S^c alphadot +
b^c, (S^c)^T f^c = 0, with S1 = S^c (6 x (6 - d), motion freedoms) and T2 = (S^c)^perp (6 x d).
For the robot's operational frame (LWA coordinates, ``hybridgen.derive.contact``),
Phi^r = J M^-1 J^T = Lambda_0^-1 and b^r = -Phi^r (mu_0 + p_0) (004 Sec. 4, Fig. 3a).

Generated functions:

- ``special_basis``        T1, S2 of Sec. 5 from S1, T2 and an SPD Phi^r;
- ``unknown_env_contact``  the contact force and accelerations, Eqs. (9), (10), (12);
- ``unknown_env_control``  the control law (13) -> f^r and tau, with Phi^r, b^r, T1, S2 and
                           Phi_22^r, so that the closed loop is a1^r = u_m (14) and
                           f2^c + (Phi_22^r)^-1 a2^r = u_f (15) whatever Phi^e, b^e, b^c are.

Special-basis coordinates (Table 1): motions a_i = T_i^T a, forces f_i = S_i^T f, F6 -> M6
maps Phi_ij = T_i^T Phi T_j; back: a = S1 a1 + S2 a2, f = T1 f1 + T2 f2.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as cs

from ..linalg import Cholesky, min_ratio
from ..ports import Port
from ..projections import special_basis
from ..robot import PORTS as ROBOT_PORTS
from ..robot import SymbolicRobot, make_function, operational_space, robot_symbols
from .general_contact import PORTS as CONTACT_PORTS

if TYPE_CHECKING:
    from ..task import Task


def _dims(task: Task) -> tuple[cs.SX, cs.SX]:
    if task.contact is None:
        raise ValueError(f"task '{task.name}' has no [contact] table")
    d = task.contact.rank
    return cs.SX.sym("S1", 6, 6 - d), cs.SX.sym("T2", 6, d)


def special_basis_function(task: Task) -> cs.Function:
    """special_basis(S1, T2, Phi_r) -> (T1, S2, pivot_ratio):
    T1 = Phi^-1 S1 (S1^T Phi^-1 S1)^-1, S2 = Phi T2 (T2^T Phi T2)^-1 (Sec. 5, 004)."""
    S1, T2 = _dims(task)
    Phi = cs.SX.sym("Phi_r", 6, 6)
    chol = Cholesky(Phi)
    T1, S2, pivot = special_basis(S1, T2, Phi, chol.solve(S1))
    return make_function("special_basis", {"S1": S1, "T2": T2, "Phi_r": Phi},
                         {"T1": T1, "S2": S2, "pivot_ratio": min_ratio(chol.pivot_ratio, pivot)})


def unknown_env_contact_function(task: Task) -> cs.Function:
    """unknown_env_contact(S1, T2, Phi_r, b_r, f_r, Phi_e, b_e, b_c) -> (a1_r, a2_r, f2_c, a_r,
    f_c, pivot_ratio): Eqs. (9), (10), (12) of 004, a_r = S1 a1_r + S2 a2_r, f_c = T2 f2_c
    (f1_c = 0, Eq. 8).

    f2_c (12) = (Phi22_r + Phi22_e)^-1 (Phi22_r f2_r + b2_r - b2_e - b2_c);
    a1_r (9) = Phi11_r f1_r + b1_r; a2_r (10) = Phi22_r (f2_r - f2_c) + b2_r.
    """
    S1, T2 = _dims(task)
    Phi_r, Phi_e = cs.SX.sym("Phi_r", 6, 6), cs.SX.sym("Phi_e", 6, 6)
    b_r, f_r, b_e, b_c = (cs.SX.sym(n, 6) for n in ("b_r", "f_r", "b_e", "b_c"))
    chol = Cholesky(Phi_r)
    T1, S2, pivot = special_basis(S1, T2, Phi_r, chol.solve(S1))
    Phi11 = cs.mtimes(T1.T, cs.mtimes(Phi_r, T1))
    Phi22 = cs.mtimes(T2.T, cs.mtimes(Phi_r, T2))
    Phi22_e = cs.mtimes(T2.T, cs.mtimes(Phi_e, T2))
    f1_r, f2_r = cs.mtimes(S1.T, f_r), cs.mtimes(S2.T, f_r)
    b1_r, b2_r = cs.mtimes(T1.T, b_r), cs.mtimes(T2.T, b_r)
    K = Cholesky(Phi22 + Phi22_e)
    f2_c = K.solve(cs.mtimes(Phi22, f2_r) + b2_r - cs.mtimes(T2.T, b_e) - cs.mtimes(T2.T, b_c))
    a1_r = cs.mtimes(Phi11, f1_r) + b1_r
    a2_r = cs.mtimes(Phi22, f2_r - f2_c) + b2_r
    return make_function(
        "unknown_env_contact",
        {"S1": S1, "T2": T2, "Phi_r": Phi_r, "b_r": b_r, "f_r": f_r, "Phi_e": Phi_e,
         "b_e": b_e, "b_c": b_c},
        {"a1_r": a1_r, "a2_r": a2_r, "f2_c": f2_c,
         "a_r": cs.mtimes(S1, a1_r) + cs.mtimes(S2, a2_r), "f_c": cs.mtimes(T2, f2_c),
         "pivot_ratio": min_ratio(chol.pivot_ratio, pivot, K.pivot_ratio)},
    )


def unknown_env_control_function(task: Task) -> cs.Function:
    """unknown_env_control(q, q_dot, S1, T2, u_m, u_f, tau_0) -> (tau, f_r, Phi_r, b_r, T1, S2,
    Phi_22_r, pivot_ratio): the control law (13) of 004 for the operational frame,

    f^r = (Phi^r)^-1 (S1 u_m - b^r) + T2 u_f = Lambda_0 S1 u_m + mu_0 + p_0 + T2 u_f,
    tau = J^T f^r + (1 - J^T Jbar^T) tau_0. u_m (6 - d) commands a1^r = T1^T a^r, u_f (d)
    commands f2^c + (Phi_22^r)^-1 a2^r; no environment quantity enters.
    """
    S1, T2 = _dims(task)
    robot = task.robot
    q, q_dot = robot_symbols(robot, "q", "q_dot")
    d = T2.shape[1]
    u_m, u_f = cs.SX.sym("u_m", 6 - d), cs.SX.sym("u_f", d)
    tau_0 = cs.SX.sym("tau_0", robot.nv)
    osp = operational_space(SymbolicRobot(robot, q), q_dot)
    T1, S2, pivot = special_basis(S1, T2, osp.Lambda_inv, osp.lambda_times(S1))
    f_r = osp.lambda_times(cs.mtimes(S1, u_m) + osp.bias) + cs.mtimes(T2, u_f)
    tau = osp.torque(f_r, tau_0)
    return make_function(
        "unknown_env_control",
        {"q": q, "q_dot": q_dot, "S1": S1, "T2": T2, "u_m": u_m, "u_f": u_f, "tau_0": tau_0},
        {"tau": tau, "f_r": f_r, "Phi_r": osp.Lambda_inv,
         "b_r": -osp.bias, "T1": T1, "S2": S2,
         "Phi_22_r": cs.mtimes(T2.T, cs.mtimes(osp.Lambda_inv, T2)),
         "pivot_ratio": min_ratio(osp.pivot_ratio, pivot)},
    )


DERIVATIONS = {
    "special_basis": (special_basis_function, "any"),
    "unknown_env_contact": (unknown_env_contact_function, "any"),
    "unknown_env_control": (unknown_env_control_function, "any"),
}

_A = "m/s^2, rad/s^2"
_F = "N, N m"
_PHI = "1/kg, 1/(kg m^2)"
PORTS = {
    "q": ROBOT_PORTS["q"],
    "q_dot": ROBOT_PORTS["q_dot"],
    "S1": Port("1, 1/m", "S_1 = S^c", "(3), 004", "motion freedoms of the contact (6 x (6-d))"),
    "T2": Port("1, m", "T_2 = (S^c)^⊥", "Sec. 5, 004", "constraint directions (6 x d), "
               "S1^T T2 = 0"),
    "T1": Port("various", "T_1", "Sec. 5, 004", "Phi^-1 S1 (S1^T Phi^-1 S1)^-1"),
    "S2": Port("various", "S_2", "Sec. 5, 004", "Phi T2 (T2^T Phi T2)^-1"),
    "Phi_r": Port(_PHI, "Φ^r", "(1), 004", "robot body inverse inertia, SPD (= J M^-1 J^T)",
                  checks=("symmetric",)),
    "b_r": Port(_A, "b^r", "(1), 004", "robot body bias acceleration"),
    "f_r": Port(_F, "f^r", "(13), 004", "force on the robot body (operational force)"),
    "Phi_e": Port(_PHI, "Φ^e", "(2), 004", "environment inverse inertia, SPSD, any rank",
                  checks=("symmetric",)),
    "b_e": Port(_A, "b^e", "(2), 004", "environment bias acceleration"),
    "b_c": Port(_A, "b^c", "(3), 004", "Sdot^c alpha, velocity-product term of the "
                "constraint"),
    "a1_r": Port("various", "a_1^r", "(9), 004", "robot acceleration along the freedoms, "
                 "T1^T a^r"),
    "a2_r": Port("various", "a_2^r", "(10), 004", "robot acceleration along the "
                 "constraints, T2^T a^r"),
    "f2_c": Port("various", "f_2^c", "(12), 004", "contact force coordinates, S2^T f^c"),
    "a_r": Port(_A, "a^r", "(1), 004", "robot body acceleration, S1 a1 + S2 a2"),
    "f_c": Port(_F, "f^c", "(12), 004", "contact force, T2 f2_c"),
    "u_m": Port("various", "u_m", "(13), 004", "motion control signal (6-d): commands a1^r"),
    "u_f": Port("various", "u_f", "(13), 004", "force control signal (d): commands "
                "f2^c + (Phi22^r)^-1 a2^r"),
    "tau_0": CONTACT_PORTS["tau_0"],
    "tau": Port("N m|N", "τ", "", "joint torque command"),
    "Phi_22_r": Port("various", "Φ_22^r", "(15), 004", "T2^T Phi^r T2 (d x d)"),
    "pivot_ratio": Port("1", "", "", "smallest relative Cholesky pivot; below the threshold "
                        "the call returns STATUS_SINGULAR", checks=("pivot",)),
}
