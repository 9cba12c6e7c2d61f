"""Paper 004's fused tick (derive/schemes/tick_004.py) on the generated C: ``tick_004`` equals
the push tick as runtime/scenarios/contact.py assembled it before (``contact``, ``dynamics``'
oMf, the pose PD and the least-squares u_m in numpy with the previous sample's
S2 Phi_22^r (u_f - alpha), ``unknown_env_control``) to 1e-12 relative on 16 seeded states,
with the same statuses; the refusals of its stages and of its own checks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from hybridgen.derive.codegen import sx_operation_count
from hybridgen.derive.schemes import DERIVATIONS
from hybridgen.derive.task import load_task
from hybridgen.runtime import InputError, StatusError, load
from hybridgen.runtime.core.contract import STATUS_BY_LABEL
from hybridgen.runtime.scenarios.common import pose_error

from conftest import record_error
from reference import PANDA_READY, rel_err

ROOT = Path(__file__).resolve().parents[1]
STATES = 16


@pytest.fixture(scope="module")
def push():
    return (load_task(ROOT / "tasks" / "panda_push.toml"),
            load(ROOT / "generated" / "panda_push"))


def _inputs(module, rng: np.random.Generator, first: bool = False) -> dict:
    """A state about the Panda's ready pose, a desired pose within 2 cm and 0.1 rad of the
    measured one, random desired twist and acceleration, the scenario's gains, a pushing u_f,
    and the previous sample's S2 Phi_22^r, u_f and measured force (zeros for ``first``)."""
    q = PANDA_READY + 0.3 * rng.standard_normal(7)
    oMf = module["dynamics"](q=q, q_dot=np.zeros(7))["oMf"]
    axis = rng.standard_normal(3)
    R_d = pin.exp3(0.1 * axis / np.linalg.norm(axis)) @ oMf[:3, :3]
    prev = np.zeros((6, 1)) if first else 0.1 * rng.standard_normal((6, 1))
    return {"q": q, "q_dot": 0.3 * rng.standard_normal(7), "v_e": np.zeros(6),
            "p_d": oMf[:3, 3] + 0.02 * rng.uniform(-1, 1, 3), "R_d": R_d,
            "v_d": 0.1 * rng.standard_normal(6), "a_d": rng.standard_normal(6),
            "K_P_pose": np.full(6, 400.0), "K_V_pose": np.full(6, 40.0),
            "u_f": rng.uniform(5.0, 20.0, 1), "S2_Phi_22_prev": prev,
            "u_f_prev": rng.uniform(5.0, 20.0, 1), "alpha_meas": rng.uniform(5.0, 20.0, 1),
            "tau_0": 0.1 * rng.standard_normal(7)}


def _call(fn, values):
    try:
        out = fn(**values)
    except (StatusError, InputError) as err:
        return fn.last_status, dict(err.kept)
    return fn.last_status, out


def _separate(module, x: dict):
    """The push tick as separate calls and numpy (push_scenario's controller before the
    fused tick): the status the first refusal, else the largest code."""
    status, c = _call(module["contact"], {k: x[k] for k in ("q", "q_dot", "v_e")})
    if status < 0:
        return status, {}
    S1, T2 = c["T"], c["N"].reshape(6, -1)
    oMf = module["dynamics"](q=x["q"], q_dot=x["q_dot"])["oMf"]
    e = pose_error(x["p_d"], x["R_d"], oMf)
    a_cmd = x["a_d"] + x["K_V_pose"] * (x["v_d"] - c["theta"]) + x["K_P_pose"] * e
    feedforward = x["S2_Phi_22_prev"] @ (x["u_f_prev"] - x["alpha_meas"])
    u_m = np.linalg.lstsq(S1, a_cmd - feedforward, rcond=None)[0]
    s_u, out = _call(module["unknown_env_control"],
                     {"q": x["q"], "q_dot": x["q_dot"], "S1": S1, "T2": T2, "u_m": u_m,
                      "u_f": x["u_f"], "tau_0": x["tau_0"]})
    if s_u < 0:
        return s_u, out
    S2 = out["S2"].reshape(6, -1)
    return max(status, s_u), {
        **out, "S1": S1, "T2": T2, "theta": c["theta"], "e": e, "a_cmd": a_cmd, "u_m": u_m,
        "feedforward": feedforward, "S2_Phi_22": S2 @ np.reshape(out["Phi_22_r"], (1, 1))}


def test_tick_004_equals_the_separate_calls(push):
    """Every output of tick_004 against the separate assembly (pivot_ratio: the fused one
    also holds S1^T S1's and contact's pivots, so only its status is compared), 1e-12
    relative, same statuses; the first sample (zero state) has no feed-forward."""
    _, module = push
    tick = module["tick_004"]
    rng = np.random.default_rng(4)
    worst, statuses = 0.0, []
    for k in range(STATES):
        x = _inputs(module, rng, first=k == 0)
        status, ref = _separate(module, x)
        fused_status, out = _call(tick, x)
        assert fused_status == status >= 0, (k, fused_status, status)
        statuses.append(status)
        assert set(out) == {p.name for p in tick.outputs}
        for key, value in out.items():
            if key in ("pivot_ratio", "rotation"):
                continue
            worst = max(worst, rel_err(np.reshape(value, -1), np.reshape(ref[key], -1)))
        if k == 0:
            assert not out["feedforward"].any()
    record_error("panda_push", "tick_004 against the separate calls", worst, STATES)
    assert worst < 1e-12, worst
    assert statuses.count(0) >= STATES // 4, statuses


def test_tick_004_refuses_what_its_stages_refuse(push):
    """A refusal of contact or unknown_env_control is the fused tick's, with tau_safe kept;
    the tick's own checks refuse a desired orientation that is no rotation, negative gains
    (INVALID_INPUT) and a rotation error near pi (SINGULAR)."""
    _, module = push
    tick = module["tick_004"]
    rng = np.random.default_rng(5)
    base = _inputs(module, rng)
    for what, change in [("NaN q_dot (contact)", {"q_dot": np.full(7, np.nan)}),
                         ("J M^-1 J^T singular at q = 0 (unknown_env_control)",
                          {"q": np.zeros(7)}),
                         ("NaN tau_0 (unknown_env_control)", {"tau_0": np.full(7, np.nan)})]:
        x = {**base, **change}
        status, ref = _separate(module, x)
        fused_status, out = _call(tick, x)
        assert status < 0 and fused_status == status, (what, fused_status, status)
        if "tau_safe" in ref:
            assert rel_err(out["tau_safe"], ref["tau_safe"]) < 1e-12, what
    oMf = module["dynamics"](q=base["q"], q_dot=np.zeros(7))["oMf"]
    flip = pin.exp3(np.array([0.0, 0.0, np.pi - 1e-9])) @ oMf[:3, :3]
    for what, change, label in [("R_d not a rotation", {"R_d": 2.0 * np.eye(3)}, "INVALID_INPUT"),
                                ("negative K_P_pose", {"K_P_pose": -np.ones(6)}, "INVALID_INPUT"),
                                ("rotation error at pi", {"R_d": flip}, "SINGULAR")]:
        fused_status, out = _call(tick, {**base, **change})
        assert fused_status == STATUS_BY_LABEL[label].code, (what, fused_status)
        assert set(out) == {"tau_safe"}, what


def test_tick_004_has_fewer_operations_than_the_separate_calls(push):
    """sx_operation_count of tick_004 below contact's and unknown_env_control's together
    (and dynamics', whose oMf the separate tick needed for the pose error)."""
    task, _ = push
    fused = sx_operation_count(DERIVATIONS["tick_004"].build(task).fn)
    separate = sum(sx_operation_count(DERIVATIONS[f].build(task).fn)
                   for f in ("contact", "unknown_env_control"))
    assert fused < separate, (fused, separate)
