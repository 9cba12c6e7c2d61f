"""Paper 002 (Siciliano), Sec. 5, on the generated C: the regulators (48), (48) + (66) and
(69) with (68), (70), (83) against an independent numpy implementation on Pinocchio's x, J_A,
g(q), M and joint-torque regressor; the gravity regressor (13) against Pinocchio with random
parameters; the filter initialisation that makes (71) hold (and the printed one that does not);
the margin of (80); the refusals; and closed loops at 1 kHz on a Pinocchio aba plant pressing a
unilateral elastic plane f = k n nᵀ (x − x_0), which reach the equilibrium (44), (47) (and (64)
with a gravity error, removed by the adaptive law). Parametrised by task name only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as cs
import numpy as np
import pinocchio as pin
import pytest

from hybridgen.derive.robot import SymbolicRobot, effort_limits, joint_damping
from hybridgen.derive.schemes.parallel_regulation import DT_MAX
from hybridgen.derive.task_space import joint_gravity_regressor as gravity_regressor
from hybridgen.runtime import InputError, StatusError
from hybridgen.runtime.core.contract import NEAR_SINGULAR_THRESHOLD

from conftest import record_error
from reference import rel_err

Q_REF = {"ur5_parallel": np.array([0.3, -1.6, 1.6]),
         "panda_parallel": np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])}
TASKS = list(Q_REF)
STATES = 20
GAINS = dict(k_P=2000.0, k_D=200.0, k_F=1.0, k_I=10.0)
FILTER = dict(alpha=200.0, beta=200.0)
D_N = 5.0
DT = 1e-3


# --- the independent reference ----------------------------------------------------------------


@dataclass
class Terms:
    """Pinocchio's x (3), J_A (3 x nv), g (nv), M (nv x nv), G (nv x 4 nb) at q."""

    x: np.ndarray
    J: np.ndarray
    g: np.ndarray
    M: np.ndarray
    G: np.ndarray

    @property
    def redundant(self) -> bool:
        return self.J.shape[1] > 3

    def jbar_t(self, Y: np.ndarray) -> np.ndarray:
        """J̄ᵀ Y: J⁻ᵀ Y (square), (J M⁻¹ Jᵀ)⁻¹ J M⁻¹ Y (redundant)."""
        if not self.redundant:
            return np.linalg.solve(self.J.T, Y)
        JMi = self.J @ np.linalg.inv(self.M)
        return np.linalg.solve(JMi @ self.J.T, JMi @ Y)

    def null_damping(self, k_N: float, w: np.ndarray) -> np.ndarray:
        Mi = np.linalg.inv(self.M)
        Jbar = Mi @ self.J.T @ np.linalg.inv(self.J @ Mi @ self.J.T)
        N = np.eye(len(w)) - Jbar @ self.J
        return -k_N * N.T @ N @ w


def terms(model: pin.Model, frame: int, q: np.ndarray) -> Terms:
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    J = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)[:3]
    zero = np.zeros(model.nv)
    Y = pin.computeJointTorqueRegressor(model, data, q, zero, zero)
    G = np.hstack([Y[:, 10 * i: 10 * i + 4] for i in range(model.nv)])
    return Terms(data.oMf[frame].translation.copy(), J.copy(),
                 pin.computeGeneralizedGravity(model, data, q).copy(),
                 pin.crba(model, data, q).copy(), G)


def theta_of(model: pin.Model) -> np.ndarray:
    """θ (13): m, m c per body, in joint order."""
    return np.concatenate([model.inertias[j].toDynamicParameters()[:4]
                           for j in range(1, model.njoints)])


def reference_law(kind: str, t: Terms, inp: dict, g_hat_q: np.ndarray | None = None,
                  limits: np.ndarray | None = None, pivot: float = 1.0) -> dict:
    """The paper's law in numpy: (48), (48) + (66), or (69) with (68), (70), (83). The adaptive
    estimate θ̂ is held where ``pivot`` (the call's pivot ratio) is below
    NEAR_SINGULAR_THRESHOLD or τ exceeds ``limits`` (derive.robot.adaptation_gate)."""
    kP, kD, kF, kI = (inp[k].item() for k in ("k_P", "k_D", "k_F", "k_I"))
    z, dt = inp["z"], inp["dt"].item()
    delta_f = inp["f_d"] - inp["f_meas"]  # f = f_meas
    iota = z[:3]
    out: dict[str, np.ndarray] = {"delta_f": delta_f, "x": t.x}
    if kind == "parallel_output_feedback":
        alpha, beta = inp["alpha"].item(), inp["beta"].item()
        chi, phi = z[3:6], z[6:9]
        vel = beta * (t.x - chi)
        k_phi = kD * kI / kP
        g_hat_q = t.g
        a = np.exp(-alpha * dt)
        z_next = [iota + dt * delta_f, t.x + a * (chi - t.x),
                  a * phi + beta / alpha * (1 - a) * delta_f]
        w = None
        if t.redundant:
            w = beta * (inp["q"] - z[9:])
            z_next.append(inp["q"] + a * (z[9:] - inp["q"]))
        extra = -k_phi * phi
        out.update(v=vel, k_phi=np.array([k_phi]),
                   gain_margin=np.array([gain_margin(inp)]))
    else:
        vel = t.J @ inp["q_dot"]
        w = inp["q_dot"] if t.redundant else None
        extra = 0.0
        if kind == "parallel_pid":
            assert g_hat_q is not None
            z_next = [iota + dt * delta_f]
        else:
            theta = z[3:]
            g_hat_q = t.G @ theta
            s = vel - inp["delta"].item() * (inp["x_d"] - t.x + kI / kP * iota)
            theta_dot = -t.jbar_t(t.G).T @ s / inp["nu"].item()
            z_next = [iota + dt * delta_f, theta + dt * theta_dot]
    u_free = (kP * (inp["x_d"] - t.x) - kD * vel + inp["f_d"] + kF * delta_f + kI * iota
              + extra)
    tau = t.J.T @ u_free + g_hat_q
    if w is not None:
        tau = tau + t.null_damping(inp["k_N"].item(), w)
    if kind == "parallel_pid_adaptive_gravity" and (
            pivot < NEAR_SINGULAR_THRESHOLD
            or (limits is not None and (np.abs(tau) > limits).any())):
        z_next[1] = z[3:]
    out.update(tau=tau, u=u_free + t.jbar_t(g_hat_q), z_next=np.concatenate(z_next))
    return out


def gain_margin(inp: dict) -> float:
    """min(β k_D / k_P − 1, α k_P (1 + k_F) / (β k_D k_I) − 1): the conditions of (80)."""
    kP, kD, kF, kI, alpha, beta = (inp[k].item() for k in ("k_P", "k_D", "k_F", "k_I",
                                                           "alpha", "beta"))
    return min(beta * kD / kP - 1, alpha * kP * (1 + kF) / (beta * kD * kI) - 1)


def random_inputs(kind: str, task, rng: np.random.Generator, q: np.ndarray) -> dict:
    nv = task.robot.nv
    r = 4 * nv
    inp = dict(q=q, q_dot=rng.standard_normal(nv), x_d=rng.uniform(-1, 1, 3),
               f_d=10 * rng.standard_normal(3), f_meas=10 * rng.standard_normal(3),
               dt=one(rng.uniform(1e-4, DT_MAX)), k_P=one(rng.uniform(500, 3000)),
               k_D=one(rng.uniform(50, 300)), k_F=one(rng.uniform(0.1, 2)),
               k_I=one(rng.uniform(1, 30)))
    if nv > 3:
        inp["k_N"] = one(rng.uniform(1, 10))
    if kind == "parallel_pid":
        inp["z"] = rng.standard_normal(3)
        inp["theta_hat"] = theta_of(task.robot.model) * rng.uniform(0.5, 1.5, r)
    elif kind == "parallel_pid_adaptive_gravity":
        inp["z"] = np.concatenate([rng.standard_normal(3),
                                   theta_of(task.robot.model) * rng.uniform(0.5, 1.5, r)])
        inp.update(nu=one(rng.uniform(0.01, 1)), delta=one(rng.uniform(0.5, 10)))
    else:
        inp["z"] = np.concatenate([rng.standard_normal(3), rng.uniform(-1, 1, 3),
                                   10 * rng.standard_normal(3)]
                                  + ([q + 0.01 * rng.standard_normal(nv)] if nv > 3 else []))
        inp.update(alpha=one(rng.uniform(10, 500)), beta=one(rng.uniform(10, 500)))
        while gain_margin(inp) <= 0:  # inside the region of (80)
            inp.update(alpha=one(rng.uniform(10, 500)), beta=one(rng.uniform(10, 500)))
    return inp


def random_q(task, rng: np.random.Generator, name: str) -> np.ndarray:
    return Q_REF[name] + rng.uniform(-0.5, 0.5, task.robot.nv)


# --- the laws against the reference -----------------------------------------------------------

LAWS = ("parallel_pid", "parallel_pid_adaptive_gravity", "parallel_output_feedback")


@pytest.mark.parametrize("kind", LAWS)
@pytest.mark.parametrize("name", TASKS)
def test_law_matches_numpy_on_pinocchio(name, kind, tasks, modules):
    """τ, z_next, u, x, Δf (and v, k_φ, gain_margin) of each law equal the numpy implementation of
    the paper's law on Pinocchio's terms at seeded random states, 1e-9. For parallel_pid the
    estimate θ̂ is random: ĝ(q) = G θ̂ is then the gravity of a model with those parameters."""
    task, fn = tasks[name], modules[name][kind]
    model, frame = task.robot.model, task.robot.frame_id
    rng = np.random.default_rng(12)
    worst = 0.0
    for _ in range(STATES):
        q = random_q(task, rng, name)
        inp = random_inputs(kind, task, rng, q)
        t = terms(model, frame, q)
        g_hat = None
        if kind == "parallel_pid":
            g_hat = t.G @ inp["theta_hat"]
        out = fn(**inp)
        ref = reference_law(kind, t, inp, g_hat, np.array(effort_limits(task)),
                            out["pivot_ratio"].item())
        for key, value in ref.items():
            err = rel_err(out[key] if key != "tau" else out["tau_unsaturated"], value)
            worst = max(worst, err)
            assert err < 1e-9, (key, err)
    record_error(name, kind, worst, STATES)


@pytest.mark.parametrize("name", TASKS)
def test_gravity_regressor_matches_pinocchio_with_random_parameters(name, tasks):
    """g(q) = G(q) θ (13) with θ = (m, m c) per body of random inertias, against Pinocchio's
    computeGeneralizedGravity of the model carrying them; and the derived G against Pinocchio's
    joint-torque regressor columns."""
    task = tasks[name]
    robot = task.robot
    qs = cs.SX.sym("q", robot.nq)
    G_fn = cs.Function("G", [qs], [gravity_regressor(SymbolicRobot(robot, qs))])
    rng = np.random.default_rng(5)
    model = robot.model.copy()
    worst = 0.0
    for _ in range(STATES):
        for j in range(1, model.njoints):
            model.inertias[j] = pin.Inertia.Random()
        q = random_q(task, rng, name)
        G_sym = np.array(G_fn(q))
        g = pin.computeGeneralizedGravity(model, model.createData(), q)
        worst = max(worst, rel_err(G_sym @ theta_of(model), g),
                    rel_err(G_sym, terms(robot.model, robot.frame_id, q).G))
    record_error(name, "gravity regressor (13)", worst, STATES)
    assert worst < 1e-12


@pytest.mark.parametrize("name", TASKS)
def test_the_model_parameters_give_perfect_gravity_compensation(name, tasks, modules):
    """θ̂ = the URDF's θ: at rest with no error and f_d = f_meas = 0, τ = g(q) exactly."""
    task, fn = tasks[name], modules[name]["parallel_pid"]
    q = Q_REF[name]
    t = terms(task.robot.model, task.robot.frame_id, q)
    nv = task.robot.nv
    out = fn(q=q, q_dot=np.zeros(nv), x_d=t.x, f_d=np.zeros(3), f_meas=np.zeros(3),
             z=np.zeros(3), dt=one(DT), theta_hat=theta_of(task.robot.model),
             **_scalars(GAINS), **({"k_N": one(D_N)} if nv > 3 else {}))
    assert rel_err(out["tau"], t.g) < 1e-12


def _scalars(d: dict) -> dict:
    return {k: one(v) for k, v in d.items()}


def one(x: float) -> np.ndarray:
    """A scalar port's value (shape (1,))."""
    return np.array([float(x)])


# --- (71) and its initialisation --------------------------------------------------------------


@pytest.mark.parametrize("name", TASKS)
def test_filter_initialisation_makes_71_hold_at_every_tick(name, tasks, modules):
    """Along a seeded joint path with f_meas = K (x − x_0): e = −α φ + β Δf + K v stays 0 to
    1e-12 from z0 of parallel_output_feedback_init (φ(0) = (β/α) Δf(0)), while the printed
    φ(0) = β Δf(0) leaves e_k = aᵏ β (1 − α) Δf(0), a = exp(−α dt): (71) fails (erratum)."""
    task, mod = tasks[name], modules[name]
    robot = task.robot
    rng = np.random.default_rng(7)
    q0 = Q_REF[name]
    n = np.array([0.3, -0.2, -1.0])
    n /= np.linalg.norm(n)
    k = 1e4
    x_first = terms(robot.model, robot.frame_id, q0).x
    x0 = x_first - 0.002 * n
    K = k * np.outer(n, n)
    f_d = 10 * n
    base = dict(x_d=x_first, f_d=f_d, dt=one(DT), **_scalars(GAINS),
                **({"k_N": one(D_N)} if robot.nv > 3 else {}))
    alpha, beta = 150.0, 90.0
    filt = dict(alpha=one(alpha), beta=one(beta))
    f_meas0 = K @ (x_first - x0)
    z_good = mod["parallel_output_feedback_init"](q=q0, f_d=f_d, f_meas=f_meas0, **filt)["z0"]
    z_printed = z_good.copy()
    z_printed[6:9] = beta * (f_d - f_meas0)
    a = np.exp(-alpha * DT)
    e_printed0 = beta * (1 - alpha) * (f_d - f_meas0)
    q = q0.copy()
    worst = 0.0
    for step in range(50):
        f_meas = K @ (terms(robot.model, robot.frame_id, q).x - x0)
        outs = []
        for z in (z_good, z_printed):
            outs.append(mod["parallel_output_feedback"](q=q, q_dot=np.zeros(robot.nv),
                                                        f_meas=f_meas, z=z, **base, **filt))
        e_good, e_printed = (-alpha * z[6:9] + beta * o["delta_f"] + K @ o["v"]
                             for z, o in zip((z_good, z_printed), outs, strict=True))
        worst = max(worst, np.linalg.norm(e_good) / (beta * np.linalg.norm(f_d - f_meas0)))
        np.testing.assert_allclose(e_printed, a ** step * e_printed0, rtol=1e-6,
                                   atol=1e-9 * np.linalg.norm(e_printed0))
        z_good, z_printed = outs[0]["z_next"], outs[1]["z_next"]
        q = q + 0.002 * rng.standard_normal(robot.nv)
    assert worst < 1e-12
    record_error(name, "(71) with the corrected phi(0)", worst, 50)


def test_init_helper_matches_the_rule(tasks, modules):
    """z0 = (0, x(q), (β/α)(f_d − f_meas)[, q])."""
    for name in TASKS:
        task, fn = tasks[name], modules[name]["parallel_output_feedback_init"]
        q = Q_REF[name]
        f_d, f_meas = np.array([1.0, 2.0, 3.0]), np.array([-0.5, 0.2, 4.0])
        z0 = fn(q=q, f_d=f_d, f_meas=f_meas, alpha=one(4.0), beta=one(3.0))["z0"]
        x = terms(task.robot.model, task.robot.frame_id, q).x
        expected = np.concatenate([np.zeros(3), x, 0.75 * (f_d - f_meas)]
                                  + ([q] if task.robot.nv > 3 else []))
        np.testing.assert_allclose(z0, expected, rtol=1e-14, atol=1e-15)


# --- the margin of (80) -----------------------------------------------------------------------


def _vdot_form(B: np.ndarray, n: np.ndarray, k: float, kP: float, kD: float, kF: float,
               kI: float, alpha: float, beta: float) -> np.ndarray:
    """−(Hᵀ S + S H)/2 of (77)–(82) at C = 0 (10 x 10), with (83)."""
    kFp, r1, r2 = 1 + kF, kI / (1 + kF), kD / kP
    kphi = r2 * kI
    Bi, I3, O3 = np.linalg.inv(B), np.eye(3), np.zeros((3, 3))
    col = n.reshape(3, 1)
    H = np.block([[O3, -kP * Bi, kD * Bi, -Bi @ col],
                  [I3, O3, O3, np.zeros((3, 1))],
                  [-beta * I3, O3, -alpha * I3, np.zeros((3, 1))],
                  [k * kFp * col.T, k * kI * col.T, k * kphi * col.T, np.zeros((1, 1))]])
    S = np.block([[B, r1 * B, r1 * r2 * B, np.zeros((3, 1))],
                  [r1 * B, kP * I3, O3, np.zeros((3, 1))],
                  [r1 * r2 * B, O3, kD / beta * I3, np.zeros((3, 1))],
                  [np.zeros((1, 9)), np.array([[1 / (kFp * k)]])]])
    return -(H.T @ S + S @ H) / 2


def test_output_feedback_margin_is_necessary_for_the_certificate_80(tasks, modules):
    """For seeded gains: gain_margin > 0 ⇔ −V̇′ form ⪰ 0 for a small enough B (any n, k);
    gain_margin < 0 ⇒ the form is indefinite for every B tried (B-independent necessity).
    The generated gain_margin equals the formula inside; outside, the call is refused
    (INVALID_INPUT naming the condition gain_margin) with tau_safe kept."""
    task = tasks["ur5_parallel"]
    fn = modules["ur5_parallel"]["parallel_output_feedback"]
    rng = np.random.default_rng(21)
    inside = outside = 0
    q = Q_REF["ur5_parallel"]
    for _ in range(60):
        kP, kD, kF, kI = (rng.uniform(100, 3000), rng.uniform(5, 300), rng.uniform(0, 2),
                          rng.uniform(1, 50))
        alpha, beta = rng.uniform(5, 300), rng.uniform(1, 300)
        n = rng.standard_normal(3)
        n /= np.linalg.norm(n)
        k = 10 ** rng.uniform(2, 5)
        A = rng.standard_normal((3, 3))
        B0 = A @ A.T + np.eye(3)
        inp = dict(q=q, q_dot=np.zeros(3), x_d=np.zeros(3), f_d=np.zeros(3),
                   f_meas=np.zeros(3), z=np.zeros(9), dt=one(1e-3), k_P=one(kP), k_D=one(kD),
                   k_F=one(kF), k_I=one(kI), alpha=one(alpha), beta=one(beta))
        margin = gain_margin(inp)
        if margin > 0:
            np.testing.assert_allclose(fn(**inp)["gain_margin"], margin, rtol=1e-12)
        else:
            with pytest.raises(InputError, match="gain_margin") as info:
                fn(**inp)
            np.testing.assert_allclose(info.value.kept["tau_safe"], _tau_safe(task, q, 0 * q),
                                       rtol=1e-12, atol=1e-12)
        eig_small = np.linalg.eigvalsh(_vdot_form(1e-9 * B0, n, k, kP, kD, kF, kI, alpha,
                                                  beta)).min()
        if margin > 1e-3:
            inside += 1
            assert eig_small > -1e-9
        elif margin < -1e-3:
            outside += 1
            for scale in (1e-9, 1e-3, 1.0, 1e3):
                form = _vdot_form(scale * B0, n, k, kP, kD, kF, kI, alpha, beta)
                assert np.linalg.eigvalsh(form).min() < 0
    assert inside >= 5 and outside >= 5


# --- refusals ---------------------------------------------------------------------------------


def _valid(kind: str, task, name: str) -> dict:
    return random_inputs(kind, task, np.random.default_rng(3), Q_REF[name])


def _tau_safe(task, q: np.ndarray, q_dot: np.ndarray) -> np.ndarray:
    g = pin.computeGeneralizedGravity(task.robot.model, task.robot.model.createData(), q)
    limits = np.array(effort_limits(task))
    return np.clip(g - np.array(joint_damping(task)) * q_dot, -limits, limits)


@pytest.mark.parametrize("kind", LAWS)
@pytest.mark.parametrize("name", TASKS)
def test_bad_inputs_are_refused_naming_the_input_and_keep_tau_safe(name, kind, tasks, modules):
    """ν, δ, α, β, a gain <= 0, dt <= 0 or > DT_MAX -> INVALID_INPUT naming it; a NaN state ->
    NONFINITE_INPUT
    naming 'z'; tau_safe = g(q) − D q̇ (within the effort limits) kept in every refusal."""
    task, fn = tasks[name], modules[name][kind]
    inp = _valid(kind, task, name)
    fn(**inp)
    assert fn.last_status in (0, 3)
    bad = [("dt", one(0.0)), ("dt", one(-1e-3)), ("dt", one(1.5 * DT_MAX)),
           ("k_P", one(0.0)), ("k_D", one(-1.0)), ("k_F", one(0.0)), ("k_I", one(-2.0))]
    if kind == "parallel_pid_adaptive_gravity":
        bad += [("nu", one(0.0)), ("nu", one(-0.1)), ("delta", one(0.0))]
    if kind == "parallel_output_feedback":
        bad += [("alpha", one(0.0)), ("beta", one(-1.0))]
    if task.robot.nv > 3:
        bad += [("k_N", one(0.0))]
    nan_z = inp["z"].copy()
    nan_z[-1] = np.nan
    bad += [("z", nan_z)]
    expected_safe = _tau_safe(task, inp["q"], inp["q_dot"])
    for port, value in bad:
        with pytest.raises(InputError, match=f"'{port}'") as info:
            fn(**{**inp, port: value})
        np.testing.assert_allclose(info.value.kept["tau_safe"], expected_safe, rtol=1e-12)


@pytest.mark.parametrize("kind", LAWS)
def test_a_singular_task_jacobian_is_refused_with_its_pivot(kind, tasks, modules):
    """The UR5's elbow singularity (det J_A = 0, found by bisection on q3): SINGULAR, tau_safe
    kept; 0.3 rad away the call succeeds with a pivot ratio above the threshold."""
    name = "ur5_parallel"
    task, fn = tasks[name], modules[name][kind]
    model, frame = task.robot.model, task.robot.frame_id
    q1, q2 = 0.3, -1.0

    def det(q3: float) -> float:
        return float(np.linalg.det(terms(model, frame, np.array([q1, q2, q3])).J))

    lo, hi = -0.5, 0.0  # det changes sign in between
    assert det(lo) * det(hi) < 0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if det(mid) * det(lo) > 0 else (lo, mid)
    q3 = 0.5 * (lo + hi)
    q = np.array([q1, q2, q3])
    inp = {**_valid(kind, task, name), "q": q}
    with pytest.raises(StatusError, match="SINGULAR") as info:
        fn(**inp)
    np.testing.assert_allclose(info.value.kept["tau_safe"], _tau_safe(task, q, inp["q_dot"]),
                               rtol=1e-12)
    assert fn(**{**inp, "q": q + np.array([0, 0, 0.3])})["pivot_ratio"].item() > 1e-6


# --- closed loops on a Pinocchio plant --------------------------------------------------------

NORMAL = np.array([0.5, 0.3, -1.0]) / np.linalg.norm([0.5, 0.3, -1.0])
STIFFNESS = 1e4
F_D = 10.0
SUBSTEPS = 4


@dataclass
class Plane:
    """Unilateral elastic plane: f = k n nᵀ (x − x_0) when pressed, else 0 (the force the robot
    exerts on it, (14), (16)); n points into the environment."""

    x0: np.ndarray
    n: np.ndarray = field(default_factory=NORMAL.copy)
    k: float = STIFFNESS

    def force(self, x: np.ndarray) -> np.ndarray:
        return self.k * self.n * max(float(self.n @ (x - self.x0)), 0.0)


def with_payload(model: pin.Model, frame: int, mass: float) -> pin.Model:
    """A copy of model with a point mass at the frame origin (the unknown payload)."""
    plant = model.copy()
    f = model.frames[frame]
    plant.inertias[f.parentJoint] = plant.inertias[f.parentJoint] + pin.Inertia(
        mass, f.placement.translation, np.zeros((3, 3)))
    return plant


def closed_loop(fn, model: pin.Model, frame: int, plane: Plane, q0: np.ndarray, z0: np.ndarray,
                fixed: dict, duration: float) -> dict:
    """1 kHz sampled control (torque held), the plant by semi-implicit Euler on aba with
    SUBSTEPS substeps per tick; returns the last x, f, z and the largest |f| seen."""
    data = model.createData()
    q, v, z = q0.copy(), np.zeros(model.nv), z0.copy()
    h = DT / SUBSTEPS

    def contact(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        x = data.oMf[frame].translation.copy()
        J = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)[:3]
        return x, J, plane.force(x)

    for _ in range(int(round(duration / DT))):
        x, _, f = contact(q)
        out = fn(q=q, q_dot=v, f_meas=f, z=z, **fixed)
        tau, z = out["tau"], out["z_next"]
        for _ in range(SUBSTEPS):
            _, J, f = contact(q)
            v = v + h * pin.aba(model, data, q, v, tau - J.T @ f)
            q = q + h * v
    x, _, f = contact(q)
    return dict(x=x, f=f, z=z, q=q, v=v)


def _loop_setup(task, name: str):
    model, frame = task.robot.model, task.robot.frame_id
    q0 = Q_REF[name]
    x_start = terms(model, frame, q0).x
    plane = Plane(x0=x_start.copy())
    t1 = np.cross(NORMAL, [1.0, 0.0, 0.0])
    t1 /= np.linalg.norm(t1)
    x_d = x_start + 0.02 * t1 + 0.01 * NORMAL
    f_d = F_D * NORMAL
    fixed = dict(x_d=x_d, f_d=f_d, dt=one(DT), **_scalars(GAINS),
                 **({"k_N": one(D_N)} if task.robot.nv > 3 else {}))
    P = np.eye(3) - np.outer(NORMAL, NORMAL)
    x_e = P @ x_d + NORMAL * (NORMAL @ plane.x0 + F_D / STIFFNESS)  # (44)
    return model, frame, q0, plane, fixed, x_e, P


def _initial_state(kind: str, mod, task, q0: np.ndarray, fixed: dict,
                   theta: np.ndarray) -> tuple[np.ndarray, dict]:
    if kind == "parallel_pid":
        return np.zeros(3), {"theta_hat": theta}
    if kind == "parallel_pid_adaptive_gravity":
        return np.concatenate([np.zeros(3), theta]), {"nu": one(1.0),
                                                      "delta": one(5.0)}
    filt = _scalars(FILTER)
    z0 = mod["parallel_output_feedback_init"](q=q0, f_d=fixed["f_d"], f_meas=np.zeros(3),
                                              **filt)["z0"]
    return z0, filt


@pytest.mark.parametrize("kind", LAWS)
@pytest.mark.parametrize("name", TASKS)
def test_closed_loop_reaches_the_equilibrium_44_47(name, kind, tasks, modules):
    """From rest touching a tilted plane (k = 1e4 N/m), x_d 1 cm behind it and 2 cm along it,
    f_d = 10 N along n: after 2 s (4 s for the adaptive law, whose θ̂ moves in the transient),
    Δf → 0 (|f − f_d| < 1e-2 N), x at (44): along n at x_0 + f_d / k (1e-5 m), on the plane at
    x_d (1e-4 m), q̇ → 0 except for the adaptive law on the Panda, whose posture drifts (see
    below). There z = 0 of (49) and z' = 0 of (76): w (51) = 0, i.e. k_I nᵀι = k_P d
    (52), and y (73) = nᵀ (k'_F Δf + k_I ι − k_φ φ − k_P d n) = 0 with the minus sign derived
    from (69) in (1); the printed + k_P d n term would leave y = 2 k_P d (erratum)."""
    task, mod = tasks[name], modules[name]
    model, frame, q0, plane, fixed, x_e, P = _loop_setup(task, name)
    z0, extra = _initial_state(kind, mod, task, q0, fixed, theta_of(model))
    duration = 4.0 if kind == "parallel_pid_adaptive_gravity" else 2.0
    end = closed_loop(mod[kind], model, frame, plane, q0, z0, {**fixed, **extra}, duration)
    force_err = np.linalg.norm(end["f"] - fixed["f_d"])
    normal_err = abs(NORMAL @ (end["x"] - x_e))
    plane_err = np.linalg.norm(P @ (end["x"] - x_e))
    record_error(name, f"{kind} loop |df|", force_err, 1)
    record_error(name, f"{kind} loop |x - x_e|", normal_err + plane_err, 1)
    record_error(name, f"{kind} loop |q_dot|", float(np.linalg.norm(end["v"])), 1)
    if kind == "parallel_pid_adaptive_gravity" and task.robot.nv > 3:
        # (66) adapts θ̂ on the task-space error only: the converged θ̂ leaves a null-space
        # gravity error Nᵀ (G θ̂ − g) that the damping balances by a steady self-motion,
        # k_N Nᵀ N q̇ = Nᵀ (G θ̂ − g) (x at rest, the posture drifting)
        t = terms(model, frame, end["q"])
        Mi = np.linalg.inv(t.M)
        N = np.eye(model.nv) - Mi @ t.J.T @ np.linalg.solve(t.J @ Mi @ t.J.T, t.J)
        drive = N.T @ (t.G @ end["z"][3:] - t.g)
        assert rel_err(D_N * N.T @ N @ end["v"], drive) < 0.02
        assert np.linalg.norm(end["v"]) > 1e-4
    else:
        assert np.linalg.norm(end["v"]) < 1e-3  # at rest, self-motion included
    assert force_err < 1e-2, force_err
    assert normal_err < 1e-5, normal_err
    assert plane_err < 1e-4, plane_err
    d = F_D / STIFFNESS + NORMAL @ (plane.x0 - fixed["x_d"])  # (52)
    kP, kI = GAINS["k_P"], GAINS["k_I"]
    k_I_iota_n = kI * NORMAL @ end["z"][:3]
    assert abs(k_I_iota_n - kP * d) < 2e-3 * abs(kP * d)  # w = 0 (51)
    if kind == "parallel_output_feedback":
        kFp, k_phi = 1 + GAINS["k_F"], GAINS["k_D"] * kI / kP
        delta_f = fixed["f_d"] - end["f"]
        base = NORMAL @ (kFp * delta_f + kI * end["z"][:3] - k_phi * end["z"][6:9])
        y_derived, y_printed = base - kP * d, base + kP * d
        assert abs(y_derived) < 1e-6 * abs(kP * d)
        np.testing.assert_allclose(y_printed, 2 * kP * d, rtol=1e-6)


@pytest.mark.parametrize("name", TASKS)
def test_unknown_payload_offsets_pid_by_64_and_the_adaptive_law_removes_it(name, tasks,
                                                                            modules):
    """A 0.5 kg point mass at the frame, not in θ̂: parallel_pid settles at (64), the plane
    offset −k_P⁻¹ (I − n nᵀ) (g − ĝ) with g − ĝ = (0, 0, 0.5 g₀) (2e-5 m), force still f_d
    (65); parallel_pid_adaptive_gravity from the same θ̂ reaches (44) within a tenth of that."""
    task, mod = tasks[name], modules[name]
    model, frame, q0, _, fixed, x_e, P = _loop_setup(task, name)
    plant = with_payload(model, frame, 0.5)
    theta = theta_of(model)
    g0 = -model.gravity.linear
    offset = -P @ (0.5 * g0) / GAINS["k_P"]
    ends = {}
    for kind in ("parallel_pid", "parallel_pid_adaptive_gravity"):
        plane = Plane(x0=terms(model, frame, q0).x)
        z0, extra = _initial_state(kind, mod, task, q0, fixed, theta)
        ends[kind] = closed_loop(mod[kind], plant, frame, plane, q0, z0, {**fixed, **extra},
                                 4.0)
    pid, adaptive = ends["parallel_pid"], ends["parallel_pid_adaptive_gravity"]
    assert np.linalg.norm(pid["f"] - fixed["f_d"]) < 1e-2
    record_error(name, "pid loop |x_t - (64)|", np.linalg.norm(P @ (pid["x"] - x_e) - offset), 1)
    assert np.linalg.norm(P @ (pid["x"] - x_e) - offset) < 2e-5
    assert np.linalg.norm(offset) > 1e-3
    assert np.linalg.norm(adaptive["f"] - fixed["f_d"]) < 1e-2
    adaptive_err = np.linalg.norm(P @ (adaptive["x"] - x_e))
    record_error(name, "adaptive loop plane error", adaptive_err, 1)
    assert adaptive_err < 0.1 * np.linalg.norm(offset)


@pytest.mark.parametrize("kind", LAWS)
def test_null_space_damping_adds_no_task_acceleration_and_only_dissipates(kind, tasks, modules):
    """Panda (m = 3 < n = 7): the k_N part of τ (τ at k_N = 2 minus τ at k_N = 1, i.e. τ_N at
    k_N = 1) satisfies J_A M⁻¹ τ_N = 0 (dynamically consistent: (1) unchanged) and
    wᵀ τ_N ≤ 0 for the damped velocity w (q̇, or the filtered v_q of the output feedback)."""
    name = "panda_parallel"
    task, fn = tasks[name], modules[name][kind]
    rng = np.random.default_rng(17)
    for _ in range(STATES):
        q = random_q(task, rng, name)
        inp = random_inputs(kind, task, rng, q)
        tau = [fn(**{**inp, "k_N": one(d)})["tau_unsaturated"] for d in (1.0, 2.0)]
        tau_N = tau[1] - tau[0]
        t = terms(task.robot.model, task.robot.frame_id, q)
        w = inp["q_dot"]
        if kind == "parallel_output_feedback":
            w = inp["beta"].item() * (q - inp["z"][9:])
        assert np.linalg.norm(t.J @ np.linalg.solve(t.M, tau_N)) < 1e-10 * np.linalg.norm(tau_N)
        assert w @ tau_N < 0


@pytest.mark.parametrize("name", TASKS)
def test_adaptive_law_cancels_the_cross_term_of_67(name, tasks, modules):
    """With θ̃ = θ − θ̂ (63), μ = (−B⁻¹ G(x) θ̃, 0, 0) and Q (61) with γ = δ k k_I / k_P, the
    generated update θ̂̇ = (θ̂_next − θ̂)/dt makes zᵀ Q μ + ν θ̃ᵀ θ̃̇ = 0 for every θ̃, i.e.
    ν θ̂̇ = −G(x)ᵀ (ẋ − δ ε − γ w n), at states of the contact (ι ∥ n, (49)–(52)); B = (J_A M⁻¹
    J_Aᵀ)⁻¹, G(x) = J̄ᵀ G(q) from Pinocchio. The printed (66) is consistent with (63). States
    whose torque saturates (stiff contacts: 19 of the 20 on the Panda, whose wrists have 12 N m)
    hold θ̂ (adaptation_gate): checked held; the identity on the others (at least one)."""
    task, fn = tasks[name], modules[name]["parallel_pid_adaptive_gravity"]
    rng = np.random.default_rng(31)
    kP, kD, kF, kI = GAINS.values()
    worst, adapted = 0.0, 0
    for _ in range(STATES):
        q = random_q(task, rng, name)
        t = terms(task.robot.model, task.robot.frame_id, q)
        n = rng.standard_normal(3)
        n /= np.linalg.norm(n)
        k, f_d = 10 ** rng.uniform(3, 5), rng.uniform(1, 20)
        x0, x_d = t.x + 0.01 * rng.standard_normal(3), t.x + 0.01 * rng.standard_normal(3)
        iota = rng.uniform(-5, 5) * n
        nu, delta = rng.uniform(0.1, 2), rng.uniform(0.5, 10)
        inp = random_inputs("parallel_pid_adaptive_gravity", task, rng, q)
        inp.update(x_d=x_d, f_d=f_d * n, f_meas=k * n * (n @ (t.x - x0)),
                   z=np.concatenate([iota, inp["z"][3:]]), nu=one(nu), delta=one(delta),
                   **_scalars(GAINS))
        out = fn(**inp)
        theta_dot = (out["z_next"][3:] - inp["z"][3:]) / inp["dt"].item()
        if (np.abs(out["tau_unsaturated"]) > np.array(effort_limits(task))).any() or (
                out["pivot_ratio"].item() < NEAR_SINGULAR_THRESHOLD):
            assert not theta_dot.any()  # held: derive.robot.adaptation_gate
            continue
        adapted += 1
        d = f_d / k + n @ x0 - n @ x_d  # (52)
        x_dot = t.J @ inp["q_dot"]
        eps = x_d - t.x + d * n  # (50)
        w = n @ (iota - kP / kI * d * n) / k  # (51)
        gamma = delta * k * kI / kP
        Gx = t.jbar_t(t.G)
        cross_row = -(x_dot - delta * eps - gamma * w * n) @ Gx  # zᵀ Q μ = cross_row θ̃
        worst = max(worst, rel_err(cross_row - nu * theta_dot, np.zeros_like(theta_dot))
                    / np.linalg.norm(cross_row))
    record_error(name, "(66) cancels (67)'s cross term", worst, adapted)
    assert adapted > 0 and worst < 1e-9, (adapted, worst)


@pytest.mark.parametrize("name", TASKS)
def test_the_task_dynamics_match_pinocchio(name, tasks, modules):
    """The task's ``dynamics`` (what a user simulates or checks the laws with): g, the linear
    rows of J and the frame origin equal Pinocchio's at seeded states (1e-12)."""
    task, fn = tasks[name], modules[name]["dynamics"]
    rng = np.random.default_rng(2)
    for _ in range(5):
        q = random_q(task, rng, name)
        out = fn(q=q, q_dot=rng.standard_normal(task.robot.nv))
        t = terms(task.robot.model, task.robot.frame_id, q)
        assert rel_err(out["g"], t.g) < 1e-12
        assert rel_err(out["J"][:3], t.J) < 1e-12
        assert rel_err(out["oMf"][:3, 3], t.x) < 1e-12


@pytest.mark.parametrize("kind", LAWS)
def test_force_dominance_recovers_contact_when_x_d_is_off_the_plane(kind, tasks, modules):
    """x_d 3 cm in front of the plane (on the robot's side) and the robot starting 1 cm off it:
    in free space Δf = f_d, so ι ramps at f_d and pushes the robot onto the plane, where it
    settles at (44), (47), which do not depend on x_d's normal component: the force loop
    dominates the position loop (Sec. 3). UR5, 4 s (6 s for the adaptive law)."""
    name = "ur5_parallel"
    task, mod = tasks[name], modules[name]
    model, frame, q0, _, fixed, _, P = _loop_setup(task, name)
    x_start = terms(model, frame, q0).x
    plane = Plane(x0=x_start + 0.01 * NORMAL)
    fixed = {**fixed, "x_d": P @ fixed["x_d"] + NORMAL * (NORMAL @ x_start - 0.02)}
    x_e = P @ fixed["x_d"] + NORMAL * (NORMAL @ plane.x0 + F_D / STIFFNESS)  # (44)
    z0, extra = _initial_state(kind, mod, task, q0, fixed, theta_of(model))
    duration = 6.0 if kind == "parallel_pid_adaptive_gravity" else 4.0
    end = closed_loop(mod[kind], model, frame, plane, q0, z0, {**fixed, **extra}, duration)
    record_error(name, f"{kind} off-plane x_d |df|", np.linalg.norm(end["f"] - fixed["f_d"]), 1)
    assert np.linalg.norm(end["f"] - fixed["f_d"]) < 1e-2
    assert np.linalg.norm(end["x"] - x_e) < 1e-4
