"""Paper 003 (De Luca–Manes) on the generated C: the environment terms against the task's
sympy expressions, the coupled dynamics (10)–(11) against the independent KKT plant
(runtime.simulation.CoupledPlant on Pinocchio), the filters (17), the Gauss–Newton fit
(18)–(19), the closed loops (21) and (23) of both laws on the plant, force_control's force
integral (z_A, K_IA: off, it is the C before it bit for bit; clamped, held, checked), and the
refusals.

States are seeded: s near a reference point of each task, the robot placed at Γ(s) by Newton
on Pinocchio's kinematics, random joint rates projected onto J q̇ = T ṡ, random torques.
"""

from __future__ import annotations

import dataclasses
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from hybridgen.derive.errors import TaskError
from hybridgen.derive.schemes import check_task
from hybridgen.derive.task import load_task
from hybridgen.runtime import InputError, StatusError, load
from hybridgen.runtime.core.contract import STATUS_BY_LABEL
from hybridgen.runtime.scenarios.environments import SpecEnvironment, robot_on_environment
from hybridgen.runtime.simulation import CoupledPlant, State

from conftest import q_reference, record_error
from reference import rel_err

ROOT = Path(__file__).resolve().parents[1]
CASES = {  # task: (q near the reference point, s at the reference point, s spread)
    "ur5_crank": (q_reference("ur5_crank"), np.array([0.0, 0.0]), 0.4),
    "ur5_spring_plate": (q_reference("ur5_spring_plate"),
                         np.array([0.0, 0.421, 0.245, 0.0]), 0.03),
    "panda_rigid_plane": (np.array([0, -0.3, 0, -2.2, 0, 2.0, 0.785]),
                          np.array([0.48, 0.0, 0.0]), 0.05),
}
TASKS = tuple(CASES)  # the tasks and modules fixtures' (conftest)
STATES = 12


def _params(task) -> dict[str, np.ndarray]:
    spec = task.environment
    return {"env_params": np.array(spec.defaults)} if spec.params else {}


def states_on_environment(task, seed: int, count: int,
                          rate: float) -> tuple[CoupledPlant, list[State]]:
    """The task's CoupledPlant and ``count`` seeded states on its constraint (9): s within
    CASES' spread of the reference s, q at Gamma(s) by Newton from the previous state's,
    random joint rates (standard deviation ``rate``, rad/s or m/s) projected onto
    J q_dot = T s_dot."""
    q_ref, s_ref, spread = CASES[task.name]
    plant = CoupledPlant(task.robot.model, SpecEnvironment(task.environment), task.robot.frame)
    rng = np.random.default_rng(seed)
    xs, q = [], q_ref
    for _ in range(count):
        s = s_ref + spread * rng.uniform(-1, 1, task.environment.e)
        q = robot_on_environment(plant, s, q)
        xs.append(plant.consistent_state(q, rate * rng.standard_normal(task.robot.nv), s))
    return plant, xs


@pytest.fixture(scope="module")
def states(tasks):
    """{task: (plant, [State])}: seeded states on the constraint (9)."""
    return {name: states_on_environment(task, 3, STATES, 0.5) for name, task in tasks.items()}


def _solve(plant: CoupledPlant, x: State, u: np.ndarray, Y: np.ndarray):
    """The plant's exact (unstabilised) response and λ = Y⁺ F (asserting F ∈ span Y)."""
    sol = plant.solve(x, u, stabilize=False)
    lam = np.linalg.lstsq(Y, sol.F, rcond=None)[0]
    assert rel_err(Y @ lam, sol.F) < 1e-10
    return sol, lam


@pytest.mark.parametrize("name", list(CASES))
def test_environment_terms_match_the_plant_and_satisfy_7(name, tasks, modules, states):
    """p = Γ(s), T and Ṫṡ against the plant's sympy-differentiated terms; Y = [Y_A Y_R]
    satisfies (7): Tᵀ Y_R = 0, Yᵀ T_K = 0, T_Dᵀ Y_A = 1 (the W_alpha rule), full rank."""
    task, mod = tasks[name], modules[name]
    spec = task.environment
    plant, xs = states[name]
    worst = 0.0
    for x in xs:
        out = mod["environment"](s=x.y, s_dot=x.y_dot, **_params(task))
        T, Y = out["T"], out["Y"]
        env = plant.env
        worst = max(worst, rel_err(out["p"], env.pose(x.y)), rel_err(T, env.T(x.y)),
                    rel_err(out["T_dot_s_dot"], env.T_dot_s_dot(x.y, x.y_dot)))
        d = spec.d
        scale = np.abs(T).max() * np.abs(Y).max()
        assert np.abs(T.T @ Y[:, d:]).max() < 1e-14 * scale
        assert np.abs(T[:, d:].T @ Y).max() < 1e-14 * scale
        if d:
            np.testing.assert_allclose(T[:, :d].T @ Y[:, :d], np.eye(d), atol=1e-14)
            np.testing.assert_allclose(np.reshape(out["B_E"], (d, d)), env.B_E(x.y[:d]), rtol=1e-15)
            np.testing.assert_allclose(out["n_E"], env.n_E(x.y[:d], x.y_dot[:d]), rtol=1e-14)
        assert np.linalg.matrix_rank(Y) == spec.n_forces
    record_error(name, "environment", worst, len(xs))
    assert worst < 1e-13


@pytest.mark.parametrize("name", list(CASES))
def test_coupled_dynamics_match_a_kkt_solve_of_8_9(name, tasks, modules, states):
    """λ_A, λ_R, s̈_K, s̈_D from (10) equal the plant's KKT solve of (8)–(9) under random u;
    the same solution satisfies (11a) with the generated Q̂, m̂ and (10a) with Q, m."""
    task, mod = tasks[name], modules[name]
    spec = task.environment
    plant, xs = states[name]
    rng = np.random.default_rng(4)
    worst = identity = 0.0
    for x in xs:
        u = 5 * rng.standard_normal(task.robot.nv)
        Y = mod["environment"](s=x.y, s_dot=x.y_dot, **_params(task))["Y"]
        sol, lam = _solve(plant, x, u, Y)
        out = mod["coupled_dynamics"](q=x.q, q_dot=x.v, s=x.y, s_dot=x.y_dot, u=u,
                                      **_params(task))
        d, r = spec.d, spec.n_reactions
        generated = np.concatenate([out.get("lambda_A", np.zeros(0)),
                                    out.get("lambda_R", np.zeros(0)),
                                    out.get("s_ddot_D", np.zeros(0)),
                                    out.get("s_ddot_K", np.zeros(0))])
        expected = np.concatenate([lam, sol.s_ddot])
        worst = max(worst, rel_err(generated, expected))
        JBu = plant_J_Binv_u(plant, x, u)
        x10 = np.concatenate([lam, sol.s_ddot[d:]])
        x11 = np.concatenate([sol.s_ddot[:d], lam[d:d + r], sol.s_ddot[d:]])
        identity = max(identity, rel_err(out["Q"] @ x10, out["m"] + JBu),
                       rel_err(out["Q_hat"] @ x11, out["m_hat"] + JBu))
    record_error(name, "coupled_dynamics", worst, len(xs))
    assert worst < 1e-9
    assert identity < 1e-10


@pytest.mark.parametrize("name", list(CASES))
def test_dynamics_of_the_tasks_robot_match_pinocchio(name, modules, states):
    """The task's `dynamics` (M, h, J, J̇q̇) against Pinocchio at the seeded states: the robot
    the laws and the plant share."""
    import pinocchio as pin

    plant, xs = states[name]
    model, data = plant.model, plant.data
    worst = 0.0
    for x in xs:
        out = modules[name]["dynamics"](q=x.q, q_dot=x.v)
        M = pin.crba(model, data, x.q)
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.rnea(model, data, x.q, x.v, np.zeros(model.nv))
        J = pin.computeFrameJacobian(model, data, x.q, plant.frame_id, pin.LOCAL_WORLD_ALIGNED)
        pin.forwardKinematics(model, data, x.q, x.v, np.zeros(model.nv))
        a = pin.getFrameClassicalAcceleration(model, data, plant.frame_id,
                                              pin.LOCAL_WORLD_ALIGNED).vector
        worst = max(worst, rel_err(out["M"], M), rel_err(out["h"], h), rel_err(out["J"], J),
                    rel_err(out["J_dot_q_dot"], a))
    record_error(name, "dynamics", worst, len(xs))
    assert worst < 1e-12


def plant_J_Binv_u(plant: CoupledPlant, x: State, u: np.ndarray) -> np.ndarray:
    """J B⁻¹ u from Pinocchio (independent of the generated operational-space terms)."""
    import pinocchio as pin

    B = pin.crba(plant.model, plant.data, x.q)
    B = np.triu(B) + np.triu(B, 1).T
    J = pin.computeFrameJacobian(plant.model, plant.data, x.q, plant.frame_id,
                                 pin.LOCAL_WORLD_ALIGNED)
    return J @ np.linalg.solve(B, u)


def _W(rng: np.random.Generator) -> np.ndarray:
    A = rng.standard_normal((6, 6))
    return A @ A.T + 0.5 * np.eye(6)


@pytest.mark.parametrize("name", list(CASES))
def test_filter_measures_are_the_weighted_pseudo_inverses_17(name, tasks, modules, states):
    """Measures in span T (span Y) come back exactly, for any W (W plays no role); with
    off-model components the result is the W-weighted least-squares solution (numpy, via
    the Cholesky factor of W) and the residual is the relative W-norm of what is left."""
    task, mod = tasks[name], modules[name]
    spec = task.environment
    _, xs = states[name]
    rng = np.random.default_rng(5)
    for x in xs[:6]:
        env = mod["environment"](s=x.y, s_dot=x.y_dot, **_params(task))
        T, Y = env["T"], env["Y"]
        lam = rng.standard_normal(spec.n_forces)
        v, F = T @ x.y_dot, Y @ lam
        for W in (np.eye(6), _W(rng), np.diag([1, 1, 1, 0.01, 0.01, 0.01])):
            out = mod["filter_measures"](s=x.y, v_m=v, F_m=F, W=W)
            np.testing.assert_allclose(out["s_dot"], x.y_dot, rtol=1e-10, atol=1e-12)
            np.testing.assert_allclose(out["lambda"], lam, rtol=1e-10, atol=1e-12)
            assert out["residual_v"] < 1e-12 and out["residual_F"] < 1e-12
        W = _W(rng)
        v_m, F_m = v + rng.standard_normal(6), F + rng.standard_normal(6)
        out = mod["filter_measures"](s=x.y, v_m=v_m, F_m=F_m, W=W)
        L = np.linalg.cholesky(W)  # |x|_W = |L^T x|; |f|_W^-1 = |L^-1 f|
        s_dot = np.linalg.lstsq(L.T @ T, L.T @ v_m, rcond=None)[0]
        Li = np.linalg.inv(L)
        lam_m = np.linalg.lstsq(Li @ Y, Li @ F_m, rcond=None)[0]
        np.testing.assert_allclose(out["s_dot"], s_dot, rtol=1e-10)
        np.testing.assert_allclose(out["lambda"], lam_m, rtol=1e-10)
        rv = np.linalg.norm(L.T @ (v_m - T @ s_dot)) / np.linalg.norm(L.T @ v_m)
        rF = np.linalg.norm(Li @ (F_m - Y @ lam_m)) / np.linalg.norm(Li @ F_m)
        np.testing.assert_allclose([out["residual_v"].item(), out["residual_F"].item()],
                                   [rv, rF], rtol=1e-9)
        assert rv > 1e-6 and rF > 1e-6


@pytest.mark.parametrize("name", list(CASES))
def test_environment_coordinates_recover_s_from_the_pose(name, tasks, modules, states):
    """s_m from k(q) with a guess 0.05 (m or rad) off: the placed s to 1e-12, residual ~ 0,
    v = J q̇ = T ṡ, converged = 1 in a few iterations."""
    task, mod = tasks[name], modules[name]
    _, xs = states[name]
    rng = np.random.default_rng(6)
    for x in xs:
        guess = x.y + 0.05 * rng.uniform(-1, 1, x.y.size)
        out = mod["environment_coordinates"](q=x.q, q_dot=x.v, s_guess=guess, A=np.ones(6))
        np.testing.assert_allclose(out["s"], x.y, atol=1e-12)
        assert out["residual"] < 1e-12 and out["converged"] == 1
        assert 1 <= out["iterations"] <= 6
        T = mod["environment"](s=x.y, s_dot=x.y_dot, **_params(task))["T"]
        np.testing.assert_allclose(out["v"], T @ x.y_dot, atol=1e-12)


def test_environment_coordinates_follow_the_crank_past_pi(tasks, modules, states):
    """The crank angle is not wrapped: from the previous estimate the fit follows θ through
    π and beyond (the pose's angles are wrapped, not s)."""
    plant, _ = states["ur5_crank"]
    mod = modules["ur5_crank"]
    q, s_prev = CASES["ur5_crank"][0], np.array([2.9, 0.0])
    for theta in np.linspace(2.9, 3.6, 8):
        s = np.array([theta, 0.05])
        q = robot_on_environment(plant, s, q)
        out = mod["environment_coordinates"](q=q, q_dot=np.zeros(6), s_guess=s_prev,
                                             A=np.ones(6))
        np.testing.assert_allclose(out["s"], s, atol=1e-12)
        s_prev = out["s"]


def _spd(rng: np.random.Generator, n: int, scale: float) -> np.ndarray:
    A = rng.standard_normal((n, n))
    return scale * (A @ A.T / n + np.eye(n))


def _references(task, rng: np.random.Generator, x: State, motion: bool) -> dict:
    """Random references and gains for force_control (or motion_control: ``motion``)."""
    spec = task.environment
    d, k, r = spec.d, spec.k, spec.n_reactions
    ref: dict[str, np.ndarray] = {"lambda_m": rng.standard_normal(spec.n_forces),
                                  "tau_0": rng.standard_normal(task.robot.nv), **_params(task)}
    if k:
        ref.update(s_K_des=x.y[d:] + 0.01 * rng.standard_normal(k),
                   s_dot_K_des=rng.standard_normal(k), s_ddot_K_des=rng.standard_normal(k),
                   K_P=_spd(rng, k, 100.0), K_V=_spd(rng, k, 20.0))
    if r:
        ref.update(lambda_R_des=5 * rng.standard_normal(r), K_FR=_spd(rng, r, 0.5))
    if motion:
        ref.update(s_D_des=x.y[:d] + 0.01 * rng.standard_normal(d),
                   s_dot_D_des=rng.standard_normal(d), s_ddot_D_des=rng.standard_normal(d),
                   K_PD=_spd(rng, d, 100.0), K_VD=_spd(rng, d, 20.0))
    elif d:  # the force integral on: K_IA SPD, z_A inside its bound and its torque small
        ref.update(lambda_A_des=3 * rng.standard_normal(d), K_FA=_spd(rng, d, 0.5),
                   z_A=0.01 * rng.standard_normal(d), K_IA=_spd(rng, d, 5.0),
                   z_A_max=np.full(d, 10.0), dt=np.array([1e-3]))
    return ref


@pytest.mark.parametrize("name", list(CASES))
def test_force_control_closes_the_loop_21(name, tasks, modules, states):
    """Law (20) on the KKT plant: λ_A = λ_A,ref, λ_R = λ_R,ref, s̈_K = a_K,ref, and the
    environment moves by its own dynamics s̈_D = B_E⁻¹ (λ_A,ref − n_E) (output s_ddot_D); the
    null-space torque τ_0 changes none of it (Panda, nv = 7)."""
    task, mod = tasks[name], modules[name]
    spec = task.environment
    plant, xs = states[name]
    rng = np.random.default_rng(7)
    d, r = spec.d, spec.n_reactions
    worst = 0.0
    for x in xs:
        ref = _references(task, rng, x, motion=False)
        out = mod["force_control"](q=x.q, q_dot=x.v, s=x.y, s_dot=x.y_dot, **ref)
        Y = mod["environment"](s=x.y, s_dot=x.y_dot, **_params(task))["Y"]
        sol, lam = _solve(plant, x, out["tau_unsaturated"], Y)
        expected = np.concatenate([out.get("lambda_A_ref", np.zeros(0)),
                                   out.get("lambda_R_ref", np.zeros(0)),
                                   out.get("s_ddot_D", np.zeros(0)),
                                   out.get("a_K_ref", np.zeros(0))])
        worst = max(worst, rel_err(np.concatenate([lam, sol.s_ddot]), expected))
        if d:  # (25) on lambda_A,des + K_IA z_A, from the measured lambda_m; z_A's step
            target = ref["lambda_A_des"] + ref["K_IA"] @ ref["z_A"]
            np.testing.assert_allclose(out["lambda_A_ref"], target + ref["K_FA"]
                                       @ (target - ref["lambda_m"][:d]), rtol=1e-13)
            np.testing.assert_allclose(out["z_A_next"], ref["z_A"] + ref["dt"] * (
                ref["lambda_A_des"] - ref["lambda_m"][:d]), rtol=1e-15)
        if r:
            e_R = ref["lambda_R_des"] - ref["lambda_m"][d:]
            np.testing.assert_allclose(out["lambda_R_ref"], ref["lambda_R_des"]
                                       + ref["K_FR"] @ e_R, rtol=1e-13)
        if task.robot.nv > 6:
            other = mod["force_control"](q=x.q, q_dot=x.v, s=x.y, s_dot=x.y_dot,
                                         **dict(ref, tau_0=-ref["tau_0"]))
            assert rel_err(other["tau_unsaturated"], out["tau_unsaturated"]) > 1e-3
            sol2, _ = _solve(plant, x, other["tau_unsaturated"], Y)
            assert rel_err(sol2.F, sol.F) < 1e-10 and rel_err(sol2.s_ddot, sol.s_ddot) < 1e-10
    record_error(name, "force_control (21)", worst, len(xs))
    assert worst < 1e-9


PINNED = ROOT / "tests" / "data" / "force_control_003_k_ia_0.json"
"""Inputs and outputs of force_control and tick_003_force of the generated C at commit
4e4b4a8 (before the force integral): 8 seeded states per task on the constraint (9), the
inputs of tests/test_ticks_003.py's sampler (statuses OK and NOT_CONVERGED)."""


@pytest.mark.parametrize("fn_name", ["force_control", "tick_003_force"])
@pytest.mark.parametrize("name", ["ur5_crank", "ur5_spring_plate"])
def test_force_integral_off_is_law_20_bit_for_bit(name, fn_name, modules):
    """K_IA = 0: every output of the C before the force integral (``PINNED``) comes back bit
    for bit, with its status, whatever z_A, z_A_max and dt; z_A_next is then
    clamp(z_A + dt (lambda_A,des - lambda_A,m), -z_A_max, z_A_max) exactly (lambda_A,m the
    input lambda_m's, or the tick's filtered lambda). The tick's ``residual`` is left out: it
    is |p_m - Gamma(s_m)| unweighted since the pinned C (the OFF_MODEL check; it was
    A-weighted), which ``test_a_pose_off_the_environment_is_off_model`` checks."""
    fn = modules[name][fn_name]
    rng = np.random.default_rng(5)
    for row in json.loads(PINNED.read_text())[name][fn_name]:
        z, z_max, dt = (rng.standard_normal(1), rng.uniform(0.0, 2.0, 1),
                        rng.uniform(1e-4, 1e-2, 1))
        out = fn(**row["inputs"], z_A=z, K_IA=np.zeros((1, 1)), z_A_max=z_max, dt=dt)
        assert fn.last_status == row["status"]
        assert set(out) == set(row["outputs"]) | {"z_A_next", "K_IA_stability"}
        assert out["K_IA_stability"][0] == 1.0  # I - dt K_IA = I: K_IA = 0 is always allowed
        for key, value in row["outputs"].items():
            if key == "residual" and fn_name == "tick_003_force":
                continue
            np.testing.assert_array_equal(out[key], np.reshape(value, np.shape(out[key])),
                                          err_msg=key)
        lam_m = (np.asarray(row["inputs"]["lambda_m"])[:1] if fn_name == "force_control"
                 else out["lambda"][:1])
        np.testing.assert_array_equal(out["z_A_next"], np.clip(
            z + dt * (np.asarray(row["inputs"]["lambda_A_des"]) - lam_m), -z_max, z_max))


def test_force_integral_is_clamped_held_and_checked(tasks, modules, states):
    """The spring plate (K_IA = 5 s^-1, dt = 1 ms): z_A at its bound z_A_max along the error
    stays there and the opposite one takes its step exactly; 1e3 N s along the error (the
    integral's torque J^T Lambda_0 Q_A (1 + K_FA) K_IA z_A far beyond the UR5's effort
    limits) is held, z_A_next = z_A, SATURATED, and the opposite one unwinds by its step;
    OK within the bound (the statuses by name); a z_A beyond z_A_max acts as z_A_max in
    lambda_A,ref. K_IA not PSD, z_A_max < 0, dt = 0 or beyond DT_RANGE, a NaN z_A: refused
    naming the port; dt K_IA >= 1 (the late-sensor loop's bound, 1000 s^-1 at 1 ms) refused
    naming K_IA_stability, 999 s^-1 accepted."""
    name = "ur5_spring_plate"
    task, fn = tasks[name], modules[name]["force_control"]
    x = states[name][1][0]
    ref = dict(_references(task, np.random.default_rng(12), x, motion=False),
               K_IA=np.array([[5.0]]), dt=np.array([1e-3]))
    # on the current s_K and its rate: a torque within the UR5's limits (the random motion
    # references ask for more: SATURATED whatever z_A)
    ref.update(s_K_des=x.y[1:], s_dot_K_des=x.y_dot[1:], s_ddot_K_des=np.zeros(3))
    base = dict(q=x.q, q_dot=x.v, s=x.y, s_dot=x.y_dot, **ref)
    e = ref["lambda_A_des"] - ref["lambda_m"][:1]
    sign = np.sign(e)
    assert abs(e[0]) > 0.1
    for z, z_max, z_next, status in ((0.01 * sign, 0.01, 0.01 * sign, "OK"),
                                     (-0.01 * sign, 0.01, -0.01 * sign + 1e-3 * e, "OK"),
                                     (1e3 * sign, 1e4, 1e3 * sign, "SATURATED"),
                                     (-1e3 * sign, 1e4, -1e3 * sign + 1e-3 * e, "SATURATED")):
        out = fn(**dict(base, z_A=z, z_A_max=np.array([z_max])))
        np.testing.assert_array_equal(out["z_A_next"], z_next)
        assert fn.last_status == STATUS_BY_LABEL[status].code, (z, fn.last_status)
    # a z_A beyond z_A_max acts as z_A_max: K_IA z_A_max is the largest force the integral adds
    bounded = fn(**dict(base, z_A=0.01 * sign, z_A_max=np.array([0.01])))
    beyond = fn(**dict(base, z_A=0.05 * sign, z_A_max=np.array([0.01])))
    np.testing.assert_array_equal(beyond["lambda_A_ref"], bounded["lambda_A_ref"])
    np.testing.assert_array_equal(beyond["tau"], bounded["tau"])
    np.testing.assert_array_equal(beyond["z_A_next"], 0.01 * sign)
    for port, bad, error in (("K_IA", -np.eye(1), InputError), ("z_A_max", -np.ones(1),
                                                                InputError),
                             ("dt", np.zeros(1), InputError), ("dt", np.array([0.2]),
                                                               InputError),
                             ("z_A", np.array([np.nan]), InputError)):
        with pytest.raises(error, match=f"'{port}'"):
            fn(**dict(base, **{port: bad}))
    inside = fn(**dict(base, z_A=np.zeros(1), K_IA=np.array([[999.0]])))
    assert inside["K_IA_stability"][0] == pytest.approx(1e-3, rel=1e-9)
    with pytest.raises(InputError, match="'dt'") as dt_refused:  # the same state's tau_safe
        fn(**dict(base, dt=np.zeros(1)))
    tau_safe = dt_refused.value.kept["tau_safe"]
    assert np.isfinite(tau_safe).all() and np.abs(tau_safe).max() > 1.0
    for K_IA in (1000.0, 1200.0):
        with pytest.raises(InputError, match="K_IA_stability") as refused:
            fn(**dict(base, K_IA=np.array([[K_IA]])))
        assert fn.last_status == STATUS_BY_LABEL["INVALID_INPUT"].code
        np.testing.assert_array_equal(refused.value.kept["tau_safe"], tau_safe)
    # the C's refusal in a batch (fuzz's _stable_integral keeps K_IA inside the region, so the
    # C-vs-kernel comparison never sees it): dt lambda_max(K_IA) = 1.2 next to 0.999
    stacked = {k: np.stack([np.asarray(v, float)] * 2) for k, v in base.items()}
    stacked["K_IA"] = np.array([[[999.0]], [[1200.0]]])
    out = fn.batch(raise_on_error=False, **stacked)
    np.testing.assert_array_equal(fn.last_batch_status, [STATUS_BY_LABEL["OK"].code,
                                                         STATUS_BY_LABEL["INVALID_INPUT"].code])
    np.testing.assert_array_equal(out["tau_safe"][1], tau_safe)
    for name_out, value in out.items():
        if name_out != "tau_safe":
            assert not value[1].any(), name_out  # a refused element's outputs are zero
    assert out["K_IA_stability"][0, 0] == pytest.approx(1e-3, rel=1e-9)


def test_k_ia_stability_is_positive_iff_dt_lambda_max_below_1():
    """K_IA_stability's expression (derive level: the smallest LDLᵀ pivot of I − Δt K_IA, as
    ``_active_force_reference`` builds it) for d = 2 and 3, where no committed task reaches
    it in C: on seeded random SPD K_IA, > 0 iff Δt λ_max(K_IA) < 1 (numpy's eigenvalues), and
    inside, >= 1 − Δt λ_max (each pivot a Schur complement of a positive definite matrix)."""
    import casadi as cs

    from hybridgen.derive.linalg import Cholesky

    rng = np.random.default_rng(3)
    for d in (2, 3):
        K, dt = cs.SX.sym("K", d, d), cs.SX.sym("dt")
        pivot = cs.Function("pivot", [K, dt], [Cholesky(cs.SX.eye(d) - dt * K).min_pivot])
        for _ in range(300):
            A = rng.normal(size=(d, d))
            K_v = A @ A.T + 1e-3 * np.eye(d)
            top = np.linalg.eigvalsh(K_v).max()
            dt_v = rng.uniform(0.5, 1.5) / top  # dt lambda_max in [0.5, 1.5)
            p = float(pivot(K_v, dt_v))
            assert (p > 0) == (dt_v * top < 1), (K_v, dt_v, p)
            if dt_v * top < 1:  # positive definite: each pivot a Schur complement >= λ_min
                assert p >= 1 - dt_v * top - 1e-12, (K_v, dt_v, p)


@pytest.mark.parametrize("name", ["ur5_crank", "ur5_spring_plate"])
def test_motion_control_closes_the_loop_23(name, tasks, modules, states):
    """Law (22) on the KKT plant: s̈_D = a_D,ref, λ_R = λ_R,ref, s̈_K = a_K,ref, and the active
    force is λ_A = (T_Dᵀ Y_A)⁻¹ (n_E + B_E a_D,ref) (output lambda_A)."""
    task, mod = tasks[name], modules[name]
    spec = task.environment
    plant, xs = states[name]
    rng = np.random.default_rng(8)
    worst = 0.0
    for x in xs:
        ref = _references(task, rng, x, motion=True)
        out = mod["motion_control"](q=x.q, q_dot=x.v, s=x.y, s_dot=x.y_dot, **ref)
        Y = mod["environment"](s=x.y, s_dot=x.y_dot, **_params(task))["Y"]
        sol, lam = _solve(plant, x, out["tau_unsaturated"], Y)
        expected = np.concatenate([out["lambda_A"], out.get("lambda_R_ref", np.zeros(0)),
                                   out["a_D_ref"], out.get("a_K_ref", np.zeros(0))])
        worst = max(worst, rel_err(np.concatenate([lam, sol.s_ddot]), expected))
        d = spec.d
        np.testing.assert_allclose(out["e_D"], ref["s_D_des"] - x.y[:d], rtol=1e-14)
    record_error(name, "motion_control (23)", worst, len(xs))
    assert worst < 1e-9


def test_gains_outside_the_derived_region_are_refused(tasks, modules, states):
    """K_P, K_V not SPD, or I + K_F not positive definite: INVALID_INPUT naming the gain (the
    conditions of the error dynamics (24)–(26): s² + K_V s + K_P Hurwitz for commuting SPD
    gains, (I + K_F) e_λ = 0 forcing e_λ = 0); K_F = 0 is allowed."""
    task, mod = tasks["ur5_crank"], modules["ur5_crank"]
    x = states["ur5_crank"][1][0]
    ref = _references(task, np.random.default_rng(9), x, motion=False)
    call = mod["force_control"]
    base = dict(q=x.q, q_dot=x.v, s=x.y, s_dot=x.y_dot)
    call(**base, **dict(ref, K_FA=np.zeros((1, 1)), K_FR=np.zeros((4, 4))))
    for port, bad in (("K_P", -ref["K_P"]), ("K_V", np.zeros((1, 1))),
                      ("K_FA", -np.eye(1)), ("K_FR", -2 * np.eye(4))):
        with pytest.raises(InputError, match=f"'{port}'"):
            call(**base, **dict(ref, **{port: bad}))


def test_a_singular_robot_pose_is_refused_with_its_pivot(tasks, modules):
    """At the UR5's wrist singularity (q5 = 0) J M⁻¹ Jᵀ, hence K_Y = Yᵀ (Φ_e + Λ⁻¹) Y when
    Jᵀ Y_R loses rank, is singular: SINGULAR, never a torque."""
    mod = modules["ur5_crank"]
    q = np.array([0.0, -1.2, 1.5, -0.3, 0.0, 0.0])
    with pytest.raises(StatusError) as info:
        mod["coupled_dynamics"](q=q, q_dot=np.zeros(6), s=np.zeros(2), s_dot=np.zeros(2),
                                u=np.zeros(6), env_params=np.array([0.05, 0.2]))
    assert "SINGULAR" in str(info.value)


def _with(path: Path, tmp_path: Path, **changes) -> Path:
    """A copy of a task file with [environment] keys replaced (None removes one)."""
    data = tomllib.loads(path.read_text())
    for key, value in changes.items():
        if value is None:
            data["environment"].pop(key)
        else:
            data["environment"][key] = value
    lines = []

    def emit(prefix: str, table: dict) -> None:
        scalars = {k: v for k, v in table.items() if not isinstance(v, dict)
                   or k in ("constants", "parameters", "domain")}
        if prefix:
            lines.append(f"[{prefix}]")
        for k, v in scalars.items():
            lines.append(f"{k} = {_toml(v)}")
        for k, v in table.items():
            if k not in scalars:
                emit(f"{prefix}.{k}" if prefix else k, v)
    emit("", data)
    out = tmp_path / path.name
    out.write_text("\n".join(lines) + "\n")
    return out


def _toml(v) -> str:
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml(x)}" for k, x in v.items()) + " }"
    if isinstance(v, list):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    if isinstance(v, str):
        return '"' + v + '"'
    return repr(v)


CRANK = ROOT / "tasks" / "ur5_crank.toml"


@pytest.mark.parametrize("changes, field", [
    ({"pose": ["cx + rho*cos(theta)", "cy + rho*sin(theta)", "cz", "g1", "g2", "g3"]},
     "environment.pose"),  # psi moves nothing
    ({"reactions": [["sin(theta)", "cos(theta)", 0, 0, 0, 0], [0, 0, 1, 0, 0, 0],
                    [0, 0, 0, 1, 0, 0], [0, 0, 0, 0, 1, 0]]}, "environment.reactions"),
    ({"inertia": [["-I_c"]]}, "environment.inertia"),
    ({"runtime": ["k_c"]}, "environment.runtime"),
    ({"bias": ["b_c*theta_dot", "0"]}, "environment.bias"),
    ({"active_forces": [[1, 0, 0, 0, 0, 0]]}, "environment.active_forces"),
    ({"colour": "red"}, "environment.colour"),
    ({"kinematic": ["psi", "a", "b", "c", "d"]}, "environment"),
])
def test_a_task_that_cannot_satisfy_the_model_is_refused_naming_the_key(changes, field,
                                                                        tmp_path):
    with pytest.raises(TaskError, match=field.replace(".", r"\.")):
        load_task(_with(CRANK, tmp_path, **changes))


def test_motion_control_needs_dynamic_coordinates(tasks):
    """d = 0 (a rigid plane) has no s_D to control: the registry refuses motion_control."""
    task = dataclasses.replace(tasks["panda_rigid_plane"],
                               functions=("environment", "motion_control"))
    with pytest.raises(TaskError, match="motion_control"):
        check_task(task)


def _paper_000_terms(mod, x: State, task) -> dict[str, np.ndarray]:
    """The crank in the terms of papers 000 and 004: N = T2 = Y (forces), T = S1 = T_K
    (relative motions), Φ_e = T_D B_E⁻¹ T_Dᵀ, and the velocity products in one place:
    Ṫβ + b_e = Ṫṡ − T_D B_E⁻¹ n_E (only the sum enters)."""
    env = mod["environment"](s=x.y, s_dot=x.y_dot, **_params(task))
    d = task.environment.d
    T, B_E = env["T"], np.reshape(env["B_E"], (d, d))
    T_D = T[:, :d]
    return {"N": env["Y"], "T": T[:, d:], "Phi_e": T_D @ np.linalg.solve(B_E, T_D.T),
            "b_e": -T_D @ np.linalg.solve(B_E, env["n_E"]), "T_dot_beta": env["T_dot_s_dot"]}


def test_the_crank_model_is_papers_000_and_004_contact_model(tasks, modules, states,
                                                            rank_modules):
    """With Φ_e = T_D B_E⁻¹ T_Dᵀ, (10a) is 000's (13)–(20) and 004's (1)–(4),(12) with
    N = T2 = Y and T = S1 = T_K: the same contact wrench F = Y λ under the same torque on the
    same UR5 (000/004 functions generated for a run-time rank-5 contact); Q = [Λ_rel⁻¹ Y, T_K]
    with Λ_rel⁻¹ = J B⁻¹ Jᵀ + Φ_e."""
    task, mod = tasks["ur5_crank"], modules["ur5_crank"]
    _, general = rank_modules[5]
    _, xs = states["ur5_crank"]
    rng = np.random.default_rng(10)
    for x in xs[:6]:
        u = 5 * rng.standard_normal(6)
        out = mod["coupled_dynamics"](q=x.q, q_dot=x.v, s=x.y, s_dot=x.y_dot, u=u,
                                      **_params(task))
        F = mod["environment"](s=x.y, s_dot=x.y_dot, **_params(task))["Y"] @ np.concatenate(
            [out["lambda_A"], out["lambda_R"]])
        terms = _paper_000_terms(mod, x, task)
        J = mod["dynamics"](q=x.q, q_dot=x.v)["J"]
        f = np.linalg.solve(J.T, u)  # the operational force of u (square J)
        c000 = general["contact_dynamics"](q=x.q, q_dot=x.v, f=f, **terms)
        np.testing.assert_allclose(c000["f_c"], F, rtol=1e-9, atol=1e-9 * np.abs(F).max())
        Lrel_inv = np.linalg.inv(c000["Lambda_rel"])
        Y = terms["N"]
        np.testing.assert_allclose(out["Q"], np.hstack([Lrel_inv @ Y, terms["T"]]), rtol=1e-9,
                                   atol=1e-12)
        Phi_r = np.linalg.inv(c000["Lambda_0"])
        Phi_r = (Phi_r + Phi_r.T) / 2
        b_r = -Phi_r @ c000["mu_p"]
        c004 = general["unknown_env_contact"](S1=terms["T"], T2=Y, Phi_r=Phi_r, b_r=b_r, f_r=f,
                                              Phi_e=terms["Phi_e"], b_e=terms["b_e"],
                                              b_c=terms["T_dot_beta"])
        np.testing.assert_allclose(c004["f_c"], F, rtol=1e-8, atol=1e-8 * np.abs(F).max())


def test_law_20_is_paper_000s_law_21(tasks, modules, states, rank_modules):
    """003's force_control with (J B⁻¹)* = Jᵀ Λ_0 equals 000's decoupled_control given
    θ̇'_u = T_K a_K,ref (in range T: Ω_m(B) keeps it) and f_c,u = Y λ_ref (in range N: Ω_f(A)
    keeps it), for any SPD A, B."""
    task, mod = tasks["ur5_crank"], modules["ur5_crank"]
    _, general = rank_modules[5]
    _, xs = states["ur5_crank"]
    rng = np.random.default_rng(11)
    for x in xs[:6]:
        ref = _references(task, rng, x, motion=False)
        out = mod["force_control"](q=x.q, q_dot=x.v, s=x.y, s_dot=x.y_dot, **ref)
        terms = _paper_000_terms(mod, x, task)
        lam_ref = np.concatenate([out["lambda_A_ref"], out["lambda_R_ref"]])
        c000 = general["decoupled_control"](
            q=x.q, q_dot=x.v, A=_spd(rng, 6, 1.0), B=_spd(rng, 6, 1.0),
            theta_dot_prime_u=terms["T"] @ out["a_K_ref"], f_c_u=terms["N"] @ lam_ref,
            tau_0=ref["tau_0"], **terms)
        assert rel_err(c000["tau_unsaturated"], out["tau_unsaturated"]) < 1e-9


def test_gauss_newton_that_does_not_converge_says_so(modules):
    """From a guess near the antipode of the crank (θ + 3.13 rad: the gradient nearly
    vanishes) ten steps do not reach the tolerance: status NOT_CONVERGED (+1) with the last
    iterate kept (finite, its residual > 0 and within the residual tolerance, iterations =
    10)."""
    f = modules["ur5_crank"]["environment_coordinates"]
    q = CASES["ur5_crank"][0]
    good = f(q=q, q_dot=np.zeros(6), s_guess=np.array([0.3, 0.0]), A=np.ones(6))
    assert f.last_status == 0 and good["converged"].item() == 1
    out = f(q=q, q_dot=np.zeros(6), s_guess=good["s"] + np.array([3.13, 0.0]), A=np.ones(6))
    assert f.last_status == 1 and out["converged"].item() == 0
    assert out["iterations"].item() == 10 and np.all(np.isfinite(out["s"]))
    # the last iterate near the pose (within the residual tolerance): OFF_MODEL, the larger
    # degraded code, would hide NOT_CONVERGED above it
    assert 1e-6 < out["residual"].item() < 1e-3


def test_a_pose_off_the_environment_is_off_model(modules):
    """The shoulder 0.05 rad off the crank: the fit converges to the least-squares s and
    ``residual`` is the pose error left, |p_m - Γ(s_m)| (m, rad, 2-norm; the environment's own
    Γ at s_m against the measured pose), above the residual tolerance: OFF_MODEL (+4) with the
    outputs kept, in environment_coordinates and both fused ticks (status 0 before, as 001's
    surface residual was: a law for a crank the arm does not hold; a scratch Unitree Z1 crank of
    the hold-out pass returned 0 at an A-weighted residual of 1.25, 0.95 unweighted)."""
    mod = modules["ur5_crank"]
    f = mod["environment_coordinates"]
    q = CASES["ur5_crank"][0]
    good = f(q=q, q_dot=np.zeros(6), s_guess=np.array([0.3, 0.0]), A=np.ones(6))
    assert f.last_status == 0 and good["residual"].item() < 1e-6  # q: near the crank
    q_off = q + np.array([0, 0.05, 0, 0, 0, 0])
    off = f(q=q_off, q_dot=np.zeros(6), s_guess=good["s"], A=np.array([1, 2, 3, 1, 2, 3.0]))
    assert f.last_status == 4 and off["converged"].item() == 1
    gamma = mod["environment"](s=off["s"], s_dot=np.zeros(2), env_params=np.array([0.05, 0.2]))
    delta = off["p"] - gamma["p"]
    delta[3:] = np.angle(np.exp(1j * delta[3:]))
    assert off["residual"].item() == pytest.approx(np.linalg.norm(delta), rel=1e-12)
    assert off["residual"].item() > 0.01
    for tick in ("tick_003_force", "tick_003_motion"):
        fn = mod[tick]
        values = {p.name: (np.eye(p.shape[0]) if len(p.shape) == 2 else np.ones(p.shape))
                  for p in fn.inputs}
        values.update(q=q_off, q_dot=np.zeros(6), s_guess=good["s"], A=np.ones(6),
                      F_m=np.zeros(6), env_params=np.array([0.05, 0.2]))
        if "dt" in values:  # tick_003_force's force integral: a tick within DT_RANGE
            values["dt"] = np.array([1e-3])
        out = fn(**values)
        assert fn.last_status == 4 and np.isfinite(out["tau"]).all(), (tick, fn.last_status)


def test_geometric_pivots_refuse_a_rank_deficient_T(tmp_path):
    """An environment whose T loses rank at w = 0 (Γ_z = z0 − w³), outside the domain the
    task declares (so the configuration check passes): at w = 0 environment (Tᵀ T),
    filter_measures (Tᵀ W T) and environment_coordinates (Γ_sᵀ A Γ_s, from the guess w = 0)
    return SINGULAR; at w = 0.5 they accept."""
    from hybridgen.derive.codegen import generate

    path = tmp_path / "cubic.toml"
    path.write_text(CRANK.read_text().replace('name = "ur5_crank"', 'name = "cubic_plate"'))
    path = _with(path, tmp_path, dynamic=["w"], kinematic=["x"], runtime=["m_p"],
                 constants={"z0": 0.4}, parameters={"m_p": 1.0}, reactions=None,
                 pose=["x", "0.1", "z0 - w^3", 3.0, 0.1, 0.2], inertia=[["m_p"]],
                 bias=["0.5*w_dot"], domain={"w": [0.5, 1.0]})
    task = dataclasses.replace(load_task(path), functions=(
        "environment", "filter_measures", "environment_coordinates"))
    mod = load(generate(task, tmp_path / "cubic_plate"))
    q = CASES["ur5_crank"][0]
    for w, ok in ((0.5, True), (0.0, False)):
        s = np.array([w, 0.1])
        calls = [("environment", dict(s=s, s_dot=np.ones(2), env_params=np.ones(1))),
                 ("filter_measures", dict(s=s, v_m=np.ones(6), F_m=np.ones(6), W=np.eye(6))),
                 ("environment_coordinates", dict(q=q, q_dot=np.zeros(6), s_guess=s,
                                                  A=np.ones(6)))]
        for fn, inputs in calls:
            if ok:
                assert mod[fn](**inputs)["pivot_ratio"].item() > 1e-3
            else:
                with pytest.raises(StatusError, match="SINGULAR"):
                    mod[fn](**inputs)
