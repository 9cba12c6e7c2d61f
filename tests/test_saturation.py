"""Torque commands (docs/safety.md): the scale-aware singularity guard on the issue's cases,
effort and rate saturation (SATURATED, ``tau_unsaturated``) and the safe torque ``tau_safe``
= g(q) - D q_dot that a refusal keeps, on the committed tasks and on a task generated here with
[robot] effort_limits, damping and torque_rate_limit."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from hybridgen.derive.robot import DEFAULT_DAMPING_RATE, effort_limits, joint_damping
from hybridgen.derive.task import TaskError, load_task
from hybridgen.runtime import InputError, StatusError, load
from hybridgen.runtime.core.contract import STATUS_BY_LABEL

from reference import random_contact

ROOT = Path(__file__).resolve().parents[1]
CODE = {s.label: s.code for s in STATUS_BY_LABEL.values()}
UR5_WRIST = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])  # wrist and elbow singular
RATE = 1000.0  # N m/s, libfranka's torque-rate limit
OVERRIDE = 40.0  # N m, shoulder_pan_joint's effort limit in the generated task (URDF: 150)
DAMPING = 3.0  # N m s/rad, every joint of the generated task


def _edge_inputs(q, q_dot, r, seed=0, **extra):
    N, T = random_contact(np.random.default_rng(seed), r)
    return {"q": np.asarray(q, float), "q_dot": np.asarray(q_dot, float), "N": N, "T": T,
            "T_dot_beta": np.zeros(6), "Phi_e": np.zeros((6, 6)), "b_e": np.zeros(6),
            "A": np.eye(6), "B": np.eye(6), "theta_dot_prime_u": np.ones(6),
            "f_c_u": np.ones(6), "tau_0": np.zeros(6), **extra}


def _gravity(robot, q):
    return pin.computeGeneralizedGravity(robot.model, robot.model.createData(), q)


@pytest.fixture(scope="module")
def limited(tmp_path_factory):
    """ur5_edge with effort_limits (shoulder_pan_joint 40 N m), damping 3 N m s/rad and
    torque_rate_limit 1000 N m/s, generated into a temporary folder."""
    from hybridgen.derive.codegen import generate

    folder = tmp_path_factory.mktemp("limited")
    text = (ROOT / "tasks" / "ur5_edge.toml").read_text().replace('name = "ur5_edge"',
                                                                    'name = "ur5_limited"')
    text = text.replace('frame = "tool0"\n', 'frame = "tool0"\n'
                        f"effort_limits = {{ shoulder_pan_joint = {OVERRIDE} }}\n"
                        f"damping = {DAMPING}\ntorque_rate_limit = {RATE}\n", 1)
    path = folder / "ur5_limited.toml"
    path.write_text(text)
    task = load_task(path)
    generate(task, folder / "ur5_limited")
    return task, load(folder / "ur5_limited")


# --- the near-singular states ------------------------------------------------------


@pytest.mark.parametrize("task", ["ur5_edge", "ur5_cone_groove"])
def test_ur5_wrist_singularity_is_refused_with_the_safe_torque(task):
    """UR5 decoupled_control at (0, -pi/2, 0, -pi/2, 0, 0) + 1e-9 rad: the former diagonal-
    relative ratio gave 0.10 (and |tau| = 1.2e9 N m at status 0); the scale-aware ratio is
    3.3e-21 < 1e-12: SINGULAR, every output zero but tau_safe = g(q) (q_dot = 0)."""
    module = load(ROOT / "generated" / task)
    t = load_task(ROOT / "tasks" / f"{task}.toml")
    q = UR5_WRIST + 1e-9
    with pytest.raises(StatusError) as err:
        module["decoupled_control"](**_edge_inputs(q, np.zeros(6), t.contact.rank))
    assert err.value.status == CODE["SINGULAR"]
    assert np.allclose(err.value.kept["tau_safe"], _gravity(t.robot, q), rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("task", ["panda_rod", "panda_plane"])
def test_panda_at_zero_is_refused(task):
    """Panda at q = 1e-12 (elbow and wrist stretched): ratio 2.2e-24 (formerly 0.20, |tau|
    1.2e9 N m at status 0) -> SINGULAR, tau_safe filled."""
    module = load(ROOT / "generated" / task)
    t = load_task(ROOT / "tasks" / f"{task}.toml")
    q = np.full(7, 1e-12)
    with pytest.raises(StatusError) as err:
        module["decoupled_control"](**_edge_inputs(q, np.zeros(7), t.contact.rank,
                                                   tau_0=np.zeros(7)))
    assert err.value.status == CODE["SINGULAR"]
    assert np.allclose(err.value.kept["tau_safe"], _gravity(t.robot, q), rtol=1e-12, atol=1e-9)


def test_hand_with_straight_fingers_is_refused():
    """hand_control with every finger straight (q = 0: the hand Jacobian has rank 6 of 9; the
    former ratio gave 0.143 and |tau| = 5e28): SINGULAR."""
    fn = load(ROOT / "generated" / "hand_pen")["hand_control"]
    values = {}
    for p in fn.inputs:
        values[p.name] = (np.full(p.shape, 0.5) if p.positive else
                          np.full(p.shape, 1e-3) if p.bounds is not None else np.zeros(p.shape))
    with pytest.raises(StatusError) as err:
        fn(**values)
    assert err.value.status == CODE["SINGULAR"]
    assert np.isfinite(err.value.kept["tau_safe"]).all()


def test_near_the_wrist_singularity_is_degraded_then_refused():
    """Approaching the UR5's wrist singularity along q5 (the same inputs otherwise): OK (or
    SATURATED) far from it; below NEAR_SINGULAR_THRESHOLD NEAR_SINGULAR only while the law stays
    within the effort limits, SINGULAR as soon as the wrapper would clip it (q5 = 1e-4, ratio
    1.9e-9, law 1.4e3 N m against 28: SATURATED before, docs/safety.md), and SINGULAR at 1e-9
    rad; |tau| never exceeds the effort limits at a status >= 0."""
    module = load(ROOT / "generated" / "ur5_edge")
    fn = module["decoupled_control"]
    limits = np.array(fn.spec["outputs"][0]["limits"], dtype=float)
    q0 = np.array([0.3, -1.0, 1.2, 0.4, 0.0, 0.7])
    seen = []
    for q5 in (0.5, 1e-2, 1e-3, 1e-4, 1e-5, 1e-9):
        q = q0.copy()
        q[4] = q5
        try:
            out = fn(**_edge_inputs(q, np.zeros(6), 2))
        except StatusError as err:
            seen.append(err.status)
            continue
        seen.append(fn.last_status)
        assert (np.abs(out["tau"]) <= limits).all()
        if out["pivot_ratio"].item() < 1e-6:
            assert fn.last_status == CODE["NEAR_SINGULAR"]
            assert np.array_equal(out["tau"], out["tau_unsaturated"])
    assert seen[0] in (CODE["OK"], CODE["SATURATED"]) and seen[-1] == CODE["SINGULAR"]
    assert seen[3] == CODE["SINGULAR"], seen


# --- saturation ------------------------------------------------------------------------------


def test_effort_limits_come_from_the_urdf_or_the_task(limited):
    """ur5_edge: the URDF's 150, 150, 150, 28, 28, 28 N m; the generated task overrides the
    first; both in the manifest's tau port and the header's doc block."""
    task, module = limited
    base = load_task(ROOT / "tasks" / "ur5_edge.toml")
    assert effort_limits(base) == (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)
    assert effort_limits(task) == (OVERRIDE, 150.0, 150.0, 28.0, 28.0, 28.0)
    tau = module["decoupled_control"].spec["outputs"][0]
    assert tau["name"] == "tau" and tau["limits"] == list(effort_limits(task))
    assert tau["rate_limit"] == RATE and "saturate" in tau["checks"]
    header = (module.folder / "ur5_limited.h").read_text()
    assert f"effort limits: {OVERRIDE}, 150.0, 150.0, 28.0, 28.0, 28.0; rate limit {RATE}" \
        in header


def test_rate_limit_bounds_the_step_from_tau_prev(limited):
    """With torque_rate_limit r, tau stays within tau_prev +- r dt (then the effort limits):
    from tau_prev = 0 at dt = 1 ms every entry is within 1 N m, status SATURATED, the law
    unchanged in tau_unsaturated; with dt = 0.1 s (the top of the contract's DT_RANGE) the
    window is 100 N m wide and only the effort limits act; dt = 0 and dt = 10 s are refused."""
    task, module = limited
    fn = module["decoupled_control"]
    q = np.array([0.3, -1.0, 1.2, 0.4, 0.9, 0.7])
    values = _edge_inputs(q, np.zeros(6), 2, tau_prev=np.zeros(6), dt=np.array([1e-3]))
    out = fn(**values)
    law = out["tau_unsaturated"]
    assert np.abs(law).max() > 1.0  # gravity alone asks for tens of N m
    assert fn.last_status == CODE["SATURATED"]
    assert np.array_equal(out["tau"], np.clip(law, -RATE * 1e-3, RATE * 1e-3))
    free = fn(**{**values, "dt": np.array([0.1])})
    limits = np.array(effort_limits(task))
    assert np.abs(law).max() < RATE * 0.1
    assert np.array_equal(free["tau"], np.clip(law, -limits, limits))
    # tau_prev beyond an effort limit: the effort limit wins over the rate window
    high = fn(**{**values, "tau_prev": np.full(6, 500.0)})
    assert (np.abs(high["tau"]) <= limits).all()
    for dt in (0.0, 10.0):
        with pytest.raises(InputError, match=r"input 'dt' must be within \[1e-06, 0.1\]"):
            fn(**{**values, "dt": np.array([dt])})


def test_a_refusal_rate_limits_tau_safe(limited):
    """With torque_rate_limit r the safe torque a refusal hands over respects the rate limit
    too: tau_safe within tau_prev +- r dt, then the effort limits. Near the wrist singularity
    (q5 = 2e-3 rad, ratio 7.6e-7, law 37 N m within the effort limits: NEAR_SINGULAR at dt =
    0.1 s) a fast change (tau_prev 5 N m off the law, dt = 1 ms) is rate-clipped, hence
    refused; the former C then handed over g(q) - D q_dot unclipped, a 39 N m step in one
    tick. A refusal without a valid tau_prev (NaN) keeps the effort clip only."""
    task, module = limited
    fn = module["decoupled_control"]
    limits = np.array(effort_limits(task))
    q = np.array([0.3, -1.0, 1.2, 0.4, 2e-3, 0.7])
    values = _edge_inputs(q, np.zeros(6), 2, tau_prev=np.zeros(6), dt=np.array([0.1]),
                          A=0.1 * np.eye(6), B=0.1 * np.eye(6))
    law = fn(**values)["tau_unsaturated"]
    assert fn.last_status == CODE["NEAR_SINGULAR"] and (np.abs(law) <= limits).all()
    tau_prev = law + 5.0
    with pytest.raises(StatusError) as err:
        fn(**{**values, "tau_prev": tau_prev, "dt": np.array([1e-3])})
    assert err.value.status == CODE["SINGULAR"]
    gravity = np.clip(_gravity(task.robot, q), -limits, limits)
    assert np.abs(gravity - tau_prev).max() > 30.0  # what the former C handed over
    expected = np.clip(np.clip(gravity, tau_prev - RATE * 1e-3, tau_prev + RATE * 1e-3),
                       -limits, limits)
    assert np.allclose(err.value.kept["tau_safe"], expected, rtol=0, atol=1e-12)
    # an accepted call's tau_safe is the same clip (the one a caller would switch to)
    accepted = fn(**{**values, "tau_prev": law, "dt": np.array([1e-3])})
    assert np.allclose(accepted["tau_safe"], np.clip(np.clip(
        gravity, law - RATE * 1e-3, law + RATE * 1e-3), -limits, limits), rtol=0, atol=1e-12)
    bad = tau_prev.copy()
    bad[0] = np.nan
    with pytest.raises(InputError) as err:
        fn(**{**values, "tau_prev": bad})
    assert np.allclose(err.value.kept["tau_safe"], gravity, rtol=1e-12, atol=1e-10)


def test_inverse_dynamics_is_not_saturated():
    """inverse_dynamics' tau is a model quantity (M q_ddot + h), not a command: no saturate
    check, no tau_safe."""
    spec = json.loads((ROOT / "generated/ur5/manifest.json").read_text())
    outputs = spec["functions"]["inverse_dynamics"]["outputs"]
    assert [p["name"] for p in outputs] == ["tau"] and outputs[0]["checks"] == []


# --- the safe torque -------------------------------------------------------------------------


def test_tau_safe_is_gravity_minus_damping(limited):
    """tau_safe = g(q) - D q_dot against Pinocchio's generalized gravity, D from the task (3 N m
    s/rad) and, for a task without one, DEFAULT_DAMPING_RATE M_ii(neutral); clipped to the
    effort limits."""
    task, module = limited
    rng = np.random.default_rng(3)
    fn = module["decoupled_control"]
    limits = np.array(effort_limits(task))
    for _ in range(20):
        q, q_dot = rng.uniform(-2, 2, 6), rng.uniform(-1, 1, 6)
        values = _edge_inputs(q, q_dot, 2, tau_prev=np.zeros(6), dt=np.array([1e-3]))
        try:
            safe = fn(**values)["tau_safe"]
        except StatusError as err:
            safe = err.kept["tau_safe"]
        expected = np.clip(_gravity(task.robot, q) - DAMPING * q_dot, -limits, limits)
        assert np.allclose(safe, np.clip(expected, -RATE * 1e-3, RATE * 1e-3), rtol=1e-12,
                           atol=1e-10)  # the rate window around tau_prev = 0
        values["tau_prev"] = expected  # centred on the safe torque: the window does not act
        try:
            safe = fn(**values)["tau_safe"]
        except StatusError as err:
            safe = err.kept["tau_safe"]
        assert np.allclose(safe, expected, rtol=1e-12, atol=1e-10)
    base = load_task(ROOT / "tasks" / "ur5_edge.toml")
    M = pin.crba(base.robot.model, base.robot.model.createData(), pin.neutral(base.robot.model))
    assert np.allclose(joint_damping(base), DEFAULT_DAMPING_RATE * np.diag(M))
    assert joint_damping(task) == (DAMPING,) * 6


def test_a_refusal_keeps_tau_safe_where_q_and_q_dot_are_valid(limited):
    """A NaN in N, an asymmetric A: refused, every output zero but tau_safe = g(q) - D q_dot
    (tau_prev there: the rate window does not act); a NaN in q or q_dot: tau_safe zero (no
    valid state to compensate), moved towards tau_prev by at most r dt."""
    task, module = limited
    fn = module["decoupled_control"]
    q, q_dot = np.array([0.3, -1.0, 1.2, 0.4, 0.9, 0.7]), np.full(6, 0.1)
    expected = np.clip(_gravity(task.robot, q) - DAMPING * q_dot, -40.0, 150.0)
    values = _edge_inputs(q, q_dot, 2, tau_prev=expected, dt=np.array([1e-3]))
    bad_n = values["N"].copy()
    bad_n[0, 0] = np.nan
    asymmetric = np.eye(6)
    asymmetric[0, 1] = 0.5
    for change in ({"N": bad_n}, {"A": asymmetric}):
        with pytest.raises(InputError) as err:
            fn(**{**values, **change})
        assert np.allclose(err.value.kept["tau_safe"], expected, rtol=1e-12, atol=1e-10)
        out = fn._out.copy()  # the C's output struct as the refusal left it
        safe = next(p for p in fn.outputs if p.name == "tau_safe")
        out[safe.offset : safe.offset + safe.size] = 0
        assert not out.any()
    for name in ("q", "q_dot"):
        bad = values[name].copy()
        bad[2] = np.nan
        with pytest.raises(InputError) as err:
            fn(**{**values, name: bad})
        assert np.allclose(err.value.kept["tau_safe"],  # zero, moved by r dt from tau_prev
                           np.clip(0, expected - RATE * 1e-3, expected + RATE * 1e-3),
                           rtol=0, atol=1e-12)


def test_functions_without_a_torque_command_keep_nothing():
    fn = load(ROOT / "generated" / "panda_rod")["force_loop"]
    values = {p.name: np.zeros(p.shape) for p in fn.inputs}
    r = fn.inputs[2].shape[1]
    values.update(dt=np.array([1e-3]), k_p=np.full(r, 0.5), k_i=np.ones(r), Lambda_0o=np.eye(6))
    with pytest.raises(StatusError) as err:
        fn(**values)
    assert err.value.kept == {}


# --- the task file ---------------------------------------------------------------------------


@pytest.mark.parametrize(("line", "message"), [
    ("effort_limits = { elbow = 1.0 }", "no actuated joint 'elbow'"),
    ("effort_limits = { elbow_joint = 0.0 }", "robot.effort_limits.elbow_joint' must be > 0"),
    ("effort_limits = 3.0", "'robot.effort_limits' must be a table"),
    ("damping = -1.0", "'robot.damping' must be >= 0"),
    ("damping = { elbow_joint = true }", "must be a number"),
    ("torque_rate_limit = 0", "'robot.torque_rate_limit' must be > 0"),
    ("torque_rate_limit = inf", "'robot.torque_rate_limit' must be > 0 and finite"),
])
def test_task_refuses_bad_saturation_fields(tmp_path, line, message):
    text = (ROOT / "tasks" / "ur5_edge.toml").read_text()
    path = tmp_path / "t.toml"
    path.write_text(text.replace('frame = "tool0"\n', f'frame = "tool0"\n{line}\n', 1))
    with pytest.raises(TaskError, match=message):
        load_task(path)


def test_task_damping_per_joint(tmp_path):
    text = (ROOT / "tasks" / "ur5_edge.toml").read_text()
    path = tmp_path / "t.toml"
    path.write_text(text.replace('frame = "tool0"\n',
                                 'frame = "tool0"\ndamping = { elbow_joint = 0.5 }\n', 1))
    task = load_task(path)
    default = joint_damping(load_task(ROOT / "tasks" / "ur5_edge.toml"))
    assert joint_damping(task) == default[:2] + (0.5,) + default[3:]


def test_rate_limited_tau_safe_stays_within_the_limits_with_gravity_added(tmp_path):
    """torque_rate_limit with gravity_in_torque = false: the effort limits bound tau_safe + g
    also where tau_prev lies beyond them (the rate band pulled tau_safe out of the box before:
    a scratch Unitree Z1 task of the hold-out pass handed over 942 N m on a 30 N m joint, on
    accepted and refused calls alike). Within the band it is still the rate-limited value."""
    from hybridgen.derive.codegen import generate

    text = (ROOT / "tasks" / "ur5_edge.toml").read_text().replace('name = "ur5_edge"',
                                                                    'name = "ur5_rate_nog"')
    text = text.replace('frame = "tool0"\n', 'frame = "tool0"\n'
                        f"effort_limits = {{ shoulder_pan_joint = {OVERRIDE} }}\n"
                        f"torque_rate_limit = {RATE}\ngravity_in_torque = false\n", 1)
    path = tmp_path / "ur5_rate_nog.toml"
    path.write_text(text)
    task = load_task(path)
    generate(task, tmp_path / "ur5_rate_nog")
    fn = load(tmp_path / "ur5_rate_nog")["decoupled_control"]
    limits = np.array(effort_limits(task))
    q, q_dot = np.array([0.3, -1.0, 1.2, 0.4, 0.9, 0.7]), np.array([0.5, -0.3, 0.2, 0, 0.1, 0])
    g = _gravity(task.robot, q)
    far = np.array([1e3, -1e3, 1e3, -1e3, 1e3, -1e3])  # N m: beyond every limit
    values = _edge_inputs(q, q_dot, 2, tau_prev=far, dt=np.array([1e-3]))
    out = fn(**values)
    assert fn.last_status == CODE["SATURATED"]
    assert np.allclose(out["g"], g, rtol=1e-12, atol=1e-12)
    assert (np.abs(out["tau_safe"] + g) <= limits * (1 + 1e-12)).all(), out["tau_safe"] + g
    assert np.allclose(out["tau_safe"], np.sign(far) * limits - g, rtol=0, atol=1e-9)  # edge
    with pytest.raises(InputError) as err:  # a refusal (A not symmetric): the same clip
        fn(**{**values, "A": np.triu(np.ones((6, 6)))})
    kept = err.value.kept["tau_safe"]
    assert np.allclose(kept, out["tau_safe"], rtol=0, atol=1e-12)
    near = -0.5 * g  # inside the box: tau_prev + g = g / 2
    inside = fn(**{**values, "tau_prev": near})["tau_safe"]
    assert (np.abs(inside - near) <= RATE * 1e-3 * (1 + 1e-12)).all()
