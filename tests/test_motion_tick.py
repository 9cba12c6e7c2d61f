"""``tick_000_pd`` (derive/schemes/motion_tick.py) on the generated C: it equals ``tick_000``
called with thetadot'_u = a_d + K_P e + K_V (v_d - theta) - T_dot_beta formed outside from
this tick's theta and T_dot_beta and the pose error of runtime/scenarios/common.py's
``pose_error`` (Pinocchio kinematics), to 1e-12 relative with the same status; it refuses an
R_d that is no rotation (INVALID_INPUT) and a rotation error within ROTATION_ERROR_MARGIN of pi
(SINGULAR), keeping tau_safe; and in closed loop on the Pinocchio plant (rigid contact) its
pose error follows e'' + K_V e' + K_P e = 0 as the three calls do, to rounding."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from test_closed_loop import _gravity_stiffness

from hybridgen.derive.task import load_task
from hybridgen.runtime import load
from hybridgen.runtime.core.contract import ROTATION_ERROR_MARGIN, STATUS_BY_LABEL
from hybridgen.runtime.scenarios.closed_loop import K_P, K_V, decoupled_loop
from hybridgen.runtime.scenarios.common import pose_error

from conftest import record_error, status_call
from reference import PANDA_READY, random_spd, random_spsd, rel_err

ROOT = Path(__file__).resolve().parents[1]
TASKS = ("panda_rod", "panda_plane")
STATES = 16


def _placement(task, q):
    model, data = task.robot.model, task.robot.model.createData()
    pin.framesForwardKinematics(model, data, q)
    return data.oMf[task.robot.frame_id].homogeneous


def _inputs(task, rng):
    """Valid inputs of tick_000_pd: tick_000's (tests/test_ticks.py) less thetadot'_u, a
    reference pose within 0.1 m and 1.5 rad of the frame's, a random twist and acceleration,
    nonnegative gains."""
    r = task.contact.rank
    q = PANDA_READY + 0.3 * rng.standard_normal(7)
    oMf = _placement(task, q)
    axis = rng.standard_normal(3)
    return {
        "q": q, "q_dot": rng.standard_normal(7), "v_e": 0.1 * rng.standard_normal(6),
        "f_meas": 10.0 * rng.standard_normal(6), "Lambda_0o": random_spd(rng, cond=10.0),
        "alpha_d": rng.uniform(1.0, 10.0, r), "z": 0.1 * rng.standard_normal(r),
        "k_p": rng.uniform(-0.5, 0.5, r), "k_i": rng.uniform(0.0, 10.0, r),
        "dt": np.array([1e-3]), "Phi_e": random_spsd(rng, 3), "b_e": rng.standard_normal(6),
        "A": random_spd(rng, cond=10.0), "B": random_spd(rng, cond=10.0),
        "p_d": oMf[:3, 3] + rng.uniform(-0.1, 0.1, 3),
        "R_d": pin.exp3(rng.uniform(0.0, 1.5) * axis / np.linalg.norm(axis)) @ oMf[:3, :3],
        "v_d": 0.1 * rng.standard_normal(6), "a_d": 0.5 * rng.standard_normal(6),
        "K_P_pose": rng.uniform(0.0, 100.0, 6), "K_V_pose": rng.uniform(0.0, 20.0, 6),
        "tau_0": rng.standard_normal(7)}


def _law_outside(task, module, x):
    """tick_000 with thetadot'_u formed from this tick's theta, T_dot_beta (from ``contact``,
    an independent call) and ``pose_error`` on Pinocchio's placement: (status, outputs, e)."""
    c = module["contact"](q=x["q"], q_dot=x["q_dot"], v_e=x["v_e"])
    e = pose_error(x["p_d"], x["R_d"], _placement(task, x["q"]))
    u = x["a_d"] + x["K_P_pose"] * e + x["K_V_pose"] * (x["v_d"] - c["theta"]) - c["T_dot_beta"]
    rest = {k: v for k, v in x.items() if k not in ("p_d", "R_d", "v_d", "a_d", "K_P_pose",
                                                     "K_V_pose")}
    status, out = status_call(module["tick_000"], {**rest, "theta_dot_prime_u": u})
    return status, {**out, "e": e, "theta_dot_prime_u": u}


@pytest.mark.parametrize("name", TASKS)
def test_tick_000_pd_equals_tick_000_with_the_law_outside(name, tasks, modules):
    """Every output of tick_000_pd against tick_000's (and e, thetadot'_u against the law
    formed outside), 1e-12 relative, the same status, on 16 seeded states."""
    task, module = tasks[name], modules[name]
    tick = module["tick_000_pd"]
    rng = np.random.default_rng(18)
    worst, statuses = 0.0, []
    for _ in range(STATES):
        x = _inputs(task, rng)
        status, ref = _law_outside(task, module, x)
        fused_status, out = status_call(tick, x)
        assert fused_status == status >= 0
        statuses.append(status)
        assert set(out) == set(ref) | {"rotation"}
        for key in ref:
            worst = max(worst, rel_err(out[key], ref[key]))
        assert out["rotation"].item() > 0
    record_error(name, "tick_000_pd vs tick_000 + law outside", worst, STATES)
    assert worst < 1e-12, worst
    assert statuses.count(0) >= STATES // 4


def test_tick_000_pd_refuses_a_wrapped_angle_and_a_non_rotation(tasks, modules):
    """The rotation error's angle swept through pi about one axis (R_d = exp(phi u) R, phi in
    [pi - 0.3, pi + 0.3]: the wrapped angle |phi| mod 2 pi): every accepted call has
    |e_R| <= pi - ROTATION_ERROR_MARGIN and e_R = log(R_d R^T) of Pinocchio, every call with the
    wrapped angle beyond it is SINGULAR; a scaled R_d and a reflection are INVALID_INPUT; each
    refusal keeps tick_000's tau_safe."""
    task, module = tasks["panda_rod"], modules["panda_rod"]
    tick = module["tick_000_pd"]
    x = _inputs(task, np.random.default_rng(3))
    R = _placement(task, x["q"])[:3, :3]
    u = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    _, safe = status_call(module["tick_000"], {**{k: v for k, v in x.items() if k not in (
        "p_d", "R_d", "v_d", "a_d", "K_P_pose", "K_V_pose")}, "theta_dot_prime_u": np.zeros(6)})
    accepted = refused = 0
    for phi in np.linspace(np.pi - 0.3, np.pi + 0.3, 121):
        R_d = pin.exp3(phi * u) @ R
        wrapped = 2 * np.pi - phi if phi > np.pi else phi
        status, out = status_call(tick, {**x, "R_d": R_d})
        if wrapped <= np.pi - ROTATION_ERROR_MARGIN - 1e-9:
            assert status >= 0, phi
            assert np.linalg.norm(out["e"][3:]) <= np.pi - ROTATION_ERROR_MARGIN + 1e-12
            assert np.abs(out["e"][3:] - pin.log3(R_d @ R.T)).max() < 1e-12
            accepted += 1
        elif wrapped > np.pi - ROTATION_ERROR_MARGIN + 1e-9:
            assert status == STATUS_BY_LABEL["SINGULAR"].code, phi
            assert set(out) == {"tau_safe"}
            assert rel_err(out["tau_safe"], safe["tau_safe"]) < 1e-12
            refused += 1
    assert accepted >= 60 and refused >= 30
    for what, R_d in (("scaled", 1.01 * R), ("reflection", -R), ("zero", np.zeros((3, 3)))):
        status, out = status_call(tick, {**x, "R_d": R_d})
        assert status == STATUS_BY_LABEL["INVALID_INPUT"].code, what
        assert rel_err(out["tau_safe"], safe["tau_safe"]) < 1e-12, what


@pytest.mark.parametrize("name", TASKS)
def test_closed_loop_of_the_fused_tick_is_the_three_calls(name, tasks, modules):
    """`hybridgen simulate`'s 000 loop (runtime/scenarios/closed_loop.py, 2 cm and 0.1 rad
    offsets, K_P = 100, K_V = 20, rigid contact on the Pinocchio plant, 0.6 s at 1 kHz) with one
    tick_000_pd call per tick and with the three calls: the pose errors agree to 1e-12 of e0,
    (24), (25) hold to 1e-9 at every sample, and on panda_plane (the pose error in range T:
    a plane's in-plane offsets) the decay follows e'' + K_V e' + K_P e = 0 within the
    sample-and-hold bound of tests/test_closed_loop.py."""
    task, module = tasks[name], modules[name]
    fused = decoupled_loop(task, module, 1e-3, 0.6, fused=True)
    three = decoupled_loop(task, module, 1e-3, 0.6, fused=False)
    (label,) = fused.measured
    gap = float(np.abs(fused.measured[label] - three.measured[label]).max())
    record_error(name, "closed loop tick_000_pd vs three calls |e|/|e0|", gap, len(fused.t))
    assert gap < 1e-12, gap
    for residual in (*fused.identities.values(), *three.identities.values()):
        assert np.max(residual) <= 1e-9
    if name == "panda_plane":
        w = np.sqrt(K_P)
        K, n = _gravity_stiffness(name, True)
        bound = 1.2 * 1e-3 / 2 * (0.38 * w + 0.224 * np.sqrt(n) * K / w)
        assert K_V == 2 * w and fused.gap[label] < bound, (fused.gap[label], bound)


def test_libfranka_reference_paths_agree(monkeypatch):
    """examples/libfranka_callback/plant_loop.py's Reference (main.cpp's controller on the
    runtime): payload + tick_000_pd and the three calls with the law between them give the same
    torque and alpha_meas to 1e-12 over 40 ticks of seeded states near the held pose (z
    carried by each path)."""
    import importlib.util
    import sys

    spec = importlib.util.spec_from_file_location(
        "plant_loop", ROOT / "examples" / "libfranka_callback" / "plant_loop.py")
    assert spec is not None and spec.loader is not None
    plant_loop = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "plant_loop", plant_loop)  # its dataclass looks itself up
    spec.loader.exec_module(plant_loop)
    task = load_task(ROOT / "tasks" / "panda_rod_franka.toml")
    module = load(ROOT / "generated" / "panda_rod_franka")
    fused, three = (plant_loop.Reference(module, fused=f) for f in (True, False))
    rng = np.random.default_rng(5)
    worst = 0.0
    for _ in range(40):
        q = PANDA_READY + 0.05 * rng.standard_normal(7)
        dq, f_ext = 0.2 * rng.standard_normal(7), 5.0 * rng.standard_normal(6)
        O_T_EE = _placement(task, q)
        a, b = fused(q, dq, f_ext, O_T_EE, 1e-3), three(q, dq, f_ext, O_T_EE, 1e-3)
        worst = max(worst, rel_err(a[0], b[0]), rel_err(a[1], b[1]))
    assert worst < 1e-12, worst
