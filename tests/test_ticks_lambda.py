"""``tick_000_pd_lambda`` (derive/schemes/motion_tick.py) on the generated C: 000's fused tick on
its own dynamically decoupled metrics A = Lambda_0, B = Lambda_0^-1 equals the four calls the
rod scenes made before, contact -> contact_dynamics (Lambda_0; on a task without it
decoupled_control's Lambda_0 output) -> force_loop -> decoupled_control with A = Lambda_0 and
B = inv(Lambda_0) in numpy and the pose PD formed outside on this tick's theta, to 1e-12
relative with the same status on seeded random states of panda_rod and panda_plane, and it
refuses what those calls refuse, keeping the same tau_safe."""

from __future__ import annotations

import numpy as np
import pytest
from test_motion_tick import _inputs as _pd_inputs
from test_motion_tick import _placement
from test_ticks import contact_force_loop_refusals

from hybridgen.derive.codegen import sx_operation_count
from hybridgen.derive.schemes import DERIVATIONS
from hybridgen.runtime.scenarios.common import pose_error

from conftest import record_error, status_call
from reference import rel_err

TASKS = ("panda_rod", "panda_plane")
STATES = 16
PD = ("p_d", "R_d", "v_d", "a_d", "K_P_pose", "K_V_pose")


def _inputs(task, rng):
    """Valid inputs of tick_000_pd_lambda: tick_000_pd's (tests/test_motion_tick.py) less A, B."""
    return {k: v for k, v in _pd_inputs(task, rng).items() if k not in ("A", "B")}


def _four_calls(task, module, x):
    """(status, outputs): contact, Lambda_0 of contact_dynamics (f = 0) or of decoupled_control
    (its Lambda_0 output does not depend on A, B), force_loop, decoupled_control with
    A = Lambda_0, B = inv(Lambda_0) and thetadot'_u = a_d + K_P e + K_V (v_d - theta) - Tdb;
    the first refusal, else the largest code."""
    status, c = status_call(module["contact"], {k: x[k] for k in ("q", "q_dot", "v_e")})
    if status < 0:
        return status, {}
    geometry = {"N": c["N"], "T": c["T"], "T_dot_beta": c["T_dot_beta"]}
    env = {"Phi_e": x["Phi_e"], "b_e": x["b_e"]}
    if "contact_dynamics" in module.functions:
        s_l, cd = status_call(module["contact_dynamics"], {"q": x["q"], "q_dot": x["q_dot"],
                                                           "f": np.zeros(6), **geometry, **env})
    else:
        s_l, cd = status_call(module["decoupled_control"], {
            "q": x["q"], "q_dot": x["q_dot"], **geometry, **env, "A": np.eye(6),
            "B": np.eye(6), "theta_dot_prime_u": np.zeros(6), "f_c_u": np.zeros(6),
            "tau_0": np.zeros(7)})
    if s_l < 0:
        return s_l, cd
    L0 = cd["Lambda_0"]
    e = pose_error(x["p_d"], x["R_d"], _placement(task, x["q"]))
    u = x["a_d"] + x["K_P_pose"] * e + x["K_V_pose"] * (x["v_d"] - c["theta"]) - c["T_dot_beta"]
    fl_in = {k: x[k] for k in ("f_meas", "Lambda_0o", "alpha_d", "z", "k_p", "k_i", "dt")}
    s_fl, fl = status_call(module["force_loop"], {**fl_in, "theta": c["theta"], "N": c["N"]})
    if s_fl < 0:
        return s_fl, {}
    s_d, d = status_call(module["decoupled_control"], {
        "q": x["q"], "q_dot": x["q_dot"], **geometry, **env, "A": L0, "B": np.linalg.inv(L0),
        "theta_dot_prime_u": u, "f_c_u": fl["f_c_u"], "tau_0": x["tau_0"]})
    if s_d < 0:
        return s_d, d
    return max(status, s_l, s_fl, s_d), {**c, **fl, **d, "e": e, "theta_dot_prime_u": u}


@pytest.mark.parametrize("name", TASKS)
def test_tick_000_pd_lambda_equals_the_four_calls(name, tasks, modules):
    """Every output against the stage that computes it (e, thetadot'_u against the law formed
    outside), 1e-12 relative, the same status, on 16 seeded states."""
    task, module = tasks[name], modules[name]
    tick = module["tick_000_pd_lambda"]
    rng = np.random.default_rng(14)
    worst, statuses = 0.0, []
    for _ in range(STATES):
        x = _inputs(task, rng)
        status, ref = _four_calls(task, module, x)
        fused_status, out = status_call(tick, x)
        assert fused_status == status >= 0
        statuses.append(status)
        assert len(out) == 19 and set(out) - {"rotation"} <= set(ref)
        for key, value in out.items():
            if key != "rotation":
                worst = max(worst, rel_err(value, ref[key]))
        assert out["rotation"].item() > 0
    record_error(name, "tick_000_pd_lambda vs four calls", worst, STATES)
    assert worst < 1e-12, worst
    assert statuses.count(0) >= STATES // 4


def _refusals(task):
    """(what, change to valid inputs): each makes exactly one of the four calls refuse."""
    return [
        *contact_force_loop_refusals(task),
        ("Phi_e not PSD (contact_dynamics, decoupled_control)", {"Phi_e": -np.eye(6)}),
        ("stretched arm: J M^-1 J^T singular", {"q": np.zeros(7)}),
    ]


@pytest.mark.parametrize("name", TASKS)
def test_tick_000_pd_lambda_refuses_what_the_four_calls_refuse(name, tasks, modules):
    """The refusal code of the fused tick is the refusing call's, and it hands back tau_safe
    (its only kept output), finite and equal to tick_000_pd's at the same inputs (A = B = 1:
    tau_safe depends on neither; the separate calls keep it only where the refusing call has a
    torque, 0 of 6 refusals on panda_rod)."""
    task, module = tasks[name], modules[name]
    tick, pd = module["tick_000_pd_lambda"], module["tick_000_pd"]
    rng = np.random.default_rng(7)
    for what, change in _refusals(task):
        x = {**_inputs(task, rng), **change}
        status, ref = _four_calls(task, module, x)
        fused_status, out = status_call(tick, x)
        assert status < 0, what
        assert fused_status == status, what
        assert set(out) == {"tau_safe"} and np.isfinite(out["tau_safe"]).all(), (what, out)
        pd_status, pd_out = status_call(pd, {**x, "A": np.eye(6), "B": np.eye(6)})
        assert pd_status < 0 and "tau_safe" in pd_out, what
        assert rel_err(out["tau_safe"], pd_out["tau_safe"]) < 1e-12, what
        if "tau_safe" in ref:
            assert rel_err(out["tau_safe"], ref["tau_safe"]) < 1e-12, what


def test_tick_000_pd_lambda_forms_no_inverse(tasks):
    """Lambda_0 T by triangular solves and B N = Lambda_inv N: fewer SX operations than
    tick_000_pd fed Lambda_0 formed inside (A = Lambda_0, B = Lambda_inv substituted)."""
    import casadi as cs

    from hybridgen.derive.robot import SymbolicRobot, operational_space

    task = tasks["panda_rod"]
    fused = DERIVATIONS["tick_000_pd_lambda"].build(task).fn
    pd = DERIVATIONS["tick_000_pd"].build(task).fn
    q, q_dot = cs.SX.sym("q", 7), cs.SX.sym("q_dot", 7)
    osp = operational_space(SymbolicRobot(task.robot, q), q_dot)
    args = {n: cs.SX.sym(n, *pd.size_in(n)) for n in pd.name_in() if n not in ("q", "q_dot")}
    args.update(q=q, q_dot=q_dot, A=osp.Lambda_0, B=osp.Lambda_inv)
    outs = pd(**args)
    inputs = [q, q_dot] + [args[n] for n in pd.name_in() if n not in ("q", "q_dot", "A", "B")]
    formed = cs.Function("formed", inputs, [outs[n] for n in pd.name_out()])
    assert sx_operation_count(fused) < sx_operation_count(formed), (
        sx_operation_count(fused), sx_operation_count(formed))
