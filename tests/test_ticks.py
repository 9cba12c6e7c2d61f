"""The fused ticks (derive/schemes/ticks.py) on the generated C: ``tick_000`` equals the three
calls ``contact`` -> ``force_loop`` -> ``decoupled_control`` and ``tick_001`` equals
``surface_coordinates`` + ``cole_control``, to 1e-12 relative on seeded random valid states of
each task, with the same status codes (degraded and refused), and each fused kernel has fewer
SX operations than the separate ones together."""

from __future__ import annotations

import numpy as np
import pytest

from hybridgen.derive.codegen import sx_operation_count
from hybridgen.derive.schemes import DERIVATIONS
from hybridgen.runtime.scenarios.surfaces import numeric_surface
from hybridgen.runtime.simulation import SurfacePlant

from conftest import q_reference, status_call
from reference import PANDA_READY, random_spd, random_spsd, rel_err

TICKS = {"tick_000": ("contact", "force_loop", "decoupled_control"),
         "tick_001": ("surface_coordinates", "cole_control")}
TASKS = {"panda_rod": "tick_000", "panda_plane": "tick_000", "ur5_figure8": "tick_001",
         "ur5_sphere": "tick_001"}
SURFACE_STATES = {  # task: (reference q, u to sample around) as in test_constraint_surface
    "ur5_figure8": (q_reference("ur5_figure8"),
                    np.array([0.396548, 0.251272, 1.570796, -0.2, 2.741593])),
    "ur5_sphere": (q_reference("ur5_sphere"), np.zeros(3)),
}
STATES = 16


def _inputs_000(task, rng):
    """Valid inputs of tick_000: q about the Panda's ready pose, random rates and environment
    velocity, a wrench, the rod's inertia (SPD) as Lambda_0o, alpha_d >= 0, stable PI gains
    (k_p in (-1, 1 - k_i dt / 2)), Phi_e PSD, A and B SPD, random commands."""
    r = task.contact.rank
    return {
        "q": PANDA_READY + 0.3 * rng.standard_normal(7), "q_dot": rng.standard_normal(7),
        "v_e": 0.1 * rng.standard_normal(6), "f_meas": 10.0 * rng.standard_normal(6),
        "Lambda_0o": random_spd(rng, cond=10.0), "alpha_d": rng.uniform(1.0, 10.0, r),
        "z": 0.1 * rng.standard_normal(r), "k_p": rng.uniform(-0.5, 0.5, r),
        "k_i": rng.uniform(0.0, 10.0, r), "dt": np.array([1e-3]),
        "Phi_e": random_spsd(rng, 3), "b_e": rng.standard_normal(6),
        "A": random_spd(rng, cond=10.0), "B": random_spd(rng, cond=10.0),
        "theta_dot_prime_u": rng.standard_normal(6), "tau_0": rng.standard_normal(7)}


def _three_calls(module, x):
    """The paper-000 tick as three calls, each stage fed the previous stages' outputs; the
    status of the tick: the first refusal, else the largest code."""
    status, c = status_call(module["contact"], {k: x[k] for k in ("q", "q_dot", "v_e")})
    if status < 0:
        return status, {}
    fl_in = {k: x[k] for k in ("f_meas", "Lambda_0o", "alpha_d", "z", "k_p", "k_i", "dt")}
    s_fl, fl = status_call(module["force_loop"], {**fl_in, "theta": c["theta"], "N": c["N"]})
    if s_fl < 0:
        return s_fl, {}
    d_in = {k: x[k] for k in ("q", "q_dot", "Phi_e", "b_e", "A", "B", "theta_dot_prime_u",
                              "tau_0")}
    s_d, d = status_call(module["decoupled_control"],
                         {**d_in, "N": c["N"], "T": c["T"], "T_dot_beta": c["T_dot_beta"],
                          "f_c_u": fl["f_c_u"]})
    if s_d < 0:
        return s_d, d
    return max(status, s_fl, s_d), {**c, **fl, **d}


def _inputs_001(task, module, rng):
    """Valid inputs of tick_001 on the task's surface: u near the reference, q placed by Newton
    on Pinocchio's kinematics, q_dot along the surface, a random reference, lambda_d >= 0,
    wrench and integrator state; the gains of the closed-loop runs."""
    spec = task.surface
    plant = SurfacePlant(task.robot.model, task.robot.frame, numeric_surface(spec))
    q_ref, u_ref = SURFACE_STATES[task.name]
    u = u_ref + 0.1 * rng.standard_normal(spec.r)
    q = plant.place(u, q_ref)
    _, J_A, _, _ = plant.kinematics(q, np.zeros(task.robot.nv))
    q_dot = np.linalg.solve(J_A, plant.J_r(u) @ rng.standard_normal(spec.r))
    k = spec.m - spec.r
    return {"q": q, "q_dot": q_dot, "u_d": u + 0.05 * rng.standard_normal(spec.r),
            "u_dot_d": rng.standard_normal(spec.r), "u_ddot_d": rng.standard_normal(spec.r),
            "lambda_d": rng.uniform(1.0, 10.0, k),
            "f_meas": rng.standard_normal(6 if spec.space == "pose" else 3),
            "z": 0.1 * rng.standard_normal(k), "k_p": np.array([400.0]),
            "k_v": np.array([40.0]), "k_f": np.array([20.0]), "dt": np.array([1e-3])}


def _two_calls(module, x):
    status, sc = status_call(module["surface_coordinates"], {k: x[k] for k in ("q", "q_dot")})
    if status < 0:
        return status, {}
    s_c, c = status_call(module["cole_control"], x)
    return (s_c, c) if s_c < 0 else (max(status, s_c), {**sc, **c})


def _separate(name, module, x):
    return _three_calls(module, x) if TASKS[name] == "tick_000" else _two_calls(module, x)


def _inputs(name, task, module, rng):
    return (_inputs_000(task, rng) if TASKS[name] == "tick_000"
            else _inputs_001(task, module, rng))


@pytest.mark.parametrize("name", list(TASKS))
def test_fused_tick_equals_the_separate_calls(name, tasks, modules):
    """Every output of the fused tick against the same output of the stage that computes it,
    1e-12 relative, and the same status (OK, or the degraded code of a stage) on 16 states."""
    task, module = tasks[name], modules[name]
    tick = module[TASKS[name]]
    rng = np.random.default_rng(18)
    worst, statuses = 0.0, []
    for _ in range(STATES):
        x = _inputs(name, task, module, rng)
        status, ref = _separate(name, module, x)
        fused_status, out = status_call(tick, x)
        assert fused_status == status
        assert status >= 0
        statuses.append(status)
        assert len(out) == len(tick.outputs) >= 12
        for key, value in out.items():
            worst = max(worst, rel_err(value, ref[key]))
    assert worst < 1e-12, worst
    assert statuses.count(0) >= STATES // 4  # OK states among the degraded (SATURATED) ones


def contact_force_loop_refusals(task):
    """(what, change to valid inputs of a 000 tick): each makes exactly one of its first two
    stages, contact and force_loop, refuse."""
    r = task.contact.rank
    return [
        ("NaN in q_dot (contact)", {"q_dot": np.full(7, np.nan)}),
        ("k_p outside the stability region (force_loop)", {"k_p": np.full(r, 1.5)}),
        ("singular Lambda_0o (force_loop)", {"Lambda_0o": np.diag([1.0] * 5 + [0.0])}),
        ("pulling alpha_d on a unilateral contact (force_loop)",
         {"alpha_d": -np.ones(r)} if task.contact.unilateral else {"dt": np.array([-1.0])}),
    ]


def _refusals_000(task):
    """(what, change to valid inputs): each makes exactly one of the three calls refuse."""
    return [
        *contact_force_loop_refusals(task),
        ("asymmetric A (decoupled_control)", {"A": np.eye(6) + np.triu(np.ones((6, 6)), 1)}),
        ("Phi_e not PSD (decoupled_control)", {"Phi_e": -np.eye(6)}),
    ]


def _refusals_001(task):
    return [
        ("NaN in q (surface_coordinates)", {"q": np.full(task.robot.nq, np.nan)}),
        ("k_f <= 0 (cole_control)", {"k_f": np.array([-1.0])}),
        ("dt out of range (cole_control)", {"dt": np.array([10.0])}),
    ]


@pytest.mark.parametrize("name", list(TASKS))
def test_fused_tick_refuses_what_the_separate_calls_refuse(name, tasks, modules):
    """The refusal code of the fused tick is the refusing stage's, and tau_safe is kept."""
    task, module = tasks[name], modules[name]
    tick = module[TASKS[name]]
    rng = np.random.default_rng(7)
    cases = _refusals_000(task) if TASKS[name] == "tick_000" else _refusals_001(task)
    for what, change in cases:
        x = {**_inputs(name, task, module, rng), **change}
        status, ref = _separate(name, module, x)
        fused_status, out = status_call(tick, x)
        assert status < 0, what
        assert fused_status == status, what
        if "tau_safe" in ref:
            assert rel_err(out["tau_safe"], ref["tau_safe"]) < 1e-12, what


@pytest.mark.parametrize("name", ["panda_rod", "ur5_figure8"])
def test_fused_tick_has_fewer_operations_than_the_separate_calls(name, tasks):
    """sx_operation_count of the fused kernel below the sum of the separate kernels' (the
    robot model, its Cholesky factors and the pose evaluated once)."""
    task = tasks[name]
    fused = sx_operation_count(DERIVATIONS[TASKS[name]].build(task).fn)
    separate = sum(sx_operation_count(DERIVATIONS[f].build(task).fn) for f in TICKS[TASKS[name]])
    assert fused < separate, (fused, separate)

