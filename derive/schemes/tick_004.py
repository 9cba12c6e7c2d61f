"""Paper 004's fused tick for the arm's operational frame (issue 18, item 1): the tick of
runtime/scenarios/contact.py's ``push_scenario`` in one generated function,

    S1 = T(q), T2 = N(q), theta                       ``contact`` (000 Sec. 5, 004 Sec. 5)
    e = [p_d - p; log(R_d R^T)]                                    (6: m, rad)
    a_cmd = a_d + K_P e + K_V (v_d - theta)                        the motion law
    S2 a2_hat = (S2 Phi_22^r)_prev (u_f,prev - alpha_meas)         (15), the previous sample's
    u_m = (S1^T S1)^-1 S1^T (a_cmd - S2 a2_hat)                    S1 u_m: a_cmd less the
                                                                   plate's acceleration,
                                                                   projected on span S1
    f^r, tau                                                       ``unknown_env_control`` (13)

on one ``SymbolicRobot`` and one ``operational_space``. a2_hat = Phi_22^r (u_f - f2^c) is the
constraint-direction acceleration (15) gives for the force the sensor measured over the
previous sample (alpha_meas = f2^c, per column of T2); it needs that sample's S2 Phi_22^r,
which the tick outputs (``S2_Phi_22``) for the next one: state is explicit (input
``S2_Phi_22_prev``, output ``S2_Phi_22``; zero before the first sample: no feed-forward).
K_P, K_V diagonal (6, >= 0); every 6D quantity LOCAL_WORLD_ALIGNED at the operational frame,
linear first. Refusals: contact's, unknown_env_control's, the ``rotation`` condition on R_d and
a rotation error within ROTATION_ERROR_MARGIN of pi (``pivot_ratio`` 0, as tick_000_pd).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import casadi as cs

from hybridgen.runtime.core.contract import ROTATION_ERROR_MARGIN

from ..linalg import Cholesky, min_ratio
from ..ports import Derivation, Derived, Port, Signature
from ..robot import LWA, PORT_TAU_0, SymbolicRobot, operational_space
from ..wrist import log3_angle
from . import general_contact as gc
from . import motion_tick as mt
from . import unknown_environment as ue

if TYPE_CHECKING:
    from ..task import Task

_LAW = "e = [p_d - p; log(R_d R^T)], a_cmd = a_d + K_P e + K_V (v_d − θ), tick_004"
_FF = "S2 a2_hat = (S2 Φ22^r)_prev (u_f,prev − α_meas), (15), 004"


def _law_port(port: Port) -> Port:
    return dataclasses.replace(port, equation=_LAW)


PORT_A_CMD = Port("m/s^2, rad/s^2", "a_cmd", _LAW, "commanded frame acceleration of the motion "
                  "law", frame=LWA)
PORT_S2_PHI_22_PREV = Port("per column of T2: m/s^2 per N (force), rad/s^2 per N m (couple)",
                           "(S2 Φ22^r)_prev", _FF, "S2_Phi_22 of the previous sample (6 x d; "
                           "zeros before the first: no feed-forward)", frame=LWA)
PORT_U_F_PREV = dataclasses.replace(ue.PORT_U_F, symbol="u_f,prev", equation=_FF,
                                    description="u_f of the previous sample (d)")
PORT_ALPHA_MEAS = Port("per column of T2: N for a force, N m for a couple direction", "α_meas",
                       _FF, "contact force f2^c the sensor measured over the previous sample",
                       frame="coordinates on the columns of T2")
PORT_FEEDFORWARD = Port("m/s^2, rad/s^2", "S2 a2_hat", _FF, "the plate's acceleration along "
                        "the constraints, from the previous sample, taken off a_cmd", frame=LWA)
PORT_S2_PHI_22 = Port(PORT_S2_PHI_22_PREV.unit, "S2 Φ22^r", _FF, "S2 Phi_22^r of this sample "
                      "(6 x d): the next tick's S2_Phi_22_prev", frame=LWA)
PORT_U_M_OUT = dataclasses.replace(ue.PORT_U_M, equation="u_m = (S1ᵀS1)⁻¹ S1ᵀ (a_cmd − S2 "
                                   "a2_hat), (13), 004")
PORT_PIVOT = Port("1", "", gc.PORT_PIVOT_RATIO.equation + "; 0 where |log(R_d R^T)| > pi - "
                  "ROTATION_ERROR_MARGIN", "smallest relative pivot (contact's N^T N, S1^T S1, "
                  "M, J M^-1 J^T, the special basis; 0 where the rotation error is within "
                  "ROTATION_ERROR_MARGIN of pi); below the threshold the call returns "
                  "STATUS_SINGULAR", checks=("pivot",))


def build_tick_004(task: Task) -> Derived:
    """tick_004(q, q_dot, v_e, p_d[3], R_d[3 x 3], v_d[6], a_d[6], K_P_pose[6], K_V_pose[6],
    u_f[d], S2_Phi_22_prev[6 x d], u_f_prev[d], alpha_meas[d], tau_0) -> (the outputs of
    unknown_env_control, pivot_ratio, orthogonality, S1, T2, theta, e, a_cmd, u_m,
    feedforward, S2_Phi_22, rotation): the module docstring's tick."""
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
    S2_Phi_22_prev = sig.input("S2_Phi_22_prev", 6, d, PORT_S2_PHI_22_PREV)
    u_f_prev = sig.input("u_f_prev", d, PORT_U_F_PREV)
    alpha_meas = sig.input("alpha_meas", d, PORT_ALPHA_MEAS)
    tau_0 = sig.input("tau_0", task.robot.nv, PORT_TAU_0)
    sym = SymbolicRobot(task.robot, q)
    c = gc.contact_stage(task, sym, q_dot, v_e, sym.velocities(q_dot))  # shared with the RNEA
    S1, T2 = c.T, c.N
    assert S1.shape[1] == free
    oMf = sym.frame_placement()
    e_R, angle = log3_angle(cs.mtimes(R_d, oMf.R.T))
    e = cs.vertcat(p_d - oMf.p, e_R)
    a_cmd = a_d + K_P * e + K_V * (v_d - c.theta)
    feedforward = cs.mtimes(S2_Phi_22_prev, u_f_prev - alpha_meas)
    gram = Cholesky(cs.mtimes(S1.T, S1))
    u_m = gram.solve(cs.mtimes(S1.T, a_cmd - feedforward))
    law = ue.unknown_env_law(operational_space(sym, q_dot), S1, T2, u_m, u_f)
    ue.unknown_env_outputs(sig, task, q, q_dot, law, tau_0)
    in_range = cs.if_else(angle <= cs.pi - ROTATION_ERROR_MARGIN, 1, 0)
    sig.output("pivot_ratio", min_ratio(c.pivot_ratio, gram.pivot_ratio, law.pivot_ratio,
                                        in_range), PORT_PIVOT)
    sig.output("orthogonality", ue.orthogonality_condition(S1, T2), ue.PORT_ORTHOGONALITY)
    sig.output("S1", S1, ue.PORT_S1)
    sig.output("T2", T2, ue.PORT_T2)
    sig.output("theta", c.theta, gc.PORT_THETA)
    sig.output("e", e, dataclasses.replace(mt.PORT_E, equation=_LAW))
    sig.output("a_cmd", a_cmd, PORT_A_CMD)
    sig.output("u_m", u_m, PORT_U_M_OUT)
    sig.output("feedforward", feedforward, PORT_FEEDFORWARD)
    sig.output("S2_Phi_22", cs.mtimes(law.S2, law.Phi_22_r), PORT_S2_PHI_22)
    sig.output("rotation", ue.rotation_condition(R_d), mt.PORT_ROTATION_D)
    return sig.function()


DERIVATIONS = (
    Derivation("tick_004", build_tick_004, __name__,
               gc.requires_contact_geometry("tick_004", lambda_0=True)),
)
