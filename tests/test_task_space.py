"""Paper 002's task-space model (derive/task_space.py) on the generated C, against Pinocchio.

Seeded random states of the UR5 with its wrist locked (m = n = 3) and the Panda (m = 3 < n = 7):
J_A, J̇_A q̇, B, C, g, μ_N against numpy formulas on Pinocchio's J, J̇, M, C_q, g_q; Ḃ against
central finite differences of Pinocchio's B along the motion; Ḃ − 2C skew; the model (1)
against Pinocchio's forward dynamics; the regressors Y, G against models with random inertias
and against pinocchio.computeJointTorqueRegressor; the singular J_A refused with its pivot.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from hybridgen.derive.errors import TaskError
from hybridgen.derive.schemes import check_task
from hybridgen.runtime import StatusError

from conftest import record_error
from reference import PANDA_READY, rel_err

UR5_REF = np.array([0.3, -1.6, 1.6])
CASES = {"ur5_parallel": (UR5_REF, 0.6), "panda_parallel": (PANDA_READY, 0.3)}
TASKS = tuple(CASES)  # the tasks and modules fixtures' (conftest)
STATES = 20


def random_states(name: str, seed: int, count: int = STATES):
    q_ref, spread = CASES[name]
    rng = np.random.default_rng(seed)
    return [(q_ref + spread * rng.uniform(-1, 1, q_ref.size), rng.standard_normal(q_ref.size))
            for _ in range(count)]


@dataclasses.dataclass
class Reference:
    """Pinocchio's joint-space terms at (q, q̇) and the task-space formulas of the module
    docstring written in numpy."""

    x: np.ndarray
    J: np.ndarray
    J_dot: np.ndarray
    J_dot_q_dot: np.ndarray
    M: np.ndarray
    C_q: np.ndarray
    g_q: np.ndarray
    B: np.ndarray
    J_bar: np.ndarray
    C: np.ndarray
    g: np.ndarray
    mu_N: np.ndarray


def reference(model: pin.Model, frame: int, q: np.ndarray, q_dot: np.ndarray) -> Reference:
    data = model.createData()
    pin.forwardKinematics(model, data, q, q_dot, np.zeros(model.nv))
    pin.computeJointJacobians(model, data, q)
    pin.computeJointJacobiansTimeVariation(model, data, q, q_dot)
    pin.updateFramePlacements(model, data)
    J = pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)[:3]
    J_dot = pin.getFrameJacobianTimeVariation(model, data, frame, pin.LOCAL_WORLD_ALIGNED)[:3]
    acc = pin.getFrameClassicalAcceleration(model, data, frame, pin.LOCAL_WORLD_ALIGNED).linear
    x = data.oMf[frame].translation.copy()
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    C_q = pin.computeCoriolisMatrix(model, data, q, q_dot).copy()
    g_q = pin.computeGeneralizedGravity(model, data, q).copy()
    Minv_Jt = np.linalg.solve(M, J.T)
    B = np.linalg.inv(J @ Minv_Jt)
    J_bar = Minv_Jt @ B
    C = J_bar.T @ C_q @ J_bar - B @ J_dot @ J_bar
    P = np.eye(model.nv) - J_bar @ J
    mu_N = (J_bar.T @ C_q - B @ J_dot) @ P @ q_dot
    return Reference(x, J, J_dot, acc.copy(), M, C_q, g_q, B, J_bar, C, J_bar.T @ g_q, mu_N)


@pytest.mark.parametrize("name", list(CASES))
def test_task_space_dynamics_match_pinocchio(name, tasks, modules):
    """x, ẋ, J_A, J̇_A q̇ (frame classical acceleration), B = (J_A M⁻¹ J_Aᵀ)⁻¹,
    C = J̄ᵀ C_q J̄ − B J̇_A J̄ (= J_A⁻ᵀ (C_q − M J_A⁻¹ J̇_A) J_A⁻¹ for m = n), g = J̄ᵀ g_q and μ_N
    against Pinocchio (and the joint-space ``dynamics``' M and J); B symmetric positive
    definite (5)."""
    task, fn = tasks[name], modules[name]["task_space_dynamics"]
    dynamics = modules[name]["dynamics"]
    model, frame = task.robot.model, task.robot.frame_id
    worst = 0.0
    for q, q_dot in random_states(name, 1):
        out = fn(q=q, q_dot=q_dot)
        ref = reference(model, frame, q, q_dot)
        joint = dynamics(q=q, q_dot=q_dot)
        errors = [rel_err(joint["M"], ref.M), rel_err(joint["J"][:3], ref.J),
                  rel_err(out["x"], ref.x), rel_err(out["x_dot"], ref.J @ q_dot),
                  rel_err(out["J_A"], ref.J), rel_err(out["Jdot_qdot"], ref.J_dot_q_dot),
                  rel_err(out["B"], ref.B), rel_err(out["C"], ref.C), rel_err(out["g"], ref.g)]
        if model.nv == 3:
            Jinv = np.linalg.inv(ref.J)
            errors.append(rel_err(out["C"], Jinv.T @ (ref.C_q - ref.M @ Jinv @ ref.J_dot)
                                  @ Jinv))
            assert "mu_N" not in out
        else:
            errors.append(rel_err(out["mu_N"], ref.mu_N))
            assert np.linalg.norm(ref.mu_N) > 1e-3  # the self-motion's terms are not zero
        worst = max(worst, *errors)
        assert np.linalg.eigvalsh(out["B"]).min() > 0
        assert out["pivot_ratio"].item() > 1e-6
    record_error(name, "task_space_dynamics", worst, STATES)
    assert worst < 1e-10


@pytest.mark.parametrize("name", list(CASES))
def test_Bdot_is_the_derivative_of_B_and_Bdot_minus_2C_is_skew(name, tasks, modules):
    """Ḃ against central differences of Pinocchio's B along q(t) = q + t q̇ (step 1e-5: error
    O(h²) ~ 1e-9 relative), and Ḃ − 2C skew-symmetric (6), i.e. Ḃ = C + Cᵀ (7), to 1e-10."""
    task, fn = tasks[name], modules[name]["task_space_dynamics"]
    model, frame = task.robot.model, task.robot.frame_id
    h = 1e-5
    worst_fd = worst_skew = 0.0
    for q, q_dot in random_states(name, 2):
        out = fn(q=q, q_dot=q_dot)
        B_plus = reference(model, frame, pin.integrate(model, q, h * q_dot), q_dot).B
        B_minus = reference(model, frame, pin.integrate(model, q, -h * q_dot), q_dot).B
        worst_fd = max(worst_fd, rel_err(out["Bdot"], (B_plus - B_minus) / (2 * h)))
        N = out["Bdot"] - 2 * out["C"]
        worst_skew = max(worst_skew, np.abs(N + N.T).max() / np.abs(out["C"]).max())
    record_error(name, "Bdot (finite diff.)", worst_fd, STATES)
    assert worst_fd < 1e-7
    assert worst_skew < 1e-10


@pytest.mark.parametrize("name", list(CASES))
def test_the_model_1_predicts_pinocchios_forward_dynamics(name, tasks, modules):
    """Under τ = J_Aᵀ (u − f) plus a null-space torque (1 − J_Aᵀ J̄ᵀ) τ_0, Pinocchio's
    forward dynamics give ẍ = J_A q̈ + J̇_A q̇ with B ẍ + C ẋ + μ_N + g = u − f (1), whatever
    τ_0."""
    task, fn = tasks[name], modules[name]["task_space_dynamics"]
    model, frame = task.robot.model, task.robot.frame_id
    data = model.createData()
    rng = np.random.default_rng(3)
    worst = 0.0
    for q, q_dot in random_states(name, 3):
        out = fn(q=q, q_dot=q_dot)
        u, f, tau_0 = (10 * rng.standard_normal(3), 10 * rng.standard_normal(3),
                       10 * rng.standard_normal(model.nv))
        J, J_bar = out["J_A"], reference(model, frame, q, q_dot).J_bar
        tau = J.T @ (u - f) + tau_0 - J.T @ (J_bar.T @ tau_0)
        q_ddot = pin.aba(model, data, q, q_dot, tau)
        x_ddot = J @ q_ddot + out["Jdot_qdot"]
        lhs = out["B"] @ x_ddot + out["C"] @ out["x_dot"] + out.get("mu_N", 0) + out["g"]
        worst = max(worst, rel_err(lhs, u - f))
    record_error(name, "model (1)", worst, STATES)
    assert worst < 1e-10


def random_inertias(model: pin.Model, rng: np.random.Generator) -> pin.Model:
    """A copy of ``model`` whose bodies have random physically consistent inertias."""
    other = model.copy()
    for i in range(1, model.njoints):
        mass = rng.uniform(0.5, 5.0)
        A = rng.standard_normal((3, 3))
        other.inertias[i] = pin.Inertia(mass, 0.2 * rng.standard_normal(3),
                                        0.05 * (A @ A.T + np.eye(3)))
    return other


def parameters(model: pin.Model) -> np.ndarray:
    return np.concatenate([model.inertias[i].toDynamicParameters()
                           for i in range(1, model.njoints)])


def test_the_regressor_is_the_model_12_for_random_parameters(tasks, modules):
    """Y(q, q̇, r, ṙ) π = B ṙ + C r + g (12) for random π (models with random inertias: B, C, g
    from Pinocchio for that model) and random r, ṙ (Slotine–Li: the Christoffel C multiplies
    r); at r = ẋ, ṙ = ẍ, Y = J_A⁻ᵀ computeJointTorqueRegressor(q, q̇, q̈)."""
    task, fn = tasks["ur5_parallel"], modules["ur5_parallel"]["task_space_regressor"]
    model, frame = task.robot.model, task.robot.frame_id
    data = model.createData()
    rng = np.random.default_rng(4)
    worst = worst_pin = 0.0
    for q, q_dot in random_states("ur5_parallel", 4):
        r, r_dot = rng.standard_normal(3), rng.standard_normal(3)
        Y = fn(q=q, q_dot=q_dot, r=r, r_dot=r_dot)["Y"]
        other = random_inertias(model, rng)
        ref = reference(other, frame, q, q_dot)
        worst = max(worst, rel_err(Y @ parameters(other), ref.B @ r_dot + ref.C @ r + ref.g))
        q_ddot = rng.standard_normal(3)
        x_dot, x_ddot = ref.J @ q_dot, ref.J @ q_ddot + ref.J_dot_q_dot
        Y_x = fn(q=q, q_dot=q_dot, r=x_dot, r_dot=x_ddot)["Y"]
        Y_q = pin.computeJointTorqueRegressor(model, data, q, q_dot, q_ddot)
        worst_pin = max(worst_pin, rel_err(Y_x, np.linalg.solve(ref.J.T, Y_q)))
    record_error("ur5_parallel", "regressor (12)", max(worst, worst_pin), STATES)
    assert worst < 1e-10 and worst_pin < 1e-10


@pytest.mark.parametrize("name", list(CASES))
def test_the_gravity_regressor_is_13(name, tasks, modules):
    """g_q = G_q θ (any n) and, for m = n, g = G θ = J_A⁻ᵀ g_q (13), θ = (m, m c) per body,
    for random inertias."""
    task, fn = tasks[name], modules[name]["gravity_regressor"]
    model, frame = task.robot.model, task.robot.frame_id
    rng = np.random.default_rng(5)
    worst = 0.0
    for q, q_dot in random_states(name, 5):
        out = fn(q=q)
        other = random_inertias(model, rng)
        theta = parameters(other).reshape(-1, 10)[:, :4].ravel()
        ref = reference(other, frame, q, q_dot)
        worst = max(worst, rel_err(out["G_q"] @ theta, ref.g_q))
        if model.nv == 3:
            worst = max(worst, rel_err(out["G"] @ theta, ref.g))
        else:
            assert "G" not in out
    record_error(name, "gravity regressor (13)", worst, STATES)
    assert worst < 1e-10


def test_a_redundant_arm_has_no_task_space_regressor(tasks):
    """For m < n, B = (J_A M⁻¹ J_Aᵀ)⁻¹ is rational in π: the task is refused naming the key."""
    task = dataclasses.replace(tasks["panda_parallel"],
                               functions=("task_space_regressor",))
    with pytest.raises(TaskError, match="codegen.functions.*not linear"):
        check_task(task)
    task = dataclasses.replace(tasks["panda_parallel"],
                               functions=("parallel_passivity_adaptive",))
    with pytest.raises(TaskError, match="nv = 3"):
        check_task(task)


def singular_configuration(model: pin.Model, frame: int) -> np.ndarray:
    """A UR5 (wrist locked) configuration where det J_A = 0, by bisection on q3 (the elbow)."""
    data = model.createData()

    def det(q3: float) -> float:
        q = np.array([UR5_REF[0], UR5_REF[1], q3])
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        return float(np.linalg.det(pin.getFrameJacobian(model, data, frame,
                                                        pin.LOCAL_WORLD_ALIGNED)[:3]))

    grid = np.linspace(-np.pi, np.pi, 721)
    values = [det(a) for a in grid]
    k = next(i for i in range(len(grid) - 1) if values[i] * values[i + 1] < 0)
    lo, hi = grid[k], grid[k + 1]
    for _ in range(60):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if det(lo) * det(mid) > 0 else (lo, mid)
    return np.array([UR5_REF[0], UR5_REF[1], (lo + hi) / 2])


def stretched_configuration(model: pin.Model, frame: int) -> np.ndarray:
    """A Panda configuration where J_A loses rank: planar (q1 = q3 = q5 = q7 = 0) at the largest
    distance from the shoulder (joint 2's origin, on joint 1's axis), by Newton on (q4, q6).
    There d = x − p_2 is orthogonal to every column of J_A (joints 2, 4, 6 by stationarity,
    joint 2 since it turns about p_2, the others move the point out of the arm's plane)."""
    data = model.createData()

    def gradient(q: np.ndarray) -> np.ndarray:
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        d = data.oMf[frame].translation - data.oMi[2].translation
        J = pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)[:3]
        return (J.T @ d)[[3, 5]]

    q = np.zeros(model.nq)
    q[3] = -0.5
    h = 1e-6
    for _ in range(8):
        H = np.column_stack([(gradient(q + h * e) - gradient(q - h * e)) / (2 * h)
                             for e in (np.eye(7)[3], np.eye(7)[5])])
        q[[3, 5]] -= np.linalg.solve(H, gradient(q))
    return q


def test_a_singular_J_A_is_refused_with_its_pivot(tasks, modules):
    """At det J_A = 0 (UR5, elbow): SINGULAR from task_space_dynamics, task_space_regressor and
    gravity_regressor; 0.05 rad away the pivot ratio is back above the near-singular
    threshold."""
    task, mod = tasks["ur5_parallel"], modules["ur5_parallel"]
    q = singular_configuration(task.robot.model, task.robot.frame_id)
    zero = np.zeros(3)
    calls = (("task_space_dynamics", dict(q=q, q_dot=zero)),
             ("task_space_regressor", dict(q=q, q_dot=zero, r=zero, r_dot=zero)),
             ("gravity_regressor", dict(q=q)))
    for fn, inputs in calls:
        with pytest.raises(StatusError, match="SINGULAR"):
            mod[fn](**inputs)
    away = mod["task_space_dynamics"](q=q + np.array([0, 0, 0.05]), q_dot=zero)
    assert away["pivot_ratio"].item() > 1e-6


def test_a_stretched_panda_is_refused_with_its_pivot(tasks, modules):
    """The Panda at its largest reach (planar): J_A has rank 2, SINGULAR; 0.1 rad away on
    the elbow it is regular again."""
    task, fn = tasks["panda_parallel"], modules["panda_parallel"]["task_space_dynamics"]
    q = stretched_configuration(task.robot.model, task.robot.frame_id)
    model, data = task.robot.model, task.robot.model.createData()
    pin.computeJointJacobians(model, data, q)
    J = pin.getFrameJacobian(model, data, task.robot.frame_id, pin.LOCAL_WORLD_ALIGNED)[:3]
    assert np.linalg.svd(J, compute_uv=False)[-1] < 1e-12
    with pytest.raises(StatusError, match="SINGULAR"):
        fn(q=q, q_dot=np.zeros(7))
    away = fn(q=q + 0.1 * np.eye(7)[3], q_dot=np.zeros(7))
    assert away["pivot_ratio"].item() > 1e-6
