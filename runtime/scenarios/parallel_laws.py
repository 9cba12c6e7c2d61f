"""Paper 002 (Siciliano), the six parallel force/position laws in numpy + Pinocchio: the test
oracle of the generated controllers and the controllers the scenarios run.

Every law is an object with ``tick(t, q, q_dot, f_meas) -> tau`` (nv, N m) that keeps its state
``z`` explicitly (``z`` before the tick, advanced by explicit Euler over ``dt``: z_next =
z + dt z_dot(t_k), the torque computed from z_k). ``f_meas`` (3, N) is the force the environment
exerts on the robot at the task point, world frame; the paper's f of (1), (14) is -f_meas, so
Delta f = f_d - f = f_d + f_meas. Sign conventions (docs/errata.md): Delta x = x_d - x and
Delta f = f_d - f as defined after (21) throughout, so the reference (42)-(43) reads
r = x_d_dot + lambda_1 Delta x + lambda_2 int Delta f (the printed minus signs are those of
Delta = x - x_d, destabilising with (21)'s Delta); (29) uses pi_hat; phi(0) = (beta/alpha)
Delta f(0) for (71); y of (73) has -k_P d n.

Task space (m = 3, translation of the frame origin): x, J (3 x nv, LOCAL_WORLD_ALIGNED linear
rows), J_dot q_dot (Pinocchio's classical acceleration). With M, c = C_q q_dot, g_q from
Pinocchio, Lambda = (J M^-1 J^T)^-1 and J_bar = M^-1 J^T Lambda (the dynamically consistent
inverse), a torque tau = J^T u + N_T tau_0, N_T = I - J^T J_bar^T, gives exactly (1)

    Lambda x_ddot + Lambda (J M^-1 c - J_dot q_dot) + J_bar^T g_q = u - f

with B = Lambda (= J^-T M J^-1 for m = n), C x_dot = Lambda (J M^-1 c - J_dot q_dot), g(x) =
J_bar^T g_q, since J M^-1 N_T = 0. For a redundant arm (the Panda) tau_0 = g_q - k_N q_dot
(k_N: the null-space damping, N m s/rad; the output-feedback law damps a filtered q_dot): the
task-space claims are unchanged, the self-motion is damped but not regulated. The passivity
laws (28) are written in joint space, Slotine-Li with q_dot_r = J^+ r and
s = q_dot - q_dot_r (J s = x_dot - r = e of (30)):

    tau = M q_ddot_r + C_q q_dot_r + g_q - J^T k_D J s - k_N (I - J^+ J) s - J^T f_meas

which is tau = J^T u with u of (28) when m = n (``tests/test_parallel_scenarios.py`` checks it
against B, C = J^-T (C_q - M J^-1 J_dot) J^-1 and g = J^-T g_q). The adaptive laws estimate the
parameters of the body that carries the operational frame (where a payload sits): the 10
dynamic parameters pi (Pinocchio's order m, m c, I) for (41), its mass and first moments
theta = (m, m c) for (66); the other bodies are known.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import pinocchio as pin

Reference = Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]]
"""t -> (x_d, x_d_dot, x_d_ddot) (3 each: m, m/s, m/s^2)."""


class ParallelController(Protocol):
    """What the scenarios run: ``start`` sets z from the first measurement, ``tick`` returns
    tau (nv) and advances z."""

    z: np.ndarray

    def start(self, q: np.ndarray, q_dot: np.ndarray, f_meas: np.ndarray) -> None: ...

    def tick(self, t: float, q: np.ndarray, q_dot: np.ndarray,
             f_meas: np.ndarray) -> np.ndarray: ...


def constant(x_d: np.ndarray) -> Reference:
    """The set point x_d (3, m) at rest."""
    x_d = np.asarray(x_d, dtype=float).copy()
    zero = np.zeros(3)
    return lambda t: (x_d, zero, zero)


@dataclass
class TaskSpace:
    """The quantities of (1)-(4) at one (q, q_dot) for the frame origin of ``model``."""

    x: np.ndarray  # (3) m
    x_dot: np.ndarray  # (3) m/s
    J: np.ndarray  # (3 x nv)
    J_dot: np.ndarray  # (3 x nv) 1/s
    J_dot_q_dot: np.ndarray  # (3) m/s^2
    M: np.ndarray  # (nv x nv)
    c: np.ndarray  # (nv) C_q q_dot
    C_q: np.ndarray  # (nv x nv) Pinocchio's Coriolis matrix (M_dot - 2 C_q skew)
    g_q: np.ndarray  # (nv)

    @property
    def M_inv_JT(self) -> np.ndarray:
        return np.linalg.solve(self.M, self.J.T)

    @property
    def Lambda(self) -> np.ndarray:
        """B = (J M^-1 J^T)^-1 (3 x 3, kg)."""
        return np.linalg.inv(self.J @ self.M_inv_JT)

    @property
    def J_bar(self) -> np.ndarray:
        """M^-1 J^T Lambda (nv x 3)."""
        return self.M_inv_JT @ self.Lambda

    @property
    def N_T(self) -> np.ndarray:
        """I - J^T J_bar^T (nv x nv): torques that do not accelerate x."""
        return np.eye(self.J.shape[1]) - self.J.T @ self.J_bar.T

    @property
    def mu(self) -> np.ndarray:
        """C(x, x_dot) x_dot = Lambda (J M^-1 c - J_dot q_dot) (3, N)."""
        return self.Lambda @ (self.J @ np.linalg.solve(self.M, self.c) - self.J_dot_q_dot)

    @property
    def g(self) -> np.ndarray:
        """g(x) = J_bar^T g_q (3, N)."""
        return self.J_bar.T @ self.g_q


class Kinematics:
    """Pinocchio evaluation of ``TaskSpace`` for ``model``'s ``frame`` (the controller's
    model: a payload the plant carries is not in it)."""

    def __init__(self, model: pin.Model, frame: str):
        self.model, self.data = model, model.createData()
        self.frame_id = model.getFrameId(frame)
        self.body = model.frames[self.frame_id].parentJoint

    def position(self, q: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.frame_id].translation.copy()

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        return np.array(pin.computeFrameJacobian(self.model, self.data, q, self.frame_id,
                                                 pin.LOCAL_WORLD_ALIGNED)[:3])

    def at(self, q: np.ndarray, q_dot: np.ndarray) -> TaskSpace:
        m, d, f = self.model, self.data, self.frame_id
        pin.computeJointJacobiansTimeVariation(m, d, q, q_dot)
        pin.updateFramePlacements(m, d)
        J = np.array(pin.getFrameJacobian(m, d, f, pin.LOCAL_WORLD_ALIGNED)[:3])
        J_dot = np.array(pin.getFrameJacobianTimeVariation(m, d, f, pin.LOCAL_WORLD_ALIGNED)[:3])
        x = d.oMf[f].translation.copy()
        M = pin.crba(m, d, q)
        M = np.triu(M) + np.triu(M, 1).T
        C_q = np.array(pin.computeCoriolisMatrix(m, d, q, q_dot))
        g_q = np.array(pin.computeGeneralizedGravity(m, d, q))
        return TaskSpace(x, J @ q_dot, J, J_dot, J_dot @ q_dot, M, C_q @ q_dot, C_q, g_q)


def _positive(name: str, value: float) -> float:
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be positive and finite, got {value}")
    return float(value)


def _vector(name: str, value: np.ndarray, n: int = 3) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != (n,) or not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be {n} finite numbers, got {value}")
    return array.copy()


class _Law:
    """Shared: the model, dt, f_d, the null-space damping and the integral of Delta f (z[:3])."""

    def __init__(self, model: pin.Model, frame: str, dt: float, f_d: np.ndarray,
                 k_N: float, n_state: int):
        self.kin = Kinematics(model, frame)
        self.dt = _positive("dt", dt)
        self.f_d = _vector("f_d", f_d)
        self.k_N = float(k_N)
        if not (np.isfinite(self.k_N) and self.k_N >= 0):
            raise ValueError(f"k_N must be non-negative, got {k_N}")
        self.z = np.zeros(n_state)

    def start(self, q: np.ndarray, q_dot: np.ndarray, f_meas: np.ndarray) -> None:
        """z(0): the integral of Delta f is zero."""
        self.z[:3] = 0.0

    def delta_f(self, f_meas: np.ndarray) -> np.ndarray:
        """Delta f = f_d - f = f_d + f_meas (3, N)."""
        return self.f_d + np.asarray(f_meas, dtype=float)

    def _redundant(self, ts: TaskSpace, tau_0: np.ndarray) -> np.ndarray:
        """N_T tau_0 (zero for m = n)."""
        return ts.N_T @ tau_0 if ts.J.shape[1] > 3 else np.zeros(ts.J.shape[1])


class InverseDynamics(_Law):
    """(17), (19)-(21): u = B a + C x_dot + g + f, a = x_d_ddot + m_d^-1 (k_D Delta x_dot +
    k_P Delta x + k_F Delta f + k_I int Delta f). z = int Delta f (3, N s)."""

    def __init__(self, model: pin.Model, frame: str, reference: Reference, f_d: np.ndarray,
                 m_d: float, k_P: float, k_D: float, k_F: float, k_I: float, dt: float,
                 k_N: float = 0.0):
        super().__init__(model, frame, dt, f_d, k_N, 3)
        self.reference = reference
        self.m_d, self.k_P, self.k_D = (_positive(n, v) for n, v in
                                        (("m_d", m_d), ("k_P", k_P), ("k_D", k_D)))
        self.k_F, self.k_I = _positive("k_F", k_F), _positive("k_I", k_I)

    def tick(self, t: float, q: np.ndarray, q_dot: np.ndarray, f_meas: np.ndarray
             ) -> np.ndarray:
        ts = self.kin.at(q, q_dot)
        x_d, xd_dot, xd_ddot = self.reference(t)
        df = self.delta_f(f_meas)
        a = xd_ddot + (self.k_D * (xd_dot - ts.x_dot) + self.k_P * (x_d - ts.x)
                       + self.k_F * df + self.k_I * self.z[:3]) / self.m_d
        u = ts.Lambda @ a + ts.mu + ts.g - np.asarray(f_meas, dtype=float)
        tau = ts.J.T @ u + self._redundant(ts, ts.g_q - self.k_N * q_dot)
        self.z[:3] += self.dt * df
        return tau


class Passivity(_Law):
    """(28) with (42)-(43) (Delta of (21)): r = x_d_dot + lambda_1 Delta x + lambda_2 int Delta f,
    r_dot = x_d_ddot + lambda_1 Delta x_dot + lambda_2 Delta f, in the joint-space Slotine-Li
    form of the module docstring. With ``Gamma`` (10 x 10 SPD) the adaptive law (41)
    pi_hat_dot = -Gamma^-1 Y^T e = -Gamma^-1 Y_q^T s on the frame body's parameters.
    z = (int Delta f (3), pi_hat (10) if adaptive)."""

    def __init__(self, model: pin.Model, frame: str, reference: Reference, f_d: np.ndarray,
                 k_D: float, lambda_1: float, lambda_2: float, dt: float, k_N: float = 0.0,
                 Gamma: np.ndarray | None = None):
        adaptive = Gamma is not None
        super().__init__(model, frame, dt, f_d, k_N, 13 if adaptive else 3)
        self.reference = reference
        self.k_D = _positive("k_D", k_D)
        # lambda_1, lambda_2 of either sign are accepted: the gain-region runs cross 0
        self.lambda_1, self.lambda_2 = float(lambda_1), float(lambda_2)
        self.Gamma_inv: np.ndarray | None = None
        if Gamma is not None:
            G = np.asarray(Gamma, dtype=float)
            if G.shape != (10, 10) or not np.allclose(G, G.T) or np.linalg.eigvalsh(G)[0] <= 0:
                raise ValueError("Gamma must be a symmetric positive definite 10 x 10 matrix")
            self.Gamma_inv = np.linalg.inv(G)
            self.z[3:] = model.inertias[self.kin.body].toDynamicParameters()
            self.work = model.copy()
            self.work_data = self.work.createData()

    def reference_velocity(self, t: float, ts: TaskSpace, f_meas: np.ndarray
                           ) -> tuple[np.ndarray, np.ndarray]:
        """(r, r_dot) of (42)-(43), Delta of (21)."""
        x_d, xd_dot, xd_ddot = self.reference(t)
        df = self.delta_f(f_meas)
        r = xd_dot + self.lambda_1 * (x_d - ts.x) + self.lambda_2 * self.z[:3]
        r_dot = xd_ddot + self.lambda_1 * (xd_dot - ts.x_dot) + self.lambda_2 * df
        return r, r_dot

    def _slotine_li(self, pi: np.ndarray, q: np.ndarray, q_dot: np.ndarray, qr_dot: np.ndarray,
                    qr_ddot: np.ndarray) -> np.ndarray:
        """M q_ddot_r + C_q(q, q_dot) q_dot_r + g_q with the frame body's parameters pi."""
        m, d = self.work, self.work_data
        m.inertias[self.kin.body] = pin.Inertia.FromDynamicParameters(pi)
        M = pin.crba(m, d, q)
        M = np.triu(M) + np.triu(M, 1).T
        C = pin.computeCoriolisMatrix(m, d, q, q_dot)
        return M @ qr_ddot + C @ qr_dot + pin.computeGeneralizedGravity(m, d, q)

    def tick(self, t: float, q: np.ndarray, q_dot: np.ndarray, f_meas: np.ndarray
             ) -> np.ndarray:
        ts = self.kin.at(q, q_dot)
        f_meas = np.asarray(f_meas, dtype=float)
        r, r_dot = self.reference_velocity(t, ts, f_meas)
        A = ts.J @ ts.J.T
        J_pinv = np.linalg.solve(A, ts.J).T
        J_pinv_dot = (ts.J_dot.T - J_pinv @ (ts.J_dot @ ts.J.T + ts.J @ ts.J_dot.T)) \
            @ np.linalg.inv(A)
        qr_dot = J_pinv @ r
        qr_ddot = J_pinv @ r_dot + J_pinv_dot @ r
        s = q_dot - qr_dot
        null = np.eye(len(q)) - J_pinv @ ts.J
        feedback = -ts.J.T @ (self.k_D * (ts.J @ s)) - self.k_N * (null @ s) - ts.J.T @ f_meas
        df = self.delta_f(f_meas)
        if self.Gamma_inv is None:
            tau = ts.M @ qr_ddot + ts.C_q @ qr_dot + ts.g_q + feedback
            self.z[:3] += self.dt * df
            return tau
        pi = self.z[3:].copy()
        base = self._slotine_li(pi, q, q_dot, qr_dot, qr_ddot)
        Y = np.column_stack([self._slotine_li(pi + e, q, q_dot, qr_dot, qr_ddot) - base
                             for e in np.eye(10)])
        tau = base + feedback
        self.z[:3] += self.dt * df
        self.z[3:] += self.dt * (-self.Gamma_inv @ (Y.T @ s))
        return tau


class PID(_Law):
    """(48): u = k_P Delta x - k_D x_dot + g_hat(x) + f_d + k_F Delta f + k_I int Delta f, x_d
    constant; g_hat from the controller's model (imperfect when the plant carries a payload:
    (62)-(65)). With ``nu`` the adaptive gravity law (66) on theta = (m, m c) of the frame body:
    theta_hat_dot = -nu^-1 G^T (x_dot - delta (Delta x + k_I k_P^-1 int Delta f)),
    G(x) = J_bar^T (the gravity regressor's columns of theta) (3 x 4).
    z = (int Delta f (3), theta_hat (4) if adaptive)."""

    def __init__(self, model: pin.Model, frame: str, x_d: np.ndarray, f_d: np.ndarray,
                 k_P: float, k_D: float, k_F: float, k_I: float, dt: float, k_N: float = 0.0,
                 nu: float | None = None, delta: float = 0.0):
        adaptive = nu is not None
        super().__init__(model, frame, dt, f_d, k_N, 7 if adaptive else 3)
        self.x_d = _vector("x_d", x_d)
        self.k_P, self.k_D = _positive("k_P", k_P), _positive("k_D", k_D)
        self.k_F, self.k_I = _positive("k_F", k_F), _positive("k_I", k_I)
        self.nu = None if nu is None else _positive("nu", nu)
        if adaptive:
            self.delta = _positive("delta", delta)
            self.z[3:] = model.inertias[self.kin.body].toDynamicParameters()[:4]
            self.data_regressor = model.createData()

    def gravity(self, q: np.ndarray, ts: TaskSpace) -> tuple[np.ndarray, np.ndarray | None]:
        """g_hat_q (nv) and the joint gravity regressor's theta columns Y_g (nv x 4) (None
        when not adaptive): g_hat_q = g_q + Y_g (theta_hat - theta_model)."""
        if self.nu is None:
            return ts.g_q, None
        model, b = self.kin.model, self.kin.body
        nv = model.nv
        Y = pin.computeJointTorqueRegressor(model, self.data_regressor, q, np.zeros(nv),
                                            np.zeros(nv))
        Y_g = np.array(Y[:, 10 * (b - 1):10 * (b - 1) + 4])
        theta_model = model.inertias[b].toDynamicParameters()[:4]
        return ts.g_q + Y_g @ (self.z[3:] - theta_model), Y_g

    def tick(self, t: float, q: np.ndarray, q_dot: np.ndarray, f_meas: np.ndarray
             ) -> np.ndarray:
        ts = self.kin.at(q, q_dot)
        df = self.delta_f(f_meas)
        dx = self.x_d - ts.x
        u = (self.k_P * dx - self.k_D * ts.x_dot + self.f_d + self.k_F * df
             + self.k_I * self.z[:3])
        g_hat_q, Y_g = self.gravity(q, ts)
        tau = ts.J.T @ u + g_hat_q - self._redundant(ts, self.k_N * q_dot)
        if Y_g is not None:
            assert self.nu is not None
            G = ts.J_bar.T @ Y_g
            update = -G.T @ (ts.x_dot - self.delta * (dx + self.k_I / self.k_P * self.z[:3]))
            self.z[3:] += self.dt * update / self.nu
        self.z[:3] += self.dt * df
        return tau


class OutputFeedback(_Law):
    """(69) with the filters (68) v = diag(beta s/(s + alpha)) x and (70) phi =
    diag(beta/(s + alpha)) Delta f, k_phi = k_P^-1 k_D k_I (83); q_dot is not used. State
    z = (int Delta f (3), chi (3), phi (3), chi_q (nv)): v = beta (x - chi), chi_dot =
    alpha (x - chi), chi(0) = x(0) (v(0) = 0); phi_dot = -alpha phi + beta Delta f,
    phi(0) = (beta/alpha) Delta f(0) (so that (71) phi_dot = -K v holds); for a redundant arm
    the null-space damping uses v_q = alpha (q - chi_q), chi_q_dot = alpha (q - chi_q)."""

    def __init__(self, model: pin.Model, frame: str, x_d: np.ndarray, f_d: np.ndarray,
                 k_P: float, k_D: float, k_F: float, k_I: float, alpha: float, beta: float,
                 dt: float, k_N: float = 0.0):
        super().__init__(model, frame, dt, f_d, k_N, 9 + model.nv)
        self.x_d = _vector("x_d", x_d)
        self.k_P, self.k_D = _positive("k_P", k_P), _positive("k_D", k_D)
        self.k_F, self.k_I = _positive("k_F", k_F), _positive("k_I", k_I)
        self.alpha, self.beta = _positive("alpha", alpha), _positive("beta", beta)
        self.k_phi = self.k_D * self.k_I / self.k_P

    def start(self, q: np.ndarray, q_dot: np.ndarray, f_meas: np.ndarray) -> None:
        self.z[:3] = 0.0
        self.z[3:6] = self.kin.position(q)
        self.z[6:9] = self.beta / self.alpha * self.delta_f(f_meas)
        self.z[9:] = q

    def v(self, x: np.ndarray) -> np.ndarray:
        """The filtered velocity (68) (3, m/s)."""
        return self.beta * (x - self.z[3:6])

    def tick(self, t: float, q: np.ndarray, q_dot: np.ndarray, f_meas: np.ndarray
             ) -> np.ndarray:
        ts = self.kin.at(q, np.zeros_like(q))
        df = self.delta_f(f_meas)
        v = self.v(ts.x)
        u = (self.k_P * (self.x_d - ts.x) - self.k_D * v + self.f_d + self.k_F * df
             + self.k_I * self.z[:3] - self.k_phi * self.z[6:9])
        v_q = self.alpha * (q - self.z[9:])
        tau = ts.J.T @ u + ts.g_q - self._redundant(ts, self.k_N * v_q)
        z_dot = np.concatenate([df, self.alpha * (ts.x - self.z[3:6]),
                                -self.alpha * self.z[6:9] + self.beta * df, v_q])
        self.z += self.dt * z_dot
        return tau
