"""A robot constrained to a frictionless surface X = phi(u) (paper 001).

The plant carries the surface parameters u (r) as massless coordinates (the state's y) and
enforces X(q) = phi(u) (m equations) with multipliers mu, the generalized force (dual to X)
that the robot applies to the surface:

    [ M      0     J_A^T ] [q_ddot]   [ tau - h                                   ]
    [ 0      0    -J_r^T ] [u_ddot] = [ 0                                         ]
    [ J_A   -J_r   0     ] [mu    ]   [ J_r_dot u_dot - J_A_dot q_dot - 2 w e' - w^2 e ]

The second row is J_r^T mu = 0: the surface is frictionless, mu = B lambda. e = X(q) - phi(u)
(angles wrapped), e' its rate; Baumgarte stabilisation (``baumgarte``, rad/s) only on the
integrated trajectory. X(q), J_A and J_A_dot q_dot come from Pinocchio (frame placement and
``pin.rpy``; the classical frame acceleration and ``computeRpyJacobianTimeDerivative``); phi,
J_r, J_r_dot u_dot and B are numeric callables of a ``Surface`` (the scenarios build them from
the task), never the derived C.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .integrator import State

Vector = Callable[..., np.ndarray]


@dataclass(frozen=True)
class Surface:
    """X = phi(u) in numbers: ``space`` "position" (X = p, m = 3) or "pose" (X = [p; rpy],
    m = 6), r parameters; ``phi(u)`` (m), ``J_r(u)`` (m x r), ``J_r_dot_u_dot(u, u_dot)`` (m),
    ``B(u)`` (m x (m - r), a basis of null(J_r^T), or None: an orthonormal one by SVD) and the
    closed-form ``inverse(X)`` = u (r, or None)."""

    space: str
    m: int
    r: int
    phi: Vector
    J_r: Vector
    J_r_dot_u_dot: Vector
    B: Vector | None = None
    inverse: Vector | None = None


@dataclass(frozen=True)
class SurfaceDynamics:
    """q_ddot (nv), u_ddot (r), mu (m: generalized contact force, robot on surface),
    lambda = B^+ mu (m - r) and the physical wrench (force for m = 3) with mu = P^T wrench."""

    q_ddot: np.ndarray
    u_ddot: np.ndarray
    mu: np.ndarray
    lam: np.ndarray
    wrench: np.ndarray


def _wrap(x: np.ndarray) -> np.ndarray:
    return (x + np.pi) % (2 * np.pi) - np.pi


class SurfacePlant:
    """Robot ``model`` whose ``frame`` stays on ``surface``; the state's y is u, y_dot u_dot."""

    y_model: pin.Model | None = None

    def __init__(self, model: pin.Model, frame: str, surface: Surface,
                 baumgarte: float = 50.0):
        self.model = model
        self.data = model.createData()
        self.frame_id = model.getFrameId(frame)
        self.surface = surface
        self.baumgarte = baumgarte

    # --- the surface (numeric) -------------------------------------------------------------

    def phi(self, u: np.ndarray) -> np.ndarray:
        return self.surface.phi(u)

    def J_r(self, u: np.ndarray) -> np.ndarray:
        return self.surface.J_r(u)

    def J_r_dot_u_dot(self, u: np.ndarray, u_dot: np.ndarray) -> np.ndarray:
        return self.surface.J_r_dot_u_dot(u, u_dot)

    def B(self, u: np.ndarray) -> np.ndarray:
        """A basis of null(J_r^T): the surface's closed form, else orthonormal by SVD."""
        if self.surface.B is not None:
            return self.surface.B(u)
        _, _, Vt = np.linalg.svd(self.J_r(u).T)
        return Vt[self.surface.r:].T

    def coordinates(self, X: np.ndarray) -> np.ndarray | None:
        """u(X) from the surface's closed-form inverse; None if it has none."""
        return None if self.surface.inverse is None else self.surface.inverse(X)

    # --- the robot (Pinocchio) -------------------------------------------------------------

    def kinematics(self, q: np.ndarray, v: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """X(q) (m), J_A (m x nv), J_A_dot q_dot (m), P^T (m x m)."""
        model, data, fid = self.model, self.data, self.frame_id
        pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
        pin.updateFramePlacements(model, data)
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
        a0 = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).vector
        oMf = data.oMf[fid]
        if self.surface.space == "position":
            return oMf.translation.copy(), J[:3], a0[:3], np.eye(3)
        rpy = pin.rpy.matrixToRpy(oMf.rotation)
        E = pin.rpy.computeRpyJacobian(rpy, pin.WORLD)
        E_inv = np.linalg.inv(E)
        J_A = np.vstack([J[:3], E_inv @ J[3:]])
        rpy_dot = J_A[3:] @ v
        E_dot = pin.rpy.computeRpyJacobianTimeDerivative(rpy, rpy_dot, pin.WORLD)
        J_dot_q_dot = np.concatenate([a0[:3], E_inv @ (a0[3:] - E_dot @ rpy_dot)])
        P = np.eye(6)
        P[3:, 3:] = E
        return np.concatenate([oMf.translation, rpy]), J_A, J_dot_q_dot, P.T

    def pose_difference(self, X: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """X - Y with the angle differences wrapped to (-pi, pi] (pose surfaces)."""
        e = X - Y
        if self.surface.space == "pose":
            e[3:] = _wrap(e[3:])
        return e

    def error(self, x: State) -> np.ndarray:
        """X(q) - phi(u) (m), angles wrapped."""
        X, _, _, _ = self.kinematics(x.q, x.v)
        return self.pose_difference(X, self.phi(x.y))

    def solve(self, x: State, tau: np.ndarray, stabilize: bool = True) -> SurfaceDynamics:
        """The KKT system of the module docstring at x under tau (nv)."""
        model, data = self.model, self.data
        q, v, u, u_dot = x.q, x.v, x.y, x.y_dot
        n, r, m = model.nv, self.surface.r, self.surface.m
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.nonLinearEffects(model, data, q, v)
        X, J_A, JAdot_qd, P_T = self.kinematics(q, v)
        J_r = self.J_r(u)
        K = np.zeros((n + r + m, n + r + m))
        K[:n, :n] = M
        K[:n, n + r:] = J_A.T
        K[n:n + r, n + r:] = -J_r.T
        K[n + r:, :n] = J_A
        K[n + r:, n:n + r] = -J_r
        rhs = np.zeros(n + r + m)
        rhs[:n] = tau - h
        rhs[n + r:] = self.J_r_dot_u_dot(u, u_dot) - JAdot_qd
        if stabilize:
            e = self.pose_difference(X, self.phi(u))
            de = J_A @ v - J_r @ u_dot
            rhs[n + r:] -= 2.0 * self.baumgarte * de + self.baumgarte ** 2 * e
        sol = np.linalg.solve(K, rhs)
        mu = sol[n + r:]
        lam = np.linalg.lstsq(self.B(u), mu, rcond=None)[0]
        return SurfaceDynamics(sol[:n], sol[n:n + r], mu, lam, np.linalg.solve(P_T, mu))

    def accelerations(self, t: float, x: State, tau: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
        dyn = self.solve(x, tau)
        return dyn.q_ddot, dyn.u_ddot

    def place(self, u: np.ndarray, q_guess: np.ndarray, iterations: int = 50,
              tolerance: float = 1e-9) -> np.ndarray:
        """q (nq) with X(q) = phi(u) (Newton on Pinocchio's J_A from ``q_guess``); ValueError
        naming u and the residual |X(q) - phi(u)| (m, rad for poses) if Newton ends above
        ``tolerance`` (u off the reachable surface, or a guess in another basin)."""
        q = np.asarray(q_guess, dtype=float).copy()
        target = self.phi(u)
        residual = np.inf
        for _ in range(iterations):
            X, J_A, _, _ = self.kinematics(q, np.zeros(self.model.nv))
            e = self.pose_difference(target, X)
            residual = float(np.linalg.norm(e))
            if not np.isfinite(residual) or residual < 1e-13:
                break
            q = pin.integrate(self.model, q, np.linalg.lstsq(J_A, e, rcond=None)[0])
        else:
            X, _, _, _ = self.kinematics(q, np.zeros(self.model.nv))
            residual = float(np.linalg.norm(self.pose_difference(target, X)))
        if not residual <= tolerance:
            raise ValueError(
                f"SurfacePlant.place: Newton from q_guess does not put the frame on the "
                f"surface at u = {np.round(np.asarray(u, dtype=float), 6).tolist()}: residual "
                f"|X(q) - phi(u)| = {residual:.3e} after {iterations} iterations (tolerance "
                f"{tolerance:g}); the point is out of reach or q_guess is too far from it")
        return q
