"""The one integrator and the one sampled loop every plant shares.

A plant's state is second order: the robot's configuration q (nq, on the configuration
manifold) and velocity v (nv), plus the coordinates y and rates y_dot of what the robot acts
on (an environment's displacement s, a surface's parameters u, a grasped object's free-flyer
pose). ``rk4_step`` is classical Runge-Kutta 4 with the torque held over the sample
(zero-order hold): q advances through ``pinocchio.integrate`` (continuous joints stay on the
circle), y through the plant's ``y_model`` when it has one (an object's pose) and Euclidean
addition otherwise.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import pinocchio as pin


def _empty() -> np.ndarray:
    return np.zeros(0)


@dataclass(frozen=True)
class State:
    """Robot configuration q (nq) and velocity v (nv); the plant's extra coordinates y and
    their rates y_dot (empty for a free robot or a fixed environment)."""

    q: np.ndarray
    v: np.ndarray
    y: np.ndarray = field(default_factory=_empty)
    y_dot: np.ndarray = field(default_factory=_empty)


class System(Protocol):
    """What ``rk4_step`` integrates: the robot ``model``, the space of y (``y_model``: a
    Pinocchio model whose configuration y is, or None for Euclidean y) and the accelerations
    (q_ddot: nv, y_ddot) under the torque tau (nv)."""

    model: pin.Model
    y_model: pin.Model | None

    def accelerations(self, t: float, x: State, tau: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]: ...


Derivative = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def rk4_step(system: System, t: float, x: State, tau: np.ndarray, dt: float) -> State:
    """One RK4 step of length dt with tau held; returns the state at t + dt."""
    def derivative(tk: float, xk: State) -> Derivative:
        q_ddot, y_ddot = system.accelerations(tk, xk, tau)
        return xk.v, q_ddot, xk.y_dot, y_ddot

    def advance(k: Derivative, h: float) -> State:
        y = (x.y + h * k[2] if system.y_model is None
             else np.asarray(pin.integrate(system.y_model, x.y, h * k[2])))
        return State(np.asarray(pin.integrate(system.model, x.q, h * k[0])), x.v + h * k[1],
                     y, x.y_dot + h * k[3])

    k1 = derivative(t, x)
    k2 = derivative(t + dt / 2, advance(k1, dt / 2))
    k3 = derivative(t + dt / 2, advance(k2, dt / 2))
    k4 = derivative(t + dt, advance(k3, dt))
    mean = tuple((a + 2 * b + 2 * c + d) / 6 for a, b, c, d in zip(k1, k2, k3, k4, strict=True))
    return advance(mean, dt)  # type: ignore[arg-type]


@dataclass(frozen=True)
class Trajectory:
    """Samples k = 0..N: time t[k], state states[k] and the torque tau[k] (nv) applied on
    [t[k], t[k+1]) (the last row repeats the last torque)."""

    t: np.ndarray
    states: list[State]
    tau: np.ndarray

    @property
    def q(self) -> np.ndarray:
        return np.array([x.q for x in self.states])

    @property
    def v(self) -> np.ndarray:
        return np.array([x.v for x in self.states])


Controller = Callable[[float, State], np.ndarray]


def simulate(system: System, controller: Controller, state0: State, dt: float,
             duration: float) -> Trajectory:
    """The sampled loop: ``controller(t, state) -> tau`` (nv) once per sample, ``rk4_step``
    over the sample with tau held, for k = 0..duration/dt. A torque of the wrong shape or not
    finite is a ValueError."""
    if dt <= 0 or duration <= 0:
        raise ValueError(f"dt and duration must be positive, got dt={dt}, duration={duration}")
    nv = system.model.nv
    steps = int(round(duration / dt))
    state, states, taus = state0, [state0], []
    for k in range(steps):
        tau = np.asarray(controller(k * dt, state), dtype=float)
        if tau.shape != (nv,) or not np.all(np.isfinite(tau)):
            raise ValueError(f"controller returned an invalid torque at t = {k * dt:.4f}: {tau}")
        taus.append(tau)
        state = rk4_step(system, k * dt, state, tau, dt)
        states.append(state)
    taus.append(taus[-1] if taus else np.zeros(nv))
    return Trajectory(np.arange(len(states)) * dt, states, np.array(taus))
