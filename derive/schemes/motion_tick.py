"""Paper 000's fused tick with the operational-space motion law inside (issue 18, item 1).

``tick_000`` takes the motion command thetadot'_u as an input, but a motion law needs this
tick's relative velocity theta and T_dot_beta, which the tick computes inside: a caller of
``tick_000`` either acts on the previous tick's theta (one tick late) or computes theta itself.
``tick_000_pd`` forms the command between the contact and decoupled stages:

    e = [p_d - p; log(R_d R^T)]                                    (6: m, rad)
    thetadot'_u = a_d + K_P e + K_V (v_d - theta) - T_dot_beta     (24), 000

(K_P, K_V diagonal, nonnegative; every 6D quantity LOCAL_WORLD_ALIGNED at the operational
frame, linear first: p, R the frame's measured position and orientation, world axes; log the
SO(3) logarithm, the rotation vector of R_d R^T in world axes, runtime/scenarios/common.py's
``pose_error``). On a rigid contact with an exact model (24) gives thetadot' = Omega_m(B)
thetadot'_u, so that along range T (where T_dot_beta has no part: it lies in range N) the
relative acceleration thetadot = thetadot' + T_dot_beta obeys
e_v' + K_V e_v + K_P e = 0 with e_v = v_d - theta: e'' + K_V e' + K_P e = 0 for the position
error, and for the rotation vector to first order in |e|.

``tick_000_pd_lambda`` is the same tick on 000's dynamically decoupled metrics A = Lambda_0,
B = Lambda_0^-1 of its own operational space (no inputs A, B; docs/performance.md, "A = Λ_0
inside the tick"): the rod scenes' controller.

Refusals beyond tick_000's: ``rotation`` (a condition: R_d orthonormal with det +1 within
UNIT_NORM_TOLERANCE, else STATUS_INVALID_INPUT) and a rotation error within
ROTATION_ERROR_MARGIN of pi (log3 jumps by 2 pi there): STATUS_SINGULAR through
``pivot_ratio``; both keep tau_safe = g(q) - D q_dot (docs/safety.md).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import casadi as cs

from hybridgen.runtime.core.contract import ROTATION_ERROR_MARGIN

from ..linalg import min_ratio
from ..ports import Derivation, Derived, Port, Signature
from ..robot import LWA, PORT_TAU_0, SymbolicRobot
from ..wrist import log3_angle
from . import general_contact as gc
from .ticks import contact_and_force_loop, tick_000_outputs
from .unknown_environment import rotation_condition

if TYPE_CHECKING:
    from ..task import Task

_LAW = "e = [p_d - p; log(R_d R^T)], θ̇'_u = a_d + K_P e + K_V (v_d − θ) − Ṫβ, (24), 000"
PORT_P_D = Port("m", "p_d", _LAW, "desired position of the operational frame's origin, world "
                "axes", frame="world")
PORT_R_D = Port("1", "R_d", _LAW, "desired orientation of the operational frame (3 x 3, world "
                "axes, column-major): a rotation, R_d^T R_d = 1, det R_d = 1", frame="world")
PORT_V_D = Port("m/s, rad/s", "v_d", _LAW, "desired relative velocity (twist)", frame=LWA)
PORT_A_D = Port("m/s^2, rad/s^2", "a_d", _LAW, "desired relative acceleration", frame=LWA)
PORT_K_P_POSE = Port("1/s^2", "K_P", _LAW, "pose stiffness gains (diagonal of K_P, 6), >= 0",
                     frame=LWA, checks=("nonnegative",))
PORT_K_V_POSE = Port("1/s", "K_V", _LAW, "twist damping gains (diagonal of K_V, 6), >= 0",
                     frame=LWA, checks=("nonnegative",))
PORT_E = Port("m, rad", "e", _LAW, "pose error: position p_d - p, rotation vector "
              "log(R_d R^T)", frame=LWA)
PORT_ROTATION_D = Port("1", "", "UNIT_NORM_TOLERANCE - max(max_ij |(R_d^T R_d - 1)_ij|, "
                       "|det R_d - 1|)", "R_d is a rotation: the tolerance less its largest "
                       "departure from R^T R = 1, det R = 1; <= 0 returns STATUS_INVALID_INPUT",
                       checks=("condition",))


class PosePD(NamedTuple):
    e: cs.SX  # [p_d - p; log(R_d R^T)] (6: m, rad)
    a_cmd: cs.SX  # a_d + K_P e + K_V (v_d - theta) (6)
    in_range: cs.SX  # 1, or 0 where |log(R_d R^T)| is within ROTATION_ERROR_MARGIN of pi


def pose_pd(sym: SymbolicRobot, p_d: cs.SX, R_d: cs.SX, v_d: cs.SX, a_d: cs.SX, K_P: cs.SX,
            K_V: cs.SX, theta: cs.SX) -> PosePD:
    """The motion law of the ticks with a pose PD inside (tick_000_pd, tick_004) on the
    operational frame of ``sym``: e, a_cmd and the rotation-error margin (wrist.log3_angle)."""
    oMf = sym.frame_placement()
    e_R, angle = log3_angle(cs.mtimes(R_d, oMf.R.T))
    e = cs.vertcat(p_d - oMf.p, e_R)
    return PosePD(e, a_d + K_P * e + K_V * (v_d - theta),
                  cs.if_else(angle <= cs.pi - ROTATION_ERROR_MARGIN, 1, 0))


def build_tick_000_pd(task: Task) -> Derived:
    """tick_000_pd(q, q_dot, v_e, f_meas, Lambda_0o, alpha_d, z, k_p, k_i, dt, Phi_e, b_e, A, B,
    p_d[3], R_d[3 x 3], v_d[6], a_d[6], K_P_pose[6], K_V_pose[6], tau_0) -> (the outputs of
    tick_000, e[6], theta_dot_prime_u[6], rotation): ``tick_000`` with thetadot'_u formed inside
    from this tick's theta and T_dot_beta (module docstring). The gains are named K_P_pose,
    K_V_pose because the header's macros are upper case and k_p, k_i are the force loop's."""
    sig = Signature("tick_000_pd")
    _tick_000_pd(task, sig, lambda_metric=False)
    return sig.function()


def build_tick_000_pd_lambda(task: Task) -> Derived:
    """tick_000_pd_lambda(the inputs of tick_000_pd less A and B) -> (the outputs of
    tick_000_pd): ``tick_000_pd`` on 000's dynamically decoupled metrics A = Lambda_0 (13),
    B = Lambda_0^-1 = J M^-1 J^T (6 x 6 each) of this tick's own operational space: Omega_f(A)
    of (25) is (23)'s Omega_f(Lambda_rel) and Omega_m(B) of (24) (22)'s Omega_m(Lambda_rel^-1)
    on a fixed environment (docs/000, "Choosing A and B"). A T = Lambda_0 T by the triangular
    solves of Lambda_inv's Cholesky factors, B N = Lambda_inv N: neither inverse is formed.
    The pivot ratio is tick_000_pd's, with those of T^T Lambda_0 T and N^T Lambda_0^-1 N."""
    sig = Signature("tick_000_pd_lambda")
    _tick_000_pd(task, sig, lambda_metric=True)
    return sig.function()


def _tick_000_pd(task: Task, sig: Signature, lambda_metric: bool) -> None:
    """Declare tick_000_pd's inputs and outputs on ``sig``; ``lambda_metric``: A = Lambda_0,
    B = Lambda_0^-1 of the tick's operational space instead of the inputs A, B."""
    q, q_dot, v_e = gc.contact_inputs(sig, task)
    f_meas = sig.input("f_meas", 6, gc.PORT_F_MEAS)
    loop_inputs = gc.force_loop_inputs(sig, task)
    Phi_e = sig.input("Phi_e", 6, 6, gc.PORT_PHI_E)
    b_e = sig.input("b_e", 6, gc.PORT_B_E)
    A = None if lambda_metric else sig.input("A", 6, 6, gc.PORT_A)
    B = None if lambda_metric else sig.input("B", 6, 6, gc.PORT_B)
    p_d = sig.input("p_d", 3, PORT_P_D)
    R_d = sig.input("R_d", 3, 3, PORT_R_D)
    v_d = sig.input("v_d", 6, PORT_V_D)
    a_d = sig.input("a_d", 6, PORT_A_D)
    K_P = sig.input("K_P_pose", 6, PORT_K_P_POSE)
    K_V = sig.input("K_V_pose", 6, PORT_K_V_POSE)
    tau_0 = sig.input("tau_0", task.robot.nv, PORT_TAU_0)
    sym, c, osp, fl = contact_and_force_loop(task, q, q_dot, v_e, f_meas, loop_inputs, Phi_e)
    pd = pose_pd(sym, p_d, R_d, v_d, a_d, K_P, K_V, c.theta)
    theta_dot_prime_u = pd.a_cmd - c.T_dot_beta
    d = gc.decoupled_stage(osp, c.N, c.T, c.T_dot_beta, Phi_e, b_e, A, B, theta_dot_prime_u,
                           fl.f_c_u, tau_0)
    tick_000_outputs(sig, task, q, q_dot, c, fl, d)
    sig.output("pivot_ratio", min_ratio(c.pivot_ratio, fl.pivot_ratio, d.pivot_ratio,
                                        pd.in_range),
               Port("1", "", gc.PORT_PIVOT_RATIO.equation + "; 0 where |log(R_d R^T)| > pi - "
                    "ROTATION_ERROR_MARGIN", "smallest relative Cholesky pivot (0 where the "
                    "rotation error is within ROTATION_ERROR_MARGIN of pi); below the threshold "
                    "the call returns STATUS_SINGULAR", checks=("pivot",)))
    sig.output("orthogonality", gc.contact_orthogonality(task, c), gc.PORT_ORTHOGONALITY)
    sig.output("stability", fl.stability, gc.PORT_STABILITY)
    sig.output("e", pd.e, PORT_E)
    sig.output("theta_dot_prime_u", theta_dot_prime_u, gc.PORT_THETA_DOT_PRIME_U)
    sig.output("rotation", rotation_condition(R_d), PORT_ROTATION_D)


DERIVATIONS = (
    Derivation("tick_000_pd", build_tick_000_pd, __name__,
               gc.requires_contact_geometry("tick_000_pd", lambda_0=True)),
    Derivation("tick_000_pd_lambda", build_tick_000_pd_lambda, __name__,
               gc.requires_contact_geometry("tick_000_pd_lambda", lambda_0=True)),
)
