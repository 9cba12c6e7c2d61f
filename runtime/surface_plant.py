"""A robot constrained to a frictionless surface X = phi(u) (paper 001), from Pinocchio numerics.

The plant carries the surface parameters u as massless coordinates and enforces X(q) = phi(u)
(m equations) with multipliers mu, the generalized force (dual to X) that the robot applies to
the surface:

    [ M      0     J_A^T ] [q_ddot]   [ tau - h                              ]
    [ 0      0    -J_r^T ] [udd] = [ 0                                    ]
    [ J_A   -J_r   0     ] [mu ]   [ J_r' u' - J_A' q' - 2 w de - w^2 e   ]

The second row is J_r^T mu = 0: the surface is frictionless, mu = B lambda. e = X(q) - phi(u)
(angles wrapped), de its rate; Baumgarte stabilisation (``baumgarte`` rad/s) only on the
integrated trajectory. X(q), J_A and J_A' q' come from Pinocchio (frame placement and
``pin.rpy``; the classical frame acceleration and ``computeRpyJacobianTimeDerivative``), phi,
J_r and J_r' u' from the task's sympy expressions (numpy), never from the derived C.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import sympy as sp

from ..derive.surfaces import SurfaceSpec
from .simulate import zero_order_hold


@dataclass
class SurfaceState:
    q: np.ndarray
    v: np.ndarray
    u: np.ndarray
    ud: np.ndarray


@dataclass(frozen=True)
class SurfaceDynamics:
    """q_ddot, udd, mu (m: generalized contact force, robot on surface), lambda = B^+ mu and the
    physical wrench (force for m = 3) w with mu = P^T w."""

    q_ddot: np.ndarray
    udd: np.ndarray
    mu: np.ndarray
    lam: np.ndarray
    wrench: np.ndarray


def _wrap(x: np.ndarray) -> np.ndarray:
    return (x + np.pi) % (2 * np.pi) - np.pi


class SurfacePlant:
    def __init__(self, model: pin.Model, frame: str, surface: SurfaceSpec,
                 baumgarte: float = 50.0):
        self.model = model
        self.data = model.createData()
        self.frame_id = model.getFrameId(frame)
        self.surface = surface
        u = surface.u
        ud = tuple(sp.Symbol(f"ud_{s.name}", real=True) for s in u)
        J_r_dot_u_dot = sum((sp.diff(surface.J_r, uj) * udj for uj, udj in zip(u, ud, strict=True)),
                        sp.zeros(*surface.J_r.shape)) * sp.Matrix(ud)
        self._phi = sp.lambdify(u, surface.phi, "numpy")
        self._J_r = sp.lambdify(u, surface.J_r, "numpy")
        self._Jr_dot_ud = sp.lambdify(u + ud, J_r_dot_u_dot, "numpy")
        self._B = sp.lambdify(u, surface.B, "numpy") if surface.B is not None else None
        self._inverse = (sp.lambdify(surface.X, sp.Matrix(surface.inverse), "numpy")
                         if surface.inverse is not None else None)
        self.baumgarte = baumgarte

    # --- the surface (numpy) ---------------------------------------------------------------

    def phi(self, u: np.ndarray) -> np.ndarray:
        return np.asarray(self._phi(*u), dtype=float).reshape(-1)

    def J_r(self, u: np.ndarray) -> np.ndarray:
        return np.asarray(self._J_r(*u), dtype=float).reshape(self.surface.m, self.surface.r)

    def J_r_dot_u_dot(self, u: np.ndarray, ud: np.ndarray) -> np.ndarray:
        """J_r' u' (m) at (u, u')."""
        return np.asarray(self._Jr_dot_ud(*u, *ud), dtype=float).reshape(-1)

    def B(self, u: np.ndarray) -> np.ndarray:
        """An orthonormal basis of null(J_r^T) (SVD), to express mu as lambda where the task's
        B is not the reference; ``lam`` uses the task's closed-form B when there is one."""
        if self._B is not None:
            return np.asarray(self._B(*u), dtype=float).reshape(self.surface.m, -1)
        _, _, Vt = np.linalg.svd(self.J_r(u).T)
        return Vt[self.surface.r:].T

    # --- the robot (Pinocchio) -------------------------------------------------------------

    def kinematics(self, q: np.ndarray, v: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """X(q), J_A (m x nv), J_A' q' (m), P^T (m x m)."""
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

    def coordinates(self, X: np.ndarray) -> np.ndarray | None:
        """u(X) from the surface's closed-form inverse; None if it has none."""
        if self._inverse is None:
            return None
        return np.asarray(self._inverse(*X), dtype=float).reshape(-1)

    def error(self, state: SurfaceState) -> np.ndarray:
        """X(q) - phi(u), angles wrapped."""
        X, _, _, _ = self.kinematics(state.q, state.v)
        return self.pose_difference(X, self.phi(state.u))

    def solve(self, state: SurfaceState, tau: np.ndarray, stabilize: bool = True
              ) -> SurfaceDynamics:
        model, data = self.model, self.data
        q, v, u, ud = state.q, state.v, state.u, state.ud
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
        rhs[n + r:] = self.J_r_dot_u_dot(u, ud) - JAdot_qd
        if stabilize:
            e = self.pose_difference(X, self.phi(u))
            de = J_A @ v - J_r @ ud
            rhs[n + r:] -= 2.0 * self.baumgarte * de + self.baumgarte ** 2 * e
        x = np.linalg.solve(K, rhs)
        mu = x[n + r:]
        B = self.B(u)
        lam = np.linalg.lstsq(B, mu, rcond=None)[0]
        return SurfaceDynamics(x[:n], x[n:n + r], mu, lam, np.linalg.solve(P_T, mu))

    def step(self, state: SurfaceState, tau: np.ndarray, dt: float) -> SurfaceState:
        """One RK4 step with tau held."""
        n, r = self.model.nv, self.surface.r

        def deriv(x: SurfaceState) -> np.ndarray:
            dyn = self.solve(x, tau)
            return np.concatenate([x.v, dyn.q_ddot, x.ud, dyn.udd])

        def advance(k: np.ndarray, h: float) -> SurfaceState:
            return SurfaceState(np.asarray(pin.integrate(self.model, state.q, h * k[:n])),
                                state.v + h * k[n:2 * n], state.u + h * k[2 * n:2 * n + r],
                                state.ud + h * k[2 * n + r:])

        k1 = deriv(state)
        k2 = deriv(advance(k1, dt / 2))
        k3 = deriv(advance(k2, dt / 2))
        k4 = deriv(advance(k3, dt))
        return advance((k1 + 2 * k2 + 2 * k3 + k4) / 6, dt)

    def place(self, u: np.ndarray, q_guess: np.ndarray, iterations: int = 50) -> np.ndarray:
        """q with X(q) = phi(u) (Newton on Pinocchio's J_A from ``q_guess``)."""
        q = np.asarray(q_guess, dtype=float).copy()
        target = self.phi(u)
        for _ in range(iterations):
            X, J_A, _, _ = self.kinematics(q, np.zeros(self.model.nv))
            e = self.pose_difference(target, X)
            if np.linalg.norm(e) < 1e-13:
                break
            q = pin.integrate(self.model, q, np.linalg.lstsq(J_A, e, rcond=None)[0])
        return q


def simulate(plant: SurfacePlant, controller: Callable[[float, SurfaceState], np.ndarray],
             state0: SurfaceState, dt: float, duration: float) -> list[SurfaceState]:
    """``zero_order_hold`` on the surface plant."""
    return zero_order_hold(lambda t, x, tau: plant.step(x, tau, dt), controller, state0,
                           plant.model.nv, dt, duration)
