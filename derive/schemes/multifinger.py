"""Paper 001 Sec. 5-6 (Cole): a point p_o of an object held by a multifingered hand follows a
constraint surface X = phi(u) while pressing on it (Theorem 4).

Kinematics (Sec. 5.1, with the slips of the transcription corrected, docs/errata.md): object
frame C_o at the centre of mass, Y = [v_o; w] (world); fingertip i on the object point c_i
(no slip), v_i = v_o + w x (R c_i), so J q_dot = G^T Y (30)-(32) with G = [U_1^T ... U_m^T],
U_i = [1, -(R c_i)x]; the frame C_s at p_o has the object's axes, X_s = [x_o + R c_o;
gamma(R)], and Xdot_s = Ubar Y with Ubar = P^-1 U, U = [[1, -(R c_o)x], [0, 1]] (28 holds as
printed only if gamma-rates were angular velocities). Accelerations keep the velocity-product
terms that (41)-(43) drop: J_r u'' + J_r' u' = Ubar Y' + Ubar' Y and
J q'' + J' q' = G^T Y' + G'^T Y.

Dynamics: hand M q'' + N = tau - J^T f_c (40); object M_o Y' + b_o = G f_c - Ubar^T B lambda
(the surface pushes back with -B lambda; M_o = diag(m 1, R I R^T), b_o = [-m g; w x I_w w]).
Sec. 5.2's f_c = G^+ U^T B lambda + f_I (39) is the massless-object case M_o = 0, b_o = 0.

Control law (45) generalised to an object with inertia: with w = u_d'' + k_v e_r' + k_p e_r,
Y'_w = Ubar^-1 (J_r w + J_r' u' - Ubar' Y), q''_w = J^-1 (G^T Y'_w + G'^T Y - J' q'),

    tau = M q''_w + N + J^T f_c,
    f_c = G^+ (M_o Y'_w + b_o + Ubar^T (B (lambda_d + k_f z+) + k_t f_T)) + f_N,
    f_N = s f_sq in null(G),   f_T = P^T f_meas - B lambda   (F1),

which for M_o = 0, b_o = 0 and without the velocity-product terms is (45) with
H~ = J^-1 G^T Ubar^-1 J_r and tau_n = J^T G^+ Ubar^T B (lambda_d + k_f int e_f). The closed loop
is again e_r'' + k_v e_r' + k_p e_r = 0 and e_f + k_f int e_f = 0, and the actual internal force
equals f_N. f_sq = (1 - G^+ G) [n_1; ...; n_m] (the inward normals projected on null(G)); the
squeeze s is the smallest in [0, s_max] (40 bisection steps) with mu f_n,i - |f_t,i| >= margin
at every contact (F2): on the whole f_c, the friction term G^+ Ubar^T f_T included.

(F1), docs/real-contact.md: the measured wrench f_meas (LWA at the law's p_o = X_s[:3]) in X_s
coordinates is P^T f_meas = B lambda + f_T, lambda = (B^T B)^-1 B^T P^T f_meas, f_T (6) its part
along the surface (B^T f_T = 0: the tip's friction, and any moment about p_o, e.g. from a
contact point off the law's p_o). The surface pushes back on the object with -Ubar^T P^T f_meas
= -U^T f_meas = -Ubar^T (B lambda + f_T) (U^T [f; m] = [f; r_s x f + m], the wrench at the
centre of mass), of which (39)-(45) model only the B part; adding Ubar^T f_T (the last
measurement) to the inverted object equation restores it in all six directions (G G^+ = 1).
k_t in [0, 1] (an input) scales it; k_t = 0, or f_T = 0 (a frictionless surface: f_meas =
P^-T B lambda), leaves Theorem 4's law as it was. Under stiction f_T is a reaction to what the
law pushes, so at k_t = 1 a tangential sensor bias ramps the push every tick until the tip
breaks loose (the breakaway a moving path needs); k_t < 1 bounds it at b / (1 - k_t).

The object's pose is measured from the fingertips (rigid grasp): R from the triad of the first
three contacts, x_o from their centroid, Y = (G G^T)^-1 G J q_dot; ``grasp_residual`` is the
largest distance between a fingertip and its contact point (slip or a wrong model).

Checks (docs/safety.md): ``grasp_residual`` and the surface residual |X_s - phi(u)| (the pen's
tip off its plane) above the residual tolerance -> OFF_MODEL; s_max and margin >= 0 (a negative
margin admits fingers that pull on the pen); ``friction_margin`` < 0 (the requested margin not
reached within s <= s_max: the law's best, s = s_max) -> MARGIN_NOT_REACHED; lambda_d >= 0 on
the unilateral columns of B; |cos(pitch)| of the object below EULER_PITCH_MARGIN -> SINGULAR.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import casadi as cs
import numpy as np

from ..errors import TaskError
from ..linalg import Cholesky, min_ratio
from ..ports import Derivation, Derived, Port, Signature
from ..robot import (
    PORT_Q,
    PORT_Q_DOT,
    SymbolicRobot,
    integral_hold,
    rpy_from_rotation,
    rpy_rate_matrix,
    rpy_rate_matrix_inverse,
    torque_command,
    wrap_angles,
    wrap_margin,
)
from ..spatial import skew
from .constraint_surface import (
    PORT_E_F,
    PORT_E_R,
    PORT_LAMBDA,
    PORT_RESIDUAL,
    PORT_U,
    PORT_U_DOT,
    PORT_Z_NEXT,
    checked_residual,
    euler_guard,
    guess_input,
    law_inputs,
    measure_coordinates,
    surface_residual,
    surface_spec,
    surface_terms,
    unilateral_condition,
)

if TYPE_CHECKING:
    from ..grasp import GraspSpec
    from ..task import Task

BISECTION_STEPS = 40


def _grasp(task: Task) -> GraspSpec:
    if task.grasp is None:
        raise ValueError(f"task '{task.name}' has no [grasp] table")
    return task.grasp


def requires_grasp(fn: str) -> Callable[[Task], None]:
    """The precondition of ``fn``: a [grasp] table with at least three fingertips (the object's
    pose is measured from three of them) and a [surface] with space = "pose"."""
    def requires(task: Task) -> None:
        if task.surface is None or task.grasp is None or task.surface.space != "pose":
            raise TaskError(f"{task.functions_field}: '{fn}' needs a [grasp] table and a "
                            "[surface] with space = \"pose\"")
        if task.grasp.fingers < 3:
            raise TaskError(f"{task.functions_field}: '{fn}' measures the object from three "
                            f"fingertips; the grasp has {task.grasp.fingers}")
    return requires


# --- ports ------------------------------------------------------------------------------------

_OBJECT = "world axes, at the object's centre of mass"
_FINGERTIPS = "world axes, 3 rows per fingertip"
PORT_GRASP_RESIDUAL = Port("m", "max_i |p_i − x_o − R c_i|", "rigid grasp: p_i = x_o + R c_i",
                           "largest fingertip-to-contact-point distance of the rigid-grasp fit "
                           "(slip or a wrong grasp model); above the tolerance the call returns "
                           "STATUS_OFF_MODEL", frame="world")
PORT_F_MEAS = Port("N, N m", "w", "Pᵀ w = B λ + f_T, (36), 001; (F1)", "measured wrench the "
                   "tool applies to the surface, LWA at the law's p_o (X_s[:3] of grasp): its "
                   "B part gives lambda, the rest f_T (friction, a moment about p_o) enters the "
                   "object's wrench equation", frame="LOCAL_WORLD_ALIGNED at the tool point "
                   "p_o as the fingertips measure it, linear first")
PORT_TAU = Port("N m|N", "τ", "τ = M q̈_w + N + Jᵀ f_c, (45), 001", "joint torque command")
PORT_F_C = Port("N", "f_c", "f_c = G⁺ (M_o Ẏ_w + b_o + Ūᵀ (B (λ_d + k_f z⁺) + k_t f_T)) + s f_sq, "
                "(39), (45), 001; (F1)", "commanded fingertip forces on the object (3m)",
                frame=_FINGERTIPS)
PORT_PIVOT_RATIO = Port("1", "", "min_k d_k / max_j |A_jj| over the Cholesky pivots d_k = L_kk^2 "
                        "of the factorized matrices", "smallest relative Cholesky pivot (G G^T, "
                        "J J^T, J_r^T J_r, B^T B where factorized), 0 where |cos(pitch)| of the "
                        "object is below EULER_PITCH_MARGIN; below the threshold the call "
                        "returns STATUS_SINGULAR", checks=("pivot",))


def _triad(a1: cs.SX, a2: cs.SX) -> cs.SX:
    e1 = a1 / cs.norm_2(a1)
    e3 = cs.cross(a1, a2)
    e3 = e3 / cs.norm_2(e3)
    return cs.horzcat(e1, cs.cross(e3, e1), e3)


class _Grasp:
    """The hand and the grasped object at the measured q, q_dot (see the module docstring)."""

    def __init__(self, task: Task, q: cs.SX, q_dot: cs.SX):
        grasp = _grasp(task)
        sym = SymbolicRobot(task.robot, q)
        v = sym.velocities(q_dot)
        tips = [sym.frame_placement(fid).p for fid in grasp.frame_ids]
        c = [cs.SX(cs.DM(ci)) for ci in grasp.contacts]
        R = cs.mtimes(_triad(tips[1] - tips[0], tips[2] - tips[0]),
                      _triad(c[1] - c[0], c[2] - c[0]).T)
        centre_p = sum(tips[1:], tips[0]) / len(tips)
        centre_c = cs.DM(grasp.contacts.mean(axis=0))
        x_o = centre_p - cs.mtimes(R, centre_c)
        arms = [cs.mtimes(R, ci) for ci in c]
        self.G = cs.horzcat(*[cs.vertcat(cs.SX.eye(3), skew(a)) for a in arms])
        self.J = cs.vertcat(*[sym.frame_jacobian(fid)[:3, :] for fid in grasp.frame_ids])
        self.J_dot_q_dot = cs.vertcat(*[sym.frame_jdot_qd(q_dot, v=v, frame_id=fid)[:3]
                                    for fid in grasp.frame_ids])
        GGt = Cholesky(cs.mtimes(self.G, self.G.T))
        self.GGt = GGt
        self.Y = GGt.solve(cs.mtimes(self.G, cs.mtimes(self.J, q_dot)))
        w = self.Y[3:]
        r_s = cs.mtimes(R, cs.DM(grasp.tool))
        gamma = rpy_from_rotation(R)
        self.euler = euler_guard(gamma)
        U = cs.blockcat([[cs.SX.eye(3), -skew(r_s)], [cs.SX.zeros(3, 3), cs.SX.eye(3)]])
        self.U_bar = cs.mtimes(cs.diagcat(cs.SX.eye(3), rpy_rate_matrix_inverse(gamma)), U)
        self.U_bar_inv = cs.mtimes(
            cs.blockcat([[cs.SX.eye(3), skew(r_s)], [cs.SX.zeros(3, 3), cs.SX.eye(3)]]),
            cs.diagcat(cs.SX.eye(3), rpy_rate_matrix(gamma)))
        # velocity-product terms Ubar' Y and G'^T Y (at Y' = 0)
        g_s, w_s = cs.SX.sym("g", 3), cs.SX.sym("w", 3)
        rate = cs.mtimes(rpy_rate_matrix_inverse(g_s), w_s)
        d_rate = cs.Function("d_rate", [g_s, w_s], [cs.jtimes(rate, g_s, rate)])
        self.U_bar_dot_Y = cs.vertcat(cs.cross(w, cs.cross(w, r_s)), d_rate(gamma, w))
        self.G_dot_T_Y = cs.vertcat(*[cs.cross(w, cs.cross(w, a)) for a in arms])
        self.X_s = cs.vertcat(x_o + r_s, gamma)
        self.P_T = cs.diagcat(cs.SX.eye(3), rpy_rate_matrix(gamma)).T
        self.R, self.x_o, self.arms = R, x_o, arms
        self.normals = [cs.mtimes(R, cs.DM(n)) for n in grasp.normals]
        self.residual = cs.mmax(cs.vertcat(*[cs.norm_2(tips[i] - x_o - arms[i])
                                             for i in range(len(tips))]))
        self.sym, self.v = sym, v


def _measured_u(task: Task, g: _Grasp, u_guess: cs.SX | None
                ) -> tuple[cs.SX, cs.SX, cs.SX, cs.SX]:
    """u, u', phi(u) and the pivot ratio (J_r^T J_r and the Euler guard) at the measured
    object pose (Xdot_s = Ubar Y)."""
    u, u_dot, phi, pivot = measure_coordinates(surface_spec(task), g.X_s,
                                               cs.mtimes(g.U_bar, g.Y), u_guess)
    return u, u_dot, phi, min_ratio(pivot, g.euler)


def build_grasp(task: Task) -> Derived:
    """grasp(q, q_dot[, u_guess]) -> (G, U_bar, J_hand, X_s, Y, u, u_dot, grasp_residual,
    pivot_ratio): Eqs. (28)-(32) at the measured hand state; grasp_residual above the residual
    tolerance -> OFF_MODEL; pivot_ratio of G G^T and J_r^T J_r with the Euler guard of U_bar."""
    sig = Signature("grasp")
    q = sig.input("q", task.robot.nq, PORT_Q)
    q_dot = sig.input("q_dot", task.robot.nv, PORT_Q_DOT)
    u_guess = guess_input(sig, surface_spec(task))
    g = _Grasp(task, q, q_dot)
    u, u_dot, _, p_u = _measured_u(task, g, u_guess)
    sig.output("G", g.G, Port("1, m", "G", "G f_c = object wrench, (30), 001", "grasp matrix "
                              "(6 x 3m): object wrench at the centre of mass = G f_c",
                              frame="rows: " + _OBJECT + ", linear first; columns: "
                              + _FINGERTIPS))
    sig.output("U_bar", g.U_bar, Port("1, m", "P⁻¹U", "Ẋ_s = Ū Y, (28), 001",
                                      "Xdot_s = U_bar Y", frame="from Y (" + _OBJECT
                                      + ") to Xdot_s (world position, roll-pitch-yaw rates)"))
    sig.output("J_hand", g.J, Port("m/rad", "J", "[ṗ_1; ...; ṗ_m] = J q̇, (32), 001",
                                   "hand Jacobian (3m x nv), fingertip velocities",
                                   frame=_FINGERTIPS))
    sig.output("X_s", g.X_s, Port("m, rad", "X_s", "(25), 001", "pose of the tool frame C_s "
                                  "(at p_o, object axes), measured from the fingertips",
                                  frame="world position and roll-pitch-yaw angles"))
    sig.output("Y", g.Y, Port("m/s, rad/s", "Y", "J q̇ = Gᵀ Y, (28), 001", "object twist "
                              "[v_o; w] at the centre of mass, world axes", frame=_OBJECT))
    sig.output("u", u, PORT_U)
    sig.output("u_dot", u_dot, PORT_U_DOT)
    sig.output("grasp_residual", g.residual, checked_residual(PORT_GRASP_RESIDUAL, task))
    sig.output("pivot_ratio", min_ratio(g.GGt.pivot_ratio, p_u), PORT_PIVOT_RATIO)
    return sig.function()


def _friction_margins(f_c: cs.SX, normals: list[cs.SX], mu: cs.SX) -> list[cs.SX]:
    out = []
    for i, n in enumerate(normals):
        f = f_c[3 * i:3 * i + 3]
        fn = cs.dot(f, n)
        out.append(mu * fn - cs.norm_2(f - fn * n))
    return out


def build_hand_control(task: Task) -> Derived:
    """hand_control(q, q_dot, [u_guess,] u_d, u_dot_d, u_ddot_d, lambda_d, f_meas, z, k_p, k_v,
    k_f, dt, mu, margin, s_max, k_t) -> (tau, u, u_dot, lambda, e_r, e_f, z_next, f_c,
    squeeze, margins, friction_margin, grasp_residual, residual, pivot_ratio): Theorem 4,
    Eq. (45), for an object with inertia, with the measured wrench's part along the surface
    f_T in the object's wrench equation (F1) and the squeeze chosen for the whole f_c (F2)
    (module docstring).

    f_meas: the measured wrench the tool applies to the surface (6, N and N m, LWA at the
    law's p_o, X_s[:3] of ``grasp``: its normal part gives lambda, the rest f_T); mu: friction
    coefficient of the fingertips; margin: the smallest mu f_n - |f_t| wanted (N, >= 0); s_max:
    the largest squeeze allowed (N, >= 0); k_t (in [0, 1]): the share of f_T fed into (F1)
    (0: Theorem 4's (45) as printed, for a frictionless surface; 1: all of it; below 1 the
    feedback of f_T through the next reading is a leaky integrator, so a sensor's tangential
    bias b under stiction saturates at b / (1 - k_t) instead of ramping); margins (m):
    mu f_n - |f_t| of the commanded contact forces; friction_margin = min(margins) - margin
    (< 0: MARGIN_NOT_REACHED, f_c the law's best at s = s_max); residual = |X_s - phi(u)|
    (the tool point off the surface: OFF_MODEL).
    """
    spec, grasp = surface_spec(task), _grasp(task)
    robot = task.robot
    sig = Signature("hand_control")
    (q, q_dot, u_guess, u_d, u_dot_d, u_ddot_d, lambda_d, f_meas, z, k_p, k_v, k_f,
     dt) = law_inputs(sig, task, spec, 6, PORT_F_MEAS)
    margins_eq = "μ f_n,i − |f_t,i| ≥ margin, Sec. 5.1, 001"
    mu = sig.input("mu", 1, Port("1", "μ", "|f_t| ≤ μ f_n, Sec. 5.1, 001", "fingertip friction "
                                 "coefficient", checks=("positive",)))
    margin = sig.input("margin", 1, Port("N", "", margins_eq, "required friction margin "
                                         "mu f_n - |f_t| per contact, >= 0 (a negative one "
                                         "admits fingers that pull)", checks=("nonnegative",)))
    s_max = sig.input("s_max", 1, Port("N", "", "0 ≤ s ≤ s_max", "largest internal squeeze "
                                       "allowed, >= 0", checks=("nonnegative",)))
    k_t = sig.input("k_t", 1, Port("1", "k_t", "(F1), docs/real-contact.md", "share of the "
                                   "measured wrench's part along the surface f_T compensated "
                                   "(0: (45) as printed, 1: all)", checks=("range",),
                                   bounds=(0.0, 1.0)))
    g = _Grasp(task, q, q_dot)
    u, u_dot, phi, p_u = _measured_u(task, g, u_guess)
    _, J_r, J_r_dot_u_dot, B, _ = surface_terms(spec, u, u_dot)
    BtB = Cholesky(cs.mtimes(B.T, B))
    # (F1): the measured wrench's part along the surface f_T = P^T f_meas - B lambda
    # (B^T f_T = 0) pushes back on the object as -Ubar^T f_T; the law adds it to G f_c
    P_T_f = cs.mtimes(g.P_T, f_meas)
    lam = BtB.solve(cs.mtimes(B.T, P_T_f))
    f_T = P_T_f - cs.mtimes(B, lam)
    e_r, e_f = wrap_angles(u_d - u, spec.angle_parameters), lambda_d - lam
    w = u_ddot_d + k_v * (u_dot_d - u_dot) + k_p * e_r
    Y_dot = cs.mtimes(g.U_bar_inv, cs.mtimes(J_r, w) + J_r_dot_u_dot - g.U_bar_dot_Y)
    JJt = Cholesky(cs.mtimes(g.J, g.J.T))
    q_ddot = cs.mtimes(g.J.T, JJt.solve(cs.mtimes(g.G.T, Y_dot) + g.G_dot_T_Y - g.J_dot_q_dot))
    gravity = cs.DM(np.asarray(robot.model.gravity.linear, dtype=float))
    I_w = cs.mtimes(g.R, cs.mtimes(cs.DM(grasp.inertia), g.R.T))
    omega = g.Y[3:]
    M_o_Y = cs.vertcat(grasp.mass * Y_dot[:3], cs.mtimes(I_w, Y_dot[3:]))
    b_o = cs.vertcat(-grasp.mass * gravity, cs.cross(omega, cs.mtimes(I_w, omega)))
    # anti-windup: the integral's own torque J^T G^+ U_bar^T B k_f z within the effort limits
    UB = cs.mtimes(g.U_bar.T, B)
    z_next = integral_hold(task, z, z + dt * e_f,
                           k_f * cs.mtimes(g.J.T, cs.mtimes(g.G.T, g.GGt.solve(UB))))
    F_o = M_o_Y + b_o + cs.mtimes(UB, lambda_d + k_f * z_next) + k_t * cs.mtimes(g.U_bar.T, f_T)
    f_c0 = cs.mtimes(g.G.T, g.GGt.solve(F_o))  # G^+ F_o
    n_all = cs.vertcat(*g.normals)
    f_sq = n_all - cs.mtimes(g.G.T, g.GGt.solve(cs.mtimes(g.G, n_all)))
    lo, hi = cs.SX(0), s_max
    for _ in range(BISECTION_STEPS):
        mid = (lo + hi) / 2
        ok = cs.mmin(cs.vertcat(*_friction_margins(f_c0 + mid * f_sq, g.normals, mu))) >= margin
        hi = cs.if_else(ok, mid, hi)
        lo = cs.if_else(ok, lo, mid)
    f_c = f_c0 + hi * f_sq
    sym = g.sym
    M = sym.crba()
    N = sym.rnea(q_dot, None, gravity=True, v=g.v)
    tau = cs.mtimes(M, q_ddot) + N + cs.mtimes(g.J.T, f_c)
    torque_command(sig, task, q, q_dot, tau, PORT_TAU)
    sig.output("u", u, PORT_U)
    sig.output("u_dot", u_dot, PORT_U_DOT)
    sig.output("lambda", lam, PORT_LAMBDA)
    sig.output("e_r", e_r, PORT_E_R)
    sig.output("e_f", e_f, PORT_E_F)
    sig.output("z_next", z_next, PORT_Z_NEXT)
    sig.output("f_c", f_c, PORT_F_C)
    sig.output("squeeze", hi, Port("N", "s", "f_N = s f_sq, (45), 001", "internal force "
                                   "magnitude, f_N = s f_sq"))
    margins = cs.vertcat(*_friction_margins(f_c, g.normals, mu))
    sig.output("margins", margins,
               Port("N", "", margins_eq, "mu f_n - |f_t| per contact for f_c (>= 0: inside "
                    "the friction cone)", frame="one entry per fingertip"))
    sig.output("friction_margin", cs.mmin(margins) - margin,
               Port("N", "", margins_eq, "min_i (mu f_n,i - |f_t,i|) - margin of f_c: < 0 when "
                    "the requested margin is not reached with s <= s_max (then "
                    "STATUS_MARGIN_NOT_REACHED, f_c at s = s_max)", checks=("margin",)))
    sig.output("grasp_residual", g.residual, checked_residual(PORT_GRASP_RESIDUAL, task))
    sig.output("residual", surface_residual(spec, g.X_s, phi),
               checked_residual(PORT_RESIDUAL, task))
    sig.output("pivot_ratio", min_ratio(g.GGt.pivot_ratio, JJt.pivot_ratio, p_u,
                                        BtB.pivot_ratio,
                                        wrap_margin(e_r, spec.angle_parameters)),
               PORT_PIVOT_RATIO)
    unilateral_condition(sig, spec, lambda_d)
    return sig.function()


DERIVATIONS = (
    Derivation("grasp", build_grasp, __name__, requires_grasp("grasp")),
    Derivation("hand_control", build_hand_control, __name__, requires_grasp("hand_control")),
)
