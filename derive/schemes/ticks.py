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

from collections.abc import Collection, Mapping
from typing import TYPE_CHECKING

import casadi as cs

from ..errors import TaskError
from ..linalg import Cholesky, min_ratio
from ..models import Payload
from ..ports import Derivation, Derived, Port, Signature
from ..robot import (
    PORT_TAU_0,
    OperationalSpace,
    SymbolicRobot,
    operational_space,
    payload_inertia,
)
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
    _tick_000(task, sig)
    return sig.function()


def contact_and_force_loop(
        task: Task, q: cs.SX, q_dot: cs.SX, v_e: cs.SX, f_meas: cs.SX,
        loop_inputs: tuple[cs.SX, ...], Phi_e: cs.SX,
) -> tuple[SymbolicRobot, gc.ContactTerms, OperationalSpace, gc.ForceLoopTerms]:
    """The first two stages of a 000 tick on the robot model at q (nq): contact (Sec. 5; the
    twist J q_dot from the body velocities the tick's RNEA forms anyway) and the force loop
    (Fig. 5) on f_meas (6) with ``loop_inputs`` (``gc.force_loop_inputs``), held where its
    integral's torque through the decoupled stage (Phi_e, 6 x 6) would pass an effort limit
    (anti-windup); with the tick's robot model and operational space."""
    sym = SymbolicRobot(task.robot, q)
    c = gc.contact_stage(task, sym, q_dot, v_e, sym.velocities(q_dot))  # shared with the RNEA
    osp = operational_space(sym, q_dot)
    fl = gc.force_loop_stage(c.N, c.theta, f_meas, *loop_inputs,
                             held_by=(task, gc.contact_force_torque(osp, Phi_e, c.N)))
    return sym, c, osp, fl


def _tick_000(task: Task, sig: Signature) -> tuple[SymbolicRobot, OperationalSpace]:
    """Declare tick_000's inputs and outputs on ``sig``; its robot model and operational space
    (for the special inputs of ``tick_000_special``)."""
    q, q_dot, v_e = gc.contact_inputs(sig, task)
    f_meas = sig.input("f_meas", 6, gc.PORT_F_MEAS)
    loop_inputs = gc.force_loop_inputs(sig, task)
    Phi_e, b_e, A, B, theta_dot_prime_u = gc.decoupled_inputs(sig)
    tau_0 = sig.input("tau_0", task.robot.nv, PORT_TAU_0)
    sym, c, osp, fl = contact_and_force_loop(task, q, q_dot, v_e, f_meas, loop_inputs, Phi_e)
    d = gc.decoupled_stage(osp, c.N, c.T, c.T_dot_beta, Phi_e, b_e, A, B, theta_dot_prime_u,
                           fl.f_c_u, tau_0)
    tick_000_outputs(sig, task, q, q_dot, c, fl, d)
    sig.output("pivot_ratio", min_ratio(c.pivot_ratio, fl.pivot_ratio, d.pivot_ratio),
               gc.PORT_PIVOT_RATIO)
    sig.output("orthogonality", gc.contact_orthogonality(task, c), gc.PORT_ORTHOGONALITY)
    sig.output("stability", fl.stability, gc.PORT_STABILITY)
    return sym, osp


def tick_000_outputs(sig: Signature, task: Task, q: cs.SX, q_dot: cs.SX, c: gc.ContactTerms,
                     fl: gc.ForceLoopTerms, d: gc.DecoupledTerms) -> None:
    """The outputs every 000 tick shares, in this order: decoupled_control's, force_loop's,
    then N, theta, T_dot_beta and alpha_meas of its contact and force-loop stages."""
    gc.decoupled_outputs(sig, task, q, q_dot, d)
    gc.force_loop_outputs(sig, fl)
    sig.output("N", c.N, gc.PORT_N)
    sig.output("theta", c.theta, gc.PORT_THETA)
    sig.output("T_dot_beta", c.T_dot_beta, gc.PORT_T_DOT_BETA)
    sig.output("alpha_meas", fl.alpha_meas, gc.PORT_ALPHA_MEAS)


class FoldedSignature(Signature):
    """A Signature on which the inputs named in ``folded`` are no inputs: ``input`` gives a
    placeholder symbol, and ``function(values)`` substitutes each placeholder by its value (a
    constant, or an expression of the remaining inputs) in every output before building the
    function, so that CasADi folds the constants (casadi.substitute)."""

    def __init__(self, name: str, folded: Collection[str]):
        super().__init__(name)
        self.folded = frozenset(folded)
        self.placeholders: dict[str, cs.SX] = {}

    def input(self, name: str, rows: int, cols: int | Port = 1, port: Port | None = None
              ) -> cs.SX:
        if name not in self.folded:
            return super().input(name, rows, cols, port)
        self.placeholders[name] = cs.SX.sym(name, rows, 1 if isinstance(cols, Port) else cols)
        return self.placeholders[name]

    @property
    def inputs(self) -> Mapping[str, cs.SX]:
        """The declared (remaining) input symbols by name."""
        return self._inputs

    def function(self, values: Mapping[str, cs.SX | cs.DM] | None = None) -> Derived:
        values = values or {}
        if set(values) != set(self.placeholders):
            raise ValueError(f"{self.name}: values for {sorted(self.placeholders)}, "
                             f"got {sorted(values)}")
        names = sorted(values)
        old = cs.vertcat(*[cs.vec(self.placeholders[n]) for n in names])
        new = cs.vertcat(*[cs.vec(cs.densify(cs.SX(values[n]))) for n in names])
        for name, expr in self._outputs.items():
            self._outputs[name] = cs.densify(cs.substitute(expr, old, new))
        return super().function()


def build_tick_000_special(task: Task) -> Derived:
    """tick_000_special(the inputs of tick_000 less those [codegen.structure] declares) -> (the
    outputs of tick_000): tick_000 with the declared inputs substituted in the SX graph before
    code generation (derive/structure.py): constants fold; A = "Lambda_rel" is
    (Lambda_0^-1 + Phi_e)^-1 (17) on the tick's own Lambda_inv (Lambda_0 = the tick's Cholesky
    inverse where Phi_e = "rigid"), B = "Lambda_rel_inv" is Lambda_0^-1 + Phi_e, Lambda_0o =
    "payload" the [robot.payload]'s spatial inertia at R(q)."""
    requires_structure(task)
    structure = task.structure
    assert structure is not None
    sig = FoldedSignature("tick_000_special", structure.values)
    sym, osp = _tick_000(task, sig)
    values: dict[str, cs.SX | cs.DM] = {
        name: cs.DM(value) for name, value in structure.values.items()
        if not isinstance(value, str)}
    if structure.word("Phi_e") == "rigid":
        values["Phi_e"] = cs.DM.zeros(6, 6)
    Phi_e = values["Phi_e"] if "Phi_e" in values else sig.inputs["Phi_e"]
    Lambda_rel_inv = osp.Lambda_inv + Phi_e
    if structure.word("A") == "Lambda_rel":
        values["A"] = (osp.Lambda_0 if structure.word("Phi_e") == "rigid"
                       else Cholesky(Lambda_rel_inv).inverse())
    if structure.word("B") == "identity":
        values["B"] = cs.DM.eye(6)
    elif structure.word("B") == "Lambda_rel_inv":
        values["B"] = Lambda_rel_inv
    if structure.word("Lambda_0o") == "payload":
        values["Lambda_0o"] = payload_inertia(require_payload(task), sym.frame_placement().R)
    return sig.function(values)


def require_payload(task: Task) -> Payload:
    """The task's [robot.payload] (parse_structure refuses "payload" without one)."""
    if task.robot.payload is None:
        raise TaskError(f"{task.path}: field 'codegen.structure.Lambda_0o' = \"payload\" needs "
                        "a [robot.payload] table")
    return task.robot.payload


def requires_structure(task: Task) -> None:
    """The precondition of ``tick_000_special``: tick_000's, and a [codegen.structure]."""
    gc.requires_contact_geometry("tick_000_special", lambda_0=True)(task)
    if task.structure is None:
        raise TaskError(f"{task.functions_field}: 'tick_000_special' needs a "
                        "[codegen.structure] table")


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
               gc.requires_contact_geometry("tick_000", lambda_0=True)),
    Derivation("tick_000_special", build_tick_000_special, __name__, requires_structure),
    Derivation("tick_001", build_tick_001, __name__,
               cs001.requires_surface_square_jacobian("tick_001")),
)

