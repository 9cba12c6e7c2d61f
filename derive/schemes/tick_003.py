"""Paper 003's fused ticks (issue 18, item 1): one generated function per law that runs the
whole tick of docs/003 from the measurements on one evaluation of the robot model.

- ``tick_003_force``:  ``environment_coordinates`` (18)–(19) -> ``filter_measures`` (17) ->
  ``force_control`` (20), (24)–(25);
- ``tick_003_motion``: the same, then ``motion_control`` (22), (24), (26) (d >= 1).

One ``SymbolicRobot`` (joint placements, oMf, J) serves the fit's measured pose p_m = k(q) and
twist v_m = J q̇ and the law's operational space (CRBA, RNEA, J̇q̇, the Cholesky factors of M
and J M⁻¹ Jᵀ); s_m, v_m, ṡ_m and λ_m pass between the stages inside the kernel. The stages are
the separate functions' own (``dynamic_environment.coordinates_stage``, ``filter_stage``,
``force_law``, ``motion_law``), so the tick equals the separate calls (tests/test_ticks_003.py);
the separate functions stay for analysis. Its inputs are the three calls' less those they pass
each other (s, v_m of the filter, s, s_dot, lambda_m of the law); its outputs the law's, then
the fit's (s, p, v, residual, iterations, converged) and the filter's (s_dot, lambda, the
residuals), and one pivot_ratio, the smallest of the stages'. Status: every stage's input
checks, that pivot (SINGULAR), the fit's NOT_CONVERGED and the saturation of tau; a refusal
keeps tau_safe = g(q) − D q̇.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from ..environment import POSE_SIZE
from ..linalg import min_ratio
from ..ports import Derivation, Derived, Port, Signature
from ..robot import SymbolicRobot
from . import dynamic_environment as de

if TYPE_CHECKING:
    from ..task import Task

PORT_PIVOT_RATIO_TICK = Port("1", "", de.PORT_PIVOT_RATIO.equation, "smallest relative "
                             "Cholesky pivot of the tick's stages (the fit's Gamma_s^T A "
                             "Gamma_s, the filter's T^T W T, W, Y^T W^-1 Y, the law's M, "
                             "J M^-1 J^T, T^T T, B_E, Y_A rule, K_Y); below the threshold the "
                             "call returns STATUS_SINGULAR", checks=("pivot",))

Law = Callable[[Signature, "Task", de.EnvironmentSpec, de.LawInputs, SymbolicRobot | None],
               de.CoupledModel]


def _tick_003(task: Task, name: str, law: Law) -> Derived:
    """The tick on ``law`` (de.force_law or de.motion_law): fit, filter, law on one robot
    model; the module docstring."""
    spec = de.environment_spec(task)
    sig = Signature(name)
    q, q_dot, s_guess, A = de.coordinates_inputs(sig, task, spec)
    F_m = sig.input("F_m", POSE_SIZE, de.PORT_F_M)
    W = sig.input("W", POSE_SIZE, POSE_SIZE, de.PORT_W)
    params = de.declare_params(sig, spec)
    sym = SymbolicRobot(task.robot, q)
    ct = de.coordinates_stage(spec, sym, q_dot, s_guess, A)
    ft = de.filter_stage(spec, ct.s, ct.v, F_m, W)
    cm = law(sig, task, spec, de.LawInputs(q, q_dot, ct.s, ft.s_dot, ft.lam, params), sym)
    de.coordinates_outputs(sig, ct, task)
    de.filter_outputs(sig, ft)
    sig.output("pivot_ratio", min_ratio(ct.pivot_ratio, ft.pivot_ratio, cm.pivot_ratio),
               de.law_pivot_port(PORT_PIVOT_RATIO_TICK, task))
    return sig.function()


def build_tick_003_force(task: Task) -> Derived:
    """tick_003_force(q, q_dot, s_guess, A, F_m, W[, env_params], the references and gains of
    force_control, tau_0) -> (the outputs of force_control, s, p, v, residual, iterations,
    converged, s_dot, lambda, residual_v, residual_F, pivot_ratio): 003's force-control tick,
    (18)–(19) -> (17) -> (20), (24)–(25)."""
    return _tick_003(task, "tick_003_force", de.force_law)


def build_tick_003_motion(task: Task) -> Derived:
    """tick_003_motion(q, q_dot, s_guess, A, F_m, W[, env_params], the references and gains of
    motion_control, tau_0) -> (the outputs of motion_control, then as tick_003_force): 003's
    motion-control tick, (18)–(19) -> (17) -> (22), (24), (26)."""
    return _tick_003(task, "tick_003_motion", de.motion_law)


DERIVATIONS = (
    Derivation("tick_003_force", build_tick_003_force, __name__,
               de.requires_environment("tick_003_force")),
    Derivation("tick_003_motion", build_tick_003_motion, __name__,
               de.requires_environment("tick_003_motion", dynamic=True)),
)
