"""Paper 004's fused tick (derive/schemes/tick_004.py) on the generated C: ``tick_004`` equals
the push tick as runtime/scenarios/contact.py assembled it before (``contact``, ``dynamics``'
oMf, the pose PD and the least-squares u_m in numpy with the previous sample's
Phi^r (T2 u_f - f_meas) from ``contact.contact_acceleration``, ``unknown_env_control``) to 1e-12
relative on 16 seeded states, with the same statuses; the refusals of its stages and of its own
checks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from hybridgen.derive.codegen import sx_operation_count
from hybridgen.derive.schemes import DERIVATIONS
from hybridgen.derive.task import load_task
from hybridgen.runtime import InputError, load
from hybridgen.runtime.core.contract import STATUS_BY_LABEL
from hybridgen.runtime.scenarios.common import pose_error
from hybridgen.runtime.scenarios.contact import contact_acceleration

from conftest import record_error, status_call
from reference import PANDA_READY, rel_err

ROOT = Path(__file__).resolve().parents[1]
STATES = 16


@pytest.fixture(scope="module")
def push():
    return (load_task(ROOT / "tasks" / "panda_push.toml"),
            load(ROOT / "generated" / "panda_push"))


@pytest.fixture(scope="module")
def tick(push):
    """panda_push's generated tick_004."""
    return push[1]["tick_004"]


def _previous(module, rng: np.random.Generator) -> dict:
    """The previous sample's explicit state: unknown_env_control's Phi_r at another state near
    the ready pose, its Phi^r T2 u_f (T2 from ``contact`` there, a pushing u_f), with the
    u_f, T2 kept for the reference's ``contact_acceleration``, and a measured wrench, the
    robot's on the environment: a pushing normal force plus a tangential friction and a
    couple."""
    q = PANDA_READY + 0.3 * rng.standard_normal(7)
    q_dot = 0.3 * rng.standard_normal(7)
    c = module["contact"](q=q, q_dot=q_dot, v_e=np.zeros(6))
    S1, T2 = c["T"], c["N"].reshape(6, -1)
    u_f = rng.uniform(5.0, 20.0, 1)
    out = module["unknown_env_control"](q=q, q_dot=q_dot, S1=S1, T2=T2, u_m=np.zeros(5),
                                        u_f=u_f, tau_0=np.zeros(7))
    Phi_r = out["Phi_r"].reshape(6, 6)
    f_meas = T2 @ rng.uniform(5.0, 20.0, 1) + np.concatenate(
        [3.0 * rng.standard_normal(3), 0.3 * rng.standard_normal(3)])
    return {"Phi_r_prev": Phi_r, "Phi_r_T2_u_f_prev": Phi_r @ T2 @ u_f, "f_meas": f_meas,
            "_T2": T2, "_u_f": u_f}


def _inputs(module, rng: np.random.Generator, first: bool = False) -> dict:
    """A state about the Panda's ready pose, a desired pose within 2 cm and 0.1 rad of the
    measured one, random desired twist and acceleration, the scenario's gains, a pushing u_f,
    and the previous sample's Phi^r, Phi^r T2 u_f and measured wrench (``_previous``; zeros
    for ``first``). Keys with a leading _ are the reference's, not the tick's."""
    q = PANDA_READY + 0.3 * rng.standard_normal(7)
    oMf = module["dynamics"](q=q, q_dot=np.zeros(7))["oMf"]
    axis = rng.standard_normal(3)
    R_d = pin.exp3(0.1 * axis / np.linalg.norm(axis)) @ oMf[:3, :3]
    prev = ({"Phi_r_prev": np.zeros((6, 6)), "Phi_r_T2_u_f_prev": np.zeros(6),
             "f_meas": np.zeros(6), "_T2": np.zeros((6, 1)), "_u_f": np.zeros(1)} if first
            else _previous(module, rng))
    return {"q": q, "q_dot": 0.3 * rng.standard_normal(7), "v_e": np.zeros(6),
            "p_d": oMf[:3, 3] + 0.02 * rng.uniform(-1, 1, 3), "R_d": R_d,
            "v_d": 0.1 * rng.standard_normal(6), "a_d": rng.standard_normal(6),
            "K_P_pose": np.full(6, 400.0), "K_V_pose": np.full(6, 40.0),
            "u_f": rng.uniform(5.0, 20.0, 1), **prev, "tau_0": 0.1 * rng.standard_normal(7)}


def _tick_inputs(x: dict) -> dict:
    return {k: v for k, v in x.items() if not k.startswith("_")}


def _separate(module, x: dict):
    """The push tick as separate calls and numpy (push_scenario's controller before the
    fused tick): the status the first refusal, else the largest code."""
    status, c = status_call(module["contact"], {k: x[k] for k in ("q", "q_dot", "v_e")})
    if status < 0:
        return status, {}
    S1, T2 = c["T"], c["N"].reshape(6, -1)
    oMf = module["dynamics"](q=x["q"], q_dot=x["q_dot"])["oMf"]
    e = pose_error(x["p_d"], x["R_d"], oMf)
    a_cmd = x["a_d"] + x["K_V_pose"] * (x["v_d"] - c["theta"]) + x["K_P_pose"] * e
    feedforward = contact_acceleration({"Phi_r": x["Phi_r_prev"]}, x["_T2"], x["_u_f"],
                                       x["f_meas"])
    u_m = np.linalg.lstsq(S1, a_cmd - feedforward, rcond=None)[0]
    s_u, out = status_call(module["unknown_env_control"],
                           {"q": x["q"], "q_dot": x["q_dot"], "S1": S1, "T2": T2, "u_m": u_m,
                            "u_f": x["u_f"], "tau_0": x["tau_0"]})
    if s_u < 0:
        return s_u, out
    return max(status, s_u), {
        **out, "S1": S1, "T2": T2, "theta": c["theta"], "e": e, "a_cmd": a_cmd, "u_m": u_m,
        "feedforward": feedforward,
        "Phi_r_T2_u_f": contact_acceleration(out, T2, x["u_f"], np.zeros(6))
        + _clip_share(module, x, out, T2)}


def _clip_share(module, x: dict, out: dict, T2: np.ndarray) -> np.ndarray:
    """S2 T2^T J M^-1 (tau - tau_unsaturated): what the wrapper's clip changes in Phi^r T2 u_f
    (the wrench along T2 the robot applies; zero on an unclipped tick), numpy from dynamics'
    M and J."""
    d = module["dynamics"](q=x["q"], q_dot=x["q_dot"])
    J, M = np.reshape(d["J"], (6, -1)), np.reshape(d["M"], (7, 7))
    S2 = np.reshape(out["S2"], (6, -1))
    return S2 @ T2.T @ J @ np.linalg.solve(M, out["tau"] - out["tau_unsaturated"])


def _law_and_clip_share(module, x: dict, out: dict) -> tuple[np.ndarray, np.ndarray]:
    """(Phi^r T2 u_f, S2 T2^T J M^-1 (tau - tau_unsaturated)) at tick_004's outputs T2 and
    Phi_r (6, 6x6): the state the law alone writes (6) and what the clip adds to it (6,
    ``_clip_share``)."""
    T2 = np.reshape(out["T2"], (6, -1))
    return np.reshape(out["Phi_r"], (6, 6)) @ T2 @ x["u_f"], _clip_share(module, x, out, T2)


def test_tick_004_equals_the_separate_calls(push, tick):
    """Every output of tick_004 against the separate assembly (pivot_ratio: the fused one
    also holds S1^T S1's and contact's pivots, so only its status is compared), 1e-12
    relative, same statuses; the first sample (zero state) has no feed-forward."""
    _, module = push
    rng = np.random.default_rng(4)
    worst, statuses = 0.0, []
    for k in range(STATES):
        x = _inputs(module, rng, first=k == 0)
        status, ref = _separate(module, x)
        fused_status, out = status_call(tick, _tick_inputs(x))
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


def test_tick_004_state_follows_the_applied_torque(push, tick):
    """On a clipped tick (gains 100 times the scenario's: SATURATED) the state Phi_r_T2_u_f is
    Phi^r T2 u_f plus S2 T2^T J M^-1 (tau - tau_unsaturated), the wrench along T2 the robot
    applies, not the law's u_f (the former C returned Phi^r T2 u_f whatever the clip, and
    the next tick's feed-forward predicted a plate acceleration no torque produced); on an
    unclipped tick it is Phi^r T2 u_f bit for bit in the relation of the separate calls."""
    _, module = push
    rng = np.random.default_rng(8)
    seen = 0
    for _ in range(6):
        x = _inputs(module, rng)
        x.update(K_P_pose=np.full(6, 4e4), K_V_pose=np.full(6, 4e3))
        status, out = status_call(tick, _tick_inputs(x))
        if status != STATUS_BY_LABEL["SATURATED"].code:
            continue
        seen += 1
        law, share = _law_and_clip_share(module, x, out)
        assert np.abs(share).max() > 1e-3 * np.abs(law).max()  # the clip matters
        assert rel_err(out["Phi_r_T2_u_f"], law + share) < 1e-10
    assert seen >= 3, seen


def test_tick_004_state_follows_a_rate_limited_command_without_gravity(push, tmp_path):
    """The kernel's copy of the wrapper's clip with libfranka's conventions (gravity_in_torque
    = false: the limits bound tau + g; torque_rate_limit 1000 N m/s around tau_prev): the
    state's share is S2 T2^T J M^-1 (tau - tau_unsaturated) there too, and zero where the rate
    window and the limits leave the command alone (tau_prev = the law, dt = 0.1 s)."""
    from hybridgen.derive.codegen import generate

    _, module = push
    text = (ROOT / "tasks" / "panda_push.toml").read_text().replace(
        'name = "panda_push"', 'name = "panda_push_franka"').replace(
        'frame = "panda_hand_tcp"\n', 'frame = "panda_hand_tcp"\ngravity_in_torque = false\n'
        "torque_rate_limit = 1000.0\n", 1).replace(
        '"special_basis", "tick_004"]', '"tick_004"]')
    path = tmp_path / "panda_push_franka.toml"
    path.write_text(text)
    tick = load(generate(load_task(path), tmp_path / "panda_push_franka"))["tick_004"]
    rng = np.random.default_rng(9)
    clipped = free = 0
    for _ in range(8):
        x = _inputs(module, rng)
        law = tick(**_tick_inputs(x), tau_prev=np.zeros(7), dt=np.array([0.1]))
        for tau_prev, dt in ((np.zeros(7), 1e-3), (law["tau_unsaturated"], 0.1)):
            status, out = status_call(tick, {**_tick_inputs(x), "tau_prev": tau_prev,
                                             "dt": np.array([dt])})
            if status < 0:
                continue
            base, share = _law_and_clip_share(module, x, out)
            assert rel_err(out["Phi_r_T2_u_f"], base + share) < 1e-10
            if np.array_equal(out["tau"], out["tau_unsaturated"]):
                free += 1
                assert rel_err(out["Phi_r_T2_u_f"], base) < 1e-14  # no share: rounding only
            else:
                clipped += 1
    assert clipped >= 4 and free >= 1, (clipped, free)


def test_tick_004_with_a_normal_force_sensor_is_the_alpha_form(push, tick):
    """f_meas = T2 alpha (a sensor of the normal force only): the feed-forward is the previous
    sample's S2 a2 with a2 = Phi22^r (u_f - alpha) by (15) (Phi^r T2 = S2 Phi22^r), 1e-12
    relative on 8 seeded states."""
    _, module = push
    rng = np.random.default_rng(6)
    worst = 0.0
    for _ in range(8):
        x = _inputs(module, rng)
        alpha = rng.uniform(5.0, 20.0, 1)
        T2, u_f = x["_T2"], x["_u_f"]
        # the previous sample's S2, Phi22^r: unknown_env_control at the Phi_r_prev state
        s2 = x["Phi_r_prev"] @ T2 @ np.linalg.inv(T2.T @ x["Phi_r_prev"] @ T2)
        phi_22 = T2.T @ x["Phi_r_prev"] @ T2
        out = tick(**_tick_inputs({**x, "f_meas": T2 @ alpha}))
        worst = max(worst, rel_err(out["feedforward"], s2 @ phi_22 @ (u_f - alpha)))
    record_error("panda_push", "tick_004, f_meas = T2 alpha, against the alpha form", worst, 8)
    assert worst < 1e-12, worst


def test_tick_004_refuses_what_its_stages_refuse(push, tick):
    """A refusal of contact or unknown_env_control is the fused tick's, with tau_safe kept;
    the tick's own checks refuse a desired orientation that is no rotation, negative gains
    (INVALID_INPUT) and a rotation error near pi (SINGULAR)."""
    _, module = push
    rng = np.random.default_rng(5)
    base = _inputs(module, rng)
    for what, change in [("NaN q_dot (contact)", {"q_dot": np.full(7, np.nan)}),
                         ("J M^-1 J^T singular at q = 0 (unknown_env_control)",
                          {"q": np.zeros(7)}),
                         ("NaN tau_0 (unknown_env_control)", {"tau_0": np.full(7, np.nan)})]:
        x = {**base, **change}
        status, ref = _separate(module, x)
        fused_status, out = status_call(tick, _tick_inputs(x))
        assert status < 0 and fused_status == status, (what, fused_status, status)
        if "tau_safe" in ref:
            assert rel_err(out["tau_safe"], ref["tau_safe"]) < 1e-12, what
    oMf = module["dynamics"](q=base["q"], q_dot=np.zeros(7))["oMf"]
    flip = pin.exp3(np.array([0.0, 0.0, np.pi - 1e-9])) @ oMf[:3, :3]
    for what, change, label in [("R_d not a rotation", {"R_d": 2.0 * np.eye(3)}, "INVALID_INPUT"),
                                ("negative K_P_pose", {"K_P_pose": -np.ones(6)}, "INVALID_INPUT"),
                                ("rotation error at pi", {"R_d": flip}, "SINGULAR")]:
        fused_status, out = status_call(tick, _tick_inputs({**base, **change}))
        assert fused_status == STATUS_BY_LABEL[label].code, (what, fused_status)
        assert set(out) == {"tau_safe"}, what


def test_a_failed_condition_is_named_alone(push, tick):
    """tick_004 has two condition outputs (orthogonality: S1^T T2 = 0, rotation: R_d is one);
    an R_d that is no rotation is refused naming rotation and its value, not both (the error
    listed every condition output of the function, so it did not say which failed), on both
    call paths and in a batch."""
    _, module = push
    x = _tick_inputs({**_inputs(module, np.random.default_rng(5)), "R_d": 2.0 * np.eye(3)})
    message = (r"tick_004: a precondition on the inputs does not hold \(the condition output "
               r"rotation = -?\d[\d.e+-]* is not > 0; see its doc")
    for call in (tick, tick._call):
        with pytest.raises(InputError, match=message) as err:
            call(**x)
        assert "orthogonality" not in str(err.value)
    with pytest.raises(InputError, match=r"batch element 1\): status -6 \(INVALID_INPUT\): a "
                       r"precondition .* condition output rotation = "):
        tick.batch(**{k: np.stack([np.asarray(v), np.asarray(v)]) if k != "R_d" else
                      np.stack([np.eye(3), 2.0 * np.eye(3)]) for k, v in x.items()})


def test_tick_004_has_fewer_operations_than_the_separate_calls(push):
    """sx_operation_count of tick_004 below contact's and unknown_env_control's together
    (and dynamics', whose oMf the separate tick needed for the pose error)."""
    task, _ = push
    fused = sx_operation_count(DERIVATIONS["tick_004"].build(task).fn)
    separate = sum(sx_operation_count(DERIVATIONS[f].build(task).fn)
                   for f in ("contact", "unknown_env_control"))
    assert fused < separate, (fused, separate)
