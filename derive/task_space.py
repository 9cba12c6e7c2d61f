"""Paper 002 (Siciliano), Sec. 2.1: the task-space model of a translational task, on CasADi SX.

x (m = 3) is the position of the operational frame's origin in the world, ẋ = J_A q̇ (3) with
J_A (3 x n) the linear rows of the LOCAL_WORLD_ALIGNED frame Jacobian (for a position the
analytical and the geometric Jacobian coincide). From the joint-space model
M q̈ + C_q q̇ + g_q = τ − J_Aᵀ f, τ = J_Aᵀ u (4), with f the force the end effector exerts on the
environment (paper's sign), follows (1),

    B ẍ + C ẋ + μ_N + g = u − f,

with the dynamically consistent inverse J̄ = M⁻¹ J_Aᵀ B (n x 3, J_A J̄ = 1) and

    B = (J_A M⁻¹ J_Aᵀ)⁻¹                        (3 x 3; = J_A⁻ᵀ M J_A⁻¹ for m = n),
    C = J̄ᵀ C_q J̄ − B J̇_A J̄                     (= J_A⁻ᵀ (C_q − M J_A⁻¹ J̇_A) J_A⁻¹ for m = n),
    g = J̄ᵀ g_q                                   (= J_A⁻ᵀ g_q for m = n),
    μ_N = (J̄ᵀ C_q − B J̇_A)(1 − J̄ J_A) q̇       (3; the self-motion's velocity terms, m < n only),

C_q the Christoffel Coriolis matrix (derive/robot.py ``coriolis_matrix``). With
J_A J̄ = 1, J̄ᵀ M J̄ = B and J_A J̄̇ = −J̇_A J̄ this C gives Ḃ = C + Cᵀ (7), hence Ḃ − 2C
skew-symmetric (6), for m = n and for m < n. For m = n, x is a set of generalised coordinates
and B a true inertia; for a redundant arm (m < n) B is Khatib's pseudo-inertia (the paper's
"pseudo inertia matrix", [22]): it depends on the whole q, not on x, and (1) needs μ_N, which
the paper's model omits.

Ḃ is computed independently of C (tests check Ḃ = C + Cᵀ): Ḃ = −B (d/dt Λ⁻¹) B with
d/dt Λ⁻¹ = J̇_A M⁻¹ J_Aᵀ + (·)ᵀ − J_A M⁻¹ Ṁ M⁻¹ J_Aᵀ, Ṁ = C_q + C_qᵀ.

Linearity in the parameters (12)–(13) holds for m = n only (for m < n, B = (J_A M⁻¹ J_Aᵀ)⁻¹ is
rational in π): with q̇_r = J_A⁻¹ r and q̈_r = J_A⁻¹ (ṙ − J̇_A q̇_r),

    B ṙ + C r + g = J_A⁻ᵀ (M q̈_r + C_q(q, q̇) q̇_r + g_q) = Y(q, q̇, r, ṙ) π     (Slotine–Li),
    g = J_A⁻ᵀ G_q(q) θ = G(q) θ,

π the 10 dynamic parameters per body (Pinocchio's order: m, m c, I about the joint frame),
θ the first four of each body (m, m c). C_q(q, q̇) q̇_r is the Christoffel bilinear form, symmetric
in its two velocities, evaluated by polarisation of the velocity-product torque c(v) = C_q(q, v) v:
C_q(q, q̇) q̇_r = (c(q̇ + q̇_r) − c(q̇ − q̇_r)) / 4. Joint armature (zero on the committed robots)
is not a body parameter: with it, Y π = B ṙ + C r + g − J_A⁻ᵀ diag(armature) q̈_r.

Every solve is a guarded Cholesky factorisation (derive/linalg.py): M, Λ⁻¹ = J_A M⁻¹ J_Aᵀ and,
for the regressors, J_Aᵀ J_A; their smallest scale-aware pivot ratio is the output
``pivot_ratio`` (status SINGULAR below the threshold: J_A loses rank).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as cs

from .errors import TaskError
from .linalg import Cholesky, min_ratio
from .ports import Derivation, Derived, Port, Signature
from .robot import PORT_Q, PORT_Q_DOT, SymbolicRobot, coriolis_matrix, on_robot
from .spatial import Inertia

if TYPE_CHECKING:
    from .models import Robot
    from .task import Task

TASK_SIZE = 3
"""m: the translational task of paper 002 (x is the frame origin's position)."""
PARAMETERS_PER_BODY = 10
GRAVITY_PARAMETERS_PER_BODY = 4


@dataclass(frozen=True)
class TaskSpaceModel:
    """The terms of (1) at (q, q̇): x, ẋ (3), J_A (3 x n), J̇_A q̇ (3), J̇_A (3 x n), B, C, Ḃ
    (3 x 3), g (3), J̄ (n x 3), μ_N (3; zero for m = n), the joint gravity torque g_q (n), and
    the pivot ratio of the factorisations of M and Λ⁻¹ = J_A M⁻¹ J_Aᵀ."""

    x: cs.SX
    x_dot: cs.SX
    J_A: cs.SX
    J_dot_q_dot: cs.SX
    J_dot: cs.SX
    B: cs.SX
    C: cs.SX
    B_dot: cs.SX
    g: cs.SX
    J_bar: cs.SX
    mu_N: cs.SX
    g_q: cs.SX
    pivot_ratio: cs.SX

    @property
    def redundant(self) -> bool:
        return bool(self.J_A.shape[1] > TASK_SIZE)

    def null_space_torque(self, tau_0: cs.SX) -> cs.SX:
        """(1 − J_Aᵀ J̄ᵀ) τ_0 (n): a joint torque that leaves ẍ unchanged (J_A M⁻¹ (1 − J_Aᵀ
        J̄ᵀ) = 0)."""
        return tau_0 - cs.mtimes(self.J_A.T, cs.mtimes(self.J_bar.T, tau_0))


def time_derivative(sym: SymbolicRobot, A: cs.SX, q_dot: cs.SX) -> cs.SX:
    """d/dt A(q) along q̇ (the tangent map T(q) q̇ for the configuration)."""
    direction = cs.mtimes(sym.tangent_map(), q_dot)
    return cs.reshape(cs.jtimes(cs.vec(A), sym.q, direction), A.shape)


def task_space_model(sym: SymbolicRobot, q_dot: cs.SX) -> TaskSpaceModel:
    """``TaskSpaceModel`` from one expression graph (CRBA, RNEA for g_q, the frame Jacobian and
    its time variation, the Christoffel C_q), with Cholesky solves only."""
    n = sym.n
    v = sym.velocities(q_dot)
    M = sym.crba()
    J = sym.frame_jacobian()[:TASK_SIZE, :]
    J_dot = time_derivative(sym, J, q_dot)
    C_q = coriolis_matrix(sym, q_dot, M)
    g_q = sym.rnea(cs.SX.zeros(n), None, gravity=True)
    M_chol = Cholesky(M)
    Minv_Jt = M_chol.solve(J.T)
    Lambda_inv_chol = Cholesky(M_chol.congruence_inverse(J.T))
    B = Lambda_inv_chol.inverse()
    J_bar = cs.mtimes(Minv_Jt, B)
    C = cs.mtimes(J_bar.T, cs.mtimes(C_q, J_bar)) - cs.mtimes(B, cs.mtimes(J_dot, J_bar))
    X = cs.mtimes(J_dot, Minv_Jt)
    Lambda_inv_dot = X + X.T - cs.mtimes(Minv_Jt.T, cs.mtimes(C_q + C_q.T, Minv_Jt))
    B_dot = -cs.mtimes(B, cs.mtimes(Lambda_inv_dot, B))
    if n > TASK_SIZE:
        q_dot_N = q_dot - cs.mtimes(J_bar, cs.mtimes(J, q_dot))
        mu_N = cs.mtimes(J_bar.T, cs.mtimes(C_q, q_dot_N)) - cs.mtimes(B, cs.mtimes(J_dot,
                                                                                     q_dot_N))
    else:
        mu_N = cs.SX.zeros(TASK_SIZE)
    oMf = sym.frame_placement()
    return TaskSpaceModel(oMf.p, cs.mtimes(J, q_dot), J,
                          sym.frame_jdot_qd(q_dot, v=v)[:TASK_SIZE], J_dot, B, C, B_dot,
                          cs.mtimes(J_bar.T, g_q), J_bar, mu_N, g_q,
                          min_ratio(M_chol.pivot_ratio, Lambda_inv_chol.pivot_ratio))


@dataclass(frozen=True)
class SquareJacobian:
    """J_A⁻¹ and J_A⁻ᵀ for m = n by the normal equations (J_Aᵀ J_A)⁻¹ J_Aᵀ (guarded Cholesky;
    ``pivot_ratio`` small where J_A loses rank)."""

    J_A: cs.SX
    normal: Cholesky

    @property
    def pivot_ratio(self) -> cs.SX:
        return self.normal.pivot_ratio

    def inverse_times(self, r: cs.SX) -> cs.SX:
        """J_A⁻¹ r."""
        return self.normal.solve(cs.mtimes(self.J_A.T, r))

    def inverse_transpose_times(self, y: cs.SX) -> cs.SX:
        """J_A⁻ᵀ y = J_A (J_Aᵀ J_A)⁻¹ y."""
        return cs.mtimes(self.J_A, self.normal.solve(y))


def square_jacobian(J_A: cs.SX) -> SquareJacobian:
    return SquareJacobian(J_A, Cholesky(cs.mtimes(J_A.T, J_A)))


def _body_inertias(sym: SymbolicRobot, pi: cs.SX, per_body: int) -> list[Inertia]:
    """Inertias of the bodies from their stacked parameters (``per_body`` = 10: all of them;
    4: m and m c, the rotational inertia zero)."""
    inertias = [sym.inertia[0]]
    for i in range(sym.n):
        p = pi[per_body * i: per_body * (i + 1)]
        full = p if per_body == PARAMETERS_PER_BODY else cs.vertcat(
            p, cs.SX.zeros(PARAMETERS_PER_BODY - per_body))
        inertias.append(Inertia.from_dynamic_parameters(full))
    return inertias


def joint_reference_regressor(sym: SymbolicRobot, q_dot: cs.SX, q_dot_r: cs.SX,
                              q_ddot_r: cs.SX) -> cs.SX:
    """Y_q (n x 10 n) with Y_q π = M q̈_r + C_q(q, q̇) q̇_r + g_q (Slotine–Li, without
    armature): RNEA is linear in π, the Christoffel term by polarisation (module docstring)."""
    pi = cs.SX.sym("pi", PARAMETERS_PER_BODY * sym.n)
    inertias = _body_inertias(sym, pi, PARAMETERS_PER_BODY)
    zero = cs.SX.zeros(sym.n)

    def velocity_product(w: cs.SX) -> cs.SX:
        return sym.rnea(w, None, gravity=False, inertias=inertias)

    tau = (sym.rnea(zero, q_ddot_r, gravity=False, inertias=inertias)
           + (velocity_product(q_dot + q_dot_r) - velocity_product(q_dot - q_dot_r)) / 4
           + sym.rnea(zero, None, gravity=True, inertias=inertias))
    return cs.jacobian(tau, pi)


def joint_gravity_regressor(sym: SymbolicRobot) -> cs.SX:
    """G_q (n x 4 n) with g_q = G_q θ, θ = (m, m c) per body."""
    theta = cs.SX.sym("theta", GRAVITY_PARAMETERS_PER_BODY * sym.n)
    g_q = sym.rnea(cs.SX.zeros(sym.n), None, gravity=True,
                   inertias=_body_inertias(sym, theta, GRAVITY_PARAMETERS_PER_BODY))
    return cs.jacobian(g_q, theta)


def task_space_regressor(sym: SymbolicRobot, q_dot: cs.SX, r: cs.SX, r_dot: cs.SX
                         ) -> tuple[cs.SX, cs.SX]:
    """(Y (3 x 10 n), pivot ratio of J_Aᵀ J_A) with Y π = B ṙ + C r + g (12), m = n only."""
    J = sym.frame_jacobian()[:TASK_SIZE, :]
    Jinv = square_jacobian(J)
    q_dot_r = Jinv.inverse_times(r)
    q_ddot_r = Jinv.inverse_times(r_dot - cs.mtimes(time_derivative(sym, J, q_dot), q_dot_r))
    Y_q = joint_reference_regressor(sym, q_dot, q_dot_r, q_ddot_r)
    return Jinv.inverse_transpose_times(Y_q), Jinv.pivot_ratio


# --- ports --------------------------------------------------------------------------------

WORLD = "world"
PORT_X = Port("m", "x", "x = k(q), (2), 002", "position of the operational frame's origin",
              frame=WORLD)
PORT_X_DOT = Port("m/s", "ẋ", "ẋ = J_A q̇, (3), 002", "velocity of the frame's origin",
                  frame=WORLD)
PORT_J_A = Port("m/rad|1", "J_A", "ẋ = J_A q̇, (3), 002", "task Jacobian (3 x n): linear rows "
                "of the LOCAL_WORLD_ALIGNED frame Jacobian", frame=WORLD)
PORT_JDOT_QDOT = Port("m/s^2", "J̇_A q̇", "ẍ = J_A q̈ + J̇_A q̇", "classical acceleration of the "
                      "frame's origin at q_ddot = 0 (no gravity)", frame=WORLD)
PORT_B = Port("kg", "B(x)", "B = (J_A M⁻¹ J_Aᵀ)⁻¹, (1), (5), 002", "task-space inertia (m = n) "
              "or pseudo-inertia (m < n), symmetric positive definite", frame=WORLD)
PORT_C = Port("kg/s", "C(x, ẋ)", "C = J̄ᵀ C_q J̄ − B J̇_A J̄, Ḃ − 2C skew, (6)-(7), 002",
              "task-space Coriolis matrix from the Christoffel C_q", frame=WORLD)
PORT_B_DOT = Port("kg/s", "Ḃ", "Ḃ = C + Cᵀ, (7), 002", "time derivative of B along q_dot",
                  frame=WORLD)
PORT_G = Port("N", "g(x)", "g = J̄ᵀ g_q, (1), (9), 002", "task-space gravity force",
              frame=WORLD)
PORT_MU_N = Port("N", "μ_N", "B ẍ + C ẋ + μ_N + g = u − f (m < n)", "velocity terms of the "
                 "self-motion, (J_bar^T C_q - B J_dot)(1 - J_bar J_A) q_dot (redundant arm)",
                 frame=WORLD)
PORT_PIVOT = Port("1", "", "min_k d_k / max_j |A_jj| over the Cholesky pivots", "smallest "
                  "relative Cholesky pivot (M, J_A M^-1 J_A^T; J_A^T J_A for the regressors); "
                  "below the threshold the call returns STATUS_SINGULAR", checks=("pivot",))
PORT_R = Port("m/s", "r", "r = ẋ − e, (30), 002", "reference velocity", frame=WORLD)
PORT_R_DOT = Port("m/s^2", "ṙ", "ṙ = ẍ − ė, (31), 002", "reference acceleration", frame=WORLD)
PORT_Y = Port("N/kg, N/(kg m), N/(kg m^2) for the columns m, m c, I of each body",
              "Y(x, ẋ, r, ṙ)", "B ṙ + C r + g = Y π, (12), 002", "Slotine-Li task-space "
              "regressor over the 10 dynamic parameters per body (m, m c, I about the joint "
              "frame origin)", frame="rows: world; parameters in each body's joint frame")
PORT_G_REG = Port("N/kg, N/(kg m) for the columns m, m c of each body", "G(x)",
                  "g = G θ, (13), 002", "task-space gravity regressor over (m, m c) per body",
                  frame="rows: world; parameters in each body's joint frame")
PORT_G_Q_REG = Port("(N m|N)/kg, (N m|N)/(kg m)", "G_q(q)", "g_q = G_q θ", "joint-space "
                    "gravity regressor over (m, m c) per body", frame="parameters in each "
                    "body's joint frame")


def requires_square(fn: str) -> Callable[[Task], None]:
    """Precondition of the functions that need m = n = 3 (linearity in π of B, C, g)."""
    def requires(task: Task) -> None:
        if task.robot.nv != TASK_SIZE:
            raise TaskError(f"{task.functions_field}: '{fn}' needs nv = 3 joints (m = n): for "
                            f"a redundant arm (nv = {task.robot.nv}) B = (J_A M^-1 J_A^T)^-1 "
                            "is not linear in the dynamic parameters (12)")
    return requires


def requires_task_dofs(fn: str) -> Callable[[Task], None]:
    """Precondition of every function of paper 002: nv >= 3 (J_A M⁻¹ J_Aᵀ invertible)."""
    def requires(task: Task) -> None:
        if task.robot.nv < TASK_SIZE:
            raise TaskError(f"{task.functions_field}: '{fn}' needs nv >= 3 joints for the "
                            f"translational task; the robot has nv = {task.robot.nv}")
    return requires


# --- builders -----------------------------------------------------------------------------


def build_task_space_dynamics(robot: Robot) -> Derived:
    """task_space_dynamics(q, q_dot) -> (x, x_dot, J_A, Jdot_qdot, B, C, Bdot, g[, mu_N],
    pivot_ratio): the terms of (1)–(7), module docstring."""
    sig = Signature("task_space_dynamics")
    q = sig.input("q", robot.nq, PORT_Q)
    q_dot = sig.input("q_dot", robot.nv, PORT_Q_DOT)
    ts = task_space_model(SymbolicRobot(robot, q), q_dot)
    sig.output("x", ts.x, PORT_X)
    sig.output("x_dot", ts.x_dot, PORT_X_DOT)
    sig.output("J_A", ts.J_A, PORT_J_A)
    sig.output("Jdot_qdot", ts.J_dot_q_dot, PORT_JDOT_QDOT)
    sig.output("B", ts.B, PORT_B)
    sig.output("C", ts.C, PORT_C)
    sig.output("Bdot", ts.B_dot, PORT_B_DOT)
    sig.output("g", ts.g, PORT_G)
    if ts.redundant:
        sig.output("mu_N", ts.mu_N, PORT_MU_N)
    sig.output("pivot_ratio", ts.pivot_ratio, PORT_PIVOT)
    return sig.function()


def build_task_space_regressor(robot: Robot) -> Derived:
    """task_space_regressor(q, q_dot, r, r_dot) -> (Y[3 x 10 n], pivot_ratio):
    Y π = B ṙ + C r + g (12), m = n."""
    sig = Signature("task_space_regressor")
    q = sig.input("q", robot.nq, PORT_Q)
    q_dot = sig.input("q_dot", robot.nv, PORT_Q_DOT)
    r = sig.input("r", TASK_SIZE, PORT_R)
    r_dot = sig.input("r_dot", TASK_SIZE, PORT_R_DOT)
    Y, pivot = task_space_regressor(SymbolicRobot(robot, q), q_dot, r, r_dot)
    sig.output("Y", Y, PORT_Y)
    sig.output("pivot_ratio", pivot, PORT_PIVOT)
    return sig.function()


def build_gravity_regressor(robot: Robot) -> Derived:
    """gravity_regressor(q) -> ([G[3 x 4 n],] G_q[n x 4 n][, pivot_ratio]): g_q = G_q θ for
    any n; for m = n also g = G θ = J_A⁻ᵀ G_q θ (13) with the pivot of J_Aᵀ J_A."""
    sig = Signature("gravity_regressor")
    q = sig.input("q", robot.nq, PORT_Q)
    sym = SymbolicRobot(robot, q)
    G_q = joint_gravity_regressor(sym)
    if robot.nv == TASK_SIZE:
        Jinv = square_jacobian(sym.frame_jacobian()[:TASK_SIZE, :])
        sig.output("G", Jinv.inverse_transpose_times(G_q), PORT_G_REG)
        sig.output("G_q", G_q, PORT_G_Q_REG)
        sig.output("pivot_ratio", Jinv.pivot_ratio, PORT_PIVOT)
    else:
        sig.output("G_q", G_q, PORT_G_Q_REG)
    return sig.function()


DERIVATIONS = (
    Derivation("task_space_dynamics", on_robot(build_task_space_dynamics), __name__,
               requires_task_dofs("task_space_dynamics")),
    Derivation("task_space_regressor", on_robot(build_task_space_regressor), __name__,
               requires_square("task_space_regressor")),
    Derivation("gravity_regressor", on_robot(build_gravity_regressor), __name__,
               requires_task_dofs("gravity_regressor")),
)
