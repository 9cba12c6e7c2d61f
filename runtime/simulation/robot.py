"""The free robot: q_ddot = ABA(q, q_dot, tau), Pinocchio's articulated-body algorithm."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .integrator import State


class RobotPlant:
    """Fixed-base rigid-body plant of any Pinocchio ``model`` (nq may differ from nv): joint
    torques tau (nv) in, q_ddot (nv) out; no extra coordinates."""

    y_model: pin.Model | None = None

    def __init__(self, model: pin.Model):
        self.model = model
        self.data = model.createData()

    def accelerations(self, t: float, x: State, tau: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(pin.aba(self.model, self.data, x.q, x.v, tau)), x.y_dot
