"""Paper 002 (Siciliano), Sec. 5: parallel force/position *regulation* of a translational task.

The task point is the operational frame's origin x = k(q) (3, world), ẋ = J_A q̇ (3) with J_A the
linear rows of the LOCAL_WORLD_ALIGNED frame Jacobian (3 x nv). Signs: f in (1) and (14) is the
force the robot exerts on the environment, and so is the input ``f_meas`` (the project's
convention for every measured contact force, docs/conventions.md), so Δf = f_d − f_meas (the
convention after (21), Δx = x_d − x, which (48)–(83) keep). Generated functions (state z →
z_next, dt):

- ``parallel_pid``                   (48) with a user-given gravity estimate ĝ = G θ̂ (13): θ̂ =
                                     the model's θ is the perfect case (44), (47), any other θ̂
                                     the imperfect one (62)–(65); z = ι = ∫Δf (3);
- ``parallel_pid_adaptive_gravity``  (48) with the adaptive law (66); z = (ι, θ̂) (3 + r);
- ``parallel_output_feedback``       (69) with the filters (68), (70), k_φ = k_D k_I / k_P (83);
                                     z = (ι, χ, φ[, χ_q]) (9 [+ nv]); no velocity is used;
- ``parallel_output_feedback_init``  the initial state that makes (71) hold: χ = x, φ = (β/α) Δf
                                     (docs/errata.md: (71) prints φ(0) = β Δf(0)).

Joint torque: τ = J_Aᵀ (u − ĝ(x)) + ĝ(q) + τ_N, which is τ = J_Aᵀ u (4) for m = n (ĝ(x) =
J_A⁻ᵀ ĝ(q)) and uses the joint gravity directly for a redundant arm (m = 3 < n), where g(x) is
not defined. There τ_N = −k_N Nᵀ N q̇, N = I − J̄ J_A, J̄ = M⁻¹ J_Aᵀ (J_A M⁻¹ J_Aᵀ)⁻¹, damps the
self-motion: J_A M⁻¹ Nᵀ = 0 (no task-space acceleration) and q̇ᵀ τ_N = −k_N |N q̇|² ≤ 0 (it only
dissipates). What changes in the claims for m < n: the equilibria (44), (47), (64)–(65) are
unchanged (at rest J_Aᵀ (u − f) = 0 with J_A of full row rank), B becomes the pseudo-inertia
(J_A M⁻¹ J_Aᵀ)⁻¹ and the paper's Lyapunov proofs (m = n) do not cover the self-motion: x
converges, q reaches some point of the self-motion manifold (not unique), and a gravity error
with a null-space component, Nᵀ (ĝ(q) − g(q)) ≠ 0, makes the posture drift at the steady rate
k_N Nᵀ N q̇ = Nᵀ (ĝ − g). The adaptive law (66) sees only the task-space error, so its converged
θ̂ generally leaves such a component: on the Panda the hand settles at (44) while q̇ stays at
1.5e-3 rad/s (tests/test_parallel_regulation.py).

Gain conditions. The paper's conditions for (48) and (66) (P (59), Q (61) positive definite, V̇,
Ẇ ≤ 0) all involve the stiffness k or λ_M of B (5), e.g. k_D (1 + k_F) > λ_M k_I for every k:
they are sufficient, not checkable on the inputs, and not checked. For (69), −V̇′ ≥ 0 with S (80)
needs β k_D > k_P and α k_P (1 + k_F) > β k_D k_I whatever B and k are (the (ė, ė) and (v, v)
entries of −(Hᵀ S + S H)/2); the full condition adds B-dependent inequalities, so these two are
necessary for the paper's certificate, not sufficient for stability. The output
``gain_margin`` = min(β k_D / k_P − 1, α k_P (1 + k_F) / (β k_D k_I) − 1) carries the contract
check ``condition``: outside (<= 0) the call returns INVALID_INPUT. dt has the check ``range``,
[DT_RANGE[0], DT_MAX].

Sampling: ι and θ̂ by forward Euler (the law at tick k uses z_k); the filters (68), (70) by their
exact zero-order-hold discretisation a = exp(−α dt), under which −α φ + β Δf + K v = 0 holds at
every tick when it holds at the first (f_meas = K (x − x_0)): (71) in discrete time.

The robot terms: G from derive/task_space.py (``joint_gravity_regressor``); x, J_A, g and the
factorisations of M and J_A M⁻¹ J_Aᵀ in ``TaskPoint`` (position-level only: the regulators need
no task-space velocity terms, which ``task_space_model`` would add to the kernel).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as cs

from hybridgen.runtime.core.contract import DT_RANGE

from ..errors import TaskError
from ..linalg import Cholesky, min_ratio
from ..ports import Derivation, Derived, Port, Signature
from ..robot import (
    PORT_Q,
    PORT_Q_DOT,
    SymbolicRobot,
    adaptation_gate,
    frame_dofs,
    integral_hold,
    torque_command,
)
from ..task_space import GRAVITY_PARAMETERS_PER_BODY, joint_gravity_regressor
from .parallel_tracking import DT_MAX, PORT_F_D, PORT_F_MEAS

if TYPE_CHECKING:
    from ..task import Task

M_TASK = 3
"""Task dimension m: the frame origin's position (Sec. 2.1: m = 3, translational)."""

WORLD = "world"


# --- robot terms at the position level -------------------------------------------------------


@dataclass(frozen=True)
class TaskPoint:
    """x (3), J_A (3 x nv), g(q) (nv), G(q) (nv x r, g = G θ), and for nv > 3 the Cholesky
    factors of M and J_A M⁻¹ J_Aᵀ; ``pivot_ratio``: of J_A J_Aᵀ (nv = 3) or of M and
    J_A M⁻¹ J_Aᵀ (nv > 3)."""

    x: cs.SX
    J_A: cs.SX
    g: cs.SX
    G: cs.SX
    pivot_ratio: cs.SX
    M_chol: Cholesky | None
    MinvJt: cs.SX | None
    Lambda_inv_chol: Cholesky

    @property
    def redundant(self) -> bool:
        return self.M_chol is not None

    def transpose_inverse(self, Y: cs.SX) -> cs.SX:
        """J̄ᵀ Y (3 x k): J_A⁻ᵀ Y for nv = 3, (J_A M⁻¹ J_Aᵀ)⁻¹ J_A M⁻¹ Y (dynamically consistent)
        for nv > 3; maps joint gravity to task space, g(x) = J̄ᵀ g(q)."""
        if self.MinvJt is None:
            return self.Lambda_inv_chol.solve(cs.mtimes(self.J_A, Y))
        return self.Lambda_inv_chol.solve(cs.mtimes(self.MinvJt.T, Y))

    def null_damping(self, k_N: cs.SX, w: cs.SX) -> cs.SX:
        """τ_N = −k_N Nᵀ N w (nv), N = I − J̄ J_A (only for nv > 3)."""
        assert self.MinvJt is not None
        Nw = w - cs.mtimes(self.MinvJt, self.Lambda_inv_chol.solve(cs.mtimes(self.J_A, w)))
        NtNw = Nw - cs.mtimes(self.J_A.T, self.Lambda_inv_chol.solve(cs.mtimes(self.MinvJt.T, Nw)))
        return -k_N * NtNw


def task_point(task: Task, q: cs.SX) -> TaskPoint:
    sym = SymbolicRobot(task.robot, q)
    nv = task.robot.nv
    J_A = sym.frame_jacobian()[:M_TASK, :]
    g = sym.gravity()
    G = joint_gravity_regressor(sym)
    x = sym.frame_placement().p
    if nv == M_TASK:
        K = Cholesky(cs.mtimes(J_A, J_A.T))
        return TaskPoint(x, J_A, g, G, K.pivot_ratio, None, None, K)
    Mc = Cholesky(sym.crba())
    MinvJt = Mc.solve(J_A.T)
    K = Cholesky(cs.mtimes(J_A, MinvJt))
    return TaskPoint(x, J_A, g, G, min_ratio(Mc.pivot_ratio, K.pivot_ratio), Mc, MinvJt, K)


def n_gravity_parameters(task: Task) -> int:
    """r = 4 per body (13)."""
    return GRAVITY_PARAMETERS_PER_BODY * task.robot.nv


# --- ports ----------------------------------------------------------------------------------

PORT_X_D = Port("m", "x_d", "(48), 002", "desired position of the frame origin (constant set "
                "point)", frame=WORLD)
PORT_DT = Port("s", "dt", "ι_next = ι + dt Δf", f"sample time, {DT_RANGE[0]!r} <= dt <= "
               f"{DT_MAX!r}", checks=("range",), bounds=(DT_RANGE[0], DT_MAX))
PORT_Q_DOT_UNUSED = Port("rad/s|m/s", "q̇", PORT_Q_DOT.equation, "joint velocity (nv): read by "
                         "tau_safe only, the law (69) does not use it")
PORT_THETA = Port("kg, kg m per entry", "θ̂", "g = G θ, (13), 002", "gravity parameters, per "
                  "body: m, m c_x, m c_y, m c_z (joint frame, pinocchio toDynamicParameters()"
                  "[:4]); the model's values give g_hat = g", frame="m c in each body's joint "
                  "frame")
PORT_PIVOT = Port("1", "", "min_k d_k / max_j |A_jj|", "smallest relative Cholesky pivot of "
                  "J_A J_A^T (nv = 3) or of M and J_A M^-1 J_A^T (nv > 3); below the threshold "
                  "the call returns STATUS_SINGULAR", checks=("pivot",))
PORT_U = Port("N", "u", "(48)/(69), 002", "task-space force of the law; tau = J_A^T (u - g_hat(x))"
              " + g_hat(q) + tau_N", frame=WORLD)
PORT_X = Port("m", "x", "x = k(q), (2), 002", "position of the frame origin", frame=WORLD)
PORT_DELTA_F = Port("N", "Δf", "Δf = f_d − f, (21), 002", "force error f_d - f_meas",
                    frame=WORLD)
PORT_TAU = Port("N m|N", "τ", "τ = J_Aᵀ u, (4), 002", "joint torque command")


def _gain(symbol: str, unit: str, equation: str, what: str) -> Port:
    return Port(unit, symbol, equation, f"{what} (scalar, > 0)", checks=("positive",))


@dataclass(frozen=True)
class _Common:
    q: cs.SX
    q_dot: cs.SX
    x_d: cs.SX
    f_d: cs.SX
    f_meas: cs.SX
    z: cs.SX
    dt: cs.SX
    k_P: cs.SX
    k_D: cs.SX
    k_F: cs.SX
    k_I: cs.SX
    k_N: cs.SX | None


def _inputs(sig: Signature, task: Task, n_z: int, z_port: Port, q_dot_port: Port = PORT_Q_DOT
            ) -> _Common:
    robot = task.robot
    q = sig.input("q", robot.nq, PORT_Q)
    q_dot = sig.input("q_dot", robot.nv, q_dot_port)
    x_d = sig.input("x_d", M_TASK, PORT_X_D)
    f_d = sig.input("f_d", M_TASK, PORT_F_D)
    f_meas = sig.input("f_meas", M_TASK, PORT_F_MEAS)
    z = sig.input("z", n_z, z_port)
    dt = sig.input("dt", 1, PORT_DT)
    k_P = sig.input("k_P", 1, _gain("k_P", "N/m", "(48), 002", "position gain"))
    k_D = sig.input("k_D", 1, _gain("k_D", "N s/m", "(48), 002", "velocity gain"))
    k_F = sig.input("k_F", 1, _gain("k_F", "1", "(48), 002", "force gain"))
    k_I = sig.input("k_I", 1, _gain("k_I", "1/s", "(48), 002", "force integral gain"))
    k_N = None
    if robot.nv > M_TASK:
        k_N = sig.input("k_N", 1, _gain("k_N", "N m s/rad", "τ_N = −k_N Nᵀ N q̇",
                                        "null-space damping of the self-motion (nv > 3)"))
    return _Common(q, q_dot, x_d, f_d, f_meas, z, dt, k_P, k_D, k_F, k_I, k_N)


def _z_port(layout: str, equation: str) -> Port:
    return Port("per block (see description)", "z", equation, f"controller state: {layout}",
                frame="world (iota, chi, phi); joint space (chi_q); each body's joint frame "
                "(theta_hat)")


def _pid_force(c: _Common, x: cs.SX, velocity: cs.SX, iota: cs.SX) -> tuple[cs.SX, cs.SX]:
    """(u − ĝ(x), Δf) of (48)/(69): k_P Δx − k_D v + f_d + k_F Δf + k_I ι."""
    delta_f = c.f_d - c.f_meas
    u = c.k_P * (c.x_d - x) - c.k_D * velocity + c.f_d + c.k_F * delta_f + c.k_I * iota
    return u, delta_f


def _iota_next(task: Task, c: _Common, tp: TaskPoint, iota: cs.SX, delta_f: cs.SX) -> cs.SX:
    """ι_next = ι + dt Δf (48), held per axis where the integral's own torque J_Aᵀ k_I ι
    would exceed an effort limit (anti-windup, ``robot.integral_hold``, docs/safety.md)."""
    return integral_hold(task, iota, iota + c.dt * delta_f, c.k_I * tp.J_A.T)


def _torque(tp: TaskPoint, u_free: cs.SX, g_hat_q: cs.SX, tau_N: cs.SX | None) -> cs.SX:
    """τ = J_Aᵀ (u − ĝ(x)) + ĝ(q) [+ τ_N]."""
    tau = cs.mtimes(tp.J_A.T, u_free) + g_hat_q
    return tau if tau_N is None else tau + tau_N


def _task_outputs(sig: Signature, tp: TaskPoint, u_free: cs.SX, g_hat_q: cs.SX,
                  delta_f: cs.SX) -> None:
    sig.output("u", u_free + tp.transpose_inverse(g_hat_q), PORT_U)
    sig.output("x", tp.x, PORT_X)
    sig.output("delta_f", delta_f, PORT_DELTA_F)
    sig.output("pivot_ratio", tp.pivot_ratio, PORT_PIVOT)


# --- builders -------------------------------------------------------------------------------


def build_parallel_pid(task: Task) -> Derived:
    """parallel_pid(q, q_dot, x_d, f_d, f_meas, z, dt, k_P, k_D, k_F, k_I[, k_N], theta_hat)
    -> (tau, tau_unsaturated, tau_safe, z_next, u, x, delta_f, pivot_ratio): (48),

        u = k_P Δx − k_D ẋ + ĝ(x) + f_d + k_F Δf + k_I ι,   ĝ = G θ̂ (13),   ι_next = ι + dt Δf,

    with ẋ = J_A q̇. Imperfect compensation (62)–(65) is θ̂ ≠ θ (a constant estimate), rather
    than a flag or ν → ∞ of the adaptive law: the two cases have different inputs (θ̂ given
    vs. in the state) and the adaptive law refuses ν <= 0, so no value switches a law off."""
    r = n_gravity_parameters(task)
    sig = Signature("parallel_pid")
    c = _inputs(sig, task, M_TASK, _z_port("iota = int delta_f dt (3, N s)", "(48), 002"))
    theta_hat = sig.input("theta_hat", r, PORT_THETA)
    tp = task_point(task, c.q)
    u_free, delta_f = _pid_force(c, tp.x, cs.mtimes(tp.J_A, c.q_dot), c.z)
    g_hat_q = cs.mtimes(tp.G, theta_hat)
    tau_N = None if c.k_N is None else tp.null_damping(c.k_N, c.q_dot)
    torque_command(sig, task, c.q, c.q_dot, _torque(tp, u_free, g_hat_q, tau_N), PORT_TAU)
    sig.output("z_next", _iota_next(task, c, tp, c.z, delta_f),
               Port("N s", "ι", "(48), 002", "next state"))
    _task_outputs(sig, tp, u_free, g_hat_q, delta_f)
    return sig.function()


def build_parallel_pid_adaptive_gravity(task: Task) -> Derived:
    """parallel_pid_adaptive_gravity(q, q_dot, x_d, f_d, f_meas, z, dt, k_P, k_D, k_F, k_I
    [, k_N], nu, delta) -> (tau, ..., z_next, u, x, delta_f, pivot_ratio): (48) with
    ĝ = G θ̂ and the adaptive law (66),

        θ̂̇ = −(1/ν) G(x)ᵀ (ẋ − δ (Δx + k_I k_P⁻¹ ι)),   G(x) = J̄ᵀ G(q),

    z = (ι, θ̂), both by forward Euler. With θ̃ = θ − θ̂ (63) this is the law that cancels the
    cross term of W′ (67) for γ = δ k k_I / k_P in Q (61) (the 'keen' γ of the paper). θ̂ is
    held (θ̂_next = θ̂) on a tick whose pivot ratio is below NEAR_SINGULAR_THRESHOLD or whose
    torque exceeds an effort limit (``adaptation_gate``): G(x) ∝ 1/ratio there."""
    r = n_gravity_parameters(task)
    sig = Signature("parallel_pid_adaptive_gravity")
    c = _inputs(sig, task, M_TASK + r, _z_port(f"(iota (3, N s), theta_hat ({r}, per body m, "
                                                "m c: kg, kg m))", "(48), (66), 002"))
    nu = sig.input("nu", 1, _gain("ν", "N m/kg^2 (mass entries)", "(66), 002",
                                  "inverse adaptation gain"))
    delta = sig.input("delta", 1, _gain("δ", "1/s", "(61), (66), 002", "Lyapunov constant of "
                                        "Q (61) in the adaptive law (k_D > delta lambda_M)"))
    iota, theta_hat = c.z[:M_TASK], c.z[M_TASK:]
    tp = task_point(task, c.q)
    x_dot = cs.mtimes(tp.J_A, c.q_dot)
    u_free, delta_f = _pid_force(c, tp.x, x_dot, iota)
    g_hat_q = cs.mtimes(tp.G, theta_hat)
    s = x_dot - delta * (c.x_d - tp.x + c.k_I / c.k_P * iota)
    theta_dot = -cs.mtimes(tp.transpose_inverse(tp.G).T, s) / nu
    tau_N = None if c.k_N is None else tp.null_damping(c.k_N, c.q_dot)
    tau = _torque(tp, u_free, g_hat_q, tau_N)
    torque_command(sig, task, c.q, c.q_dot, tau, PORT_TAU)
    gate = adaptation_gate(task, tau, tp.pivot_ratio)  # held near a singularity, on saturation
    sig.output("z_next", cs.vertcat(_iota_next(task, c, tp, iota, delta_f),
                                    theta_hat + gate * c.dt * theta_dot),
               Port("N s; kg, kg m", "(ι, θ̂)", "(48), (66), 002", "next state",
                    frame="iota: world; theta_hat: m c in each body's joint frame"))
    _task_outputs(sig, tp, u_free, g_hat_q, delta_f)
    return sig.function()


def _filter_inputs(sig: Signature) -> tuple[cs.SX, cs.SX]:
    alpha = sig.input("alpha", 1, _gain("α", "1/s", "(68), (70), 002", "filter pole"))
    beta = sig.input("beta", 1, _gain("β", "1/s", "(68), (70), 002", "filter gain"))
    return alpha, beta


def _of_layout(task: Task) -> str:
    extra = ""
    if task.robot.nv > M_TASK:
        extra = f", chi_q ({task.robot.nv}, rad|m: the same filter on q)"
    return f"(iota (3, N s), chi (3, m: v = beta (x - chi)), phi (3, N){extra})"


def build_parallel_output_feedback(task: Task) -> Derived:
    """parallel_output_feedback(q, q_dot, x_d, f_d, f_meas, z, dt, k_P, k_D, k_F, k_I[, k_N],
    alpha, beta) -> (tau, ..., z_next, u, x, delta_f, pivot_ratio, v, k_phi, gain_margin):
    (69),

        u = k_P Δx − k_D v + g(x) + f_d + k_F Δf + k_I ι − k_φ φ,   k_φ = k_D k_I / k_P (83),

    v = β s/(s + α) x (68) as v = β (x − χ), χ̇ = α (x − χ); φ = β/(s + α) Δf (70); exact ZOH
    steps χ_next = x + a (χ − x), φ_next = a φ + (β/α)(1 − a) Δf, a = exp(−α dt). For nv > 3
    the null-space damping uses v_q = β (q − χ_q) from the same filter on q (no q̇ is read)."""
    robot = task.robot
    red = robot.nv > M_TASK
    n_z = 3 * M_TASK + (robot.nv if red else 0)
    sig = Signature("parallel_output_feedback")
    c = _inputs(sig, task, n_z, _z_port(_of_layout(task), "(68)-(70), 002"), PORT_Q_DOT_UNUSED)
    alpha, beta = _filter_inputs(sig)
    iota, chi, phi = c.z[:3], c.z[3:6], c.z[6:9]
    tp = task_point(task, c.q)
    v = beta * (tp.x - chi)
    k_phi = c.k_D * c.k_I / c.k_P
    u_free, delta_f = _pid_force(c, tp.x, v, iota)
    u_free = u_free - k_phi * phi
    a = cs.exp(-alpha * c.dt)
    z_next = [_iota_next(task, c, tp, iota, delta_f), tp.x + a * (chi - tp.x),
              a * phi + beta / alpha * (1 - a) * delta_f]
    tau_N = None
    if red:
        chi_q = c.z[9:]
        assert c.k_N is not None
        tau_N = tp.null_damping(c.k_N, beta * (c.q - chi_q))
        z_next.append(c.q + a * (chi_q - c.q))
    torque_command(sig, task, c.q, c.q_dot, _torque(tp, u_free, tp.g, tau_N), PORT_TAU)
    sig.output("z_next", cs.vertcat(*z_next), Port("as z", "z", "(68)-(70), 002", "next state"))
    _task_outputs(sig, tp, u_free, tp.g, delta_f)
    sig.output("v", v, Port("m/s", "v", "(68), 002", "filtered velocity "
                            "beta s/(s + alpha) x", frame=WORLD))
    sig.output("k_phi", k_phi, Port("1", "k_φ", "(83), 002", "k_D k_I / k_P"))
    kFp = 1 + c.k_F
    sig.output("gain_margin", cs.fmin(beta * c.k_D / c.k_P - 1,
                                      alpha * c.k_P * kFp / (beta * c.k_D * c.k_I) - 1),
               Port("1", "", "(80), 002", "min(beta k_D/k_P - 1, alpha k_P (1 + k_F)/(beta k_D "
                    "k_I) - 1), > 0 inside: necessary for -dV'/dt >= 0 with S (80) whatever B "
                    "and k (the full condition also needs bounds on B: sufficient only); <= 0 "
                    "-> STATUS_INVALID_INPUT", checks=("condition",)))
    return sig.function()


def build_parallel_output_feedback_init(task: Task) -> Derived:
    """parallel_output_feedback_init(q, f_d, f_meas, alpha, beta) -> z0: the state for which
    v(0) = 0 and (71) φ̇ = −K v hold from the first tick: ι = 0, χ = x(q), φ = (β/α) Δf,
    χ_q = q (nv > 3). From e = −α φ + β Δf + K v: ė = −α e, so e ≡ 0 needs e(0) = 0."""
    robot = task.robot
    sig = Signature("parallel_output_feedback_init")
    q = sig.input("q", robot.nq, PORT_Q)
    f_d = sig.input("f_d", M_TASK, PORT_F_D)
    f_meas = sig.input("f_meas", M_TASK, PORT_F_MEAS)
    alpha, beta = _filter_inputs(sig)
    x = SymbolicRobot(robot, q).frame_placement().p
    parts = [cs.SX.zeros(M_TASK), x, beta / alpha * (f_d - f_meas)]
    if robot.nv > M_TASK:
        parts.append(q)
    sig.output("z0", cs.vertcat(*parts), _z_port(_of_layout(task), "(71), 002 (corrected)"))
    return sig.function()


def requires_translational(fn: str, filter_q: bool = False) -> Callable[[Task], None]:
    """nv >= 3, and 3 on the frame's own chain (J_A of full row rank 3 possible); with
    ``filter_q`` and nv > 3, nq = nv (the joint filter of the output-feedback null-space
    damping runs on q)."""
    def requires(task: Task) -> None:
        nv, nq = task.robot.nv, task.robot.nq
        if nv < M_TASK:
            raise TaskError(f"{task.functions_field}: '{fn}' needs nv >= 3 joints for the "
                            f"translational task (m = 3); the robot has nv = {nv}")
        moving = frame_dofs(task.robot)
        if moving < M_TASK:
            raise TaskError(f"{task.functions_field}: '{fn}' needs 3 degrees of freedom "
                            f"moving the operational frame '{task.robot.frame}' (J_A of rank "
                            f"3); {moving} of the robot's nv = {nv} move it")
        if filter_q and nv > M_TASK and nq != nv:
            raise TaskError(f"{task.functions_field}: '{fn}' filters q for the null-space "
                            f"damping and needs nq = nv (no continuous joint); nq = {nq}")
    return requires


DERIVATIONS = (
    Derivation("parallel_pid", build_parallel_pid, __name__,
               requires_translational("parallel_pid")),
    Derivation("parallel_pid_adaptive_gravity", build_parallel_pid_adaptive_gravity, __name__,
               requires_translational("parallel_pid_adaptive_gravity")),
    Derivation("parallel_output_feedback", build_parallel_output_feedback, __name__,
               requires_translational("parallel_output_feedback", filter_q=True)),
    Derivation("parallel_output_feedback_init", build_parallel_output_feedback_init, __name__,
               requires_translational("parallel_output_feedback_init", filter_q=True)),
)
