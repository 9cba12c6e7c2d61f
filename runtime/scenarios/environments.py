"""A task's [environment] table (paper 003) as the plant's numeric ``DynamicEnvironment``.

The plant takes the task's expressions Γ(s), B_E(s_D), n_E(s_D, ṡ_D) (parsed numbers and
expressions, not quantities derived by the generated code) and differentiates them here with
sympy, independently of the CasADi graphs: T = G(Γ) ∂Γ/∂s (5) and
Ṫṡ = ∂(T ṡ)/∂s ṡ, then lambdified to numpy.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin
import sympy as sp

from ...derive.environment import EnvironmentSpec, rpy_rate_matrix
from ..simulation import CoupledPlant


class SpecEnvironment:
    """``DynamicEnvironment`` (runtime.simulation.dynamic_environment) of a parsed
    [environment] table; ``params`` overrides the runtime parameters' defaults (the values the
    generated code gets as env_params)."""

    def __init__(self, spec: EnvironmentSpec, params: Sequence[float] | None = None):
        values = spec.defaults if params is None else tuple(float(p) for p in params)
        if len(values) != len(spec.params):
            raise ValueError(f"params: {len(spec.params)} values expected "
                             f"({[str(p) for p in spec.params]}), got {len(values)}")
        self.spec = spec
        self.params = np.array(values)
        fixed = dict(zip(spec.params, values, strict=True))
        s = sp.Matrix(spec.s)
        s_dot = sp.Matrix(sp.symbols(f"sd0:{spec.e}", real=True))
        Gamma = spec.Gamma
        T = sp.diag(sp.eye(3), rpy_rate_matrix(Gamma[3:, 0])) * Gamma.jacobian(s)
        Tds = (T * s_dot).jacobian(s) * s_dot
        self._pose = sp.lambdify([s], Gamma, "numpy")
        self._T = sp.lambdify([s], T, "numpy")
        self._Tds = sp.lambdify([s, s_dot], Tds, "numpy")
        if spec.d:
            sD, sDd = sp.Matrix(spec.s_D), sp.Matrix(spec.s_D_dot)
            self._B_E = sp.lambdify([sD], spec.B_E.subs(fixed), "numpy")
            self._n_E = sp.lambdify([sD, sDd], spec.n_E.subs(fixed), "numpy")
        else:  # a kinematic environment (d = 0): nothing to evaluate
            self._B_E = lambda s_D: np.zeros((0, 0))
            self._n_E = lambda s_D, s_D_dot: np.zeros(0)

    @property
    def d(self) -> int:
        return self.spec.d

    @property
    def k(self) -> int:
        return self.spec.k

    def pose(self, s: np.ndarray) -> np.ndarray:
        return np.asarray(self._pose(np.asarray(s, float)), float).reshape(6)

    def T(self, s: np.ndarray) -> np.ndarray:
        return np.asarray(self._T(np.asarray(s, float)), float).reshape(6, self.spec.e)

    def T_dot_s_dot(self, s: np.ndarray, s_dot: np.ndarray) -> np.ndarray:
        return np.asarray(self._Tds(np.asarray(s, float), np.asarray(s_dot, float)),
                          float).reshape(6)

    def B_E(self, s_D: np.ndarray) -> np.ndarray:
        d = self.spec.d
        return np.asarray(self._B_E(np.asarray(s_D, float)), float).reshape(d, d)

    def n_E(self, s_D: np.ndarray, s_D_dot: np.ndarray) -> np.ndarray:
        return np.asarray(self._n_E(np.asarray(s_D, float), np.asarray(s_D_dot, float)),
                          float).reshape(self.spec.d)


def robot_on_environment(plant: CoupledPlant, s: np.ndarray, q_guess: np.ndarray,
                         iterations: int = 100, tolerance: float = 1e-13) -> np.ndarray:
    """q (nq) whose frame is at Γ(s): damped Newton on the SE(3) log error (in world axes, as
    the plant measures it) from ``q_guess``; a ValueError if Γ(s) is not reached."""
    model, data, frame = plant.model, plant.data, plant.frame_id
    target = plant.Gamma(s)
    q = np.asarray(q_guess, float).copy()
    for _ in range(iterations):
        pin.framesForwardKinematics(model, data, q)
        oMf = data.oMf[frame]
        error = np.concatenate([target.translation - oMf.translation,
                                pin.log3(target.rotation @ oMf.rotation.T)])
        if np.linalg.norm(error) < tolerance:
            return q
        J = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)
        step = J.T @ np.linalg.solve(J @ J.T + 1e-12 * np.eye(6), error)
        q = pin.integrate(model, q, step)
    raise ValueError(f"Gamma(s) at s = {s} is not reached from q = {q_guess} "
                     f"(residual {np.linalg.norm(error):.3e})")


__all__ = ["SpecEnvironment", "robot_on_environment"]
