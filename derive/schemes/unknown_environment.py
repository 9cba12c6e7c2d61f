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
                           f2^c + (Phi_22^r)^-1 a2^r = u_f (15) whatever Phi^e, b^e, b^c are;
- ``wrist_control``        the same law (13) for the end effector on a compliant wrist (Sec. 4,
                           Fig. 3b, ``[robot.wrist]``): B^r is that one rigid body, Phi^r the
                           inverse of its rigid-body inertia, b^r its gravity and
                           velocity-product acceleration, f^r the wrench through the spring and
                           damper (which the arm produces: docs/004-dynamic-contact-model.md);
- ``wrist_tick``           Fig. 3(b)'s whole tick: wrist_control's law, the deflection that
                           transmits f^r, the flange servo and the arm's computed torque.

Special-basis coordinates (Table 1): motions a_i = T_i^T a, forces f_i = S_i^T f, F6 -> M6
maps Phi_ij = T_i^T Phi T_j; back: a = S1 a1 + S2 a2, f = T1 f1 + T2 f2.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as cs
import numpy as np

from hybridgen.runtime.core.contract import ORTHOGONALITY_TOLERANCE, UNIT_NORM_TOLERANCE

from ..errors import TaskError
from ..linalg import Cholesky, min_ratio, orthogonality
from ..ports import Derivation, Derived, Port, Signature
from ..projections import special_basis
from ..robot import (
    LWA,
    PORT_Q,
    PORT_Q_DOT,
    PORT_TAU_0,
    OperationalSpace,
    SymbolicRobot,
    operational_space,
    torque_command,
)
from ..spatial import Placement, cross, sx
from ..wrist import exp6, log3, static_deflection
from .general_contact import PORT_PIVOT_RATIO, requires_contact

if TYPE_CHECKING:
    from ..task import Task

_A = "m/s^2, rad/s^2"
_F = "N, N m"
_PHI = "1/kg, 1/(kg m^2)"
# Special-basis coordinates (Table 1) carry the units of the basis columns they pair with:
_ON_S1 = "per column of S1: m/s^2 for a translational, rad/s^2 for a rotational freedom"
_ON_T2_A = "per column of T2: m/s^2 for a force, rad/s^2 for a couple direction"
_ON_T2_F = "per column of T2: N for a force, N m for a couple direction"
PORT_S1 = Port("1, 1/m", "S_1 = S^c", "(3), 004", "motion freedoms of the contact (6 x (6-d))",
               frame=LWA)
PORT_T2 = Port("1, m", "T_2 = (S^c)^⊥", "Sec. 5, 004", "constraint directions (6 x d), "
               "S1^T T2 = 0", frame=LWA)
PORT_PHI_R = Port(_PHI, "Φ^r", "(1), 004", "robot body inverse inertia, SPD (= J M^-1 J^T)",
                  frame=LWA, checks=("symmetric",))
PORT_B_R = Port(_A, "b^r", "(1), 004", "robot body bias acceleration", frame=LWA)
PORT_F_R = Port(_F, "f^r", "(13), 004", "force on the robot body (operational force)",
                frame=LWA)
PORT_T1 = Port("1, m", "T_1", "T_1 = Φ⁻¹ S_1 (S_1ᵀ Φ⁻¹ S_1)⁻¹, Sec. 5, 004",
               "Phi^-1 S1 (S1^T Phi^-1 S1)^-1: force basis with T1^T S1 = 1", frame=LWA)
PORT_S2 = Port("1, 1/m", "S_2", "S_2 = Φ T_2 (T_2ᵀ Φ T_2)⁻¹, Sec. 5, 004",
               "Phi T2 (T2^T Phi T2)^-1: motion basis with T2^T S2 = 1", frame=LWA)

PORT_ORTHOGONALITY = Port("1", "", "ORTHOGONALITY_TOLERANCE - max_ij |S1_i^T T2_j| / "
                          "(|S1_i| |T2_j|)", "S1^T T2 = 0 (Sec. 5, 004; T2 inside span(S1) "
                          "fails it): the tolerance less the largest cosine between a column "
                          "of S1 and one of T2; <= 0 returns STATUS_INVALID_INPUT",
                          checks=("condition",))


def orthogonality_condition(S1: cs.SX, T2: cs.SX) -> cs.SX:
    """The ``condition`` output of the 004 functions: > 0 iff S1^T T2 = 0 within
    ORTHOGONALITY_TOLERANCE. [S1 S2]^T [T1 T2] = 1 needs it (S1^T T2 is its (1, 2) block, and
    T1^T S2 is proportional to it), hence (14), (15); a T2 inside span(S1) (a rank-deficient
    [S1 T2]) is its extreme violation, which no pivot of S1^T Phi^-1 S1 or T2^T Phi T2 sees."""
    return orthogonality(S1, T2, ORTHOGONALITY_TOLERANCE)


def contact_dims(task: Task) -> tuple[int, int]:
    """(6 - d, d): the contact's freedoms and constraints."""
    if task.contact is None:
        raise ValueError(f"task '{task.name}' has no [contact] table")
    d = task.contact.rank
    return 6 - d, d


def build_special_basis(task: Task) -> Derived:
    """special_basis(S1, T2, Phi_r) -> (T1, S2, pivot_ratio,
    orthogonality):
    T1 = Phi^-1 S1 (S1^T Phi^-1 S1)^-1, S2 = Phi T2 (T2^T Phi T2)^-1 (Sec. 5, 004)."""
    free, d = contact_dims(task)
    sig = Signature("special_basis")
    S1 = sig.input("S1", 6, free, PORT_S1)
    T2 = sig.input("T2", 6, d, PORT_T2)
    Phi = sig.input("Phi_r", 6, 6, PORT_PHI_R)
    chol = Cholesky(Phi)
    T1, S2, pivot = special_basis(S1, T2, Phi, chol.solve(S1))
    sig.output("T1", T1, PORT_T1)
    sig.output("S2", S2, PORT_S2)
    sig.output("pivot_ratio", min_ratio(chol.pivot_ratio, pivot), PORT_PIVOT_RATIO)
    sig.output("orthogonality", orthogonality_condition(S1, T2), PORT_ORTHOGONALITY)
    return sig.function()


def build_unknown_env_contact(task: Task) -> Derived:
    """unknown_env_contact(S1, T2, Phi_r, b_r, f_r, Phi_e, b_e, b_c) -> (a1_r, a2_r, f2_c, a_r,
    f_c, pivot_ratio, orthogonality): Eqs. (9), (10), (12) of 004, a_r = S1 a1_r + S2 a2_r,
    f_c = T2 f2_c (f1_c = 0, Eq. 8).

    f2_c (12) = (Phi22_r + Phi22_e)^-1 (Phi22_r f2_r + b2_r - b2_e - b2_c);
    a1_r (9) = Phi11_r f1_r + b1_r; a2_r (10) = Phi22_r (f2_r - f2_c) + b2_r.
    """
    free, d = contact_dims(task)
    sig = Signature("unknown_env_contact")
    S1 = sig.input("S1", 6, free, PORT_S1)
    T2 = sig.input("T2", 6, d, PORT_T2)
    Phi_r = sig.input("Phi_r", 6, 6, PORT_PHI_R)
    b_r = sig.input("b_r", 6, PORT_B_R)
    f_r = sig.input("f_r", 6, PORT_F_R)
    Phi_e = sig.input("Phi_e", 6, 6, Port(_PHI, "Φ^e", "(2), 004", "environment inverse "
                                          "inertia, SPSD, any rank", frame=LWA,
                                          checks=("psd",)))
    b_e = sig.input("b_e", 6, Port(_A, "b^e", "(2), 004", "environment bias acceleration",
                                   frame=LWA))
    b_c = sig.input("b_c", 6, Port(_A, "b^c", "(3), 004", "Sdot^c alpha, velocity-product "
                                   "term of the constraint", frame=LWA))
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
    sig.output("a1_r", a1_r, Port(_ON_S1, "a_1^r", "(9), 004",
                                  "robot acceleration along the freedoms, T1^T a^r",
                                  frame="coordinates on the columns of S1 (a = S1 a1 + S2 a2)"))
    sig.output("a2_r", a2_r, Port(_ON_T2_A, "a_2^r", "(10), 004",
                                  "robot acceleration along the constraints, T2^T a^r",
                                  frame="coordinates on the columns of S2 (a = S1 a1 + S2 a2)"))
    sig.output("f2_c", f2_c, Port(_ON_T2_F, "f_2^c", "(12), 004",
                                  "contact force coordinates, S2^T f^c",
                                  frame="coordinates on the columns of T2 (f = T1 f1 + T2 f2)"))
    sig.output("a2_e", cs.mtimes(Phi22_e, f2_c) + cs.mtimes(T2.T, b_e),
               Port(_ON_T2_A, "a_2^e", "(11), 004", "environment acceleration along the "
                    "constraints, T2^T a^e = Phi22_e f2_c + T2^T b_e",
                    frame="coordinates on the columns of S2 (a = S1 a1 + S2 a2)"))
    sig.output("a_r", cs.mtimes(S1, a1_r) + cs.mtimes(S2, a2_r),
               Port(_A, "a^r", "(1), 004", "robot body acceleration, S1 a1 + S2 a2", frame=LWA))
    sig.output("f_c", cs.mtimes(T2, f2_c), Port(_F, "f^c", "(12), 004", "contact force, "
                                                "T2 f2_c", frame=LWA))
    sig.output("pivot_ratio", min_ratio(chol.pivot_ratio, pivot, K.pivot_ratio),
               PORT_PIVOT_RATIO)
    sig.output("orthogonality", orthogonality_condition(S1, T2), PORT_ORTHOGONALITY)
    return sig.function()


PORT_U_M = Port(_ON_S1, "u_m", "(13), 004", "motion control signal (6-d): commands a1^r",
                frame="coordinates on the columns of S1")
PORT_U_F = Port(_ON_T2_F, "u_f", "(13), 004", "force control signal (d): commands f2^c + "
                "(Phi22^r)^-1 a2^r", frame="coordinates on the columns of T2")
PORT_PHI_22_R = Port("per pair of columns of T2: 1/kg (two forces), 1/(kg m) (a force and a "
                     "couple), 1/(kg m^2) (two couples)", "Φ_22^r", "(15), 004",
                     "T2^T Phi^r T2 (d x d)", frame="coordinates on the columns of T2")


@dataclass(frozen=True)
class UnknownEnvLaw:
    """Law (13) on the operational space ``osp``: f^r (6), T1, S2 of Sec. 5, Φ_22^r (d x d),
    the pivot ratio of the special basis."""

    osp: OperationalSpace
    f_r: cs.SX
    T1: cs.SX
    S2: cs.SX
    Phi_22_r: cs.SX
    pivot_ratio: cs.SX


def unknown_env_law(osp: OperationalSpace, S1: cs.SX, T2: cs.SX, u_m: cs.SX, u_f: cs.SX
                    ) -> UnknownEnvLaw:
    """f^r = Λ_0 (S1 u_m + μ_0 + p_0) + T2 u_f (13) with Φ^r = Λ_0⁻¹
    (``build_unknown_env_control``)."""
    T1, S2, pivot = special_basis(S1, T2, osp.Lambda_inv, osp.lambda_times(S1))
    f_r = osp.lambda_times(cs.mtimes(S1, u_m) + osp.bias) + cs.mtimes(T2, u_f)
    return UnknownEnvLaw(osp, f_r, T1, S2, cs.mtimes(T2.T, cs.mtimes(osp.Lambda_inv, T2)),
                         min_ratio(osp.pivot_ratio, pivot))


def unknown_env_outputs(sig: Signature, task: Task, q: cs.SX, q_dot: cs.SX, law: UnknownEnvLaw,
                        tau_0: cs.SX) -> None:
    """Declare unknown_env_control's outputs but pivot_ratio and orthogonality: tau (and
    tau_unsaturated, tau_safe), f_r, Phi_r, b_r, T1, S2, Phi_22_r."""
    osp = law.osp
    torque_command(sig, task, q, q_dot, osp.torque(law.f_r, tau_0),
                   Port("N m|N", "τ", "τ = Jᵀ f^r + (1 − Jᵀ J̄ᵀ) τ_0, (13), 004",
                        "joint torque command"))
    sig.output("f_r", law.f_r, PORT_F_R)
    sig.output("Phi_r", osp.Lambda_inv, dataclasses.replace(PORT_PHI_R, checks=()))
    sig.output("b_r", -osp.bias, PORT_B_R)
    sig.output("T1", law.T1, PORT_T1)
    sig.output("S2", law.S2, PORT_S2)
    sig.output("Phi_22_r", law.Phi_22_r, PORT_PHI_22_R)


def build_unknown_env_control(task: Task) -> Derived:
    """unknown_env_control(q, q_dot, S1, T2, u_m, u_f, tau_0) -> (tau, f_r, Phi_r, b_r, T1, S2,
    Phi_22_r, pivot_ratio, orthogonality): the control law (13) of 004 for the operational
    frame,

    f^r = (Phi^r)^-1 (S1 u_m - b^r) + T2 u_f = Lambda_0 S1 u_m + mu_0 + p_0 + T2 u_f,
    tau = J^T f^r + (1 - J^T Jbar^T) tau_0. u_m (6 - d) commands a1^r = T1^T a^r, u_f (d)
    commands f2^c + (Phi_22^r)^-1 a2^r; no environment quantity enters.
    """
    free, d = contact_dims(task)
    robot = task.robot
    sig = Signature("unknown_env_control")
    q = sig.input("q", robot.nq, PORT_Q)
    q_dot = sig.input("q_dot", robot.nv, PORT_Q_DOT)
    S1 = sig.input("S1", 6, free, PORT_S1)
    T2 = sig.input("T2", 6, d, PORT_T2)
    u_m = sig.input("u_m", free, PORT_U_M)
    u_f = sig.input("u_f", d, PORT_U_F)
    tau_0 = sig.input("tau_0", robot.nv, PORT_TAU_0)
    law = unknown_env_law(operational_space(SymbolicRobot(robot, q), q_dot), S1, T2, u_m, u_f)
    unknown_env_outputs(sig, task, q, q_dot, law, tau_0)
    sig.output("pivot_ratio", law.pivot_ratio, PORT_PIVOT_RATIO)
    sig.output("orthogonality", orthogonality_condition(S1, T2), PORT_ORTHOGONALITY)
    return sig.function()


PORT_R_E = Port("1", "⁰R_e", "p_world = R p_e + p", "orientation of the end-effector frame E "
                 "(3 x 3, world axes; E = the operational frame F at the wrist's rest)")
PORT_V_E = Port("m/s, rad/s", "v^r", "[v; ω] of E", "end-effector twist (6): velocity of E's "
                "origin and angular velocity, world axes", frame="LOCAL_WORLD_ALIGNED at the "
                "end-effector frame E, linear first")
_AT_E = "LOCAL_WORLD_ALIGNED at the end-effector frame E, linear first"
PORT_ROTATION = Port("1", "", "UNIT_NORM_TOLERANCE - max(max_ij |(R^T R - 1)_ij|, |det R - 1|)",
                     "R_e is a rotation: the tolerance less its largest departure from "
                     "R^T R = 1, det R = 1; <= 0 returns STATUS_INVALID_INPUT",
                     checks=("condition",))


def requires_wrist(fn: str, lambda_0: bool = False) -> Callable[[Task], None]:
    """The precondition of ``fn``: a [contact] table and a [robot.wrist] table (``lambda_0``:
    and nv >= 6, ``requires_contact``)."""
    def requires(task: Task) -> None:
        requires_contact(fn, lambda_0)(task)
        if task.wrist is None:
            raise TaskError(f"{task.functions_field}: '{fn}' needs a [robot.wrist] table (the "
                            "end effector on its spring and damper, 004 Fig. 3b)")
    return requires


def rotation_condition(R: cs.SX) -> cs.SX:
    """The ``rotation`` output: > 0 iff R^T R = 1 and det R = 1 within UNIT_NORM_TOLERANCE."""
    departure = cs.mmax(cs.fabs(cs.mtimes(R.T, R) - cs.SX.eye(3)))
    return UNIT_NORM_TOLERANCE - cs.fmax(departure, cs.fabs(cs.det(R) - 1))


@dataclasses.dataclass(frozen=True)
class WristLaw:
    """The law (13) on the end effector of Fig. 3(b) (``wrist_law``): f^r, Phi^r, b^r, T1, S2,
    Phi_22^r (LWA at E) and the special basis' pivot ratio."""

    f_r: cs.SX
    Phi: cs.SX
    b_r: cs.SX
    T1: cs.SX
    S2: cs.SX
    Phi_22: cs.SX
    pivot_ratio: cs.SX


def wrist_inputs(sig: Signature, task: Task) -> tuple[cs.SX, ...]:
    """Declare wrist_control's inputs R_e, v_r, S1, T2, u_m, u_f on ``sig``."""
    free, d = contact_dims(task)
    return (sig.input("R_e", 3, 3, PORT_R_E), sig.input("v_r", 6, PORT_V_E),
            sig.input("S1", 6, free, PORT_S1), sig.input("T2", 6, d, PORT_T2),
            sig.input("u_m", free, Port(_ON_S1, "u_m", "(13), 004",
                                        "motion control signal (6-d): commands a1^r",
                                        frame="coordinates on the columns of S1")),
            sig.input("u_f", d, Port(_ON_T2_F, "u_f", "(13), 004",
                                     "force control signal (d): commands f2^c + "
                                     "(Phi22^r)^-1 a2^r",
                                     frame="coordinates on the columns of T2")))


def wrist_law(task: Task, R: cs.SX, v: cs.SX, S1: cs.SX, T2: cs.SX, u_m: cs.SX, u_f: cs.SX
              ) -> WristLaw:
    """(13) of 004 on the end effector B^r of Fig. 3(b), one rigid body of inertia I_E
    (``[robot.wrist]``, E coordinates): Phi^r = X I_E^-1 X^T, X = diag(R_e, R_e);
    b^r = [g - alpha x c - w x (w x c); alpha], alpha = -I_c^-1 (w x I_c w), c = R_e com,
    I_c = R_e I_com R_e^T; f^r = X I_E X^T (S1 u_m - b^r) + T2 u_f (6, N and N m, LWA at E)."""
    wrist = task.wrist
    if wrist is None:
        raise ValueError(f"task '{task.name}' has no [robot.wrist] table")
    I_E = np.asarray(wrist.spatial_inertia().matrix())
    X = cs.diagcat(R, R)
    I_lwa = cs.mtimes(X, cs.mtimes(sx(I_E), X.T))
    Phi = cs.mtimes(X, cs.mtimes(sx(np.linalg.inv(I_E)), X.T))
    Phi = (Phi + Phi.T) / 2
    w = v[3:]
    c = cs.mtimes(R, sx(np.asarray(wrist.com, dtype=float)))
    I_c = cs.mtimes(R, cs.mtimes(sx(np.asarray(wrist.inertia, dtype=float)), R.T))
    I_c_inv = cs.mtimes(R, cs.mtimes(sx(np.linalg.inv(np.asarray(wrist.inertia, dtype=float))),
                                     R.T))
    alpha = -cs.mtimes(I_c_inv, cross(w, cs.mtimes(I_c, w)))
    g = sx(np.asarray(task.robot.model.gravity.linear, dtype=float))
    b_r = cs.vertcat(g - cross(alpha, c) - cross(w, cross(w, c)), alpha)
    T1, S2, pivot = special_basis(S1, T2, Phi, cs.mtimes(I_lwa, S1))
    f_r = cs.mtimes(I_lwa, cs.mtimes(S1, u_m) - b_r) + cs.mtimes(T2, u_f)
    return WristLaw(f_r, Phi, b_r, T1, S2, cs.mtimes(T2.T, cs.mtimes(Phi, T2)), pivot)


PORT_PHI_22_R = Port("per pair of columns of T2: 1/kg (two forces), 1/(kg m) (a force and a "
                     "couple), 1/(kg m^2) (two couples)", "Φ_22^r", "(15), 004",
                     "T2^T Phi^r T2 (d x d)", frame="coordinates on the columns of T2")


def wrist_outputs(sig: Signature, law: WristLaw) -> None:
    """Declare wrist_control's outputs f_r, Phi_r, b_r, T1, S2, Phi_22_r on ``sig``."""
    sig.output("f_r", law.f_r, Port(_F, "f^r", "(13), 004", "wrench the spring and damper "
                                    "transmit to the end effector E", frame=_AT_E))
    sig.output("Phi_r", law.Phi, Port(_PHI, "Φ^r", "(1), 004, Fig. 3b", "inverse of the end "
                                      "effector's rigid-body inertia, X I_E^-1 X^T",
                                      frame=_AT_E))
    sig.output("b_r", law.b_r, Port(_A, "b^r", "(1), 004, Fig. 3b", "end effector's "
                                    "acceleration under gravity and velocity products alone",
                                    frame=_AT_E))
    sig.output("T1", law.T1, PORT_T1)
    sig.output("S2", law.S2, PORT_S2)
    sig.output("Phi_22_r", law.Phi_22, PORT_PHI_22_R)


def build_wrist_control(task: Task) -> Derived:
    """wrist_control(R_e, v_r, S1, T2, u_m, u_f) -> (f_r, Phi_r, b_r, T1, S2, Phi_22_r,
    pivot_ratio, orthogonality, rotation): the control law (13) of 004 for the end effector B^r
    of Fig. 3(b) (Sec. 4), ``wrist_law``: f^r is the wrench the spring and damper must
    transmit to E (the acceleration of E's origin at f^r - f^c = 0 is b^r: gravity and
    velocity products; Newton-Euler about the com)."""
    sig = Signature("wrist_control")
    R, v, S1, T2, u_m, u_f = wrist_inputs(sig, task)
    law = wrist_law(task, R, v, S1, T2, u_m, u_f)
    wrist_outputs(sig, law)
    sig.output("pivot_ratio", law.pivot_ratio, PORT_PIVOT_RATIO)
    sig.output("orthogonality", orthogonality_condition(S1, T2), PORT_ORTHOGONALITY)
    sig.output("rotation", rotation_condition(R), PORT_ROTATION)
    return sig.function()


PORT_P_E = Port("m", "⁰p_e", "p_world = R_e p_e + p", "position of the end-effector frame E's "
                "origin (3, world)")
PORT_F_R_MEAS = Port(_F, "f^r", "(W): -Jlog6^T K xi - D nu", "the wrist sensor's reading: the "
                     "wrench the spring and damper transmit to E", frame=_AT_E)
PORT_A_R_PREV = Port(_A, "a^r", "(1), 004", "E's acceleration at the previous sample (an "
                     "accelerometer on E; zero at the first): its T2^T part is the "
                     "feed-forward along S2", frame=_AT_E)
_GAIN_I = "the flange servo a_F = a_ff + k_v,i (v_F,d - v_F) + k_p,i e_F"


def build_wrist_tick(task: Task) -> Derived:
    """wrist_tick(q, q_dot, R_e, v_r, S1, T2, u_m, u_f, p_e, f_r_meas, a_r_prev, k_p, k_v,
    tau_0) -> (tau, tau_unsaturated, tau_safe, f_r, Phi_r, b_r, T1, S2, Phi_22_r, xi_d, oMF_d,
    a_F, u_m_real, u_f_real, pivot_ratio, orthogonality, rotation): a whole tick of Fig. 3(b)
    from the measurements to the arm's torques on one evaluation of the arm's model:

    1. the law (13) on E (``wrist_law``): f^r_cmd, the wrench the spring must transmit;
    2. the static deflection xi_d with -Jlog6(exp xi_d)^T K xi_d = X^T f^r_cmd (E axes, three
       fixed-point steps, ``static_deflection``) and the flange pose F_d = E exp(xi_d)^-1;
    3. the flange servo a_F = a_ff + k_v (v_F,d - J q_dot) + k_p e_F, v_F,d and a_ff E's twist
       and acceleration carried rigidly to F_d (a^r = S1 u_m + S2 T2^T a_r_prev: (14) along S1,
       the accelerometer along S2), e_F = [p_F,d - p_F; log3(R_F,d R_F^T)];
    4. tau = J^T (Lambda_0 (a_F + J M^-1 h - J'q_dot) - f_F) + (1 - J^T Jbar^T) tau_0 at the
       flange (the task's operational frame), f_F = -[f; n + (p_e - p_F) x f] the sensor's
       reaction on the flange (f^r_meas = [f; n]), so that the flange's acceleration is a_F.

    u_m_real = T1^T (Phi^r f^r_meas + b^r), u_f_real = S2^T f^r_meas + (Phi_22^r)^-1 T2^T b^r:
    the commands that (14), (15) hold with for the wrench the spring transmits (the inverse of 13).
    runtime.scenarios.wrist.wrist_push_scenario runs it; docs/004-dynamic-contact-model.md."""
    wrist = task.wrist
    if wrist is None:
        raise ValueError(f"task '{task.name}' has no [robot.wrist] table")
    robot = task.robot
    sig = Signature("wrist_tick")
    q = sig.input("q", robot.nq, PORT_Q)
    q_dot = sig.input("q_dot", robot.nv, PORT_Q_DOT)
    R, v, S1, T2, u_m, u_f = wrist_inputs(sig, task)
    p_e = sig.input("p_e", 3, PORT_P_E)
    f_meas = sig.input("f_r_meas", 6, PORT_F_R_MEAS)
    a_prev = sig.input("a_r_prev", 6, PORT_A_R_PREV)
    k_p = sig.input("k_p", 1, Port("1/s^2", "k_p,i", _GAIN_I, "stiffness gain of the flange "
                                   "servo (> 0)", checks=("positive",)))
    k_v = sig.input("k_v", 1, Port("1/s", "k_v,i", _GAIN_I, "damping gain of the flange servo "
                                   "(> 0)", checks=("positive",)))
    tau_0 = sig.input("tau_0", robot.nv, PORT_TAU_0)
    law = wrist_law(task, R, v, S1, T2, u_m, u_f)
    # 2. the deflection that transmits f^r_cmd, and the flange pose F_d = E exp(xi_d)^-1
    xi_d = static_deflection(cs.vertcat(cs.mtimes(R.T, law.f_r[:3]),
                                        cs.mtimes(R.T, law.f_r[3:])), wrist.K)
    R_x, p_x = exp6(xi_d)
    R_Fd = cs.mtimes(R, R_x.T)
    p_Fd = p_e - cs.mtimes(R_Fd, p_x)
    # 3. the flange servo, E's motion carried rigidly to F_d
    r = p_Fd - p_e
    w = v[3:]
    v_Fd = cs.vertcat(v[:3] + cross(w, r), w)
    a_e = cs.mtimes(S1, u_m) + cs.mtimes(law.S2, cs.mtimes(T2.T, a_prev))
    a_ff = cs.vertcat(a_e[:3] + cross(a_e[3:], r) + cross(w, cross(w, r)), a_e[3:])
    sym = SymbolicRobot(robot, q)
    osp = operational_space(sym, q_dot)
    oMf = sym.frame_placement()
    e_F = cs.vertcat(p_Fd - oMf.p, log3(cs.mtimes(R_Fd, oMf.R.T)))
    a_F = a_ff + k_v * (v_Fd - cs.mtimes(osp.J, q_dot)) + k_p * e_F
    # 4. computed torque at the flange, the sensor's reaction compensated
    f, n = f_meas[:3], f_meas[3:]
    f_F = -cs.vertcat(f, n + cross(p_e - oMf.p, f))
    tau = osp.torque(osp.lambda_times(a_F + osp.bias) - f_F, tau_0)
    torque_command(sig, task, q, q_dot, tau,
                   Port("N m|N", "τ", "τ = Jᵀ (Λ_0 (a_F + J M⁻¹ h − J̇ q̇) − f_F) + "
                        "(1 − Jᵀ J̄ᵀ) τ_0, Fig. 3b, 004", "the arm's joint torque command"))
    wrist_outputs(sig, law)
    sig.output("xi_d", xi_d, Port("m, rad", "ξ_d", "−Jlog6(exp ξ_d)ᵀ K ξ_d = Xᵀ f^r",
                                  "the spring's deflection that transmits f^r at rest",
                                  frame="end-effector axes, log6 of F^-1 E, linear first"))
    sig.output("oMF_d", Placement(R_Fd, p_Fd).homogeneous(),
               Port("m (translation), 1 (rotation)", "⁰M_F,d", "M_F,d = M_E exp(ξ_d)⁻¹",
                    "the flange pose that transmits f^r (4 x 4 homogeneous)", frame="world"))
    sig.output("a_F", a_F, Port(_A, "a_F", _GAIN_I, "the flange acceleration the computed "
                                "torque realises", frame=LWA))
    sig.output("u_m_real", cs.mtimes(law.T1.T, cs.mtimes(law.Phi, f_meas) + law.b_r),
               Port(_ON_S1, "u_m*", "u_m* = T1ᵀ (Φ^r f^r + b^r), (13) inverted",
                    "the motion command (14) the measured f^r realises",
                    frame="coordinates on the columns of S1"))
    sig.output("u_f_real", cs.mtimes(law.S2.T, f_meas)
               + Cholesky(law.Phi_22).solve(cs.mtimes(T2.T, law.b_r)),
               Port(_ON_T2_F, "u_f*", "u_f* = S2ᵀ f^r + (Φ22^r)⁻¹ T2ᵀ b^r, (13) inverted",
                    "the force command (15) the measured f^r realises",
                    frame="coordinates on the columns of T2"))
    sig.output("pivot_ratio", min_ratio(osp.pivot_ratio, law.pivot_ratio), PORT_PIVOT_RATIO)
    sig.output("orthogonality", orthogonality_condition(S1, T2), PORT_ORTHOGONALITY)
    sig.output("rotation", rotation_condition(R), PORT_ROTATION)
    return sig.function()


DERIVATIONS = (
    Derivation("special_basis", build_special_basis, __name__,
               requires_contact("special_basis")),
    Derivation("unknown_env_contact", build_unknown_env_contact, __name__,
               requires_contact("unknown_env_contact")),
    Derivation("unknown_env_control", build_unknown_env_control, __name__,
               requires_contact("unknown_env_control", lambda_0=True)),
    Derivation("wrist_control", build_wrist_control, __name__, requires_wrist("wrist_control")),
    Derivation("wrist_tick", build_wrist_tick, __name__,
               requires_wrist("wrist_tick", lambda_0=True)),
)
