"""Closed-loop simulation: a generated controller against a plant built from Pinocchio numerics.

The plant never uses the derived model: its accelerations come from Pinocchio's ABA
(``pinocchio.aba``), integrated with classical Runge-Kutta 4 on the configuration manifold
(``pinocchio.integrate``, so continuous joints stay on the circle). The controller is called
once per sample (zero-order hold of the torque over ``dt``), as on a real robot.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TypeVar

import numpy as np
import pinocchio as pin

Controller = Callable[[float, np.ndarray, np.ndarray], np.ndarray]
S = TypeVar("S")


def zero_order_hold(step: Callable[[float, S, np.ndarray], S],
                    controller: Callable[[float, S], np.ndarray], state0: S, nv: int,
                    dt: float, duration: float) -> list[S]:
    """The sampled loop every plant shares: ``controller(t, state) -> tau`` (nv) once per
    sample, ``step(t, state, tau)`` over the sample with tau held; returns the states at
    k = 0..duration/dt. A torque of the wrong shape or not finite is a ValueError."""
    if dt <= 0 or duration <= 0:
        raise ValueError(f"dt and duration must be positive, got dt={dt}, duration={duration}")
    steps = int(round(duration / dt))
    state, states = state0, [state0]
    for k in range(steps):
        tau = np.asarray(controller(k * dt, state), dtype=float)
        if tau.shape != (nv,) or not np.all(np.isfinite(tau)):
            raise ValueError(f"controller returned an invalid torque at t = {k * dt:.4f}: {tau}")
        state = step(k * dt, state, tau)
        states.append(state)
    return states


@dataclass
class PinocchioPlant:
    """Fixed-base rigid-body plant: q_ddot = ABA(q, q_dot, tau) (joint torques tau, nv)."""

    model: pin.Model
    data: pin.Data = field(init=False)

    def __post_init__(self) -> None:
        self.data = self.model.createData()

    def acceleration(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        return np.asarray(pin.aba(self.model, self.data, q, v, tau))

    def step(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray,
             dt: float) -> tuple[np.ndarray, np.ndarray]:
        """One RK4 step of length dt with constant tau; returns (q, v) at t + dt."""
        def integrate(dv: np.ndarray) -> np.ndarray:
            return np.asarray(pin.integrate(self.model, q, dv))

        a1 = self.acceleration(q, v, tau)
        v2 = v + 0.5 * dt * a1
        a2 = self.acceleration(integrate(0.5 * dt * v), v2, tau)
        v3 = v + 0.5 * dt * a2
        a3 = self.acceleration(integrate(0.5 * dt * v2), v3, tau)
        v4 = v + dt * a3
        a4 = self.acceleration(integrate(dt * v3), v4, tau)
        q_next = integrate(dt / 6.0 * (v + 2 * v2 + 2 * v3 + v4))
        v_next = v + dt / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
        return q_next, v_next


@dataclass(frozen=True)
class SimulationResult:
    """Samples k = 0..N: time t[k], state q[k], q_dot[k], and the torque tau[k] applied on
    [t[k], t[k+1]) (the last row repeats the last torque)."""

    t: np.ndarray
    q: np.ndarray
    q_dot: np.ndarray
    tau: np.ndarray


def simulate(plant: PinocchioPlant, controller: Controller, q0: np.ndarray, qd0: np.ndarray,
             dt: float, duration: float) -> SimulationResult:
    """Run ``controller(t, q, q_dot) -> tau`` against ``plant`` at sample time ``dt``
    (``zero_order_hold`` on the state (q, q_dot))."""
    taus: list[np.ndarray] = []

    def sampled(t: float, x: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        taus.append(np.asarray(controller(t, x[0], x[1]), dtype=float))
        return taus[-1]

    def step(t: float, x: tuple[np.ndarray, np.ndarray], tau: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
        return plant.step(x[0], x[1], tau, dt)

    x0 = (np.asarray(q0, dtype=float), np.asarray(qd0, dtype=float))
    states = zero_order_hold(step, sampled, x0, plant.model.nv, dt, duration)
    t = np.arange(len(states)) * dt
    taus.append(taus[-1] if taus else np.zeros(plant.model.nv))  # last row: the last torque
    return SimulationResult(t, np.array([x[0] for x in states]),
                            np.array([x[1] for x in states]), np.array(taus))
