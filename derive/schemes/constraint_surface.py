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

Contact force convention (11): f_c = B lambda is the generalized force (dual to X) that the
robot applies to the surface; the physical wrench w (LWA at the frame, linear first) relates by
f_c = P^T w (P: [v; w] = P Xdot), w = f_c for m = 3.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as cs

from ..linalg import Cholesky, householder_complement, min_ratio
from ..ports import Port
from ..robot import PORTS as ROBOT_PORTS
from ..robot import (
    SymbolicRobot,
    make_function,
    robot_symbols,
    rpy_from_rotation,
    rpy_rate_matrix,
    rpy_rate_matrix_inverse,
)
from ..surfaces import SurfaceSpec, matrix_to_casadi, to_casadi

if TYPE_CHECKING:
    from ..task import Task

GAUSS_NEWTON_ITERATIONS = 10


def surface_spec(task: Task) -> SurfaceSpec:
    if task.surface is None:
        raise ValueError(f"task '{task.name}' has no [surface] table")
    return task.surface


class _Pose:
    """X(q), J = dX/dq (m x nv), J' q' and P^T (maps the LWA wrench to the X-dual force)."""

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
        else:
            self.X = oMf.p
            self.J = J6[:3, :]
            self.P_T = cs.SX.eye(3)
        qdot = cs.mtimes(sym.tangent_map(), q_dot)
        self.J_dot_q_dot = cs.jtimes(cs.mtimes(self.J, q_dot), q, qdot)
        self.sym = sym


def surface_terms(spec: SurfaceSpec, u: cs.SX, u_dot: cs.SX) -> tuple[cs.SX, ...]:
    """phi (m), J_r (m x r), J_r' u' (m), B (m x (m - r)) at the (possibly non-symbolic) u."""
    us, uds = cs.SX.sym("u", spec.r), cs.SX.sym("u_dot", spec.r)
    phi = matrix_to_casadi(spec.phi, spec.u, us)
    J_r = matrix_to_casadi(spec.J_r, spec.u, us)
    J_r_dot_u_dot = cs.jtimes(cs.mtimes(J_r, uds), us, uds)
    B = householder_complement(J_r) if spec.B is None else matrix_to_casadi(spec.B, spec.u, us)
    terms = cs.Function("surface_terms", [us, uds], [phi, J_r, J_r_dot_u_dot, B])
    return tuple(terms(u, u_dot))


def solve_coordinates(spec: SurfaceSpec, X: cs.SX, u_guess: cs.SX | None) -> cs.SX:
    """u with phi(u) = X: the closed-form inverse, or GAUSS_NEWTON_ITERATIONS steps
    u <- u + (J_r^T J_r)^-1 J_r^T (X - phi(u)) from ``u_guess``."""
    if spec.inverse is not None:
        return cs.vertcat(*[to_casadi(e, spec.X, X) for e in spec.inverse])
    assert u_guess is not None
    u = u_guess
    f = cs.Function("phi_Jr", [u_guess],
                    [matrix_to_casadi(spec.phi, spec.u, u_guess),
                     matrix_to_casadi(spec.J_r, spec.u, u_guess)])
    for _ in range(GAUSS_NEWTON_ITERATIONS):
        phi, J_r = f(u)
        u = u + Cholesky(cs.mtimes(J_r.T, J_r)).solve(cs.mtimes(J_r.T, X - phi))
    return u


def measure_coordinates(spec: SurfaceSpec, X: cs.SX, X_dot: cs.SX, u_guess: cs.SX | None
                        ) -> tuple[cs.SX, cs.SX, cs.SX, cs.SX]:
    """(u, u', phi(u), pivot ratio) from a measured pose X and its rate X' (= J q' for an arm):
    u from ``solve_coordinates``, u' = (J_r^T J_r)^-1 J_r^T X' (exact on the surface)."""
    u = solve_coordinates(spec, X, u_guess)
    phi, J_r, _, _ = surface_terms(spec, u, cs.SX.zeros(spec.r))
    K = Cholesky(cs.mtimes(J_r.T, J_r))
    return u, K.solve(cs.mtimes(J_r.T, X_dot)), phi, K.pivot_ratio


def guess_input(task: Task) -> tuple[dict[str, cs.SX], cs.SX | None]:
    spec = surface_spec(task)
    if spec.inverse is not None:
        return {}, None
    u_guess = cs.SX.sym("u_guess", spec.r)
    return {"u_guess": u_guess}, u_guess


def surface_function(task: Task) -> cs.Function:
    """surface(u[r], u_dot[r]) -> (phi[m], J_r[m x r], J_r_dot_u_dot[m], B[m x (m - r)]),
    Eqs. (1), (2), (7), (8)."""
    spec = surface_spec(task)
    u, u_dot = cs.SX.sym("u", spec.r), cs.SX.sym("u_dot", spec.r)
    phi, J_r, J_r_dot_u_dot, B = surface_terms(spec, u, u_dot)
    return make_function("surface", {"u": u, "u_dot": u_dot},
                         {"phi": phi, "J_r": J_r, "J_r_dot_u_dot": J_r_dot_u_dot, "B": B})


def surface_coordinates_function(task: Task) -> cs.Function:
    """surface_coordinates(q, q_dot[, u_guess]) -> (u, u_dot, X, residual): u(X(q)),
    u' = (J_r^T J_r)^-1 J_r^T J q' and |X - phi(u)| (0 on the surface)."""
    spec = surface_spec(task)
    q, q_dot = robot_symbols(task.robot, "q", "q_dot")
    pose = _Pose(task, q, q_dot)
    extra, u_guess = guess_input(task)
    u, u_dot, phi, _ = measure_coordinates(spec, pose.X, cs.mtimes(pose.J, q_dot), u_guess)
    return make_function("surface_coordinates", {"q": q, "q_dot": q_dot, **extra},
                         {"u": u, "u_dot": u_dot, "X": pose.X,
                          "residual": cs.norm_2(pose.X - phi)})


def _dynamics_terms(task: Task, pose: _Pose, q_dot: cs.SX, u: cs.SX, u_dot: cs.SX):
    """M, H = J^-1 J_r (14), N_cal (13), B and the pivot of J J^T (J^-1 = J^T (J J^T)^-1)."""
    spec = surface_spec(task)
    sym = pose.sym
    M = sym.crba()
    N = sym.rnea(q_dot, None, gravity=True)
    _, J_r, J_r_dot_u_dot, B = surface_terms(spec, u, u_dot)
    JJt = Cholesky(cs.mtimes(pose.J, pose.J.T))

    def J_inv(x: cs.SX) -> cs.SX:
        return cs.mtimes(pose.J.T, JJt.solve(x))

    H = J_inv(J_r)
    N_cal = cs.mtimes(M, J_inv(J_r_dot_u_dot - pose.J_dot_q_dot)) + N
    return M, H, N_cal, B, JJt.pivot_ratio


def surface_dynamics_function(task: Task) -> cs.Function:
    """surface_dynamics(q, q_dot, u, u_dot, tau) -> (H, N_cal, u_ddot, lambda): Eqs. (13)-(15),
    M H u'' + N_cal = tau - J^T B lambda solved for (u'', lambda) (an m x m system)."""
    spec = surface_spec(task)
    q, q_dot = robot_symbols(task.robot, "q", "q_dot")
    u, u_dot = cs.SX.sym("u", spec.r), cs.SX.sym("u_dot", spec.r)
    tau = cs.SX.sym("tau", task.robot.nv)
    pose = _Pose(task, q, q_dot)
    M, H, N_cal, B, _ = _dynamics_terms(task, pose, q_dot, u, u_dot)
    A = cs.horzcat(cs.mtimes(M, H), cs.mtimes(pose.J.T, B))
    x = cs.solve(A, tau - N_cal)
    return make_function("surface_dynamics",
                         {"q": q, "q_dot": q_dot, "u": u, "u_dot": u_dot, "tau": tau},
                         {"H": H, "N_cal": N_cal, "u_ddot": x[:spec.r], "lambda": x[spec.r:]})


def cole_control_function(task: Task) -> cs.Function:
    """cole_control(q, q_dot, [u_guess,] u_d, u_dot_d, u_ddot_d, lambda_d, f_meas, z, k_p, k_v,
    k_f, dt)
    -> (tau, u, u_dot, lambda, e_r, e_f, z_next, residual, pivot_ratio): Theorem 3, Eq. (24),

    tau = M H (u_d'' + k_v e_r' + k_p e_r) + N_cal + J^T B (lambda_d + k_f z_next),
    e_r = u_d - u, e_f = lambda_d - lambda, z_next = z + dt e_f (the integral of e_f); u, u' from
    the measured q, q'; lambda = (B^T B)^-1 B^T P^T f_meas from the measured wrench f_meas
    (LWA at the frame, robot on surface). With an exact model: e_r'' + k_v e_r' + k_p e_r = 0 (19)
    and e_f + k_f int e_f = 0 (23).
    """
    spec = surface_spec(task)
    robot = task.robot
    r, k = spec.r, spec.m - spec.r
    q, q_dot = robot_symbols(robot, "q", "q_dot")
    extra, u_guess = guess_input(task)
    u_d, u_dot_d, u_ddot_d = (cs.SX.sym(n, r) for n in ("u_d", "u_dot_d", "u_ddot_d"))
    lambda_d, z = cs.SX.sym("lambda_d", k), cs.SX.sym("z", k)
    f_meas = cs.SX.sym("f_meas", 6 if spec.space == "pose" else 3)
    k_p, k_v, k_f, dt = (cs.SX.sym(n) for n in ("k_p", "k_v", "k_f", "dt"))
    pose = _Pose(task, q, q_dot)
    u, u_dot, phi, pivot_u = measure_coordinates(spec, pose.X, cs.mtimes(pose.J, q_dot), u_guess)
    M, H, N_cal, B, pivot = _dynamics_terms(task, pose, q_dot, u, u_dot)
    BtB = Cholesky(cs.mtimes(B.T, B))
    lam = BtB.solve(cs.mtimes(B.T, cs.mtimes(pose.P_T, f_meas)))
    e_r, e_rd = u_d - u, u_dot_d - u_dot
    e_f = lambda_d - lam
    z_next = z + dt * e_f
    tau = (cs.mtimes(M, cs.mtimes(H, u_ddot_d + k_v * e_rd + k_p * e_r)) + N_cal
           + cs.mtimes(pose.J.T, cs.mtimes(B, lambda_d + k_f * z_next)))
    return make_function(
        "cole_control",
        {"q": q, "q_dot": q_dot, **extra, "u_d": u_d, "u_dot_d": u_dot_d, "u_ddot_d": u_ddot_d,
         "lambda_d": lambda_d, "f_meas": f_meas, "z": z, "k_p": k_p, "k_v": k_v, "k_f": k_f,
         "dt": dt},
        {"tau": tau, "u": u, "u_dot": u_dot, "lambda": lam, "e_r": e_r, "e_f": e_f,
         "z_next": z_next, "residual": cs.norm_2(pose.X - phi),
         "pivot_ratio": min_ratio(pivot, pivot_u, BtB.pivot_ratio)},
    )


DERIVATIONS = {
    "surface": (surface_function, "surface"),
    "surface_coordinates": (surface_coordinates_function, "surface"),
    "surface_dynamics": (surface_dynamics_function, "surface"),
    "cole_control": (cole_control_function, "surface"),
}

PORTS = {
    "q": ROBOT_PORTS["q"],
    "q_dot": ROBOT_PORTS["q_dot"],
    "u": Port("various", "u", "(1), 001", "surface parameters (r)"),
    "u_dot": Port("various", "u̇", "(2), 001", "surface parameter rates (r)"),
    "u_guess": Port("various", "u₀", "(1), 001", "initial guess of the Gauss-Newton solve "
                    "of phi(u) = X (e.g. the previous tick's u)"),
    "u_ddot": Port("various", "ü", "(15), 001", "surface parameter accelerations"),
    "phi": Port("m, rad", "φ(u)", "(1), 001", "pose (or position) on the surface"),
    "J_r": Port("various", "J_r", "(2), 001", "surface Jacobian dphi/du (m x r)"),
    "J_r_dot_u_dot": Port("various", "J̇_r u̇", "(2), 001", "time derivative of J_r times u_dot"),
    "B": Port("1", "B", "(7), 001", "normal matrix: J_r^T B = 0, unit columns"),
    "X": Port("m, rad", "X", "(3), 001", "measured pose [x; gamma] (or position)"),
    "residual": Port("m, rad", "|X − φ(u)|", "(1), 001", "distance of the measured pose "
                     "from the surface at the recovered u"),
    "tau": Port("N m|N", "τ", "(24), 001", "joint torque command"),
    "H": Port("various", "H", "(14), 001", "J^-1 J_r (nv x r)"),
    "N_cal": Port("N m|N", "𝒩", "(13), 001", "M J^-1 (Jr_dot u_dot - J_dot q_dot) + N"),
    "lambda": Port("N, N m", "λ", "(8), 001", "contact force parameters, f_c = B lambda"),
    "u_d": Port("various", "u_d", "(16), 001", "desired surface parameters"),
    "u_dot_d": Port("various", "u̇_d", "(16), 001", "desired parameter rates"),
    "u_ddot_d": Port("various", "ü_d", "(16), 001", "desired parameter accelerations"),
    "lambda_d": Port("N, N m", "λ_d", "(20), 001", "desired contact force parameters"),
    "f_meas": Port("N, N m", "w", "(8), 001", "measured wrench (force for m = 3) applied by "
                   "the robot to the surface, LWA at the operational frame"),
    "z": Port("N s", "∫e_f", "(20), 001", "force-error integrator state"),
    "z_next": Port("N s", "∫e_f⁺", "(20), 001", "integrator state after this tick"),
    "k_p": Port("1/s^2", "k_p", "(16), 001", "position gain, s^2 + k_v s + k_p Hurwitz",
                checks=("positive",)),
    "k_v": Port("1/s", "k_v", "(16), 001", "velocity gain", checks=("positive",)),
    "k_f": Port("1/s", "k_f", "(20), 001", "force integral gain, > 0", checks=("positive",)),
    "dt": Port("s", "Δt", "", "sample time", checks=("positive",)),
    "e_r": Port("various", "e_r", "(16), 001", "u_d - u"),
    "e_f": Port("N, N m", "e_f", "(20), 001", "lambda_d - lambda"),
    "pivot_ratio": Port("1", "", "", "smallest relative Cholesky pivot (J J^T, J_r^T J_r, "
                        "B^T B); below the threshold the call returns STATUS_SINGULAR",
                        checks=("pivot",)),
}
