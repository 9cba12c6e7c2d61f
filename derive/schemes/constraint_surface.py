"""Paper 001 (Cole): hybrid control on a constraint surface X = phi(u), single manipulator.

X is the operational frame's pose [x; gamma] (roll-pitch-yaw, m = 6) or position (m = 3); the
robot must have nv = m joints so that J = dX/dq (the analytical Jacobian J_A of the foundation,
or the position rows of J) is square (001 Sec. 2). Generated functions:

- ``surface``             phi(u), J_r = dphi/du, J_r' u' and B (J_r^T B = 0, unit columns);
- ``surface_coordinates`` u (closed-form inverse or Gauss-Newton), u' and the residual
                          |X - phi(u)| from the measured q, q';
- ``surface_dynamics``    H = J^-1 J_r (14), the nonlinear terms N (13) and the solution of the
                          constrained dynamics (15) for u'' and lambda given tau;
- ``cole_control``        the control law (24) of Theorem 3 with the force integrator z as
                          explicit state, lambda from the measured wrench through B's left
                          inverse.

Checks in the generated code (docs/safety.md): a residual |X - phi(u)| above the task's
residual tolerance is OFF_MODEL (the laws assume the robot on its surface); lambda_d >= 0 on
the unilateral columns of B (``[surface] unilateral``); |cos(pitch)| of a measured pose below
EULER_PITCH_MARGIN is SINGULAR (E^-1 divides by it), through every pivot_ratio.

Contact force convention (11): f_c = B lambda is the generalized force (dual to X) that the
robot applies to the surface; the physical wrench w (LWA at the frame, linear first) relates by
f_c = P^T w (P: [v; w] = P Xdot), w = f_c for m = 3.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import TYPE_CHECKING, NamedTuple

import casadi as cs

from hybridgen.runtime.core.contract import DT_RANGE, EULER_PITCH_MARGIN, RESIDUAL_TOLERANCE

from ..errors import TaskError
from ..linalg import Cholesky, householder_complement_with_ratio, min_ratio
from ..ports import Derivation, Derived, Port, Signature
from ..robot import (
    LWA,
    PORT_Q,
    PORT_Q_DOT,
    SymbolicRobot,
    frame_dofs,
    integral_hold,
    inverted_twice_exponent,
    rpy_from_rotation,
    rpy_rate_matrix,
    rpy_rate_matrix_inverse,
    torque_command,
    wrap_angles,
    wrap_margin,
)
from ..surfaces import SPACES, SurfaceSpec, matrix_to_casadi, to_casadi

if TYPE_CHECKING:
    from ..task import Task

GAUSS_NEWTON_ITERATIONS = 10


def residual_tolerance(task: Task) -> float:
    """The tolerance of the ``residual`` outputs (m, rad): the task's ``[safety]
    residual_tolerance``, else the contract's RESIDUAL_TOLERANCE."""
    return RESIDUAL_TOLERANCE if task.residual_tolerance is None else task.residual_tolerance


def checked_residual(port: Port, task: Task) -> Port:
    """``port`` checked ``residual`` (above the task's tolerance: the degraded OFF_MODEL)."""
    return dataclasses.replace(port, checks=("residual",), tolerance=residual_tolerance(task))


def euler_guard(gamma: cs.SX) -> cs.SX:
    """A factor of a pivot ratio for a law that inverts the roll-pitch-yaw rate map E(gamma)
    (det E = cos(pitch)): 1 where |cos(pitch)| >= EULER_PITCH_MARGIN, else 0 (SINGULAR), so
    that the call is refused before E^-1, and the torque with it, grows like 1 / cos(pitch)."""
    return cs.if_else(cs.fabs(cs.cos(gamma[1])) >= EULER_PITCH_MARGIN, 1, 0)


def surface_spec(task: Task) -> SurfaceSpec:
    if task.surface is None:
        raise ValueError(f"task '{task.name}' has no [surface] table")
    return task.surface


def requires_surface_square_jacobian(fn: str) -> Callable[[Task], None]:
    """The precondition of ``fn``: a [surface] table, and a robot with nv = m joints so that
    J = dX/dq is square (001 Sec. 2)."""
    def requires(task: Task) -> None:
        if task.surface is None:
            raise TaskError(f"{task.functions_field}: '{fn}' needs a [surface] table")
        nv, space = task.robot.nv, task.surface.space
        if nv != SPACES[space]:
            raise TaskError(f"{task.functions_field}: '{fn}' needs a square J: the robot has "
                            f"nv = {nv} joints, the surface's space '{space}' has "
                            f"m = {SPACES[space]} (001 Sec. 2)")
        moving = frame_dofs(task.robot)
        if moving < nv:
            raise TaskError(f"{task.functions_field}: '{fn}' needs a J of rank m = {nv}: "
                            f"only {moving} of the robot's nv = {nv} joints move the "
                            f"operational frame '{task.robot.frame}'")
    return requires


# --- ports ------------------------------------------------------------------------------------

# u has the task's own parameters ([surface] parameters): lengths and angles.
def _per_u(rate: str = "") -> str:
    return f"per surface parameter: m{rate} for a length, rad{rate} for an angle"


_U = _per_u()
_X = "world position and roll-pitch-yaw angles (X coordinates)"
PORT_U = Port(_U, "u", "X = φ(u), (1), 001", "surface parameters (r)",
              frame="surface parameters")
PORT_U_DOT = Port(_per_u("/s"), "u̇", "Ẋ = J_r u̇, (2), 001", "surface parameter rates (r)",
                  frame="surface parameters")
PORT_U_GUESS = Port(_U, "u₀", "(1), 001", "initial guess of the Gauss-Newton solve of "
                    "phi(u) = X (e.g. the previous tick's u)", frame="surface parameters")
PORT_X = Port("m, rad", "X", "(3), 001", "measured pose [x; gamma] (or position)", frame=_X)
PORT_RESIDUAL = Port("m, rad", "|X − φ(u)|", "(1), 001", "distance of the measured pose from "
                     "the surface at the recovered u (2-norm of the rows in m and rad); above "
                     "the tolerance the call returns STATUS_OFF_MODEL", frame="norm in " + _X)
PORT_LAMBDA = Port("N, N m", "λ", "f_c = B λ, (8), 001", "contact force parameters, "
                   "f_c = B lambda", frame="coordinates on the columns of B")
PORT_U_D = Port(_U, "u_d", "e_r = u_d − u, (16), 001", "desired surface parameters",
                frame="surface parameters")
PORT_U_DOT_D = Port(_per_u("/s"), "u̇_d", "(16), 001", "desired parameter rates",
                    frame="surface parameters")
PORT_U_DDOT_D = Port(_per_u("/s^2"), "ü_d", "(16), 001", "desired parameter accelerations",
                     frame="surface parameters")
PORT_LAMBDA_D = Port("N, N m", "λ_d", "e_f = λ_d − λ, (20), 001", "desired contact force "
                     "parameters (>= 0 on the unilateral columns of B: the robot presses "
                     "along them)", frame="coordinates on the columns of B")
PORT_Z = Port("N s", "∫e_f", "z⁺ = z + Δt e_f, (20), 001", "force-error integrator state",
              frame="coordinates on the columns of B")
PORT_Z_NEXT = Port("N s", "∫e_f⁺", "z⁺ = z + Δt e_f, (20), 001", "integrator state after this "
                   "tick", frame="coordinates on the columns of B")
PORT_K_P = Port("1/s^2", "k_p", "ë_r + k_v ė_r + k_p e_r = 0, (19), 001", "position gain, "
                "s^2 + k_v s + k_p Hurwitz", checks=("positive",))
PORT_K_V = Port("1/s", "k_v", "ë_r + k_v ė_r + k_p e_r = 0, (19), 001", "velocity gain",
                checks=("positive",))
PORT_K_F = Port("1/s", "k_f", "e_f + k_f ∫e_f = 0, (23), 001", "force integral gain, > 0",
                checks=("positive",))
PORT_DT = Port("s", "Δt", "z⁺ = z + Δt e_f, (20), 001", "sample time", checks=("range",),
               bounds=DT_RANGE)
PORT_E_R = Port(_U, "e_r", "e_r = u_d − u, (16), 001", "u_d - u", frame="surface parameters")
PORT_E_F = Port("N, N m", "e_f", "e_f = λ_d − λ, (20), 001", "lambda_d - lambda",
                frame="coordinates on the columns of B")
PORT_TAU = Port("N m|N", "τ", "(24), 001", "joint torque command")
PORT_PIVOT_RATIO = Port("1", "", "min_k d_k / max_j |A_jj| over the Cholesky pivots d_k = L_kk^2 "
                        "of the factorized matrices", "smallest relative Cholesky pivot (J J^T, "
                        "J_r^T J_r, B^T B, M, B^T J M^-1 J^T B where factorized), 0 where "
                        "|cos(pitch)| of the measured pose is below EULER_PITCH_MARGIN; below "
                        "the threshold the call returns STATUS_SINGULAR", checks=("pivot",))


class MeasuredPose:
    """X(q), J = dX/dq (m x nv), J' q', P^T (maps the LWA wrench to the X-dual force) and
    ``euler`` (``euler_guard`` of the measured angles; 1 for a position)."""

    def __init__(self, task: Task, q: cs.SX, q_dot: cs.SX):
        spec = surface_spec(task)
        sym = SymbolicRobot(task.robot, q)
        oMf = sym.frame_placement()
        J6 = sym.frame_jacobian()
        if spec.space == "pose":
            gamma = rpy_from_rotation(oMf.R)
            self.X = cs.vertcat(oMf.p, gamma)
            self.J = cs.mtimes(cs.diagcat(cs.SX.eye(3), rpy_rate_matrix_inverse(gamma)), J6)
            self.P_T = cs.diagcat(cs.SX.eye(3), rpy_rate_matrix(gamma)).T
            self.euler = euler_guard(gamma)
        else:
            self.X = oMf.p
            self.J = J6[:3, :]
            self.P_T = cs.SX.eye(3)
            self.euler = cs.SX(1)
        qdot = cs.mtimes(sym.tangent_map(), q_dot)
        self.J_dot_q_dot = cs.jtimes(cs.mtimes(self.J, q_dot), q, qdot)
        self.sym = sym


def surface_terms(spec: SurfaceSpec, u: cs.SX, u_dot: cs.SX) -> tuple[cs.SX, ...]:
    """phi (m), J_r (m x r), J_r' u' (m), B (m x (m - r)) at the (possibly non-symbolic) u, and
    the rank measure of the Householder complement that gives B where it is numeric (1 where
    the task gives B)."""
    us, uds = cs.SX.sym("u", spec.r), cs.SX.sym("u_dot", spec.r)
    phi = matrix_to_casadi(spec.phi, spec.u, us)
    J_r = matrix_to_casadi(spec.J_r, spec.u, us)
    J_r_dot_u_dot = cs.jtimes(cs.mtimes(J_r, uds), us, uds)
    if spec.B is None:
        B, ratio = householder_complement_with_ratio(J_r)
    else:
        B, ratio = matrix_to_casadi(spec.B, spec.u, us), cs.SX(1)
    terms = cs.Function("surface_terms", [us, uds], [phi, J_r, J_r_dot_u_dot, B, ratio])
    return tuple(terms(u, u_dot))


def pose_difference(spec: SurfaceSpec, X: cs.SX, phi: cs.SX) -> cs.SX:
    """X - phi(u) with the roll-pitch-yaw rows wrapped (a yaw of 3.15 is measured as -3.133)."""
    return wrap_angles(X - phi, tuple(i in spec.angle_rows for i in range(spec.m)))


def solve_coordinates(spec: SurfaceSpec, X: cs.SX, u_guess: cs.SX | None
                      ) -> tuple[cs.SX, cs.SX]:
    """(u with phi(u) = X, its margin term): the closed-form inverse (margin 1), or
    GAUSS_NEWTON_ITERATIONS steps u <- u + (J_r^T J_r)^-1 J_r^T (X - phi(u)) from ``u_guess``,
    the margin 0 where an angle row of a step's wrapped X - phi(u) is within
    ROTATION_ERROR_MARGIN of pi (``wrap_margin``, as 003's fit: there the wrap picks the turn,
    and a guess pi + 0.05 off converged to the angle + 2 pi, accepted; a pivot term)."""
    if spec.inverse is not None:
        return cs.vertcat(*[to_casadi(e, spec.X, X) for e in spec.inverse]), cs.SX(1)
    if u_guess is None:
        raise ValueError("the surface has no closed-form inverse: the Gauss-Newton solve of "
                         "phi(u) = X needs the input u_guess")
    u, margins = u_guess, []
    angles = tuple(i in spec.angle_rows for i in range(spec.m))
    f = cs.Function("phi_Jr", [u_guess],
                    [matrix_to_casadi(spec.phi, spec.u, u_guess),
                     matrix_to_casadi(spec.J_r, spec.u, u_guess)])
    for _ in range(GAUSS_NEWTON_ITERATIONS):
        phi, J_r = f(u)
        delta = pose_difference(spec, X, phi)
        if any(angles):
            margins.append(wrap_margin(delta, angles))
        u = u + Cholesky(cs.mtimes(J_r.T, J_r)).solve(cs.mtimes(J_r.T, delta))
    return u, min_ratio(*margins) if margins else cs.SX(1)


def measure_coordinates(spec: SurfaceSpec, X: cs.SX, X_dot: cs.SX, u_guess: cs.SX | None
                        ) -> tuple[cs.SX, cs.SX, cs.SX, cs.SX]:
    """(u, u', phi(u), pivot ratio) from a measured pose X and its rate X' (= J q' for an arm):
    u from ``solve_coordinates``, u' = (J_r^T J_r)^-1 J_r^T X' (exact on the surface); the
    pivot ratio with the Gauss-Newton solve's angle margin."""
    u, margin = solve_coordinates(spec, X, u_guess)
    phi, J_r, _, _, _ = surface_terms(spec, u, cs.SX.zeros(spec.r))
    K = Cholesky(cs.mtimes(J_r.T, J_r))
    pivot = K.pivot_ratio if margin.is_one() else min_ratio(K.pivot_ratio, margin)
    return u, K.solve(cs.mtimes(J_r.T, X_dot)), phi, pivot


def surface_residual(spec: SurfaceSpec, X: cs.SX, phi: cs.SX) -> cs.SX:
    """|X - phi(u)| (m, rad; angle rows wrapped): 0 on the surface, the distance the measured
    pose is off it otherwise (the arm off its plane, the pen's tip lifted)."""
    return cs.norm_2(pose_difference(spec, X, phi))


def guess_input(sig: Signature, spec: SurfaceSpec) -> cs.SX | None:
    """The input u_guess (r), declared on ``sig``, where the surface has no closed-form
    inverse (``solve_coordinates`` then iterates from it); None where it has one."""
    if spec.inverse is not None:
        return None
    return sig.input("u_guess", spec.r, PORT_U_GUESS)


class LawInputs(NamedTuple):
    """The inputs Theorems 3 and 4 share, in call order: the joint state, the reference
    (u_d, its derivatives, lambda_d), the measured wrench, the force integrator z, the gains
    and the sample time."""

    q: cs.SX
    q_dot: cs.SX
    u_guess: cs.SX | None
    u_d: cs.SX
    u_dot_d: cs.SX
    u_ddot_d: cs.SX
    lambda_d: cs.SX
    f_meas: cs.SX
    z: cs.SX
    k_p: cs.SX
    k_v: cs.SX
    k_f: cs.SX
    dt: cs.SX


def law_inputs(sig: Signature, task: Task, spec: SurfaceSpec, n_meas: int,
               f_meas_port: Port) -> LawInputs:
    """Declare the shared inputs of cole_control (24) and hand_control (45) on ``sig``;
    ``f_meas`` has ``n_meas`` entries documented by ``f_meas_port``. lambda_d is checked
    ``nonnegative`` where every column of B is unilateral (``unilateral_condition`` covers
    the others)."""
    r, k = spec.r, spec.m - spec.r
    q = sig.input("q", task.robot.nq, PORT_Q)
    q_dot = sig.input("q_dot", task.robot.nv, PORT_Q_DOT)
    u_guess = guess_input(sig, spec)
    every = bool(spec.unilateral) and all(spec.unilateral)
    lambda_d_port = (dataclasses.replace(PORT_LAMBDA_D, checks=("nonnegative",)) if every
                     else PORT_LAMBDA_D)
    return LawInputs(
        q, q_dot, u_guess,
        sig.input("u_d", r, PORT_U_D), sig.input("u_dot_d", r, PORT_U_DOT_D),
        sig.input("u_ddot_d", r, PORT_U_DDOT_D), sig.input("lambda_d", k, lambda_d_port),
        sig.input("f_meas", n_meas, f_meas_port), sig.input("z", k, PORT_Z),
        sig.input("k_p", 1, PORT_K_P), sig.input("k_v", 1, PORT_K_V),
        sig.input("k_f", 1, PORT_K_F), sig.input("dt", 1, PORT_DT))


def unilateral_condition(sig: Signature, spec: SurfaceSpec, lambda_d: cs.SX) -> None:
    """Where only some columns of B are unilateral (``[surface] unilateral``), the output
    ``lambda_d_unilateral`` (checked ``condition``): 1 if lambda_d >= 0 on each of them (the
    robot presses, f_c = B lambda along the column), else 0 (INVALID_INPUT: it would pull on
    a contact that cannot hold). Nothing where none is, or where all are (``law_inputs``
    checks lambda_d ``nonnegative`` then)."""
    rows = [k for k, one_sided in enumerate(spec.unilateral) if one_sided]
    if not rows or len(rows) == len(spec.unilateral):
        return
    pressing = cs.mmin(cs.vertcat(*[lambda_d[k] for k in rows]))
    sig.output("lambda_d_unilateral", cs.if_else(pressing >= 0, 1, 0),
               Port("1", "λ_d,k ≥ 0", "f_c = B λ, (8), 001", "1 if lambda_d >= 0 on every "
                    f"unilateral column of B (columns {rows}), else 0 (refused)",
                    checks=("condition",)))


def build_surface(task: Task) -> Derived:
    """surface(u[r], u_dot[r]) -> (phi[m], J_r[m x r], J_r_dot_u_dot[m], B[m x (m - r)]
    [, pivot_ratio]), Eqs. (1), (2), (7), (8); pivot_ratio (the rank measure of J_r, where B
    is its Householder complement in the generated code) only where B is numeric."""
    spec = surface_spec(task)
    sig = Signature("surface")
    u = sig.input("u", spec.r, PORT_U)
    u_dot = sig.input("u_dot", spec.r, PORT_U_DOT)
    phi, J_r, J_r_dot_u_dot, B, ratio = surface_terms(spec, u, u_dot)
    sig.output("phi", phi, Port("m, rad", "φ(u)", "X = φ(u), (1), 001", "pose (or position) "
                                "on the surface", frame=_X))
    sig.output("J_r", J_r, Port("entry (i, j): unit of X_i (m, rad) per unit of u_j", "J_r",
                                "J_r = ∂φ/∂u, (2), 001", "surface Jacobian dphi/du (m x r)",
                                frame="rows: " + _X + "; columns: surface parameters"))
    sig.output("J_r_dot_u_dot", J_r_dot_u_dot,
               Port("m/s^2, rad/s^2", "J̇_r u̇", "Ẍ = J_r ü + J̇_r u̇, (2), 001",
                    "time derivative of J_r times u_dot", frame=_X))
    sig.output("B", B, Port("1", "B", "J_rᵀ B = 0, (7), 001", "normal matrix: J_r^T B = 0, "
                            "unit columns", frame="rows: X-dual coordinates (force, moments "
                            "about the roll-pitch-yaw axes)"))
    if spec.B is None:
        sig.output("pivot_ratio", ratio, Port(
            "1", "", "min_k R_kk^2 / max_j |J_r,j|^2 of the Householder QR of J_r",
            "rank measure of J_r (the Cholesky pivot ratio of J_r^T J_r) in the Householder "
            "complement that gives B; below the threshold the call returns STATUS_SINGULAR",
            checks=("pivot",)))
    return sig.function()


def build_surface_coordinates(task: Task) -> Derived:
    """surface_coordinates(q, q_dot[, u_guess]) -> (u, u_dot, X, residual[, pivot_ratio]):
    u(X(q)), u' = (J_r^T J_r)^-1 J_r^T J q' and |X - phi(u)| (0 on the surface; above the
    residual tolerance STATUS_OFF_MODEL); pivot_ratio of J_r^T J_r and the Euler guard, where
    it depends on the inputs (not for a constant J_r of a position surface)."""
    spec = surface_spec(task)
    sig = Signature("surface_coordinates")
    q = sig.input("q", task.robot.nq, PORT_Q)
    q_dot = sig.input("q_dot", task.robot.nv, PORT_Q_DOT)
    u_guess = guess_input(sig, spec)
    pose = MeasuredPose(task, q, q_dot)
    u, u_dot, phi, pivot_u = measure_coordinates(spec, pose.X, cs.mtimes(pose.J, q_dot), u_guess)
    sig.output("u", u, PORT_U)
    sig.output("u_dot", u_dot, PORT_U_DOT)
    sig.output("X", pose.X, PORT_X)
    sig.output("residual", surface_residual(spec, pose.X, phi),
               checked_residual(PORT_RESIDUAL, task))
    pivot = min_ratio(pivot_u, pose.euler)
    if not pivot.is_constant():
        sig.output("pivot_ratio", pivot, PORT_PIVOT_RATIO)
    return sig.function()


class _Dynamics(NamedTuple):
    """The terms of (13)-(15) at the measured state: M (and its Cholesky), H = J^-1 J_r (14),
    N_cal (13), J_r, B, J J^T's Cholesky (J^-1 = J^T (J J^T)^-1) and the pivot ratio of J J^T
    with the Euler guard and the rank measure of a numeric B."""

    M: cs.SX
    chol_M: Cholesky
    H: cs.SX
    N_cal: cs.SX
    J_r: cs.SX
    B: cs.SX
    pivot: cs.SX


def _dynamics_terms(task: Task, pose: MeasuredPose, q_dot: cs.SX, u: cs.SX, u_dot: cs.SX
                    ) -> _Dynamics:
    spec = surface_spec(task)
    sym = pose.sym
    M = sym.crba()
    N = sym.rnea(q_dot, None, gravity=True)
    _, J_r, J_r_dot_u_dot, B, B_ratio = surface_terms(spec, u, u_dot)
    JJt = Cholesky(cs.mtimes(pose.J, pose.J.T))

    def J_inv(x: cs.SX) -> cs.SX:
        return cs.mtimes(pose.J.T, JJt.solve(x))

    H = J_inv(J_r)
    N_cal = cs.mtimes(M, J_inv(J_r_dot_u_dot - pose.J_dot_q_dot)) + N
    return _Dynamics(M, Cholesky(M), H, N_cal, J_r, B,
                     min_ratio(JJt.pivot_ratio, pose.euler, B_ratio))


def solve_surface_dynamics(pose: MeasuredPose, d: _Dynamics, tau: cs.SX) -> tuple[cs.SX, cs.SX,
                                                                            cs.SX]:
    """(u'', lambda, pivot ratio) of M H u'' + J^T B lambda = tau - N_cal (15) by guarded
    Cholesky factorisations instead of a general solve: with b = tau - N_cal, J M^-1 times
    (15) is J_r u'' + Lambda^-1 B lambda = J M^-1 b (J H = J_r for a square invertible J,
    Lambda^-1 = J M^-1 J^T), and B^T J_r = 0 separates the two unknowns,

        lambda = (B^T Lambda^-1 B)^-1 B^T J M^-1 b,
        u''    = (J_r^T J_r)^-1 J_r^T (J M^-1 b - Lambda^-1 B lambda)

    ([J_r, B] is m x m invertible, so this is (15) exactly). Pivots: M, B^T Lambda^-1 B and
    J_r^T J_r (the system loses rank with J, B or J_r; J J^T's pivot is in ``d.pivot``)."""
    a = cs.mtimes(pose.J, d.chol_M.solve(tau - d.N_cal))  # J M^-1 b
    Lambda_inv = d.chol_M.congruence_inverse(pose.J.T)
    Lambda_inv_B = cs.mtimes(Lambda_inv, d.B)
    S = Cholesky(cs.mtimes(d.B.T, Lambda_inv_B))
    lam = S.solve(cs.mtimes(d.B.T, a))
    K = Cholesky(cs.mtimes(d.J_r.T, d.J_r))
    u_ddot = K.solve(cs.mtimes(d.J_r.T, a - cs.mtimes(Lambda_inv_B, lam)))
    return u_ddot, lam, min_ratio(d.chol_M.pivot_ratio, S.pivot_ratio, K.pivot_ratio)


def build_surface_dynamics(task: Task) -> Derived:
    """surface_dynamics(q, q_dot, u, u_dot, tau) -> (H, N_cal, u_ddot, lambda, pivot_ratio):
    Eqs. (13)-(15), M H u'' + N_cal = tau - J^T B lambda solved for (u'', lambda) by
    ``solve_surface_dynamics`` (Cholesky of M, B^T Lambda^-1 B and J_r^T J_r: the former
    casadi.solve of the m x m system had no guard, |lambda| up to 2e300 with status 0).
    pivot_ratio: the smallest of those pivots, J J^T's (J^-1 = J^T (J J^T)^-1 in H and
    N_cal, through which the system loses rank at a robot singularity) and the Euler guard."""
    spec = surface_spec(task)
    sig = Signature("surface_dynamics")
    q = sig.input("q", task.robot.nq, PORT_Q)
    q_dot = sig.input("q_dot", task.robot.nv, PORT_Q_DOT)
    u = sig.input("u", spec.r, PORT_U)
    u_dot = sig.input("u_dot", spec.r, PORT_U_DOT)
    tau = sig.input("tau", task.robot.nv, Port("N m|N", "τ", "M H ü + 𝒩 = τ − Jᵀ B λ, (15), 001",
                                               "joint torque applied"))
    pose = MeasuredPose(task, q, q_dot)
    d = _dynamics_terms(task, pose, q_dot, u, u_dot)
    u_ddot, lam, pivot = solve_surface_dynamics(pose, d, tau)
    sig.output("H", d.H, Port("entry (i, j): unit of q_i (rad|m) per unit of u_j", "H",
                              "H = J⁻¹ J_r, (14), 001", "J^-1 J_r (nv x r)",
                              frame="columns: surface parameters"))
    sig.output("N_cal", d.N_cal, Port("N m|N", "𝒩", "(13), 001", "M J^-1 (Jr_dot u_dot - "
                                      "J_dot q_dot) + N"))
    sig.output("u_ddot", u_ddot, Port(_per_u("/s^2"), "ü", "(15), 001", "surface "
                                      "parameter accelerations", frame="surface parameters"))
    sig.output("lambda", lam, PORT_LAMBDA)
    sig.output("pivot_ratio", min_ratio(d.pivot, pivot), PORT_PIVOT_RATIO)
    return sig.function()


def cole_inputs(sig: Signature, task: Task, spec: SurfaceSpec) -> LawInputs:
    """Declare the inputs of ``cole_control`` on ``sig`` (``law_inputs`` with the measured
    wrench w: 6 for a pose, a force of 3 for a position)."""
    return law_inputs(sig, task, spec, 6 if spec.space == "pose" else 3,
                      Port("N, N m", "w", "f_c = Pᵀ w, (8), 001", "measured wrench (force "
                           "for m = 3) applied by the robot to the surface, LWA at the "
                           "operational frame", frame=LWA))


def build_cole_control(task: Task) -> Derived:
    """cole_control(q, q_dot, [u_guess,] u_d, u_dot_d, u_ddot_d, lambda_d, f_meas, z, k_p, k_v,
    k_f, dt)
    -> (tau, u, u_dot, lambda, e_r, e_f, z_next, residual, pivot_ratio[, lambda_d_unilateral]):
    Theorem 3, Eq. (24),

    tau = M H (u_d'' + k_v e_r' + k_p e_r) + N_cal + J^T B (lambda_d + k_f z_next),
    e_r = u_d - u (modulo 2 pi for the parameters that enter an angle of phi: a yaw measured
    across +-pi is no 2 pi error), e_f = lambda_d - lambda, z_next = z + dt e_f (the integral of
    e_f); u, u' from the measured q, q'; lambda = (B^T B)^-1 B^T P^T f_meas from the measured
    wrench f_meas (LWA at the frame, robot on surface). With an exact model:
    e_r'' + k_v e_r' + k_p e_r = 0 (19) and e_f + k_f int e_f = 0 (23).

    Checks: residual = |X - phi(u)| above the tolerance -> OFF_MODEL (the law assumes the
    robot on its surface); lambda_d >= 0 on the unilateral columns of B (INVALID_INPUT);
    |cos(pitch)| < EULER_PITCH_MARGIN -> SINGULAR (through pivot_ratio), and so is an angle
    entry of e_r within ROTATION_ERROR_MARGIN of pi (``wrap_margin``: the wrap flips it there).
    """
    spec = surface_spec(task)
    sig = Signature("cole_control")
    li = cole_inputs(sig, task, spec)
    pose = MeasuredPose(task, li.q, li.q_dot)
    cole_outputs(sig, task, spec, li, pose)
    return sig.function()


def cole_outputs(sig: Signature, task: Task, spec: SurfaceSpec, li: LawInputs, pose: MeasuredPose
                 ) -> None:
    """Declare the outputs of ``cole_control`` on ``sig`` from the law's inputs ``li`` and the
    measured pose ``pose`` (u, u' from ``measure_coordinates``, then the law (24))."""
    u, u_dot, phi, pivot_u = measure_coordinates(spec, pose.X, cs.mtimes(pose.J, li.q_dot),
                                                 li.u_guess)
    d = _dynamics_terms(task, pose, li.q_dot, u, u_dot)
    BtB = Cholesky(cs.mtimes(d.B.T, d.B))
    lam = BtB.solve(cs.mtimes(d.B.T, cs.mtimes(pose.P_T, li.f_meas)))
    e_r, e_rd = wrap_angles(li.u_d - u, spec.angle_parameters), li.u_dot_d - u_dot
    e_f = li.lambda_d - lam
    z_next = integral_hold(task, li.z, li.z + li.dt * e_f,
                           li.k_f * cs.mtimes(pose.J.T, d.B))  # anti-windup, docs/safety.md
    tau = (cs.mtimes(d.M, cs.mtimes(d.H, li.u_ddot_d + li.k_v * e_rd + li.k_p * e_r)) + d.N_cal
           + cs.mtimes(pose.J.T, cs.mtimes(d.B, li.lambda_d + li.k_f * z_next)))
    torque_command(sig, task, li.q, li.q_dot, tau, PORT_TAU)
    sig.output("u", u, PORT_U)
    sig.output("u_dot", u_dot, PORT_U_DOT)
    sig.output("lambda", lam, PORT_LAMBDA)
    sig.output("e_r", e_r, PORT_E_R)
    sig.output("e_f", e_f, PORT_E_F)
    sig.output("z_next", z_next, PORT_Z_NEXT)
    sig.output("residual", surface_residual(spec, pose.X, phi),
               checked_residual(PORT_RESIDUAL, task))
    sig.output("pivot_ratio", min_ratio(d.pivot, pivot_u, BtB.pivot_ratio,
                                        wrap_margin(e_r, spec.angle_parameters)),
               dataclasses.replace(PORT_PIVOT_RATIO, exponent=inverted_twice_exponent(task)))
    unilateral_condition(sig, spec, li.lambda_d)


DERIVATIONS = (
    Derivation("surface", build_surface, __name__, requires_surface_square_jacobian("surface")),
    Derivation("surface_coordinates", build_surface_coordinates, __name__,
               requires_surface_square_jacobian("surface_coordinates")),
    Derivation("surface_dynamics", build_surface_dynamics, __name__,
               requires_surface_square_jacobian("surface_dynamics")),
    Derivation("cole_control", build_cole_control, __name__,
               requires_surface_square_jacobian("cole_control")),
)
