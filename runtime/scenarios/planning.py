"""Trajectory planning of paper 003 (Sec. "Trajectory planning"), on the generated
``environment`` function (the model the controller uses).

- ``kinematic_plan`` (12): a purely kinematic environment, p(t) = Γ(s_K,des(t)) and
  F_des(t) = Y_R λ_R,des(t);
- ``active_force_plan`` (11b): s_des(t) and λ_R,des(t) given, the active force they take,
  λ_A,des = (T_Dᵀ Y_A)⁻¹ (n_E + B_E s̈_D,des), with desired values on the right;
- ``environment_motion_plan`` (10b): λ_des(t) and s_K,des(t) given, s_D,des(t) by integrating
  B_E s̈_D = T_Dᵀ Y_A λ_A,des − n_E from the actual initial state s_D(0), ṡ_D(0) (RK4).

A plan is sampled at the controller's ticks; each row is one tick.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..core import GeneratedModule
from ..simulation import State, rk4_step

Profile = Callable[[float], np.ndarray]


def _environment(module: GeneratedModule, s: np.ndarray, s_dot: np.ndarray,
                 env_params: np.ndarray | None) -> dict[str, np.ndarray]:
    extra = {} if env_params is None else {"env_params": env_params}
    return module["environment"](s=s, s_dot=s_dot, **extra)


def _B_E_n_E_TdYA(out: dict[str, np.ndarray], d: int) -> tuple[np.ndarray, ...]:
    T, Y = out["T"], out["Y"]
    return (np.reshape(out["B_E"], (d, d)), np.reshape(out["n_E"], d),
            T[:, :d].T @ Y[:, :d])


@dataclass(frozen=True)
class Plan:
    """A sampled plan: ``t`` (K), ``s``, ``s_dot``, ``s_ddot`` (K x e), ``lambda_des``
    (K x (6 - k): λ_A then λ_R), ``p`` (K x 6: Γ(s)) and ``F_des`` (K x 6: Y λ_des)."""

    t: np.ndarray
    s: np.ndarray
    s_dot: np.ndarray
    s_ddot: np.ndarray
    lambda_des: np.ndarray
    p: np.ndarray
    F_des: np.ndarray


def kinematic_plan(module: GeneratedModule, t: np.ndarray, s_K: Profile, s_K_dot: Profile,
                   s_K_ddot: Profile, lambda_R: Profile) -> Plan:
    """(12) for d = 0: p = Γ(s_K,des), F_des = Y_R λ_R,des at every t."""
    rows = []
    for tk in t:
        s, sd = np.asarray(s_K(tk), float), np.asarray(s_K_dot(tk), float)
        out = _environment(module, s, sd, None)
        lam = np.asarray(lambda_R(tk), float)
        rows.append((s, sd, np.asarray(s_K_ddot(tk), float), lam, out["p"], out["Y"] @ lam))
    return Plan(np.asarray(t, float), *(np.array(c) for c in zip(*rows, strict=True)))


def active_force_plan(module: GeneratedModule, t: np.ndarray, s: Profile, s_dot: Profile,
                      s_ddot: Profile, lambda_R: Profile, d: int,
                      env_params: np.ndarray | None = None) -> Plan:
    """(11b) with desired values: λ_A,des = (T_Dᵀ Y_A)⁻¹ (n_E + B_E s̈_D,des)."""
    rows = []
    for tk in t:
        sk, sdk, sddk = (np.asarray(f(tk), float) for f in (s, s_dot, s_ddot))
        out = _environment(module, sk, sdk, env_params)
        B_E, n_E, TdYA = _B_E_n_E_TdYA(out, d)
        lam = np.concatenate([np.linalg.solve(TdYA, n_E + B_E @ sddk[:d]),
                              np.asarray(lambda_R(tk), float)])
        rows.append((sk, sdk, sddk, lam, out["p"], out["Y"] @ lam))
    return Plan(np.asarray(t, float), *(np.array(c) for c in zip(*rows, strict=True)))


@dataclass
class _Environment10b:
    """(10b) as a ``System`` for ``rk4_step``: no robot (an empty model), y = s_D."""

    module: GeneratedModule
    lambda_des: Profile
    s_K: Profile
    s_K_dot: Profile
    d: int
    env_params: np.ndarray | None
    model: pin.Model = field(default_factory=pin.Model)
    y_model: None = None

    def s(self, t: float, x: State) -> tuple[np.ndarray, np.ndarray]:
        return (np.concatenate([x.y, np.asarray(self.s_K(t), float)]),
                np.concatenate([x.y_dot, np.asarray(self.s_K_dot(t), float)]))

    def accelerations(self, t: float, x: State, tau: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
        s, s_dot = self.s(t, x)
        B_E, n_E, TdYA = _B_E_n_E_TdYA(_environment(self.module, s, s_dot, self.env_params),
                                       self.d)
        lam_A = np.asarray(self.lambda_des(t), float)[:self.d]
        return np.zeros(0), np.linalg.solve(B_E, TdYA @ lam_A - n_E)


def environment_motion_plan(module: GeneratedModule, t: np.ndarray, s_D0: np.ndarray,
                            s_D_dot0: np.ndarray, lambda_des: Profile, s_K: Profile,
                            s_K_dot: Profile, s_K_ddot: Profile, d: int,
                            env_params: np.ndarray | None = None) -> Plan:
    """(10b) with desired values, integrated by RK4 between the sample times ``t`` from the
    actual s_D(0), ṡ_D(0): B_E s̈_D = T_Dᵀ Y_A λ_A,des − n_E; λ_des = (λ_A, λ_R)."""
    system = _Environment10b(module, lambda_des, s_K, s_K_dot, d, env_params)
    t = np.asarray(t, float)
    x = State(np.zeros(0), np.zeros(0), np.asarray(s_D0, float), np.asarray(s_D_dot0, float))
    rows = []
    for k, tk in enumerate(t):
        s, sd = system.s(tk, x)
        sdd = np.concatenate([system.accelerations(tk, x, np.zeros(0))[1],
                              np.asarray(s_K_ddot(tk), float)])
        lam = np.asarray(lambda_des(tk), float)
        out = _environment(module, s, sd, env_params)
        rows.append((s, sd, sdd, lam, out["p"], out["Y"] @ lam))
        if k + 1 < len(t):
            x = rk4_step(system, tk, x, np.zeros(0), t[k + 1] - tk)
    return Plan(t, *(np.array(c) for c in zip(*rows, strict=True)))


__all__ = ["Plan", "active_force_plan", "environment_motion_plan", "kinematic_plan"]
