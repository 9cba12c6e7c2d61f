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

from typing import TYPE_CHECKING

import casadi as cs

from ..contact import contact_normals
from ..linalg import Cholesky, householder_complement, min_ratio
from ..ports import Port
from ..projections import (
    omega_f,
    omega_f_bar,
    omega_f_bar_general,
    omega_m,
    omega_m_bar,
    omega_m_bar_general,
)
from ..robot import PORTS as ROBOT_PORTS
from ..robot import SymbolicRobot, make_function, operational_space, robot_symbols

if TYPE_CHECKING:
    from ..task import Task


def _rank(task: Task) -> int:
    if task.contact is None:
        raise ValueError(f"task '{task.name}' has no [contact] table")
    return task.contact.rank


def _mat(name: str, rows: int, cols: int) -> cs.SX:
    return cs.SX.sym(name, rows, cols)


def complement_function(task: Task) -> cs.Function:
    """complement(N[6 x r]) -> T[6 x (6 - r)]: an orthonormal basis of null(N^T), i.e. of the
    reciprocal complement of range N (Householder QR), for N supplied at run time."""
    r = _rank(task)
    N = _mat("N", 6, r)
    return make_function("complement", {"N": N}, {"T": householder_complement(N)})


def projections_function(task: Task) -> cs.Function:
    """projections(N, T, A, B) -> (Omega_f, Omega_f_bar, Omega_m, Omega_m_bar, pivot_ratio),
    each 6 x 6, Eqs. (5)-(8), every one from its own formula (so that the tests can check
    Omega_f + Omega_f_bar = 1 and Omega_m + Omega_m_bar = 1 on the generated code)."""
    r = _rank(task)
    N, T, A, B = _mat("N", 6, r), _mat("T", 6, 6 - r), _mat("A", 6, 6), _mat("B", 6, 6)
    A_chol, B_chol = Cholesky(A), Cholesky(B)
    Of, p1 = omega_f(N, A_chol.inverse())
    Ofb, p2 = omega_f_bar(T, A)
    Om, p3 = omega_m(T, B_chol.inverse())
    Omb, p4 = omega_m_bar(N, B)
    pivot = min_ratio(A_chol.pivot_ratio, B_chol.pivot_ratio, p1, p2, p3, p4)
    return make_function(
        "projections", {"N": N, "T": T, "A": A, "B": B},
        {"Omega_f": Of, "Omega_f_bar": Ofb, "Omega_m": Om, "Omega_m_bar": Omb,
         "pivot_ratio": pivot},
    )


def projections_general_function(task: Task) -> cs.Function:
    """projections_general(N, T, N_prime, T_prime) -> (Omega_f_bar_general, Omega_m_bar_general):
    Eqs. (3) and (4) for complements N' (6 x (6 - r)) of N and T' (6 x r) of T."""
    r = _rank(task)
    N, T = _mat("N", 6, r), _mat("T", 6, 6 - r)
    Np, Tp = _mat("N_prime", 6, 6 - r), _mat("T_prime", 6, r)
    return make_function(
        "projections_general", {"N": N, "T": T, "N_prime": Np, "T_prime": Tp},
        {"Omega_f_bar_general": omega_f_bar_general(T, Np),
         "Omega_m_bar_general": omega_m_bar_general(N, Tp)},
    )


def contact_function(task: Task) -> cs.Function:
    """contact(q, q_dot, v_e[6]) -> (N[6 x r], T[6 x (6 - r)], T_dot_beta[6], theta[6]).

    N(q), T(q) from the task's contact geometry at the current pose; theta = J q_dot - v_e, the
    relative velocity (v_e: velocity of the environment body, LWA at o); T_dot_beta, the
    velocity-product term of the acceleration constraint (Sec. 5): N^T theta = 0 along the
    motion gives N^T (thetadot - a_e) = -Ndot^T theta, and T_dot_beta = -N (N^T N)^-1 Ndot^T theta
    is the element of range(N) with that property (any element of range(T) may be added; it
    is absorbed into betadot).
    """
    assert task.contact is not None
    robot = task.robot
    q, q_dot = robot_symbols(robot, "q", "q_dot")
    v_e = cs.SX.sym("v_e", 6)
    sym = SymbolicRobot(robot, q)
    oMf = sym.frame_placement()
    N, T = contact_normals(task.contact, oMf.R, oMf.p)
    theta = cs.mtimes(sym.frame_jacobian(), q_dot) - v_e
    qdot = cs.mtimes(sym.tangent_map(), q_dot)
    Ndot = cs.reshape(cs.jtimes(cs.vec(N), q, qdot), N.shape)
    gram = Cholesky(cs.mtimes(N.T, N))
    T_dot_beta = -cs.mtimes(N, gram.solve(cs.mtimes(Ndot.T, theta)))
    return make_function("contact", {"q": q, "q_dot": q_dot, "v_e": v_e},
                         {"N": N, "T": T, "T_dot_beta": T_dot_beta, "theta": theta})


def contact_dynamics_function(task: Task) -> cs.Function:
    """contact_dynamics(q, q_dot, f, N, T, T_dot_beta, Phi_e, b_e) -> (Lambda_0, mu_p, Lambda_rel,
    f_prime, beta_dot, alpha, theta_dot_prime, f_c, pivot_ratio), Eqs. (13)-(20).

    Lambda_rel = (Lambda_0^-1 + Phi_e)^-1; f' = f - mu_p - Lambda_0 (T_dot_beta + b_e);
    betadot (17) = (T^T Lambda_rel T)^-1 T^T Lambda_rel Lambda_0^-1 f';
    alpha (18) = (N^T Lambda_rel^-1 N)^-1 N^T Lambda_0^-1 f';
    thetadot' (19) = Lambda_rel^-1 Omega_f_bar(Lambda_rel) (Lambda_rel Lambda_0^-1 f');
    f_c (20) = Omega_f(Lambda_rel) (Lambda_rel Lambda_0^-1 f'). Joint torques tau = J^T f.
    """
    r = _rank(task)
    q, q_dot = robot_symbols(task.robot, "q", "q_dot")
    f, Tdb, b_e = cs.SX.sym("f", 6), cs.SX.sym("T_dot_beta", 6), cs.SX.sym("b_e", 6)
    N, T, Phi_e = _mat("N", 6, r), _mat("T", 6, 6 - r), _mat("Phi_e", 6, 6)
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
    theta_dot_prime = cs.mtimes(Lambda_rel_inv, cs.mtimes(Ofb, y))
    f_c = cs.mtimes(Of, y)
    pivot = min_ratio(osp.pivot_ratio, rel.pivot_ratio, KT.pivot_ratio, KN.pivot_ratio, p1, p2)
    return make_function(
        "contact_dynamics",
        {"q": q, "q_dot": q_dot, "f": f, "N": N, "T": T, "T_dot_beta": Tdb, "Phi_e": Phi_e,
         "b_e": b_e},
        {"Lambda_0": osp.Lambda_0, "mu_p": osp.mu_p, "Lambda_rel": Lambda_rel,
         "f_prime": f_prime, "beta_dot": beta_dot, "alpha": alpha,
         "theta_dot_prime": theta_dot_prime, "f_c": f_c, "pivot_ratio": pivot},
    )


def decoupled_control_function(task: Task) -> cs.Function:
    """decoupled_control(q, q_dot, N, T, T_dot_beta, Phi_e, b_e, A, B, theta_dot_prime_u, f_c_u,
    tau_0)
    -> (tau, f, theta_dot_prime_cmd, f_c_cmd, pivot_ratio), Eq. (21) with (24), (25).

    thetadot'_comm = Omega_m(B) thetadot'_u = thetadot'_u - B N (N^T B N)^-1 N^T thetadot'_u,
    f_c_cmd = Omega_f(A) f_c_u = f_c_u - A T (T^T A T)^-1 T^T f_c_u (the complements (6), (8): no
    inverse of A or B); f' = Lambda_0 thetadot'_comm + Lambda_0 Lambda_rel^-1 f_c_cmd with
    Lambda_0 Lambda_rel^-1 = 1 + Lambda_0 Phi_e; f = f' + mu_0 + p_0 + Lambda_0 (T_dot_beta +
    b_e); tau = J^T f + (1 - J^T Jbar^T) tau_0 (tau_0: null-space torque, redundant arms).
    With an exact model the closed loop obeys thetadot' = thetadot'_comm and f_c = f_c_cmd.
    """
    r = _rank(task)
    robot = task.robot
    q, q_dot = robot_symbols(robot, "q", "q_dot")
    N, T = _mat("N", 6, r), _mat("T", 6, 6 - r)
    Tdb, b_e = cs.SX.sym("T_dot_beta", 6), cs.SX.sym("b_e", 6)
    Phi_e, A, B = _mat("Phi_e", 6, 6), _mat("A", 6, 6), _mat("B", 6, 6)
    theta_dot_prime_u, f_c_u = cs.SX.sym("theta_dot_prime_u", 6), cs.SX.sym("f_c_u", 6)
    tau_0 = cs.SX.sym("tau_0", robot.nv)
    osp = operational_space(SymbolicRobot(robot, q), q_dot)
    BN = cs.mtimes(B, N)
    KN = Cholesky(cs.mtimes(N.T, BN))
    theta_dot_prime_cmd = theta_dot_prime_u - cs.mtimes(
        BN, KN.solve(cs.mtimes(N.T, theta_dot_prime_u)))
    AT = cs.mtimes(A, T)
    KT = Cholesky(cs.mtimes(T.T, AT))
    f_c_cmd = f_c_u - cs.mtimes(AT, KT.solve(cs.mtimes(T.T, f_c_u)))
    accel = theta_dot_prime_cmd + cs.mtimes(Phi_e, f_c_cmd) + Tdb + b_e
    f = osp.lambda_times(accel + osp.bias) + f_c_cmd
    tau = osp.torque(f, tau_0)
    pivot = min_ratio(osp.pivot_ratio, KN.pivot_ratio, KT.pivot_ratio)
    return make_function(
        "decoupled_control",
        {"q": q, "q_dot": q_dot, "N": N, "T": T, "T_dot_beta": Tdb, "Phi_e": Phi_e, "b_e": b_e,
         "A": A, "B": B, "theta_dot_prime_u": theta_dot_prime_u, "f_c_u": f_c_u, "tau_0": tau_0},
        {"tau": tau, "f": f, "theta_dot_prime_cmd": theta_dot_prime_cmd, "f_c_cmd": f_c_cmd,
         "pivot_ratio": pivot},
    )


def force_loop_function(task: Task) -> cs.Function:
    """force_loop(f_meas, theta, N, Lambda_0o, alpha_d, z, k_p, k_i, dt) -> (alpha_meas, f_c_u,
    z_next, power, power_projected, pivot_ratio): Fig. 5 and Figs. 6-7.

    alpha_meas = (N^T Lambda_0o^-1 N)^-1 N^T Lambda_0o^-1 f_meas, i.e. N alpha_meas =
    Omega_f(Lambda_0o) f_meas (every generalized inverse of N gives the same alpha after the
    filter); e = alpha_d - alpha_meas; z_next = z + dt e; f_c_u = N (alpha_d + k_p e + k_i z_next)
    (k_p, k_i: per-contact gains, r each); power = theta^T f_meas; power_projected =
    theta^T Omega_f(Lambda_0o) f_meas (zero while the contacts hold).
    """
    r = _rank(task)
    f_meas, theta = cs.SX.sym("f_meas", 6), cs.SX.sym("theta", 6)
    N, L0o = _mat("N", 6, r), _mat("Lambda_0o", 6, 6)
    alpha_d, z = cs.SX.sym("alpha_d", r), cs.SX.sym("z", r)
    k_p, k_i, dt = cs.SX.sym("k_p", r), cs.SX.sym("k_i", r), cs.SX.sym("dt")
    obj = Cholesky(L0o)
    G = obj.solve(N)  # Lambda_0o^-1 N
    K = Cholesky(cs.mtimes(N.T, G))
    alpha_meas = K.solve(cs.mtimes(G.T, f_meas))
    e = alpha_d - alpha_meas
    z_next = z + dt * e
    f_c_u = cs.mtimes(N, alpha_d + k_p * e + k_i * z_next)
    return make_function(
        "force_loop",
        {"f_meas": f_meas, "theta": theta, "N": N, "Lambda_0o": L0o, "alpha_d": alpha_d,
         "z": z, "k_p": k_p, "k_i": k_i, "dt": dt},
        {"alpha_meas": alpha_meas, "f_c_u": f_c_u, "z_next": z_next,
         "power": cs.dot(theta, f_meas), "power_projected": cs.dot(theta, cs.mtimes(N, alpha_meas)),
         "pivot_ratio": min_ratio(obj.pivot_ratio, K.pivot_ratio)},
    )


DERIVATIONS = {
    "complement": (complement_function, "any"),
    "projections": (projections_function, "any"),
    "projections_general": (projections_general_function, "any"),
    "contact": (contact_function, "geometry"),
    "contact_dynamics": (contact_dynamics_function, "any"),
    "decoupled_control": (decoupled_control_function, "any"),
    "force_loop": (force_loop_function, "any"),
}

_F = "N, N m"
_A = "m/s^2, rad/s^2"
PORTS = {
    "q": ROBOT_PORTS["q"],
    "q_dot": ROBOT_PORTS["q_dot"],
    "N": Port("1, m", "N", "(16), 000", "contact normals (6 x r, force vectors, columns "
              "linearly independent), LWA at the operational frame"),
    "T": Port("1, 1/m", "T", "(15), 000", "contact tangents (6 x (6-r), motion vectors), "
              "N^T T = 0"),
    "A": Port("kg, kg m^2", "A", "(5), (6), 000", "SPD map M6 -> F6 defining N' = A T "
              "(e.g. an inertia)", checks=("symmetric",)),
    "B": Port("1/kg, 1/(kg m^2)", "B", "(7), (8), 000", "SPD map F6 -> M6 defining T' = B N "
              "(e.g. an inverse inertia)", checks=("symmetric",)),
    "N_prime": Port("1, m", "N'", "(3), 000", "any complement of N in F6 (6 x (6-r))"),
    "T_prime": Port("1, 1/m", "T'", "(4), 000", "any complement of T in M6 (6 x r)"),
    "Omega_f": Port("1", "Ω_f(A)", "(5), 000", "force projection onto range N along A T"),
    "Omega_f_bar": Port("1", "Ω̄_f(A)", "(6), 000", "force projection onto A T along N"),
    "Omega_m": Port("1", "Ω_m(B)", "(7), 000", "motion projection onto range T along B N"),
    "Omega_m_bar": Port("1", "Ω̄_m(B)", "(8), 000", "motion projection onto B N along T"),
    "Omega_f_bar_general": Port("1", "Ω̄_f", "(3), 000", "N' (T^T N')^-1 T^T"),
    "Omega_m_bar_general": Port("1", "Ω̄_m", "(4), 000", "T' (N^T T')^-1 N^T"),
    "v_e": Port("m/s, rad/s", "v_e", "(14), 000", "velocity of the environment body, LWA at "
                "the operational frame"),
    "theta": Port("m/s, rad/s", "θ", "(15), 000", "relative velocity J q_dot - v_e = T beta"),
    "T_dot_beta": Port(_A, "Ṫβ", "(15), 000", "velocity-product term of the acceleration "
                      "constraint, N^T T_dot_beta = -Ndot^T theta"),
    "f": Port(_F, "f", "(13), 000", "operational force command (tau = J^T f + null space)"),
    "Phi_e": Port("1/kg, 1/(kg m^2)", "Φ_e", "(14), 000", "environment inverse inertia, "
                  "symmetric positive semi-definite", checks=("symmetric",)),
    "b_e": Port(_A, "b_e", "(14), 000", "environment bias acceleration"),
    "Lambda_0": Port("kg, kg m^2", "Λ_0", "(13), 000", "operational-space inertia "
                     "(J M^-1 J^T)^-1"),
    "mu_p": Port(_F, "μ_0 + p_0", "(13), 000", "velocity-product and gravity forces in "
                 "operational space"),
    "Lambda_rel": Port("kg, kg m^2", "Λ_rel", "(17), 000", "relative inertia "
                       "(Lambda_0^-1 + Phi_e)^-1"),
    "f_prime": Port(_F, "f'", "(17), 000", "f - mu_0 - p_0 - Lambda_0 (T_dot_beta + b_e)"),
    "beta_dot": Port("various", "β̇", "(17), 000", "tangential acceleration coordinates"),
    "alpha": Port("N", "α", "(18), 000", "contact force magnitudes, f_c = N alpha"),
    "theta_dot_prime": Port(_A, "θ̇'", "(19), 000", "relative acceleration without "
                            "velocity-product terms, = T beta_dot"),
    "f_c": Port(_F, "f_c", "(20), 000", "contact force applied by the robot to the "
                "environment"),
    "theta_dot_prime_u": Port(_A, "θ̇'_u", "(24), 000", "unfiltered motion command"),
    "f_c_u": Port(_F, "f_c_u", "(25), 000", "unfiltered contact force command"),
    "tau_0": Port("N m|N", "τ_0", "", "joint torque projected into the dynamically "
                  "consistent null space (redundant arms)"),
    "tau": Port("N m|N", "τ", "", "joint torque command"),
    "theta_dot_prime_cmd": Port(_A, "θ̇'_comm", "(24), 000", "filtered motion command "
                           "Omega_m(B) theta_dot_prime_u"),
    "f_c_cmd": Port(_F, "f_c_cmd", "(25), 000", "filtered force command Omega_f(A) f_c_u"),
    "f_meas": Port(_F, "f'_meas", "Fig. 5, 000", "measured wrench, object gravity and "
                   "velocity terms removed, LWA at the operational frame"),
    "Lambda_0o": Port("kg, kg m^2", "Λ_0o", "Fig. 5, 000", "spatial inertia of the held "
                      "object, LWA at the operational frame", checks=("symmetric",)),
    "alpha_d": Port("N", "α_d", "Fig. 5, 000", "desired contact force magnitudes"),
    "z": Port("N s", "z", "Fig. 5, 000", "force-error integrator state"),
    "z_next": Port("N s", "z⁺", "Fig. 5, 000", "integrator state after this tick"),
    "k_p": Port("1", "k_p", "Fig. 5, 000", "proportional force gains (r)"),
    "k_i": Port("1/s", "k_i", "Fig. 5, 000", "integral force gains (r)"),
    "dt": Port("s", "Δt", "", "sample time", checks=("positive",)),
    "alpha_meas": Port("N", "α_meas", "Fig. 5, 000", "measured contact force magnitudes"),
    "power": Port("W", "ϑᵀ f'_meas", "Fig. 6, 000", "power of the measured wrench"),
    "power_projected": Port("W", "ϑᵀ Ω_f f'_meas", "Figs. 6-7, 000", "power of the "
                            "projected wrench: zero while the contacts hold"),
    "pivot_ratio": Port("1", "", "", "smallest relative Cholesky pivot; below the threshold "
                        "the call returns STATUS_SINGULAR", checks=("pivot",)),
}
