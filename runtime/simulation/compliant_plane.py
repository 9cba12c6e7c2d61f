"""A robot touching a frictionless elastically compliant plane (paper 002, Siciliano, Eqs.
(14)-(16)).

Convention: ``normal`` n is the unit vector pointing INTO the plane (the direction in which the
robot presses), x0 a point of the unloaded plane and x the task point (the operational frame's
origin, world frame). The penetration is p = n^T (x - x0); the paper's (14), (16) give the force
the robot exerts on the environment, f = K (x - x0) = k n n^T (x - x0) while p > 0, so the plant
applies to the robot, at x,

    f_env = -k n max(p, 0)                                     (unilateral; N)

and ``bilateral=True`` drops the max (the paper's analysis, "contact is not lost"). The robot's
dynamics is Pinocchio's ABA with the joint torque tau + J^T f_env (J: the frame's linear
Jacobian, LOCAL_WORLD_ALIGNED, 3 x nv). ``measured_force`` is f_env: the force the environment
exerts on the robot at the task point, world frame (a wrist sensor's reading with the tool's
weight compensated); the paper's f of (1), (14) is its negative. The spring's energy is
1/2 k max(p, 0)^2, so robot + spring conserve energy with tau = 0. The plant state is
``State(q, v)``; n and k are the plant's, never the controllers'.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .integrator import State


@dataclass(frozen=True)
class CompliantPlane:
    """The plane through ``point`` x0 (3, m) with unit ``normal`` n (3, into the plane, made
    unit here) and ``stiffness`` k (N/m); ``bilateral`` makes it pull as well as push."""

    point: Sequence[float] | np.ndarray
    normal: Sequence[float] | np.ndarray
    stiffness: float
    bilateral: bool = False

    def __post_init__(self) -> None:
        if np.shape(self.point) != (3,) or np.shape(self.normal) != (3,):
            raise ValueError("CompliantPlane: point and normal need 3 entries each")
        if not (np.all(np.isfinite(self.point)) and np.all(np.isfinite(self.normal))):
            raise ValueError("CompliantPlane: point and normal must be finite")
        if np.linalg.norm(self.normal) < 1e-12:
            raise ValueError("CompliantPlane: the normal is zero")
        if not (np.isfinite(self.stiffness) and self.stiffness > 0):
            raise ValueError(f"CompliantPlane: stiffness must be positive, got {self.stiffness}")

    @property
    def n(self) -> np.ndarray:
        n = np.asarray(self.normal, dtype=float)
        return n / np.linalg.norm(n)

    @property
    def x0(self) -> np.ndarray:
        return np.asarray(self.point, dtype=float)

    @property
    def K(self) -> np.ndarray:
        """K = k n n^T (16) (3 x 3, N/m)."""
        return self.stiffness * np.outer(self.n, self.n)

    def penetration(self, x: np.ndarray) -> float:
        """p = n^T (x - x0) (m): positive while pressed."""
        return float(self.n @ (np.asarray(x, dtype=float) - self.x0))

    def force_on_robot(self, x: np.ndarray) -> np.ndarray:
        """f_env = -k n max(p, 0) (3, N; p unclipped if bilateral)."""
        p = self.penetration(x)
        return -self.stiffness * (p if self.bilateral or p > 0 else 0.0) * self.n

    def potential(self, x: np.ndarray) -> float:
        """The spring's energy 1/2 k max(p, 0)^2 (J)."""
        p = self.penetration(x)
        return 0.5 * self.stiffness * (p if self.bilateral or p > 0 else 0.0) ** 2


class PlanePlant:
    """The robot ``model`` (payload included, if any) whose ``frame`` origin touches
    ``plane``: q_ddot = ABA(q, v, tau + J^T f_env(x)) (the ``System`` ``simulate`` integrates)."""

    y_model: pin.Model | None = None

    def __init__(self, model: pin.Model, frame: str, plane: CompliantPlane):
        if not model.existFrame(frame):
            raise ValueError(f"the robot has no frame '{frame}'")
        self.model, self.plane = model, plane
        self.data = model.createData()
        self.frame_id = model.getFrameId(frame)

    def task_point(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """x (3, m) and x_dot = J v (3, m/s), world frame."""
        J = self.jacobian(q)
        return self.data.oMf[self.frame_id].translation.copy(), J @ v

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """J (3 x nv): the frame origin's linear Jacobian, world axes (updates oMf)."""
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return np.array(pin.getFrameJacobian(self.model, self.data, self.frame_id,
                                             pin.LOCAL_WORLD_ALIGNED)[:3])

    def measured_force(self, x: State) -> np.ndarray:
        """f_meas = f_env(x(q)) (3, N): the environment's force on the robot, world frame."""
        pin.framesForwardKinematics(self.model, self.data, x.q)
        return self.plane.force_on_robot(self.data.oMf[self.frame_id].translation)

    def accelerations(self, t: float, x: State, tau: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
        J = self.jacobian(x.q)
        f = self.plane.force_on_robot(self.data.oMf[self.frame_id].translation)
        return np.asarray(pin.aba(self.model, self.data, x.q, x.v, tau + J.T @ f)), x.y_dot

    def energy(self, x: State) -> float:
        """Kinetic + gravity potential + spring energy (J): constant with tau = 0."""
        kinetic = pin.computeKineticEnergy(self.model, self.data, x.q, x.v)
        gravity = pin.computePotentialEnergy(self.model, self.data, x.q)
        pin.framesForwardKinematics(self.model, self.data, x.q)
        return float(kinetic + gravity
                     + self.plane.potential(self.data.oMf[self.frame_id].translation))
