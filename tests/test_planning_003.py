"""Paper 003's planner (runtime/scenarios/planning.py) on the generated ``environment``:
(10b) integrated against the closed-form motion of a damped crank under a constant torque and
of the spring plate under a constant press; (11b) inverting (10b); (12) for the rigid plane."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hybridgen.runtime import load
from hybridgen.runtime.scenarios.planning import (
    active_force_plan,
    environment_motion_plan,
    kinematic_plan,
)

ROOT = Path(__file__).resolve().parents[1]
T = np.arange(0, 1.0 + 1e-12, 1e-3)


def test_crank_motion_from_a_constant_torque_is_the_closed_form():
    """I θ̈ + b θ̇ = τ from rest: θ̇ = τ/b (1 − e^{−bt/I}), θ = τ/b (t − I/b (1 − e^{−bt/I}));
    RK4 at 1 ms to 1e-12 rad."""
    mod = load(ROOT / "generated" / "ur5_crank")
    I_c, b_c, tau = 0.05, 0.2, 0.3
    plan = environment_motion_plan(
        mod, T, np.zeros(1), np.zeros(1), lambda t: np.array([tau, 0, 0, 0, 0]),
        lambda t: np.zeros(1), lambda t: np.zeros(1), lambda t: np.zeros(1), d=1,
        env_params=np.array([I_c, b_c]))
    a = b_c / I_c
    theta = tau / b_c * (T - (1 - np.exp(-a * T)) / a)
    np.testing.assert_allclose(plan.s[:, 0], theta, atol=1e-12)
    np.testing.assert_allclose(plan.s_dot[:, 0], tau / b_c * (1 - np.exp(-a * T)), atol=1e-11)
    # the desired wrench is Y lambda_des, the pose Gamma(s)
    assert np.abs(plan.F_des[:, :3]).max() > 0 and plan.p.shape == (T.size, 6)


def test_active_force_inverts_the_environment_motion():
    """(11b) on the plan of (10b): the plate pressed by 10 N from rest (m w'' + b w' + k w = 10)
    gives back 10 N at every sample; the plan's w settles at 10 / k (the spring's travel)."""
    mod = load(ROOT / "generated" / "ur5_spring_plate")
    params = np.array([2.0, 40.0, 2000.0])
    s_K = np.array([0.42, 0.25, 0.0])
    plan = environment_motion_plan(
        mod, T, np.zeros(1), np.zeros(1), lambda t: np.array([10.0, 0.0, 0.0]),
        lambda t: s_K, lambda t: np.zeros(3), lambda t: np.zeros(3), d=1, env_params=params)
    back = active_force_plan(mod, T, lambda t: plan.s[int(round(t * 1e3))],
                             lambda t: plan.s_dot[int(round(t * 1e3))],
                             lambda t: plan.s_ddot[int(round(t * 1e3))],
                             lambda t: np.zeros(2), d=1, env_params=params)
    np.testing.assert_allclose(back.lambda_des[:, 0], 10.0, rtol=1e-12)
    assert abs(plan.s[-1, 0] - 10.0 / 2000.0) < 1e-6


def test_kinematic_plan_is_12():
    """d = 0: p = Γ(s_K,des) and F_des = Y_R λ_R,des (pressing down with 10 N is F_z = −10)."""
    mod = load(ROOT / "generated" / "panda_rigid_plane")
    plan = kinematic_plan(mod, T[:5], lambda t: np.array([0.5 + t, 0.0, 0.1]),
                          lambda t: np.array([1.0, 0, 0]), lambda t: np.zeros(3),
                          lambda t: np.array([-10.0, 0.0, 0.0]))
    np.testing.assert_allclose(plan.p[:, 0], 0.5 + T[:5])
    np.testing.assert_allclose(plan.p[:, 2], 0.4)
    np.testing.assert_allclose(plan.F_des[:, 2], -10.0)
    np.testing.assert_allclose(plan.F_des[:, [0, 1, 5]], 0.0, atol=1e-15)
