"""Paper 000's tick for real contact: friction, compliance and contact loss (issue 14,
docs/real-contact.md). Not in the papers; every new term is zero at zero gain, where the tick
is ``tick_000`` (contact -> force_loop, Fig. 5 -> decoupled_control, (21)) as it stands.

``tick_000_real`` adds to ``tick_000``, with alpha_meas, e = alpha_d - alpha_meas of Fig. 5
(Lambda_0o = 0 allowed: ``general_contact.force_filter``):

- damping and stiffness in the force-controlled directions: w = N^T theta (r: the velocity
  along each column of N, zero while a rigid contact holds), delta = N^T e_x (r: the pose
  error e_x along each column), alpha_cmd = alpha_d + k_p (held e) + k_i z+ - d_f w +
  k_f delta, f_c_u = N alpha_cmd;
- anti-windup and hand-over: z+ = clamp(z + dt held e, -z_max, z_max); ``held`` (r, in
  [0, 1]) is 1 while column i's contact holds (the caller's contact-loss rule,
  docs/real-contact.md), 0 once lost: the PI's proportional term and the integration stop,
  the frozen integral, alpha_d, the damping and the stiffness act (free motion along N_i:
  terminal velocity (alpha_d + k_i z) / d_f, or the reference pose with stiffness k_f);
- friction: f_t = k_t (f_meas - N alpha_meas) (6: the measured wrench less its range N part,
  the tangential wrench of the contact), and (21) commands f_c_cmd = Omega_f(A) f_c_u +
  Omega_f(Lambda_rel) f_t: the friction's projection on range N that the plant adds to the
  contact force (f_c = N alpha, N alpha = Omega_f(A) f_c_u + Omega_f(Lambda_rel) (f_t - f_fr)
  for a tangential wrench f_fr at the contact) is cancelled, and the motion is unchanged.

Filter with no held object (Lambda_0o = 0): W = 1 (``general_contact.force_filter``), or with
``[contact] friction_metric = "slip"`` (vertex contacts) the metric whose filter also ignores
the friction at the vertices (``slip_friction_filter``, derive/proofs/real_contact.py (R3c)):
alpha_meas is the N part of the least-squares fit f_meas = N alpha + F phi, F the friction
wrench of each vertex along its slip; a rank-deficient [N F] gives STATUS_SINGULAR through
``pivot_ratio``.

Gains: d_f, k_f, z_max nonnegative (contract checks); k_t, held in [0, 1]; the condition
``stability`` is Fig. 5's (``force_loop_stability``) and the sampled damping and stiffness
(derive/proofs/real_contact.py): dt rho(D^1/2 Phi D^1/2) < 2 (bounded by Gershgorin's row
sums), Phi = N^T Lambda_rel^-1 N, and k_f dt < 2 d_f on each column with k_f > 0.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as cs

from ..contact import ContactSpec
from ..linalg import Cholesky, min_ratio
from ..ports import Derivation, Derived, Port, Signature
from ..robot import LWA, PORT_TAU_0, SymbolicRobot, operational_space
from . import general_contact as gc

if TYPE_CHECKING:
    from ..task import Task

_ON_N = "coordinates on the columns of N"
PORT_F_T = Port("N, N m", "f_t", "k_t (f'_meas - N α_meas), docs/real-contact.md",
                "measured tangential (friction) wrench fed forward, LWA at the operational "
                "frame", frame=LWA)


def real_inputs(sig: Signature, task: Task) -> tuple[cs.SX, ...]:
    """Declare e_x (6), d_f, k_f, z_max (r each, >= 0), k_t (1, in [0, 1]) and held (r, in
    [0, 1])."""
    r = task.contact.rank if task.contact is not None else 0
    per_column = "per column of N: N s/m for a force, N m s/rad for a couple"
    e_x = sig.input("e_x", 6, Port("m, rad", "e_x", "docs/real-contact.md (R1)", "pose error "
                                   "(reference - measured: position, rotation vector), LWA at "
                                   "the operational frame; its N^T e_x meets k_f", frame=LWA))
    d_f = sig.input("d_f", r, Port(per_column, "d_f", "docs/real-contact.md (R1)", "damping "
                                   "of the velocity N^T theta along the force-controlled "
                                   "directions, >= 0 (0: Fig. 5)", frame=_ON_N,
                                   checks=("nonnegative",)))
    k_f = sig.input("k_f", r, Port("per column of N: N/m for a force, N m/rad for a couple",
                                   "k_f", "docs/real-contact.md (R1)", "stiffness on N^T e_x "
                                   "along the force-controlled directions, >= 0 (0: Fig. 5)",
                                   frame=_ON_N, checks=("nonnegative",)))
    z_max = sig.input("z_max", r, Port("N s", "z_max", "docs/real-contact.md (R2)", "bound of "
                                       "the force integrator, |z+| <= z_max (anti-windup)",
                                       frame=_ON_N, checks=("nonnegative",)))
    k_t = sig.input("k_t", 1, Port("1", "k_t", "docs/real-contact.md (R3)", "share of the "
                                   "measured tangential wrench compensated (0: (21), 1: all)",
                                   checks=("range",), bounds=(0.0, 1.0)))
    held = sig.input("held", r, Port("1", "h", "docs/real-contact.md (R2)", "1 while the "
                                     "contact along column i holds, 0 once lost (the "
                                     "proportional term stops, the integrator freezes)",
                                     frame=_ON_N,
                                     checks=("range",), bounds=(0.0, 1.0)))
    return e_x, d_f, k_f, z_max, k_t, held


def sampled_pd_condition(Phi: cs.SX, d_f: cs.SX, k_f: cs.SX, dt: cs.SX) -> cs.SX:
    """> 0 iff the sampled damping and stiffness along N are stable on a free direction
    (derive/proofs/real_contact.py, zero-order hold): 2 - dt max_i sum_j sqrt(d_i d_j)
    |Phi_ij| (a bound of dt rho(D^1/2 Phi D^1/2) < 2) and, per column with k_f > 0,
    (2 d_f - k_f dt) / (2 d_f + k_f dt)."""
    r = d_f.numel()
    rows = [sum(cs.sqrt(d_f[i] * d_f[j]) * cs.fabs(Phi[i, j]) for j in range(r))
            for i in range(r)]
    terms = [2 - dt * cs.mmax(cs.vertcat(*rows))]
    terms += [cs.if_else(k_f[i] > 0, (2 * d_f[i] - k_f[i] * dt) / (2 * d_f[i] + k_f[i] * dt),
                         1.0) for i in range(r)]
    return cs.mmin(cs.vertcat(*terms))


def slip_friction_filter(spec: ContactSpec, R: cs.SX, N: cs.SX, theta: cs.SX, f_meas: cs.SX
                         ) -> tuple[cs.SX, cs.SX]:
    """(alpha_meas, pivot_ratio): the filter N alpha_meas = Omega_f(W_F) f_meas with
    N^T W_F^-1 F = 0 (derive/proofs/real_contact.py, (R3c)), computed as the N part of
    [alpha; phi] = (X^T X + D)^-1 X^T f_meas, X = [N F] (6 x 2r).

    F_i = [g_i; a_i x g_i] (6), a_i = R p_i the vertex (world axes, from o), g_i =
    v_t,i / max(v_s, |v_t,i|) (3, |g_i| <= 1), v_t,i = (1 - n_i n_i^T)(v + w x a_i) the
    vertex's slip velocity on its face (theta = [v; w], m/s), v_s = ``slip_speed``: Coulomb
    friction at vertex i lies along its slip. D = diag(0_r, 1 - |g_i|^2): a vertex slipping
    faster than v_s has D_ii = 0 (the exact filter, X^T X's N rows are those of W_F^-1), one
    at rest has F_i = 0 and phi_i = 0 (W = 1's filter for that vertex)."""
    if spec.positions is None or spec.normals is None:
        raise ValueError("friction_metric = 'slip' needs the vertices' positions and normals")
    v, w = theta[0:3], theta[3:6]
    cols, blend = [], []
    for p, n in zip(spec.positions, spec.normals, strict=True):
        a = cs.mtimes(R, cs.DM(p))
        n_sx = cs.DM(n)
        v_i = v + cs.cross(w, a)
        v_t = v_i - n_sx * cs.dot(n_sx, v_i)
        g = v_t / cs.fmax(spec.slip_speed, cs.norm_2(v_t))
        cols.append(cs.vertcat(g, cs.cross(a, g)))
        blend.append(1 - cs.dot(g, g))
    r = N.shape[1]
    X = cs.horzcat(N, *cols)
    K = Cholesky(cs.mtimes(X.T, X) + cs.diag(cs.vertcat(cs.SX.zeros(r), *blend)))
    return K.solve(cs.mtimes(X.T, f_meas))[0:r], K.pivot_ratio


def build_tick_000_real(task: Task) -> Derived:
    """tick_000_real(the inputs of tick_000, e_x, d_f, k_f, z_max, k_t, held) -> (the outputs
    of tick_000, f_t, f_c_ff, w, Lambda_0): the module docstring's law; f_c_ff =
    Omega_f(Lambda_rel) f_t (6), w = N^T theta (r), Lambda_0 = (J M^-1 J^T)^-1 (6 x 6: the
    metric A = Lambda_0, the effective mass of the touchdown rule, docs/real-contact.md)."""
    sig = Signature("tick_000_real")
    q, q_dot, v_e = gc.contact_inputs(sig, task)
    f_meas = sig.input("f_meas", 6, gc.PORT_F_MEAS)
    L0o, alpha_d, z, k_p, k_i, dt = gc.force_loop_inputs(sig, task)
    Phi_e, b_e, A, B, theta_dot_prime_u = gc.decoupled_inputs(sig)
    tau_0 = sig.input("tau_0", task.robot.nv, PORT_TAU_0)
    e_x, d_f, k_f, z_max, k_t, held = real_inputs(sig, task)
    sym = SymbolicRobot(task.robot, q)
    c = gc.contact_stage(task, sym, q_dot, v_e, sym.velocities(q_dot))  # shared with the RNEA
    N = c.N
    alpha_meas, filter_ratio = gc.force_filter(N, L0o, f_meas)
    spec = task.contact
    if spec is not None and spec.friction_metric == "slip":
        empty = cs.mmax(cs.fabs(cs.vec(L0o))) == 0
        alpha_f, ratio_f = slip_friction_filter(spec, sym.frame_placement().R, N, c.theta,
                                                f_meas)
        alpha_meas = cs.if_else(empty, alpha_f, alpha_meas)
        filter_ratio = cs.if_else(empty, ratio_f, filter_ratio)
    e = alpha_d - alpha_meas
    z_next = cs.fmin(cs.fmax(z + dt * (held * e), -z_max), z_max)
    w = cs.mtimes(N.T, c.theta)
    alpha_cmd = alpha_d + k_p * (held * e) + k_i * z_next - d_f * w + k_f * cs.mtimes(N.T, e_x)
    f_t = k_t * (f_meas - cs.mtimes(N, alpha_meas))
    osp = operational_space(sym, q_dot)
    G = cs.mtimes(osp.Lambda_inv + Phi_e, N)  # Lambda_rel^-1 N
    Phi = cs.mtimes(N.T, G)
    K = Cholesky(Phi)
    f_c_ff = cs.mtimes(N, K.solve(cs.mtimes(G.T, f_t)))  # Omega_f(Lambda_rel) f_t
    d = gc.decoupled_stage(osp, N, c.T, c.T_dot_beta, Phi_e, b_e, A, B, theta_dot_prime_u,
                           cs.mtimes(N, alpha_cmd), tau_0, f_c_ff)
    gc.decoupled_outputs(sig, task, q, q_dot, d)
    sig.output("Lambda_0", osp.Lambda_0, gc.PORT_LAMBDA_0)
    fl = gc.ForceLoopTerms(alpha_meas, cs.mtimes(N, alpha_cmd), z_next,
                           cs.dot(c.theta, f_meas), cs.dot(c.theta, cs.mtimes(N, alpha_meas)),
                           filter_ratio, gc.force_loop_stability(k_p, k_i, dt))
    gc.force_loop_outputs(sig, fl)
    sig.output("N", N, gc.PORT_N)
    sig.output("theta", c.theta, gc.PORT_THETA)
    sig.output("T_dot_beta", c.T_dot_beta, gc.PORT_T_DOT_BETA)
    sig.output("alpha_meas", alpha_meas, gc.PORT_ALPHA_MEAS)
    sig.output("f_t", f_t, PORT_F_T)
    sig.output("f_c_ff", f_c_ff, Port("N, N m", "Ω_f(Λ_rel) f_t", "docs/real-contact.md (R3)",
                                      "friction compensation added to the contact force "
                                      "command (in range N)", frame=LWA))
    sig.output("w", w, Port("per column of N: m/s for a force, rad/s for a couple", "Nᵀθ",
                            "docs/real-contact.md (R1)", "velocity along the force-controlled "
                            "directions (zero while a rigid contact holds)", frame=_ON_N))
    sig.output("pivot_ratio", min_ratio(c.pivot_ratio, filter_ratio, K.pivot_ratio,
                                        d.pivot_ratio), gc.PORT_PIVOT_RATIO)
    sig.output("orthogonality", gc.contact_orthogonality(task, c), gc.PORT_ORTHOGONALITY)
    sig.output("stability", cs.fmin(fl.stability, sampled_pd_condition(Phi, d_f, k_f, dt)),
               Port("1", "", "min(Fig. 5's min_i min(1 + k_p_i, 2 - 2 k_p_i - k_i_i dt), "
                    "2 - dt max_i sum_j sqrt(d_f_i d_f_j) |Phi_ij|, (2 d_f_i - k_f_i dt) / "
                    "(2 d_f_i + k_f_i dt) where k_f_i > 0), derive/proofs/real_contact.py",
                    "the force loop's and the damping's and stiffness' gains inside their "
                    "sampled stability regions (> 0); else STATUS_INVALID_INPUT",
                    checks=("condition",)))
    return sig.function()


DERIVATIONS = (
    Derivation("tick_000_real", build_tick_000_real, __name__,
               gc.requires_contact_geometry("tick_000_real", lambda_0=True)),
)
