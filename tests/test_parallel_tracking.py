"""Paper 002's tracking laws (derive/schemes/parallel_tracking.py) on the generated C.

Each law against an independent numpy implementation on Pinocchio's terms (random states and
inputs); the closed loops (18) and (32) on Pinocchio's forward dynamics (the null-space damping
of the Panda changes τ, not ẍ); the refusals; short closed loops at 1 kHz on a Pinocchio plant
pressing a tilted compliant plane f = k n nᵀ (x − x0) (unilateral), written here: the force
error vanishes and x settles at the equilibrium (44); the printed (42) read with
Δ = desired − actual diverges where the law as derived converges.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pytest
from test_task_space import (
    CASES,
    STATES,
    parameters,
    random_inertias,
    random_states,
    reference,
    singular_configuration,
)

from hybridgen.derive.robot import effort_limits, joint_damping
from hybridgen.runtime import InputError, StatusError

from conftest import record_error
from reference import rel_err

TASKS = tuple(CASES)  # the tasks and modules fixtures' (conftest)
ID_GAINS = {"m_d": 1.0, "k_P": 2500.0, "k_D": 100.0, "k_F": 0.5, "k_I": 20.0}
PB_GAINS = {"k_D": 200.0, "lambda_1": 40.0, "lambda_2": 0.04}
K_N = 2.0


def random_inputs(rng: np.random.Generator, x: np.ndarray, nv: int) -> dict[str, np.ndarray]:
    inputs = {"x_d": x + 0.02 * rng.standard_normal(3), "x_d_dot": rng.standard_normal(3),
              "x_d_ddot": rng.standard_normal(3), "f_d": 10 * rng.standard_normal(3),
              "f_meas": 10 * rng.standard_normal(3), "z": rng.standard_normal(3),
              "dt": np.array([1e-3])}
    if nv > 3:
        inputs["k_N"] = np.array([K_N])
    return inputs


def _gains(values: dict[str, float]) -> dict[str, np.ndarray]:
    return {k: np.array([v]) for k, v in values.items()}


def null_space_damping(ref, q_dot: np.ndarray) -> np.ndarray:
    """(1 − J_Aᵀ J̄ᵀ)(g_q − k_N q̇) (zero for m = n, where J_Aᵀ J̄ᵀ = 1)."""
    tau_0 = ref.g_q - K_N * q_dot
    return tau_0 - ref.J.T @ (ref.J_bar.T @ tau_0)


def numpy_inverse_dynamics(ref, q_dot, inp) -> tuple[np.ndarray, np.ndarray]:
    """(17), (19)–(21) with f = −f_meas, Δf = f_d − f: (u, a)."""
    g = {k: inp[k].item() for k in ID_GAINS}
    x_dot = ref.J @ q_dot
    delta_f = inp["f_d"] + (-inp["f_meas"])
    a = inp["x_d_ddot"] + (g["k_D"] * (inp["x_d_dot"] - x_dot) + g["k_P"] * (inp["x_d"] - ref.x)
                           + g["k_F"] * delta_f + g["k_I"] * inp["z"]) / g["m_d"]
    u = ref.B @ a + ref.C @ x_dot + ref.mu_N + ref.g - (-inp["f_meas"])
    return u, a


def numpy_reference(ref, q_dot, inp, sign: float = 1.0):
    """(42)–(43): r = ẋ_d + λ₁ Δx + λ₂ ∫Δf, ṙ = ẍ_d + λ₁ Δẋ + λ₂ Δf (sign = +1, Δ = desired −
    actual); sign = −1 is the printed (42)–(43) read with that Δ."""
    l1, l2 = sign * inp["lambda_1"].item(), sign * inp["lambda_2"].item()
    x_dot = ref.J @ q_dot
    r = inp["x_d_dot"] + l1 * (inp["x_d"] - ref.x) + l2 * inp["z"][:3]
    r_dot = inp["x_d_ddot"] + l1 * (inp["x_d_dot"] - x_dot) + l2 * (inp["f_d"] + (-inp["f_meas"]))
    return r, r_dot, x_dot - r


def numpy_passivity(ref, q_dot, inp, sign: float = 1.0) -> np.ndarray:
    """(28): u = B ṙ + C r + μ_N + g − k_D (ẋ − r) + f, f = −f_meas."""
    r, r_dot, e = numpy_reference(ref, q_dot, inp, sign)
    return (ref.B @ r_dot + ref.C @ r + ref.mu_N + ref.g - inp["k_D"].item() * e
            - (-inp["f_meas"]))


@pytest.mark.parametrize("name", list(CASES))
def test_inverse_dynamics_law_is_17_19_21_and_closes_the_loop_18(name, tasks, modules):
    """τ = J_Aᵀ u (+ null-space damping) against numpy; on Pinocchio's forward dynamics with
    the measured force acting on the robot, ẍ = a (18); the state update z + Δt Δf; the margin
    k_D k_F / (m_d k_I) − 1."""
    task, fn = tasks[name], modules[name]["parallel_inverse_dynamics"]
    model, frame = task.robot.model, task.robot.frame_id
    data = model.createData()
    rng = np.random.default_rng(11)
    worst = loop = 0.0
    limits = np.array(effort_limits(task))
    finite = np.isfinite(limits)
    for q, q_dot in random_states(name, 11):
        ref = reference(model, frame, q, q_dot)
        inp = {**random_inputs(rng, ref.x, model.nv), **_gains(ID_GAINS)}
        out = fn(q=q, q_dot=q_dot, **inp)
        u, a = numpy_inverse_dynamics(ref, q_dot, inp)
        tau = ref.J.T @ u + null_space_damping(ref, q_dot)
        worst = max(worst, rel_err(out["tau_unsaturated"], tau), rel_err(out["u"], u),
                    rel_err(out["a"], a))
        # z + Δt Δf, held per axis where the integral's own torque J_Aᵀ B k_I z / m_d would
        # exceed an effort limit and the step grows |z| (anti-windup, docs/safety.md)
        z_plus = inp["z"] + 1e-3 * (inp["f_d"] + (-inp["f_meas"]))
        per_z = ref.J.T @ ref.B * (ID_GAINS["k_I"] / ID_GAINS["m_d"])
        held = ((np.abs(per_z[finite] * z_plus) > limits[finite, None]).any(axis=0)
                & (np.abs(z_plus) > np.abs(inp["z"])))
        np.testing.assert_allclose(out["z_next"], np.where(held, inp["z"], z_plus), rtol=1e-14)
        q_ddot = pin.aba(model, data, q, q_dot, out["tau_unsaturated"] + ref.J.T @ (-inp["f_meas"]))
        loop = max(loop, rel_err(ref.J @ q_ddot + ref.J_dot_q_dot, out["a"]))
        assert out["gain_margin"].item() == pytest.approx(100.0 * 0.5 / 20.0 - 1, rel=1e-15)
    record_error(name, "parallel_inverse_dynamics", worst, STATES)
    record_error(name, "closed loop (18)", loop, STATES)
    assert worst < 1e-9 and loop < 1e-9


@pytest.mark.parametrize("name", list(CASES))
def test_passivity_law_is_28_42_43_and_closes_the_loop_32(name, tasks, modules):
    """τ against numpy; on the forward dynamics, e = ẋ − r obeys B ė + C e + k_D e = 0 (32)
    with ė = ẍ − ṙ; for the Panda a different k_N changes τ, not ẍ."""
    task, fn = tasks[name], modules[name]["parallel_passivity"]
    model, frame = task.robot.model, task.robot.frame_id
    data = model.createData()
    rng = np.random.default_rng(12)
    worst = loop = 0.0
    for q, q_dot in random_states(name, 12):
        ref = reference(model, frame, q, q_dot)
        inp = {**random_inputs(rng, ref.x, model.nv), **_gains(PB_GAINS)}
        out = fn(q=q, q_dot=q_dot, **inp)
        u = numpy_passivity(ref, q_dot, inp)
        r, r_dot, e = numpy_reference(ref, q_dot, inp)
        worst = max(worst, rel_err(out["tau_unsaturated"],
                                   ref.J.T @ u + null_space_damping(ref, q_dot)),
                    rel_err(out["r"], r), rel_err(out["r_dot"], r_dot), rel_err(out["e"], e))
        q_ddot = pin.aba(model, data, q, q_dot, out["tau_unsaturated"] + ref.J.T @ (-inp["f_meas"]))
        e_dot = ref.J @ q_ddot + ref.J_dot_q_dot - r_dot
        residual = ref.B @ e_dot + ref.C @ e + PB_GAINS["k_D"] * e
        loop = max(loop, np.linalg.norm(residual) / np.linalg.norm(PB_GAINS["k_D"] * e))
        if model.nv > 3:
            other = fn(q=q, q_dot=q_dot, **{**inp, "k_N": np.array([5 * K_N])})
            assert rel_err(other["tau_unsaturated"], out["tau_unsaturated"]) > 1e-4
            q_ddot2 = pin.aba(model, data, q, q_dot,
                              other["tau_unsaturated"] + ref.J.T @ (-inp["f_meas"]))
            assert rel_err(ref.J @ q_ddot2, ref.J @ q_ddot) < 1e-10
    record_error(name, "parallel_passivity", worst, STATES)
    record_error(name, "closed loop (32)", loop, STATES)
    assert worst < 1e-9 and loop < 1e-9



def regressor_columns(model: pin.Model, frame: int, q, q_dot, r, r_dot) -> np.ndarray:
    """Y column by column: the column of parameter j is B ṙ + C r + g of the model whose
    parameters are the unit vector e_j (everything is linear in π; Pinocchio does not need a
    physical inertia for crba, the Coriolis matrix and gravity)."""
    p = 10 * (model.njoints - 1)
    columns = []
    J = reference(model, frame, q, q_dot).J
    for j in range(p):
        unit = model.copy()
        pi = np.zeros(p)
        pi[j] = 1.0
        for i in range(1, model.njoints):
            unit.inertias[i] = pin.Inertia.FromDynamicParameters(pi[10 * (i - 1): 10 * i])
        data = unit.createData()
        M = pin.crba(unit, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        C_q = pin.computeCoriolisMatrix(unit, data, q, q_dot)
        g_q = pin.computeGeneralizedGravity(unit, data, q)
        pin.computeJointJacobiansTimeVariation(unit, data, q, q_dot)
        J_dot = pin.getFrameJacobianTimeVariation(unit, data, frame, pin.LOCAL_WORLD_ALIGNED)[:3]
        Jinv = np.linalg.inv(J)
        B = Jinv.T @ M @ Jinv
        C = Jinv.T @ (C_q - M @ Jinv @ J_dot) @ Jinv
        columns.append(B @ r_dot + C @ r + Jinv.T @ g_q)
    return np.column_stack(columns)


def test_adaptive_law_is_29_41(tasks, modules):
    """u = Y π̂ − k_D e + f (29) with Y π̂ = B̂ ṙ + Ĉ r + ĝ of a model with random inertias π̂,
    and π̂̇ = −Γ⁻¹ Yᵀ e (41) with Y built column by column from Pinocchio; z_next = z + Δt ż."""
    task, fn = tasks["ur5_parallel"], modules["ur5_parallel"]["parallel_passivity_adaptive"]
    model, frame = task.robot.model, task.robot.frame_id
    rng = np.random.default_rng(13)
    worst = 0.0
    for q, q_dot in random_states("ur5_parallel", 13, count=3):
        ref = reference(model, frame, q, q_dot)
        hat = random_inertias(model, rng)
        pi_hat = parameters(hat)
        A = rng.standard_normal((30, 30))
        Gamma = A @ A.T / 30 + np.eye(30)
        inp = {**random_inputs(rng, ref.x, 3), **_gains(PB_GAINS), "Gamma": Gamma}
        inp["z"] = np.concatenate([inp["z"], pi_hat])
        out = fn(q=q, q_dot=q_dot, **inp)
        r, r_dot, e = numpy_reference(ref, q_dot, inp)
        ref_hat = reference(hat, frame, q, q_dot)
        u = (ref_hat.B @ r_dot + ref_hat.C @ r + ref_hat.g - PB_GAINS["k_D"] * e
             - (-inp["f_meas"]))
        Y = regressor_columns(model, frame, q, q_dot, r, r_dot)
        pi_hat_dot = -np.linalg.solve(Gamma, Y.T @ e)
        z_next = np.concatenate([inp["z"][:3] + 1e-3 * (inp["f_d"] + (-inp["f_meas"])),
                                 pi_hat + 1e-3 * pi_hat_dot])
        worst = max(worst, rel_err(out["u"], u), rel_err(out["tau_unsaturated"], ref.J.T @ u),
                    rel_err(out["pi_hat_dot"], pi_hat_dot), rel_err(out["z_next"], z_next))
    record_error("ur5_parallel", "parallel_passivity_adaptive", worst, 3)
    assert worst < 1e-9


# --- refusals ------------------------------------------------------------------------------


def _safe(task, q, q_dot) -> np.ndarray:
    """g − D q̇, clipped to the effort limits (as every torque output)."""
    model = task.robot.model
    limit = np.array(effort_limits(task))
    return np.clip(pin.computeGeneralizedGravity(model, model.createData(), q)
                   - np.array(joint_damping(task)) * q_dot, -limit, limit)


def test_bad_gains_and_sample_times_are_refused_naming_the_input(tasks, modules):
    """Non-SPD Γ, a gain ≤ 0, Δt ≤ 0 or above DT_MAX = 0.01 s: INVALID_INPUT naming the input,
    τ_safe kept."""
    task, mod = tasks["ur5_parallel"], modules["ur5_parallel"]
    q, q_dot = random_states("ur5_parallel", 14, count=1)[0]
    ref = reference(task.robot.model, task.robot.frame_id, q, q_dot)
    rng = np.random.default_rng(14)
    plain = random_inputs(rng, ref.x, 3)
    base = {**plain, **_gains(PB_GAINS)}
    adaptive = {**base, "Gamma": np.eye(30), "z": np.zeros(33)}
    bad_gamma = np.eye(30)
    bad_gamma[4, 4] = -1.0
    cases = [("parallel_passivity_adaptive", adaptive, "Gamma", bad_gamma),
             ("parallel_passivity_adaptive", adaptive, "dt", np.array([0.0])),
             ("parallel_passivity", base, "dt", np.array([-1e-3])),
             ("parallel_passivity", base, "dt", np.array([0.02])),
             ("parallel_passivity", base, "lambda_2", np.array([-0.04])),
             ("parallel_inverse_dynamics", {**plain, **_gains(ID_GAINS)}, "k_I",
              np.array([0.0]))]
    for fn, inputs, port, bad in cases:
        mod[fn](q=q, q_dot=q_dot, **inputs)
        with pytest.raises(InputError, match=f"'{port}'") as info:
            mod[fn](q=q, q_dot=q_dot, **{**inputs, port: bad})
        np.testing.assert_allclose(info.value.kept["tau_safe"], _safe(task, q, q_dot),
                                   rtol=1e-12)


def test_a_singular_J_A_and_a_nonfinite_state_are_refused_with_the_safe_torque(tasks, modules):
    """At det J_A = 0: SINGULAR; a NaN in the state z: NONFINITE_INPUT naming z. Both keep
    τ_safe = g − D q̇ (the caller's state is an input: it stays as it was)."""
    task, mod = tasks["ur5_parallel"], modules["ur5_parallel"]
    q = singular_configuration(task.robot.model, task.robot.frame_id)
    q_dot = np.array([0.1, -0.2, 0.1])
    inputs = {**random_inputs(np.random.default_rng(15), np.zeros(3), 3), **_gains(ID_GAINS)}
    with pytest.raises(StatusError, match="SINGULAR") as info:
        mod["parallel_inverse_dynamics"](q=q, q_dot=q_dot, **inputs)
    np.testing.assert_allclose(info.value.kept["tau_safe"], _safe(task, q, q_dot), rtol=1e-12)
    q_ok = q + np.array([0.0, 0.0, 0.3])
    z = np.array([0.0, np.nan, 0.0])
    with pytest.raises(InputError, match="'z'") as err:
        mod["parallel_inverse_dynamics"](q=q_ok, q_dot=q_dot, **{**inputs, "z": z})
    np.testing.assert_allclose(err.value.kept["tau_safe"], _safe(task, q_ok, q_dot),
                               rtol=1e-12)
    assert np.isnan(z[1])


# --- closed loops on a compliant plane -----------------------------------------------------


@dataclass(frozen=True)
class Plane:
    """f (on the robot) = −k n nᵀ (x − x0) while nᵀ (x − x0) > 0 (pressed), else 0; n points
    into the environment."""

    n: np.ndarray
    x0: np.ndarray
    k: float

    def force_on_robot(self, x: np.ndarray) -> np.ndarray:
        depth = float(self.n @ (x - self.x0))
        return -self.k * depth * self.n if depth > 0 else np.zeros(3)


def simulate(task, plane: Plane, law: Callable, q0: np.ndarray, z0: np.ndarray,
             steps: int, dt: float = 1e-3, substeps: int = 4, model: pin.Model | None = None):
    """Zero-order-hold control at 1/dt, RK4 of Pinocchio's forward dynamics (of ``model``,
    default the task's) with the plane's force at the task point.
    ``law(q, q_dot, f_meas, z) -> (tau, z_next)``. Returns the positions and measured forces
    at the samples."""
    model = model if model is not None else task.robot.model
    frame = task.robot.frame_id
    data = model.createData()

    def position_and_jacobian(q):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        return (data.oMf[frame].translation.copy(),
                pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)[:3])

    def acceleration(q, v, tau):
        x, J = position_and_jacobian(q)
        return pin.aba(model, data, q, v, tau + J.T @ plane.force_on_robot(x))

    q, v, z = q0.copy(), np.zeros(model.nv), z0.copy()
    xs, fs = [], []
    h = dt / substeps
    for _ in range(steps):
        x, _ = position_and_jacobian(q)
        f_meas = plane.force_on_robot(x)
        xs.append(x)
        fs.append(f_meas)
        tau, z = law(q, v, f_meas, z)
        for _ in range(substeps):
            k1v, k1a = v, acceleration(q, v, tau)
            q2, v2 = pin.integrate(model, q, 0.5 * h * k1v), v + 0.5 * h * k1a
            k2v, k2a = v2, acceleration(q2, v2, tau)
            q3, v3 = pin.integrate(model, q, 0.5 * h * k2v), v + 0.5 * h * k2a
            k3v, k3a = v3, acceleration(q3, v3, tau)
            q4, v4 = pin.integrate(model, q, h * k3v), v + h * k3a
            k4v, k4a = v4, acceleration(q4, v4, tau)
            q = pin.integrate(model, q, h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v))
            v = v + h / 6 * (k1a + 2 * k2a + 2 * k3a + k4a)
    return np.array(xs), np.array(fs)


def _scene(task, q0: np.ndarray, k: float):
    """A plane tilted from the world vertical through the frame's start position, a desired
    point 1 cm along the plane and 5 mm behind it, f_d = 10 N along n."""
    model, frame = task.robot.model, task.robot.frame_id
    x_start = reference(model, frame, q0, np.zeros(model.nv)).x
    n = np.array([0.2, -0.1, -1.0])
    n /= np.linalg.norm(n)
    t = np.cross(n, [1.0, 0.0, 0.0])
    t /= np.linalg.norm(t)
    plane = Plane(n, x_start, k)
    x_d = x_start + 0.01 * t + 0.005 * n
    return plane, x_d, 10.0 * n


def _equilibrium_44(plane: Plane, x_d: np.ndarray) -> np.ndarray:
    """x_e of (44), m: (1 - n n^T) x_d + n n^T (f_d / k + x0) for _scene's f_d (10 N along n)."""
    n = plane.n
    return x_d - n * (n @ x_d) + n * (10.0 / plane.k + n @ plane.x0)


def _regulate(task, fn, gains: dict[str, float], steps: int):
    """The generated parallel law ``fn`` with ``gains`` regulating to _scene's x_d, f_d on its
    plane (k = 1e4 N/m, the normal unknown to the law) from CASES' q0 at rest, ``steps``
    samples of 1 ms: (f_d (3, N), x_e of (44) (3, m), positions (steps x 3, m), measured
    forces (steps x 3, N))."""
    q0 = CASES[task.name][0]
    plane, x_d, f_d = _scene(task, q0, 1e4)
    fixed = {"x_d": x_d, "x_d_dot": np.zeros(3), "x_d_ddot": np.zeros(3), "f_d": f_d,
             "dt": np.array([1e-3]), **_gains(gains)}
    if task.robot.nv > 3:
        fixed["k_N"] = np.array([K_N])

    def law(q, v, f_meas, z):
        out = fn(q=q, q_dot=v, f_meas=-f_meas, z=z, **fixed)
        return out["tau"], out["z_next"]

    xs, fs = simulate(task, plane, law, q0, np.zeros(3), steps)
    return f_d, _equilibrium_44(plane, x_d), xs, fs


@pytest.mark.parametrize("name", list(CASES))
def test_inverse_dynamics_law_regulates_the_force_and_settles_at_44(name, tasks, modules):
    """400 ms at 1 kHz, k = 1e4 N/m, plane normal unknown to the law: Δf → 0 and x → x_e of
    (44): (1 − n nᵀ) x_d + n nᵀ (f_d / k + x0)."""
    f_d, x_e, xs, fs = _regulate(tasks[name], modules[name]["parallel_inverse_dynamics"],
                                 ID_GAINS, 400)
    force_error = np.linalg.norm(f_d + fs[-1])
    position_error = np.linalg.norm(xs[-1] - x_e)
    record_error(name, "ID loop |df| N", force_error, 1)
    record_error(name, "ID loop |x - x_e| m", position_error, 1)
    assert np.linalg.norm(f_d + fs[100]) > 0.5  # the force was not there from the start
    assert force_error < 0.01 and position_error < 1e-5


@pytest.mark.parametrize("name", list(CASES))
def test_passivity_law_regulates_the_force_and_settles_at_44(name, tasks, modules):
    """(28) with (42)–(43) as derived, k = 1e4 N/m: Δf → 0 and x → (44) within 800 ms (after
    an overshoot: x_d is 5 mm behind the plane)."""
    f_d, x_e, xs, fs = _regulate(tasks[name], modules[name]["parallel_passivity"], PB_GAINS,
                                 800)
    record_error(name, "PB loop |df| N", np.linalg.norm(f_d + fs[-1]), 1)
    record_error(name, "PB loop |x - x_e| m", np.linalg.norm(xs[-1] - x_e), 1)
    assert np.linalg.norm(f_d + fs[-1]) < 0.01 and np.linalg.norm(xs[-1] - x_e) < 1e-6


def test_the_printed_42_with_delta_desired_minus_actual_diverges(tasks):
    """The printed r = ẋ_d − λ₁Δx − λ₂∫Δf, ṙ = ẍ_d − λ₁Δẋ − λ₂Δf read with Δ = desired − actual
    (numpy, the gains with which the derived law converges above) drives the UR5's position
    error away (about e^{λ₁ t}, torque clipped to the effort limits): 19 times the initial
    1 cm within 100 ms, off the plane."""
    task = tasks["ur5_parallel"]
    model, frame = task.robot.model, task.robot.frame_id
    q0 = CASES["ur5_parallel"][0]
    plane, x_d, f_d = _scene(task, q0, 1e4)
    fixed = {"x_d": x_d, "x_d_dot": np.zeros(3), "x_d_ddot": np.zeros(3), "f_d": f_d,
             **_gains(PB_GAINS)}
    limit = np.array(effort_limits(task))

    def printed(q, v, f_meas, z):
        ref = reference(model, frame, q, v)
        u = numpy_passivity(ref, v, {**fixed, "f_meas": -f_meas, "z": z}, sign=-1.0)
        return np.clip(ref.J.T @ u, -limit, limit), z + 1e-3 * (f_d + f_meas)

    x_e = _equilibrium_44(plane, x_d)
    xs, fs = simulate(task, plane, printed, q0, np.zeros(3), 100)
    start = np.linalg.norm(xs[0] - x_e)
    assert not fs[-1].any()  # it has left the plane
    record_error("ur5_parallel", "printed (42) growth", np.linalg.norm(xs[-1] - x_e) / start, 1)
    assert np.linalg.norm(xs[-1] - x_e) > 10 * start


def test_the_margin_of_the_inverse_dynamics_law_separates_stable_from_unstable(tasks, modules):
    """gain_margin = k_D k_F / (m_d k_I) − 1: > 0 makes (27) Hurwitz for every k (roots checked
    on k = 1 ... 1e8), < 0 makes it unstable for k > k_D k_P / (m_d k_I − k_D k_F). On the UR5
    at k = 1e4 N/m (m_d = 1, k_P = 400, k_D = 40, k_F = 0.5): k_I = 10 (margin +1, generated)
    regulates the force within 800 ms; k_I = 30 (margin −1/3, unstable above k = 1600) is
    refused by the generated law (INVALID_INPUT naming gain_margin, τ_safe kept), and the same
    law in numpy oscillates with a growing amplitude (5.3/s) until it bounces off the plane."""
    task, fn = tasks["ur5_parallel"], modules["ur5_parallel"]["parallel_inverse_dynamics"]
    model, frame = task.robot.model, task.robot.frame_id
    q0 = CASES["ur5_parallel"][0]
    plane, x_d, f_d = _scene(task, q0, 1e4)
    gains = {"m_d": 1.0, "k_P": 400.0, "k_D": 40.0, "k_F": 0.5}
    limit = np.array(effort_limits(task))
    tails = {}
    for k_I in (10.0, 30.0):
        margin = gains["k_D"] * gains["k_F"] / (gains["m_d"] * k_I) - 1
        stiffness = np.logspace(0, 8, 33)
        unstable = [k for k in stiffness if np.roots(
            [gains["m_d"], gains["k_D"], gains["k_P"] + gains["k_F"] * k, k_I * k]).real.max() > 0]
        fixed = {"x_d": x_d, "x_d_dot": np.zeros(3), "x_d_ddot": np.zeros(3), "f_d": f_d,
                 "dt": np.array([1e-3]), **_gains({**gains, "k_I": k_I})}
        if margin > 0:
            assert not unstable

            def law(q, v, f_meas, z, fixed=fixed, margin=margin):
                out = fn(q=q, q_dot=v, f_meas=-f_meas, z=z, **fixed)
                assert out["gain_margin"].item() == pytest.approx(margin, rel=1e-14)
                return out["tau"], out["z_next"]
        else:
            threshold = gains["k_D"] * gains["k_P"] / (gains["m_d"] * k_I
                                                       - gains["k_D"] * gains["k_F"])
            assert unstable and min(unstable) > threshold
            assert all(k in unstable for k in stiffness if k > 1.01 * threshold)
            with pytest.raises(InputError, match="gain_margin") as info:
                fn(q=q0, q_dot=np.zeros(3), f_meas=np.zeros(3), z=np.zeros(3), **fixed)
            np.testing.assert_allclose(info.value.kept["tau_safe"], _safe(task, q0, np.zeros(3)),
                                       rtol=1e-12, atol=1e-12)

            def law(q, v, f_meas, z, fixed=fixed):
                ref = reference(model, frame, q, v)
                u, _ = numpy_inverse_dynamics(ref, v, {**fixed, "f_meas": -f_meas, "z": z})
                return np.clip(ref.J.T @ u, -limit, limit), z + 1e-3 * (f_d + f_meas)

        _, fs = simulate(task, plane, law, q0, np.zeros(3), 800)
        tails[k_I] = np.linalg.norm(f_d + fs[700:], axis=1).max()
    record_error("ur5_parallel", "margin +1: |df| N", tails[10.0], 1)
    record_error("ur5_parallel", "margin -1/3: |df| N", tails[30.0], 1)
    assert tails[10.0] < 0.05 and tails[30.0] > 10.0


def test_adaptive_law_decreases_V_with_an_unknown_payload(tasks, modules):
    """Plant: the UR5 with 0.5 kg at tool0 that π̂(0) (the nominal model) does not know; on the
    plane (k = 1e4 N/m), Γ = 1: V = eᵀ B e / 2 + π̃ᵀ Γ π̃ / 2 (B of the plant, π̃ = π̂ − π) does
    not increase at any of 600 samples (V̇ = −k_D |e|², the measured force cancelled) and
    falls to under half its start value. The proof is in continuous time: at 1 kHz a fast
    adaptation Γ = 0.01 (Γ⁻¹ = 100) makes V grow above its start value instead."""
    task, fn = tasks["ur5_parallel"], modules["ur5_parallel"]["parallel_passivity_adaptive"]
    model, frame = task.robot.model, task.robot.frame_id
    plant = model.copy()
    tool = model.frames[frame]
    payload = pin.Inertia(0.5, np.array([0.0, 0.0, 0.05]), 1e-3 * np.eye(3))
    plant.inertias[tool.parentJoint] = (plant.inertias[tool.parentJoint]
                                        + tool.placement.act(payload))
    pi_plant = parameters(plant)
    q0 = CASES["ur5_parallel"][0]
    plane, x_d, f_d = _scene(task, q0, 1e4)
    V: dict[float, list[float]] = {}
    for gamma in (1.0, 0.01):
        Gamma = gamma * np.eye(30)
        fixed = {"x_d": x_d, "x_d_dot": np.zeros(3), "x_d_ddot": np.zeros(3), "f_d": f_d,
                 "dt": np.array([1e-3]), **_gains(PB_GAINS), "Gamma": Gamma}
        V[gamma] = []

        def law(q, v, f_meas, z, fixed=fixed, Gamma=Gamma, values=V[gamma]):
            out = fn(q=q, q_dot=v, f_meas=-f_meas, z=z, **fixed)
            e, pi_tilde = out["e"], z[3:] - pi_plant
            values.append(0.5 * e @ reference(plant, frame, q, v).B @ e
                          + 0.5 * pi_tilde @ Gamma @ pi_tilde)
            return out["tau"], out["z_next"]

        try:
            simulate(task, plane, law, q0, np.concatenate([np.zeros(3), parameters(model)]),
                     600, model=plant)
        except StatusError as err:  # the fast adaptation diverges into a singularity: there
            # its 1/ratio law (2.9e5 N m, SATURATED since tick ~70) is refused below 1e-3
            assert gamma == 0.01 and "SINGULAR" in str(err), (gamma, err)
    slow, fast = V[1.0], V[0.01]
    record_error("ur5_parallel", "adaptive: max dV / V0", np.diff(slow).max() / slow[0], 1)
    assert np.diff(slow).max() <= 0 and slow[-1] < 0.5 * slow[0]
    assert fast[-1] > fast[0]


def test_the_null_space_gravity_torque_keeps_the_pandas_self_motion_at_rest(tasks, modules):
    """Inverse-dynamics law on the Panda pressing the plane: with τ_N = (1 − J_Aᵀ J̄ᵀ)(g_q −
    k_N q̇) the joints come to rest (|q̇| < 0.01 rad/s after 400 ms); without its gravity part
    (the same τ minus (1 − J_Aᵀ J̄ᵀ) g_q) the self-motion sags under gravity (|q̇| > 1 rad/s),
    while the task-space loop is the same in both."""
    task, fn = tasks["panda_parallel"], modules["panda_parallel"]["parallel_inverse_dynamics"]
    model, frame = task.robot.model, task.robot.frame_id
    q0 = CASES["panda_parallel"][0]
    plane, x_d, f_d = _scene(task, q0, 1e4)
    fixed = {"x_d": x_d, "x_d_dot": np.zeros(3), "x_d_ddot": np.zeros(3), "f_d": f_d,
             "dt": np.array([1e-3]), "k_N": np.array([K_N]), **_gains(ID_GAINS)}
    speeds: dict[bool, list[float]] = {True: [], False: []}
    for with_gravity in (True, False):
        def law(q, v, f_meas, z, with_gravity=with_gravity):
            out = fn(q=q, q_dot=v, f_meas=-f_meas, z=z, **fixed)
            speeds[with_gravity].append(float(np.linalg.norm(v)))
            if with_gravity:
                return out["tau"], out["z_next"]
            ref = reference(model, frame, q, v)
            g_N = ref.g_q - ref.J.T @ (ref.J_bar.T @ ref.g_q)
            return out["tau_unsaturated"] - g_N, out["z_next"]

        simulate(task, plane, law, q0, np.zeros(3), 400)
    record_error("panda_parallel", "self-motion |q_dot| rad/s", speeds[True][-1], 1)
    assert speeds[True][-1] < 0.01 and speeds[False][-1] > 1.0
