"""Fused control ticks: one generated function per scheme that runs a whole tick from the
measurements on one evaluation of the robot model (issue 18).

- ``tick_000`` (paper 000): ``contact`` -> ``force_loop`` -> ``decoupled_control``. One
  ``SymbolicRobot`` (joint placements, J, oMf) and one ``operational_space`` (CRBA, RNEA,
  J'q_dot, the Cholesky factors of M and Lambda_inv) shared by the three stages; N, T,
  T_dot_beta, theta and f_c_u pass between the stages inside the kernel.
- ``tick_001`` (paper 001): ``surface_coordinates`` and ``cole_control`` on one measured pose
  (X, J, J'q_dot): the law's own u, u' are the coordinates'.

The stages are the separate functions' own (``general_contact.contact_stage``,
``force_loop_stage``, ``decoupled_stage``; ``constraint_surface.cole_outputs``), so the fused
tick equals the separate calls (tests/test_ticks.py); the separate functions stay for
analysis. Refusals: every stage's checks, one pivot_ratio (the smallest of the stages'), the
conditions of each stage (orthogonality, the force loop's stability) and the saturation of tau.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..linalg import min_ratio
from ..ports import Derivation, Derived, Signature
from ..robot import PORT_TAU_0, SymbolicRobot, operational_space
from . import constraint_surface as cs001
from . import general_contact as gc

if TYPE_CHECKING:
    from ..task import Task


def build_tick_000(task: Task) -> Derived:
    """tick_000(q, q_dot, v_e, f_meas, Lambda_0o, alpha_d, z, k_p, k_i, dt, Phi_e, b_e, A, B,
    theta_dot_prime_u, tau_0) -> (tau, tau_unsaturated, tau_safe, f, theta_dot_prime_cmd,
    f_c_cmd, z_next, power, power_projected, N, theta, T_dot_beta, alpha_meas, pivot_ratio,
    orthogonality, stability): 000's tick, contact (Sec. 5) -> force loop (Fig. 5) ->
    decoupled control (21), (24), (25), the inputs of the three calls less those they pass
    each other (N, T, T_dot_beta, theta, f_c_u)."""
    sig = Signature("tick_000")
    q, q_dot, v_e = gc.contact_inputs(sig, task)
    f_meas = sig.input("f_meas", 6, gc.PORT_F_MEAS)
    loop_inputs = gc.force_loop_inputs(sig, task)
    Phi_e, b_e, A, B, theta_dot_prime_u = gc.decoupled_inputs(sig)
    tau_0 = sig.input("tau_0", task.robot.nv, PORT_TAU_0)
    sym = SymbolicRobot(task.robot, q)
    c = gc.contact_stage(task, sym, q, q_dot, v_e)
    fl = gc.force_loop_stage(c.N, c.theta, f_meas, *loop_inputs)
    d = gc.decoupled_stage(operational_space(sym, q_dot), c.N, c.T, c.T_dot_beta, Phi_e, b_e,
                           A, B, theta_dot_prime_u, fl.f_c_u, tau_0)
    gc.decoupled_outputs(sig, task, q, q_dot, d)
    gc.force_loop_outputs(sig, fl)
    sig.output("N", c.N, gc.PORT_N)
    sig.output("theta", c.theta, gc.PORT_THETA)
    sig.output("T_dot_beta", c.T_dot_beta, gc.PORT_T_DOT_BETA)
    sig.output("alpha_meas", fl.alpha_meas, gc.PORT_ALPHA_MEAS)
    sig.output("pivot_ratio", min_ratio(c.pivot_ratio, fl.pivot_ratio, d.pivot_ratio),
               gc.PORT_PIVOT_RATIO)
    sig.output("orthogonality", gc.orthogonality_condition(c.N, c.T), gc.PORT_ORTHOGONALITY)
    sig.output("stability", fl.stability, gc.PORT_STABILITY)
    return sig.function()


def build_tick_001(task: Task) -> Derived:
    """tick_001(the inputs of cole_control) -> (the outputs of cole_control, X): 001's tick,
    surface coordinates u(X(q)), u' and the residual, then Cole's law (24), on one measured
    pose; X (m) is the measured pose of ``surface_coordinates``."""
    spec = cs001.surface_spec(task)
    sig = Signature("tick_001")
    li = cs001.cole_inputs(sig, task, spec)
    pose = cs001.MeasuredPose(task, li.q, li.q_dot)
    cs001.cole_outputs(sig, task, spec, li, pose)
    sig.output("X", pose.X, cs001.PORT_X)
    return sig.function()


DERIVATIONS = (
    Derivation("tick_000", build_tick_000, __name__,
               gc.requires_contact_geometry("tick_000")),
    Derivation("tick_001", build_tick_001, __name__,
               cs001.requires_surface_square_jacobian("tick_001")),
)

