"""Joint-space computed-torque tracking with the generated ``inverse_dynamics``:
tau = ID(q, q_dot, q_ddot_d + k_v (q_dot_d - q_dot) + k_p (q_d (-) q)), with (-) the
configuration-space difference (``pinocchio.difference``), so any robot (nq != nv) works. With
an exact model the error obeys e'' + k_v e' + k_p e = 0 per joint; with k_p = w^2, k_v = 2 w
(critical damping) it decays as (1 + w t) e^{-w t} from rest.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..core import GeneratedModule
from ..simulation import RobotPlant, State, Trajectory, simulate
from .common import joint_range_middle

Reference = Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class TrackingDemo:
    result: Trajectory
    error: np.ndarray      # (N+1, nv) q_d (-) q
    predicted: np.ndarray  # (N+1,) predicted |e|/|e0| envelope
    omega: float


def computed_torque(module: GeneratedModule, plant: RobotPlant, omega: float = 10.0,
                    dt: float = 1e-3, duration: float = 1.5, initial_error: float = 0.1,
                    reference: Reference | None = None) -> TrackingDemo:
    """Track ``reference(t)`` = (q_d: nq, q_dot_d, q_ddot_d: nv) with k_p = w^2, k_v = 2 w
    from q(0) = q_d(0) (-) initial_error (every joint, rad), at the reference velocity; the
    default reference is q_d = q_mid (+) 0.3 sin(t + i) (joint i) about ``joint_range_middle``."""
    model = plant.model
    nv = model.nv
    inverse_dynamics = module["inverse_dynamics"]
    if reference is None:
        phase = np.arange(nv, dtype=float)
        q_mid = joint_range_middle(model)

        def reference(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            s, c = np.sin(t + phase), np.cos(t + phase)
            return np.asarray(pin.integrate(model, q_mid, 0.3 * s)), 0.3 * c, -0.3 * s

    kp, kd = omega**2, 2.0 * omega

    def controller(t: float, x: State) -> np.ndarray:
        q_d, qd_d, qdd_d = reference(t)
        e = np.asarray(pin.difference(model, x.q, q_d))
        q_ddot = qdd_d + kd * (qd_d - x.v) + kp * e
        return inverse_dynamics(q=x.q, q_dot=x.v, q_ddot=q_ddot)["tau"]

    q_d0, qd_d0, _ = reference(0.0)
    q0 = np.asarray(pin.integrate(model, q_d0, -initial_error * np.ones(nv)))
    result = simulate(plant, controller, State(q0, qd_d0), dt, duration)
    error = np.array([pin.difference(model, q, reference(t)[0])
                      for t, q in zip(result.t, result.q, strict=True)])
    predicted = (1.0 + omega * result.t) * np.exp(-omega * result.t)
    return TrackingDemo(result, error, predicted, omega)
