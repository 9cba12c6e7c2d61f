"""Paper 000 (Featherstone, Sonck Thiebaut, Khatib): general contact model, projections,
contact dynamics and the dynamically decoupled force/motion controller.

All 6D quantities are LOCAL_WORLD_ALIGNED at the operational frame's origin o, linear first
(``hybridgen.derive.contact``); r is the task's degree of constraint. Generated functions:

- ``complement``        N (6 x r) -> T (6 x (6 - r)), Householder (Sec. 3: N^T T = 0);
- ``projections``       Eqs. (5)-(8); ``projections_general`` Eqs. (3), (4);
- ``contact``           N(q), T(q), T_dot_beta and theta from the task's contact geometry;
- ``contact_dynamics``  Eqs. (13)-(20): Lambda_0, mu_0 + p_0, Lambda_rel, f', beta_dot, alpha,
                        thetadot', f_c for a given operational force f;
- ``decoupled_control`` Eq. (21) with the filtered commands of (24), (25) -> f and tau;
- ``force_loop``        Fig. 5 (Omega_f(Lambda_0o) filter, alpha_meas, PI with alpha_d
                        feed-forward, explicit integrator z) and the reciprocity monitor of
                        Figs. 6-7 (theta^T f_meas, theta^T Omega_f(Lambda_0o) f_meas).

Notation (see docs/000-general-contact-model.md and docs/errata.md): theta = J q_dot - v_e is the
relative velocity (the transcription uses theta and vartheta for it and for the end-effector
velocity); thetadot' = (J q_ddot + J'q_dot) - a_e - T_dot_beta = T betadot.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, NamedTuple

import casadi as cs

from hybridgen.runtime.core.contract import DT_RANGE, ORTHOGONALITY_TOLERANCE

from ..contact import ContactSpec, contact_normals
from ..errors import TaskError
from ..linalg import (
    Cholesky,
    householder_complement_with_ratio,
    min_ratio,
    orthogonality,
)
from ..ports import Derivation, Derived, Port, Signature
from ..projections import (
    omega_f,
    omega_f_bar,
    omega_f_bar_general,
    omega_m,
    omega_m_bar,
    omega_m_bar_general,
)
from ..robot import (
    LWA,
    PORT_Q,
    PORT_Q_DOT,
    PORT_TAU_0,
    OperationalSpace,
    SymbolicRobot,
    integral_hold,
    operational_space,
    requires_operational_space,
    torque_command,
)
from ..spatial import Motion

if TYPE_CHECKING:
    from ..task import Task


# --- preconditions ----------------------------------------------------------------------------


def requires_contact(fn: str, lambda_0: bool = False) -> Callable[[Task], None]:
    """The precondition of ``fn``: a [contact] table (its rank r sizes N, T and the gains);
    ``lambda_0``: ``fn`` factorises Λ_0⁻¹ = J M⁻¹ Jᵀ, so also nv >= 6
    (``requires_operational_space``)."""
    def requires(task: Task) -> None:
        if task.contact is None:
            raise TaskError(f"{task.functions_field}: '{fn}' needs a [contact] table")
        if lambda_0:
            requires_operational_space(task, fn)
    return requires


def requires_contact_geometry(fn: str, lambda_0: bool = False) -> Callable[[Task], None]:
    """The precondition of ``fn``: a [contact] table that gives the geometry (vertices, normals
    or tangents), from which N(q) is derived; a rank alone leaves N a run-time input.
    ``lambda_0`` as in ``requires_contact``."""
    def requires(task: Task) -> None:
        requires_contact(fn, lambda_0)(task)
        if task.contact is not None and task.contact.kind == "runtime":
            raise TaskError(f"{task.functions_field}: '{fn}' computes N from the task's contact "
                            "geometry, but [contact] only gives a rank (N is a run-time input)")
    return requires


def _contact(task: Task) -> ContactSpec:
    if task.contact is None:
        raise ValueError(f"task '{task.name}' has no [contact] table")
    return task.contact


def _rank(task: Task) -> int:
    return _contact(task).rank


# --- ports ------------------------------------------------------------------------------------

_F = "N, N m"
_A = "m/s^2, rad/s^2"
_V = "m/s, rad/s"
_LAMBDA = "kg, kg m^2"
_PHI = "1/kg, 1/(kg m^2)"
_ON_N = "coordinates on the columns of N"
PORT_N = Port("1, m", "N", "(16), 000", "contact normals (6 x r, force vectors, columns "
              "linearly independent), LWA at the operational frame", frame=LWA, matrix=True)
PORT_T = Port("1, 1/m", "T", "(15), 000", "contact tangents (6 x (6-r), motion vectors), "
              "N^T T = 0", frame=LWA, matrix=True)
PORT_A = Port(_LAMBDA, "A", "(5), (6), 000", "SPD map M6 -> F6 defining N' = A T "
              "(e.g. an inertia)", frame=LWA, checks=("symmetric",))
PORT_B = Port(_PHI, "B", "(7), (8), 000", "SPD map F6 -> M6 defining T' = B N "
              "(e.g. an inverse inertia)", frame=LWA, checks=("symmetric",))
PORT_THETA = Port(_V, "θ", "(15), 000", "relative velocity J q_dot - v_e = T beta", frame=LWA)
PORT_T_DOT_BETA = Port(_A, "Ṫβ", "(15), 000", "velocity-product term of the acceleration "
                       "constraint, N^T T_dot_beta = -Ndot^T theta", frame=LWA)
PORT_V_E = Port(_V, "v_e", "(14), 000", "velocity of the environment body, LWA at the "
                "operational frame", frame=LWA)
PORT_F = Port(_F, "f", "(13), 000", "operational force command (tau = J^T f + null space)",
              frame=LWA)
PORT_PHI_E = Port(_PHI, "Φ_e", "(14), 000", "environment inverse inertia, symmetric positive "
                  "semi-definite", frame=LWA, checks=("psd",))
PORT_B_E = Port(_A, "b_e", "(14), 000", "environment bias acceleration", frame=LWA)
PORT_LAMBDA_0 = Port(_LAMBDA, "Λ_0", "(13), 000", "operational-space inertia (J M^-1 J^T)^-1",
                     frame=LWA)
PORT_THETA_DOT_PRIME_U = Port(_A, "θ̇'_u", "(24), 000", "unfiltered motion command", frame=LWA)
PORT_F_C_U = Port(_F, "f_c_u", "(25), 000", "unfiltered contact force command", frame=LWA)
PORT_F_C = Port(_F, "f_c", "(20), 000", "contact force applied by the robot to the "
                "environment", frame=LWA)
PORT_TAU_CMD = Port("N m|N", "τ", "τ = Jᵀ f + (1 − Jᵀ J̄ᵀ) τ_0, (21), 000",
                    "joint torque command")
PORT_PIVOT_RATIO = Port("1", "", "min_k d_k / max_j |A_jj| over the Cholesky pivots d_k = L_kk^2 "
                        "of the factorized matrices", "smallest relative Cholesky pivot; below "
                        "the threshold the call returns STATUS_SINGULAR", checks=("pivot",))


PORT_ORTHOGONALITY = Port("1", "", "ORTHOGONALITY_TOLERANCE - max_ij |N_i^T T_j| / (|N_i| |T_j|)",
                          "N^T T = 0 (3), 000: the tolerance less the largest cosine between a "
                          "column of N and one of T; <= 0 returns STATUS_INVALID_INPUT",
                          checks=("condition",))


def orthogonality_condition(N: cs.SX, T: cs.SX, unit: str | None = None) -> cs.SX:
    """The ``condition`` output of a function that takes N and T: > 0 iff N^T T = 0 within
    ORTHOGONALITY_TOLERANCE, column pair by column pair (000 (3): every projection of Sec. 4
    and the decoupling (24), (25) rest on it). ``unit`` ("N" or "T"): that matrix is the
    Householder complement of the other (orthonormal columns by construction,
    ``contact_normals``), so its column norms are not recomputed (``linalg.orthogonality``)."""
    if unit == "N":
        return orthogonality(T, N, ORTHOGONALITY_TOLERANCE, unit_y=True)
    return orthogonality(N, T, ORTHOGONALITY_TOLERANCE, unit_y=unit == "T")


def contact_orthogonality(task: Task, c: ContactTerms) -> cs.SX:
    """``orthogonality_condition`` of a contact stage's own N and T: the one that
    ``contact_normals`` formed as the other's Householder complement (T, or N for a contact
    given by its tangents) has unit columns."""
    return orthogonality_condition(c.N, c.T, "N" if _contact(task).kind == "tangents" else "T")


# --- derived functions ------------------------------------------------------------------------


def build_complement(task: Task) -> Derived:
    """complement(N[6 x r]) -> (T[6 x (6 - r)], pivot_ratio): an orthonormal basis of null(N^T),
    i.e. of the reciprocal complement of range N (Householder QR), for N supplied at run time;
    pivot_ratio = min_k R_kk^2 / max_j |N_j|^2 (SINGULAR for an N that loses rank)."""
    r = _rank(task)
    sig = Signature("complement")
    N = sig.input("N", 6, r, PORT_N)
    T, ratio = householder_complement_with_ratio(N)
    sig.output("T", T, PORT_T)
    sig.output("pivot_ratio", ratio, PORT_PIVOT_RATIO)
    return sig.function()


def build_projections(task: Task) -> Derived:
    """projections(N, T, A, B) -> (Omega_f, Omega_f_bar, Omega_m, Omega_m_bar, pivot_ratio,
    orthogonality), each 6 x 6, Eqs. (5)-(8), every one from its own formula (so that the tests
    can check Omega_f + Omega_f_bar = 1 and Omega_m + Omega_m_bar = 1 on the generated code)."""
    r = _rank(task)
    sig = Signature("projections")
    N = sig.input("N", 6, r, PORT_N)
    T = sig.input("T", 6, 6 - r, PORT_T)
    A = sig.input("A", 6, 6, PORT_A)
    B = sig.input("B", 6, 6, PORT_B)
    A_chol, B_chol = Cholesky(A), Cholesky(B)
    Of, p1 = omega_f(N, A_chol.inverse())
    Ofb, p2 = omega_f_bar(T, A)
    Om, p3 = omega_m(T, B_chol.inverse())
    Omb, p4 = omega_m_bar(N, B)
    sig.output("Omega_f", Of, Port("1", "Ω_f(A)", "(5), 000", "force projection onto range N "
                                   "along A T", frame=LWA))
    sig.output("Omega_f_bar", Ofb, Port("1", "Ω̄_f(A)", "(6), 000", "force projection onto A T "
                                        "along N", frame=LWA))
    sig.output("Omega_m", Om, Port("1", "Ω_m(B)", "(7), 000", "motion projection onto range T "
                                   "along B N", frame=LWA))
    sig.output("Omega_m_bar", Omb, Port("1", "Ω̄_m(B)", "(8), 000", "motion projection onto B N "
                                        "along T", frame=LWA))
    sig.output("pivot_ratio", min_ratio(A_chol.pivot_ratio, B_chol.pivot_ratio, p1, p2, p3, p4),
               PORT_PIVOT_RATIO)
    sig.output("orthogonality", orthogonality_condition(N, T), PORT_ORTHOGONALITY)
    return sig.function()


def build_projections_general(task: Task) -> Derived:
    """projections_general(N, T, N_prime, T_prime) -> (Omega_f_bar_general, Omega_m_bar_general,
    pivot_ratio, orthogonality): Eqs. (3) and (4) for complements N' (6 x (6 - r)) of N and
    T' (6 x r) of T; pivot_ratio of the QR factorisations of T^T N' and N^T T' (SINGULAR
    where N' or T' is no complement)."""
    r = _rank(task)
    sig = Signature("projections_general")
    N = sig.input("N", 6, r, PORT_N)
    T = sig.input("T", 6, 6 - r, PORT_T)
    Np = sig.input("N_prime", 6, 6 - r, Port("1, m", "N'", "(3), 000", "any complement of N "
                                             "in F6 (6 x (6-r))", frame=LWA))
    Tp = sig.input("T_prime", 6, r, Port("1, 1/m", "T'", "(4), 000", "any complement of T in "
                                         "M6 (6 x r)", frame=LWA))
    Ofb, p1 = omega_f_bar_general(T, Np)
    Omb, p2 = omega_m_bar_general(N, Tp)
    sig.output("Omega_f_bar_general", Ofb,
               Port("1", "Ω̄_f", "(3), 000", "N' (T^T N')^-1 T^T", frame=LWA))
    sig.output("Omega_m_bar_general", Omb,
               Port("1", "Ω̄_m", "(4), 000", "T' (N^T T')^-1 N^T", frame=LWA))
    sig.output("pivot_ratio", min_ratio(p1, p2),
               Port("1", "", "min_k R_kk^2 / max_j |X_j|^2 over the Householder QR of X = "
                    "T^T N' and X = N^T T'", "smallest relative QR pivot; below the "
                    "threshold the call returns STATUS_SINGULAR", checks=("pivot",)))
    sig.output("orthogonality", orthogonality_condition(N, T), PORT_ORTHOGONALITY)
    return sig.function()


def build_contact(task: Task) -> Derived:
    """contact(q, q_dot, v_e[6]) -> (N[6 x r], T[6 x (6 - r)], T_dot_beta[6], theta[6],
    pivot_ratio).

    N(q), T(q) from the task's contact geometry at the current pose; theta = J q_dot - v_e, the
    relative velocity (v_e: velocity of the environment body, LWA at o); T_dot_beta, the
    velocity-product term of the acceleration constraint (Sec. 5): N^T theta = 0 along the
    motion gives N^T (thetadot - a_e) = -Ndot^T theta, and T_dot_beta = -N (N^T N)^-1 Ndot^T theta
    is the element of range(N) with that property (any element of range(T) may be added; it
    is absorbed into betadot). pivot_ratio: of the Cholesky factorisation of N^T N, SINGULAR
    where the task's contacts lose rank at this pose (two vertices with parallel normals whose
    lines of action coincide).
    """
    sig = Signature("contact")
    q, q_dot, v_e = contact_inputs(sig, task)
    c = contact_stage(task, SymbolicRobot(task.robot, q), q_dot, v_e)
    sig.output("N", c.N, PORT_N)
    sig.output("T", c.T, PORT_T)
    sig.output("T_dot_beta", c.T_dot_beta, PORT_T_DOT_BETA)
    sig.output("theta", c.theta, PORT_THETA)
    sig.output("pivot_ratio", c.pivot_ratio, PORT_PIVOT_RATIO)
    return sig.function()


class ContactTerms(NamedTuple):
    """The outputs of ``contact``: N (6 x r), T (6 x (6 - r)), T_dot_beta (6), theta (6) and
    the pivot ratio of N^T N."""

    N: cs.SX
    T: cs.SX
    T_dot_beta: cs.SX
    theta: cs.SX
    pivot_ratio: cs.SX


def contact_inputs(sig: Signature, task: Task) -> tuple[cs.SX, cs.SX, cs.SX]:
    """Declare the inputs of ``contact`` on ``sig``: q (nq), q_dot (nv), v_e (6)."""
    q = sig.input("q", task.robot.nq, PORT_Q)
    q_dot = sig.input("q_dot", task.robot.nv, PORT_Q_DOT)
    return q, q_dot, sig.input("v_e", 6, PORT_V_E)


def contact_stage(task: Task, sym: SymbolicRobot, q_dot: cs.SX, v_e: cs.SX,
                  v: list[Motion] | None = None) -> ContactTerms:
    """``build_contact``'s terms on the robot model ``sym`` (evaluated at the symbol q);
    ``v``: the body velocities (``SymbolicRobot.velocities``) where the function forms them
    anyway (a tick's RNEA), so that J q_dot is ``frame_twist`` of them."""
    oMf = sym.frame_placement()
    spec = _contact(task)
    N, T = contact_normals(spec, oMf.R, oMf.p)
    twist = cs.mtimes(sym.frame_jacobian(), q_dot) if v is None else sym.frame_twist(v)
    theta = twist - v_e
    Ndot = normals_rate(spec, oMf.R, oMf.p, twist)
    gram = Cholesky(cs.mtimes(N.T, N))
    return ContactTerms(N, T, -cs.mtimes(N, gram.solve(cs.mtimes(Ndot.T, theta))), theta,
                        gram.pivot_ratio)


def normals_rate(spec: ContactSpec, R: cs.SX, o: cs.SX, twist: cs.SX) -> cs.SX:
    """Ndot (6 x r) = d/dt N(R, o) along the frame's motion, R_dot = [w]x R and o_dot = v for
    the frame twist [v; w] = J q_dot (LWA): forward differentiation (``jtimes``) through
    ``contact_normals`` on placeholder R, o only, then R, o substituted, so that the
    derivative does not run through the kinematic chain again (the same Ndot as
    ``jtimes(N, q, q_dot)``; panda_rod: tick_000 5 107 -> 4 900 SX operations, contact
    814 -> 607)."""
    R_s, o_s = cs.SX.sym("R", 3, 3), cs.SX.sym("o", 3)
    N_s = contact_normals(spec, R_s, o_s)[0]
    pose = cs.vertcat(cs.vec(R_s), o_s)
    rate = cs.vertcat(cs.vec(cs.mtimes(cs.skew(twist[3:6]), R_s)), twist[0:3])
    Ndot = cs.substitute(cs.jtimes(cs.vec(N_s), pose, rate), pose, cs.vertcat(cs.vec(R), o))
    return cs.reshape(Ndot, N_s.shape)


def build_contact_dynamics(task: Task) -> Derived:
    """contact_dynamics(q, q_dot, f, N, T, T_dot_beta, Phi_e, b_e) -> (Lambda_0, mu_p, Lambda_rel,
    f_prime, beta_dot, alpha, theta_dot_prime, f_c, pivot_ratio, orthogonality), Eqs. (13)-(20).

    Lambda_rel = (Lambda_0^-1 + Phi_e)^-1; f' = f - mu_p - Lambda_0 (T_dot_beta + b_e);
    betadot (17) = (T^T Lambda_rel T)^-1 T^T Lambda_rel Lambda_0^-1 f';
    alpha (18) = (N^T Lambda_rel^-1 N)^-1 N^T Lambda_0^-1 f';
    thetadot' (19) = Lambda_rel^-1 Omega_f_bar(Lambda_rel) (Lambda_rel Lambda_0^-1 f');
    f_c (20) = Omega_f(Lambda_rel) (Lambda_rel Lambda_0^-1 f'). Joint torques tau = J^T f.
    """
    r = _rank(task)
    sig = Signature("contact_dynamics")
    q = sig.input("q", task.robot.nq, PORT_Q)
    q_dot = sig.input("q_dot", task.robot.nv, PORT_Q_DOT)
    f = sig.input("f", 6, PORT_F)
    N = sig.input("N", 6, r, PORT_N)
    T = sig.input("T", 6, 6 - r, PORT_T)
    Tdb = sig.input("T_dot_beta", 6, PORT_T_DOT_BETA)
    Phi_e = sig.input("Phi_e", 6, 6, PORT_PHI_E)
    b_e = sig.input("b_e", 6, PORT_B_E)
    osp = operational_space(SymbolicRobot(task.robot, q), q_dot)
    Lambda_rel_inv = osp.Lambda_inv + Phi_e
    rel = Cholesky(Lambda_rel_inv)
    Lambda_rel = rel.inverse()
    f_prime = f - osp.lambda_times(osp.bias + Tdb + b_e)
    x = cs.mtimes(osp.Lambda_inv, f_prime)  # Lambda_0^-1 f'
    KT = Cholesky(cs.mtimes(T.T, cs.mtimes(Lambda_rel, T)))
    beta_dot = KT.solve(cs.mtimes(T.T, cs.mtimes(Lambda_rel, x)))
    KN = Cholesky(cs.mtimes(N.T, cs.mtimes(Lambda_rel_inv, N)))
    alpha = KN.solve(cs.mtimes(N.T, x))
    y = cs.mtimes(Lambda_rel, x)  # Lambda_rel Lambda_0^-1 f'
    Ofb, p1 = omega_f_bar(T, Lambda_rel)
    Of, p2 = omega_f(N, Lambda_rel_inv)
    sig.output("Lambda_0", osp.Lambda_0, PORT_LAMBDA_0)
    sig.output("mu_p", osp.mu_p, Port(_F, "μ_0 + p_0", "(13), 000", "velocity-product and "
                                      "gravity forces in operational space", frame=LWA))
    sig.output("Lambda_rel", Lambda_rel, Port(_LAMBDA, "Λ_rel", "(17), 000", "relative inertia "
                                              "(Lambda_0^-1 + Phi_e)^-1", frame=LWA))
    sig.output("f_prime", f_prime, Port(_F, "f'", "(17), 000", "f - mu_0 - p_0 - Lambda_0 "
                                        "(T_dot_beta + b_e)", frame=LWA))
    sig.output("beta_dot", beta_dot,
               Port("per column of T: m/s^2 for a translational, rad/s^2 for a rotational "
                    "freedom", "β̇", "(17), 000", "tangential acceleration coordinates",
                    frame="coordinates on the columns of T"))
    sig.output("alpha", alpha, Port("N", "α", "(18), 000", "contact force magnitudes, "
                                    "f_c = N alpha", frame=_ON_N))
    sig.output("theta_dot_prime", cs.mtimes(Lambda_rel_inv, cs.mtimes(Ofb, y)),
               Port(_A, "θ̇'", "(19), 000", "relative acceleration without velocity-product "
                    "terms, = T beta_dot", frame=LWA))
    sig.output("f_c", cs.mtimes(Of, y), PORT_F_C)
    sig.output("pivot_ratio", min_ratio(osp.pivot_ratio, rel.pivot_ratio, KT.pivot_ratio,
                                        KN.pivot_ratio, p1, p2), PORT_PIVOT_RATIO)
    sig.output("orthogonality", orthogonality_condition(N, T), PORT_ORTHOGONALITY)
    return sig.function()


def build_decoupled_control(task: Task) -> Derived:
    """decoupled_control(q, q_dot, N, T, T_dot_beta, Phi_e, b_e, A, B, theta_dot_prime_u, f_c_u,
    tau_0)
    -> (tau, f, theta_dot_prime_cmd, f_c_cmd, Lambda_0, pivot_ratio, orthogonality), Eq. (21)
    with (24), (25); Lambda_0 = (J M^-1 J^T)^-1 (6 x 6), the metric A = Lambda_0 of (5).

    thetadot'_comm = Omega_m(B) thetadot'_u = thetadot'_u - B N (N^T B N)^-1 N^T thetadot'_u,
    f_c_cmd = Omega_f(A) f_c_u = f_c_u - A T (T^T A T)^-1 T^T f_c_u (the complements (6), (8): no
    inverse of A or B); f' = Lambda_0 thetadot'_comm + Lambda_0 Lambda_rel^-1 f_c_cmd with
    Lambda_0 Lambda_rel^-1 = 1 + Lambda_0 Phi_e; f = f' + mu_0 + p_0 + Lambda_0 (T_dot_beta +
    b_e); tau = J^T f + (1 - J^T Jbar^T) tau_0 (tau_0: null-space torque, redundant arms).
    With an exact model the closed loop obeys thetadot' = thetadot'_comm and f_c = f_c_cmd.
    """
    sig = Signature("decoupled_control")
    q = sig.input("q", task.robot.nq, PORT_Q)
    q_dot = sig.input("q_dot", task.robot.nv, PORT_Q_DOT)
    r = _rank(task)
    N = sig.input("N", 6, r, PORT_N)
    T = sig.input("T", 6, 6 - r, PORT_T)
    Tdb = sig.input("T_dot_beta", 6, PORT_T_DOT_BETA)
    Phi_e, b_e, A, B, theta_dot_prime_u = decoupled_inputs(sig)
    f_c_u = sig.input("f_c_u", 6, PORT_F_C_U)
    tau_0 = sig.input("tau_0", task.robot.nv, PORT_TAU_0)
    osp = operational_space(SymbolicRobot(task.robot, q), q_dot)
    d = decoupled_stage(osp, N, T, Tdb, Phi_e, b_e, A, B, theta_dot_prime_u, f_c_u, tau_0)
    decoupled_outputs(sig, task, q, q_dot, d)
    sig.output("Lambda_0", osp.Lambda_0, PORT_LAMBDA_0)
    sig.output("pivot_ratio", d.pivot_ratio, PORT_PIVOT_RATIO)
    sig.output("orthogonality", orthogonality_condition(N, T), PORT_ORTHOGONALITY)
    return sig.function()


class DecoupledTerms(NamedTuple):
    """The outputs of ``decoupled_control``: tau (nv), f, thetadot'_comm, f_c_cmd (6) and the
    pivot ratio of M, Lambda_inv, N^T B N and T^T A T."""

    tau: cs.SX
    f: cs.SX
    theta_dot_prime_cmd: cs.SX
    f_c_cmd: cs.SX
    pivot_ratio: cs.SX


def decoupled_inputs(sig: Signature) -> tuple[cs.SX, cs.SX, cs.SX, cs.SX, cs.SX]:
    """Declare the inputs of ``decoupled_control`` that no other stage of a tick gives:
    Phi_e (6 x 6), b_e (6), A, B (6 x 6), theta_dot_prime_u (6)."""
    return (sig.input("Phi_e", 6, 6, PORT_PHI_E), sig.input("b_e", 6, PORT_B_E),
            sig.input("A", 6, 6, PORT_A), sig.input("B", 6, 6, PORT_B),
            sig.input("theta_dot_prime_u", 6, PORT_THETA_DOT_PRIME_U))


def decoupled_stage(osp: OperationalSpace, N: cs.SX, T: cs.SX, Tdb: cs.SX, Phi_e: cs.SX,
                    b_e: cs.SX, A: cs.SX | None, B: cs.SX | None, theta_dot_prime_u: cs.SX,
                    f_c_u: cs.SX, tau_0: cs.SX, f_c_ff: cs.SX | None = None) -> DecoupledTerms:
    """``build_decoupled_control``'s terms on the operational-space model ``osp``; A None:
    A = Lambda_0 (A T by ``osp.lambda_times``), B None: B = Lambda_0^-1 = ``osp.Lambda_inv``
    (000's dynamically decoupled metrics, no inverse formed); ``f_c_ff`` (6, in range N): a
    contact force command added to Omega_f(A) f_c_u unfiltered (the friction compensation of
    ``real_contact``; None: (21) as it stands)."""
    BN = cs.mtimes(osp.Lambda_inv if B is None else B, N)
    KN = Cholesky(cs.mtimes(N.T, BN))
    theta_dot_prime_cmd = theta_dot_prime_u - cs.mtimes(
        BN, KN.solve(cs.mtimes(N.T, theta_dot_prime_u)))
    AT = osp.lambda_times(T) if A is None else cs.mtimes(A, T)
    KT = Cholesky(cs.mtimes(T.T, AT))
    f_c_cmd = f_c_u - cs.mtimes(AT, KT.solve(cs.mtimes(T.T, f_c_u)))
    if f_c_ff is not None:
        f_c_cmd = f_c_cmd + f_c_ff
    accel = theta_dot_prime_cmd + cs.mtimes(Phi_e, f_c_cmd) + Tdb + b_e
    f = osp.lambda_times(accel + osp.bias) + f_c_cmd
    return DecoupledTerms(osp.torque(f, tau_0), f, theta_dot_prime_cmd, f_c_cmd,
                          min_ratio(osp.pivot_ratio, KN.pivot_ratio, KT.pivot_ratio))


def decoupled_outputs(sig: Signature, task: Task, q: cs.SX, q_dot: cs.SX, d: DecoupledTerms
                      ) -> None:
    """Declare tau (with tau_unsaturated, tau_safe: ``torque_command``), f, thetadot'_comm
    and f_c_cmd on ``sig``."""
    torque_command(sig, task, q, q_dot, d.tau, PORT_TAU_CMD)
    sig.output("f", d.f, PORT_F)
    sig.output("theta_dot_prime_cmd", d.theta_dot_prime_cmd,
               Port(_A, "θ̇'_comm", "(24), 000", "filtered motion command "
                    "Omega_m(B) theta_dot_prime_u", frame=LWA))
    sig.output("f_c_cmd", d.f_c_cmd, Port(_F, "f_c_cmd", "(25), 000", "filtered force command "
                                          "Omega_f(A) f_c_u", frame=LWA))


def build_force_loop(task: Task) -> Derived:
    """force_loop(f_meas, theta, N, Lambda_0o, alpha_d, z, k_p, k_i, dt) -> (alpha_meas, f_c_u,
    z_next, power, power_projected, pivot_ratio, stability): Fig. 5 and Figs. 6-7; with the
    task's [safety] force_loop_z_max, z_next = clamp(z + dt e, +-z_max) (anti-windup).

    alpha_meas = (N^T Lambda_0o^-1 N)^-1 N^T Lambda_0o^-1 f_meas, i.e. N alpha_meas =
    Omega_f(Lambda_0o) f_meas (every generalized inverse of N gives the same alpha after the
    filter; Lambda_0o = 0, no held object: Omega_f(1), ``force_filter``); e = alpha_d -
    alpha_meas; z_next = z + dt e; f_c_u = N (alpha_d + k_p e + k_i z_next) (k_p, k_i:
    per-contact gains, r each); power = theta^T f_meas; power_projected = theta^T
    Omega_f(Lambda_0o) f_meas (zero while the contacts hold); stability: the gains' condition
    (``force_loop_stability``); alpha_d >= 0 on a unilateral contact.
    """
    sig = Signature("force_loop")
    f_meas = sig.input("f_meas", 6, PORT_F_MEAS)
    theta = sig.input("theta", 6, PORT_THETA)
    N = sig.input("N", 6, _rank(task), PORT_N)
    fl = force_loop_stage(N, theta, f_meas, *force_loop_inputs(sig, task),
                          z_max=task.force_loop_z_max)
    sig.output("alpha_meas", fl.alpha_meas, PORT_ALPHA_MEAS)
    sig.output("f_c_u", fl.f_c_u, PORT_F_C_U)
    force_loop_outputs(sig, fl, task.force_loop_z_max)
    sig.output("pivot_ratio", fl.pivot_ratio, PORT_PIVOT_RATIO)
    sig.output("stability", fl.stability, PORT_STABILITY)
    return sig.function()


class ForceLoopTerms(NamedTuple):
    """The outputs of ``force_loop``: alpha_meas (r), f_c_u (6), z_next (r), the two powers,
    the pivot ratio of Lambda_0o and N^T Lambda_0o^-1 N, and the gains' stability condition."""

    alpha_meas: cs.SX
    f_c_u: cs.SX
    z_next: cs.SX
    power: cs.SX
    power_projected: cs.SX
    pivot_ratio: cs.SX
    stability: cs.SX


PORT_F_MEAS = Port(_F, "f'_meas", "Fig. 5, 000", "measured wrench, object gravity and velocity "
                   "terms removed, LWA at the operational frame", frame=LWA)
PORT_ALPHA_MEAS = Port("N", "α_meas", "Fig. 5, 000", "measured contact force magnitudes",
                       frame=_ON_N)
PORT_STABILITY = Port("1", "", "min_i min(1 + k_p_i, 2 - 2 k_p_i - k_i_i dt), "
                      "derive/proofs/force_loop_000.py", "the gains inside the sampled loop's "
                      "stability region (> 0); else STATUS_INVALID_INPUT", checks=("condition",))


def force_loop_inputs(sig: Signature, task: Task) -> tuple[cs.SX, ...]:
    """Declare the inputs of ``force_loop`` that no other stage of a tick gives: Lambda_0o
    (6 x 6), alpha_d, z, k_p, k_i (r each; alpha_d >= 0 on a unilateral contact), dt."""
    r = _rank(task)
    L0o = sig.input("Lambda_0o", 6, 6, Port(_LAMBDA, "Λ_0o", "Fig. 5, 000", "spatial inertia "
                                            "of the held object, LWA at the operational frame "
                                            "(SPD, or 0: no held object, filter Omega_f(1))",
                                            frame=LWA, checks=("symmetric",)))
    unilateral = _contact(task).unilateral
    alpha_d = sig.input("alpha_d", r, Port(
        "N", "α_d", "Fig. 5, 000", "desired contact force magnitudes" + (
            " (unilateral contact: must be >= 0, the robot pushes along each column of N)"
            if unilateral else ""), frame=_ON_N,
        checks=("nonnegative",) if unilateral else ()))
    z = sig.input("z", r, Port("N s", "z", "z⁺ = z + Δt e, Fig. 5, 000", "force-error "
                               "integrator state", frame=_ON_N))
    k_p = sig.input("k_p", r, Port("1", "k_p", "f_c_u = N (α_d + k_p e + k_i z⁺), Fig. 5, 000",
                                   "proportional force gains (r), -1 < k_p < 1 - k_i dt / 2",
                                   frame=_ON_N))
    k_i = sig.input("k_i", r, Port("1/s", "k_i", "f_c_u = N (α_d + k_p e + k_i z⁺), Fig. 5, 000",
                                   "integral force gains (r), >= 0", frame=_ON_N,
                                   checks=("nonnegative",)))
    dt = sig.input("dt", 1, Port("s", "Δt", "z⁺ = z + Δt e, Fig. 5, 000", "sample time",
                                 checks=("range",), bounds=DT_RANGE))
    return L0o, alpha_d, z, k_p, k_i, dt


def force_filter(N: cs.SX, L0o: cs.SX, f_meas: cs.SX) -> tuple[cs.SX, cs.SX]:
    """(alpha_meas, pivot_ratio): Fig. 5's filter, N alpha_meas = Omega_f(W) f_meas with
    W = Lambda_0o, or W = 1 where Lambda_0o = 0 exactly ("no held object": there is no
    inertial wrench Lambda_0o thetadot to remove, and Omega_f(1) = N (N^T N)^-1 N^T removes
    range T, which holds the tangential friction of a contact at o; docs/real-contact.md).
    pivot_ratio: of W and N^T W^-1 N (a nonzero singular Lambda_0o stays SINGULAR).
    "Exactly 0" is sum |Lambda_0o_ij| == 0 (a sum of non-negative numbers is 0 only if each
    is; 35 additions instead of 35 fmax), and W = Lambda_0o + [empty] 1: the same values as a
    select per entry, with 6 additions on the diagonal instead of 36 selects. The sum runs over
    the lower triangle, the only part the Cholesky factorisation reads (the wrapper refuses an
    asymmetric Lambda_0o first). With W = L L^T and Y = L^-1 N: N^T W^-1 N = Y^T Y and
    N^T W^-1 f_meas = Y^T (L^-1 f_meas), forward substitutions only (panda_rod tick_000:
    4 900 -> 4 831 SX operations, force_loop 505 -> 439)."""
    empty = sum((cs.fabs(L0o[i, j]) for j in range(6) for i in range(j, 6)), cs.SX(0)) == 0
    W = L0o + empty * cs.SX.eye(6)
    obj = Cholesky(W)
    Y = obj.solve_lower(N)  # L^-1 N
    K = Cholesky(cs.mtimes(Y.T, Y))
    return (K.solve(cs.mtimes(Y.T, obj.solve_lower(f_meas))),
            min_ratio(obj.pivot_ratio, K.pivot_ratio))


def contact_force_torque(osp: OperationalSpace, Phi_e: cs.SX, N: cs.SX) -> cs.SX:
    """J^T (N + Lambda_0 Phi_e N) (nv x r): the torque of (21) per newton of a contact force
    command f_c = N x (Omega_f(A) N = N since T^T N = 0; f = Lambda_0 (... + Phi_e f_c) + f_c,
    tau = J^T f + the null-space term, which does not depend on f_c). With Phi_e = 0 it is
    J^T N; on a compliant environment Lambda_0 Phi_e N dominates (panda_rod's valid sample:
    |Phi_e| = 32, the column 20-60 times J^T N's)."""
    return cs.mtimes(osp.J.T, N + osp.lambda_times(cs.mtimes(Phi_e, N)))


def force_loop_stage(N: cs.SX, theta: cs.SX, f_meas: cs.SX, L0o: cs.SX, alpha_d: cs.SX,
                     z: cs.SX, k_p: cs.SX, k_i: cs.SX, dt: cs.SX, *,
                     held_by: tuple[Task, cs.SX] | None = None,
                     z_max: float | None = None) -> ForceLoopTerms:
    """``build_force_loop``'s terms for the contact normals N and relative velocity theta.
    ``held_by`` = (task, P): a tick that knows the torque P (nv x r) its decoupled stage puts
    out per newton along each column of N (``contact_force_torque``) holds z where the
    integral's own torque P_i k_i z+_i would exceed an effort limit (anti-windup,
    ``robot.integral_hold``); the separate force_loop has no P: it integrates freely, or,
    with ``z_max`` (N s, the task's [safety] force_loop_z_max), z+ = clamp(z + dt e, +-z_max)."""
    alpha_meas, pivot_ratio = force_filter(N, L0o, f_meas)
    e = alpha_d - alpha_meas
    z_next = z + dt * e
    if z_max is not None:
        z_next = cs.fmin(cs.fmax(z_next, -z_max), z_max)
    if held_by is not None:
        task, P = held_by
        z_next = integral_hold(task, z, z_next, P * cs.repmat(k_i.T, P.size1(), 1))
    return ForceLoopTerms(alpha_meas, cs.mtimes(N, alpha_d + k_p * e + k_i * z_next), z_next,
                          cs.dot(theta, f_meas), cs.dot(theta, cs.mtimes(N, alpha_meas)),
                          pivot_ratio, force_loop_stability(k_p, k_i, dt))


def force_loop_outputs(sig: Signature, fl: ForceLoopTerms, z_max: float | None = None) -> None:
    """Declare z_next (clamped to +-``z_max`` where given), power and power_projected."""
    law = ("z⁺ = z + Δt e" if z_max is None
           else f"z⁺ = clamp(z + Δt e, -{z_max!r} N s, {z_max!r} N s)")
    sig.output("z_next", fl.z_next, Port("N s", "z⁺", f"{law}, Fig. 5, 000", "integrator "
                                         "state after this tick", frame=_ON_N))
    sig.output("power", fl.power, Port("W", "θᵀ f'_meas", "Fig. 6, 000",
                                       "power of the measured wrench"))
    sig.output("power_projected", fl.power_projected,
               Port("W", "θᵀ Ω_f f'_meas", "Figs. 6-7, 000", "power of the projected wrench: "
                    "zero while the contacts hold"))


def force_loop_stability(k_p: cs.SX, k_i: cs.SX, dt: cs.SX) -> cs.SX:
    """min_i min(1 + k_p_i, 2 - 2 k_p_i - k_i_i dt): > 0 iff every contact's sampled force loop
    (Fig. 5 on a sensor one tick late) has its roots in |z| < 1, for k_i >= 0 (the Schur
    conditions of z^2 + (k_p + k_i dt - 1) z - k_p, derive/proofs/force_loop_000.py)."""
    return cs.mmin(cs.vertcat(*[t for i in range(k_p.numel())
                                for t in (1 + k_p[i], 2 - 2 * k_p[i] - k_i[i] * dt)]))


DERIVATIONS = (
    Derivation("complement", build_complement, __name__, requires_contact("complement")),
    Derivation("projections", build_projections, __name__, requires_contact("projections")),
    Derivation("projections_general", build_projections_general, __name__,
               requires_contact("projections_general")),
    Derivation("contact", build_contact, __name__, requires_contact_geometry("contact")),
    Derivation("contact_dynamics", build_contact_dynamics, __name__,
               requires_contact("contact_dynamics", lambda_0=True)),
    Derivation("decoupled_control", build_decoupled_control, __name__,
               requires_contact("decoupled_control", lambda_0=True)),
    Derivation("force_loop", build_force_loop, __name__, requires_contact("force_loop")),
)
