"""Paper 004's fused tick for the arm's operational frame (issue 18, item 1): the tick of
runtime/scenarios/contact.py's ``push_scenario`` in one generated function,

    S1 = T(q), T2 = N(q), theta                       ``contact`` (000 Sec. 5, 004 Sec. 5)
    e = [p_d - p; log(R_d R^T)]                                    (6: m, rad)
    a_cmd = a_d + K_P e + K_V (v_d - theta)                        the motion law
    ff = (Phi^r T2 u_f)_prev - Phi^r_prev f_meas                  (1) under (13), the
                                                                   previous sample's
    u_m = (S1^T S1)^-1 S1^T (a_cmd - ff)                           S1 u_m: a_cmd less the
                                                                   contact's acceleration,
                                                                   projected on span S1
    f^r, tau                                                       ``unknown_env_control`` (13)

on one ``SymbolicRobot`` and one ``operational_space``. Under (13), (1) gives a^r = S1 u_m +
Phi^r (T2 u_f - f^c): ff is that second part for the wrench f_meas the sensor measured over the
previous sample (f^c, the robot's on the environment, LWA at the operational frame), with that
sample's Phi^r and u_f: S2 a2 (the plate's acceleration along the constraints, a2 = Phi22^r
(u_f - S2^T f^c), (15)) less S1 Phi11^r S1^T f^c (friction at the tip; docs/004 "Friction at
the tip"). A normal-force sensor only gives f_meas = T2 alpha: ff = S2 Phi22^r (u_f - alpha),
since Phi^r T2 = S2 Phi22^r. State is explicit (inputs ``Phi_r_prev``, ``Phi_r_T2_u_f_prev``
from the outputs ``Phi_r``, ``Phi_r_T2_u_f``; zeros before the first sample: no feed-forward).
K_P, K_V diagonal (6, >= 0); every 6D quantity LOCAL_WORLD_ALIGNED at the operational frame,
linear first. Refusals: contact's, unknown_env_control's, the ``rotation`` condition on R_d and
a rotation error within ROTATION_ERROR_MARGIN of pi (``pivot_ratio`` 0, as tick_000_pd).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import casadi as cs

from ..linalg import Cholesky, min_ratio
from ..ports import Derivation, Derived, Port, Signature
from ..robot import LWA, PORT_TAU_0, SymbolicRobot, applied_torque, operational_space
from . import general_contact as gc
from . import motion_tick as mt
from . import unknown_environment as ue

if TYPE_CHECKING:
    from ..task import Task

_LAW = "e = [p_d - p; log(R_d R^T)], a_cmd = a_d + K_P e + K_V (v_d − θ), tick_004"
_FF = "ff = (Φ^r T2 u_f)_prev − Φ^r_prev f_meas, (1) under (13), 004"


def _law_port(port: Port) -> Port:
    return dataclasses.replace(port, equation=_LAW)


PORT_A_CMD = Port("m/s^2, rad/s^2", "a_cmd", _LAW, "commanded frame acceleration of the motion "
                  "law", frame=LWA)
PORT_PHI_R_PREV = Port(ue.PORT_PHI_R.unit, "Φ^r_prev", _FF, "the previous tick's output Phi_r "
                       "(6 x 6; zeros before the first: no feed-forward)", frame=LWA)
PORT_PHI_R_T2_U_F_PREV = Port("m/s^2, rad/s^2", "(Φ^r T2 u_f)_prev", _FF, "Phi_r_T2_u_f of the "
                              "previous sample (6; zeros before the first)", frame=LWA)
PORT_F_MEAS = Port("N, N m", "f_meas", _FF, "contact wrench the sensor measured "
                   "over the previous sample, the robot's on the environment, friction included "
                   "(f^c of (1)); a normal-force sensor only: T2 alpha_meas (6; zeros before "
                   "the first)", frame=LWA)
PORT_FEEDFORWARD = Port("m/s^2, rad/s^2", "ff", _FF, "the part of a^r that u_m does not set, "
                        "from the previous sample, taken off a_cmd (S2 a2 of the plate, -S1 "
                        "Phi11^r S1^T f^c of friction)", frame=LWA)
PORT_PHI_R_T2_U_F = Port("m/s^2, rad/s^2", "Φ^r T2 u_f", "(1) under (13), 004; + S2 T2ᵀ J M⁻¹ "
                         "(τ_applied − τ) on a clipped tick", "Phi^r T2 u_f of this sample "
                         "under the torque the robot applies (the law's u_f unless the wrapper "
                         "clips tau): the next tick's Phi_r_T2_u_f_prev", frame=LWA)
PORT_U_M_OUT = dataclasses.replace(ue.PORT_U_M, equation="u_m = (S1ᵀS1)⁻¹ S1ᵀ (a_cmd − ff), "
                                   "(13), 004")
PORT_PIVOT = Port("1", "", gc.PORT_PIVOT_RATIO.equation + "; 0 where |log(R_d R^T)| > pi - "
                  "ROTATION_ERROR_MARGIN", "smallest relative pivot (contact's N^T N, S1^T S1, "
                  "M, J M^-1 J^T, the special basis; 0 where the rotation error is within "
                  "ROTATION_ERROR_MARGIN of pi); below the threshold the call returns "
                  "STATUS_SINGULAR", checks=("pivot",))


def build_tick_004(task: Task) -> Derived:
    """tick_004(q, q_dot, v_e, p_d[3], R_d[3 x 3], v_d[6], a_d[6], K_P_pose[6], K_V_pose[6],
    u_f[d], Phi_r_prev[6 x 6], Phi_r_T2_u_f_prev[6], f_meas[6], tau_0) -> (the outputs of
    unknown_env_control (Phi_r among them), pivot_ratio, orthogonality, S1, T2, theta, e,
    a_cmd, u_m, feedforward, Phi_r_T2_u_f, rotation): the module docstring's tick."""
    free, d = ue.contact_dims(task)
    sig = Signature("tick_004")
    q, q_dot, v_e = gc.contact_inputs(sig, task)
    p_d = sig.input("p_d", 3, _law_port(mt.PORT_P_D))
    R_d = sig.input("R_d", 3, 3, _law_port(mt.PORT_R_D))
    v_d = sig.input("v_d", 6, _law_port(mt.PORT_V_D))
    a_d = sig.input("a_d", 6, _law_port(mt.PORT_A_D))
    K_P = sig.input("K_P_pose", 6, _law_port(mt.PORT_K_P_POSE))
    K_V = sig.input("K_V_pose", 6, _law_port(mt.PORT_K_V_POSE))
    u_f = sig.input("u_f", d, ue.PORT_U_F)
    Phi_r_prev = sig.input("Phi_r_prev", 6, 6, PORT_PHI_R_PREV)
    Phi_r_T2_u_f_prev = sig.input("Phi_r_T2_u_f_prev", 6, PORT_PHI_R_T2_U_F_PREV)
    f_meas = sig.input("f_meas", 6, PORT_F_MEAS)
    tau_0 = sig.input("tau_0", task.robot.nv, PORT_TAU_0)
    sym = SymbolicRobot(task.robot, q)
    c = gc.contact_stage(task, sym, q_dot, v_e, sym.velocities(q_dot))  # shared with the RNEA
    S1, T2 = c.T, c.N
    assert S1.shape[1] == free
    pd = mt.pose_pd(sym, p_d, R_d, v_d, a_d, K_P, K_V, c.theta)
    e, a_cmd = pd.e, pd.a_cmd
    feedforward = Phi_r_T2_u_f_prev - cs.mtimes(Phi_r_prev, f_meas)
    gram = Cholesky(cs.mtimes(S1.T, S1))
    u_m = gram.solve(cs.mtimes(S1.T, a_cmd - feedforward))
    law = ue.unknown_env_law(operational_space(sym, q_dot), S1, T2, u_m, u_f)
    ue.unknown_env_outputs(sig, task, q, q_dot, law, tau_0)
    sig.output("pivot_ratio", min_ratio(c.pivot_ratio, gram.pivot_ratio, law.pivot_ratio,
                                        pd.in_range), PORT_PIVOT)
    sig.output("orthogonality", ue.orthogonality_condition(S1, T2), ue.PORT_ORTHOGONALITY)
    sig.output("S1", S1, ue.PORT_S1)
    sig.output("T2", T2, ue.PORT_T2)
    sig.output("theta", c.theta, gc.PORT_THETA)
    sig.output("e", e, dataclasses.replace(mt.PORT_E, equation=_LAW))
    sig.output("a_cmd", a_cmd, PORT_A_CMD)
    sig.output("u_m", u_m, PORT_U_M_OUT)
    sig.output("feedforward", feedforward, PORT_FEEDFORWARD)
    # the state follows the torque the robot applies: on a clipped tick the wrench along T2
    # is not u_f, and Phi^r T2 u_f = S2 T2^T Phi^r f^r (T2^T S1 = 0) moves by S2 T2^T J M^-1
    # (tau_applied - tau_law) (docs/integration.md, "On a refusal")
    tau_law = law.osp.torque(law.f_r, tau_0)
    delta = applied_torque(sig, task, q, tau_law) - tau_law
    sig.output("Phi_r_T2_u_f", cs.mtimes(law.osp.Lambda_inv, cs.mtimes(T2, u_f))
               + cs.mtimes(law.S2, cs.mtimes(T2.T, law.osp.J_Minv(delta))), PORT_PHI_R_T2_U_F)
    sig.output("rotation", ue.rotation_condition(R_d), mt.PORT_ROTATION_D)
    return sig.function()


DERIVATIONS = (
    Derivation("tick_004", build_tick_004, __name__,
               gc.requires_contact_geometry("tick_004", lambda_0=True)),
)
